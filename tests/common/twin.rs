//! How a GPU pass is held to its CPU twin.
//!
//! On a software adapter (lavapipe) the GPU's arithmetic is the CPU's: every add and multiply
//! is rounded on its own, `sqrt` is correctly rounded, and the twins agree bit for bit, which
//! the tests assert. Hardware adapters may contract `a * b + c` into one fused multiply-add
//! (one rounding fewer) and approximate `sqrt` (Vulkan allows 3 ulps, inherited from
//! `inverseSqrt`), `sin` and `cos` (2⁻¹¹ absolute on [-π, π]: why object angles are wrapped
//! into that range before they reach the GPU), so there the twins agree only within rounding.
//!
//! The bound on hardware: each operation differs by at most 4 ulps of its operands (a
//! contraction's skipped rounding, an approximate square root), so a per-particle sum of `n`
//! neighbour terms of `m` operations each differs by at most `4 (n + m) ε Σ|terms|`, the
//! recursive-summation bound. The tests' scenes have `n ≤ 64` neighbours and `m ≤ 32`
//! operations per pair, and a step carries a value through at most three dependent sums
//! (height, then pressure, then the kick), so one step moves a quantity at most
//! `3 · 4 · 96 ε ≈ 1,152 ε` of its scale ([`ULPS_PER_STEP`]); `s` steps after the prime,
//! `(s + 1)` times that. The bound is first order: it leaves out the growth of a difference
//! through the neighbours' later steps, which a splashing front amplifies, so a long run on
//! hardware that exceeds it fails and prints the measured differences rather than passing
//! silently. Sorts are compared as sets: a position one ulp across a cell edge reorders the
//! cell without any particle being wrong.

use swp::solver::GpuContext;
use swp::sph::Particles;

/// Ulps of a quantity's scale one step may move it on a hardware adapter (see the module).
pub const ULPS_PER_STEP: f32 = 1152.0;

/// What a state comparison looks at beyond positions and heights.
#[derive(Debug, Clone, Copy, Default)]
pub struct Fields {
    /// Accelerations (both states must have been read with them).
    pub acc: bool,
    /// Velocities.
    pub vel: bool,
    /// Adaptive smoothing lengths.
    pub smoothing: bool,
}

impl Fields {
    /// Positions and heights only.
    pub const BASIC: Fields = Fields { acc: false, vel: false, smoothing: false };
}

/// The GPU backend under test and how closely it must follow the CPU's.
#[derive(Debug, Clone)]
pub struct Twin {
    /// Bit for bit (a software adapter) or within [`ULPS_PER_STEP`] (hardware).
    pub exact: bool,
    adapter: String,
}

impl Twin {
    /// The agreement `ctx`'s adapter is held to.
    pub fn new(ctx: &GpuContext) -> Twin {
        Twin { exact: !ctx.is_hardware(), adapter: ctx.info.name.clone() }
    }

    /// The largest difference allowed `steps` steps after the prime on a quantity of `scale`.
    pub fn bound(&self, steps: u64, scale: f32) -> f32 {
        if self.exact {
            0.0
        } else {
            ULPS_PER_STEP * (steps as f32 + 1.0) * f32::EPSILON * scale
        }
    }

