//! The CPU raster: `H(x) = Σ_j V_j W(x − x_j)` at each cell centre, gathered over the
//! neighbour grid (the deterministic form of the paper's kernel-sprite splatting, sect. 4.5).

use glam::{DVec2, Vec2};
use rayon::prelude::*;

use super::RasterSpec;
use crate::scene::RasterMode;
use crate::sph::{AxisWrap, KernelSet, Neighbourhood, Walls};

/// Rasters `spec` from water particles in cell order into `out` (`nx · ny`, row-major). Wall
/// images count, so still water reads its depth up to the wall; points outside the domain read
/// 0 (periodic axes wrap).
#[allow(clippy::too_many_arguments)] // the particles, the kernels, the walls and the request
pub fn raster_into(
    n: &Neighbourhood,
    vol: &[f32],
    h: &[f32],
    k: &KernelSet,
    walls: &Walls,
    origin: DVec2,
    spec: &RasterSpec,
    out: &mut [f32],
) {
    assert_eq!(out.len(), spec.nx * spec.ny, "raster_into: wrong length");
    if spec.nx == 0 {
        return;
    }
    // Cell centres in f32, relative to the domain, exactly as shaders/raster.wgsl forms them.
    let (o, cell) = ((spec.origin - origin).as_vec2(), spec.cell as f32);
    out.par_chunks_mut(spec.nx).enumerate().for_each(|(j, row)| {
        for (i, out) in row.iter_mut().enumerate() {
            let p = wrap(n, o + (Vec2::new(i as f32, j as f32) + 0.5) * cell);
            *out = cell_height(n, vol, h, k, walls, p, spec.mode);
        }
    });
}

/// Water height and velocity at one point, what gameplay code asks the water for.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct PointSample {
    /// `Σ V_j W(x − x_j)` with wall images, exactly as the raster's plain sum reads it, m.
    pub height: f32,
    /// Kernel-weighted mean velocity `Σ V_j u_j W / Σ V_j W` (0 where dry), m/s.
    pub velocity: Vec2,
}

/// Samples world points from water particles in cell order.
#[allow(clippy::too_many_arguments)] // the raster's inputs plus velocities and the points
pub fn sample(
    n: &Neighbourhood,
    vol: &[f32],
    h: &[f32],
    vel: &[Vec2],
    k: &KernelSet,
    walls: &Walls,
    origin: DVec2,
    points: &[DVec2],
) -> Vec<PointSample> {
    points
        .par_iter()
        .map(|&x| {
            let p = wrap(n, (x - origin).as_vec2());
            let height = cell_height(n, vol, h, k, walls, p, RasterMode::Sum);
            let (mut weight, mut momentum) = (0.0f32, Vec2::ZERO);
            n.for_each(p, k.h2, |j, _, r2| {
                let w = vol[j] * k.w(r2);
                weight += w;
                momentum += w * vel[j];
            });
            let velocity = if weight > 0.0 { momentum / weight } else { Vec2::ZERO };
            PointSample { height, velocity }
        })
        .collect()
}

/// `p` moved into the domain along periodic axes.
#[inline]
fn wrap(n: &Neighbourhood, mut p: Vec2) -> Vec2 {
    for axis in 0..2 {
        if n.geo.wrap[axis] == AxisWrap::Periodic {
            let len = n.geo.size[axis];
            p[axis] -= len * (p[axis] / len).floor();
        }
    }
    p
}

#[inline]
fn cell_height(
    n: &Neighbourhood,
    vol: &[f32],
    h: &[f32],
    k: &KernelSet,
    walls: &Walls,
    p: Vec2,
    mode: RasterMode,
) -> f32 {
    let (mut sum, mut weight) = (0.0f32, 0.0f32);
    let mut gather = |q: Vec2| {
        n.for_each(q, k.h2, |j, _, r2| {
            let w = vol[j] * k.w(r2);
            sum += w;
            if mode == RasterMode::Normalized {
                weight += w / h[j];
            }
        })
    };
    gather(p);
    if walls.near(p) {
        walls.for_each_image(p, |m, _| gather(m));
    }
    match mode {
        RasterMode::Sum => sum,
        RasterMode::Normalized => {
            // Blend from the plain sum (dry edge, weight ≤ ¼) to the Shepard ratio (weight ≥ ¾).
            let t = ((weight - 0.25) * 2.0).clamp(0.0, 1.0);
            let t = t * t * (3.0 - 2.0 * t);
            if t > 0.0 {
                t * sum / weight + (1.0 - t) * sum
            } else {
                sum
            }
        }
    }
}
