//! The analytic cases of the study behind `swp bench accuracy`, run for a choice of knobs,
//! measured against their exact solutions next to the wall time that bought the result.
//!
//! Cases (all on a flat bed, gravity 9.81):
//! - [`Case::Ritter`]: dry-bed dam break, 1 m of water in the left half of a 10 m channel, at
//!   0.4 s. Errors of the y-averaged raster profile and of the particle heights against
//!   [`Ritter`]; front error: the exact front minus the furthest particle (SPH fronts lag).
//! - [`Case::Stoker`]: wet-bed dam break, 1 m against 0.1 m, at 0.4 s, against [`Stoker`].
//! - [`Case::StandingWave`]: the first seiche of a 2 m basin 0.5 m deep, 1 cm amplitude, run
//!   for 3¼ periods (to a crest): period error (from the mode's upward zero crossings),
//!   amplitude kept (third crest over first), and the error of the surface *elevation*
//!   `h − D` against [`Seiche`] at the end (relative to the wave, not to the depth, which
//!   would make any error look small).
//! - [`Case::CircularDamBreak`]: a 0.5 m column 1 m deep released on a dry 4 m floor, at
//!   0.15 s: the mean front radius against `R0 + 2√(g h0) t`, its spread over 16 angular
//!   sectors, and two measures of the rastered radial profile's symmetry (axes against
//!   diagonals, and the spread over 24 sectors: see [`Measurement::angular_spread`]). No
//!   closed-form height: height errors are not given.
//!
//! Over terrain (the knob `bed_slope` matters only here):
//! - [`Case::Thacker`]: Thacker's planar oscillation in a paraboloid 0.1 m deep and 1 m in
//!   radius, the water's centroid circling 0.5 m off its centre, for one period (4.49 s): the
//!   rastered depth over the basin against [`Thacker`]'s, the particles' heights, the period
//!   error from the centroid's phase and the orbit's radius kept (as the amplitude).
//! - [`Case::LakeAtRest`]: a lake 0.3 m deep over a bump 0.1 m high in a 2 m walled basin,
//!   for 5 s: how fast the water that should be still moves (root-mean-square speed at the
//!   end, over the wave speed, ranks the runs), and the rastered depth against `0.3 − b`.

use std::time::Instant;

use glam::DVec2;
use serde::Serialize;

use crate::analytic::{Ritter, Seiche, Stoker, Thacker};
use crate::field::{HeightField, RasterSpec};
use crate::input::IsInput;
use crate::scene::{
    Boundary, CircleKeys, Domain, Integrator, OutputSettings, RasterMode, Scene, SolverSettings, Surface, SurfacePlane,
    TerrainKeys, WaterBody,
};
use crate::solver::{BackendError, Device, Solver, StepError};
use crate::sph::{KernelChoice, LatticeKind, Smoothing};
use crate::terrain::{BedSlope, Layer};

const G: f64 = 9.81;

/// A problem with an exact answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Case {
    /// Dry-bed dam break.
    Ritter,
    /// Wet-bed dam break.
    Stoker,
    /// Standing wave in a closed basin.
    StandingWave,
    /// Circular dam break on a dry floor.
    CircularDamBreak,
    /// Thacker's planar oscillation in a paraboloid bowl.
    Thacker,
    /// A lake at rest over a bump.
    LakeAtRest,
}

impl Case {
    /// Every case, in the study's order.
    pub const ALL: [Case; 6] =
        [Case::Ritter, Case::Stoker, Case::StandingWave, Case::CircularDamBreak, Case::Thacker, Case::LakeAtRest];

