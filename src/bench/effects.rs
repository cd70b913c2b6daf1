//! `swp bench effects`: what each effect a scene can ask for costs. The same pond runs bare
//! (periodic on both axes: no walls, no viscosity, no objects, no output) and with one effect
//! at a time (1, 10 and 100 dynamic barrels among them), then with all of them; each variant reports its wall time per step, the passes
//! that ran and their time per step (from the step statistics), so the cost of an effect is
//! the passes it adds. Outputs are taken once per step, the most a scene can ask for.

use std::fmt;
use std::time::Instant;

use serde::Serialize;

use super::{median, passes_since, wire_name, BenchError};
use crate::field::{codec, RasterSpec};
use crate::input::{at_least_one, ArgError};
use crate::scene::{
    Boundary, Domain, ObjectSpec, OutputSettings, RasterMode, Scene, SolverSettings, TerrainKeys, WaterBody,
};
use crate::shm::{HeightPublisher, ShmSettings};
use crate::solver::{BackendChoice, Device, Solver};
use crate::terrain::{BedSlope, Layer};

/// Untimed steps before the timed blocks of each variant.
const WARMUP: usize = 5;

/// What to time.
#[derive(Debug, Clone)]
pub struct EffectsArgs {
    /// Approximate number of water particles.
    pub particles: usize,
    /// Steps per timed block.
    pub steps: u64,
    /// Timed blocks (the median is reported).
    pub reps: usize,
    /// Backend.
    pub backend: BackendChoice,
}

impl EffectsArgs {
    /// Refuses an empty pond, block or repetition count.
    pub fn check(&self) -> Result<(), ArgError> {
        at_least_one("--particles", self.particles)?;
        at_least_one("--steps", self.steps)?;
        at_least_one("--reps", self.reps).map(drop)
    }
}

/// One effect on top of the bare step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Variant {
    /// Nothing extra.
    Bare,
    /// Walls on both axes (mirror-image passes).
    Walls,
    /// `solver.viscosity > 0` (the viscous pass).
    Viscosity,
    /// A boat of virtual particles.
    Objects,
    /// One dynamic barrel.
    #[serde(rename = "bodies-1")]
    Bodies1,
    /// Ten dynamic barrels.
    #[serde(rename = "bodies-10")]
    Bodies10,
    /// A hundred dynamic barrels.
    #[serde(rename = "bodies-100")]
    Bodies100,
    /// Terrain (a plane and a bump), the slope read at the point (the default).
    Terrain,
    /// The same terrain with the kernel-smoothed slope (`bed_slope = "kernel"`).
    TerrainKernel,
    /// A height-field raster of the whole domain every step.
    HeightField,
    /// The raster written into a shared-memory sample every step.
    SharedMemory,
    /// The raster encoded as an SWPZ frame (1 mm) every step, as a stream needs.
    Streaming,
    /// Everything above at once but the barrels (each output rasters on its own, as the
    /// daemon's paths do).
    All,
}

impl Variant {
    const ALL: [Variant; 13] = [
        Variant::Bare,
        Variant::Walls,
        Variant::Viscosity,
        Variant::Objects,
        Variant::Bodies1,
        Variant::Bodies10,
        Variant::Bodies100,
        Variant::Terrain,
        Variant::TerrainKernel,
        Variant::HeightField,
        Variant::SharedMemory,
        Variant::Streaming,
        Variant::All,
    ];

    fn has(self, v: Variant) -> bool {
        self == v || (self == Variant::All && !matches!(v, Variant::Bare | Variant::TerrainKernel) && v.bodies() == 0)
    }

    /// Dynamic barrels in the pond.
    fn bodies(self) -> usize {
        match self {
            Variant::Bodies1 => 1,
            Variant::Bodies10 => 10,
            Variant::Bodies100 => 100,
            _ => 0,
        }
    }
}

/// Time per step of one pass.
#[derive(Debug, Clone, Serialize)]
pub struct PassTime {
    /// Pass name.
    pub name: &'static str,
    /// Milliseconds per step.
    pub ms_per_step: f64,
}

