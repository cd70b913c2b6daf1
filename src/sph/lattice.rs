//! The seeding lattice and the particle-volume calibration that makes still water read its depth.

use glam::DVec2;

use super::kernel::KernelSet;

/// How seeding sites are arranged: the key `solver.lattice`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LatticeKind {
    /// Rows of sites along x, every other row shifted by half a step, rows `√3/2` of a step
    /// apart: every site has six nearest neighbours at one distance, a six-fold lattice where
    /// the square one is four-fold.
    Hex,
    /// Sites on a square grid: four nearest neighbours along the axes, the next four `√2`
    /// farther on the diagonals.
    Square,
}

impl LatticeKind {
    /// Every lattice, in the order help texts and the accuracy study list them (the default
    /// first).
    pub const ALL: [LatticeKind; 2] = [LatticeKind::Square, LatticeKind::Hex];
}

crate::keyword_names!(LatticeKind { Hex => "hex", Square => "square" });

/// What one axis of the domain does at its ends, as far as the lattice cares.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ends {
    /// Walls: particles there see their mirror images.
    Mirror,
    /// Periodic: the lattice must tile across the seam.
    Tile,
    /// Open: nothing beyond.
    Open,
}

/// A lattice of seeding sites over a domain: site `(i, j)` is
/// `origin + (i·step.x + (row j shifted) · shift, j·step.y)`, every other row shifted.
///
/// The steps are the requested ones stretched so that a whole number of them fits the domain:
/// then bodies that touch share one lattice (a seam has neither a gap nor doubled particles)
/// and a periodic axis tiles seamlessly. Walls must not make still water next to them read
/// less than its depth: the mirror image of the lattice across a wall must continue it.
///
/// * The square lattice puts its first and last sites half a step from the ends; its mirror
///   image across any wall is the lattice continued.
/// * A hex lattice has mirror lines only through its sites (along a row, or across the rows
///   through every other row's sites): a wall halfway between two rows would mirror a row onto
///   one with the same shift, which is not the lattice. So where an axis has walls, sites sit
///   on them, and those sites carry half a particle's volume ([`weight`](Self::weight)); with
///   its image, which falls on the same point, a wall site is then exactly one particle of the
///   continued lattice. Corners get no site: where both axes have walls, the rows on the walls
///   of y are shifted rows, whose sites keep half a step off the walls of x, so that no
///   particle is a quarter sitting on three images of itself. (Half particles on walls are
///   stable at rest along one walled axis; a basin walled on both flares up next to its
///   corners: see docs/validation.md.) Without walls the sites keep off the ends: a quarter
///   step along the rows (so that a periodic row tiles and the two shifts sit symmetrically),
///   half a step across them, with an even number of rows on a periodic axis so that the
///   shifts alternate across the seam.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lattice {
    /// Site `(0, 0)`, relative to the domain minimum.
    pub origin: DVec2,
    /// Site distance along a row (x) and between rows (y).
    pub step: DVec2,
    /// Along-row offset of the shifted rows: half a step on the hex lattice, 0 on the square
    /// one.
    pub shift: f64,
    /// Which rows are shifted: those with `(j + parity)` odd.
    pub parity: u64,
    /// Sites in unshifted and in shifted rows.
    pub row_len: [u64; 2],
    /// Rows.
    pub rows: u64,
    /// Whether the end sites of x (in unshifted rows) and of y lie on walls.
    on_walls: [bool; 2],
    /// The domain's extent: where the far walls' sites are.
    size: DVec2,
}

