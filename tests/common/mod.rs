//! Shared by the conformance suites: the backends every suite runs for and scene builders.
#![allow(dead_code, unused_macros)]

use std::sync::{Arc, OnceLock};
use swp::scene::{
    Boundary, Domain, Integrator, OutputSettings, Scene, Seeding, SolverSettings, Surface, TerrainKeys, WaterBody,
};
use swp::terrain::Layer;

use swp::solver::gpu::AdapterChoice;
use swp::solver::{CpuSolver, GpuContext, GpuSolver, Solver};
use swp::sph::KernelChoice;

/// Builds a solver from a scene and its (possibly edited) seeding.
type Build = dyn Fn(&Scene, Seeding) -> Box<dyn Solver>;

/// A backend under test: its name and how to build a solver from a (possibly edited) seeding.
pub struct Backend {
    pub name: &'static str,
    /// Whether it is a software device (lavapipe), where long runs cost CI minutes.
    pub software: bool,
    build: Box<Build>,
}

/// Whether the environment requires what `var` names (`SWP_REQUIRE_GPU`, `SWP_REQUIRE_NUMPY`,
/// `SWP_REQUIRE_PYTHON`): the one convention is `=1`, which CI sets. A test whose
/// requirement is missing fails when it is required and says it skipped otherwise.
pub fn required(var: &str) -> bool {
    std::env::var(var).is_ok_and(|v| v == "1")
}

/// The shared GPU context, if an adapter exists. Without one the GPU is left out of the suites
/// with a line saying so, unless SWP_REQUIRE_GPU=1 (CI), where a missing adapter fails.
/// SWP_REQUIRE_HARDWARE_GPU=1 (`scripts/gpu-check.sh`) takes only a hardware adapter and fails
/// where there is none, so a card whose driver is not visible cannot pass on lavapipe.
pub fn gpu_context() -> Option<Arc<GpuContext>> {
    static CTX: OnceLock<Option<Arc<GpuContext>>> = OnceLock::new();
    CTX.get_or_init(|| {
        let hardware = required("SWP_REQUIRE_HARDWARE_GPU");
        let choice = if hardware { AdapterChoice::Hardware } else { AdapterChoice::Any };
        match GpuContext::new(choice) {
            Ok(ctx) => {
                eprintln!("GPU tests on {} ({})", ctx.info.name, ctx.adapter_type());
                Some(ctx)
            }
            Err(e) if hardware => panic!("SWP_REQUIRE_HARDWARE_GPU=1 but {e}"),
            Err(e) if required("SWP_REQUIRE_GPU") => panic!("SWP_REQUIRE_GPU=1 but {e}"),
            Err(e) => {
                eprintln!("GPU backend not tested: {e}");
                None
            }
        }
    })
    .clone()
}

