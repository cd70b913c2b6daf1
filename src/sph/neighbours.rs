//! Neighbour queries over particles sorted by cell, and the mirror images that walls add.

use std::ops::Range;

use glam::Vec2;

use super::grid::GridGeometry;

/// Particles in cell order together with the grid that indexes them.
#[derive(Debug, Clone, Copy)]
pub struct Neighbourhood<'a> {
    /// Grid geometry.
    pub geo: &'a GridGeometry,
    /// Cell starts from the counting sort (`start[c]..start[c+1]` are cell `c`'s particles).
    pub start: &'a [u32],
    /// Positions in cell order, relative to the domain minimum.
    pub pos: &'a [Vec2],
}

impl Neighbourhood<'_> {
    /// Calls `f(j, d, r²)` for every particle `j` with `r² = |d|² < support²`, where
    /// `d = p − x_j` is the minimum-image displacement. `j` runs in a fixed order (cells, then
    /// sorted slots), so sums over it are deterministic.
    #[inline]
    pub fn for_each(&self, p: Vec2, support2: f32, mut f: impl FnMut(usize, Vec2, f32)) {
        self.geo.for_each_neighbor_run(p, self.start, |a, b, shift| self.run(p, support2, a, b, shift, &mut f));
    }

    /// [`for_each`](Self::for_each) within `radius` of `p`, however many cells that spans:
    /// the query of a particle whose smoothing length is its own. Candidates come in the same
    /// fixed order (rows, then columns, then sorted slots). On a periodic axis the block must
    /// not wrap onto itself: `radius` at most `⌊(n − 1)/2⌋` cells of an axis of `n` cells.
    #[inline]
    pub fn for_each_within(&self, p: Vec2, radius: f32, mut f: impl FnMut(usize, Vec2, f32)) {
        let ([kx, ky], [cx, cy]) = (self.geo.cells_within(radius), self.geo.coords(p));
        let r2max = radius * radius;
        // The block adds REACH = 1 cell around the span it is given.
        let (cols, rows) = ([cx - kx + 1, cx + kx - 1], [cy - ky + 1, cy + ky - 1]);
        self.geo.for_each_block_run(cols, rows, self.start, |a, b, shift| self.run(p, r2max, a, b, shift, &mut f));
    }

    /// Calls `f(j, d, r²)` for the particles `first..last` of one run with `r² < r2max`.
    #[inline(always)]
    fn run(&self, p: Vec2, r2max: f32, first: usize, last: usize, shift: Vec2, f: &mut impl FnMut(usize, Vec2, f32)) {
        let q = p + shift;
        for (j, &x) in self.pos[first..last].iter().enumerate() {
            let d = q - x;
            let r2 = d.length_squared();
            if r2 < r2max {
                f(first + j, d, r2);
            }
        }
    }
}

/// Mirror images of the domain across its walls.
///
/// A wall at `x = 0` is modelled by the mirror image of every particle near it: an image at
/// `(−x, y)` with velocity `(−u, v)`, the particle's volume and height. Images make a still body
/// read its full depth up to the wall (the lattice continues across it exactly, see
/// [`super::Lattice`]) and push particles away from it with the same pressure force water
/// exerts. Instead of storing images, a pass evaluates them by gathering around the mirror
/// image of the *receiving* particle, since `|x_i − M x_j| = |M x_i − x_j|`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Walls {
    /// Walls at both ends of x.
    pub x: bool,
    /// Walls at both ends of y.
    pub y: bool,
    /// Domain extent.
    pub size: Vec2,
    /// Kernel support: images farther than this from their wall have no effect.
    pub reach: f32,
}

impl Walls {
    /// Whether any wall exists.
    pub fn any(&self) -> bool {
        self.x || self.y
    }

    /// Calls `f(m, flip)` for every mirror image `m = M p` of `p` that lies within `reach` of
    /// the domain, where `flip` holds −1 on each mirrored axis. For a neighbour `x_j` of `m`,
    /// the displacement from the image of `j` to `p` is `flip · (m − x_j)` and the image's
    /// velocity is `flip · u_j`.
    #[inline]
    pub fn for_each_image(&self, p: Vec2, mut f: impl FnMut(Vec2, Vec2)) {
        let axis = |on: bool, c: f32, len: f32| {
            let mut out = [(c, 1.0f32); 3];
            let mut n = 1;
            if on && c < self.reach {
                out[n] = (-c, -1.0);
                n += 1;
            }
            if on && len - c < self.reach {
                out[n] = (2.0 * len - c, -1.0);
                n += 1;
            }
            (out, n)
        };
        let (xs, nx) = axis(self.x, p.x, self.size.x);
        let (ys, ny) = axis(self.y, p.y, self.size.y);
        for (iy, &(y, fy)) in ys[..ny].iter().enumerate() {
            for (ix, &(x, fx)) in xs[..nx].iter().enumerate() {
                if ix == 0 && iy == 0 {
                    continue;
                }
                f(Vec2::new(x, y), Vec2::new(fx, fy));
            }
        }
    }

    /// Fills `out` with the sorted, disjoint slot ranges (into particles in cell order) of
    /// the cells within `reach` of a wall: every particle that has a mirror image lies in
    /// one, so the wall passes visit these few cells instead of testing every particle.
    pub fn slots(&self, geo: &GridGeometry, start: &[u32], out: &mut Vec<Range<usize>>) {
        out.clear();
        let [nx, ny] = geo.dims;
        let band = |on: bool, cell: f32, n: i32| if on { ((self.reach / cell).ceil() as i32).clamp(0, n) } else { 0 };
        let (kx, ky) = (band(self.x, geo.cell.x, nx), band(self.y, geo.cell.y, ny));
        let mut push = |a: i32, b: i32| {
            let (a, b) = (start[a as usize] as usize, start[b as usize] as usize);
            match out.last_mut() {
                _ if a == b => {}
                Some(r) if r.end == a => r.end = b,
                _ => out.push(a..b),
            }
        };
        for row in 0..ny {
            let base = row * nx;
            if row < ky || row >= ny - ky {
                push(base, base + nx);
            } else if kx > 0 {
                push(base, base + kx);
                push(base + (nx - kx).max(kx), base + nx);
            }
        }
    }

    /// Whether `p` is within `reach` of a wall (and so has images).
    #[inline]
    pub fn near(&self, p: Vec2) -> bool {
        (self.x && (p.x < self.reach || self.size.x - p.x < self.reach))
            || (self.y && (p.y < self.reach || self.size.y - p.y < self.reach))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corner_points_have_three_images() {
        let w = Walls { x: true, y: true, size: Vec2::new(1.0, 1.0), reach: 0.1 };
        let mut images = Vec::new();
        w.for_each_image(Vec2::new(0.05, 0.97), |m, f| images.push((m, f)));
        assert_eq!(images.len(), 3);
        assert!(images.contains(&(Vec2::new(-0.05, 0.97), Vec2::new(-1.0, 1.0))));
        assert!(images.contains(&(Vec2::new(0.05, 1.03), Vec2::new(1.0, -1.0))));
        assert!(images.iter().any(|(m, f)| (*m - Vec2::new(-0.05, 1.03)).length() < 1e-6 && *f == Vec2::NEG_ONE));
        let mut none = 0;
        w.for_each_image(Vec2::new(0.5, 0.5), |_, _| none += 1);
        assert_eq!(none, 0);
        assert!(!w.near(Vec2::new(0.5, 0.5)) && w.near(Vec2::new(0.95, 0.5)));
    }
}
