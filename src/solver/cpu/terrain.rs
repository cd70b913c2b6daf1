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

use crate::terrain::Bed;

/// Fewest particles per parallel task: the pass is a few flops per particle.
const MIN_LEN: usize = 4096;

/// `acc[i] −= g ∇b(pos[i])`, positions relative to the domain minimum; the operations of
/// `shaders/terrain.wgsl` in the same order.
pub fn bed_slope(bed: &Bed, pos: &[Vec2], gravity: f32, acc: &mut [Vec2]) {
    acc.par_iter_mut().zip(pos.par_iter()).with_min_len(MIN_LEN).for_each(|(a, &x)| {
        let g = bed.gradient(x);
        *a = Vec2::new(a.x - gravity * g.x, a.y - gravity * g.y);
    });
}