    /// The name on the command line and in the outputs.
    pub fn name(self) -> &'static str {
        match self {
            Case::Ritter => "ritter",
            Case::Stoker => "stoker",
            Case::StandingWave => "standing-wave",
            Case::CircularDamBreak => "circular-dam-break",
            Case::Thacker => "thacker",
            Case::LakeAtRest => "lake-at-rest",
        }
    }

    /// Whether the case runs over terrain (where the knob `bed_slope` means something).
    pub fn has_terrain(self) -> bool {
        matches!(self, Case::Thacker | Case::LakeAtRest)
    }

    /// The case called `name` (as reference files spell it).
    pub fn from_name(name: &str) -> Option<Case> {
        Case::ALL.into_iter().find(|c| c.name() == name)
    }

    /// The error that ranks runs of this case: relative L1 of the height profile (of the depth
    /// field for Thacker's bowl), for the circular dam break the relative front-radius error,
    /// for the lake at rest the root-mean-square speed over the wave speed `√(g D)` (the
    /// water should be still).
    pub fn headline(self, m: &Measurement) -> f64 {
        match self {
            Case::CircularDamBreak => m.front_error.map_or(f64::NAN, |e| e.abs() / m.front_exact.unwrap_or(1.0)),
            Case::LakeAtRest => m.speed_rms.map_or(f64::NAN, |v| v / (G * LAKE_LEVEL).sqrt()),
            _ => m.l1.unwrap_or(f64::NAN),
        }
    }

    /// What [`Case::headline`] measures, for the plot's axis.
    pub fn headline_label(self) -> &'static str {
        match self {
            Case::CircularDamBreak => "front radius error",
            Case::LakeAtRest => "rms speed / wave speed",
            Case::Thacker => "relative L1 depth error",
            _ => "relative L1 height error",
        }
    }

    fn scene(self, knobs: &Knobs) -> Scene {
        let solver = SolverSettings {
            spacing: knobs.spacing,
            smoothing_ratio: knobs.smoothing_ratio,
            kernel: knobs.kernel,
            integrator: knobs.integrator,
            cfl: Some(knobs.cfl),
            lattice: knobs.lattice,
            smoothing: knobs.smoothing,
            max_smoothing_growth: knobs.max_smoothing_growth,
            bed_slope: knobs.bed_slope,
            dt: None,
            ..SolverSettings::default()
        };
        let (rect, channel) = (WaterBody::rect, super::super::channel);
        // The channel makes each body span its width.
        let width = 16.0 * knobs.spacing;
        match self {
            Case::Ritter => channel(10.0, solver, vec![rect([0.0, 0.0], [5.0, width], 1.0)]),
            Case::Stoker => {
                channel(10.0, solver, vec![rect([0.0, 0.0], [5.0, width], 1.0), rect([5.0, 0.0], [10.0, width], 0.1)])
            }
            // Damping would take the amplitude the case measures.
            Case::StandingWave => channel(
                SEICHE.length,
                SolverSettings { artificial_viscosity: 0.0, ..solver },
                vec![rect([0.0, 0.0], [SEICHE.length, width], SEICHE.depth)],
            ),
            Case::CircularDamBreak => Scene {
                domain: Domain {
                    min: [0.0, 0.0],
                    max: [4.0, 4.0],
                    boundary_x: Boundary::Wall,
                    boundary_y: Boundary::Wall,
                },
                solver,
                water: vec![WaterBody {
                    rect: None,
                    rotated: None,
                    circle: Some(CircleKeys { center: [2.0, 2.0], radius: CIRCLE_R0 }),
                    polygon: None,
                    depth: Some(1.0),
                    surface: None,
                    velocity: [0.0, 0.0],
                }],
                object: vec![],
                output: OutputSettings::default(),
                terrain: Default::default(),
            },
            Case::Thacker => {
                let k = THACKER.eta * THACKER.h0 / (THACKER.a * THACKER.a);
                let surface =
                    SurfacePlane { elevation: -k * THACKER.eta, slope: [2.0 * k, 0.0], origin: THACKER.center };
                let bowl = Layer::Paraboloid { center: THACKER.center, radius: THACKER.a, depth: THACKER.h0 };
                basin([4.0, 4.0], solver, bowl, Surface::Plane(surface), THACKER.velocity(0.0))
            }
            Case::LakeAtRest => basin([2.0, 2.0], solver, LAKE_BUMP, Surface::Level(LAKE_LEVEL), [0.0, 0.0]),
        }
    }

    /// Simulated time the case runs to.
    fn end(self) -> f64 {
        match self {
            Case::Ritter | Case::Stoker => 0.4,
            Case::StandingWave => 3.25 * SEICHE.period(),
            Case::CircularDamBreak => 0.15,
            Case::Thacker => THACKER.period(),
            Case::LakeAtRest => 5.0,
        }
    }
}

