//! The adaptive smoothing length (`solver.smoothing = "adaptive"`): its law and its solution,
//! per particle.
//!
//! With constant `H` a particle at a thinning front whose neighbours have moved beyond `H`
//! reads only its own kernel and coasts. SPH shallow-water codes (Rodriguez-Paz & Bonet 2005;
//! Vacondio, Rogers & Stansby 2012) let each particle's smoothing length follow its height so
//! that it keeps about as many neighbours as at rest, in 2D
//!
//! `H_i = H₀ (h⁰_i / h_i)^½`,
//!
//! where `h⁰_i` is the height the particle read at rest (its seeding depth) and
//! `h_i = Σ_j V_j W(r_ij, H_i)` (eq. 13 with the particle's own `H`): an implicit equation,
//! solved here by Newton's method from the last step's `H`. Its derivative is the grad-h factor
//! `Ω_i = 1 − (∂H_i/∂h_i) Σ_j V_j ∂W(r_ij, H_i)/∂H` that the variational pressure force divides
//! by (Springel & Hernquist 2002, for the SWE Vacondio et al. 2012), so the solution returns it.
//!
//! `H` is kept within `[H₀ / g, H₀ · g]` for `g = max_smoothing_growth` (a domain too small
//! for `g · H₀` lowers the upper bound, see `solver::Params`): an isolated droplet
//! (whose `h ∝ H⁻²` makes the law unsolvable) stops at the cap instead of growing a kernel over
//! the whole domain, and no neighbour is ever farther than `g · H₀`. Where `H` sits on a bound
//! it does not follow `h`, so `∂H/∂h = 0` and `Ω = 1`.

use std::f32::consts::PI;

use super::kernel::{poly6_grad_over_r, wendland_grad_over_r, KernelChoice};

/// Whether each particle's smoothing length follows its height: the key `solver.smoothing`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Smoothing {
    /// One `H = smoothing_ratio · spacing` for every particle: the paper's method.
    Fixed,
    /// `H_i = H₀ (h⁰_i / h_i)^½`, solved with the height each step (see [`AdaptiveSmoothing`]).
    Adaptive,
}

impl Smoothing {
    /// Every choice, in the order help texts and the accuracy study list them.
    pub const ALL: [Smoothing; 2] = [Smoothing::Fixed, Smoothing::Adaptive];
}

crate::keyword_names!(Smoothing { Fixed => "fixed", Adaptive => "adaptive" });

/// Neighbour-grid cells per `H₀` with an adaptive smoothing length. A query of radius `R`
/// scans `(2⌈R/c⌉ + 1)²` cells of side `c`: for a particle at rest (`R` a little over `H₀`)
/// that is 12.25 H₀² with cells of `H₀/2` against 25 H₀² with cells of `H₀` and the
/// fixed-`H` passes' 9 H₀².
pub const GRID_CELLS_PER_H: f64 = 2.0;

/// Smallest grad-h factor used: `Ω` falls towards 0 as a particle becomes isolated (its height
/// then barely depends on anything but its own `H`), and dividing by it would fling the
/// particle; it is clamped at this, in the Newton step and in the result.
pub const MIN_OMEGA: f32 = 0.1;

/// How much a particle's smoothing length may grow in one step: its height solve gathers the
/// candidates within this much of its last `H` once. A growth the bound holds back is caught
/// up in the following steps; a bound of 2 changed no figure of the study's Ritter and
/// circular cases at 0.02 m (measured), so this one does not hold fronts back.
pub const STEP_GROWTH: f32 = 1.25;

/// Newton steps for a particle whose smoothing length is not known yet (just seeded, or added
/// to a running scene), from `H₀` and up to the cap.
pub const FIRST_ITERATIONS: u32 = 30;

/// The constants of [`height_sums`]' per-candidate terms, `W·H²` and `r ∂W/∂r · H²` without
/// their shape factors: `(4/π, −24/π)` for poly6 (`paper`), `(7/π, −140/π)` for Wendland C2.
/// The GPU's height solve takes them from here, so both backends round them alike.
pub fn height_sum_constants(choice: KernelChoice) -> (f32, f32) {
    match choice {
        KernelChoice::Paper => (4.0 / PI, -24.0 / PI),
        KernelChoice::Consistent => (7.0 / PI, -140.0 / PI),
    }
}

