//! Scene description: the TOML format (a contract other tools script against), validation
//! with errors that name the key, seeding of water bodies and objects, and built-in presets.
//!
//! ```toml
//! [domain]
//! min = [0.0, 0.0]
//! max = [10.0, 0.5]
//! boundary_x = "wall"      # "wall" | "periodic" | "open"
//! boundary_y = "periodic"
//! [solver]
//! spacing = 0.02
//! [[water]]
//! rect = { min = [0.0, 0.0], max = [5.0, 0.5] }
//! depth = 1.0
//! ```
//!
//! Every key and its default is documented on the struct that holds it and in docs/scene.md.

pub mod bounds;
mod ground;
mod presets;
mod seed;
mod shape;

pub use ground::{Surface, SurfacePlane, TerrainKeys};
pub use presets::{preset, Preset, PRESETS};
pub use seed::{ObjectSeed, Seeding};
pub use shape::{BoxKeys, CircleKeys, RectKeys, Shape};

use glam::DVec2;
use serde::{Deserialize, Serialize};

use crate::sph::grid::MAX_GRID_CELLS;
use crate::sph::smoothing::GRID_CELLS_PER_H;
use crate::sph::{GridGeometry, KernelChoice, LatticeKind, Smoothing};
use crate::terrain::{BedSlope, Slope};
use bounds::{components_at_most, non_negative_at_most, positive_at_most, positive_within, size_at_most};

/// Largest number of water particles a scene may seed unless it says otherwise.
pub const DEFAULT_MAX_PARTICLES: u64 = 4_000_000;

/// Default `solver.max_smoothing_growth`.
pub const DEFAULT_MAX_SMOOTHING_GROWTH: f64 = 3.0;

/// Largest `solver.max_smoothing_growth`: the neighbour search next to thin water spans up to
/// this many `H₀`, and its candidates grow with the square.
pub const MAX_SMOOTHING_GROWTH: f64 = 4.0;

/// An error in a scene: where it is and what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SceneError {
    /// The TOML did not parse, or a key is unknown or of the wrong type.
    #[error("scene line {line}, column {column}: {message}")]
    Parse {
        /// 1-based line of the offending text.
        line: usize,
        /// 1-based column.
        column: usize,
        /// The parser's description, which names the key.
        message: String,
    },
    /// A value parsed but is not acceptable.
    #[error("scene key `{key}`: {reason}")]
    Invalid {
        /// Dotted path of the key, e.g. `water[1].depth`.
        key: String,
        /// What is wrong and what was given.
        reason: String,
    },
    /// The scene would seed more particles than allowed.
    #[error("scene seeds {count} water particles, more than `solver.max_particles` = {limit}")]
    TooManyParticles {
        /// Particles the scene asks for (an estimate when far over the limit).
        count: u64,
        /// The limit in force.
        limit: u64,
    },
    /// An object would seed more virtual particles than the limit leaves room for: they
    /// count against `solver.max_particles` with the water, since they cost the same memory
    /// and the same work per step.
    #[error(
        "{key} would seed about {count} virtual particles; with the {present} particles already there that \
         passes `solver.max_particles` = {limit}"
    )]
    TooManyVirtualParticles {
        /// The object, as the scene file or request names it (`object[2]`).
        key: String,
        /// Virtual particles it would seed: from its area when far over the limit, else the
        /// count that passed it.
        count: u64,
        /// Particles (water and virtual) there before it.
        present: u64,
        /// The limit in force.
        limit: u64,
    },
    /// Whoever asked for the seeding gave up (a client that cancelled its `CreateScene`).
    #[error("seeding was cancelled")]
    Cancelled,
}

fn invalid(key: impl Into<String>, reason: impl Into<String>) -> SceneError {
    SceneError::Invalid { key: key.into(), reason: reason.into() }
}

/// Boundary condition of one domain axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Boundary {
    /// Reflective wall with mirror-image particles, so water next to it reads its full depth.
    Wall,
    /// Particles leaving one end re-enter at the other; forces act across the seam.
    Periodic,
    /// Particles that leave are removed and their volume counted as outflow.
    Open,
}

/// Integration scheme.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Integrator {
    /// First order, the paper's step order (sect. 4.4): velocity from the last forces, then
    /// position, then height, then forces.
    SymplecticEuler,
    /// Second order kick-drift-kick leapfrog (velocity Verlet): half kick, drift, height,
    /// forces, half kick.
    #[serde(alias = "velocity-verlet")]
    Leapfrog,
}

impl Integrator {
    /// Every integrator, in the order help texts and the accuracy study list them.
    pub const ALL: [Integrator; 2] = [Integrator::SymplecticEuler, Integrator::Leapfrog];
}

// `velocity-verlet` is only an alias that scene files may use.
crate::keyword_names!(Integrator { SymplecticEuler => "symplectic-euler", Leapfrog => "leapfrog" });

/// How the height field is rastered from particles.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RasterMode {
    /// `H(x) = Σ V_j W(x − x_j)`, eq. (13) evaluated at the cell centre.
    #[default]
    Sum,
    /// The sum divided by the Shepard weight `w = Σ (V_j/h_j) W(x − x_j)` where `w ≥ ¾`,
    /// the plain sum where `w ≤ ¼`, blended smoothly between: removes the ripple where the
    /// particle lattice stretches, while dry edges keep the plain sum's fall-off instead of
    /// painting isolated drops as full columns.
    Normalized,
}

/// `[domain]`: the rectangle the water lives in.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Domain {
    /// Lower-left corner, m.
    pub min: [f64; 2],
    /// Upper-right corner, m.
    pub max: [f64; 2],
    /// Boundary at x = min and x = max. Default `wall`.
    #[serde(default = "wall")]
    pub boundary_x: Boundary,
    /// Boundary at y = min and y = max. Default `wall`.
    #[serde(default = "wall")]
    pub boundary_y: Boundary,
}

fn wall() -> Boundary {
    Boundary::Wall
}