/// A walled basin of `size` over `layer`, filled to `surface` and moving at `velocity`.
fn basin(size: [f64; 2], solver: SolverSettings, layer: Layer, surface: Surface, velocity: [f64; 2]) -> Scene {
    Scene {
        domain: Domain { min: [0.0, 0.0], max: size, boundary_x: Boundary::Wall, boundary_y: Boundary::Wall },
        solver,
        water: vec![WaterBody {
            depth: None,
            surface: Some(surface),
            velocity,
            ..WaterBody::rect([0.0, 0.0], size, 0.0)
        }],
        object: vec![],
        output: OutputSettings::default(),
        terrain: TerrainKeys { layers: vec![layer], ..TerrainKeys::default() },
    }
}

impl std::fmt::Display for Case {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

const SEICHE: Seiche = Seiche { length: 2.0, depth: 0.5, amplitude: 0.01, g: G };
const CIRCLE_R0: f64 = 0.5;
const THACKER: Thacker = Thacker { h0: 0.1, a: 1.0, eta: 0.5, center: [2.0, 2.0], g: G };
const LAKE_BUMP: Layer = Layer::Bump { center: [1.0, 1.0], radius: 0.5, height: 0.1 };
const LAKE_LEVEL: f64 = 0.3;

/// The knobs a run is made with.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Knobs {
    /// Particle spacing, m.
    pub spacing: f64,
    /// H / spacing.
    pub smoothing_ratio: f64,
    /// Kernel set.
    pub kernel: KernelChoice,
    /// Time integrator.
    pub integrator: Integrator,
    /// CFL number of the adaptive step.
    pub cfl: f64,
    /// Seeding lattice.
    pub lattice: LatticeKind,
    /// Fixed or adaptive smoothing length.
    pub smoothing: Smoothing,
    /// The adaptive smoothing length's cap on `H / H₀`.
    pub max_smoothing_growth: f64,
    /// How the bed term reads the ground's slope (terrain cases only).
    pub bed_slope: BedSlope,
}

impl Knobs {
    /// The knobs of solver settings (the study's runs take adaptive steps: the default CFL
    /// number where the settings give none).
    pub fn of(s: &SolverSettings) -> Knobs {
        Knobs {
            spacing: s.spacing,
            smoothing_ratio: s.smoothing_ratio,
            kernel: s.kernel,
            integrator: s.integrator,
            cfl: s.cfl.unwrap_or(crate::scene::DEFAULT_CFL),
            lattice: s.lattice,
            smoothing: s.smoothing,
            max_smoothing_growth: s.max_smoothing_growth,
            bed_slope: s.bed_slope,
        }
    }
}

/// One run of one case: its errors and what they cost. Errors a case does not define are
/// `None`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Measurement {
    /// The case.
    pub case: Case,
    /// `"cpu"` or `"gpu"`.
    pub backend: &'static str,
    /// The device ([`crate::solver::BackendInfo::adapter`]).
    pub adapter: String,
    /// Its kind ([`crate::solver::BackendInfo::adapter_type`]): a software GPU's times are
    /// not a card's.
    pub adapter_type: &'static str,
    /// The knobs.
    #[serde(flatten)]
    pub knobs: Knobs,
    /// Water particles.
    pub particles: usize,
    /// Steps taken.
    pub steps: u64,
    /// Simulated seconds.
    pub sim_seconds: f64,
    /// Wall seconds stepping (seeding and measuring excluded).
    pub wall_seconds: f64,
    /// Wall seconds per simulated second: the price.
    pub wall_per_sim_second: f64,
    /// Mean time step, s.
    pub dt_mean: f64,
    /// Relative L1 error of the height profile (raster, y-averaged for the channels).
    pub l1: Option<f64>,
    /// Relative L2 error of the same profile.
    pub l2: Option<f64>,
    /// Relative L∞ error (largest error over the largest exact height).
    pub linf: Option<f64>,
    /// Relative L1 error of the particles' own heights against the exact height where each is.
    pub particle_l1: Option<f64>,
    /// Relative L2 error of the particles' heights.
    pub particle_l2: Option<f64>,
    /// Relative L∞ error of the particles' heights.
    pub particle_linf: Option<f64>,
    /// Exact front position (radius for the circular case), m.
    pub front_exact: Option<f64>,
    /// Exact front minus the simulated one, m (positive: the simulated front lags).
    pub front_error: Option<f64>,
    /// Standing wave: relative period error.
    pub period_error: Option<f64>,
    /// Standing wave: amplitude of the last peak over the first.
    pub amplitude_kept: Option<f64>,
    /// Circular dam break: spread of the front radius over 16 sectors, (max − min) / mean.
    pub asymmetry: Option<f64>,
    /// Circular dam break: the radial height profile along the axes against the one along the
    /// diagonals, `Σ_r |h_axis − h_diagonal| / Σ_r ½(h_axis + h_diagonal)`: 0 for water that
    /// spreads as a circle, large for one that spreads as a square (blind to a six-fold
    /// pattern; see `angular_spread`).
    pub profile_asymmetry: Option<f64>,
    /// Circular dam break: the radial profile's spread over 24 angular sectors,
    /// `Σ_r mean_k |h_rk − h̄_r| / Σ_r h̄_r`: 0 for a circle, whatever the symmetry of a
    /// departure from it.
    pub angular_spread: Option<f64>,
    /// Lake at rest: the water's root-mean-square speed at the end, m/s (exact: 0).
    pub speed_rms: Option<f64>,
}

