//! Heights at points: `H(x) = Σ_j V_j W(x − x_j)` gathered over the neighbour grid (the
//! deterministic form of the paper's kernel-sprite splatting, sect. 4.5), one point at a
//! time. The CPU backend rasters whole rows in lane groups (`solver::cpu::raster`) with the
//! same sums in the same order; this is the reference it is tested against, and what
//! `SampleHeights` reads.

use crate::terrain::Bed;
use glam::{DVec2, Vec2};
use rayon::prelude::*;

use super::RasterSpec;
use crate::scene::RasterMode;
use crate::sph::{AxisWrap, KernelChoice, KernelSet, Neighbourhood, Walls};

/// The kernels a raster or a sample reads the particles with.
#[derive(Debug, Clone, Copy)]
pub enum Support<'a> {
    /// One smoothing length for every particle.
    Fixed(KernelSet),
    /// Each particle's own (an adaptive smoothing length): `W(r, H_j)`, so that a thin sheet
    /// whose particles have spread reads as the film it is rather than as one dot per particle.
    PerParticle {
        /// The height kernel's family.
        choice: KernelChoice,
        /// `H_j`, per particle in cell order.
        smoothing: &'a [f32],
        /// Per grid cell, the largest `H_j` whose kernel reaches into it: the radius a
        /// point of the cell gathers within.
        reach: &'a [f32],
    },
}

impl Support<'_> {
    /// Calls `f(j, r²)` for every particle `j` whose kernel may reach `q`.
    #[inline]
    fn for_each(&self, n: &Neighbourhood, q: Vec2, mut f: impl FnMut(usize, f32)) {
        match self {
            Support::Fixed(k) => n.for_each(q, k.h2, |j, _, r2| f(j, r2)),
            Support::PerParticle { reach, .. } => {
                n.for_each_within(q, reach[n.geo.cell_of(q) as usize], |j, _, r2| f(j, r2))
            }
        }
    }

    /// Particle `j`'s height kernel at squared distance `r2`.
    #[inline]
    fn w(&self, j: usize, r2: f32) -> f32 {
        match self {
            Support::Fixed(k) => k.w(r2),
            Support::PerParticle { choice, smoothing, .. } => choice.w(r2, smoothing[j]),
        }
    }
}

/// Where `spec`'s cells lie relative to the domain at `origin`, in f32: the offset of cell
/// (0, 0)'s corner and the cell size, exactly as shaders/raster.wgsl forms them.
pub(crate) fn cell_frame(spec: &RasterSpec, origin: DVec2) -> (Vec2, f32) {
    ((spec.origin - origin).as_vec2(), spec.cell as f32)
}

/// The centre of cell `(i, j)` in the frame `(o, cell)` of [`cell_frame`], moved into the
/// domain along periodic axes.
#[inline]
pub(crate) fn cell_centre(n: &Neighbourhood, (o, cell): (Vec2, f32), i: usize, j: usize) -> Vec2 {
    wrap(n, o + (Vec2::new(i as f32, j as f32) + 0.5) * cell)
}

/// Water height and velocity at one point, what gameplay code asks the water for.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct PointSample {
    /// `Σ V_j W(x − x_j)` with wall images, exactly as the raster's plain sum reads it, m.
    pub height: f32,
    /// Kernel-weighted mean velocity `Σ V_j u_j W / Σ V_j W` (0 where dry), m/s.
    pub velocity: Vec2,
    /// The bed's elevation there (0 over a flat bed), m.
    pub bed: f32,
    /// The free surface `height + bed` (the bed where it is dry), m.
    pub surface: f32,
}

/// Samples world points from water particles in cell order, and the bed under them.
#[allow(clippy::too_many_arguments)] // the raster's inputs plus velocities, the bed and the points
pub fn sample(
    n: &Neighbourhood,
    vol: &[f32],
    h: &[f32],
    vel: &[Vec2],
    k: &Support,
    walls: &Walls,
    bed: Option<&Bed>,
    origin: DVec2,
    points: &[DVec2],
) -> Vec<PointSample> {
    points
        .par_iter()
        .map(|&x| {
            let p = wrap(n, (x - origin).as_vec2());
            let height = height_at(n, vol, h, k, walls, p, RasterMode::Sum);
            let (mut weight, mut momentum) = (0.0f32, Vec2::ZERO);
            k.for_each(n, p, |j, r2| {
                let w = vol[j] * k.w(j, r2);
                weight += w;
                momentum += w * vel[j];
            });
            let velocity = if weight > 0.0 { momentum / weight } else { Vec2::ZERO };
            let bed = bed.map_or(0.0, |b| b.elevation(p));
            PointSample { height, velocity, bed, surface: height + bed }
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

/// The raster's value at `p`: the plain sum `Σ_j V_j W(p − x_j)` with wall images, or its
/// Shepard-normalised form. One point at a time: the reference the CPU raster's lane groups
/// reproduce bit for bit, and what `SampleHeights` reads.
#[inline]
pub(crate) fn height_at(
    n: &Neighbourhood,
    vol: &[f32],
    h: &[f32],
    k: &Support,
    walls: &Walls,
    p: Vec2,
    mode: RasterMode,
) -> f32 {
    let (mut sum, mut weight) = (0.0f32, 0.0f32);
    let mut gather = |q: Vec2| {
        k.for_each(n, q, |j, r2| {
            let w = vol[j] * k.w(j, r2);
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
        RasterMode::Normalized => normalized(sum, weight),
    }
}

/// The Shepard-normalised height from the plain sum `Σ V_j W` and the weight `Σ V_j W / h_j`:
/// a blend from the plain sum (dry edge, weight ≤ ¼) to the ratio (weight ≥ ¾).
#[inline]
pub(crate) fn normalized(sum: f32, weight: f32) -> f32 {
    let t = ((weight - 0.25) * 2.0).clamp(0.0, 1.0);
    let t = t * t * (3.0 - 2.0 * t);
    if t > 0.0 {
        t * sum / weight + (1.0 - t) * sum
    } else {
        sum
    }
}
