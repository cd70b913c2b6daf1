//! Lane groups: the hot passes process up to [`LANES`] particles of one grid row together.
//!
//! Particles of one cell share every candidate neighbour, and particles of two adjacent
//! cells of a row share all but one column of them, so a group takes consecutive slots from
//! at most [`SPAN`] adjacent cells of one row, loads each candidate of the block around them
//! once and evaluates it against all its lanes in a fixed-width inner loop that the compiler
//! turns into SIMD. Kernels are evaluated branch-free (zero beyond the support by clamping),
//! so a candidate outside a lane's support adds an exact zero: each lane's sum runs over the
//! same nonzero terms in the same order as a one-particle gather, and the result is
//! bit-identical to it (tested) and to any thread count.
//!
//! The lane width follows the build target. With AVX (the `x86-64-v3` target that
//! `.cargo/config.toml` selects) a group is eight lanes over up to two cells: at `H/s = 2` a
//! cell holds about four particles, so a 4×3-cell block of about 48 candidates serves eight
//! particles, six candidate loads per particle where four lanes on one cell's 3×3 block take
//! nine. At the default `H/s = 4` a cell holds about sixteen, so a group of eight lanes mostly
//! stays in one cell and loads its 3×3 block's candidates once per eight particles. Without AVX a group is four SSE lanes on one cell.

use std::ops::Range;

use glam::Vec2;

use crate::sph::{GridGeometry, Neighbourhood, Walls};

/// The lane type of the hot passes: one AVX register where the build has AVX.
#[cfg(target_feature = "avx")]
pub type Lanes = crate::sph::F32x8;
/// The lane type of the hot passes: one SSE register, the x86-64 baseline.
#[cfg(not(target_feature = "avx"))]
pub type Lanes = crate::sph::F32x4;

/// Particles per group.
pub const LANES: usize = std::mem::size_of::<Lanes>() / std::mem::size_of::<f32>();

/// Adjacent cells of one row a group may take particles from: two when there are lanes to
/// fill beyond one cell's four or so particles.
pub const SPAN: i32 = if LANES > 4 { 2 } else { 1 };
// `for_each_group` tells a group's span from whether it reaches past its first cell.
const _: () = assert!(SPAN == 1 || SPAN == 2);

/// Particles per parallel task. Fixed, so the grouping never depends on the thread count.
pub const CHUNK: usize = 256;

/// One lane group: sorted slots `first..first + len`, all in the `span` cells of one row
/// that start at `cell`.
#[derive(Debug, Clone, Copy)]
pub struct Group {
    /// First slot.
    pub first: usize,
    /// Particles (at most [`LANES`]).
    pub len: usize,
    /// Coordinates of the first particle's cell.
    pub cell: [i32; 2],
    /// Cells the group spans (1 or 2).
    pub span: i32,
}

impl Group {
    /// `values[first + l]` for each lane, repeating the last particle in unused lanes (whose
    /// results are dropped).
    #[inline(always)]
    pub fn lanes<T: Copy>(&self, values: &[T]) -> [T; LANES] {
        std::array::from_fn(|l| values[self.first + l.min(self.len - 1)])
    }

    /// The lanes of `values` as a lane vector.
    #[inline(always)]
    pub fn load(&self, values: &[f32]) -> Lanes {
        Lanes::new(self.lanes(values))
    }

    /// Calls `f(first, last, shift)` for each run of candidates of the group (see
    /// [`GridGeometry::for_each_block_run`](crate::sph::GridGeometry::for_each_block_run)).
    #[inline(always)]
    pub fn for_each_run(&self, n: &Neighbourhood, f: impl FnMut(usize, usize, Vec2)) {
        let [cx, cy] = self.cell;
        n.geo.for_each_block_run([cx, cx + self.span - 1], [cy, cy], n.start, f);
    }

