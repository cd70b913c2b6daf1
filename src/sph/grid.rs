//! Uniform neighbour grid and the counting sort that orders particles by cell.
//!
//! This is the CPU twin of the GPU sort, so its three phases stay separate and visible:
//! [`CellSort::count`] (a histogram of cell indices), [`CellSort::scan`] (an exclusive prefix
//! sum giving each cell's first slot) and [`CellSort::scatter`] (a stable scatter that yields
//! the permutation into cell order). The caller then gathers every particle array through the
//! permutation, so that the neighbour loops read memory in order.
//!
//! Cells are at least `H/REACH` wide, so every neighbour of a point lies in the
//! `(2·REACH+1)²` block of cells around it. `REACH = 1` (3×3 cells of `H`): a cell then holds
//! about four particles at `H/s = 2` and sixteen at the default `H/s = 4`, which the lane
//! groups of the hot passes fill (see `solver::cpu::groups`). `REACH = 2` tests ~30 % fewer
//! candidates but leaves about one particle per cell at `H/s = 2`, and measured slower there
//! once the passes ran in lanes (not measured at `H/s = 4`).

use glam::Vec2;

/// Cells of the neighbour block on each side of a point's own cell.
pub const REACH: i32 = 1;

/// Most cells a neighbour grid may have. Its arrays take 8 bytes a cell on the CPU (counts
/// and first slots) and are rebuilt every step, so a scene's grid must be bounded however
/// large its domain: 2²⁴ cells (128 MB) is about 64 times what four million particles that
/// fill their domain need at the default `H/s = 4` (cells of `H`, sixteen particles each), 16
/// times at `H/s = 2`. Scene validation refuses larger grids.
pub const MAX_GRID_CELLS: u64 = 1 << 24;

/// Farthest cell coordinate [`GridGeometry::coords`] gives, 2²⁹: beyond every grid (scene
/// validation keeps a side under 2²⁵ cells), so a point there has no neighbours, and far enough
/// inside `i32` that a block around it (± `REACH`, a group's span, the difference of two such
/// coordinates) cannot overflow.
pub const FAR: f32 = (1u32 << 29) as f32;

/// How the grid treats one axis at its ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AxisWrap {
    /// Cells beyond the ends do not exist.
    Clamp,
    /// The axis is periodic: cell `-1` is cell `n - 1`, seen shifted by the domain length.
    Periodic,
}

/// The geometry of a uniform grid over `[0, size)` (positions are stored relative to the
/// domain's minimum corner).
#[derive(Debug, Clone, PartialEq)]
pub struct GridGeometry {
    /// Domain extent, m.
    pub size: Vec2,
    /// Cell counts along x and y.
    pub dims: [i32; 2],
    /// Cell extent (`size / dims`), each component at least `support / REACH`.
    pub cell: Vec2,
    inv_cell: Vec2,
    /// Wrapping per axis.
    pub wrap: [AxisWrap; 2],
}

impl GridGeometry {
    /// A grid over `[0, size)` with cells no smaller than `support / REACH`.
    ///
    /// A periodic axis needs at least `2·REACH + 1` cells, or the block would visit one cell
    /// twice; scene validation (periodic axes at least 3 H long) guarantees 6.
    pub fn new(size: Vec2, support: f32, wrap: [AxisWrap; 2]) -> Self {
        let n = |len: f32| ((len * REACH as f32 / support).floor() as i32).max(1);
        let dims = [n(size.x), n(size.y)];
        debug_assert!(
            dims[0] as f64 * dims[1] as f64 <= 2.0 * MAX_GRID_CELLS as f64,
            "scene validation bounds the grid (cells_for)"
        );
        let cell = Vec2::new(size.x / dims[0] as f32, size.y / dims[1] as f32);
        GridGeometry { size, dims, cell, inv_cell: cell.recip(), wrap }
    }

    /// Cells of a grid over `size` with cells no smaller than `support / REACH`, in f64 so
    /// that no domain overflows it: what [`new`](Self::new) would make, to within rounding.
    pub fn cells_for(size: [f64; 2], support: f64) -> f64 {
        size.iter().map(|len| (len * REACH as f64 / support).floor().max(1.0)).product()
    }

    /// Number of live cells (the dead cell has this index).
    pub fn cell_count(&self) -> usize {
        (self.dims[0] * self.dims[1]) as usize
    }

