//! Exact solutions of the shallow water equations that the validation compares against.
//! Written from the characteristics and Rankine–Hugoniot conditions, not taken from a library.

/// Dam break on a dry bed (Ritter 1892): depth `h0` for `x < x0`, dry beyond, at rest, released
/// at `t = 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ritter {
    /// Initial depth upstream, m.
    pub h0: f64,
    /// Dam position, m.
    pub x0: f64,
    /// Gravity, m/s².
    pub g: f64,
}

impl Ritter {
    /// Depth at `x` and time `t > 0`: still water behind the rarefaction head at
    /// `x0 − c0 t`, the parabola `(2c0 − ξ)²/(9g)` with `ξ = (x − x0)/t`, dry past the front.
    pub fn height(&self, x: f64, t: f64) -> f64 {
        let c0 = (self.g * self.h0).sqrt();
        let xi = (x - self.x0) / t;
        if xi <= -c0 {
            self.h0
        } else if xi < 2.0 * c0 {
            (2.0 * c0 - xi).powi(2) / (9.0 * self.g)
        } else {
            0.0
        }
    }

    /// Position of the wet/dry front, `x0 + 2 c0 t`.
    pub fn front(&self, t: f64) -> f64 {
        self.x0 + 2.0 * (self.g * self.h0).sqrt() * t
    }
}

/// Dam break on a wet bed (Stoker 1957): `h0` upstream of `x0`, `h1 < h0` downstream.
///
/// The solution is a rarefaction into a constant middle state `(h_m, u_m)` that a bore moving
/// at `S` separates from the still downstream water. `h_m` solves
/// `2(c0 − c_m) = S (1 − h1/h_m)` with `S = √(g h_m (h_m + h1) / (2 h1))`: the rarefaction's
/// Riemann invariant equals the bore's mass flux condition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stoker {
    /// Upstream depth, m.
    pub h0: f64,
    /// Downstream depth, m.
    pub h1: f64,
    /// Dam position, m.
    pub x0: f64,
    /// Gravity, m/s².
    pub g: f64,
    /// Middle-state depth, m.
    pub hm: f64,
    /// Bore speed, m/s.
    pub shock_speed: f64,
}

impl Stoker {
    /// Solves for the middle state by bisection (`0 < h1 < h0`).
    pub fn new(h0: f64, h1: f64, x0: f64, g: f64) -> Stoker {
        let c0 = (g * h0).sqrt();
        let speed = |hm: f64| (g * hm * (hm + h1) / (2.0 * h1)).sqrt();
        let f = |hm: f64| 2.0 * (c0 - (g * hm).sqrt()) - speed(hm) * (1.0 - h1 / hm);
        let (mut lo, mut hi) = (h1, h0);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if f(mid) > 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let hm = 0.5 * (lo + hi);
        Stoker { h0, h1, x0, g, hm, shock_speed: speed(hm) }
    }

    /// Depth at `x` and time `t > 0`.
    pub fn height(&self, x: f64, t: f64) -> f64 {
        let c0 = (self.g * self.h0).sqrt();
        let cm = (self.g * self.hm).sqrt();
        let um = 2.0 * (c0 - cm);
        let xi = (x - self.x0) / t;
        if xi <= -c0 {
            self.h0
        } else if xi <= um - cm {
            (2.0 * c0 - xi).powi(2) / (9.0 * self.g)
        } else if xi <= self.shock_speed {
            self.hm
        } else {
            self.h1
        }
    }
}

/// The first linear standing wave (seiche) of a closed basin `[0, L]` of depth `D`:
/// `η = a cos(πx/L) sin(ωt)`, `u = −a √(g/D) sin(πx/L) cos(ωt)`, `ω = π√(gD)/L`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Seiche {
    /// Basin length, m.
    pub length: f64,
    /// Still depth, m.
    pub depth: f64,
    /// Surface amplitude, m.
    pub amplitude: f64,
    /// Gravity, m/s².
    pub g: f64,
}

impl Seiche {
    /// Period `2L/√(gD)`, s.
    pub fn period(&self) -> f64 {
        2.0 * self.length / (self.g * self.depth).sqrt()
    }

