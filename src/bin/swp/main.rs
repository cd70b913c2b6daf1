//! `swp`: run scenes and benchmarks from the command line.
//!
//! Exit status: 0 on success, 2 for bad input (scene, arguments, a refused time step),
//! 1 for anything else (I/O, a diverged simulation).

mod accuracy;
mod cpu;
mod effects;
mod ipc;
mod load;

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use swp::bench::{dam_break_scene, time_steps};
use swp::field::RasterSpec;
use swp::output::{check_out_dir, write_outputs, Meta};
use swp::scene::{preset, Integrator, Scene, SceneError, SolverSettings, PRESETS};
use swp::solver::gpu::GpuError;
use swp::solver::{make_solver, BackendChoice, BackendError, StepError};
use swp::sph::KernelChoice;

#[derive(Parser)]
#[command(name = "swp", version, about = "Shallow Water Particles: simulate scenes, list presets, run benchmarks")]
struct Cli {
    /// Worker threads (default: one per core). Results do not depend on it.
    #[arg(long, global = true)]
    threads: Option<usize>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scene until a time and write heights.npy, particles.npy and meta.json.
    Simulate {
        /// Scene file (TOML). Give this or --preset.
        scene: Option<PathBuf>,
        /// Built-in scene instead of a file (see `swp presets`).
        #[arg(long, conflicts_with = "scene")]
        preset: Option<String>,
        /// Simulated time to stop at, s (default for presets: the preset's own).
        #[arg(long)]
        until: Option<f64>,
        /// Output folder; nothing is written to it unless the run succeeds.
        #[arg(long)]
        out: PathBuf,
        /// Backend: auto (a hardware GPU when there is one, else the CPU), cpu, or gpu (any
        /// adapter, a software one such as lavapipe included).
        #[arg(long, default_value = "auto")]
        backend: BackendChoice,
        /// Override `solver.max_particles`.
        #[arg(long)]
        max_particles: Option<u64>,
    },
    /// List the built-in scenes.
    Presets,
    /// Benchmarks.
    Bench {
        #[command(subcommand)]
        what: BenchCommand,
    },
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Particle-steps per second of a dam-break-like scene.
    Step {
        /// Approximate number of water particles.
        #[arg(long, default_value_t = 65_536)]
        particles: usize,
        /// Timed steps (after 5 untimed ones).
        #[arg(long, default_value_t = 50)]
        steps: u64,
        /// Backend: cpu, gpu (any adapter, lavapipe included) or auto (a hardware GPU when
        /// there is one).
        #[arg(long, default_value = "cpu")]
        backend: BackendChoice,
        /// Smoothing ratio H/spacing (default: the scene default).
        #[arg(long)]
        smoothing_ratio: Option<f64>,
        /// Kernel set (default: the scene default).
        #[arg(long, value_parser = ["paper", "consistent"])]
        kernel: Option<String>,
        /// Integrator (default: the scene default).
        #[arg(long, value_parser = ["symplectic-euler", "leapfrog"])]
        integrator: Option<String>,
        /// Artificial viscosity α (default: the scene default).
        #[arg(long)]
        artificial_viscosity: Option<f64>,
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// A scene's step rate in a daemon on loopback, alone and under streams and MoveObject calls.
    Load {
        /// Height-field streams.
        #[arg(long, default_value_t = 32)]
        streams: usize,
        /// Frames per wall second per stream.
        #[arg(long, default_value_t = 30.0)]
        stream_rate: f64,
        /// MoveObject calls per second.
        #[arg(long, default_value_t = 500.0)]
        moves: f64,
        /// Seconds per phase (without and with load).
        #[arg(long, default_value_t = 1.5)]
        seconds: f64,
        /// Rounds of a phase without and a phase with load; the cost is the median round's.
        #[arg(long, default_value_t = 5)]
        rounds: usize,
        /// Threads serving gRPC, as swpd's `network_threads` (0: its default).
        #[arg(long, default_value_t = 0)]
        network_threads: usize,
        /// Ticks per second of the generator's game loop, which sends its share of the
        /// MoveObject calls each tick, all at once (`--tick-hz` equal to `--moves`: one call
        /// at a time, evenly spaced).
        #[arg(long, default_value_t = 60.0)]
        tick_hz: f64,
        /// Print one JSON object instead of a summary.
        #[arg(long)]
        json: bool,
    },
    /// Error against analytic solutions and the wall time it costs, over a matrix of knobs:
    /// writes runs.csv, summary.md and pareto.svg.
    Accuracy {
        /// Output folder (created; the three files are replaced whole).
        #[arg(long)]
        out: PathBuf,
        /// A small matrix for CI: two spacings, one setting of every other knob.
        #[arg(long)]
        smoke: bool,
        /// Another solver's runs to draw on the plot (CSV: case, solver, dx, wall_per_sim_second,
        /// l1; `scripts/anuga_dambreak.py` writes one).
        #[arg(long)]
        reference: Option<PathBuf>,
        /// Cases.
        #[arg(long, value_delimiter = ',', value_parser = ["ritter", "stoker", "standing-wave", "circular-dam-break"],
              default_values_t = ["ritter".to_string(), "stoker".into(), "standing-wave".into(), "circular-dam-break".into()])]
        cases: Vec<String>,
        /// Particle spacings, m (smoke: 0.04,0.02).
        #[arg(long, value_delimiter = ',', default_values_t = [0.04, 0.02, 0.01])]
        spacings: Vec<f64>,
        /// Smoothing ratios H / spacing (smoke: 2).
        #[arg(long, value_delimiter = ',', default_values_t = [2.0, 3.0, 4.0])]
        ratios: Vec<f64>,
        /// Kernel sets (smoke: consistent).
        #[arg(long, value_delimiter = ',', value_parser = ["paper", "consistent"],
              default_values_t = ["paper".to_string(), "consistent".into()])]
        kernels: Vec<String>,
        /// Integrators (smoke: symplectic-euler).
        #[arg(long, value_delimiter = ',', value_parser = ["symplectic-euler", "leapfrog"],
              default_values_t = ["symplectic-euler".to_string(), "leapfrog".into()])]
        integrators: Vec<String>,
        /// CFL numbers (smoke: 0.25).
        #[arg(long, value_delimiter = ',', default_values_t = [0.25, 0.5])]
        cfls: Vec<f64>,
        /// Backend: cpu, gpu (any adapter, lavapipe included) or auto (a hardware GPU when
        /// there is one).
        #[arg(long, default_value = "cpu")]
        backend: BackendChoice,
    },
    /// What each effect costs: a pond bare and with walls, viscosity, objects, height-field
    /// output, shared memory, streaming, and all of them; per-pass times per step.
    Effects {
        /// Approximate number of water particles.
        #[arg(long, default_value_t = 65_536)]
        particles: usize,
        /// Steps per timed block.
        #[arg(long, default_value_t = 20)]
        steps: u64,
        /// Timed blocks (the median is reported).
        #[arg(long, default_value_t = 5)]
        reps: usize,
        /// Backend: cpu, gpu (any adapter, lavapipe included) or auto (a hardware GPU when
        /// there is one).
        #[arg(long, default_value = "cpu")]
        backend: BackendChoice,
        /// Print a JSON list instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// The same frames through shared memory and through StreamHeightField on loopback:
    /// latency and throughput.
    Shm {
        /// Frame sizes (square), cells.
        #[arg(long, value_delimiter = ',', default_values_t = [256, 1024])]
        sizes: Vec<usize>,
        /// Seconds each path is measured for.
        #[arg(long, default_value_t = 3.0)]
        seconds: f64,
        /// Print a JSON list instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Ratio and speed of the SWPZ height-field codec on frames of a simulated pond.
    Codec {
        /// Frame sizes (square), cells.
        #[arg(long, value_delimiter = ',', default_values_t = [256, 1024])]
        sizes: Vec<usize>,
        /// Bounds, m.
        #[arg(long, value_delimiter = ',', default_values_t = [1e-3, 1e-4])]
        bounds: Vec<f64>,
        /// Timed repetitions (the median is reported).
        #[arg(long, default_value_t = 21)]
        reps: usize,
        /// Also write each field as DIR/field-N.f32 (little-endian, row-major) for
        /// scripts/bench_zfp.py.
        #[arg(long)]
        dump: Option<PathBuf>,
        /// Print a JSON list instead of a table.
        #[arg(long)]
        json: bool,
    },
}

/// An error with the exit status it should give.
struct Failure {
    status: u8,
    error: anyhow::Error,
}

impl<E: Into<anyhow::Error>> From<E> for Failure {
    fn from(e: E) -> Self {
        let error = e.into();
        let input = error.downcast_ref::<SceneError>().is_some()
            || matches!(
                error.downcast_ref::<BackendError>(),
                Some(BackendError::Scene(_)) | Some(BackendError::Gpu(GpuError::Unsupported(_)))
            )
            || matches!(error.downcast_ref::<StepError>(), Some(StepError::Unstable { .. }))
            || error.downcast_ref::<BadInput>().is_some();
        Failure { status: if input { 2 } else { 1 }, error }
    }
}

#[derive(Debug, thiserror::Error)]
#[error("{0}")]
struct BadInput(String);

/// `println!` that returns an error instead of panicking when stdout is gone (a closed pipe
/// ends the program quietly; see `main`).
macro_rules! say {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout().lock(), $($t)*).map_err(Failure::from)?;
    }};
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into()))
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("error: {:#}", f.error);
            ExitCode::from(f.status)
        }
    }
}