/// `[solver]`: the method's knobs. Every key has a default chosen by the validation study
/// (see docs/scene.md); `quality` sets several at once and keys given beside it override it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(from = "SolverKeys")]
pub struct SolverSettings {
    /// The preset the knobs started from, if the scene named one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub quality: Option<Quality>,
    /// Initial particle spacing, m. Default 0.02.
    pub spacing: f64,
    /// Smoothing length `H` over the spacing; must exceed 1. Default 4.0 (`balanced`'s; the
    /// paper's 2.0 is the `paper` preset).
    pub smoothing_ratio: f64,
    /// Gravitational acceleration, m/s². Default 9.81.
    pub gravity: f64,
    /// Kinematic viscosity `ν` of eq. (24), m²/s; 0 disables the viscous pass. Default 0.
    pub viscosity: f64,
    /// Monaghan's artificial viscosity coefficient α, applied to approaching pairs inside the
    /// pressure pass: the stabiliser that damps lattice noise and shocks. 0 disables it.
    pub artificial_viscosity: f64,
    /// `"paper"` or `"consistent"`. Default `"consistent"`.
    pub kernel: KernelChoice,
    /// How water bodies are seeded: `"square"` or `"hex"` (see [`LatticeKind`]). Default
    /// `"square"`: the hex lattice is more accurate on the study's dam breaks, but at rest it is
    /// unstable at `H/s` = 2, 3 and 4 (the defaults' 4 among them) and flares up next to the
    /// corners of a basin walled on both axes (docs/validation.md).
    pub lattice: LatticeKind,
    /// `"fixed"` (one `H` for every particle) or `"adaptive"` (each particle's `H` follows
    /// its height, so thin water keeps its neighbours; see [`crate::sph::smoothing`]).
    pub smoothing: Smoothing,
    /// With `smoothing = "adaptive"`, the largest `H / H₀` (and smallest `H₀ / H`): a cap so
    /// that an isolated droplet does not grow a kernel over the domain. Next to thin water a
    /// particle's neighbour search spans up to this many `H₀`, so the cost there grows about
    /// with its square. Default 3, at most 4. A domain too small for it lowers the cap on
    /// growth (not on shrinking): a periodic axis where a search that wide would wrap onto
    /// itself, a walled axis shorter than the support (see `solver::Params`).
    pub max_smoothing_growth: f64,
    /// `"symplectic-euler"` or `"leapfrog"`. Default `"symplectic-euler"`.
    pub integrator: Integrator,
    /// Over terrain, how each particle reads the bed's slope: `"point"` (the exact gradient at
    /// the particle) or `"kernel"` (the gradient of the bed smoothed by the height's kernel:
    /// stiller water at rest, dearer steps). Default `"point"` (docs/terrain.md measures both).
    pub bed_slope: BedSlope,
    /// Adaptive time step: `dt = cfl · min(H / max(|u| + √(g h)), √(H / max |a|))`.
    /// Default 0.5 unless `dt` is given.
    pub cfl: Option<f64>,
    /// Fixed time step, s, instead of `cfl`.
    pub dt: Option<f64>,
    /// Largest adaptive step, s. Default 0.01.
    pub max_dt: f64,
    /// A step whose stability number (the `cfl` it amounts to) exceeds this is refused with
    /// an error instead of being taken. Default 0.5.
    pub max_cfl: f64,
    /// Most water particles a scene may seed. Default 4,000,000.
    pub max_particles: u64,
}

/// `quality = "paper" | "fast" | "balanced" | "accurate"`: smoothing ratio, kernel, integrator
/// and CFL number together: `fast`, `balanced` and `accurate` chosen from the Pareto front of
/// `swp bench accuracy` (docs/scene.md, docs/accuracy.md), `paper` the published method; a scene that names
/// none gets `balanced`'s. The spacing is the resolution, the scene's own choice, and no
/// preset changes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Quality {
    /// The published method (Lee & Han 2010): H/s = 2, the paper's kernel pair (poly6 height,
    /// spiky gradient, eqs. 13 and 20), symplectic Euler (sect. 4.4); CFL 0.25, since at
    /// H/s = 2 a CFL of 0.5 loses waves (docs/accuracy.md). Never on the study's Pareto front:
    /// kept one key away as the reference the paper describes.
    Paper,
    /// The cheapest setting per simulated second that keeps a still body at rest: the study
    /// finds none cheaper than `balanced`'s (at `H/s = 4` the `max_dt` cap binds on coarse
    /// spacings, so a shorter kernel only takes more steps, and `H/s = 3` is unstable at rest),
    /// so it is `balanced`'s setting.
    Fast,
    /// H/s = 4, CFL 0.5: the Pareto front's knee, and the defaults.
    Balanced,
    /// H/s = 5, CFL 0.5: more accurate than `balanced` on the dam breaks and the circular
    /// release at 0.02 m for 1.0–1.7× its wall time (docs/accuracy.md#quality-presets).
    Accurate,
}

impl Quality {
    /// Every preset, from the published method to the most accurate.
    pub const ALL: [Quality; 4] = [Quality::Paper, Quality::Fast, Quality::Balanced, Quality::Accurate];

    /// The name used in scene files and flags (the serde name).
    pub fn name(self) -> &'static str {
        match self {
            Quality::Paper => "paper",
            Quality::Fast => "fast",
            Quality::Balanced => "balanced",
            Quality::Accurate => "accurate",
        }
    }

    /// The settings the preset stands for, every other key at its default.
    pub fn settings(self) -> SolverSettings {
        let d = SolverSettings::default();
        let (smoothing_ratio, kernel, integrator, cfl) = match self {
            Quality::Paper => (2.0, KernelChoice::Paper, Integrator::SymplecticEuler, 0.25),
            Quality::Fast | Quality::Balanced => (4.0, KernelChoice::Consistent, Integrator::SymplecticEuler, 0.5),
            Quality::Accurate => (5.0, KernelChoice::Consistent, Integrator::SymplecticEuler, 0.5),
        };
        SolverSettings { quality: Some(self), smoothing_ratio, kernel, integrator, cfl: Some(cfl), ..d }
    }
}

/// `[solver]` as written (or as `swp bench step`'s flags give it): every key optional, so that
/// a `quality` preset can fill the keys the scene leaves out and the keys it gives win.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct SolverKeys {
    pub(crate) quality: Option<Quality>,
    pub(crate) spacing: Option<f64>,
    pub(crate) smoothing_ratio: Option<f64>,
    pub(crate) gravity: Option<f64>,
    pub(crate) viscosity: Option<f64>,
    pub(crate) artificial_viscosity: Option<f64>,
    pub(crate) kernel: Option<KernelChoice>,
    pub(crate) lattice: Option<LatticeKind>,
    pub(crate) smoothing: Option<Smoothing>,
    pub(crate) max_smoothing_growth: Option<f64>,
    pub(crate) integrator: Option<Integrator>,
    pub(crate) bed_slope: Option<BedSlope>,
    pub(crate) cfl: Option<f64>,
    pub(crate) dt: Option<f64>,
    pub(crate) max_dt: Option<f64>,
    pub(crate) max_cfl: Option<f64>,
    pub(crate) max_particles: Option<u64>,
}

