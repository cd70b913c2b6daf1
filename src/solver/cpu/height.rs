//! Height passes: eq. (13), `h_i = Σ_j V_j W(r_ij)`, gathered per particle.

use rayon::prelude::*;

use std::ops::Range;

use super::groups::{for_each_group, for_each_image, shifted, within, Lanes, CHUNK};
use crate::par::Leaves;
use crate::sph::{Neighbourhood, PairKernel, Walls};

/// Minimum particles per parallel task: below this, splitting costs more than it saves.
pub(super) const MIN_CHUNK: usize = 256;

/// `h_i = Σ_j V_j W(x_i − x_j)` over the water particles (the particle itself included),
/// in lane groups (see [`super::groups`]).
pub fn height<K: PairKernel>(n: &Neighbourhood, vol: &[f32], k: &K, h: &mut [f32]) {
    h.par_chunks_mut(CHUNK).enumerate().leaves().for_each(|(chunk, out)| {
        let lo = chunk * CHUNK;
        for_each_group(n, lo, lo + out.len(), |g| {
            let p = g.lanes(n.pos);
            let mut sum = Lanes::splat(0.0);
            g.for_each_run(n, |a, b, shift| {
                let (px, py) = shifted(&p, shift);
                for (x, &v) in n.pos[a..b].iter().zip(&vol[a..b]) {
                    let (dx, dy) = (px - Lanes::splat(x.x), py - Lanes::splat(x.y));
                    sum += Lanes::splat(v) * k.w(dx * dx + dy * dy);
                }
            });
            g.store(out, lo, sum.to_array());
        });
    });
}

/// Adds the mirror images' share of eq. (13) for particles near walls, in lane groups.
///
/// Only the particles in `slots` (from [`Walls::slots`]) can have images.
pub fn wall_height<K: PairKernel>(
    n: &Neighbourhood,
    vol: &[f32],
    k: &K,
    walls: &Walls,
    slots: &[Range<usize>],
    h: &mut [f32],
) {
    h.par_chunks_mut(CHUNK).enumerate().leaves().for_each(|(chunk, out)| {
        let lo = chunk * CHUNK;
        within(slots, lo, lo + out.len()).for_each(|r| {
            for_each_group(n, r.start, r.end, |g| {
                let p = g.lanes(n.pos);
                let mut sum = None;
                for_each_image(g.len, &p, walls, n.geo, |m| {
                    let s = sum.get_or_insert(Lanes::splat(0.0));
                    m.for_each_run(n, |a, b, shift| {
                        let (mx, my) = (m.x + Lanes::splat(shift.x), m.y + Lanes::splat(shift.y));
                        for (x, &v) in n.pos[a..b].iter().zip(&vol[a..b]) {
                            let (dx, dy) = (mx - Lanes::splat(x.x), my - Lanes::splat(x.y));
                            *s += Lanes::splat(v) * k.w(dx * dx + dy * dy);
                        }
                    });
                });
                if let Some(sum) = sum {
                    g.add(out, lo, sum.to_array());
                }
            })
        });
    });
}

#[cfg(test)]
mod tests {
    use super::super::groups::clouds;
    use super::*;
    use crate::sph::{KernelChoice, KernelSet};

    #[test]
    fn grouped_heights_equal_the_one_particle_gathers_bit_for_bit() {
        for choice in [KernelChoice::Paper, KernelChoice::Consistent] {
            let set = KernelSet::new(choice, 0.1);
            for (case, c) in clouds(1500, set.h).iter().enumerate() {
                let n = c.n();
                let (mut grouped, mut walled) = (vec![0.0; c.pos.len()], vec![1.0; c.pos.len()]);
                crate::with_kernels!(set, k => {
                    height(&n, &c.vol, &k, &mut grouped);
                    wall_height(&n, &c.vol, &k, &c.walls, &c.slots, &mut walled);
                });
                let mut imaged = 0;
                for (i, &p) in c.pos.iter().enumerate() {
                    let mut sum = 0.0;
                    n.for_each(p, set.h2, |j, _, r2| sum += c.vol[j] * set.w(r2));
                    assert_eq!(grouped[i].to_bits(), sum.to_bits(), "{choice:?} case {case} particle {i}");
                    let mut images = 0.0;
                    c.walls.for_each_image(p, |m, _| n.for_each(m, set.h2, |j, _, r2| images += c.vol[j] * set.w(r2)));
                    let want = if c.walls.near(p) { 1.0 + images } else { 1.0 };
                    assert_eq!(walled[i].to_bits(), want.to_bits(), "{choice:?} case {case} particle {i}: images");
                    imaged += (images > 0.0) as usize;
                }
                assert!(imaged > 50, "case {case}: only {imaged} particles have images");
            }
        }
    }
}