    /// Two states `steps` steps after the prime: the same particles in the same order with
    /// the same values bit for bit on a software adapter; on hardware the same particles (by
    /// id) with values within [`Twin::bound`] of each field's scale. Prints what it measured.
    pub fn states(&self, what: &str, c: &Particles, g: &Particles, steps: u64, fields: Fields) {
        if self.exact {
            assert_eq!(c.id, g.id, "{what}: the sort differs");
            assert_eq!(c.pos, g.pos, "{what}: positions differ");
            assert_eq!(c.h, g.h, "{what}: heights differ");
            if fields.acc {
                assert_eq!(c.acc, g.acc, "{what}: accelerations differ");
            }
            if fields.vel {
                assert_eq!(c.vel, g.vel, "{what}: velocities differ");
            }
            if fields.smoothing {
                assert_eq!(c.smoothing, g.smoothing, "{what}: smoothing lengths differ");
            }
            return;
        }
        let g = self.align(what, c, g);
        let vec2s = |name: &str, a: &[glam::Vec2], b: &[glam::Vec2]| {
            let scale = a.iter().map(|v| v.abs().max_element()).fold(f32::MIN_POSITIVE, f32::max);
            let worst = a.iter().zip(b).map(|(x, y)| (*x - *y).abs().max_element()).fold(0.0, f32::max);
            self.check(what, name, worst, steps, scale);
        };
        let f32s = |name: &str, a: &[f32], b: &[f32]| {
            let scale = a.iter().map(|v| v.abs()).fold(f32::MIN_POSITIVE, f32::max);
            let worst = a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max);
            self.check(what, name, worst, steps, scale);
        };
        vec2s("positions", &c.pos, &g.pos);
        f32s("heights", &c.h, &g.h);
        if fields.acc {
            vec2s("accelerations", &c.acc, &g.acc);
        }
        if fields.vel {
            vec2s("velocities", &c.vel, &g.vel);
        }
        if fields.smoothing && !c.smoothing.is_empty() {
            f32s("smoothing lengths", &c.smoothing, &g.smoothing);
        }
    }

    /// `g` in the order of `c`'s particles: on a software adapter the sorts must agree and `g`
    /// is returned as it is; on hardware the two must hold the same particles, and `g` is
    /// reordered by id (a position one ulp across a cell edge reorders a cell).
    pub fn align(&self, what: &str, c: &Particles, g: &Particles) -> Particles {
        if self.exact {
            assert_eq!(c.id, g.id, "{what}: the sort differs");
            return g.clone();
        }
        assert_eq!(c.len(), g.len(), "{what}: particle counts differ");
        let mut at = vec![usize::MAX; c.id.iter().chain(&g.id).map(|&i| i as usize + 1).max().unwrap_or(0)];
        for (k, &id) in g.id.iter().enumerate() {
            at[id as usize] = k;
        }
        let order: Vec<usize> =
            c.id.iter()
                .map(|&id| {
                    let k = at[id as usize];
                    assert!(k != usize::MAX, "{what}: particle {id} is on the CPU only");
                    k
                })
                .collect();
        let pick = |v: &[glam::Vec2]| if v.is_empty() { Vec::new() } else { order.iter().map(|&k| v[k]).collect() };
        let pick1 = |v: &[f32]| if v.is_empty() { Vec::new() } else { order.iter().map(|&k| v[k]).collect() };
        Particles {
            pos: pick(&g.pos),
            vel: pick(&g.vel),
            acc: pick(&g.acc),
            h: pick1(&g.h),
            vol: pick1(&g.vol),
            id: order.iter().map(|&k| g.id[k]).collect(),
            smoothing: pick1(&g.smoothing),
        }
    }

    /// Simulated times after `steps` steps (sums of the steps each backend chose): equal bit
    /// for bit on a software adapter, within [`Twin::bound`] relative on hardware (each `dt`
    /// is chosen from a reduction of values within that bound, and a sum of positive steps is
    /// off relatively by at most its worst step).
    pub fn times(&self, what: &str, c: f64, g: f64, steps: u64) {
        if self.exact {
            assert_eq!(g, c, "{what}: the step sizes differ");
        } else {
            let bound = self.bound(steps, 1.0) as f64 * c.abs();
            println!("{what}: time {c} s on the CPU, {g} s on {} (bound {bound:.1e})", self.adapter);
            assert!((c - g).abs() <= bound, "{what}: times {c} and {g} differ by more than {bound:.1e} s");
        }
    }

    /// Counts (of particles still in the domain): equal everywhere but where a particle sits
    /// within rounding of an open edge on hardware, so there within `slack`.
    pub fn counts(&self, what: &str, c: usize, g: usize, slack: usize) {
        if self.exact {
            assert_eq!(c, g, "{what}: counts differ");
        } else {
            assert!(c.abs_diff(g) <= slack, "{what}: {c} on the CPU, {g} on the GPU");
        }
    }

    fn check(&self, what: &str, name: &str, worst: f32, steps: u64, scale: f32) {
        let bound = self.bound(steps, scale);
        println!(
            "{what}: {name} within {worst:.2e} on {} ({:.0} ulps of their scale {scale:.3e}; bound {bound:.2e})",
            self.adapter,
            worst / (f32::EPSILON * scale)
        );
        assert!(worst <= bound, "{what}: {name} differ by {worst:.3e}, more than {bound:.3e}");
    }
}