    /// The group's slots in `out`, whose slot 0 is sorted slot `lo`.
    #[inline(always)]
    fn slots_in<'o, T>(&self, out: &'o mut [T], lo: usize) -> &'o mut [T] {
        &mut out[self.first - lo..self.first - lo + self.len]
    }

    /// Stores the used lanes of `v` into `out`, whose slot 0 is sorted slot `lo`.
    #[inline(always)]
    pub fn store<T>(&self, out: &mut [T], lo: usize, v: [T; LANES]) {
        for (o, x) in self.slots_in(out, lo).iter_mut().zip(v) {
            *o = x;
        }
    }

    /// Adds the used lanes of `v` to `out`, whose slot 0 is sorted slot `lo`.
    #[inline(always)]
    pub fn add<T: std::ops::AddAssign>(&self, out: &mut [T], lo: usize, v: [T; LANES]) {
        for (o, x) in self.slots_in(out, lo).iter_mut().zip(v) {
            *o += x;
        }
    }
}

/// Lane vectors of x and y components as one vector per lane.
#[inline(always)]
pub fn vec2s(x: Lanes, y: Lanes) -> [Vec2; LANES] {
    let (x, y) = (x.to_array(), y.to_array());
    std::array::from_fn(|l| Vec2::new(x[l], y[l]))
}

/// Calls `f` for consecutive groups that cover slots `lo..hi`.
#[inline]
pub fn for_each_group(n: &Neighbourhood, lo: usize, hi: usize, mut f: impl FnMut(Group)) {
    let (nx, span) = (n.geo.dims[0], n.geo.max_span(SPAN));
    let mut i = lo;
    while i < hi {
        let cell = n.geo.cell_coords(n.pos[i]);
        let c = (cell[1] * nx + cell[0]) as usize;
        // The last cell the group may reach: up to `span − 1` more along the row.
        let reach = (span - 1).min(nx - 1 - cell[0]) as usize;
        let end = (n.start[c + reach + 1] as usize).min(hi).min(i + LANES);
        debug_assert!(end > i, "particle {i} is not in the cell its position maps to");
        let end = end.max(i + 1);
        let span = if end > n.start[c + 1] as usize { 2 } else { 1 };
        f(Group { first: i, len: end - i, cell, span });
        i = end;
    }
}

/// The lanes' mirror images across one combination of walls (see [`Walls`]).
#[derive(Debug, Clone, Copy)]
pub struct Images {
    /// Image positions. Lanes without this image sit far outside the domain, where every
    /// candidate is beyond the support and adds an exact zero.
    pub x: Lanes,
    /// See `x`.
    pub y: Lanes,
    /// −1 on each mirrored axis, +1 on the other.
    pub flip: Vec2,
    /// Cell columns and rows of the images that exist.
    cols: [i32; 2],
    rows: [i32; 2],
}

impl Images {
    /// Calls `f(first, last, shift)` for each run of candidates around the images.
    #[inline(always)]
    pub fn for_each_run(&self, n: &Neighbourhood, f: impl FnMut(usize, usize, Vec2)) {
        n.geo.for_each_block_run(self.cols, self.rows, n.start, f);
    }
}

/// Calls `f` for each combination of walls across which one of the first `len` lanes (at
/// positions `p`) has a mirror image, in the order in which [`Walls::for_each_image`] visits
/// them for one point: so each lane sums its images' terms in the same order as a one-point
/// gather.
#[inline(always)]
pub fn for_each_image(len: usize, p: &[Vec2; LANES], walls: &Walls, geo: &GridGeometry, mut f: impl FnMut(&Images)) {
    if !p[..len].iter().any(|&q| walls.near(q)) {
        return;
    }
    let far = -4.0 * (walls.size.x + walls.size.y + walls.reach);
    // Per axis, the coordinate of each lane as itself, mirrored at 0 and mirrored at the
    // far end, and whether the lane has that image.
    let axis = |on: bool, c: [f32; LANES], len: f32| {
        [
            (c, [true; LANES], 1.0),
            (c.map(|c| -c), c.map(|c| on && c < walls.reach), -1.0),
            (c.map(|c| 2.0 * len - c), c.map(|c| on && len - c < walls.reach), -1.0),
        ]
    };
    let xs = axis(walls.x, p.map(|q| q.x), walls.size.x);
    let ys = axis(walls.y, p.map(|q| q.y), walls.size.y);
    for (iy, (y, has_y, fy)) in ys.iter().enumerate() {
        for (ix, (x, has_x, fx)) in xs.iter().enumerate() {
            let has: [bool; LANES] = std::array::from_fn(|l| has_x[l] && has_y[l]);
            if (ix == 0 && iy == 0) || !has.contains(&true) {
                continue;
            }
            let (mut cols, mut rows) = ([i32::MAX, i32::MIN], [i32::MAX, i32::MIN]);
            for l in (0..LANES).filter(|&l| has[l]) {
                let [cx, cy] = geo.coords(Vec2::new(x[l], y[l]));
                cols = [cols[0].min(cx), cols[1].max(cx)];
                rows = [rows[0].min(cy), rows[1].max(cy)];
            }
            let at = |v: &[f32; LANES]| Lanes::new(std::array::from_fn(|l| if has[l] { v[l] } else { far }));
            f(&Images { x: at(x), y: at(y), flip: Vec2::new(*fx, *fy), cols, rows });
        }
    }
}

