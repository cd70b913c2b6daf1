//! `swp bench step`: particle-steps per second of the dam-break-like scene, with the time of
//! each pass, for one choice of backend and solver knobs.

use std::fmt;
use std::time::Instant;

use serde::Serialize;

use super::{dam_break_scene, passes_since, BenchError};
use crate::scene::{Integrator, Quality, SolverKeys, SolverSettings, DEFAULT_MAX_PARTICLES};
use crate::solver::{make_solver, BackendChoice, PassStat};
use crate::sph::{KernelChoice, LatticeKind, Smoothing};

/// Untimed steps before the timed ones: the first steps settle the lattice and, on a GPU,
/// compile and warm the pipelines.
const WARMUP: u64 = 5;

/// What to time. The knobs left `None` keep the preset's settings, or the scene defaults; the
/// scene's own validation checks the ones given (a refused value names its `solver.` key).
#[derive(Debug, Clone)]
pub struct StepArgs {
    /// Approximate number of water particles.
    pub particles: usize,
    /// Timed steps.
    pub steps: u64,
    /// Backend.
    pub backend: BackendChoice,
    /// The preset the knobs start from (`None`: the defaults, `balanced`'s).
    pub quality: Option<Quality>,
    /// Smoothing ratio H / spacing.
    pub smoothing_ratio: Option<f64>,
    /// Kernel set.
    pub kernel: Option<KernelChoice>,
    /// Integrator.
    pub integrator: Option<Integrator>,
    /// Artificial viscosity α.
    pub artificial_viscosity: Option<f64>,
    /// CFL number of the adaptive step.
    pub cfl: Option<f64>,
    /// Seeding lattice.
    pub lattice: Option<LatticeKind>,
    /// Fixed or adaptive smoothing length.
    pub smoothing: Option<Smoothing>,
    /// The adaptive smoothing length's cap on `H / H₀`.
    pub max_smoothing_growth: Option<f64>,
    /// Time every pass on the GPU too ([`crate::solver::Solver::time_passes`]).
    pub pass_times: bool,
}

impl StepArgs {
    /// The preset's settings (or the defaults) with the knobs given, as a scene file's
    /// `[solver]` combines them, and room for the particles asked for.
    fn settings(&self) -> SolverSettings {
        SolverSettings::from(SolverKeys {
            quality: self.quality,
            smoothing_ratio: self.smoothing_ratio,
            kernel: self.kernel,
            integrator: self.integrator,
            artificial_viscosity: self.artificial_viscosity,
            cfl: self.cfl,
            lattice: self.lattice,
            smoothing: self.smoothing,
            max_smoothing_growth: self.max_smoothing_growth,
            max_particles: Some(DEFAULT_MAX_PARTICLES.max(self.particles as u64 * 2)),
            ..SolverKeys::default()
        })
    }
}

/// What `swp bench step` reports (`--json` prints this object).
#[derive(Debug, Clone, Serialize)]
pub struct StepBench {
    /// `"cpu"` or `"gpu"`.
    pub backend: &'static str,
    /// Device description.
    pub adapter: String,
    /// Kind of device ([`crate::solver::BackendInfo::adapter_type`]).
    pub adapter_type: &'static str,
    /// Water particles.
    pub particles: usize,
    /// Steps timed.
    pub steps: u64,
    /// Wall seconds for the timed steps.
    pub seconds: f64,
    /// `particles · steps / seconds`.
    pub particle_steps_per_s: f64,
    /// GPU commands (dispatches, and the clears and copies a pass may record) recorded per timed
    /// step, counted as they are recorded; 0 on the CPU.
    pub commands_per_step: f64,
    /// GPU compute passes recorded per timed step: 1, or one per pass that dispatches with
    /// `pass_times`; 0 on the CPU.
    pub compute_passes_per_step: f64,
    /// Whether the passes' `seconds` are measured (always on the CPU; on the GPU with
    /// `--pass-times` where the adapter has timestamps, otherwise 0).
    pub pass_times: bool,
    /// Simulated seconds covered by the timed steps.
    pub simulated_seconds: f64,
    /// `seconds / simulated_seconds`: the cost of a simulated second, which a knob that
    /// lengthens the step (a wider kernel, a larger CFL number) lowers while the cost of a step
    /// rises.
    pub wall_seconds_per_simulated_second: f64,
    /// Per-pass totals over the timed steps.
    pub passes: Vec<PassStat>,
    /// The preset the run started from, if any.
    pub quality: Option<&'static str>,
    /// Kernel set of the run.
    pub kernel: KernelChoice,
    /// Smoothing ratio of the run.
    pub smoothing_ratio: f64,
    /// Integrator of the run.
    pub integrator: Integrator,
    /// CFL number of the run's adaptive step.
    pub cfl: f64,
    /// Seeding lattice of the run.
    pub lattice: LatticeKind,
    /// Smoothing length of the run: fixed or adaptive.
    pub smoothing: Smoothing,
    /// The adaptive smoothing length's cap on `H / H₀` (the scene's, unused when fixed).
    pub max_smoothing_growth: f64,
}