/// Defines a conformance test once and runs it on every backend: `NAME::cpu` and
/// `NAME::gpu` are separate tests, so a GPU failure and a CPU failure are separate lines.
/// Without an adapter the GPU test returns at once (see [`gpu_context`]).
macro_rules! backend_tests {
    ($($(#[$meta:meta])* fn $name:ident($b:ident) $body:block)*) => {$(
        mod $name {
            #[allow(unused_imports)]
            use super::*;

            #[test]
            $(#[$meta])*
            fn cpu() {
                let $b = crate::common::Backend::cpu();
                $body
            }

            #[test]
            $(#[$meta])*
            fn gpu() {
                let Some($b) = crate::common::Backend::gpu() else { return };
                $body
            }
        }
    )*};
}

impl Backend {
    /// The reference CPU backend.
    pub fn cpu() -> Backend {
        Backend {
            name: "cpu",
            software: false,
            build: Box::new(|scene, seeding| Box::new(CpuSolver::from_seeding(scene, seeding))),
        }
    }

    /// The GPU backend on the shared adapter, if there is one.
    pub fn gpu() -> Option<Backend> {
        let ctx = gpu_context()?;
        Some(Backend {
            name: "gpu",
            software: !ctx.is_hardware(),
            build: Box::new(move |scene, seeding| {
                Box::new(GpuSolver::from_seeding(ctx.clone(), scene, seeding).expect("GPU solver"))
            }),
        })
    }

    pub fn solver(&self, scene: &Scene) -> Box<dyn Solver> {
        (self.build)(scene, scene.seed().expect("test scene seeds"))
    }

    pub fn seeded(&self, scene: &Scene, seeding: Seeding) -> Box<dyn Solver> {
        (self.build)(scene, seeding)
    }
}

pub fn rect(min: [f64; 2], max: [f64; 2], depth: f64) -> WaterBody {
    WaterBody::rect(min, max, depth)
}

/// The knobs given, at CFL 0.25: the suites' figures (docs/validation.md) were measured at
/// it, and at `H/s = 2` a CFL of 0.5 (the default's) loses waves (docs/accuracy.md).
pub fn settings(spacing: f64, ratio: f64, kernel: KernelChoice, integrator: Integrator) -> SolverSettings {
    SolverSettings { spacing, smoothing_ratio: ratio, kernel, integrator, cfl: Some(0.25), ..SolverSettings::default() }
}

/// A 10 m channel, walls at the ends, periodic across (16 spacings wide), water bodies given.
pub fn channel(solver: SolverSettings, water: Vec<WaterBody>) -> Scene {
    swp::bench::channel(10.0, solver, water)
}

/// A walled basin filled to `depth`.
pub fn basin(size: [f64; 2], depth: f64, solver: SolverSettings) -> Scene {
    Scene {
        domain: Domain { min: [0.0, 0.0], max: size, boundary_x: Boundary::Wall, boundary_y: Boundary::Wall },
        solver,
        water: vec![rect([0.0, 0.0], size, depth)],
        object: vec![],
        output: OutputSettings::default(),
        terrain: Default::default(),
    }
}

/// A domain of `size` with `boundary` on both axes over the bed `layers`, filled to the level
/// `surface` (each site as deep as the surface stands above the bed there).
pub fn lake_over(
    size: [f64; 2],
    boundary: Boundary,
    layers: Vec<Layer>,
    surface: f64,
    solver: SolverSettings,
) -> Scene {
    let mut water = rect([0.0, 0.0], size, 1.0);
    (water.depth, water.surface) = (None, Some(Surface::Level(surface)));
    Scene {
        domain: Domain { min: [0.0, 0.0], max: size, boundary_x: boundary, boundary_y: boundary },
        solver,
        water: vec![water],
        object: vec![],
        output: OutputSettings::default(),
        terrain: TerrainKeys { layers, ..TerrainKeys::default() },
    }
}

pub const KERNELS: [KernelChoice; 2] = [KernelChoice::Paper, KernelChoice::Consistent];
pub const INTEGRATORS: [Integrator; 2] = [Integrator::SymplecticEuler, Integrator::Leapfrog];

/// Largest |h − depth| / depth over the particles.
pub fn max_height_error(solver: &dyn Solver, depth: f64) -> f64 {
    solver.particles().unwrap().iter().map(|p| (p[2] as f64 - depth).abs() / depth).fold(0.0, f64::max)
}

/// Fails on any non-finite value or particle outside `[min, max]`.
pub fn assert_sane(solver: &dyn Solver, scene: &Scene, what: &str) {
    let (lo, hi) = (scene.domain.min, scene.domain.max);
    for p in solver.particles().unwrap() {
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

/// Runs `steps` steps and returns the largest particle speed seen, sampled every `every`
/// steps (backends batch the steps in between).
pub fn max_speed_over(solver: &mut dyn Solver, steps: u64, every: u64) -> f64 {
    let mut max_speed: f64 = 0.0;
    for _ in 0..steps / every {
        solver.run_steps(every).unwrap();
        max_speed = max_speed.max(solver.diagnostics().unwrap().max_speed);
    }
    max_speed
}
pub mod daemon;
pub mod twin;
