//! The CPU raster in lane groups: eq. (13) at cell centres, `H(x) = Σ_j V_j W(x − x_j)`
//! with wall images (the deterministic form of the paper's kernel-sprite splatting,
//! sect. 4.5).
//!
//! Up to [`LANES`] consecutive cells of one raster row share one block of candidate
//! particles, loaded once and evaluated against all the lanes, as the particle passes do
//! (see [`super::groups`]). A candidate beyond a lane's support adds an exact zero, so each
//! lane sums the same nonzero terms in the same order as the one-point gather
//! [`field::raster::height_at`](crate::field::raster::height_at) that `SampleHeights` uses:
//! the two agree bit for bit (tested). A group ends where its cells would fall in more than
//! [`MAX_COLUMNS`] grid columns, or where a periodic axis wraps the row around.

use glam::{DVec2, Vec2};
use rayon::prelude::*;

use super::groups::{for_each_image, shifted, Lanes, LANES};
use crate::field::raster::{cell_centre, cell_frame, height_at, normalized, Support};
use crate::field::RasterSpec;
use crate::par::Leaves;
use crate::scene::RasterMode;
use crate::sph::{Neighbourhood, PairKernel, Walls};

/// Most grid columns the cells of one group may fall in: a group's block is this plus two
/// columns wide, so wider groups (cells coarser than the grid) would load more candidates
/// than they share.
const MAX_COLUMNS: i32 = 4;

/// Rasters `spec` with each particle's own smoothing length (an adaptive one), one cell at a
/// time through the point gather that `SampleHeights` reads, rows in parallel.
#[allow(clippy::too_many_arguments)] // raster_into's inputs
pub fn raster_per_particle(
    n: &Neighbourhood,
    vol: &[f32],
    h: &[f32],
    k: &Support,
    walls: &Walls,
    origin: DVec2,
    spec: &RasterSpec,
    out: &mut [f32],
) {
    assert_eq!(out.len(), spec.nx * spec.ny, "raster_per_particle: wrong length");
    if spec.nx == 0 {
        return;
    }
    let frame = cell_frame(spec, origin);
    out.par_chunks_mut(spec.nx).enumerate().leaves().for_each(|(j, row)| {
        for (i, o) in row.iter_mut().enumerate() {
            *o = height_at(n, vol, h, k, walls, cell_centre(n, frame, i, j), spec.mode);
        }
    });
}

/// Rasters `spec` from the water particles (sorted into `n`) into `out` (`nx · ny`,
/// row-major). Wall images count, so still water reads its depth up to the wall; points
/// outside the domain read 0 beyond the kernel's reach (periodic axes wrap).
#[allow(clippy::too_many_arguments)] // the particles, the kernels, the walls and the request
pub fn raster_into<K: PairKernel>(
    n: &Neighbourhood,
    vol: &[f32],
    h: &[f32],
    k: &K,
    walls: &Walls,
    origin: DVec2,
    spec: &RasterSpec,
    out: &mut [f32],
) {
    assert_eq!(out.len(), spec.nx * spec.ny, "raster_into: wrong length");
    if spec.nx == 0 {
        return;
    }
    let frame = cell_frame(spec, origin);
    let columns = n.geo.max_span(MAX_COLUMNS);
    out.par_chunks_mut(spec.nx).enumerate().leaves().for_each(|(j, row)| {
        let mut i = 0;
        while i < row.len() {
            let first = cell_centre(n, frame, i, j);
            let [c0, cy] = n.geo.coords(first);
            let (mut p, mut len, mut c1) = ([first; LANES], 1, c0);
            while len < LANES && i + len < row.len() {
                let q = cell_centre(n, frame, i + len, j);
                let [c, _] = n.geo.coords(q);
                if c < c1 || c - c0 >= columns {
                    break;
                }
                (p[len], c1) = (q, c);
                len += 1;
            }
            let cells = &mut row[i..i + len];
            match spec.mode {
                RasterMode::Sum => group::<K, false>(n, vol, h, k, walls, &p, [c0, c1, cy], cells),
                RasterMode::Normalized => group::<K, true>(n, vol, h, k, walls, &p, [c0, c1, cy], cells),
            }
            i += len;
        }
    });
}

