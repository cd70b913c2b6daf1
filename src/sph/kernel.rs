//! Smoothing kernels in two dimensions, normalised so that `∫ W d²r = 1` (eq. 25).
//!
//! Every kernel here is a pure function of the squared distance `r²` and the smoothing
//! length `H`; gradients are returned as `F(r)/r` so that `∇W(r⃗) = F(r)/r · r⃗` needs no square
//! root in the caller and no division by a vanishing `r`.
//!
//! Two *kernel sets* are offered, chosen per scene ([`KernelChoice`]):
//!
//! * [`KernelChoice::Paper`] — as published by Lee & Han (2010): poly6 (eq. 26) for the height
//!   (eq. 13), spiky (eq. 27) for the pressure gradient (eq. 20) and the viscous Laplacian
//!   (eq. 24). The height and its gradient come from different kernels, so the pressure force is
//!   not the gradient of any energy: the scheme is not variational and a lattice at rest is
//!   linearly unstable without a stabiliser.
//! * [`KernelChoice::Consistent`] — Wendland C2 for the height *and* its gradient, so that
//!   `a_i = −g Σ V_j ∇W_ij` is exactly `−∂E/∂x_i` of `E = ½ g Σ V_i h_i` and the semi-discrete
//!   scheme conserves energy. Wendland C2's gradient vanishes at `r → 0` like every smooth
//!   kernel's, but its Fourier transform is non-negative, which is what guards it against the
//!   pairing (clumping) instability (Dehnen & Aly 2012).

use std::f32::consts::PI;

use super::real::Real;

/// Which pair of kernels computes height, pressure gradient and viscous Laplacian.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum KernelChoice {
    /// poly6 height, spiky gradient and Laplacian (Lee & Han 2010, sect. 4.3).
    Paper,
    /// Wendland C2 for height and gradient: variational, energy-conserving, lattice-stable.
    Consistent,
}

impl KernelChoice {
    /// Every kernel set, in the order help texts and the accuracy study list them.
    pub const ALL: [KernelChoice; 2] = [KernelChoice::Paper, KernelChoice::Consistent];

    /// Height kernel `W(r, H)` of eq. (13) at smoothing length `h`: what a particle with a
    /// smoothing length of its own (an adaptive smoothing length) reads with.
    #[inline]
    pub fn w(self, r2: f32, h: f32) -> f32 {
        match self {
            KernelChoice::Paper => poly6(r2, h),
            KernelChoice::Consistent => wendland(r2, h),
        }
    }

    /// `F(r)/r` of the pressure-gradient kernel of eq. (20) at smoothing length `h`.
    #[inline]
    pub fn grad_over_r(self, r2: f32, h: f32) -> f32 {
        match self {
            KernelChoice::Paper => spiky_grad_over_r(r2, h),
            KernelChoice::Consistent => wendland_grad_over_r(r2, h),
        }
    }

    /// The factor of [`grad_over_r`](Self::grad_over_r) that depends on `H` alone:
    /// `F(r)/r = grad_scale(H) · grad_shape(r, 1/H)`, so that a pass over particles with
    /// smoothing lengths of their own computes it once per particle, not once per pair.
    #[inline]
    pub fn grad_scale(self, h: f32) -> f32 {
        match self {
            KernelChoice::Paper => -30.0 / (PI * h * h * h),
            KernelChoice::Consistent => -140.0 / (PI * h * h * h * h),
        }
    }

    /// The factor of [`grad_over_r`](Self::grad_over_r) that depends on `r`: `(1 − q)²/r` for
    /// spiky (0 at `r ≤ ε H`, as [`spiky_grad_over_r`]), `(1 − q)³` for Wendland C2, with
    /// `q = r/H` and 0 for `q ≥ 1`.
    #[inline]
    pub fn grad_shape(self, r: f32, inv_h: f32) -> f32 {
        let a = (1.0 - r * inv_h).max(0.0);
        match self {
            KernelChoice::Paper if r * inv_h <= f32::EPSILON => 0.0,
            KernelChoice::Paper => a * a / r,
            KernelChoice::Consistent => a * a * a,
        }
    }

