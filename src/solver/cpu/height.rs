//! Height passes: eq. (13), `h_i = Σ_j V_j W(r_ij)`, gathered per particle.

use rayon::prelude::*;

use super::groups::{for_each_group, lanes, shifted, CHUNK};
use crate::sph::{F32x4, KernelSet, Neighbourhood, PairKernel, Walls};

/// Minimum particles per parallel task: below this, splitting costs more than it saves.
pub(super) const MIN_CHUNK: usize = 256;

/// `h_i = Σ_j V_j W(x_i − x_j)` over the water particles (the particle itself included),
/// in lane groups (see [`super::groups`]).
pub fn height<K: PairKernel>(n: &Neighbourhood, vol: &[f32], k: &K, h: &mut [f32]) {
    h.par_chunks_mut(CHUNK).enumerate().for_each(|(chunk, out)| {
        let lo = chunk * CHUNK;
        for_each_group(n, lo, lo + out.len(), |first, len| {
            let p = lanes(n.pos, first, len);
            let mut sum = F32x4::splat(0.0);
            n.geo.for_each_neighbor_run(p[0], n.start, |a, b, shift| {
                let (px, py) = shifted(&p, shift);
                for (x, &v) in n.pos[a..b].iter().zip(&vol[a..b]) {
                    let (dx, dy) = (px - F32x4::splat(x.x), py - F32x4::splat(x.y));
                    sum += F32x4::splat(v) * k.w(dx * dx + dy * dy);
                }
            });
            let sum = sum.to_array();
            out[first - lo..first - lo + len].copy_from_slice(&sum[..len]);
        });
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

#[cfg(test)]
mod tests {
    use super::super::groups::cloud;
    use super::*;
    use crate::sph::KernelChoice;

    #[test]
    fn grouped_height_equals_the_one_particle_gather_bit_for_bit() {
        for choice in [KernelChoice::Paper, KernelChoice::Consistent] {
            let set = KernelSet::new(choice, 0.1);
            let (geo, sort, pos, vol) = cloud(1500, set.h);
            let n = Neighbourhood { geo: &geo, start: &sort.start, pos: &pos };
            let mut grouped = vec![0.0; pos.len()];
            crate::with_kernels!(set, k => height(&n, &vol, &k, &mut grouped));
            for (i, &g) in grouped.iter().enumerate() {
                let mut sum = 0.0;
                n.for_each(pos[i], set.h2, |j, _, r2| sum += vol[j] * set.w(r2));
                assert_eq!(g.to_bits(), sum.to_bits(), "{choice:?} particle {i}: {g} vs {sum}");
            }
        }
    }
}