    /// Unclamped integer cell coordinates of a point (may lie outside the grid), held within
    /// ±[`FAR`]: a point far off a walled axis (a raster cell centre of a 1e308 m cell, which
    /// is infinite in f32) would otherwise saturate to `i32::MAX`, and the block around it
    /// overflow. NaN stays 0, as the cast makes it.
    #[inline]
    pub fn coords(&self, p: Vec2) -> [i32; 2] {
        let c = p * self.inv_cell;
        [c.x.clamp(-FAR, FAR).floor() as i32, c.y.clamp(-FAR, FAR).floor() as i32]
    }

    /// Cell coordinates of a point inside the domain, clamped into the grid so that a point
    /// exactly on the upper edge lands in the last cell.
    #[inline]
    pub fn cell_coords(&self, p: Vec2) -> [i32; 2] {
        let [cx, cy] = self.coords(p);
        [cx.clamp(0, self.dims[0] - 1), cy.clamp(0, self.dims[1] - 1)]
    }

    /// Cell index of a point inside the domain (see [`cell_coords`](Self::cell_coords)).
    #[inline]
    pub fn cell_of(&self, p: Vec2) -> u32 {
        let [cx, cy] = self.cell_coords(p);
        (cy * self.dims[0] + cx) as u32
    }

    /// Cells on each side of a point's own cell that hold every point within `radius` of it:
    /// `⌈radius / cell⌉` per axis, at least 1 (the block of [`REACH`]). A radius within 1e-5
    /// of a cell above a whole number of cells counts as that number, so that one computed as
    /// `k` cells (a cap fitted to the grid) is not rounded up to `k + 1`; what lies in that
    /// sliver is at the last 1e-5 of every kernel's support, where each is at most 1e-10 of its
    /// peak.
    #[inline]
    pub fn cells_within(&self, radius: f32) -> [i32; 2] {
        let k = |inv: f32| ((radius * inv - 1e-5).clamp(1.0, FAR).ceil()) as i32;
        [k(self.inv_cell.x), k(self.inv_cell.y)]
    }

    /// How many adjacent cells of one row a block may be centred on: the block is then
    /// `span + 2·REACH` cells wide, which a periodic x axis must not wrap onto itself.
    pub fn max_span(&self, span: i32) -> i32 {
        match self.wrap[0] {
            AxisWrap::Clamp => span,
            AxisWrap::Periodic => span.min(self.dims[0] - 2 * REACH).max(1),
        }
    }

    /// Calls `f(first, last, shift)` for each run of cells in the block around `p`, where
    /// particles `first..last` (in cell order, indices into `start`) are candidates and `shift`
    /// is what to add to `p − x_j` to get the minimum-image displacement on periodic axes.
    #[inline]
    pub fn for_each_neighbor_run(&self, p: Vec2, start: &[u32], f: impl FnMut(usize, usize, Vec2)) {
        let [cx, cy] = self.coords(p);
        self.for_each_block_run([cx, cx], [cy, cy], start, f);
    }

    /// [`for_each_neighbor_run`](Self::for_each_neighbor_run) for every point of the cells
    /// with columns `cols[0] ..= cols[1]` and rows `rows[0] ..= rows[1]` at once (unclamped
    /// coordinates, as [`coords`](Self::coords) gives them): the block of columns
    /// `cols[0] − REACH ..= cols[1] + REACH` and rows `rows[0] − REACH ..= rows[1] + REACH`,
    /// visited row by row and, within a row, by ascending column, so that the candidates of
    /// each point come in the same order as from its own block. On a periodic x axis the
    /// block must not wrap onto itself ([`max_span`](Self::max_span)).
    ///
    /// A row of the block that needs no wrap is one contiguous run, so most calls make one
    /// loop over consecutive memory per row.
    #[inline]
    pub fn for_each_block_run(
        &self,
        cols: [i32; 2],
        rows: [i32; 2],
        start: &[u32],
        mut f: impl FnMut(usize, usize, Vec2),
    ) {
        let [nx, ny] = self.dims;
        let (lo, hi) = (cols[0] - REACH, cols[1] + REACH);
        debug_assert!(
            self.wrap[0] == AxisWrap::Clamp || hi - lo < nx,
            "a block of columns {lo}..={hi} wraps onto itself"
        );
        for r in rows[0] - REACH..=rows[1] + REACH {
            let Some((row, shift_y)) = wrap_index(r, ny, self.wrap[1], self.size.y) else {
                continue;
            };
            let base = row * nx;
            if lo >= 0 && hi < nx {
                let first = start[(base + lo) as usize] as usize;
                let last = start[(base + hi + 1) as usize] as usize;
                f(first, last, Vec2::new(0.0, shift_y));
                continue;
            }
            for col in lo..=hi {
                let Some((col, shift_x)) = wrap_index(col, nx, self.wrap[0], self.size.x) else {
                    continue;
                };
                let c = (base + col) as usize;
                f(start[c] as usize, start[c + 1] as usize, Vec2::new(shift_x, shift_y));
            }
        }
    }
}