/// The parts of `slots` (sorted, disjoint ranges) that fall in `lo..hi`.
pub fn within(slots: &[Range<usize>], lo: usize, hi: usize) -> impl Iterator<Item = Range<usize>> + '_ {
    let first = slots.partition_point(|r| r.end <= lo);
    slots[first..].iter().take_while(move |r| r.start < hi).map(move |r| r.start.max(lo)..r.end.min(hi))
}

/// Lane positions split into x and y, shifted by a periodic image offset.
#[inline(always)]
pub fn shifted(p: &[Vec2; LANES], shift: Vec2) -> (Lanes, Lanes) {
    let x = Lanes::new(std::array::from_fn(|l| p[l].x));
    let y = Lanes::new(std::array::from_fn(|l| p[l].y));
    (x + Lanes::splat(shift.x), y + Lanes::splat(shift.y))
}

/// A random cloud of particles sorted by cell, some doubled up, with its walls: what the
/// lane-group passes are checked against the one-particle gathers on.
#[cfg(test)]
pub(crate) struct Cloud {
    pub geo: GridGeometry,
    pub sort: crate::sph::CellSort,
    pub pos: Vec<Vec2>,
    pub vol: Vec<f32>,
    pub walls: Walls,
    pub slots: Vec<Range<usize>>,
}

#[cfg(test)]
impl Cloud {
    pub fn n(&self) -> Neighbourhood<'_> {
        Neighbourhood { geo: &self.geo, start: &self.sort.start, pos: &self.pos }
    }
}

/// Clouds of `n` particles for kernels of `support`: periodic in x with walls in y, walled
/// all round, and periodic in x on a grid of three columns (where a group spans one cell).
#[cfg(test)]
pub(crate) fn clouds(n: usize, support: f32) -> Vec<Cloud> {
    use crate::sph::{AxisWrap, CellSort};
    let size = Vec2::new(1.3, 0.9);
    let cases =
        [(AxisWrap::Periodic, support, false), (AxisWrap::Clamp, support, true), (AxisWrap::Periodic, 0.4, false)];
    cases
        .into_iter()
        .map(|(wrap_x, cell, walls_x)| {
            let geo = GridGeometry::new(size, cell, [wrap_x, AxisWrap::Clamp]);
            let mut state = 7u32;
            let mut rnd = || {
                state = state.wrapping_mul(1664525).wrapping_add(1013904223);
                (state >> 8) as f32 / (1u32 << 24) as f32
            };
            let mut pos: Vec<Vec2> = (0..n).map(|_| Vec2::new(rnd() * size.x, rnd() * size.y)).collect();
            pos.extend_from_within(..n / 10);
            let vol: Vec<f32> = pos.iter().map(|_| 0.5 + rnd()).collect();
            let sort = CellSort::of(&geo, &pos);
            let pos = sort.perm.iter().map(|&k| pos[k as usize]).collect();
            let vol = sort.perm.iter().map(|&k| vol[k as usize]).collect();
            let walls = Walls { x: walls_x, y: true, size, reach: support };
            let mut slots = Vec::new();
            walls.slots(&geo, &sort.start, &mut slots);
            Cloud { geo, sort, pos, vol, walls, slots }
        })
        .collect()
}
