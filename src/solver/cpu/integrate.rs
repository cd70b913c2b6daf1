//! Integration passes and the time-step reduction.

use glam::Vec2;
use rayon::prelude::*;

use super::height::MIN_CHUNK;
use crate::par::Leaves;
use crate::scene::Boundary;

/// `u += kick · a; x += dt · u`, then each axis's boundary condition: walls reflect position
/// and velocity, periodic axes wrap, open axes leave the particle outside (the grid pass
/// removes it). Symplectic Euler calls this with `kick = dt`, leapfrog with `kick = dt/2`.
pub fn integrate(
    pos: &mut [Vec2],
    vel: &mut [Vec2],
    acc: &[Vec2],
    kick: f32,
    dt: f32,
    size: Vec2,
    boundary: [Boundary; 2],
) {
    pos.par_iter_mut().zip(vel.par_iter_mut()).zip(acc.par_iter()).with_min_len(MIN_CHUNK).leaves().for_each(
        |((x, u), a)| {
            *u += kick * *a;
            *x += dt * *u;
            apply_boundary(&mut x.x, &mut u.x, size.x, boundary[0]);
            apply_boundary(&mut x.y, &mut u.y, size.y, boundary[1]);
        },
    );
}

#[inline]
fn apply_boundary(x: &mut f32, u: &mut f32, len: f32, b: Boundary) {
    match b {
        Boundary::Wall => {
            if *x < 0.0 {
                *x = -*x;
                *u = -*u;
            } else if *x > len {
                *x = 2.0 * len - *x;
                *u = -*u;
            }
            // A particle that overshot by more than the domain stays inside all the same.
            *x = x.clamp(0.0, len);
        }
        Boundary::Periodic => {
            if !(0.0..len).contains(x) {
                *x = x.rem_euclid(len);
                // rem_euclid rounds to `len` for tiny negative inputs.
                if *x >= len {
                    *x = 0.0;
                }
            }
        }
        Boundary::Open => {}
    }
}

/// Leapfrog's closing half kick, `u += kick · a`.
pub fn kick(vel: &mut [Vec2], acc: &[Vec2], kick: f32) {
    vel.par_iter_mut().zip(acc.par_iter()).with_min_len(MIN_CHUNK).leaves().for_each(|(u, a)| *u += kick * *a);
}

/// What the next time step is chosen from.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Signal {
    /// `max |u| + √(g h)`, m/s.
    pub speed: f32,
    /// `max |a|`, m/s².
    pub accel: f32,
    /// Whether every velocity, acceleration and height was finite.
    pub finite: bool,
}

/// Reduces the signal speed and acceleration over the water. Max is order-independent, so
/// the parallel reduction is deterministic. The largest acceleration is the root of the
/// largest `|a|²`: the same value (the root is monotonic and correctly rounded) for one root
/// instead of one per particle.
pub fn signal(vel: &[Vec2], acc: &[Vec2], h: &[f32], g: f32) -> Signal {
    let (speed, accel2, finite) = vel
        .par_iter()
        .zip(acc.par_iter())
        .zip(h.par_iter())
        .with_min_len(MIN_CHUNK)
        .leaves()
        .map(|((u, a), &h)| {
            let finite = u.is_finite() && a.is_finite() && h.is_finite();
            (u.length() + (g * h.max(0.0)).sqrt(), a.length_squared(), finite)
        })
        .reduce(|| (0.0f32, 0.0f32, true), |x, y| (x.0.max(y.0), x.1.max(y.1), x.2 && y.2));
    Signal { speed, accel: accel2.sqrt(), finite }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boundaries_reflect_wrap_and_leave() {
        let (mut x, mut u) = (-0.1f32, -2.0f32);
        apply_boundary(&mut x, &mut u, 1.0, Boundary::Wall);
        assert_eq!((x, u), (0.1, 2.0));
        let (mut x, mut u) = (1.25f32, 2.0f32);
        apply_boundary(&mut x, &mut u, 1.0, Boundary::Periodic);
        assert_eq!((x, u), (0.25, 2.0));
        let (mut x, mut u) = (-1e-9f32, -1.0f32);
        apply_boundary(&mut x, &mut u, 1.0, Boundary::Periodic);
        assert!((0.0..1.0).contains(&x));
        let (mut x, mut u) = (5.0f32, 1.0f32);
        apply_boundary(&mut x, &mut u, 1.0, Boundary::Wall);
        assert!((0.0..=1.0).contains(&x));
        let (mut x, mut u) = (1.5f32, 1.0f32);
        apply_boundary(&mut x, &mut u, 1.0, Boundary::Open);
        assert_eq!(x, 1.5);
    }
}