/// Maps a possibly out-of-range cell coordinate onto the grid: `None` where the axis is
/// clamped, otherwise the wrapped coordinate and the displacement shift it implies.
#[inline]
fn wrap_index(c: i32, n: i32, wrap: AxisWrap, len: f32) -> Option<(i32, f32)> {
    if (0..n).contains(&c) {
        return Some((c, 0.0));
    }
    match wrap {
        AxisWrap::Clamp => None,
        // A neighbour cell at -1 is cell n-1, whose particles sit at x_j ≈ len; the true image
        // is x_j - len, so p - image = p - x_j + len.
        AxisWrap::Periodic if c < 0 => Some((c + n, len)),
        AxisWrap::Periodic => Some((c - n, -len)),
    }
}

/// Scratch state of the counting sort, reused from step to step.
#[derive(Debug, Default, Clone)]
pub struct CellSort {
    /// Cell index of each particle in its current order (`cell_count` marks a dead particle).
    pub cell_of: Vec<u32>,
    /// Particles per cell, then (after [`scan`](Self::scan)) the running offsets of the scatter.
    counts: Vec<u32>,
    /// Exclusive prefix sum of the counts: cell `c` holds sorted slots `start[c]..start[c+1]`;
    /// `start[cell_count]` is the number of live particles.
    pub start: Vec<u32>,
    /// `perm[k]` is the old index of the particle that goes to sorted slot `k`.
    pub perm: Vec<u32>,
}

impl CellSort {
    /// Fills `cell_of` for `pos`: the cell of each point that `keep` accepts, the dead cell
    /// (`geo.cell_count()`) for the rest, which the sort then moves to the end.
    pub fn assign(&mut self, geo: &GridGeometry, pos: &[Vec2], keep: impl Fn(Vec2) -> bool + Sync) {
        use rayon::prelude::*;
        let dead = geo.cell_count() as u32;
        pos.par_iter()
            .with_min_len(4096)
            .map(|&x| if keep(x) { geo.cell_of(x) } else { dead })
            .collect_into_vec(&mut self.cell_of);
    }

    /// Phase 1: histogram of the cell indices in `cell_of` over `cells` live cells plus the
    /// dead cell.
    pub fn count(&mut self, cells: usize) {
        self.counts.clear();
        self.counts.resize(cells + 1, 0);
        for &c in &self.cell_of {
            self.counts[c as usize] += 1;
        }
    }

    /// Phase 2: exclusive prefix sum of the counts into `start` (length `cells + 2`).
    pub fn scan(&mut self) {
        self.start.clear();
        self.start.reserve(self.counts.len() + 1);
        let mut sum = 0u32;
        for &n in &self.counts {
            self.start.push(sum);
            sum += n;
        }
        self.start.push(sum);
    }

    /// Phase 3: stable scatter. Particle order within a cell is the order before the sort, so
    /// the result depends only on the input, never on timing or thread count.
    pub fn scatter(&mut self) {
        let n = self.cell_of.len();
        self.perm.clear();
        self.perm.resize(n, 0);
        // Reuse `counts` as the running write offset of each cell.
        let cells = self.counts.len();
        self.counts.copy_from_slice(&self.start[..cells]);
        for (i, &c) in self.cell_of.iter().enumerate() {
            let slot = &mut self.counts[c as usize];
            self.perm[*slot as usize] = i as u32;
            *slot += 1;
        }
    }

    /// All three phases for `pos`, every point kept: the sorted order tests start from.
    #[cfg(test)]
    pub(crate) fn of(geo: &GridGeometry, pos: &[Vec2]) -> CellSort {
        let mut sort = CellSort::default();
        sort.assign(geo, pos, |_| true);
        sort.count(geo.cell_count());
        sort.scan();
        sort.scatter();
        sort
    }

    /// Number of live (not dead) particles after the scan.
    pub fn live(&self) -> usize {
        self.start[self.start.len() - 2] as usize
    }
}

