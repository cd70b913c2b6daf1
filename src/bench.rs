//! Benchmarks behind `swp bench`: figures, not pass/fail tests.

use std::time::Instant;

use serde::Serialize;

use crate::scene::{Boundary, Domain, OutputSettings, RectKeys, Scene, SolverSettings, WaterBody};
use crate::solver::{PassStat, Solver, StepError};

/// The dam-break-like scene of `swp bench step`: a block of about `particles` particles
/// 1 m deep against the left wall of a walled basin twice its length, so the step includes
/// walls, a dry front and a rarefaction.
pub fn dam_break_scene(particles: usize, solver: SolverSettings) -> Scene {
    let s = solver.spacing;
    let nx = (particles as f64).sqrt().ceil().max(4.0);
    let ny = (particles as f64 / nx).ceil().max(4.0);
    let (lx, ly) = (nx * s, ny * s);
    Scene {
        domain: Domain { min: [0.0, 0.0], max: [2.0 * lx, ly], boundary_x: Boundary::Wall, boundary_y: Boundary::Wall },
        solver,
        water: vec![WaterBody {
            rect: Some(RectKeys { min: [0.0, 0.0], max: [lx, ly] }),
            rotated: None,
            circle: None,
            polygon: None,
            depth: 1.0,
            velocity: [0.0, 0.0],
        }],
        object: vec![],
        output: OutputSettings::default(),
    }
}

/// What `swp bench step` reports (`--json` prints this object).
#[derive(Debug, Clone, Serialize)]
pub struct StepBench {
    /// `"cpu"` or `"gpu"`.
    pub backend: &'static str,
    /// Device description.
    pub adapter: String,
    /// Water particles.
    pub particles: usize,
    /// Steps timed.
    pub steps: u64,
    /// Wall seconds for the timed steps.
    pub seconds: f64,
    /// `particles · steps / seconds`.
    pub particle_steps_per_s: f64,
    /// Simulated seconds covered by the timed steps.
    pub simulated_seconds: f64,
    /// Per-pass totals over the timed steps.
    pub passes: Vec<PassStat>,
}

/// Times `steps` steps after `warmup` untimed ones.
pub fn time_steps(solver: &mut dyn Solver, warmup: u64, steps: u64) -> Result<StepBench, StepError> {
    solver.run_steps(warmup)?;
    let before = solver.stats().passes();
    let (t0, sim0) = (Instant::now(), solver.time());
    solver.run_steps(steps)?;
    let seconds = t0.elapsed().as_secs_f64();
    let passes = solver
        .stats()
        .passes()
        .into_iter()
        .map(|p| {
            let old = before.iter().find(|b| b.name == p.name);
            PassStat {
                name: p.name,
                runs: p.runs - old.map_or(0, |b| b.runs),
                seconds: p.seconds - old.map_or(0.0, |b| b.seconds),
            }
        })
        .filter(|p| p.runs > 0)
        .collect();
    let info = solver.backend();
    let particles = solver.diagnostics().particles;
    Ok(StepBench {
        backend: info.backend,
        adapter: info.adapter,
        particles,
        steps,
        seconds,
        particle_steps_per_s: particles as f64 * steps as f64 / seconds,
        simulated_seconds: solver.time() - sim0,
        passes,
    })
}
