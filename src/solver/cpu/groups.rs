//! Lane groups: the hot passes process up to [`LANES`] particles of one cell together.
//!
//! Particles of one cell share every candidate neighbour, so a group loads each candidate
//! once and evaluates it against all its lanes in a fixed-width inner loop that the compiler
//! turns into SIMD. Kernels are evaluated branch-free (zero beyond the support by clamping),
//! so a candidate outside the support adds an exact zero: each lane's sum runs over the same
//! candidates in the same order as a one-particle gather, and the result is bit-identical to
//! it (tested) and to any thread count.

use glam::Vec2;

use crate::sph::{F32x4, Neighbourhood};

/// Particles per group: four f32 lanes fill one SSE register, the x86-64 baseline.
pub const LANES: usize = 4;

/// Particles per parallel task. Fixed, so the grouping never depends on the thread count.
pub const CHUNK: usize = 256;

/// Calls `f(first, len)` for consecutive groups that cover slots `lo..hi`, each of at most
/// [`LANES`] particles and never straddling a cell.
#[inline]
pub fn for_each_group(n: &Neighbourhood, lo: usize, hi: usize, mut f: impl FnMut(usize, usize)) {
    let mut i = lo;
    while i < hi {
        let c = n.geo.cell_of(n.pos[i]) as usize;
        let end = (n.start[c + 1] as usize).min(hi).min(i + LANES);
        debug_assert!(end > i, "particle {i} is not in the cell its position maps to");
        let end = end.max(i + 1);
        f(i, end - i);
        i = end;
    }
}

/// `values[first + l]` for each lane, repeating the last particle in unused lanes (whose
/// results are dropped).
#[inline(always)]
pub fn lanes<T: Copy>(values: &[T], first: usize, len: usize) -> [T; LANES] {
    std::array::from_fn(|l| values[first + l.min(len - 1)])
}

/// Lane positions split into x and y, shifted by a periodic image offset.
#[inline(always)]
pub fn shifted(p: &[Vec2; LANES], shift: Vec2) -> (F32x4, F32x4) {
    let x = F32x4::new(std::array::from_fn(|l| p[l].x));
    let y = F32x4::new(std::array::from_fn(|l| p[l].y));
    (x + F32x4::splat(shift.x), y + F32x4::splat(shift.y))
}

/// A random cloud sorted by cell on a periodic-x grid, some particles doubled up: what the
/// lane-group passes are checked against the one-particle gather on.
#[cfg(test)]
pub(crate) fn cloud(n: usize, support: f32) -> (crate::sph::GridGeometry, crate::sph::CellSort, Vec<Vec2>, Vec<f32>) {
    use crate::sph::{AxisWrap, CellSort, GridGeometry};
    let geo = GridGeometry::new(Vec2::new(1.3, 0.9), support, [AxisWrap::Periodic, AxisWrap::Clamp]);
    let mut state = 7u32;
    let mut rnd = || {
        state = state.wrapping_mul(1664525).wrapping_add(1013904223);
        (state >> 8) as f32 / (1u32 << 24) as f32
    };
    let mut pos: Vec<Vec2> = (0..n).map(|_| Vec2::new(rnd() * 1.3, rnd() * 0.9)).collect();
    pos.extend_from_within(..n / 10);
    let vol: Vec<f32> = pos.iter().map(|_| 0.5 + rnd()).collect();
    let mut sort = CellSort::default();
    sort.assign(&geo, &pos, |_| true);
    sort.count(geo.cell_count());
    sort.scan();
    sort.scatter();
    let pos = sort.perm.iter().map(|&k| pos[k as usize]).collect();
    let vol = sort.perm.iter().map(|&k| vol[k as usize]).collect();
    (geo, sort, pos, vol)
}