impl From<SolverKeys> for SolverSettings {
    fn from(k: SolverKeys) -> SolverSettings {
        let base = k.quality.map_or_else(SolverSettings::default, Quality::settings);
        SolverSettings {
            quality: k.quality,
            spacing: k.spacing.unwrap_or(base.spacing),
            smoothing_ratio: k.smoothing_ratio.unwrap_or(base.smoothing_ratio),
            gravity: k.gravity.unwrap_or(base.gravity),
            viscosity: k.viscosity.unwrap_or(base.viscosity),
            artificial_viscosity: k.artificial_viscosity.unwrap_or(base.artificial_viscosity),
            kernel: k.kernel.unwrap_or(base.kernel),
            lattice: k.lattice.unwrap_or(base.lattice),
            smoothing: k.smoothing.unwrap_or(base.smoothing),
            max_smoothing_growth: k.max_smoothing_growth.unwrap_or(base.max_smoothing_growth),
            integrator: k.integrator.unwrap_or(base.integrator),
            bed_slope: k.bed_slope.unwrap_or(base.bed_slope),
            // A fixed step given beside a preset replaces the preset's CFL number.
            cfl: k.cfl.or(if k.dt.is_some() { None } else { base.cfl }),
            dt: k.dt.or(base.dt),
            max_dt: k.max_dt.unwrap_or(base.max_dt),
            max_cfl: k.max_cfl.unwrap_or(base.max_cfl),
            max_particles: k.max_particles.unwrap_or(base.max_particles),
        }
    }
}

impl Default for SolverSettings {
    fn default() -> Self {
        SolverSettings {
            quality: None,
            spacing: 0.02,
            smoothing_ratio: 4.0,
            gravity: 9.81,
            viscosity: 0.0,
            artificial_viscosity: 0.1,
            kernel: KernelChoice::Consistent,
            lattice: LatticeKind::Square,
            smoothing: Smoothing::Fixed,
            max_smoothing_growth: DEFAULT_MAX_SMOOTHING_GROWTH,
            integrator: Integrator::SymplecticEuler,
            bed_slope: BedSlope::default(),
            cfl: None,
            dt: None,
            max_dt: 0.01,
            max_cfl: 0.5,
            max_particles: DEFAULT_MAX_PARTICLES,
        }
    }
}

/// The time-step rule a scene asks for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TimeStep {
    /// Adaptive with this CFL number.
    Adaptive(f64),
    /// Fixed, seconds.
    Fixed(f64),
}

/// Default CFL number when neither `cfl` nor `dt` is given (`balanced`'s).
pub const DEFAULT_CFL: f64 = 0.5;

impl SolverSettings {
    /// Smoothing length `H = smoothing_ratio · spacing`, m.
    pub fn smoothing_length(&self) -> f64 {
        self.smoothing_ratio * self.spacing
    }

    /// The time-step rule.
    pub fn time_step(&self) -> TimeStep {
        match (self.dt, self.cfl) {
            (Some(dt), _) => TimeStep::Fixed(dt),
            (None, c) => TimeStep::Adaptive(c.unwrap_or(DEFAULT_CFL)),
        }
    }
}

/// One `[[water]]` body: a shape filled to `depth`, moving at `velocity`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WaterBody {
    /// Axis-aligned rectangle.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rect: Option<RectKeys>,
    /// Rotated rectangle.
    #[serde(rename = "box", skip_serializing_if = "Option::is_none")]
    pub rotated: Option<BoxKeys>,
    /// Disc.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub circle: Option<CircleKeys>,
    /// Simple polygon, vertices `[[x, y], …]`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub polygon: Option<Vec<[f64; 2]>>,
    /// Depth above the local bed, m; positive. Give this or `surface`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth: Option<f64>,
    /// The free-surface elevation to fill the shape to (a level or a tilted plane): each site
    /// gets the depth `surface − b` where that is positive, and no particle where it is not.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub surface: Option<Surface>,
    /// Initial velocity, m/s. Default `[0, 0]`.
    #[serde(default)]
    pub velocity: [f64; 2],
}

/// One `[[object]]`: a solid made of virtual particles (sect. 4.5), kinematic (moved by its
/// velocity, as in the paper) or dynamic (moved by the water's force on it, two-way).
///
/// The four shape keys repeat [`WaterBody`]'s on purpose: serde's `flatten` would switch off
/// `deny_unknown_fields`, and unknown keys must be errors.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectSpec {
    /// Axis-aligned rectangle.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rect: Option<RectKeys>,
    /// Rotated rectangle.
    #[serde(rename = "box", skip_serializing_if = "Option::is_none")]
    pub rotated: Option<BoxKeys>,
    /// Disc.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub circle: Option<CircleKeys>,
    /// Convex polygon.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub polygon: Option<Vec<[f64; 2]>>,
    /// Velocity of the centroid, m/s: the object moves kinematically. Default `[0, 0]`.
    #[serde(default)]
    pub velocity: [f64; 2],
    /// Angular velocity about the centroid, rad/s. Default 0.
    #[serde(default)]
    pub angular_velocity: f64,
    /// The water depth its virtual particles stand for: the height water sees where the
    /// object is. Default twice the deepest water body (1 m in a scene without water).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth: Option<f64>,
    /// `true`: the water's force and torque move it, and it pushes back (two-way); default
    /// `false`: kinematic, moving at its velocity whatever the water does.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub dynamic: bool,
    /// Mass of a dynamic object, kg; or give `density` and `draft`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mass: Option<f64>,
    /// Density of a dynamic object, kg/m³, with `draft`: mass = density · area · draft.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub density: Option<f64>,
    /// How deep a dynamic object of `density` floats, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub draft: Option<f64>,
    /// Moment of inertia about the centroid, kg·m². Default: a uniform lamina of the mass.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inertia: Option<f64>,
    /// Linear damping, 1/s: the velocity decays as `e^(−c t)` besides the water's force.
    /// Default 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub linear_damping: Option<f64>,
    /// Angular damping, 1/s, likewise. Default 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angular_damping: Option<f64>,
}

impl WaterBody {
    /// Still water `depth` deep over the rectangle `[min, max]`.
    pub fn rect(min: [f64; 2], max: [f64; 2], depth: f64) -> WaterBody {
        WaterBody {
            rect: Some(RectKeys { min, max }),
            rotated: None,
            circle: None,
            polygon: None,
            depth: Some(depth),
            surface: None,
            velocity: [0.0, 0.0],
        }
    }