impl Lattice {
    /// The lattice of `kind` over a domain of extent `size` for a requested `spacing`, whose
    /// axes end as `ends` says.
    ///
    /// Both lattices hold one site per `spacing²` of area, so that a scene costs the same on
    /// either: the hex lattice's step along a row is `spacing · √(2/√3)` ≈ 1.075 · spacing.
    pub fn for_domain(kind: LatticeKind, size: DVec2, spacing: f64, ends: [Ends; 2]) -> Self {
        let n = |len: f64, step: f64| (len / step).round().max(1.0);
        match kind {
            LatticeKind::Square => {
                let (nx, ny) = (n(size.x, spacing), n(size.y, spacing));
                let step = DVec2::new(size.x / nx, size.y / ny);
                Lattice {
                    origin: step * 0.5,
                    step,
                    shift: 0.0,
                    parity: 0,
                    row_len: [nx as u64; 2],
                    rows: ny as u64,
                    on_walls: [false; 2],
                    size,
                }
            }
            LatticeKind::Hex => {
                let along = spacing * (2.0 / 3f64.sqrt()).sqrt();
                let across = along * 3f64.sqrt() / 2.0;
                let walls = [ends[0] == Ends::Mirror, ends[1] == Ends::Mirror];
                let nx = n(size.x, along);
                // A periodic y must alternate the shift across its seam; walls on both axes
                // must shift both rows on the walls of y, so that no site is in a corner.
                let ny = if ends[1] == Ends::Tile || walls == [true, true] {
                    (2.0 * (size.y / (2.0 * across)).round()).max(2.0)
                } else {
                    n(size.y, across)
                };
                let step = DVec2::new(size.x / nx, size.y / ny);
                let (nx, ny) = (nx as u64, ny as u64);
                Lattice {
                    origin: DVec2::new(
                        if walls[0] { 0.0 } else { 0.25 * step.x },
                        if walls[1] { 0.0 } else { 0.5 * step.y },
                    ),
                    step,
                    shift: 0.5 * step.x,
                    parity: (walls == [true, true]) as u64,
                    row_len: [nx + walls[0] as u64, nx],
                    rows: ny + walls[1] as u64,
                    on_walls: walls,
                    size,
                }
            }
        }
    }

    /// Site `(i, j)`, relative to the domain minimum. A site on a far wall is exactly at the
    /// domain's extent, not wherever `n · (size / n)` rounds to: a wall site a rounding error
    /// outside a body that ends at the wall would leave the wall without its half particles.
    pub fn site(&self, i: u64, j: u64) -> DVec2 {
        let p = self.origin
            + DVec2::new(i as f64 * self.step.x + self.shifted(j) as u64 as f64 * self.shift, j as f64 * self.step.y);
        let [far_x, far_y] = self.far_wall(i, j);
        DVec2::new(if far_x { self.size.x } else { p.x }, if far_y { self.size.y } else { p.y })
    }

    /// Whether row `j` is shifted along x.
    pub fn shifted(&self, j: u64) -> bool {
        (j + self.parity) % 2 == 1
    }

    /// Sites in row `j`.
    pub fn row_sites(&self, j: u64) -> u64 {
        self.row_len[self.shifted(j) as usize]
    }

    /// Whether site `(i, j)` lies on the near and on the far wall, of x and of y:
    /// `[[near x, far x], [near y, far y]]`. An axis with walls has at least two sites (or
    /// rows) from wall to wall, so no site is on both walls of one axis.
    fn on_wall(&self, i: u64, j: u64) -> [[bool; 2]; 2] {
        let (x, y) = (self.on_walls[0] && !self.shifted(j), self.on_walls[1]);
        [[x && i == 0, x && i + 1 == self.row_len[0]], [y && j == 0, y && j + 1 == self.rows]]
    }

    /// Whether site `(i, j)` lies on the far wall of x and of y.
    pub fn far_wall(&self, i: u64, j: u64) -> [bool; 2] {
        self.on_wall(i, j).map(|[_, far]| far)
    }

    /// The share of a full particle's volume site `(i, j)` carries: ½ on a wall, else 1 (see
    /// the type's documentation; no layout puts a site in a corner).
    pub fn weight(&self, i: u64, j: u64) -> f64 {
        self.on_wall(i, j).iter().map(|&[near, far]| if near || far { 0.5 } else { 1.0 }).product()
    }

    /// The rows with sites inside `lo.y ..= hi.y` (relative coordinates).
    pub fn rows_in(&self, lo: f64, hi: f64) -> std::ops::Range<u64> {
        span(lo, hi, self.origin.y, self.step.y, self.rows)
    }

    /// The sites of row `j` inside `lo ..= hi` along x (relative coordinates).
    pub fn row_range(&self, j: u64, lo: f64, hi: f64) -> std::ops::Range<u64> {
        let first = self.origin.x + self.shifted(j) as u64 as f64 * self.shift;
        span(lo, hi, first, self.step.x, self.row_sites(j))
    }