fn run(cli: Cli) -> Result<(), Failure> {
    if cli.threads == Some(0) {
        return Err(BadInput("--threads must be at least 1".into()).into());
    }
    swp::par::pool().num_threads(cli.threads.unwrap_or(0)).build_global().context("starting worker threads")?;
    match cli.command {
        Command::Presets => {
            for p in PRESETS {
                say!("{:<20} {} (default --until {} s)", p.name, p.summary, p.until);
            }
            Ok(())
        }
        Command::Simulate { scene, preset: name, until, out, backend, max_particles } => {
            let (mut scene, until) = load_scene(scene, name, until)?;
            if let Some(limit) = max_particles {
                scene.solver.max_particles = limit;
            }
            check_out_dir(&out)?;
            simulate(&scene, until, &out, backend)
        }
        Command::Bench {
            what: BenchCommand::Load { streams, stream_rate, moves, seconds, rounds, network_threads, tick_hz, json },
        } => {
            let rates =
                [("--stream-rate", stream_rate), ("--moves", moves), ("--seconds", seconds), ("--tick-hz", tick_hz)];
            if let Some((flag, v)) = rates.into_iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
                return Err(BadInput(format!("{flag} must be positive and finite, got {v}")).into());
            }
            if rounds == 0 {
                return Err(BadInput("--rounds must be at least 1".into()).into());
            }
            // At least one tick in a phase, and one call a tick.
            if !(tick_hz * seconds >= 1.0 && tick_hz <= moves) {
                return Err(BadInput(format!(
                    "--tick-hz {tick_hz} must be at least 1 / --seconds ({}) and at most --moves ({moves})",
                    1.0 / seconds
                ))
                .into());
            }
            let load = load::Load { streams, stream_rate, moves, seconds, rounds, tick_hz };
            // The daemon's runtime, as swpd makes it (the load generator has its own).
            let config = swp::service::Config { network_threads, ..Default::default() };
            let runtime = config.runtime().context("starting the runtime")?;
            let r = runtime.block_on(load::run(load, config))?;
            if json {
                say!("{}", serde_json::to_string(&r).context("encoding JSON")?);
            } else {
                say!(
                    "{} particles: {:.0} steps/s alone, {:.0} steps/s under {} streams at {} Hz and {:.0} MoveObject/s in {} ticks/s: {:.1} % slower (median of {} rounds)",
                    r.particles,
                    r.idle_steps_per_s,
                    r.loaded_steps_per_s,
                    r.streams,
                    r.stream_rate,
                    r.moves_per_s,
                    r.tick_hz,
                    100.0 * r.load_cost,
                    r.rounds
                );
                say!(
                    "frames: {} received, {} dropped; latency p50 {:.2} ms, p90 {:.2} ms, p99 {:.2} ms, max {:.2} ms",
                    r.frames_received,
                    r.frames_dropped,
                    r.latency_ms.p50,
                    r.latency_ms.p90,
                    r.latency_ms.p99,
                    r.latency_ms.max
                );
                if let Some(cpu) = r.cpu_loaded {
                    say!(
                        "CPU cores under load: solver {:.2}, scene {:.3}, encoder {:.3}, network {:.3}, generator {:.3}",
                        cpu.solver,
                        cpu.scene,
                        cpu.encoder,
                        cpu.network,
                        cpu.generator
                    );
                }
                if !r.generator_kept_up {
                    say!(
                        "warning: the load generator fell behind ({:.0} of {} MoveObject/s, {} of {:.0} frames): the cost is of a lighter load",
                        r.moves_per_s,
                        load.moves,
                        r.frames_received,
                        r.frames_due
                    );
                }
            }
            Ok(())
        }
        Command::Bench {
            what:
                BenchCommand::Accuracy {
                    out,
                    smoke,
                    reference,
                    cases,
                    spacings,
                    ratios,
                    kernels,
                    integrators,
                    cfls,
                    backend,
                },
        } => {
            let mut matrix = accuracy::Matrix {
                cases: cases.iter().filter_map(|c| swp::accuracy::Case::from_name(c)).collect(),
                spacings,
                ratios,
                kernels: kernels.iter().map(|k| kernel_named(k)).collect(),
                integrators: integrators.iter().map(|i| integrator_named(i)).collect(),
                cfls,
            };
            if smoke {
                matrix = accuracy::Matrix {
                    spacings: vec![0.04, 0.02],
                    ratios: vec![2.0],
                    kernels: vec![KernelChoice::Consistent],
                    integrators: vec![Integrator::SymplecticEuler],
                    cfls: vec![0.25],
                    ..matrix
                };
            }
            let positive = |v: &[f64]| !v.is_empty() && v.iter().all(|x| x.is_finite() && *x > 0.0);
            if !(positive(&matrix.spacings) && positive(&matrix.ratios) && positive(&matrix.cfls)) {
                return Err(BadInput("--spacings, --ratios and --cfls must be positive numbers".into()).into());
            }
            let refs = match &reference {
                Some(path) => accuracy::read_reference(path).map_err(|e| BadInput(format!("--reference: {e:#}")))?,
                None => Vec::new(),
            };
            std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
            let device = swp::solver::Device::choose(backend)?;
            let rows = accuracy::run(&matrix, &device)?;
            let command: Vec<String> = std::env::args().collect();
            let front = accuracy::front_set(&rows);
            accuracy::write(&out, "runs.csv", &accuracy::csv(&rows, &front))?;
            accuracy::write(&out, "summary.md", &accuracy::markdown(&rows, &front, &command.join(" ")))?;
            accuracy::write(&out, "pareto.svg", &accuracy::svg(&rows, &front, &refs))?;
            say!("{} runs: {}/runs.csv, summary.md, pareto.svg", rows.len(), out.display());
            Ok(())
        }
        Command::Bench { what: BenchCommand::Effects { particles, steps, reps, backend, json } } => {
            if particles == 0 || steps == 0 || reps == 0 {
                return Err(BadInput("--particles, --steps and --reps must be at least 1".into()).into());
            }
            let device = swp::solver::Device::choose(backend)?;
            let rows = effects::run(particles, steps, reps, &device)?;
            if json {
                say!("{}", serde_json::to_string(&rows).context("encoding JSON")?);
            } else {
                for r in &rows {
                    let passes: Vec<String> =
                        r.passes.iter().map(|p| format!("{} {:.2}", p.name, p.ms_per_step)).collect();
                    say!(
                        "{:<14} {:>8.2} ms/step ({:.2}×)  output {:.2} ms  passes: {}",
                        wire_name(r.variant),
                        r.ms_per_step,
                        r.relative,
                        r.output_ms_per_step,
                        passes.join(", ")
                    );
                }
            }
            Ok(())
        }
        Command::Bench { what: BenchCommand::Shm { sizes, seconds, json } } => {
            if !(seconds.is_finite() && seconds > 0.0) || sizes.iter().any(|&n| n == 0 || n > 4096) {
                return Err(BadInput("--seconds must be positive and --sizes within 1..=4096".into()).into());
            }
            let runtime = tokio::runtime::Runtime::new().context("starting the runtime")?;
            let rows = runtime.block_on(ipc::run(&sizes, seconds))?;
            if json {
                say!("{}", serde_json::to_string(&rows).context("encoding JSON")?);
            } else {
                say!("frame  path        frames/s  latency p50 / p99 ms  bytes/frame  raster ms  shared memory");
                for r in &rows {
                    say!(
                        "{:>5}² {:<10} {:>9.1}  {:>8.3} / {:>8.3}     {:>11.0}  {:>9.2}  {}",
                        r.size,
                        wire_name(r.path),
                        r.frames_per_s,
                        r.latency_ms.p50,
                        r.latency_ms.p99,
                        r.bytes_per_frame,
                        r.raster_ms,
                        if r.shared_memory_bytes > 0 {
                            let mib = |b: u64| b as f64 / 1048576.0;
                            format!(
                                "{:.2} MiB ({:.2} MiB in /dev/shm)",
                                mib(r.shared_memory_bytes),
                                mib(r.dev_shm_bytes)
                            )
                        } else {
                            "-".into()
                        }
                    );
                }
            }
            Ok(())
        }
        Command::Bench { what: BenchCommand::Codec { sizes, bounds, reps, dump, json } } => {
            bench_codec(&sizes, &bounds, reps, dump, json)
        }
        Command::Bench {
            what:
                BenchCommand::Step {
                    particles,
                    steps,
                    backend,
                    smoothing_ratio,
                    kernel,
                    integrator,
                    artificial_viscosity,
                    json,
                },
        } => {
            let mut settings = SolverSettings::default();
            if let Some(r) = smoothing_ratio {
                settings.smoothing_ratio = r;
            }
            if let Some(k) = kernel {
                settings.kernel = kernel_named(&k);
            }
            if let Some(i) = integrator {
                settings.integrator = integrator_named(&i);
            }
            if let Some(alpha) = artificial_viscosity {
                settings.artificial_viscosity = alpha;
            }
            settings.max_particles = settings.max_particles.max(particles as u64 * 2);
            let scene = dam_break_scene(particles, settings.clone());
            let mut solver = make_solver(backend, &scene)?;
            let result = time_steps(solver.as_mut(), 5, steps)?;
            if json {
                say!("{}", serde_json::to_string(&result).context("encoding JSON")?);
            } else {
                say!(
                    "{} ({}), {} particles, kernel {}, smoothing ratio {}: {} steps in {:.3} s = {:.2} M particle-steps/s",
                    result.backend,
                    result.adapter,
                    result.particles,
                    settings.kernel.name(),
                    settings.smoothing_ratio,
                    result.steps,
                    result.seconds,
                    result.particle_steps_per_s / 1e6
                );
                for p in &result.passes {
                    say!("  {:<14} {:>9.3} ms/step", p.name, 1e3 * p.seconds / p.runs as f64);
                }
            }
            Ok(())
        }
    }
}