    /// The body's shape. `Err` names the bad key for a body that was not validated.
    pub fn shape(&self) -> Result<Shape, (&'static str, shape::ShapeProblem)> {
        Shape::from_keys(self.rect.as_ref(), self.rotated.as_ref(), self.circle.as_ref(), self.polygon.as_ref())
    }
}

impl ObjectSpec {
    /// The object's shape at angle 0, world coordinates. `Err` names the bad key for a spec
    /// that was not validated.
    pub fn shape(&self) -> Result<Shape, (&'static str, shape::ShapeProblem)> {
        Shape::from_keys(self.rect.as_ref(), self.rotated.as_ref(), self.circle.as_ref(), self.polygon.as_ref())
    }

    /// The rigid body of a dynamic object of `shape` (`None` for a kinematic one), its keys
    /// checked under `key`: a kinematic object given a mass is refused rather than the mass
    /// ignored, since whoever wrote it expected the object to move.
    pub fn body(&self, key: &str, shape: &Shape) -> Result<Option<Body>, SceneError> {
        let given = [
            ("mass", self.mass),
            ("density", self.density),
            ("draft", self.draft),
            ("inertia", self.inertia),
            ("linear_damping", self.linear_damping),
            ("angular_damping", self.angular_damping),
        ];
        if !self.dynamic {
            return match given.iter().find(|(_, v)| v.is_some()) {
                Some((name, _)) => Err(invalid(
                    format!("{key}.{name}"),
                    "is for dynamic objects: add `dynamic = true`, or leave it out for a kinematic one",
                )),
                None => Ok(None),
            };
        }
        let mass = match (self.mass, self.density, self.draft) {
            (Some(mass), None, None) => {
                positive_within(&format!("{key}.mass"), mass, bounds::MIN_MASS, bounds::MAX_MASS, " kg")?;
                mass
            }
            (None, Some(density), Some(draft)) => {
                positive_at_most(&format!("{key}.density"), density, bounds::MAX_BODY_DENSITY, " kg/m³")?;
                positive_within(&format!("{key}.draft"), draft, bounds::MIN_DEPTH, bounds::MAX_DEPTH, " m")?;
                let mass = density * shape.area() * draft;
                let (min, max) = (bounds::MIN_MASS, bounds::MAX_MASS);
                positive_within(&format!("{key}.density"), mass, min, max, " kg of mass (density · area · draft)")?;
                mass
            }
            (Some(_), _, _) => {
                return Err(invalid(format!("{key}.mass"), "give mass, or density with draft, not both"));
            }
            (None, None, Some(_)) => {
                return Err(invalid(format!("{key}.density"), "is missing: draft needs a density"))
            }
            (None, Some(_), None) => return Err(invalid(format!("{key}.draft"), "is missing: density needs a draft")),
            (None, None, None) => {
                return Err(invalid(
                    format!("{key}.mass"),
                    "is missing: a dynamic object needs mass (kg), or density (kg/m³) with draft (m)",
                ))
            }
        };
        let inertia = match self.inertia {
            Some(inertia) => {
                positive_within(
                    &format!("{key}.inertia"),
                    inertia,
                    bounds::MIN_INERTIA,
                    bounds::MAX_INERTIA,
                    " kg·m²",
                )?;
                inertia
            }
            None => (mass * shape.gyration_squared()).max(bounds::MIN_INERTIA),
        };
        let damping = |name: &str, v: Option<f64>| {
            let v = v.unwrap_or(0.0);
            non_negative_at_most(&format!("{key}.{name}"), v, bounds::MAX_DAMPING, " 1/s").map(|_| v)
        };
        Ok(Some(Body {
            mass,
            inertia,
            linear_damping: damping("linear_damping", self.linear_damping)?,
            angular_damping: damping("angular_damping", self.angular_damping)?,
        }))
    }
}

/// The rigid body of a dynamic object: what the water's force and torque move.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Body {
    /// kg.
    pub mass: f64,
    /// About the centroid, kg·m².
    pub inertia: f64,
    /// 1/s.
    pub linear_damping: f64,
    /// 1/s.
    pub angular_damping: f64,
}

/// `[output]`: the height field `swp simulate` writes.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSettings {
    /// Cell size, m. Default: the particle spacing.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cell: Option<f64>,
    /// Lower-left corner of the rastered region. Default: the domain's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub min: Option<[f64; 2]>,
    /// Upper-right corner of the rastered region. Default: the domain's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max: Option<[f64; 2]>,
    /// `"sum"` or `"normalized"`. Default `"sum"`.
    pub raster: RasterMode,
    /// Publish this field to renderers on the same machine through shared memory while the
    /// daemon runs the scene (`swp simulate` ignores it). Default `false`.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub shared_memory: bool,
    /// Shared-memory frames per simulated second. Default 60.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shared_memory_rate: Option<f64>,
}

impl OutputSettings {
    /// Shared-memory frames per simulated second in force.
    pub fn shared_memory_rate(&self) -> f64 {
        self.shared_memory_rate.unwrap_or(60.0)
    }
}

/// A whole scene file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// `[domain]`.
    pub domain: Domain,
    /// `[solver]`.
    #[serde(default)]
    pub solver: SolverSettings,
    /// `[[water]]` bodies.
    #[serde(default)]
    pub water: Vec<WaterBody>,
    /// `[[object]]` solids.
    #[serde(default)]
    pub object: Vec<ObjectSpec>,
    /// `[terrain]`: the bed under the water. Absent: flat at 0.
    #[serde(default, skip_serializing_if = "TerrainKeys::is_empty")]
    pub terrain: TerrainKeys,
    /// `[output]`.
    #[serde(default)]
    pub output: OutputSettings,
}

impl Scene {
    /// Parses and validates a scene from TOML text. It cannot name a heightmap file
    /// ([`Scene::from_toml_in`] reads one).
    pub fn from_toml(text: &str) -> Result<Scene, SceneError> {
        let scene = Self::parse(text)?;
        scene.validate()?;
        Ok(scene)
    }

    /// Parses a scene file's text, reads the heightmap it names relative to `dir` (the file's
    /// folder), and validates the whole.
    pub fn from_toml_in(text: &str, dir: &std::path::Path) -> Result<Scene, SceneError> {
        let mut scene = Self::parse(text)?;
        scene.terrain.load_heightmap(dir, (scene.domain.min, scene.domain.max))?;
        scene.validate()?;
        Ok(scene)
    }

    fn parse(text: &str) -> Result<Scene, SceneError> {
        toml::from_str(text).map_err(|e| {
            let (line, column) = e.span().map(|s| line_col(text, s.start)).unwrap_or((0, 0));
            SceneError::Parse { line, column, message: e.message().trim().to_string() }
        })
    }