/// One variant's figures.
#[derive(Debug, Clone, Serialize)]
pub struct EffectRow {
    /// Which effect.
    pub variant: Variant,
    /// `"cpu"` or `"gpu"`: the backend the variant ran on.
    pub backend: &'static str,
    /// Device description ([`crate::solver::BackendInfo::adapter`]).
    pub adapter: String,
    /// Kind of device ([`crate::solver::BackendInfo::adapter_type`]).
    pub adapter_type: &'static str,
    /// Water particles.
    pub particles: usize,
    /// Median wall time per step, step and outputs, ms.
    pub ms_per_step: f64,
    /// `ms_per_step` over the bare variant's.
    pub relative: f64,
    /// Passes that ran (outputs included), ms per step each.
    pub passes: Vec<PassTime>,
    /// Output work outside the solver's passes (shared-memory transfer, SWPZ encoding), ms per step.
    pub output_ms_per_step: f64,
}

/// Every variant, bare first (the others are relative to it).
#[derive(Debug, Clone, Serialize)]
#[serde(transparent)]
pub struct EffectsReport(pub Vec<EffectRow>);

/// Checks `args` and runs every variant: `reps` timed blocks of `steps` steps each after a few
/// untimed steps.
pub fn run(args: &EffectsArgs) -> Result<EffectsReport, BenchError> {
    args.check()?;
    let &EffectsArgs { particles, steps, reps, backend } = args;
    let device = Device::choose(backend)?;
    let mut rows: Vec<EffectRow> = Vec::new();
    for variant in Variant::ALL {
        let scene = scene(particles, variant);
        let mut solver = device.solver(&scene, scene.seed()?, false)?;
        // What each effect's passes cost is this bench's question: the GPU times them too.
        solver.time_passes(true);
        let spec = RasterSpec::covering(
            scene.domain.min.into(),
            scene.domain.max.into(),
            scene.solver.spacing,
            RasterMode::Sum,
        );
        let mut shm = if variant.has(Variant::SharedMemory) {
            let settings =
                ShmSettings { prefix: format!("swp-bench-effects-{}", std::process::id()), ..ShmSettings::default() };
            Some(HeightPublisher::open(&settings, "scene", spec, 1e9)?)
        } else {
            None
        };
        let mut output = 0.0;
        let mut once = |solver: &mut dyn Solver, output: &mut f64| -> Result<(), BenchError> {
            solver.step(f64::INFINITY)?;
            if variant.has(Variant::HeightField) {
                std::hint::black_box(solver.raster(&spec)?);
            }
            if let Some(p) = shm.as_mut() {
                // The transfer alone: the publish less the raster it wrote into the sample.
                let (t, rastered) = (Instant::now(), raster_seconds(solver));
                let time = solver.time();
                p.publish(time, |spec, out| solver.raster_into(spec, out), &[])?;
                *output += t.elapsed().as_secs_f64() - (raster_seconds(solver) - rastered);
            }
            if variant.has(Variant::Streaming) {
                let field = solver.raster(&spec)?;
                let t = Instant::now();
                std::hint::black_box(codec::encode(&field.data, field.nx, field.ny, 1e-3)?);
                *output += t.elapsed().as_secs_f64();
            }
            Ok(())
        };
        for _ in 0..WARMUP {
            once(solver.as_mut(), &mut output)?;
        }
        output = 0.0;
        let before = solver.stats().passes();
        let mut per_step = Vec::with_capacity(reps);
        for _ in 0..reps {
            let t = Instant::now();
            for _ in 0..steps {
                once(solver.as_mut(), &mut output)?;
            }
            per_step.push(t.elapsed().as_secs_f64() * 1e3 / steps as f64);
        }
        let total = (steps * reps as u64) as f64;
        let passes = passes_since(&before, solver.stats().passes())
            .into_iter()
            .map(|p| PassTime { name: p.name, ms_per_step: p.seconds * 1e3 / total })
            .collect();
        let ms = median(per_step);
        let bare = rows.first().map_or(ms, |r| r.ms_per_step);
        let info = solver.backend();
        rows.push(EffectRow {
            variant,
            backend: info.backend,
            adapter: info.adapter,
            adapter_type: info.adapter_type,
            particles: solver.particles()?.len(),
            ms_per_step: ms,
            relative: ms / bare,
            passes,
            output_ms_per_step: output * 1e3 / total,
        });
    }
    Ok(EffectsReport(rows))
}