    /// The viscous weight `L(r)` of [`KernelSet::viscosity_weight`] at smoothing length `h`.
    #[inline]
    pub fn viscosity_weight(self, r2: f32, h: f32) -> f32 {
        match self {
            KernelChoice::Paper => spiky_viscosity_weight(r2, h),
            KernelChoice::Consistent => -2.0 * wendland_grad_over_r(r2, h),
        }
    }
}

crate::keyword_names!(KernelChoice { Paper => "paper", Consistent => "consistent" });

/// 2D poly6, eq. (26): `W = 4/(πH⁸) (H² − r²)³`.
#[inline]
pub fn poly6(r2: f32, h: f32) -> f32 {
    let h2 = h * h;
    if r2 >= h2 {
        return 0.0;
    }
    let d = h2 - r2;
    4.0 / (PI * h2 * h2 * h2 * h2) * d * d * d
}

/// `F(r)/r` of poly6: `∇W = −24/(πH⁸) (H² − r²)² r⃗`.
#[inline]
pub fn poly6_grad_over_r(r2: f32, h: f32) -> f32 {
    let h2 = h * h;
    if r2 >= h2 {
        return 0.0;
    }
    let d = h2 - r2;
    -24.0 / (PI * h2 * h2 * h2 * h2) * d * d
}

/// Laplacian of poly6 in 2D, `W'' + W'/r = 12c (H² − r²)(3r² − H²)` with `c = 4/(πH⁸)`.
#[inline]
pub fn poly6_laplacian(r2: f32, h: f32) -> f32 {
    let h2 = h * h;
    if r2 >= h2 {
        return 0.0;
    }
    let c = 4.0 / (PI * h2 * h2 * h2 * h2);
    12.0 * c * (h2 - r2) * (3.0 * r2 - h2)
}

/// `H⁵` as explicit products, in the order `shaders/adaptive.wgsl` multiplies them: `powi`
/// leaves the order to the compiler, and a GPU twin must round the same way.
#[inline]
fn pow5(h: f32) -> f32 {
    let h2 = h * h;
    h2 * h2 * h
}

/// 2D spiky, eq. (27): `W = 10/(πH⁵) (H − r)³`.
#[inline]
pub fn spiky(r2: f32, h: f32) -> f32 {
    let r = r2.sqrt();
    if r >= h {
        return 0.0;
    }
    let d = h - r;
    10.0 / (PI * pow5(h)) * d * d * d
}

/// `F(r)/r` of spiky: `∇W = −30/(πH⁵) (H − r)² r̂`.
///
/// The spiky gradient keeps its magnitude `30/(πH³)` as `r → 0` (that is why Müller et al.
/// chose it: close particles keep repelling), but its direction is undefined at `r = 0`: two
/// particles at the same point exert no force on each other here, and the rest of the
/// neighbourhood separates them.
#[inline]
pub fn spiky_grad_over_r(r2: f32, h: f32) -> f32 {
    let r = r2.sqrt();
    if r >= h || r <= f32::EPSILON * h {
        return 0.0;
    }
    let d = h - r;
    -30.0 / (PI * pow5(h)) * d * d / r
}

/// Laplacian of spiky in 2D: `W'' + W'/r = 30/(πH⁵) (H − r)(3r − H)/r`.
///
/// It is *negative* for `r < H/3` and diverges as `r → 0`; see [`spiky_viscosity_weight`].
#[inline]
pub fn spiky_laplacian(r2: f32, h: f32) -> f32 {
    let r = r2.sqrt();
    if r >= h || r <= f32::EPSILON * h {
        return 0.0;
    }
    30.0 / (PI * pow5(h)) * (h - r) * (3.0 * r - h) / r
}

