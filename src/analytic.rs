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