/// Times `args.steps` steps of the dam-break scene after a few untimed ones.
pub fn run(args: &StepArgs) -> Result<StepBench, BenchError> {
    let settings = args.settings();
    let scene = dam_break_scene(args.particles, settings.clone());
    let mut solver = make_solver(args.backend, &scene)?;
    solver.time_passes(args.pass_times);
    solver.run_steps(WARMUP)?;
    let before = (solver.stats().passes(), solver.stats().compute_passes);
    let (t0, sim0) = (Instant::now(), solver.time());
    solver.run_steps(args.steps)?;
    let seconds = t0.elapsed().as_secs_f64();
    let passes = passes_since(&before.0, solver.stats().passes());
    let compute_passes = solver.stats().compute_passes - before.1;
    let info = solver.backend();
    let particles = solver.diagnostics()?.particles;
    Ok(StepBench {
        backend: info.backend,
        adapter: info.adapter,
        adapter_type: info.adapter_type,
        particles,
        steps: args.steps,
        seconds,
        particle_steps_per_s: particles as f64 * args.steps as f64 / seconds,
        commands_per_step: passes.iter().map(|p| p.commands).sum::<u64>() as f64 / args.steps.max(1) as f64,
        compute_passes_per_step: compute_passes as f64 / args.steps.max(1) as f64,
        pass_times: solver.times_passes(),
        simulated_seconds: solver.time() - sim0,
        wall_seconds_per_simulated_second: seconds / (solver.time() - sim0),
        passes,
        quality: settings.quality.map(Quality::name),
        kernel: settings.kernel,
        smoothing_ratio: settings.smoothing_ratio,
        integrator: settings.integrator,
        cfl: settings.cfl.unwrap_or(crate::scene::DEFAULT_CFL),
        lattice: settings.lattice,
        smoothing: settings.smoothing,
        max_smoothing_growth: settings.max_smoothing_growth,
    })
}

/// The summary line, then one line per pass with its time per step.
impl fmt::Display for StepBench {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{} ({}), {} particles, kernel {}, smoothing ratio {} {}, {}, CFL {}, {} lattice: {} steps in {:.3} s = {:.2} M particle-steps/s, {:.3} wall s per simulated s",
            self.backend,
            self.adapter,
            self.particles,
            self.kernel,
            self.smoothing_ratio,
            self.smoothing,
            self.integrator,
            self.cfl,
            self.lattice,
            self.steps,
            self.seconds,
            self.particle_steps_per_s / 1e6,
            self.wall_seconds_per_simulated_second
        )?;
        if !self.pass_times {
            return writeln!(f, "  passes not timed (--pass-times times them on the GPU)");
        }
        for p in &self.passes {
            writeln!(f, "  {:<14} {:>9.3} ms/step", p.name, 1e3 * p.seconds / p.runs as f64)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_json_object_keeps_its_contract_fields_and_the_table_names_the_knobs() {
        let r = StepBench {
            backend: "cpu",
            adapter: "test".into(),
            adapter_type: "cpu",
            particles: 100,
            steps: 2,
            seconds: 0.5,
            particle_steps_per_s: 400.0,
            commands_per_step: 0.0,
            compute_passes_per_step: 0.0,
            pass_times: true,
            simulated_seconds: 0.01,
            wall_seconds_per_simulated_second: 50.0,
            passes: vec![PassStat { name: "height", runs: 2, seconds: 0.002, dispatches: 0, commands: 0 }],
            quality: None,
            kernel: KernelChoice::Paper,
            smoothing_ratio: 3.0,
            integrator: Integrator::Leapfrog,
            cfl: 0.4,
            lattice: LatticeKind::Square,
            smoothing: Smoothing::Adaptive,
            max_smoothing_growth: 3.0,
        };
        let json = serde_json::to_value(&r).unwrap();
        let keys: Vec<&str> = json.as_object().unwrap().keys().map(String::as_str).collect();
        let want = [
            "adapter",
            "adapter_type",
            "backend",
            "cfl",
            "commands_per_step",
            "compute_passes_per_step",
            "integrator",
            "kernel",
            "lattice",
            "max_smoothing_growth",
            "particle_steps_per_s",
            "particles",
            "pass_times",
            "passes",
            "quality",
            "seconds",
            "simulated_seconds",
            "smoothing",
            "smoothing_ratio",
            "steps",
            "wall_seconds_per_simulated_second",
        ];
        assert_eq!(keys, want);
        let table = r.to_string();
        assert!(
            table.starts_with("cpu (test), 100 particles, kernel paper, smoothing ratio 3 adaptive, leapfrog, CFL 0.4, square lattice: 2 steps"),
            "{table}"
        );
        assert_eq!(
            (json["kernel"].as_str(), json["lattice"].as_str(), json["smoothing"].as_str(), json["quality"].as_null()),
            (Some("paper"), Some("square"), Some("adaptive"), Some(()))
        );
        assert!(table.contains("  height             1.000 ms/step\n"), "{table}");
        assert!(table.contains("50.000 wall s per simulated s"), "{table}");
    }

    #[test]
    fn a_preset_gives_the_knobs_and_the_flags_beside_it_win() {
        let args = |quality, cfl, smoothing_ratio| StepArgs {
            particles: 100,
            steps: 1,
            backend: BackendChoice::Cpu,
            quality,
            smoothing_ratio,
            kernel: None,
            integrator: None,
            artificial_viscosity: None,
            cfl,
            lattice: None,
            smoothing: None,
            max_smoothing_growth: None,
            pass_times: false,
        };
        let paper = args(Some(Quality::Paper), None, None).settings();
        assert_eq!((paper.smoothing_ratio, paper.kernel, paper.cfl), (2.0, KernelChoice::Paper, Some(0.25)));
        let mixed = args(Some(Quality::Paper), Some(0.4), Some(3.0)).settings();
        assert_eq!((mixed.smoothing_ratio, mixed.kernel, mixed.cfl), (3.0, KernelChoice::Paper, Some(0.4)));
        let plain = args(None, None, None).settings();
        assert_eq!(plain.time_step(), Quality::Balanced.settings().time_step());
        assert_eq!(plain.smoothing_ratio, Quality::Balanced.settings().smoothing_ratio);
    }
}