/// The Laplacian weight the `paper` set uses in the viscous term (eq. 24): the spiky Laplacian
/// clamped at zero.
///
/// Unclamped, the weight is negative for `r < H/3`, so the viscous term would *amplify* the
/// velocity difference of every close pair (anti-diffusion), and it diverges as `r → 0`: two
/// particles that come close would be flung apart. Clamping keeps eq. (24) as published wherever
/// it diffuses and switches it off where it would not.
#[inline]
pub fn spiky_viscosity_weight(r2: f32, h: f32) -> f32 {
    spiky_laplacian(r2, h).max(0.0)
}

/// 2D Wendland C2: `W = 7/(πH²) (1 − q)⁴ (1 + 4q)`, `q = r/H`.
#[inline]
pub fn wendland(r2: f32, h: f32) -> f32 {
    let q = r2.sqrt() / h;
    if q >= 1.0 {
        return 0.0;
    }
    let a = 1.0 - q;
    let a2 = a * a;
    7.0 / (PI * h * h) * a2 * a2 * (1.0 + 4.0 * q)
}

/// `F(r)/r` of Wendland C2: `∇W = −140/(πH⁴) (1 − q)³ r⃗`, finite at `r = 0`.
#[inline]
pub fn wendland_grad_over_r(r2: f32, h: f32) -> f32 {
    let q = r2.sqrt() / h;
    if q >= 1.0 {
        return 0.0;
    }
    let a = 1.0 - q;
    let h2 = h * h;
    -140.0 / (PI * h2 * h2) * a * a * a
}

/// Laplacian of Wendland C2 in 2D: `−140/(πH⁴) (1 − q)² (2 − 5q)`.
#[inline]
pub fn wendland_laplacian(r2: f32, h: f32) -> f32 {
    let q = r2.sqrt() / h;
    if q >= 1.0 {
        return 0.0;
    }
    let a = 1.0 - q;
    let h2 = h * h;
    -140.0 / (PI * h2 * h2) * a * a * (2.0 - 5.0 * q)
}

/// One kernel pair with its constants precomputed, written branch-free (zero beyond the
/// support by clamping, not by testing) and generic over [`Real`], so the same formula runs on
/// one pair or on four lanes. The two implementations are the two [`KernelChoice`]s; passes
/// are generic over this trait and dispatched once per pass, not once per pair.
pub trait PairKernel: Copy + Send + Sync {
    /// Height kernel `W(r)` of eq. (13); exactly 0 for `r ≥ H`.
    fn w<R: Real>(&self, r2: R) -> R;
    /// `F(r)/r` of the pressure-gradient kernel of eq. (20); exactly 0 for `r ≥ H`.
    fn grad_over_r<R: Real>(&self, r2: R) -> R;
}

/// The published pair: poly6 height, spiky gradient.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperKernels {
    h: f32,
    h2: f32,
    /// `4/(πH⁸)`.
    c_w: f32,
    /// `−30/(πH⁵)`.
    c_g: f32,
}

impl PairKernel for PaperKernels {
    #[inline(always)]
    fn w<R: Real>(&self, r2: R) -> R {
        let d = (R::splat(self.h2) - r2).at_least(0.0);
        R::splat(self.c_w) * d * d * d
    }

    /// Zero at `r ≤ ε·H`, where the direction is undefined (see [`spiky_grad_over_r`]).
    #[inline(always)]
    fn grad_over_r<R: Real>(&self, r2: R) -> R {
        let r = r2.sqrt();
        let d = (R::splat(self.h) - r).at_least(0.0);
        let tiny = f32::EPSILON * self.h;
        r.above(tiny) * R::splat(self.c_g) * d * d / r.at_least(tiny)
    }
}

/// Wendland C2 for height and gradient.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WendlandKernels {
    inv_h: f32,
    /// `7/(πH²)`.
    c_w: f32,
    /// `−140/(πH⁴)`.
    c_g: f32,
}