/// Gathers `data` through `perm` into `scratch` and swaps, keeping both allocations.
pub fn permute<T: Copy + Send + Sync>(data: &mut Vec<T>, scratch: &mut Vec<T>, perm: &[u32]) {
    use rayon::prelude::*;
    scratch.clear();
    scratch.reserve(perm.len());
    perm.par_iter().map(|&k| data[k as usize]).collect_into_vec(scratch);
    std::mem::swap(data, scratch);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sorted(cells: &[u32], n_cells: usize) -> CellSort {
        let mut s = CellSort { cell_of: cells.to_vec(), ..Default::default() };
        s.count(n_cells);
        s.scan();
        s.scatter();
        s
    }

    #[test]
    fn counting_sort_is_stable_and_groups_cells() {
        let cells = [3u32, 1, 3, 0, 4, 1, 3];
        let s = sorted(&cells, 4); // cell 4 is the dead cell
        assert_eq!(s.start, vec![0, 1, 3, 3, 6, 7]);
        assert_eq!(s.perm, vec![3, 1, 5, 0, 2, 6, 4]);
        assert_eq!(s.live(), 6);
    }

    #[test]
    fn counting_sort_handles_empty_single_and_one_full_cell() {
        let s = sorted(&[], 5);
        assert_eq!(s.start, vec![0; 7]);
        assert!(s.perm.is_empty());
        let s = sorted(&[2], 5);
        assert_eq!(s.start, vec![0, 0, 0, 1, 1, 1, 1]);
        let all = vec![1u32; 1001];
        let s = sorted(&all, 3);
        assert_eq!(s.start, vec![0, 0, 1001, 1001, 1001]);
        assert_eq!(s.perm, (0..1001).collect::<Vec<u32>>());
    }

    #[test]
    fn points_far_off_the_grid_have_no_neighbours_and_overflow_nothing() {
        let geo = GridGeometry::new(Vec2::new(1.0, 0.5), 0.1, [AxisWrap::Clamp, AxisWrap::Clamp]);
        let start = vec![0u32; geo.cell_count() + 2];
        for far in [f32::INFINITY, f32::NEG_INFINITY, f32::MAX, f32::MIN, 1e30, -1e30, 1e10] {
            for p in [Vec2::new(far, 0.2), Vec2::new(0.2, far), Vec2::splat(far)] {
                let [cx, cy] = geo.coords(p);
                assert!(cx.abs() <= FAR as i32 && cy.abs() <= FAR as i32, "{p}: {cx}, {cy}");
                // Before the coordinates were held within ±FAR, an infinite point's block
                // overflowed `i32::MAX + REACH` here.
                geo.for_each_neighbor_run(p, &start, |a, b, _| panic!("{p}: a run {a}..{b} far off the grid"));
                geo.for_each_block_run([cx, cx + 3], [cy, cy], &start, |_, _, _| panic!("{p}: a block run"));
            }
        }
        assert_eq!(geo.coords(Vec2::NAN), [0, 0], "NaN keeps the cast's 0");
    }

    #[test]
    fn neighbour_runs_cover_every_point_within_support_once() {
        // Brute force against the grid on a periodic x, clamped y domain.
        let size = Vec2::new(1.0, 0.7);
        let support = 0.15;
        let geo = GridGeometry::new(size, support, [AxisWrap::Periodic, AxisWrap::Clamp]);
        assert!(geo.cell.x * REACH as f32 >= support && geo.cell.y * REACH as f32 >= support);
        let mut pts = Vec::new();
        let mut state = 12345u32;
        let mut rnd = || {
            state = state.wrapping_mul(1664525).wrapping_add(1013904223);
            (state >> 8) as f32 / (1u32 << 24) as f32
        };
        for _ in 0..400 {
            pts.push(Vec2::new(rnd() * size.x, rnd() * size.y));
        }
        let mut s = CellSort { cell_of: pts.iter().map(|&p| geo.cell_of(p)).collect(), ..Default::default() };
        s.count(geo.cell_count());
        s.scan();
        s.scatter();
        let sorted: Vec<Vec2> = s.perm.iter().map(|&k| pts[k as usize]).collect();
        for &p in &sorted {
            let mut found = Vec::new();
            geo.for_each_neighbor_run(p, &s.start, |a, b, shift| {
                for (j, &q) in sorted.iter().enumerate().take(b).skip(a) {
                    if (p - q + shift).length_squared() < support * support {
                        found.push(j);
                    }
                }
            });
            let mut brute = Vec::new();
            for (j, &q) in sorted.iter().enumerate() {
                let mut d = p - q;
                d.x -= size.x * (d.x / size.x).round();
                if d.length_squared() < support * support {
                    brute.push(j);
                }
            }
            found.sort();
            assert_eq!(found, brute);
        }
    }
}