    /// The scene's bed in world coordinates (flat for a scene without terrain).
    pub fn terrain(&self) -> Result<crate::terrain::Terrain, SceneError> {
        self.terrain.terrain()
    }

    /// The bed the solvers evaluate, relative to the domain minimum, or `None` for a flat bed
    /// (the scene runs no terrain pass). The scene must be valid.
    pub fn bed(&self) -> Option<crate::terrain::Bed> {
        let t = self.terrain().expect("a validated scene's terrain");
        (!t.is_flat()).then(|| t.bed(DVec2::from(self.domain.min)))
    }

    /// [`Scene::bed`] with the rasters of it outputs ask for and the way the step reads its
    /// slope.
    pub fn ground(&self) -> Option<crate::terrain::Ground> {
        let s = &self.solver;
        let slope = match s.bed_slope {
            BedSlope::Point => Slope::Point,
            BedSlope::Kernel => Slope::Kernel(crate::terrain::bed_stencil(s.kernel, s.smoothing_ratio).into()),
        };
        self.bed().map(|bed| crate::terrain::Ground::new(bed, DVec2::from(self.domain.min), slope))
    }

    /// The scene as TOML text that [`Scene::from_toml`] reads back to the same scene.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a scene always serialises")
    }

    /// Checks every value; the error names the first offending key.
    pub fn validate(&self) -> Result<(), SceneError> {
        let d = &self.domain;
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        components_at_most("domain.min", &d.min, bounds::MAX_COORDINATE, " m")?;
        components_at_most("domain.max", &d.max, bounds::MAX_COORDINATE, " m")?;
        if d.max[0] <= d.min[0] || d.max[1] <= d.min[1] {
            return Err(invalid("domain.max", format!("{:?} must exceed domain.min {:?} on both axes", d.max, d.min)));
        }
        let s = &self.solver;
        positive("solver.spacing", s.spacing)?;
        if !(s.smoothing_ratio.is_finite() && s.smoothing_ratio > 1.0) {
            return Err(invalid(
                "solver.smoothing_ratio",
                format!("must be greater than 1, got {}", s.smoothing_ratio),
            ));
        }
        if s.smoothing_ratio > 8.0 {
            return Err(invalid("solver.smoothing_ratio", format!("must be at most 8, got {}", s.smoothing_ratio)));
        }
        positive_at_most("solver.gravity", s.gravity, bounds::MAX_GRAVITY, " m/s²")?;
        non_negative_at_most("solver.viscosity", s.viscosity, bounds::MAX_VISCOSITY, " m²/s")?;
        non_negative_at_most(
            "solver.artificial_viscosity",
            s.artificial_viscosity,
            bounds::MAX_ARTIFICIAL_VISCOSITY,
            "",
        )?;
        positive("solver.max_dt", s.max_dt)?;
        positive("solver.max_cfl", s.max_cfl)?;
        match (s.cfl, s.dt) {
            (Some(_), Some(_)) => {
                return Err(invalid("solver.dt", "give either `cfl` (adaptive) or `dt` (fixed), not both"))
            }
            (Some(c), None) => positive("solver.cfl", c)?,
            (None, Some(dt)) => positive("solver.dt", dt)?,
            (None, None) => {}
        }
        if let Some(c) = s.cfl {
            if c > s.max_cfl {
                return Err(invalid("solver.cfl", format!("{c} exceeds solver.max_cfl = {}", s.max_cfl)));
            }
        }
        if !(s.max_smoothing_growth > 1.0 && s.max_smoothing_growth <= MAX_SMOOTHING_GROWTH) {
            return Err(invalid(
                "solver.max_smoothing_growth",
                format!("must be greater than 1 and at most {MAX_SMOOTHING_GROWTH}, got {}", s.max_smoothing_growth),
            ));
        }
        let walled = [d.boundary_x, d.boundary_y].contains(&Boundary::Wall);
        if s.smoothing == Smoothing::Adaptive && s.lattice == LatticeKind::Hex && walled {
            // A hex lattice's wall sites carry half a volume (their image supplies the other
            // half), which the adaptive law would read as half the area: their H would be √2 small.
            return Err(invalid(
                "solver.smoothing",
                "\"adaptive\" with lattice = \"hex\" needs a domain without walls (the hex lattice's wall sites carry \
                 half a volume, which the adaptive law cannot tell from half the area); use lattice = \"square\"",
            ));
        }
        let h = s.smoothing_length();
        let extent = [d.max[0] - d.min[0], d.max[1] - d.min[1]];
        let cell = match s.smoothing {
            Smoothing::Fixed => h,
            Smoothing::Adaptive => h / GRID_CELLS_PER_H,
        };
        let cells = GridGeometry::cells_for(extent, cell);
        if cells > MAX_GRID_CELLS as f64 {
            return Err(invalid(
                "domain",
                format!(
                    "{} × {} m needs a neighbour grid of {cells:.3e} cells of {cell} m, more than \
                     {MAX_GRID_CELLS}: make the domain smaller or solver.spacing larger",
                    extent[0], extent[1]
                ),
            ));
        }
        for (axis, b, lo, hi) in [("x", d.boundary_x, d.min[0], d.max[0]), ("y", d.boundary_y, d.min[1], d.max[1])] {
            if b == Boundary::Periodic && hi - lo < 3.0 * h {
                return Err(invalid(
                    format!("domain.boundary_{axis}"),
                    format!("a periodic axis must be at least 3 smoothing lengths ({}) long, got {}", 3.0 * h, hi - lo),
                ));
            }
            if hi - lo < s.spacing {
                return Err(invalid("solver.spacing", format!("{} is larger than the domain along {axis}", s.spacing)));
            }
        }
        self.terrain()?;
        let (lo, hi) = (DVec2::from(self.domain.min), DVec2::from(self.domain.max));
        for (k, layer) in self.terrain.layers.iter().enumerate() {
            layer.check_over(&format!("terrain.layer[{k}]"), lo, hi)?;
        }
        for (i, w) in self.water.iter().enumerate() {
            let key = format!("water[{i}]");
            let shape = Shape::from_keys(w.rect.as_ref(), w.rotated.as_ref(), w.circle.as_ref(), w.polygon.as_ref())
                .map_err(|e| shape_error(&key, e))?;
            self.inside_domain(&key, &shape)?;
            match (w.depth, w.surface) {
                (Some(depth), None) => {
                    positive_within(&format!("{key}.depth"), depth, bounds::MIN_DEPTH, bounds::MAX_DEPTH, " m")?
                }
                (None, Some(surface)) => surface.check(&format!("{key}.surface"), bounds::MAX_COORDINATE)?,
                (Some(_), Some(_)) => {
                    return Err(invalid(format!("{key}.surface"), "give depth or surface, not both"));
                }
                (None, None) => {
                    return Err(invalid(
                        format!("{key}.depth"),
                        "is missing: give depth (m) or surface (an elevation)",
                    ));
                }
            }
            components_at_most(&format!("{key}.velocity"), &w.velocity, bounds::MAX_SPEED, " m/s")?;
        }
        for (i, o) in self.object.iter().enumerate() {
            let key = format!("object[{i}]");
            let shape = o.shape().map_err(|e| shape_error(&key, e))?;
            if !shape.is_convex() {
                return Err(invalid(format!("{key}.polygon"), "must be convex"));
            }
            self.inside_domain(&key, &shape)?;
            components_at_most(&format!("{key}.velocity"), &o.velocity, bounds::MAX_SPEED, " m/s")?;
            size_at_most(&format!("{key}.angular_velocity"), o.angular_velocity, bounds::MAX_ANGULAR_SPEED, " rad/s")?;
            if let Some(depth) = o.depth {
                positive_within(&format!("{key}.depth"), depth, bounds::MIN_DEPTH, bounds::MAX_DEPTH, " m")?;
            }
            o.body(&key, &shape)?;
        }
        if let Some(rate) = self.output.shared_memory_rate {
            positive("output.shared_memory_rate", rate)?;
        }
        if let Some(cell) = self.output.cell {
            positive("output.cell", cell)?;
        }
        let (lo, hi) = self.output_region();
        if !finite(&lo) || !finite(&hi) || hi[0] <= lo[0] || hi[1] <= lo[1] {
            return Err(invalid("output.max", format!("{hi:?} must exceed output.min {lo:?} on both axes")));
        }
        let (cells_x, cells_y) = ((hi[0] - lo[0]) / self.output_cell(), (hi[1] - lo[1]) / self.output_cell());
        if cells_x * cells_y > 1.0e8 {
            return Err(invalid("output.cell", format!("gives {:.0} cells, more than 10^8", cells_x * cells_y)));
        }
        Ok(())
    }

    /// The output cell size in force.
    pub fn output_cell(&self) -> f64 {
        self.output.cell.unwrap_or(self.solver.spacing)
    }

    /// The rastered region in force, `(min, max)`.
    pub fn output_region(&self) -> ([f64; 2], [f64; 2]) {
        (self.output.min.unwrap_or(self.domain.min), self.output.max.unwrap_or(self.domain.max))
    }

    fn inside_domain(&self, key: &str, shape: &Shape) -> Result<(), SceneError> {
        let (lo, hi) = shape.bbox();
        let (dmin, dmax) = (self.domain.min, self.domain.max);
        let slack = 1e-9 * (dmax[0] - dmin[0]).max(dmax[1] - dmin[1]);
        if lo.x < dmin[0] - slack || lo.y < dmin[1] - slack || hi.x > dmax[0] + slack || hi.y > dmax[1] + slack {
            return Err(invalid(
                key,
                format!(
                    "extends outside the domain: its box [{:?}, {:?}] is not inside [{dmin:?}, {dmax:?}]",
                    lo.to_array(),
                    hi.to_array()
                ),
            ));
        }
        Ok(())
    }
}