/// The height kernel `W(r, H)` of `choice` and `∂W/∂H`, at squared distance `r2`.
///
/// Every 2D kernel here has the form `W = H⁻² f(r/H)`, so `∂W/∂H = −(2W + r ∂W/∂r) / H`.
#[inline]
pub fn height_kernel_and_dh(choice: KernelChoice, r2: f32, h: f32) -> (f32, f32) {
    // The derivative of the *height* kernel (poly6 for `paper`, whose pressure uses spiky).
    let grad_over_r = match choice {
        KernelChoice::Paper => poly6_grad_over_r(r2, h),
        KernelChoice::Consistent => wendland_grad_over_r(r2, h),
    };
    let w = choice.w(r2, h);
    (w, -(2.0 * w + r2 * grad_over_r) / h)
}

/// `(Σ_j V_j W(r_j, H), Σ_j V_j ∂W(r_j, H)/∂H)` over candidates given as `(r_j, V_j)`: the
/// sums [`AdaptiveSmoothing::solve`] asks for, with the kernels' `H`-dependence factored out
/// of the loop (one division per sum, none per candidate). Equal to summing
/// [`height_kernel_and_dh`] to rounding (tested).
#[inline]
pub fn height_sums(choice: KernelChoice, near: &[(f32, f32)], h: f32) -> (f32, f32) {
    let inv_h = 1.0 / h;
    let (mut w, mut dw) = (0.0f32, 0.0f32);
    let (cw, crk) = height_sum_constants(choice);
    match choice {
        // W = (4/π) H⁻² s³ and r ∂W/∂r = −(24/π) H⁻² q² s² with s = 1 − q².
        KernelChoice::Paper => {
            for &(r, v) in near {
                let q2 = (r * inv_h) * (r * inv_h);
                let s = (1.0 - q2).max(0.0);
                let (k, rk) = (cw * s * s * s, crk * q2 * s * s);
                w += v * k;
                dw += v * (2.0 * k + rk);
            }
        }
        // W = (7/π) H⁻² a⁴ (1 + 4q) and r ∂W/∂r = −(140/π) H⁻² q² a³ with a = 1 − q.
        KernelChoice::Consistent => {
            for &(r, v) in near {
                let q = r * inv_h;
                let a = (1.0 - q).max(0.0);
                let a3 = a * a * a;
                let (k, rk) = (cw * a3 * a * (1.0 + 4.0 * q), crk * q * q * a3);
                w += v * k;
                dw += v * (2.0 * k + rk);
            }
        }
    }
    // ∂W/∂H = −(2W + r ∂W/∂r)/H, both terms carrying H⁻².
    let h2 = inv_h * inv_h;
    (w * h2, -dw * h2 * inv_h)
}

/// The law's constants for one scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptiveSmoothing {
    /// Which kernels the height uses.
    pub choice: KernelChoice,
    /// Smoothing length at rest, `H₀ = smoothing_ratio · spacing`.
    pub h0: f32,
    /// Largest `H / H₀`.
    pub max_growth: f32,
    /// Largest `H₀ / H`: `max_smoothing_growth` too, but where the domain lowers the cap on
    /// growth (see `solver::Params`) nothing lowers this one.
    pub max_shrink: f32,
}

/// A particle's solved smoothing length, the height it reads with it, and the grad-h factor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Solved {
    /// `H_i`.
    pub h: f32,
    /// `h_i = Σ_j V_j W(r_ij, H_i)`.
    pub height: f32,
    /// `Ω_i`, at least [`MIN_OMEGA`]; 1 where `H_i` is on a bound.
    pub omega: f32,
}

impl AdaptiveSmoothing {
    /// The bounds of `H`.
    pub fn bounds(&self) -> (f32, f32) {
        (self.h0 / self.max_shrink, self.h0 * self.max_growth)
    }

