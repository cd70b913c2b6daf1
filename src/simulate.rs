//! `swp simulate`: a scene file or a built-in preset run on a backend to a time, and its
//! height field, particles and `meta.json` written all or nothing ([`crate::output`]).
//!
//! Everything that can be refused is refused first — the scene read and validated, the time
//! and the output folder checked — so that bad input costs no simulation and writes nothing.

use std::fmt;
use std::path::PathBuf;
use std::time::Instant;

use crate::field::next_due;
use crate::field::RasterSpec;
use crate::input::{ArgError, IsInput};
use crate::output::{check_out_dir, write_outputs, Meta, OutputError, Outputs};
use crate::scene::{preset, Scene, SceneError, PRESETS};
use crate::snapshot::file::{write_atomically, WriteError};
use crate::snapshot::Snapshot;
use crate::solver::{BackendChoice, BackendError, Device, DeviceError, StepError, TIME_SLACK};
use crate::world::{Start, World, WorldError};
use std::sync::atomic::AtomicBool;

/// What to simulate, as the command line gives it.
#[derive(Debug, Clone, Default)]
pub struct SimulateArgs {
    /// Scene file (TOML); give this, `preset` or `resume`.
    pub scene: Option<PathBuf>,
    /// Built-in scene instead of a file.
    pub preset: Option<String>,
    /// A snapshot to continue from instead of a scene (`swp simulate --resume`).
    pub resume: Option<PathBuf>,
    /// Write `snapshot.swpsnap` into the output folder every this many simulated seconds, and
    /// at the end (`--save-every`).
    pub save_every: Option<f64>,
    /// Simulated time to stop at, s (default for presets: the preset's own).
    pub until: Option<f64>,
    /// Output folder.
    pub out: PathBuf,
    /// Backend.
    pub backend: BackendChoice,
    /// Override of `solver.max_particles`.
    pub max_particles: Option<u64>,
    /// Time every pass on the GPU too (`--pass-times`): timestamps between the passes.
    pub pass_times: bool,
}