/// Why a run could not be made.
#[derive(Debug, thiserror::Error)]
pub enum AccuracyError {
    /// The knobs make an invalid scene.
    #[error("{case}")]
    Scene {
        /// The case.
        case: &'static str,
        /// Why.
        source: crate::scene::SceneError,
    },
    /// The backend could not run it.
    #[error("{case}")]
    Backend {
        /// The case.
        case: &'static str,
        /// Why.
        source: BackendError,
    },
    /// A step failed.
    #[error("{case}")]
    Step {
        /// The case.
        case: &'static str,
        /// Why.
        source: StepError,
    },
}

impl IsInput for AccuracyError {
    fn is_input(&self) -> bool {
        match self {
            AccuracyError::Scene { .. } => true,
            AccuracyError::Backend { source, .. } => source.is_input(),
            AccuracyError::Step { source, .. } => source.is_input(),
        }
    }
}

/// Relative L1, L2 and L∞ errors of `sim` against `exact`.
pub fn norms(sim: &[f64], exact: &[f64]) -> (f64, f64, f64) {
    let (mut d1, mut e1, mut d2, mut e2, mut dmax, mut emax) = (0.0, 0.0, 0.0, 0.0, 0.0f64, 0.0f64);
    for (a, b) in sim.iter().zip(exact) {
        let d = (a - b).abs();
        (d1, e1, d2, e2) = (d1 + d, e1 + b.abs(), d2 + d * d, e2 + b * b);
        (dmax, emax) = (dmax.max(d), emax.max(b.abs()));
    }
    (d1 / e1, (d2 / e2).sqrt(), dmax / emax)
}