    /// Solves `H = H₀ (rest / h(H))^½` for one particle, starting from `guess` and taking at
    /// most `iterations` Newton steps (fewer once `H` moves by less than `1e-4 H`).
    /// `sum(H)` must return `(Σ_j V_j W(r_ij, H), Σ_j V_j ∂W(r_ij, H)/∂H)` over the particle's
    /// neighbours within `H` (itself included): the caller's neighbour loop.
    pub fn solve(&self, rest: f32, guess: f32, iterations: u32, sum: impl FnMut(f32) -> (f32, f32)) -> Solved {
        self.solve_within(rest, guess, iterations, self.bounds().1, sum)
    }

    /// [`solve`](Self::solve) with `H` at most `most` (itself at most the cap): a solver that
    /// gathered the neighbours within `most` once evaluates `sum` only within it.
    pub fn solve_within(
        &self,
        rest: f32,
        guess: f32,
        iterations: u32,
        most: f32,
        mut sum: impl FnMut(f32) -> (f32, f32),
    ) -> Solved {
        let (lo, hi) = (self.bounds().0, most.min(self.bounds().1));
        let mut h = guess.clamp(lo, hi);
        let (mut height, mut dh) = sum(h);
        for _ in 0..iterations {
            // f(H) = H − H₀ (rest/h)^½, f'(H) = 1 + (H_law / 2h) ∂h/∂H, the grad-h factor.
            let law = self.h0 * (rest / height.max(f32::MIN_POSITIVE)).sqrt();
            let slope = (1.0 + law / (2.0 * height.max(f32::MIN_POSITIVE)) * dh).max(MIN_OMEGA);
            let next = (h - (h - law) / slope).clamp(lo, hi);
            let moved = (next - h).abs();
            h = next;
            (height, dh) = sum(h);
            if moved < 1e-4 * h {
                break;
            }
        }
        // Only the law's own bounds stop `H` following `h`; one held back at `most` follows it
        // again in the next solve.
        let on_bound = h <= lo || h >= self.bounds().1;
        let omega = if on_bound { 1.0 } else { (1.0 + h / (2.0 * height) * dh).max(MIN_OMEGA) };
        Solved { h, height, omega }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sph::{lattice_sum, KernelSet};
    use glam::DVec2;

    /// `∂W/∂H` is the derivative of the height kernel in `H`, for both kernel sets.
    #[test]
    fn dw_dh_is_the_derivative_in_h() {
        for choice in KernelChoice::ALL {
            let h = 0.08f32;
            for q in [0.0f32, 0.1, 0.3, 0.5, 0.7, 0.9] {
                let r2 = (q * h) * (q * h);
                let (_, dh) = height_kernel_and_dh(choice, r2, h);
                // A central difference at a step of 1 % of H: its truncation error is of order
                // (1 %)² of the scale `W(0)/H` times the kernel's third derivative in H, its
                // f32 rounding about 1e-5 of it; a wrong formula is off by the scale itself.
                let e = 1e-2 * h;
                let (up, _) = height_kernel_and_dh(choice, r2, h + e);
                let (down, _) = height_kernel_and_dh(choice, r2, h - e);
                let fd = (up - down) / (2.0 * e);
                let scale = height_kernel_and_dh(choice, 0.0, h).0 / h;
                assert!((dh - fd).abs() <= 1e-3 * scale, "{choice:?} q = {q}: {dh} vs {fd} (scale {scale})");
            }
        }
    }

    /// The factored sums are the kernels' sums, for both kernel sets, at distances inside and
    /// beyond the support.
    #[test]
    fn height_sums_are_the_sums_of_the_kernels() {
        for choice in KernelChoice::ALL {
            let near: Vec<(f32, f32)> = (0..40).map(|k| (0.004 * k as f32, 0.3 + 0.01 * k as f32)).collect();
            for h in [0.05f32, 0.1, 0.16] {
                let (w, dw) = height_sums(choice, &near, h);
                let (mut ww, mut wdw) = (0.0f32, 0.0f32);
                for &(r, v) in &near {
                    let (a, b) = height_kernel_and_dh(choice, r * r, h);
                    (ww, wdw) = (ww + v * a, wdw + v * b);
                }
                assert!((w - ww).abs() <= 1e-5 * ww.abs(), "{choice:?} H {h}: Σ W {w} vs {ww}");
                assert!((dw - wdw).abs() <= 1e-4 * wdw.abs(), "{choice:?} H {h}: Σ ∂W/∂H {dw} vs {wdw}");
            }
        }
    }

    /// `(Σ V W, Σ V ∂W/∂H)` over a square lattice of `step` around one of its sites, each
    /// site of volume `vol`.
    fn lattice_sums(choice: KernelChoice, step: f32, vol: f32, h: f32) -> (f32, f32) {
        let reach = (h / step).ceil() as i32 + 1;
        let mut s = (0.0, 0.0);
        for j in -reach..=reach {
            for i in -reach..=reach {
                let r2 = ((i * i + j * j) as f32) * step * step;
                let (w, dh) = height_kernel_and_dh(choice, r2, h);
                s = (s.0 + vol * w, s.1 + vol * dh);
            }
        }
        s
    }

    /// At rest the law's solution is `H₀` itself; on the same particles spread `k` times
    /// apart (the height `k²` times lower) it is about `k · H₀`, so the kernel holds about the
    /// same number of particles; and an isolated particle stops at the cap with `Ω = 1`.
    #[test]
    fn the_solution_is_h0_at_rest_follows_a_thinning_lattice_and_stops_at_the_cap() {
        let (s, depth) = (0.02f32, 0.5f32);
        for choice in KernelChoice::ALL {
            let law = AdaptiveSmoothing { choice, h0: 4.0 * s, max_growth: 3.0, max_shrink: 3.0 };
            let kernels = KernelSet::new(choice, law.h0);
            let vol = (depth as f64 / lattice_sum(&kernels, DVec2::splat(s as f64), 0.0)) as f32;

            let rest = law.solve(depth, law.h0, 8, |h| lattice_sums(choice, s, vol, h));
            assert!((rest.h / law.h0 - 1.0).abs() < 1e-3, "{choice:?}: at rest H = {} (H0 {})", rest.h, law.h0);
            assert!((rest.height / depth - 1.0).abs() < 1e-3, "{choice:?}: at rest h = {}", rest.height);
            assert!((rest.omega - 1.0).abs() < 0.05, "{choice:?}: at rest Ω = {}", rest.omega);

            for k in [1.5f32, 2.0] {
                let thin = law.solve(depth, law.h0, 8, |h| lattice_sums(choice, k * s, vol, h));
                let neighbours = |step: f32, h: f32| {
                    let n = (h / step).floor() as i32;
                    (-n..=n)
                        .flat_map(|j| (-n..=n).map(move |i| (i, j)))
                        .filter(|&(i, j)| ((i * i + j * j) as f32) * step * step < h * h)
                        .count()
                };
                assert!(
                    (thin.h / (k * law.h0) - 1.0).abs() < 0.05,
                    "{choice:?} k = {k}: H = {}, want about {}",
                    thin.h,
                    k * law.h0
                );
                assert!((thin.height * k * k / depth - 1.0).abs() < 0.05, "{choice:?} k = {k}: h = {}", thin.height);
                let (at_rest, now) = (neighbours(s, rest.h), neighbours(k * s, thin.h));
                assert!(
                    (now as f32 / at_rest as f32 - 1.0).abs() < 0.15,
                    "{choice:?} k = {k}: {now} neighbours, {at_rest} at rest"
                );
            }

            let (_, cap) = law.bounds();
            let solved = law.solve(depth, law.h0, 8, |h| {
                let (w, dh) = height_kernel_and_dh(choice, 0.0, h);
                (vol * w, vol * dh)
            });
            assert_eq!((solved.h, solved.omega), (cap, 1.0), "{choice:?}: an isolated particle");
        }
    }
}