fn bench_codec(sizes: &[usize], bounds: &[f64], reps: usize, dump: Option<PathBuf>, json: bool) -> Result<(), Failure> {
    if sizes.iter().any(|&n| n == 0 || n > 8192) {
        return Err(BadInput("--sizes must be between 1 and 8192".into()).into());
    }
    if bounds.iter().any(|&e| !(e.is_finite() && e > 0.0)) {
        return Err(BadInput("--bounds must be positive".into()).into());
    }
    let fields = swp::bench::codec_fields(2.0, sizes)?;
    if let Some(dir) = dump {
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        for f in &fields {
            let bytes: Vec<u8> = f.data.iter().flat_map(|v| v.to_le_bytes()).collect();
            let path = dir.join(format!("field-{}.f32", f.nx));
            std::fs::write(&path, bytes).with_context(|| format!("writing {}", path.display()))?;
        }
    }
    let rows: Vec<_> =
        fields.iter().flat_map(|f| bounds.iter().map(move |&e| swp::bench::time_codec(f, e, reps))).collect();
    if json {
        say!("{}", serde_json::to_string(&rows).context("encoding JSON")?);
    } else {
        say!("| frame | bound | raw | SWPZ | ratio | encode | decode | max error |");
        say!("|---|---|---|---|---|---|---|---|");
        for r in &rows {
            say!(
                "| {0}² | {1} mm | {2} kB | {3:.1} kB | {4:.1}× | {5:.2} ms | {6:.2} ms | {7:.3} mm |",
                r.size,
                r.max_error * 1e3,
                r.raw_bytes / 1024,
                r.encoded_bytes as f64 / 1024.0,
                r.ratio,
                r.encode_ms,
                r.decode_ms,
                r.measured_max_error * 1e3
            );
        }
    }
    Ok(())
}

