//! `swp`'s command line: every subcommand and flag. The names are a contract that scripts
//! use; the names of kernels, integrators, cases and backends are the library's own
//! (`name()`), so there is one list of each.

use std::path::PathBuf;

use clap::builder::{PossibleValuesParser, TypedValueParser};
use clap::{Parser, Subcommand};
use swp::bench::accuracy::Case;
use swp::scene::{Integrator, Quality};
use swp::solver::BackendChoice;
use swp::sph::{KernelChoice, LatticeKind, Smoothing};
use swp::terrain::BedSlope;

/// `swp`'s flags.
#[derive(Parser)]
#[command(name = "swp", version, about = "Shallow Water Particles: simulate scenes, list presets, run benchmarks")]
pub struct Cli {
    /// Worker threads (default: one per core). Results do not depend on it.
    #[arg(long, global = true)]
    pub threads: Option<usize>,
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Subcommand)]
pub enum Command {
    /// Run a scene until a time and write heights.npy, particles.npy and meta.json.
    Simulate {
        /// Scene file (TOML). Give this, --preset or --resume.
        scene: Option<PathBuf>,
        /// Built-in scene instead of a file (see `swp presets`).
        #[arg(long, conflicts_with = "scene")]
        preset: Option<String>,
        /// Continue from a snapshot (`--save-every`'s, or one swpd's SaveScene or autosave
        /// wrote) instead of a scene.
        #[arg(long, conflicts_with_all = ["scene", "preset"])]
        resume: Option<PathBuf>,
        /// Write OUT/snapshot.swpsnap every this many simulated seconds and at the end.
        #[arg(long)]
        save_every: Option<f64>,
        /// Simulated time to stop at, s (default for presets: the preset's own).
        #[arg(long)]
        until: Option<f64>,
        /// Output folder; nothing is written to it unless the run succeeds.
        #[arg(long)]
        out: PathBuf,
        /// Backend: auto (a hardware GPU when there is one, else the CPU), cpu, or gpu (any
        /// adapter, a software one such as lavapipe included).
        #[arg(long, value_parser = backend(), default_value_t = BackendChoice::Auto)]
        backend: BackendChoice,
        /// Override `solver.max_particles`.
        #[arg(long)]
        max_particles: Option<u64>,
        /// Time every pass on the GPU backend too (timestamps between the passes, which split
        /// the step's one compute pass); the CPU backend always times them.
        #[arg(long)]
        pass_times: bool,
    },
    /// List the built-in scenes.
    Presets,
    /// List the GPU adapters this machine has, marking the one `--backend gpu` takes: name,
    /// kind, driver, the limits and features swp depends on.
    Adapters {
        /// Print one JSON array instead of the table.
        #[arg(long)]
        json: bool,
        /// Fail (exit status 1) unless a hardware adapter swp can run on is among them.
        #[arg(long)]
        require_hardware: bool,
    },
    /// Benchmarks.
    Bench {
        #[command(subcommand)]
        what: BenchCommand,
    },
}