    /// At most how many sites lie in the box `[lo, hi]` (relative coordinates).
    pub fn sites_in_box(&self, lo: DVec2, hi: DVec2) -> f64 {
        let rows = self.rows_in(lo.y, hi.y);
        let widest = (0..2).map(|j| self.row_range(j, lo.x, hi.x)).map(|r| r.end - r.start).max().unwrap_or(0);
        (rows.end - rows.start) as f64 * widest as f64
    }

    /// `Σ_k W(|x_k − x_0|)` over the infinite lattice of these steps around one of its sites:
    /// the height a lattice of unit-volume particles reads at a site (the same at every site,
    /// the shift being exactly half a step or none).
    ///
    /// `V = depth · (area per site)` would assume this sum is one over that area; it is not
    /// (by percents, depending on the kernel, the smoothing ratio and the lattice; the unit
    /// test below bounds it within 30 %), so
    /// particle volumes are calibrated as `V = depth / kernel_sum` and a still body reads its
    /// own depth to float rounding.
    pub fn kernel_sum(&self, kernels: &KernelSet) -> f64 {
        lattice_sum(kernels, self.step, self.shift)
    }
}

/// The indices `k < n` with `lo ≤ first + k · step ≤ hi`, give or take a rounding error: a
/// site on the box's edge is the caller's to test (the shape decides), not the division's.
fn span(lo: f64, hi: f64, first: f64, step: f64, n: u64) -> std::ops::Range<u64> {
    const SLACK: f64 = 1e-9;
    let a = ((lo - first) / step - SLACK).ceil().max(0.0) as u64;
    let b = (((hi - first) / step + SLACK).floor() + 1.0).clamp(0.0, n as f64) as u64;
    a.min(b)..b
}