/// A shape problem under `key` (or its sub-key).
fn shape_error(key: &str, (sub, reason): (&str, shape::ShapeProblem)) -> SceneError {
    let key = if sub.is_empty() { key.to_string() } else { format!("{key}.{sub}") };
    invalid(key, reason)
}

fn positive(key: &str, v: f64) -> Result<(), SceneError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(key, format!("must be positive and finite, got {v}")))
    }
}

/// 1-based line and column of a byte offset.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_integrator_and_quality_name_is_its_serde_name() {
        for i in Integrator::ALL {
            assert_eq!(serde_json::to_value(i).unwrap(), i.name());
        }
        for q in Quality::ALL {
            assert_eq!(serde_json::to_value(q).unwrap(), q.name());
        }
    }

    #[test]
    fn a_quality_preset_fills_the_keys_the_scene_leaves_out() {
        let base = "[domain]\nmin = [0.0, 0.0]\nmax = [1.0, 1.0]\n[solver]\n";
        let accurate = Scene::from_toml(&format!("{base}quality = \"accurate\"\n")).unwrap();
        assert_eq!(accurate.solver, Quality::Accurate.settings());
        assert_eq!(accurate.solver.smoothing_ratio, 5.0);
        let mixed = Scene::from_toml(&format!("{base}quality = \"accurate\"\nintegrator = \"leapfrog\"\ndt = 0.001\n"))
            .unwrap();
        assert_eq!(mixed.solver.integrator, Integrator::Leapfrog, "an explicit key wins");
        assert_eq!(mixed.solver.smoothing_ratio, 5.0, "the rest comes from the preset");
        assert_eq!((mixed.solver.cfl, mixed.solver.dt), (None, Some(0.001)), "a fixed step replaces the preset's CFL");
        assert_eq!(Scene::from_toml(&mixed.to_toml()).unwrap(), mixed, "round-trips through TOML");
        let fast = Scene::from_toml(&format!("{base}quality = \"fast\"\n")).unwrap();
        assert_eq!(fast.solver.cfl, Some(0.5));
        // A scene that names no preset steps as `balanced` does; `paper` is the published method.
        let plain = Scene::from_toml(base).unwrap().solver;
        let balanced = Quality::Balanced.settings();
        assert_eq!(plain.time_step(), balanced.time_step());
        assert_eq!(SolverSettings { quality: Some(Quality::Balanced), cfl: Some(0.5), ..plain }, balanced);
        let paper = Scene::from_toml(&format!("{base}quality = \"paper\"\n")).unwrap().solver;
        assert_eq!(
            (paper.smoothing_ratio, paper.kernel, paper.integrator, paper.time_step()),
            (2.0, KernelChoice::Paper, Integrator::SymplecticEuler, TimeStep::Adaptive(0.25))
        );
        match Scene::from_toml(&format!("{base}quality = \"best\"\n")) {
            Err(e) => assert!(e.to_string().contains("best"), "{e}"),
            Ok(_) => panic!("an unknown preset is refused"),
        }
        assert!(Scene::from_toml(&format!("{base}qualty = \"fast\"\n")).is_err(), "unknown keys stay errors");
    }

    const MINIMAL: &str = "[domain]\nmin = [0.0, 0.0]\nmax = [1.0, 1.0]\n";

    fn err(text: &str) -> SceneError {
        Scene::from_toml(text).unwrap_err()
    }

    /// A dynamic object's mass comes from `mass` or from `density` with `draft`, its inertia
    /// from `inertia` or a uniform lamina; every inconsistent or missing key is named.
    #[test]
    fn dynamic_objects_take_a_mass_or_a_density_and_draft_and_name_what_is_wrong() {
        let object =
            |keys: &str| format!("{MINIMAL}[[object]]\nrect = {{ min = [0.2, 0.4], max = [0.5, 0.6] }}\n{keys}");
        let body = |keys: &str| {
            let scene = Scene::from_toml(&object(keys)).unwrap();
            scene.object[0].body("object[0]", &scene.object[0].shape().unwrap()).unwrap()
        };
        assert_eq!(body(""), None, "kinematic by default");
        let b = body("dynamic = true\nmass = 5.0\n").unwrap();
        assert_eq!(b.mass, 5.0);
        assert!((b.inertia - 5.0 * (0.3f64 * 0.3 + 0.2 * 0.2) / 12.0).abs() < 1e-12, "a lamina's inertia: {b:?}");
        let b = body("dynamic = true\ndensity = 600.0\ndraft = 0.2\ninertia = 0.05\nlinear_damping = 0.5\n").unwrap();
        assert!((b.mass - 600.0 * 0.06 * 0.2).abs() < 1e-9 && b.inertia == 0.05, "{b:?}");
        assert_eq!((b.linear_damping, b.angular_damping), (0.5, 0.0));
        for (keys, key) in [
            ("mass = 5.0\n", "object[0].mass"),
            ("linear_damping = 1.0\n", "object[0].linear_damping"),
            ("dynamic = true\n", "object[0].mass"),
            ("dynamic = true\nmass = 5.0\ndensity = 600.0\ndraft = 0.2\n", "object[0].mass"),
            ("dynamic = true\ndensity = 600.0\n", "object[0].draft"),
            ("dynamic = true\ndraft = 0.2\n", "object[0].density"),
            ("dynamic = true\nmass = 0.0\n", "object[0].mass"),
            ("dynamic = true\nmass = 1e-300\n", "object[0].mass"),
            ("dynamic = true\nmass = 1e300\n", "object[0].mass"),
            ("dynamic = true\ndensity = 1e-9\ndraft = 0.2\n", "object[0].density"),
            ("dynamic = true\nmass = 5.0\ninertia = -1.0\n", "object[0].inertia"),
            ("dynamic = true\nmass = 5.0\nangular_damping = nan\n", "object[0].angular_damping"),
        ] {
            match Scene::from_toml(&object(keys)) {
                Err(SceneError::Invalid { key: k, reason }) => assert_eq!(k, key, "{keys}: {reason}"),
                other => panic!("{keys}: {other:?}"),
            }
        }
    }

    #[test]
    fn the_issue_example_parses() {
        let text = r#"
[domain]
min = [0.0, 0.0]
max = [10.0, 0.5]
boundary_x = "wall"
boundary_y = "periodic"
[solver]
spacing = 0.02
smoothing_ratio = 2.0
gravity = 9.81
viscosity = 0.0
kernel = "paper"
integrator = "symplectic-euler"
cfl = 0.25
[[water]]
rect = { min = [0.0, 0.0], max = [5.0, 0.5] }
depth = 1.0
velocity = [0.0, 0.0]
[[object]]
circle = { center = [7.0, 0.25], radius = 0.1 }
velocity = [1.0, 0.0]
[output]
cell = 0.02
"#;
        let s = Scene::from_toml(text).unwrap();
        assert_eq!(s.solver.kernel, KernelChoice::Paper);
        assert_eq!(s.domain.boundary_y, Boundary::Periodic);
        assert_eq!(s.object.len(), 1);
        assert_eq!(Scene::from_toml(&s.to_toml()).unwrap(), s);
    }

    #[test]
    fn unknown_keys_are_named_with_their_line() {
        match err(&format!("{MINIMAL}[solver]\nspacin = 0.1\n")) {
            SceneError::Parse { line, message, .. } => {
                assert_eq!(line, 5);
                assert!(message.contains("spacin"), "{message}");
            }
            e => panic!("{e}"),
        }
    }

    #[test]
    fn bad_values_name_their_key() {
        let cases = [
            ("[solver]\nspacing = -0.1\n", "solver.spacing"),
            ("[solver]\nspacing = nan\n", "solver.spacing"),
            ("[solver]\nsmoothing_ratio = 1.0\n", "solver.smoothing_ratio"),
            ("[solver]\ncfl = 0.2\ndt = 0.001\n", "solver.dt"),
            ("[[water]]\nrect = { min = [0.0, 0.0], max = [0.5, 0.5] }\ndepth = -1.0\n", "water[0].depth"),
            ("[[water]]\nrect = { min = [0.0, 0.0], max = [0.5, 0.5] }\ndepth = nan\n", "water[0].depth"),
            ("[[water]]\nrect = { min = [0.5, 0.0], max = [1.5, 0.5] }\ndepth = 1.0\n", "water[0]"),
            ("[[water]]\ndepth = 1.0\n", "water[0]"),
            ("[[object]]\ncircle = { center = [0.95, 0.5], radius = 0.1 }\n", "object[0]"),
            ("[[object]]\npolygon = [[0,0],[0.5,0],[0.5,0.5],[0.25,0.1],[0,0.5]]\n", "object[0].polygon"),
            ("[output]\ncell = 0.0\n", "output.cell"),
        ];
        for (tail, key) in cases {
            match err(&format!("{MINIMAL}{tail}")) {
                SceneError::Invalid { key: k, .. } => assert_eq!(k, key, "{tail}"),
                e => panic!("{tail}: {e}"),
            }
        }
    }

    #[test]
    fn finite_but_absurd_physical_values_are_refused_naming_the_key() {
        let water = "[[water]]\nrect = { min = [0.0, 0.0], max = [0.5, 0.5] }\n";
        let object = "[[object]]\ncircle = { center = [0.5, 0.5], radius = 0.1 }\n";
        // A scene with one value set to `v`, and the key it is.
        let scenes = |v: &str| {
            [
                (format!("{MINIMAL}[solver]\ngravity = {v}\n"), "solver.gravity"),
                (format!("{MINIMAL}[solver]\nviscosity = {v}\n"), "solver.viscosity"),
                (format!("{MINIMAL}[solver]\nartificial_viscosity = {v}\n"), "solver.artificial_viscosity"),
                (format!("{MINIMAL}{water}depth = {v}\n"), "water[0].depth"),
                (format!("{MINIMAL}{water}depth = 1.0\nvelocity = [0.0, -{v}]\n"), "water[0].velocity"),
                (format!("{MINIMAL}{object}velocity = [{v}, 0.0]\n"), "object[0].velocity"),
                (format!("{MINIMAL}{object}angular_velocity = -{v}\n"), "object[0].angular_velocity"),
                (format!("{MINIMAL}{object}depth = {v}\n"), "object[0].depth"),
            ]
        };
        for (text, key) in scenes("1e308") {
            match err(&text) {
                SceneError::Invalid { key: k, reason } => {
                    assert_eq!(k, key, "{text}");
                    assert!(reason.contains("1e308") && reason.len() < 100, "{key}: {reason}");
                }
                e => panic!("{text}: {e}"),
            }
        }
        // Each at its bound is accepted.
        let at_bound = |key: &str| match key {
            "solver.gravity" => bounds::MAX_GRAVITY,
            "solver.viscosity" => bounds::MAX_VISCOSITY,
            "solver.artificial_viscosity" => bounds::MAX_ARTIFICIAL_VISCOSITY,
            "water[0].depth" | "object[0].depth" => bounds::MAX_DEPTH,
            "object[0].angular_velocity" => bounds::MAX_ANGULAR_SPEED,
            _ => bounds::MAX_SPEED,
        };
        for (i, (_, key)) in scenes("0").iter().enumerate() {
            let text = &scenes(&format!("{:?}", at_bound(key)))[i].0;
            Scene::from_toml(text).unwrap_or_else(|e| panic!("{key} at its bound: {e}"));
        }
        let far = "[domain]\nmin = [-1e8, 0.0]\nmax = [0.0, 1.0]\n";
        assert!(matches!(err(far), SceneError::Invalid { key, .. } if key == "domain.min"));
        let wide = "[domain]\nmin = [-1e7, 0.0]\nmax = [1e7, 2e5]\n[solver]\nspacing = 1e5\n";
        Scene::from_toml(wide).expect("a domain at the coordinate bound");
    }

    #[test]
    fn depths_that_vanish_in_f32_are_refused_and_the_shallowest_allowed_steps() {
        let water =
            |d: &str| format!("{MINIMAL}[[water]]\nrect = {{ min = [0.0, 0.0], max = [1.0, 1.0] }}\ndepth = {d}\n");
        let object = |d: &str| {
            format!("{}[[object]]\ncircle = {{ center = [0.5, 0.5], radius = 0.1 }}\ndepth = {d}\n", water("0.1"))
        };
        // 5e-324 is positive in f64 and 0 in f32: the lake at rest it seeded diverged at step 1.
        for (text, key) in [(water("5e-324"), "water[0].depth"), (object("1e-30"), "object[0].depth")] {
            match err(&text) {
                SceneError::Invalid { key: k, reason } => {
                    assert_eq!(k, key);
                    assert!(reason.starts_with("must be at least 1e-9 m"), "{reason}");
                }
                e => panic!("{text}: {e}"),
            }
        }
        for text in [water("1e-9"), object("1e-9")] {
            let scene = Scene::from_toml(&text).unwrap();
            use crate::solver::Solver;
            let mut s = crate::solver::CpuSolver::new(&scene).unwrap();
            for _ in 0..3 {
                s.step(f64::INFINITY).unwrap_or_else(|e| panic!("{text}: {e}"));
            }
        }
    }

    #[test]
    fn a_domain_too_large_for_its_neighbour_grid_is_refused() {
        // 10 km square at 1 cm spacing: 2.5·10¹¹ cells of 2 cm.
        let text = "[domain]\nmin = [0.0, 0.0]\nmax = [1e4, 1e4]\n[solver]\nspacing = 0.01\n";
        match err(text) {
            SceneError::Invalid { key, reason } => {
                assert_eq!(key, "domain");
                assert!(reason.contains("neighbour grid"), "{reason}");
            }
            e => panic!("{e}"),
        }
        // The same domain at 10 m spacing: 500² cells.
        Scene::from_toml("[domain]\nmin = [0.0, 0.0]\nmax = [1e4, 1e4]\n[solver]\nspacing = 10.0\n").unwrap();
    }

    #[test]
    fn short_periodic_axes_are_refused() {
        let text =
            "[domain]\nmin = [0.0, 0.0]\nmax = [0.1, 1.0]\nboundary_x = \"periodic\"\n[solver]\nspacing = 0.02\n";
        assert!(matches!(err(text), SceneError::Invalid { key, .. } if key == "domain.boundary_x"));
    }

    #[test]
    fn the_smoothing_keys_parse_and_are_checked() {
        let scene = |domain: &str, solver: &str| {
            format!("[domain]\nmin = [0.0, 0.0]\nmax = [1.0, 1.0]\n{domain}[solver]\nspacing = 0.02\n{solver}")
        };
        let ok = Scene::from_toml(&scene("", "smoothing = \"adaptive\"\nmax_smoothing_growth = 2.5\n")).unwrap();
        assert_eq!((ok.solver.smoothing, ok.solver.max_smoothing_growth), (Smoothing::Adaptive, 2.5));
        let plain = Scene::from_toml(&scene("", "")).unwrap().solver;
        assert_eq!((plain.smoothing, plain.max_smoothing_growth), (Smoothing::Fixed, DEFAULT_MAX_SMOOTHING_GROWTH));
        for growth in ["1.0", "4.5", "nan"] {
            let text = scene("", &format!("smoothing = \"adaptive\"\nmax_smoothing_growth = {growth}\n"));
            assert!(
                matches!(err(&text), SceneError::Invalid { key, .. } if key == "solver.max_smoothing_growth"),
                "growth {growth}"
            );
        }
        assert!(matches!(err(&scene("", "smoothing = \"variable\"\n")), SceneError::Parse { .. }));
        // Hex wall sites carry half a volume, which the law would read as half the area.
        let hex = "smoothing = \"adaptive\"\nlattice = \"hex\"\n";
        assert!(matches!(err(&scene("", hex)), SceneError::Invalid { key, .. } if key == "solver.smoothing"));
        let periodic = "boundary_x = \"periodic\"\nboundary_y = \"periodic\"\n";
        assert_eq!(Scene::from_toml(&scene(periodic, hex)).unwrap().solver.lattice, LatticeKind::Hex);
    }
}