/// One line per variant: its time per step, relative to bare, and its passes.
impl fmt::Display for EffectsReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for r in &self.0 {
            let passes: Vec<String> = r.passes.iter().map(|p| format!("{} {:.2}", p.name, p.ms_per_step)).collect();
            writeln!(
                f,
                "{:<14} {:>8.2} ms/step ({:.2}×)  output {:.2} ms  passes: {}",
                wire_name(r.variant),
                r.ms_per_step,
                r.relative,
                r.output_ms_per_step,
                passes.join(", ")
            )?;
        }
        Ok(())
    }
}

/// Seconds the solver has spent rastering.
fn raster_seconds(solver: &dyn Solver) -> f64 {
    solver.stats().passes().iter().find(|p| p.name == "raster").map_or(0.0, |p| p.seconds)
}

/// The pond of about `particles` particles, 0.3 m deep, with `variant`'s effect.
fn scene(particles: usize, variant: Variant) -> Scene {
    let solver = SolverSettings {
        spacing: 0.02,
        viscosity: if variant.has(Variant::Viscosity) { 1e-3 } else { 0.0 },
        bed_slope: if variant == Variant::TerrainKernel { BedSlope::Kernel } else { BedSlope::Point },
        max_particles: (particles as u64 * 2).max(1000),
        ..SolverSettings::default()
    };
    let side = (particles as f64).sqrt().ceil() * solver.spacing;
    let boundary = if variant.has(Variant::Walls) { Boundary::Wall } else { Boundary::Periodic };
    let boat = || {
        let toml = format!(
            "box = {{ center = [{0}, {0}], size = [0.5, 0.2], angle = 0.3 }}\nvelocity = [1.0, 0.0]\n",
            side / 2.0
        );
        toml::from_str::<ObjectSpec>(&toml).expect("a valid object")
    };
    let mut object = if variant.has(Variant::Objects) { vec![boat()] } else { vec![] };
    object.extend(barrels(variant.bodies(), side));
    Scene {
        domain: Domain { min: [0.0, 0.0], max: [side, side], boundary_x: boundary, boundary_y: boundary },
        solver,
        water: vec![WaterBody::rect([0.0, 0.0], [side, side], 0.3)],
        object,
        output: OutputSettings::default(),
        terrain: match variant.has(Variant::Terrain) || variant == Variant::TerrainKernel {
            true => TerrainKeys {
                layers: vec![
                    Layer::Plane { origin: [0.0, 0.0], elevation: 0.0, slope: [0.01, 0.0] },
                    Layer::Bump { center: [side / 2.0, side / 2.0], radius: side / 4.0, height: 0.1 },
                ],
                ..TerrainKeys::default()
            },
            false => TerrainKeys::default(),
        },
    }
}

/// `n` dynamic barrels (discs of 10 kg, at most 0.1 m in radius) on a square grid over a pond
/// `side` wide, each set moving at 0.5 m/s in its own direction, so that they push water, turn
/// and meet.
fn barrels(n: usize, side: f64) -> Vec<ObjectSpec> {
    let k = (n as f64).sqrt().ceil() as usize;
    let pitch = side / k as f64;
    (0..n)
        .map(|i| {
            let (x, y) = (((i % k) as f64 + 0.5) * pitch, ((i / k) as f64 + 0.5) * pitch);
            let heading = std::f64::consts::TAU * i as f64 / n as f64;
            let toml = format!(
                "circle = {{ center = [{x}, {y}], radius = {} }}\ndynamic = true\nmass = 10.0\nvelocity = [{}, {}]\n",
                (pitch / 4.0).min(0.1),
                0.5 * heading.cos(),
                0.5 * heading.sin()
            );
            toml::from_str::<ObjectSpec>(&toml).expect("a valid object")
        })
        .collect()
}