    /// Initial velocity at `x` (the surface is flat at `t = 0`).
    pub fn velocity(&self, x: f64) -> f64 {
        -self.amplitude * (self.g / self.depth).sqrt() * (std::f64::consts::PI * x / self.length).sin()
    }

    /// Surface elevation at `x`, `t`.
    pub fn elevation(&self, x: f64, t: f64) -> f64 {
        let w = 2.0 * std::f64::consts::PI / self.period();
        self.amplitude * (std::f64::consts::PI * x / self.length).cos() * (w * t).sin()
    }
}

/// Thacker's (1981) planar oscillation in a paraboloid bowl `b = −h₀ (1 − r²/a²)` about
/// `center`: the free surface is a plane that stays flat and tilts round the bowl, the water
/// is a disc whose centroid circles `center` at radius `η` with period `2π a / √(2 g h₀)`, and
/// the velocity is uniform over it (SWASHES' "planar surface in a paraboloid").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Thacker {
    /// The bowl's depth at its centre, m.
    pub h0: f64,
    /// The radius at which the bowl reaches 0, m.
    pub a: f64,
    /// The radius of the centroid's circle, m.
    pub eta: f64,
    /// The bowl's centre, m.
    pub center: [f64; 2],
    /// Gravity, m/s².
    pub g: f64,
}

impl Thacker {
    /// Angular frequency `√(2 g h₀) / a`, rad/s.
    pub fn omega(&self) -> f64 {
        (2.0 * self.g * self.h0).sqrt() / self.a
    }

    /// Period `2π a / √(2 g h₀)`, s.
    pub fn period(&self) -> f64 {
        2.0 * std::f64::consts::PI / self.omega()
    }

    /// The water's centroid at `t`, m.
    pub fn centroid(&self, t: f64) -> [f64; 2] {
        let w = self.omega() * t;
        [self.center[0] + self.eta * w.cos(), self.center[1] + self.eta * w.sin()]
    }

    /// The (uniform) velocity at `t`, m/s.
    pub fn velocity(&self, t: f64) -> [f64; 2] {
        let (w, s) = (self.omega(), self.omega() * t);
        [-self.eta * w * s.sin(), self.eta * w * s.cos()]
    }

    /// The free surface's elevation at `p`, `t` (where there is water), m.
    pub fn surface(&self, p: [f64; 2], t: f64) -> f64 {
        let (x, y) = (p[0] - self.center[0], p[1] - self.center[1]);
        let w = self.omega() * t;
        self.eta * self.h0 / (self.a * self.a) * (2.0 * (x * w.cos() + y * w.sin()) - self.eta)
    }

    /// The bed at `p`, m.
    pub fn bed(&self, p: [f64; 2]) -> f64 {
        let r2 = (p[0] - self.center[0]).powi(2) + (p[1] - self.center[1]).powi(2);
        -self.h0 * (1.0 - r2 / (self.a * self.a))
    }

    /// The depth at `p`, `t`: the surface over the bed where that is positive, else 0, m.
    pub fn depth(&self, p: [f64; 2], t: f64) -> f64 {
        (self.surface(p, t) - self.bed(p)).max(0.0)
    }
}