/// Runs `case` with `knobs` on `device`.
pub fn measure(case: Case, knobs: Knobs, device: &Device) -> Result<Measurement, AccuracyError> {
    let name = case.name();
    let scene = case.scene(&knobs);
    let mut seeding = scene.seed().map_err(|source| AccuracyError::Scene { case: name, source })?;
    if case == Case::StandingWave {
        for (x, u) in seeding.particles.pos.iter().zip(seeding.particles.vel.iter_mut()) {
            u.x = SEICHE.velocity(x.x as f64) as f32;
        }
    }
    let mut solver =
        device.solver(&scene, seeding, false).map_err(|source| AccuracyError::Backend { case: name, source })?;
    let step = |e| AccuracyError::Step { case: name, source: e };
    let read = |e: crate::solver::DeviceError| step(e.into());
    let particles = solver.particles().map_err(read)?.len();
    let end = case.end();
    let started = Instant::now();
    let mut wave = Vec::new();
    if case == Case::StandingWave {
        // The mode's amplitude after every step: the projection of the surface on cos(πx/L).
        while solver.time() < end - crate::solver::TIME_SLACK {
            solver.step_toward(end).map_err(step)?;
            wave.push((solver.time(), seiche_mode(solver.as_ref()).map_err(read)?));
        }
    } else {
        solver.advance_to(end, &mut |_| {}).map_err(step)?;
    }
    let wall_seconds = started.elapsed().as_secs_f64();
    let steps = solver.stats().steps;
    let info = solver.backend();
    let mut m = Measurement {
        case,
        backend: info.backend,
        adapter: info.adapter,
        adapter_type: info.adapter_type,
        knobs,
        particles,
        steps,
        sim_seconds: solver.time(),
        wall_seconds,
        wall_per_sim_second: wall_seconds / solver.time(),
        dt_mean: solver.time() / steps.max(1) as f64,
        l1: None,
        l2: None,
        linf: None,
        particle_l1: None,
        particle_l2: None,
        particle_linf: None,
        front_exact: None,
        front_error: None,
        period_error: None,
        amplitude_kept: None,
        asymmetry: None,
        profile_asymmetry: None,
        angular_spread: None,
        speed_rms: None,
    };
    let t = solver.time();
    let exact: Box<dyn Fn(f64) -> f64> = match case {
        Case::Ritter => {
            let r = Ritter { h0: 1.0, x0: 5.0, g: G };
            let front = solver.particles().map_err(read)?.iter().map(|p| p[0] as f64).fold(0.0, f64::max);
            (m.front_exact, m.front_error) = (Some(r.front(t)), Some(r.front(t) - front));
            Box::new(move |x| r.height(x, t))
        }
        Case::Stoker => {
            let s = Stoker::new(1.0, 0.1, 5.0, G);
            Box::new(move |x| s.height(x, t))
        }
        Case::StandingWave => {
            (m.period_error, m.amplitude_kept) = seiche_period_and_amplitude(&wave);
            Box::new(move |x| SEICHE.elevation(x, t))
        }
        Case::CircularDamBreak => {
            let (radius, asymmetry) = front_radius(solver.as_ref(), [2.0, 2.0]).map_err(read)?;
            let exact = CIRCLE_R0 + 2.0 * (G * 1.0f64).sqrt() * t;
            (m.front_exact, m.front_error, m.asymmetry) = (Some(exact), Some(exact - radius), Some(asymmetry));
            let spec = RasterSpec::covering(
                scene.domain.min.into(),
                scene.domain.max.into(),
                scene.solver.spacing,
                RasterMode::Sum,
            );
            let field = solver.raster(&spec).map_err(read)?;
            let (asymmetry, spread) = radial_profile_measures(&field, &spec, DVec2::splat(2.0));
            (m.profile_asymmetry, m.angular_spread) = (Some(asymmetry), Some(spread));
            return Ok(m);
        }
        Case::Thacker | Case::LakeAtRest => {
            measure_over_terrain(case, solver.as_mut(), &scene, &mut m).map_err(step)?;
            return Ok(m);
        }
    };
    // The profile along x, y-averaged over the channel, at the spacing.
    // A centimetre wave on half a metre of water is smaller than the plain sum's ripple where
    // the lattice stretches: the standing wave is rastered in the normalised (Shepard) form.
    let mode = if case == Case::StandingWave { RasterMode::Normalized } else { RasterMode::Sum };
    let spec = RasterSpec::covering(scene.domain.min.into(), scene.domain.max.into(), scene.solver.spacing, mode);
    // The standing wave is measured as elevation above the still depth.
    let base = if case == Case::StandingWave { SEICHE.depth } else { 0.0 };
    let profile: Vec<f64> = solver.raster(&spec).map_err(read)?.column_means().into_iter().map(|h| h - base).collect();
    let reference: Vec<f64> = (0..spec.nx).map(|i| exact(spec.centre(i, 0).x)).collect();
    let (l1, l2, linf) = norms(&profile, &reference);
    (m.l1, m.l2, m.linf) = (Some(l1), Some(l2), Some(linf));
    let p = solver.particles().map_err(read)?;
    let (sim, want): (Vec<f64>, Vec<f64>) = p.iter().map(|r| (r[2] as f64 - base, exact(r[0] as f64))).unzip();
    let (pl1, pl2, plinf) = norms(&sim, &want);
    (m.particle_l1, m.particle_l2, m.particle_linf) = (Some(pl1), Some(pl2), Some(plinf));
    Ok(m)
}