/// Why a simulation did not run or its outputs were not written.
#[derive(Debug, thiserror::Error)]
pub enum SimulateError {
    /// Neither a scene file nor a preset was given.
    #[error("give a scene file, --preset NAME or --resume SNAPSHOT")]
    NoScene,
    /// The snapshot to resume from is refused.
    #[error("{path}")]
    Snapshot {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        #[source]
        source: crate::snapshot::SnapshotError,
    },
    /// The world could not be built or saved (a snapshot whose state does not fit its scene).
    #[error(transparent)]
    World(#[from] WorldError),
    /// A snapshot file could not be written.
    #[error(transparent)]
    SaveSnapshot(#[from] WriteError),
    /// No preset of that name.
    #[error("no preset `{name}`; presets are: {}", PRESETS.iter().map(|p| p.name).collect::<Vec<_>>().join(", "))]
    UnknownPreset {
        /// The name asked for.
        name: String,
    },
    /// An argument is out of range (`--until`).
    #[error(transparent)]
    Arg(#[from] ArgError),
    /// The scene file could not be read.
    #[error("reading {path}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The scene file is not UTF-8 text, as TOML must be: the file's fault, not the machine's,
    /// so bad input like a scene that does not parse.
    #[error("{path} is not UTF-8 text (line {line})")]
    NotUtf8 {
        /// The file.
        path: PathBuf,
        /// 1-based line of the first byte that is not.
        line: usize,
        /// Where it is.
        #[source]
        source: std::str::Utf8Error,
    },
    /// The scene file is refused.
    #[error("in {path}")]
    InFile {
        /// The file.
        path: PathBuf,
        /// What is wrong with it (it names the key).
        #[source]
        source: SceneError,
    },
    /// The scene is refused (a preset with `max_particles` overridden, say).
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// No solver on the backend asked for.
    #[error(transparent)]
    Backend(#[from] BackendError),
    /// A step failed.
    #[error(transparent)]
    Step(#[from] StepError),
    /// The device did not hand back the state to write (a GPU read-back failed): nothing is
    /// written rather than a field of zeros.
    #[error(transparent)]
    Device(#[from] DeviceError),
    /// The outputs could not be written.
    #[error(transparent)]
    Output(#[from] OutputError),
}

impl IsInput for SimulateError {
    fn is_input(&self) -> bool {
        match self {
            SimulateError::NoScene
            | SimulateError::UnknownPreset { .. }
            | SimulateError::Arg(_)
            | SimulateError::NotUtf8 { .. }
            | SimulateError::InFile { .. }
            | SimulateError::Snapshot { .. }
            | SimulateError::Scene(_) => true,
            SimulateError::World(WorldError::Backend(e)) => e.is_input(),
            SimulateError::World(WorldError::Step(e)) => e.is_input(),
            SimulateError::World(e) => !matches!(e, WorldError::Solver(_)),
            SimulateError::Backend(e) => e.is_input(),
            SimulateError::Step(e) => e.is_input(),
            SimulateError::Read { .. }
            | SimulateError::Device(_)
            | SimulateError::Output(_)
            | SimulateError::SaveSnapshot(_) => false,
        }
    }
}

/// A checked simulation: the scene (or snapshot) read and valid, the time finite, the folder
/// usable.
#[derive(Debug, Clone)]
pub struct Simulation {
    start: Start,
    until: f64,
    out: PathBuf,
    backend: BackendChoice,
    save_every: Option<f64>,
    pass_times: bool,
}

/// The file `--save-every` writes in the output folder.
pub const SNAPSHOT_FILE: &str = "snapshot.swpsnap";

impl SimulateArgs {
    /// Reads the scene and checks everything that can be checked before simulating.
    pub fn load(&self) -> Result<Simulation, SimulateError> {
        if let Some(every) = self.save_every {
            if !(every.is_finite() && every > 0.0) {
                return Err(ArgError::new(
                    "--save-every",
                    format!("must be a positive number of seconds, got {every}"),
                )
                .into());
            }
        }
        let (mut start, default_until) = match (&self.scene, &self.preset, &self.resume) {
            (None, None, Some(path)) => {
                let bytes = std::fs::read(path).map_err(|source| SimulateError::Read { path: path.clone(), source })?;
                let limits = crate::snapshot::Limits::for_counts(u32::MAX as u64, crate::terrain::MAX_HEIGHTMAP_CELLS);
                let snapshot = Snapshot::decode(&bytes, &limits)
                    .map_err(|source| SimulateError::Snapshot { path: path.clone(), source })?;
                (Start::Snapshot(Box::new(snapshot)), None)
            }
            (Some(path), None, None) => {
                let bytes = std::fs::read(path).map_err(|source| SimulateError::Read { path: path.clone(), source })?;
                let text = std::str::from_utf8(&bytes).map_err(|source| SimulateError::NotUtf8 {
                    path: path.clone(),
                    line: bytes[..source.valid_up_to()].iter().filter(|&&b| b == b'\n').count() + 1,
                    source,
                })?;
                // A heightmap the scene names is read relative to the scene file.
                let dir = path.parent().unwrap_or(std::path::Path::new("."));
                let scene = Scene::from_toml_in(text, dir)
                    .map_err(|source| SimulateError::InFile { path: path.clone(), source })?;
                (Start::Scene(Box::new(scene)), None)
            }
            (None, Some(name), None) => {
                let p = preset(name).ok_or_else(|| SimulateError::UnknownPreset { name: name.clone() })?;
                (Start::Scene(Box::new(p.scene()?)), Some(p.until))
            }
            _ => return Err(SimulateError::NoScene),
        };
        let until = self
            .until
            .or(default_until)
            .ok_or_else(|| ArgError::new("--until", "is required for scene files and snapshots"))?;
        let from = match &start {
            Start::Snapshot(s) => s.time,
            Start::Scene(_) => 0.0,
        };
        if !(until.is_finite() && until >= from) {
            return Err(
                ArgError::new("--until", format!("must be a finite time of at least {from} s, got {until}")).into()
            );
        }
        if let Some(limit) = self.max_particles {
            start.scene_mut().solver.max_particles = limit;
        }
        check_out_dir(&self.out)?;
        Ok(Simulation {
            start,
            until,
            out: self.out.clone(),
            backend: self.backend,
            save_every: self.save_every,
            pass_times: self.pass_times,
        })
    }
}

/// What a simulation did and where it went.
#[derive(Debug, Clone)]
pub struct Simulated {
    /// `meta.json`, as written.
    pub meta: Meta,
    /// The output folder.
    pub out: PathBuf,
}

/// One line: the time reached, the steps, the wall time, the particles, the folder.
impl fmt::Display for Simulated {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let m = &self.meta;
        writeln!(
            f,
            "simulated {:.4} s in {} steps ({:.2} s wall), {} particles; wrote {}",
            m.time,
            m.steps,
            m.wall_seconds,
            m.particles,
            self.out.display()
        )
    }
}

impl Simulation {
    /// Simulated time to stop at, s.
    pub fn until(&self) -> f64 {
        self.until
    }

    /// Runs the scene to the time, `progress` hearing the simulated time now and then, and
    /// writes the outputs.
    pub fn run(&self, progress: &mut dyn FnMut(f64)) -> Result<Simulated, SimulateError> {
        let started = Instant::now();
        let device = Device::choose(self.backend)?;
        let fallback = self.backend == BackendChoice::Auto;
        let mut world = self.start.clone().build(device, fallback, &AtomicBool::new(false)).map_err(unwrap_world)?;
        world.time_passes(self.pass_times);
        let scene = self.start.scene();
        tracing::info!(particles = world.solver().diagnostics()?.particles, until = self.until, "simulating");
        match self.save_every {
            None => world.solver_mut().advance_to(self.until, progress)?,
            Some(every) => self.advance_saving(&mut world, every, progress)?,
        }
        let stats = &world.stats();
        let solver = world.solver_mut();
        let spec = RasterSpec::of_scene(scene);
        let heights = solver.raster(&spec)?;
        let terrain = scene.bed().map(|bed| bed.raster(&spec, scene.domain.min.into()));
        let particles = solver.particles()?;
        let objects = crate::solver::objects::states(solver)?;
        let (d, info) = (solver.diagnostics()?, solver.backend());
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
            pass_times: solver.times_passes(),
            backend: info.backend,
            adapter: info.adapter,
            adapter_type: info.adapter_type,
            dt_min: stats.dt_min,
            dt_max: stats.dt_max,
            particle_columns: ["x", "y", "h", "u", "v"],
            terrain: terrain.is_some(),
            diagnostics: d,
        };
        let outputs = Outputs {
            heights: &heights,
            terrain: terrain.as_ref(),
            particles: &particles,
            objects: &objects,
            meta: &meta,
        };
        write_outputs(&self.out, &outputs)?;
        Ok(Simulated { meta, out: self.out.clone() })
    }

    /// Steps to the end as a run without snapshots does (the same steps), writing the
    /// snapshot at the first step (or GPU batch) past each multiple of `every` seconds and at
    /// the end: a run that is stopped loses little more than `every` of simulated time, and
    /// `--resume` goes on from where it got to.
    fn advance_saving(
        &self,
        world: &mut World,
        every: f64,
        progress: &mut dyn FnMut(f64),
    ) -> Result<(), SimulateError> {
        std::fs::create_dir_all(&self.out).map_err(|source| OutputError::Io { path: self.out.clone(), source })?;
        let path = self.out.join(SNAPSHOT_FILE);
        loop {
            let before = world.solver().time();
            let due = next_due(before, 1.0 / every);
            world.solver_mut().advance_while(self.until, &mut |t| {
                progress(t);
                t < due - TIME_SLACK
            })?;
            let bytes = world.save()?.encode().map_err(WorldError::from)?;
            write_atomically(&path, &bytes)?;
            // Done, or (as `advance_to` ends) no time left that a step can take.
            let now = world.solver().time();
            if now >= self.until - TIME_SLACK || now <= before {
                return Ok(());
            }
        }
    }
}

/// A world's error as the simulation's own where it has one (a refused scene, no device).
fn unwrap_world(e: WorldError) -> SimulateError {
    match e {
        WorldError::Scene(e) => SimulateError::Scene(e),
        WorldError::Backend(e) => SimulateError::Backend(e),
        e => SimulateError::World(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(scene: Option<&str>, preset: Option<&str>, until: Option<f64>) -> SimulateArgs {
        SimulateArgs {
            scene: scene.map(PathBuf::from),
            preset: preset.map(String::from),
            until,
            out: PathBuf::from("/nonexistent/out"),
            backend: BackendChoice::Cpu,
            ..SimulateArgs::default()
        }
    }

    #[test]
    fn bad_arguments_are_the_input_and_a_missing_file_is_not() {
        let refused = |a: SimulateArgs| a.load().expect_err("refused");
        let e = refused(args(None, Some("nope"), None));
        assert!(e.is_input() && e.to_string().contains("pond-boat"), "{e}");
        assert!(matches!(refused(args(None, None, None)), SimulateError::NoScene));
        let e = refused(args(None, Some("pond-boat"), Some(f64::NAN)));
        assert!(e.is_input() && e.to_string().starts_with("--until"), "{e}");
        let e = refused(args(Some("/nonexistent/scene.toml"), None, Some(1.0)));
        assert!(matches!(e, SimulateError::Read { .. }) && !e.is_input());
        let ok = args(None, Some("pond-boat"), None).load().unwrap();
        assert_eq!(ok.until(), preset("pond-boat").unwrap().until);
    }
}