fn load_scene(file: Option<PathBuf>, name: Option<String>, until: Option<f64>) -> Result<(Scene, f64), Failure> {
    let (scene, default_until) = match (file, name) {
        (Some(path), None) => {
            let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
            let scene = Scene::from_toml(&text).with_context(|| format!("in {}", path.display()))?;
            (scene, None)
        }
        (None, Some(name)) => {
            let p = preset(&name).ok_or_else(|| {
                let names: Vec<_> = PRESETS.iter().map(|p| p.name).collect();
                BadInput(format!("no preset `{name}`; presets are: {}", names.join(", ")))
            })?;
            (p.scene()?, Some(p.until))
        }
        _ => return Err(BadInput("give a scene file or --preset NAME".into()).into()),
    };
    let until = until.or(default_until).ok_or_else(|| BadInput("--until is required for scene files".into()))?;
    if !(until.is_finite() && until >= 0.0) {
        return Err(BadInput(format!("--until must be a finite time of at least 0, got {until}")).into());
    }
    Ok((scene, until))
}

/// The kernel set a `--kernel` value (checked by clap: "paper" or "consistent") names.
fn kernel_named(name: &str) -> KernelChoice {
    if name == "paper" {
        KernelChoice::Paper
    } else {
        KernelChoice::Consistent
    }
}