/// The terrain cases' measures: the rastered depth over the whole basin and the particles'
/// heights against the exact depth, and Thacker's phase and orbit or the lake's stillness.
fn measure_over_terrain(case: Case, s: &mut dyn Solver, scene: &Scene, m: &mut Measurement) -> Result<(), StepError> {
    let t = s.time();
    // (The basins' minimum corner is the origin: the bed's local coordinates are the scene's.)
    let bed = scene.bed().expect("a terrain case has a bed");
    let exact = |p: DVec2| match case {
        Case::Thacker => THACKER.depth(p.to_array(), t),
        _ => (LAKE_LEVEL - bed.elevation(p.as_vec2()) as f64).max(0.0),
    };
    let spec =
        RasterSpec::covering(scene.domain.min.into(), scene.domain.max.into(), scene.solver.spacing, RasterMode::Sum);
    let field = s.raster(&spec)?;
    let cells = (0..spec.ny).flat_map(|j| (0..spec.nx).map(move |i| (i, j)));
    let (sim, want): (Vec<f64>, Vec<f64>) =
        cells.map(|(i, j)| (field.at(i, j) as f64, exact(spec.centre(i, j)))).unzip();
    let (l1, l2, linf) = norms(&sim, &want);
    (m.l1, m.l2, m.linf) = (Some(l1), Some(l2), Some(linf));
    let p = s.particles()?;
    let (sim, want): (Vec<f64>, Vec<f64>) =
        p.iter().map(|r| (r[2] as f64, exact(DVec2::new(r[0] as f64, r[1] as f64)))).unzip();
    let (pl1, pl2, plinf) = norms(&sim, &want);
    (m.particle_l1, m.particle_l2, m.particle_linf) = (Some(pl1), Some(pl2), Some(plinf));
    if case == Case::LakeAtRest {
        let squares: f64 = p.iter().map(|r| (r[3] as f64).powi(2) + (r[4] as f64).powi(2)).sum();
        m.speed_rms = Some((squares / p.len() as f64).sqrt());
        return Ok(());
    }
    // The centroid (volume-weighted) against the exact orbit: its phase lag over the time run
    // as a period error, its radius over η.
    let water = s.snapshot()?.particles;
    let (mut volume, mut c) = (0.0, DVec2::ZERO);
    for (x, v) in water.pos.iter().zip(&water.vol) {
        volume += *v as f64;
        c += *v as f64 * x.as_dvec2();
    }
    let d = c / volume - DVec2::from(THACKER.center);
    let lag = (THACKER.omega() * t - d.y.atan2(d.x) + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
        - std::f64::consts::PI;
    m.period_error = Some(lag / (THACKER.omega() * t));
    m.amplitude_kept = Some(d.length() / THACKER.eta);
    Ok(())
}

fn seiche_mode(s: &dyn Solver) -> Result<f64, crate::solver::DeviceError> {
    let p = s.particles()?;
    let k = std::f64::consts::PI / SEICHE.length;
    Ok(2.0 * p.iter().map(|r| (r[2] as f64 - SEICHE.depth) * (k * r[0] as f64).cos()).sum::<f64>() / p.len() as f64)
}

/// Period from the mean spacing of the mode's upward zero crossings, and the last peak over the
/// first (the mode goes as sin ωt).
fn seiche_period_and_amplitude(wave: &[(f64, f64)]) -> (Option<f64>, Option<f64>) {
    let crossings: Vec<f64> = wave
        .windows(2)
        .filter(|w| w[0].1 < 0.0 && w[1].1 >= 0.0)
        .map(|w| w[0].0 + (w[1].0 - w[0].0) * (-w[0].1) / (w[1].1 - w[0].1))
        .collect();
    let period = SEICHE.period();
    // η ∝ sin ωt starts at zero going up: the k-th upward crossing is at k periods.
    let measured = (!crossings.is_empty()).then(|| {
        let k = crossings.len() as f64;
        crossings.iter().enumerate().map(|(i, c)| c / (i + 1) as f64).sum::<f64>() / k
    });
    let peak =
        |from: f64, to: f64| wave.iter().filter(|s| s.0 >= from && s.0 < to).map(|s| s.1).fold(f64::MIN, f64::max);
    let (first, last) = (peak(0.0, period), peak(2.0 * period, 3.0 * period));
    // (crests at ¼, 1¼ and 2¼ periods: the first and the third)
    (measured.map(|p| (p - period) / period), (first > 0.0).then(|| last / first))
}

/// Angular sectors [`angular_spread`] compares: a multiple of 4 and of 6, so that neither the
/// square lattice's four-fold pattern nor the hex lattice's six-fold one averages out.
const SECTORS_AROUND: usize = 24;

/// The two radial-profile measures of the circular dam break, from the height field `field`
/// (cells of `spec`) around `centre`: `(profile_asymmetry, angular_spread)`.
///
/// Both average the field over rings two cells wide. `profile_asymmetry` compares, ring by
/// ring, the cells within π/16 of the lattice axes (0 and π/2) with those within π/16 of the
/// diagonals: `Σ_r |h_axis − h_diag| / Σ_r ½(h_axis + h_diag)`, the measure of a square
/// lattice's spokes, blind to a six-fold pattern (which is +1 on one axis, −1 on the other and
/// 0 on the diagonal). `angular_spread` splits each ring into [`SECTORS_AROUND`] sectors and
/// takes `Σ_r mean_k |h_rk − h̄_r| / Σ_r h̄_r` over the rings whose sectors all hold cells: any
/// departure from a circle, of any symmetry.
fn radial_profile_measures(field: &HeightField, spec: &RasterSpec, centre: DVec2) -> (f64, f64) {
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, TAU};
    let ring = 2.0 * spec.cell;
    let rings = (spec.nx.max(spec.ny) as f64 * spec.cell / ring).ceil() as usize;
    // Per ring: (sum, count) along the axes, then along the diagonals; and per sector.
    let mut spokes = vec![[(0.0, 0u32); 2]; rings];
    let mut sectors = vec![[(0.0, 0u32); SECTORS_AROUND]; rings];
    for j in 0..spec.ny {
        for i in 0..spec.nx {
            let d = spec.centre(i, j) - centre;
            let r = (d.length() / ring) as usize;
            if r >= rings {
                continue;
            }
            let h = field.at(i, j) as f64;
            let angle = d.y.atan2(d.x).rem_euclid(TAU);
            let sector = &mut sectors[r][((angle / TAU * SECTORS_AROUND as f64) as usize).min(SECTORS_AROUND - 1)];
            (sector.0, sector.1) = (sector.0 + h, sector.1 + 1);
            // The angle folded into one quadrant: 0 and π/2 are axes, π/4 the diagonal.
            let a = angle.rem_euclid(FRAC_PI_2);
            let near = |to: f64| (a - to).abs() < FRAC_PI_4 / 4.0;
            let kind = if near(0.0) || near(FRAC_PI_2) {
                0
            } else if near(FRAC_PI_4) {
                1
            } else {
                continue;
            };
            spokes[r][kind].0 += h;
            spokes[r][kind].1 += 1;
        }
    }
    let (mut diff, mut total) = (0.0, 0.0);
    for [(sa, na), (sd, nd)] in spokes.into_iter().filter(|r| r[0].1 > 0 && r[1].1 > 0) {
        let (axis, diagonal) = (sa / na as f64, sd / nd as f64);
        diff += (axis - diagonal).abs();
        total += 0.5 * (axis + diagonal);
    }
    let (mut spread, mut level) = (0.0, 0.0);
    for ring in sectors.iter().filter(|r| r.iter().all(|s| s.1 > 0)) {
        let means: Vec<f64> = ring.iter().map(|s| s.0 / s.1 as f64).collect();
        let mean = means.iter().sum::<f64>() / SECTORS_AROUND as f64;
        spread += means.iter().map(|m| (m - mean).abs()).sum::<f64>() / SECTORS_AROUND as f64;
        level += mean;
    }
    let ratio = |a: f64, b: f64| if b > 0.0 { a / b } else { 0.0 };
    (ratio(diff, total), ratio(spread, level))
}

