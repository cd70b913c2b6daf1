//! Benchmarks behind `swp bench`: figures, not pass/fail tests.

use std::time::Instant;

use serde::Serialize;

use crate::scene::{Boundary, Domain, OutputSettings, Scene, SolverSettings, WaterBody};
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
        water: vec![WaterBody::rect([0.0, 0.0], [lx, ly], 1.0)],
        object: vec![],
        output: OutputSettings::default(),
    }
}

/// A 1D channel `length` long for the analytic problems: walls at the ends, periodic across,
/// 16 spacings wide; each body's rectangle spans the width.
pub fn channel(length: f64, solver: SolverSettings, water: Vec<WaterBody>) -> Scene {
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
            max: [length, width],
            boundary_x: Boundary::Wall,
            boundary_y: Boundary::Periodic,
        },
        solver,
        water,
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
                dispatches: p.dispatches - old.map_or(0, |b| b.dispatches),
                commands: p.commands - old.map_or(0, |b| b.commands),
            }
        })
        .filter(|p| p.runs > 0)
        .collect();
    let info = solver.backend();
    let particles = solver.diagnostics()?.particles;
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

/// One row of `swp bench codec` (`--json` prints a list of these).
#[derive(Debug, Clone, Serialize)]
pub struct CodecBench {
    /// Frame width and height, cells.
    pub size: usize,
    /// Requested bound, m.
    pub max_error: f64,
    /// Raw float32 bytes.
    pub raw_bytes: usize,
    /// SWPZ bytes.
    pub encoded_bytes: usize,
    /// `raw_bytes / encoded_bytes`.
    pub ratio: f64,
    /// Median encode time, ms.
    pub encode_ms: f64,
    /// Median decode time, ms.
    pub decode_ms: f64,
    /// Largest decoding error measured, m.
    pub measured_max_error: f64,
}

/// The height fields `swp bench codec` compresses: the `pond-boat` preset simulated for
/// `seconds` on the CPU, rastered over its whole 4 m domain at each of `sizes`² cells.
pub fn codec_fields(seconds: f64, sizes: &[usize]) -> Result<Vec<crate::field::HeightField>, StepError> {
    let scene = crate::scene::preset("pond-boat").expect("built in").scene().expect("presets are valid");
    let mut solver = crate::solver::CpuSolver::new(&scene).expect("presets seed");
    solver.advance_to(seconds, &mut |_| {})?;
    let (lo, hi) = scene.output_region();
    sizes
        .iter()
        .map(|&n| {
            let cell = (hi[0] - lo[0]) / n as f64;
            let spec = crate::field::RasterSpec {
                origin: lo.into(),
                cell,
                nx: n,
                ny: n,
                mode: crate::scene::RasterMode::Normalized,
            };
            Ok(solver.raster(&spec)?)
        })
        .collect()
}

/// The median of timings (the upper one of an even count), as every benchmark reports them.
/// `v` must not be empty.
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Encodes and decodes `field` `reps` times at `max_error`; medians of the times.
pub fn time_codec(field: &crate::field::HeightField, max_error: f64, reps: usize) -> CodecBench {
    use crate::field::codec;
    let (mut enc, mut dec) = (Vec::new(), Vec::new());
    let mut frame = Vec::new();
    let mut decoded = Vec::new();
    for _ in 0..reps.max(1) {
        let t = Instant::now();
        frame = codec::encode(&field.data, field.nx, field.ny, max_error).expect("a valid field");
        enc.push(t.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        decoded = codec::decode(&frame).expect("our own frame").data;
        dec.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let worst = field.data.iter().zip(&decoded).map(|(a, b)| (*a as f64 - *b as f64).abs()).fold(0.0, f64::max);
    let raw = field.data.len() * 4;
    CodecBench {
        size: field.nx,
        max_error,
        raw_bytes: raw,
        encoded_bytes: frame.len(),
        ratio: raw as f64 / frame.len() as f64,
        encode_ms: median(enc),
        decode_ms: median(dec),
        measured_max_error: worst,
    }
}
