//! `swp`: run scenes and benchmarks from the command line. The work is the library's
//! ([`swp::simulate`], [`swp::bench`]); this parses flags, draws progress bars and prints.
//!
//! Exit status: 0 on success, 2 for bad input (scene, arguments, a refused time step),
//! 1 for anything else (I/O, a diverged simulation).

mod cli;

use std::fmt::Display;
use std::io::{IsTerminal, Write};
use std::process::ExitCode;

use clap::Parser;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde::Serialize;

use cli::{BenchCommand, Cli, Command};
use swp::bench::accuracy::{AccuracyArgs, Matrix};
use swp::bench::codec::CodecArgs;
use swp::bench::effects::EffectsArgs;
use swp::bench::load::LoadArgs;
use swp::bench::shm::ShmArgs;
use swp::bench::step::StepArgs;
use swp::bench::{accuracy, codec, effects, load, shm, step};
use swp::input::{within, IsInput};
use swp::scene::PRESETS;
use swp::simulate::SimulateArgs;

/// An error with the exit status it should give.
struct Failure {
    status: u8,
    error: anyhow::Error,
}

/// A library error says whose fault it is.
impl<E: IsInput + std::error::Error + Send + Sync + 'static> From<E> for Failure {
    fn from(e: E) -> Self {
        Failure { status: if e.is_input() { 2 } else { 1 }, error: e.into() }
    }
}

impl Failure {
    /// The machine's fault: stdout gone, no threads.
    fn other(error: impl Into<anyhow::Error>) -> Failure {
        Failure { status: 1, error: error.into() }
    }
}

fn main() -> ExitCode {
    swp::solver::gpu::quiet_vulkan_loader();
    swp::logs::init(swp::logs::LogFormat::Text, "warn");
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("error: {:#}", f.error);
            ExitCode::from(f.status)
        }
    }
}

fn run(cli: Cli) -> Result<(), Failure> {
    let threads = cli.threads.map(|n| within("--threads", n, swp::par::max_threads())).transpose()?;
    swp::par::pool()
        .num_threads(threads.unwrap_or(0))
        .build_global()
        .map_err(|e| Failure::other(anyhow::Error::new(e).context("starting worker threads")))?;
    match cli.command {
        Command::Presets => {
            let lines: Vec<String> = PRESETS
                .iter()
                .map(|p| format!("{:<20} {} (default --until {} s)\n", p.name, p.summary, p.until))
                .collect();
            say(lines.concat())
        }
        Command::Adapters { json, require_hardware } => {
            let adapters = swp::solver::gpu::adapters();
            print(&adapters, json)?;
            if require_hardware && !adapters.has_hardware() {
                return Err(Failure::other(anyhow::anyhow!("no hardware GPU adapter that swp can run on")));
            }
            Ok(())
        }
        Command::Simulate { scene, preset, resume, save_every, until, out, backend, max_particles, pass_times } => {
            let args =
                SimulateArgs { scene, preset, resume, save_every, until, out, backend, max_particles, pass_times };
            let simulation = args.load()?;
            let until = simulation.until();
            let bar = progress_bar(until > 0.0, "{bar:40} {percent:>3}% t={msg} eta {eta}");
            bar.set_length(1000);
            let done = simulation.run(&mut |t| {
                bar.set_position((1000.0 * t / until) as u64);
                bar.set_message(format!("{t:.3} s"));
            });
            bar.finish_and_clear();
            say(done?)
        }
        Command::Bench { what } => bench(what),
    }
}

fn bench(what: BenchCommand) -> Result<(), Failure> {
    match what {
        BenchCommand::Step {
            particles,
            steps,
            backend,
            quality,
            smoothing_ratio,
            kernel,
            integrator,
            artificial_viscosity,
            cfl,
            lattice,
            smoothing,
            max_smoothing_growth,
            pass_times,
            json,
        } => {
            let args = StepArgs {
                particles,
                steps,
                backend,
                quality,
                smoothing_ratio,
                kernel,
                integrator,
                artificial_viscosity,
                cfl,
                lattice,
                smoothing,
                max_smoothing_growth,
                pass_times,
            };
            print(&step::run(&args)?, json)
        }
        BenchCommand::Load { streams, stream_rate, moves, seconds, rounds, network_threads, tick_hz, json } => {
            let args = LoadArgs { streams, stream_rate, moves, seconds, rounds, network_threads, tick_hz };
            print(&load::run(&args)?, json)
        }
        BenchCommand::Accuracy(flags) => {
            let f = *flags;
            let matrix = Matrix {
                cases: f.cases,
                spacings: f.spacings,
                ratios: f.ratios,
                kernels: f.kernels,
                integrators: f.integrators,
                cfls: f.cfls,
                lattices: f.lattices,
                smoothings: f.smoothings,
                growths: f.max_smoothing_growths,
                bed_slopes: f.bed_slopes,
            };
            let command = std::env::args().collect::<Vec<_>>().join(" ");
            let args = AccuracyArgs {
                out: f.out,
                matrix,
                smoke: f.smoke,
                reference: f.reference,
                backend: f.backend,
                command,
            };
            let bar = progress_bar(true, "{bar:40} {pos}/{len} {msg} eta {eta}");
            let report = accuracy::run(&args, &mut |done, total, case, k| {
                bar.set_length(total as u64);
                bar.set_position(done as u64);
                bar.set_message(format!(
                    "{case} s={} H/s={} {} {} {}",
                    k.spacing, k.smoothing_ratio, k.kernel, k.lattice, k.smoothing
                ));
            });
            bar.finish_and_clear();
            say(report?)
        }
        BenchCommand::Effects { particles, steps, reps, backend, json } => {
            print(&effects::run(&EffectsArgs { particles, steps, reps, backend })?, json)
        }
        BenchCommand::Shm { sizes, seconds, json } => print(&shm::run(&ShmArgs { sizes, seconds })?, json),
        BenchCommand::Codec { sizes, bounds, reps, dump, json } => {
            print(&codec::run(&CodecArgs { sizes, bounds, reps, dump })?, json)
        }
    }
}

/// A progress bar on stderr where `show` and stderr is a terminal; hidden otherwise, so that
/// logs and pipes stay clean.
fn progress_bar(show: bool, template: &str) -> ProgressBar {
    if show && std::io::stderr().is_terminal() {
        let bar = ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr());
        bar.set_style(ProgressStyle::with_template(template).expect("valid template"));
        bar
    } else {
        ProgressBar::hidden()
    }
}

/// A report as its table, or with `--json` as one line of JSON.
fn print(report: &(impl Serialize + Display), json: bool) -> Result<(), Failure> {
    if json {
        let line = serde_json::to_string(report)
            .map_err(|e| Failure::other(anyhow::Error::new(e).context("encoding JSON")))?;
        say(line + "\n")
    } else {
        say(report)
    }
}

/// Writes `text` to stdout, returning an error instead of panicking when stdout is gone.
fn say(text: impl Display) -> Result<(), Failure> {
    write!(std::io::stdout().lock(), "{text}").map_err(Failure::other)
}