impl PairKernel for WendlandKernels {
    #[inline(always)]
    fn w<R: Real>(&self, r2: R) -> R {
        let q = r2.sqrt() * R::splat(self.inv_h);
        let a = (R::splat(1.0) - q).at_least(0.0);
        let a2 = a * a;
        R::splat(self.c_w) * a2 * a2 * (R::splat(1.0) + R::splat(4.0) * q)
    }

    #[inline(always)]
    fn grad_over_r<R: Real>(&self, r2: R) -> R {
        let a = (R::splat(1.0) - r2.sqrt() * R::splat(self.inv_h)).at_least(0.0);
        R::splat(self.c_g) * a * a * a
    }
}

/// The kernels of one scene, with the smoothing length fixed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KernelSet {
    /// Which pair.
    pub choice: KernelChoice,
    /// Smoothing length `H` (the kernels' support radius), m.
    pub h: f32,
    /// `H²`, the squared support radius the neighbour loops compare against.
    pub h2: f32,
}

/// Runs `$body` with `$k` bound to the monomorphic kernels of `$set`: one dispatch per pass.
#[macro_export]
macro_rules! with_kernels {
    ($set:expr, $k:ident => $body:expr) => {
        match $set.choice {
            $crate::sph::KernelChoice::Paper => {
                let $k = $set.paper();
                $body
            }
            $crate::sph::KernelChoice::Consistent => {
                let $k = $set.wendland();
                $body
            }
        }
    };
}

impl KernelSet {
    /// The kernel set for `choice` with support radius `h`.
    pub fn new(choice: KernelChoice, h: f32) -> Self {
        KernelSet { choice, h, h2: h * h }
    }

    /// The paper's pair with this smoothing length.
    pub fn paper(&self) -> PaperKernels {
        let h2 = self.h2;
        PaperKernels { h: self.h, h2, c_w: 4.0 / (PI * h2 * h2 * h2 * h2), c_g: -30.0 / (PI * h2 * h2 * self.h) }
    }

    /// Wendland C2 with this smoothing length.
    pub fn wendland(&self) -> WendlandKernels {
        WendlandKernels { inv_h: 1.0 / self.h, c_w: 7.0 / (PI * self.h2), c_g: -140.0 / (PI * self.h2 * self.h2) }
    }

    /// The normalisation constants `(c_w, c_g)` of the height and gradient kernels, as the
    /// GPU shaders take them (`shaders/common.wgsl`).
    pub fn constants(&self) -> (f32, f32) {
        match self.choice {
            KernelChoice::Paper => {
                let k = self.paper();
                (k.c_w, k.c_g)
            }
            KernelChoice::Consistent => {
                let k = self.wendland();
                (k.c_w, k.c_g)
            }
        }
    }

    /// Height kernel `W(r)` of eq. (13).
    #[inline]
    pub fn w(&self, r2: f32) -> f32 {
        with_kernels!(self, k => k.w(r2))
    }

    /// `F(r)/r` of the pressure-gradient kernel of eq. (20).
    #[inline]
    pub fn grad_over_r(&self, r2: f32) -> f32 {
        with_kernels!(self, k => k.grad_over_r(r2))
    }