/// `swp bench`'s subcommands.
#[derive(Subcommand)]
pub enum BenchCommand {
    /// Particle-steps per second of a dam-break-like scene.
    Step {
        /// Approximate number of water particles.
        #[arg(long, default_value_t = 65_536)]
        particles: usize,
        /// Timed steps (after 5 untimed ones).
        #[arg(long, default_value_t = 50)]
        steps: u64,
        /// Backend.
        #[arg(long, value_parser = backend(), default_value_t = BackendChoice::Cpu)]
        backend: BackendChoice,
        /// Quality preset the knobs start from (default: none, the scene defaults).
        #[arg(long, value_parser = one_of(&Quality::ALL, Quality::name))]
        quality: Option<Quality>,
        /// Smoothing ratio H/spacing (default: the preset's or the scene default).
        #[arg(long)]
        smoothing_ratio: Option<f64>,
        /// Kernel set (default: the preset's or the scene default).
        #[arg(long, value_parser = one_of(&KernelChoice::ALL, KernelChoice::name))]
        kernel: Option<KernelChoice>,
        /// Integrator (default: the preset's or the scene default).
        #[arg(long, value_parser = one_of(&Integrator::ALL, Integrator::name))]
        integrator: Option<Integrator>,
        /// Artificial viscosity α (default: the preset's or the scene default).
        #[arg(long)]
        artificial_viscosity: Option<f64>,
        /// CFL number of the adaptive step (default: the preset's or the scene default).
        #[arg(long)]
        cfl: Option<f64>,
        /// Seeding lattice (default: the scene default).
        #[arg(long, value_parser = one_of(&LatticeKind::ALL, LatticeKind::name))]
        lattice: Option<LatticeKind>,
        /// Smoothing length, fixed or adaptive (default: the scene default).
        #[arg(long, value_parser = one_of(&Smoothing::ALL, Smoothing::name))]
        smoothing: Option<Smoothing>,
        /// The adaptive smoothing length's cap on H / H₀ (default: the scene default).
        #[arg(long)]
        max_smoothing_growth: Option<f64>,
        /// Time every pass on the GPU backend too (timestamps between the passes, which split
        /// the step's one compute pass and cost time of their own); the CPU backend always
        /// times them.
        #[arg(long)]
        pass_times: bool,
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
    Accuracy(Box<AccuracyFlags>),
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
        /// Backend.
        #[arg(long, value_parser = backend(), default_value_t = BackendChoice::Cpu)]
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

/// A value parser that takes exactly the `name`s of `all` and lists them in `--help`.
fn one_of<T: Copy + Send + Sync + 'static>(
    all: &'static [T],
    name: fn(T) -> &'static str,
) -> impl TypedValueParser<Value = T> {
    PossibleValuesParser::new(all.iter().map(|&v| name(v)))
        .map(move |s| all.iter().copied().find(|&v| name(v) == s).expect("one of the possible values"))
}

/// `--backend`'s parser.
fn backend() -> impl TypedValueParser<Value = BackendChoice> {
    one_of(&BackendChoice::ALL, BackendChoice::name)
}

/// `swp bench accuracy`'s flags (boxed in [`BenchCommand`]: the matrix is by far its largest
/// variant).
#[derive(clap::Args)]
pub struct AccuracyFlags {
    /// Output folder (created; the three files are replaced whole).
    #[arg(long)]
    pub out: PathBuf,
    /// A small matrix for CI: two spacings, one setting of every other knob.
    #[arg(long)]
    pub smoke: bool,
    /// Another solver's runs to draw on the plot (CSV: case, solver, dx, wall_per_sim_second,
    /// l1; `scripts/anuga_dambreak.py` writes one).
    #[arg(long)]
    pub reference: Option<PathBuf>,
    /// Cases.
    #[arg(long, value_delimiter = ',', value_parser = one_of(&Case::ALL, Case::name), default_values_t = Case::ALL)]
    pub cases: Vec<Case>,
    /// Particle spacings, m (smoke: 0.04,0.02).
    #[arg(long, value_delimiter = ',', default_values_t = [0.04, 0.02, 0.01])]
    pub spacings: Vec<f64>,
    /// Smoothing ratios H / spacing (smoke: 2).
    #[arg(long, value_delimiter = ',', default_values_t = [2.0, 3.0, 4.0, 5.0])]
    pub ratios: Vec<f64>,
    /// Kernel sets (smoke: consistent).
    #[arg(long, value_delimiter = ',', value_parser = one_of(&KernelChoice::ALL, KernelChoice::name),
          default_values_t = KernelChoice::ALL)]
    pub kernels: Vec<KernelChoice>,
    /// Integrators (smoke: symplectic-euler).
    #[arg(long, value_delimiter = ',', value_parser = one_of(&Integrator::ALL, Integrator::name),
          default_values_t = Integrator::ALL)]
    pub integrators: Vec<Integrator>,
    /// CFL numbers (smoke: 0.25).
    #[arg(long, value_delimiter = ',', default_values_t = [0.25, 0.5])]
    pub cfls: Vec<f64>,
    /// Seeding lattices (smoke: the scene default, square).
    #[arg(long, alias = "lattice", value_delimiter = ',', value_parser = one_of(&LatticeKind::ALL, LatticeKind::name),
          default_values_t = LatticeKind::ALL)]
    pub lattices: Vec<LatticeKind>,
    /// Fixed or adaptive smoothing lengths (default and smoke: the scene default).
    #[arg(long, alias = "smoothing", value_delimiter = ',', value_parser = one_of(&Smoothing::ALL, Smoothing::name),
          default_values_t = [swp::scene::SolverSettings::default().smoothing])]
    pub smoothings: Vec<Smoothing>,
    /// Caps on H / H₀ of the adaptive smoothing length (default and smoke: the scene default).
    #[arg(long, alias = "max-smoothing-growth", value_delimiter = ',',
          default_values_t = [swp::scene::SolverSettings::default().max_smoothing_growth])]
    pub max_smoothing_growths: Vec<f64>,
    /// Ways of reading the bed's slope, for the terrain cases (smoke: point).
    #[arg(long, value_delimiter = ',', value_parser = one_of(&BedSlope::ALL, BedSlope::name),
          default_values_t = BedSlope::ALL)]
    pub bed_slopes: Vec<BedSlope>,
    /// Backend.
    #[arg(long, value_parser = backend(), default_value_t = BackendChoice::Cpu)]
    pub backend: BackendChoice,
}
