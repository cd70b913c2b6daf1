//! Shared by the conformance suites: the backends every suite runs for and scene builders.
#![allow(dead_code)]

use swp::scene::{Boundary, Domain, Integrator, OutputSettings, RectKeys, Scene, Seeding, SolverSettings, WaterBody};
use swp::solver::{CpuSolver, Solver};
use swp::sph::KernelChoice;

/// A backend under test: its name and how to build a solver from a (possibly edited) seeding.
pub struct Backend {
    pub name: &'static str,
    pub build: fn(&Scene, Seeding) -> Box<dyn Solver>,
}

/// Every backend the suites run for. The GPU backend joins this list when it exists.
pub fn backends() -> Vec<Backend> {
    vec![Backend { name: "cpu", build: |scene, seeding| Box::new(CpuSolver::from_seeding(scene, seeding)) }]
}

impl Backend {
    pub fn solver(&self, scene: &Scene) -> Box<dyn Solver> {
        (self.build)(scene, scene.seed().expect("test scene seeds"))
    }
}

pub fn rect(min: [f64; 2], max: [f64; 2], depth: f64) -> WaterBody {
    WaterBody {
        rect: Some(RectKeys { min, max }),
        rotated: None,
        circle: None,
        polygon: None,
        depth,
        velocity: [0.0, 0.0],
    }
}

pub fn settings(spacing: f64, ratio: f64, kernel: KernelChoice, integrator: Integrator) -> SolverSettings {
    SolverSettings { spacing, smoothing_ratio: ratio, kernel, integrator, ..SolverSettings::default() }
}

/// A 10 m channel, walls at the ends, periodic across (16 spacings wide), water bodies given.
pub fn channel(solver: SolverSettings, water: Vec<WaterBody>) -> Scene {
    let width = 16.0 * solver.spacing;
    let water = water
        .into_iter()
        .map(|mut w| {
            if let Some(r) = w.rect.as_mut() {
                r.max[1] = width;
            }
            w
        })
        .collect();
    Scene {
        domain: Domain {
            min: [0.0, 0.0],
            max: [10.0, width],
            boundary_x: Boundary::Wall,
            boundary_y: Boundary::Periodic,
        },
        solver,
        water,
        object: vec![],
        output: OutputSettings::default(),
    }
}

/// A walled basin filled to `depth`.
pub fn basin(size: [f64; 2], depth: f64, solver: SolverSettings) -> Scene {
    Scene {
        domain: Domain { min: [0.0, 0.0], max: size, boundary_x: Boundary::Wall, boundary_y: Boundary::Wall },
        solver,
        water: vec![rect([0.0, 0.0], size, depth)],
        object: vec![],
        output: OutputSettings::default(),
    }
}

pub const KERNELS: [KernelChoice; 2] = [KernelChoice::Paper, KernelChoice::Consistent];
pub const INTEGRATORS: [Integrator; 2] = [Integrator::SymplecticEuler, Integrator::Leapfrog];

/// Largest |h − depth| / depth over the particles.
pub fn max_height_error(solver: &dyn Solver, depth: f64) -> f64 {
    solver.particles().iter().map(|p| (p[2] as f64 - depth).abs() / depth).fold(0.0, f64::max)
}

/// Fails on any non-finite value or particle outside `[min, max]`.
pub fn assert_sane(solver: &dyn Solver, scene: &Scene, what: &str) {
    let (lo, hi) = (scene.domain.min, scene.domain.max);
    for p in solver.particles() {
        assert!(p.iter().all(|v| v.is_finite()), "{what}: non-finite particle {p:?}");
        let eps = 1e-4 * (hi[0] - lo[0]).max(hi[1] - lo[1]);
        assert!(
            (p[0] as f64) >= lo[0] - eps
                && (p[0] as f64) <= hi[0] + eps
                && (p[1] as f64) >= lo[1] - eps
                && (p[1] as f64) <= hi[1] + eps,
            "{what}: particle outside the domain {p:?}"
        );
    }
}
