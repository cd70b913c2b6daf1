//! The bed's slope (`Pass::Terrain`): `a_i −= g ∇b(x_i)`, the source term of the shallow water
//! equations over a bed, `du/dt = −g ∇(h + b)`, whose `−g ∇h` part the pressure pass sums.
//!
//! The bed's gradient is taken exactly at each particle (the analytic layers' own, the
//! heightmap's bilinear patch's), not interpolated from the particles: with the pressure term
//! of eq. (20), which is the exact gradient of the summed height (13), this is the force of the
//! discrete energy `Σ_i g V_i (h_i / 2 + b(x_i))`, so the pair of them conserves energy, and a
//! lake at rest is a minimum of it to which the artificial viscosity settles the particles
//! (docs/terrain.md measures how still it stays and compares the other form).

use glam::Vec2;
use rayon::prelude::*;

use crate::terrain::{Ground, Slope};

/// Fewest particles per parallel task: the pass is a few flops per particle (a few hundred
/// with the kernel's stencil).
const MIN_LEN: usize = 1024;

/// Where the kernel's stencil reads the bed: the smoothing length (a fixed `h`, or each
/// particle's own), the domain's size and which axes are walled (the stencil mirrors there).
#[derive(Debug, Clone, Copy)]
pub struct Reach<'a> {
    /// `H`, where it is fixed.
    pub h: f32,
    /// Each particle's `H`, where it is adaptive (empty otherwise).
    pub smoothing: &'a [f32],
    /// The domain's extent.
    pub size: Vec2,
    /// Walls on x and on y.
    pub walls: [bool; 2],
}

/// `acc[i] −= g ∇b(pos[i])` (or the kernel-smoothed slope), positions relative to the domain
/// minimum; the operations of `shaders/terrain.wgsl` in the same order.
pub fn bed_slope(ground: &Ground, pos: &[Vec2], reach: Reach, gravity: f32, acc: &mut [Vec2]) {
    let bed = &ground.bed;
    acc.par_iter_mut().zip(pos.par_iter()).enumerate().with_min_len(MIN_LEN).for_each(|(i, (a, &x))| {
        let g = match &ground.slope {
            Slope::Point => bed.gradient(x),
            Slope::Kernel(stencil) => {
                let h = reach.smoothing.get(i).copied().unwrap_or(reach.h);
                bed.kernel_gradient(x, h, stencil, reach.size, reach.walls)
            }
        };
        *a = Vec2::new(a.x - gravity * g.x, a.y - gravity * g.y);
    });
}