/// Mean over 16 angular sectors of the furthest particle from `centre`, and the sectors'
/// spread (max − min) / mean.
fn front_radius(s: &dyn Solver, centre: [f64; 2]) -> Result<(f64, f64), crate::solver::DeviceError> {
    const SECTORS: usize = 16;
    let mut far = [0.0f64; SECTORS];
    for p in s.particles()? {
        let (dx, dy) = (p[0] as f64 - centre[0], p[1] as f64 - centre[1]);
        let a = dy.atan2(dx).rem_euclid(std::f64::consts::TAU);
        let k = ((a / std::f64::consts::TAU * SECTORS as f64) as usize).min(SECTORS - 1);
        far[k] = far[k].max(dx.hypot(dy));
    }
    let mean = far.iter().sum::<f64>() / SECTORS as f64;
    let (lo, hi) = far.iter().fold((f64::MAX, 0.0f64), |(lo, hi), &r| (lo.min(r), hi.max(r)));
    Ok((mean, (hi - lo) / mean))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn norms_of_a_known_difference() {
        let (l1, l2, linf) = norms(&[1.0, 2.0, 4.0], &[1.0, 2.0, 3.0]);
        assert!((l1 - 1.0 / 6.0).abs() < 1e-12);
        assert!((l2 - (1.0f64 / 14.0).sqrt()).abs() < 1e-12);
        assert!((linf - 1.0 / 3.0).abs() < 1e-12);
    }

    #[test]
    fn every_quality_preset_is_accurate_and_stable_on_the_dam_break_and_the_wave() {
        use crate::scene::Quality;
        // `paper` is the published method, kept as a reference and not for its accuracy: it
        // mis-times the wave (docs/accuracy.md).
        for q in [Quality::Fast, Quality::Balanced, Quality::Accurate] {
            let s = q.settings();
            assert!(s.cfl.is_some(), "{q:?} sets the CFL number");
            let knobs = Knobs { spacing: 0.04, ..Knobs::of(&s) };
            let dam = measure(Case::Ritter, knobs, &Device::Cpu).unwrap();
            assert!(dam.l1.unwrap() < 0.05, "{q:?}: Ritter L1 {:?}", dam.l1);
            // The trap the study found: the paper's H/s = 2 at CFL 0.5 loses the standing wave.
            let wave = measure(Case::StandingWave, knobs, &Device::Cpu).unwrap();
            assert!(wave.period_error.unwrap().abs() < 0.01, "{q:?}: period error {:?}", wave.period_error);
            assert!(wave.amplitude_kept.unwrap() > 0.98, "{q:?}: amplitude kept {:?}", wave.amplitude_kept);
        }
    }

    /// The two radial measures on made-up fields: both near 0 for a cone, both large for a
    /// four-fold pattern, and only the angular spread for a six-fold one.
    #[test]
    fn radial_measures_see_four_and_six_fold_patterns() {
        let spec = RasterSpec::covering(DVec2::ZERO, DVec2::splat(4.0), 0.02, RasterMode::Sum);
        let centre = DVec2::splat(2.0);
        let measure = |fold: f64| {
            let mut data = Vec::with_capacity(spec.nx * spec.ny);
            for j in 0..spec.ny {
                for i in 0..spec.nx {
                    let d = spec.centre(i, j) - centre;
                    let wave = 1.0 + 0.2 * (fold * d.y.atan2(d.x)).cos();
                    data.push(((1.5 - d.length()).max(0.0) * wave) as f32);
                }
            }
            radial_profile_measures(&HeightField::new(&spec, data), &spec, centre)
        };
        let (round, four, six) = (measure(0.0), measure(4.0), measure(6.0));
        assert!(round.0 < 0.01 && round.1 < 0.01, "a cone: {round:?}");
        assert!(four.0 > 0.2 && four.1 > 0.08, "four-fold: {four:?}");
        assert!(six.0 < 0.02 && six.1 > 0.08, "six-fold: {six:?}");
    }

    #[test]
    fn case_names_round_trip() {
        for c in Case::ALL {
            assert_eq!(Case::from_name(c.name()), Some(c));
        }
        assert_eq!(Case::from_name("nope"), None);
        for c in Case::ALL {
            assert_eq!(serde_json::to_value(c).unwrap(), c.name(), "the JSON name is the name");
        }
    }
}