    /// Non-negative Laplacian weight `L(r)` for the viscous term of eq. (24),
    /// `ν Σ V_j (u_j − u_i)/h_j L(r_ij)`.
    ///
    /// `paper`: the clamped spiky Laplacian ([`spiky_viscosity_weight`]). `consistent`: the
    /// Brookshaw (1985) estimate `L = −2 F(r)/r`, which is positive for every pair and, like
    /// `∇²W`, reproduces `∇²u` exactly for a quadratic field (its second moment is 4 in 2D).
    /// The exact Wendland Laplacian is negative for `q < 0.4`, where the nearest lattice
    /// neighbours sit at smoothing ratios above 2.5, so using it would be anti-diffusive there.
    #[inline]
    pub fn viscosity_weight(&self, r2: f32) -> f32 {
        match self.choice {
            KernelChoice::Paper => spiky_viscosity_weight(r2, self.h),
            KernelChoice::Consistent => -2.0 * self.wendland().grad_over_r(r2),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The split of `F(r)/r` into a scale of `H` and a shape of `r` is the gradient itself.
    #[test]
    fn the_gradient_is_its_scale_times_its_shape() {
        for choice in KernelChoice::ALL {
            for h in [0.05f32, 0.3, 2.0] {
                for q in [0.0f32, 1e-8, 0.01, 0.2, 0.5, 0.77, 0.999, 1.0, 1.5] {
                    let r = q * h;
                    let want = choice.grad_over_r(r * r, h);
                    let got = choice.grad_scale(h) * choice.grad_shape(r, 1.0 / h);
                    // `1 − r/H` and `(H − r)/H` round differently by an ulp of 1, which is
                    // relative to `1 − q`: near the support's edge the two agree less closely.
                    let tolerance = 8.0 * f32::EPSILON / (1.0 - q).max(f32::EPSILON);
                    let ok = (got - want).abs() <= tolerance * want.abs() + f32::MIN_POSITIVE;
                    assert!(ok, "{choice:?} H {h} q {q}: {got} vs {want}");
                }
            }
        }
    }

    /// `∫ f(r) d²r = 2π ∫₀^H f(r) r dr` by composite Simpson with `n` intervals, in f64.
    fn radial_integral(f: impl Fn(f32) -> f32, h: f32, n: usize) -> f64 {
        let dr = h as f64 / n as f64;
        let mut sum = 0.0;
        for k in 0..=n {
            let r = k as f64 * dr;
            let w = if k == 0 || k == n {
                1.0
            } else if k % 2 == 1 {
                4.0
            } else {
                2.0
            };
            sum += w * f((r * r) as f32) as f64 * r;
        }
        2.0 * std::f64::consts::PI * sum * dr / 3.0
    }

    #[test]
    fn kernels_integrate_to_one() {
        for h in [0.04f32, 1.0, 3.0] {
            for (name, integral) in [
                ("poly6", radial_integral(|r2| poly6(r2, h), h, 2000)),
                ("spiky", radial_integral(|r2| spiky(r2, h), h, 2000)),
                ("wendland", radial_integral(|r2| wendland(r2, h), h, 2000)),
            ] {
                assert!((integral - 1.0).abs() < 1e-4, "{name} at H={h}: ∫W = {integral}");
            }
        }
    }

    #[test]
    fn kernel_sets_match_the_free_functions() {
        for h in [0.04f32, 1.0] {
            let paper = KernelSet::new(KernelChoice::Paper, h);
            let consistent = KernelSet::new(KernelChoice::Consistent, h);
            for k in 0..=110 {
                let r = k as f32 * 0.01 * h;
                let r2 = r * r;
                // `1 − r/H` cancels near the support edge, so allow 10⁻⁴ of the value there.
                let close = |a: f32, b: f32| (a - b).abs() <= 1e-4 * b.abs().max(1e-3 / (h * h * h));
                assert!(close(paper.w(r2), poly6(r2, h)), "w r={r}: {} vs {}", paper.w(r2), poly6(r2, h));
                assert!(
                    close(paper.grad_over_r(r2), spiky_grad_over_r(r2, h)),
                    "g r={r}: {} vs {}",
                    paper.grad_over_r(r2),
                    spiky_grad_over_r(r2, h)
                );
                assert!(close(consistent.w(r2), wendland(r2, h)));
                assert!(close(consistent.grad_over_r(r2), wendland_grad_over_r(r2, h)), "r={r}");
            }
        }
    }

    #[test]
    fn kernels_vanish_at_and_beyond_support() {
        let h = 0.5;
        for r in [h, 1.5 * h] {
            let r2 = r * r;
            assert_eq!(poly6(r2, h), 0.0);
            assert_eq!(spiky(r2, h), 0.0);
            assert_eq!(wendland(r2, h), 0.0);
            assert_eq!(poly6_grad_over_r(r2, h), 0.0);
            assert_eq!(spiky_grad_over_r(r2, h), 0.0);
            assert_eq!(wendland_grad_over_r(r2, h), 0.0);
        }
    }

    /// Central finite difference of `W(r)` against the analytic `F(r) = r · (F/r)`.
    #[test]
    fn gradients_match_finite_differences() {
        let h = 1.0f32;
        type Pair = (&'static str, fn(f32, f32) -> f32, fn(f32, f32) -> f32);
        let pairs: [Pair; 3] = [
            ("poly6", poly6, poly6_grad_over_r),
            ("spiky", spiky, spiky_grad_over_r),
            ("wendland", wendland, wendland_grad_over_r),
        ];
        for (name, w, g) in pairs {
            for k in 1..20 {
                let r = k as f64 * 0.05;
                let e = 1e-3;
                let wf = |r: f64| w((r * r) as f32, h) as f64;
                let fd = (wf(r + e) - wf(r - e)) / (2.0 * e);
                let an = g((r * r) as f32, h) as f64 * r;
                assert!((fd - an).abs() < 2e-3 * (1.0 + an.abs()), "{name} r={r}: fd {fd} vs {an}");
            }
        }
    }

    /// The 2D Laplacian `W'' + W'/r` by finite differences of `W` against the closed forms.
    #[test]
    fn laplacians_match_finite_differences() {
        let h = 1.0f32;
        type Pair = (&'static str, fn(f32, f32) -> f32, fn(f32, f32) -> f32);
        let pairs: [Pair; 3] = [
            ("poly6", poly6, poly6_laplacian),
            ("spiky", spiky, spiky_laplacian),
            ("wendland", wendland, wendland_laplacian),
        ];
        for (name, w, lap) in pairs {
            for k in 2..19 {
                let r = k as f64 * 0.05;
                let e = 1e-2;
                let wf = |r: f64| w((r * r) as f32, h) as f64;
                let d1 = (wf(r + e) - wf(r - e)) / (2.0 * e);
                let d2 = (wf(r + e) - 2.0 * wf(r) + wf(r - e)) / (e * e);
                let fd = d2 + d1 / r;
                let an = lap((r * r) as f32, h) as f64;
                assert!((fd - an).abs() < 1e-2 * (1.0 + an.abs()), "{name} r={r}: fd {fd} vs {an}");
            }
        }
    }

    /// A Laplacian estimate `Σ w(r) (u_j − u_i) d²r` reproduces `∇²u` for `u = x² + y²`
    /// (`∇²u = 4`) when its second moment `½ ∫ r² w d²r` is 2: both viscosity weights must.
    #[test]
    fn viscosity_weights_are_consistent_and_non_negative() {
        let h = 1.0f32;
        let brookshaw = KernelSet::new(KernelChoice::Consistent, h);
        let second_moment = radial_integral(|r2| r2 * brookshaw.viscosity_weight(r2), h, 4000);
        assert!((second_moment - 4.0).abs() < 1e-3, "Brookshaw ∫ r² L = {second_moment}");
        let exact_spiky = radial_integral(|r2| r2 * spiky_laplacian(r2, h), h, 4000);
        assert!((exact_spiky - 4.0).abs() < 1e-2, "spiky ∫ r² ∇²W = {exact_spiky}");
        for set in [brookshaw, KernelSet::new(KernelChoice::Paper, h)] {
            for k in 0..=100 {
                let r = k as f32 * 0.01;
                assert!(set.viscosity_weight(r * r) >= 0.0, "{:?} at r={r}", set.choice);
            }
        }
        assert!(spiky_laplacian(0.2 * 0.2, h) < 0.0, "spiky Laplacian is negative near r = 0");
    }
}
