//! Height passes: eq. (13), `h_i = Σ_j V_j W(r_ij)`, gathered per particle.

use rayon::prelude::*;

use crate::sph::{KernelSet, Neighbourhood, Walls};

/// Minimum particles per parallel task: below this, splitting costs more than it saves.
pub(super) const MIN_CHUNK: usize = 256;

/// `h_i = Σ_j V_j W(x_i − x_j)` over the water particles (the particle itself included).
pub fn height(n: &Neighbourhood, vol: &[f32], k: &KernelSet, h: &mut [f32]) {
    h.par_iter_mut().enumerate().with_min_len(MIN_CHUNK).for_each(|(i, hi)| {
        let mut sum = 0.0;
        n.for_each(n.pos[i], k.h2, |j, _, r2| sum += vol[j] * k.w(r2));
        *hi = sum;
    });
}

/// Adds the mirror images' share of eq. (13) for particles near walls.
pub fn wall_height(n: &Neighbourhood, vol: &[f32], k: &KernelSet, walls: &Walls, h: &mut [f32]) {
    h.par_iter_mut().enumerate().with_min_len(MIN_CHUNK).for_each(|(i, hi)| {
        let p = n.pos[i];
        if !walls.near(p) {
            return;
        }
        let mut sum = 0.0;
        walls.for_each_image(p, |m, _| n.for_each(m, k.h2, |j, _, r2| sum += vol[j] * k.w(r2)));
        *hi += sum;
    });
}