/// `Σ_(i,j) W(|(i·sx + (j odd)·shift, j·sy)|)` over an infinite lattice: see
/// [`Lattice::kernel_sum`]. A square lattice of `step` is `shift = 0`, as objects' virtual
/// particles use.
pub fn lattice_sum(kernels: &KernelSet, step: DVec2, shift: f64) -> f64 {
    let reach = |s: f64| (kernels.h as f64 / s).ceil() as i64 + 1;
    let (rx, ry) = (reach(step.x), reach(step.y));
    let mut sum = 0.0;
    for j in -ry..=ry {
        let offset = j.rem_euclid(2) as f64 * shift;
        for i in -rx - 1..=rx {
            let d = DVec2::new(i as f64 * step.x + offset, j as f64 * step.y);
            sum += kernels.w(d.length_squared() as f32) as f64;
        }
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sph::kernel::KernelChoice;

    const WALLS: [Ends; 2] = [Ends::Mirror, Ends::Mirror];

    #[test]
    fn the_square_lattice_fits_the_domain_and_halves_the_gap_at_the_ends() {
        let l = Lattice::for_domain(LatticeKind::Square, DVec2::new(1.0, 0.33), 0.1, WALLS);
        assert_eq!((l.row_len, l.rows), ([10, 10], 3));
        assert!((l.origin.x - 0.05).abs() < 1e-12 && (l.step.y - 0.11).abs() < 1e-12);
        let last = l.site(9, 2);
        assert!((1.0 - last.x - 0.05).abs() < 1e-12 && (0.33 - last.y - 0.055).abs() < 1e-12);
        assert_eq!((l.row_range(0, 0.2, 0.5), l.rows_in(0.0, 0.33)), (2..5, 0..3));
        assert_eq!(l.weight(0, 0), 1.0);
    }

    /// The hex lattice is near-equilateral, holds one site per `spacing²`, and puts sites on
    /// walls (with their shares) but none in a corner, and keeps off the other ends.
    #[test]
    fn the_hex_lattice_has_equal_neighbours_the_same_density_and_sites_on_walls() {
        let (size, s) = (DVec2::new(2.0, 1.0), 0.02);
        let l = Lattice::for_domain(LatticeKind::Hex, size, s, WALLS);
        let (a, b) = (l.step.x, (l.step.y.powi(2) + l.shift.powi(2)).sqrt());
        assert!((a / b - 1.0).abs() < 0.01, "nearest neighbours along and across rows: {a} vs {b}");
        let sites: u64 = (0..l.rows).map(|j| l.row_sites(j)).sum();
        assert!((sites as f64 * s * s / size.element_product() - 1.0).abs() < 0.05, "{sites} sites");
        // The rows on the walls of y are shifted, the rows between them alternate.
        assert!(l.shifted(0) && l.shifted(l.rows - 1) && !l.shifted(1), "{l:?}");
        assert_eq!((l.site(0, 0), l.site(0, 1).x), (DVec2::new(l.shift, 0.0), 0.0));
        assert_eq!((l.site(l.row_sites(1) - 1, 1).x, l.site(0, l.rows - 1).y), (size.x, size.y));
        assert_eq!((l.weight(0, 0), l.weight(0, 1), l.weight(1, 1), l.weight(3, 4)), (0.5, 0.5, 1.0, 1.0));
        let corner = |p: DVec2| (p.x == 0.0 || p.x == size.x) && (p.y == 0.0 || p.y == size.y);
        assert!((0..l.rows).all(|j| (0..l.row_sites(j)).all(|i| !corner(l.site(i, j)))), "a site in a corner");

        for ends in [[Ends::Tile, Ends::Tile], [Ends::Open, Ends::Open]] {
            let l = Lattice::for_domain(LatticeKind::Hex, size, s, ends);
            assert_eq!(l.row_len[0], l.row_len[1]);
            let (first, last) = (l.site(0, 0), l.site(l.row_sites(l.rows - 1) - 1, l.rows - 1));
            assert!(first.min_element() > 0.0 && last.x < size.x && last.y < size.y, "{ends:?}: {first} {last}");
            assert!((0..l.rows).all(|j| (0..l.row_len[0]).all(|i| l.weight(i, j) == 1.0)));
            if ends[1] == Ends::Tile {
                assert_eq!(l.rows % 2, 0, "rows alternate across a periodic seam");
            }
        }
    }

    /// What the walls rest on: with its shares, the hex lattice plus its mirror images across
    /// every wall is the infinite lattice, so each site reads the lattice sum.
    #[test]
    fn a_walled_hex_lattice_and_its_images_read_the_lattice_sum_everywhere() {
        let kernels = KernelSet::new(KernelChoice::Consistent, 0.08);
        let size = DVec2::new(0.5, 0.3);
        let l = Lattice::for_domain(LatticeKind::Hex, size, 0.02, WALLS);
        let sites: Vec<(DVec2, f64)> =
            (0..l.rows).flat_map(|j| (0..l.row_sites(j)).map(move |i| (l.site(i, j), l.weight(i, j)))).collect();
        let want = l.kernel_sum(&kernels);
        for &(p, _) in &sites {
            let mut sum = 0.0;
            for mx in [-1.0, 1.0, 3.0] {
                for my in [-1.0, 1.0, 3.0] {
                    // Images across x = 0 (−1), none (1), across x = size.x (3); likewise y.
                    let image = |q: DVec2| {
                        let m = |c: f64, len: f64, k: f64| {
                            if k == 1.0 {
                                c
                            } else if k < 0.0 {
                                -c
                            } else {
                                2.0 * len - c
                            }
                        };
                        DVec2::new(m(q.x, size.x, mx), m(q.y, size.y, my))
                    };
                    for &(q, w) in &sites {
                        sum += w * kernels.w((p - image(q)).length_squared() as f32) as f64;
                    }
                }
            }
            assert!((sum / want - 1.0).abs() < 1e-5, "site {p}: {sum} vs {want}");
        }
    }

    #[test]
    fn kernel_sum_is_not_one_over_the_area_per_site() {
        // The reason for calibration: the sum is measurably off for both kernel sets.
        for kind in LatticeKind::ALL {
            for choice in KernelChoice::ALL {
                let s = 0.02;
                let k = KernelSet::new(choice, (2.0 * s) as f32);
                let l = Lattice::for_domain(kind, DVec2::splat(1.0), s, WALLS);
                let ratio = l.kernel_sum(&k) * l.step.x * l.step.y;
                assert!((ratio - 1.0).abs() > 1e-3, "{kind} {choice:?}: {ratio}");
                assert!((ratio - 1.0).abs() < 0.3, "{kind} {choice:?}: {ratio}");
            }
        }
    }
}