/// The integrator a `--integrator` value (checked by clap) names.
fn integrator_named(name: &str) -> Integrator {
    if name == "leapfrog" {
        Integrator::Leapfrog
    } else {
        Integrator::SymplecticEuler
    }
}

/// The name a unit enum has in `--json` output, for the tables.
fn wire_name(v: impl serde::Serialize) -> String {
    serde_json::to_value(v).ok().and_then(|v| v.as_str().map(String::from)).unwrap_or_default()
}

fn simulate(scene: &Scene, until: f64, out: &std::path::Path, backend: BackendChoice) -> Result<(), Failure> {
    let started = Instant::now();
    let mut solver = make_solver(backend, scene)?;
    tracing::info!(particles = solver.diagnostics()?.particles, until, "simulating");
    let bar = if std::io::stderr().is_terminal() && until > 0.0 {
        let bar = ProgressBar::with_draw_target(Some(1000), ProgressDrawTarget::stderr());
        bar.set_style(
            ProgressStyle::with_template("{bar:40} {percent:>3}% t={msg} eta {eta}").expect("valid template"),
        );
        bar
    } else {
        ProgressBar::hidden()
    };
    solver.advance_to(until, &mut |t| {
        bar.set_position((1000.0 * t / until) as u64);
        bar.set_message(format!("{t:.3} s"));
    })?;
    bar.finish_and_clear();
    let spec = RasterSpec::of_scene(scene);
    let heights = solver.raster(&spec)?;
    let particles = solver.particles()?;
    let d = solver.diagnostics()?;
    let stats = solver.stats();
    let info = solver.backend();
    let meta = Meta {
        origin: heights.origin,
        cell: heights.cell,
        nx: heights.nx,
        ny: heights.ny,
        time: solver.time(),
        steps: stats.steps,
        particles: d.particles,
        total_volume: d.volume,
        outflow_volume: d.outflow_volume,
        wall_seconds: started.elapsed().as_secs_f64(),
        passes: stats.passes(),
        backend: info.backend,
        adapter: info.adapter,
        dt_min: stats.dt_min,
        dt_max: stats.dt_max,
        particle_columns: ["x", "y", "h", "u", "v"],
        diagnostics: d,
    };
    write_outputs(out, &heights, &particles, &meta)?;
    say!(
        "simulated {:.4} s in {} steps ({:.2} s wall), {} particles; wrote {}",
        meta.time,
        meta.steps,
        meta.wall_seconds,
        meta.particles,
        out.display()
    );
    Ok(())
}