/// One group: the cells at `p` (the first `out.len()` lanes), whose grid columns are
/// `c0..=c1` of row `cy`.
#[allow(clippy::too_many_arguments)] // raster_into's inputs plus the group
#[inline(always)]
fn group<K: PairKernel, const NORMALIZED: bool>(
    n: &Neighbourhood,
    vol: &[f32],
    h: &[f32],
    k: &K,
    walls: &Walls,
    p: &[Vec2; LANES],
    [c0, c1, cy]: [i32; 3],
    out: &mut [f32],
) {
    let (mut sum, mut weight) = (Lanes::splat(0.0), Lanes::splat(0.0));
    let mut gather = |qx: Lanes, qy: Lanes, a: usize, b: usize| {
        for ((x, &v), &hj) in n.pos[a..b].iter().zip(&vol[a..b]).zip(&h[a..b]) {
            let (dx, dy) = (qx - Lanes::splat(x.x), qy - Lanes::splat(x.y));
            let w = Lanes::splat(v) * k.w(dx * dx + dy * dy);
            sum += w;
            if NORMALIZED {
                weight += w / Lanes::splat(hj);
            }
        }
    };
    n.geo.for_each_block_run([c0, c1], [cy, cy], n.start, |a, b, shift| {
        let (qx, qy) = shifted(p, shift);
        gather(qx, qy, a, b);
    });
    for_each_image(out.len(), p, walls, n.geo, |m| {
        m.for_each_run(n, |a, b, shift| gather(m.x + Lanes::splat(shift.x), m.y + Lanes::splat(shift.y), a, b));
    });
    let (sum, weight) = (sum.to_array(), weight.to_array());
    for (l, o) in out.iter_mut().enumerate() {
        *o = if NORMALIZED { normalized(sum[l], weight[l]) } else { sum[l] };
    }
}

#[cfg(test)]
mod tests {
    use super::super::groups::clouds;
    use super::*;
    use crate::field::raster::{height_at, Support};
    use crate::sph::{KernelChoice, KernelSet};

    #[test]
    fn grouped_rasters_equal_the_one_point_gathers_bit_for_bit() {
        for choice in [KernelChoice::Paper, KernelChoice::Consistent] {
            let set = KernelSet::new(choice, 0.1);
            for (case, c) in clouds(1500, set.h).iter().enumerate() {
                let n = c.n();
                let h: Vec<f32> = (0..c.pos.len()).map(|i| 0.3 + (i % 7) as f32 * 0.1).collect();
                // Cells much finer than the grid (many lanes per column), about as fine, and
                // coarser (one lane per column, groups cut at MAX_COLUMNS); corners inside,
                // outside and overhanging the domain, so rows wrap and points lie outside.
                let specs = [(0.013, DVec2::new(0.0, 0.0), 100, 69), (0.09, DVec2::new(-0.2, 0.05), 19, 11)]
                    .into_iter()
                    .chain([(0.31, DVec2::new(0.4, -0.1), 7, 4), (0.05, DVec2::new(0.3, 0.2), 30, 17)]);
                for (cell, at, nx, ny) in specs {
                    for mode in [RasterMode::Sum, RasterMode::Normalized] {
                        let origin = DVec2::new(10.0, -3.0);
                        let spec = RasterSpec { origin: origin + at, cell, nx, ny, mode, height: Default::default() };
                        let mut out = vec![f32::NAN; nx * ny];
                        crate::with_kernels!(set, k => raster_into(&n, &c.vol, &h, &k, &c.walls, origin, &spec, &mut out));
                        let frame = cell_frame(&spec, origin);
                        for (idx, got) in out.iter().enumerate() {
                            let p = cell_centre(&n, frame, idx % nx, idx / nx);
                            let want = height_at(&n, &c.vol, &h, &Support::Fixed(set), &c.walls, p, mode);
                            assert_eq!(
                                got.to_bits(),
                                want.to_bits(),
                                "{choice:?} case {case} cell {cell} {mode:?} #{idx}"
                            );
                        }
                        assert!(out.iter().any(|&v| v > 0.0), "case {case} cell {cell}: an empty raster tests nothing");
                    }
                }
            }
        }
    }
}