/// Relative L1 error `Σ|a − b| / Σ|b|` of a profile against the exact one.
pub fn relative_l1(sim: &[f64], exact: &[f64]) -> f64 {
    let num: f64 = sim.iter().zip(exact).map(|(a, b)| (a - b).abs()).sum();
    num / exact.iter().map(|b| b.abs()).sum::<f64>()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ritter_conserves_volume_and_is_continuous() {
        let r = Ritter { h0: 1.0, x0: 0.0, g: 9.81 };
        let t = 0.5;
        let (a, b, n) = (-5.0, 5.0, 200_000);
        let dx = (b - a) / n as f64;
        let vol: f64 = (0..n).map(|i| r.height(a + (i as f64 + 0.5) * dx, t) * dx).sum();
        assert!((vol - 5.0).abs() < 1e-3, "{vol}");
        let c0 = 9.81f64.sqrt();
        assert!((r.height(-c0 * t + 1e-9, t) - 1.0).abs() < 1e-6);
        assert!(r.height(r.front(t) - 1e-9, t) < 1e-9);
    }

    #[test]
    fn stoker_satisfies_rankine_hugoniot_and_conserves_volume() {
        let s = Stoker::new(1.0, 0.1, 0.0, 9.81);
        assert!(s.hm > 0.1 && s.hm < 1.0);
        let um = 2.0 * ((9.81f64).sqrt() - (9.81 * s.hm).sqrt());
        // Mass across the bore: h_m (u_m − S) = −h1 S.
        assert!((s.hm * (um - s.shock_speed) + s.h1 * s.shock_speed).abs() < 1e-9);
        // Momentum across the bore.
        let lhs = s.hm * um * (um - s.shock_speed) + 0.5 * 9.81 * s.hm * s.hm;
        let rhs = 0.5 * 9.81 * s.h1 * s.h1;
        assert!((lhs - rhs).abs() < 1e-9, "{lhs} vs {rhs}");
        let t = 0.4;
        let (a, b, n) = (-5.0, 5.0, 200_000);
        let dx = (b - a) / n as f64;
        let vol: f64 = (0..n).map(|i| s.height(a + (i as f64 + 0.5) * dx, t) * dx).sum();
        assert!((vol - 5.5).abs() < 1e-3, "{vol}");
    }

    /// Thacker's solution satisfies the shallow water equations over its bowl (finite
    /// differences at a wet point): mass `h_t + ∇·(h u) = 0`, momentum `u_t = −g ∇(h + b)` (the
    /// velocity is uniform, so there is no advection); its centroid circles at radius `η`.
    #[test]
    fn thacker_satisfies_the_shallow_water_equations() {
        let s = Thacker { h0: 0.1, a: 1.0, eta: 0.5, center: [2.0, 2.0], g: 9.81 };
        let (p, t, e) = ([2.1, 1.8], 0.7, 1e-5);
        let h = |p: [f64; 2], t: f64| s.depth(p, t);
        let u = s.velocity(t);
        let h_t = (h(p, t + e) - h(p, t - e)) / (2.0 * e);
        let dx = |f: &dyn Fn([f64; 2]) -> f64| (f([p[0] + e, p[1]]) - f([p[0] - e, p[1]])) / (2.0 * e);
        let dy = |f: &dyn Fn([f64; 2]) -> f64| (f([p[0], p[1] + e]) - f([p[0], p[1] - e])) / (2.0 * e);
        let div = u[0] * dx(&|q| h(q, t)) + u[1] * dy(&|q| h(q, t));
        assert!((h_t + div).abs() < 1e-6, "mass: {h_t} + {div}");
        let (u1, u0) = (s.velocity(t + e), s.velocity(t - e));
        let eta = |q: [f64; 2]| s.surface(q, t);
        assert!(((u1[0] - u0[0]) / (2.0 * e) + s.g * dx(&eta)).abs() < 1e-5);
        assert!(((u1[1] - u0[1]) / (2.0 * e) + s.g * dy(&eta)).abs() < 1e-5);
        let c = s.centroid(0.3 * s.period());
        assert!(((c[0] - 2.0).hypot(c[1] - 2.0) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn seiche_satisfies_linear_equations() {
        // η_t + D u_x = 0 at a sample point, by finite differences.
        let s = Seiche { length: 2.0, depth: 0.5, amplitude: 0.01, g: 9.81 };
        let (x, t, e) = (0.3, 0.7, 1e-5);
        let w = 2.0 * std::f64::consts::PI / s.period();
        let u = |x: f64, t: f64| s.velocity(x) * (w * t).cos();
        let eta_t = (s.elevation(x, t + e) - s.elevation(x, t - e)) / (2.0 * e);
        let u_x = (u(x + e, t) - u(x - e, t)) / (2.0 * e);
        assert!((eta_t + s.depth * u_x).abs() < 1e-6);
    }
}
