//! The [`Solver`] trait every backend implements, the effects that assemble a step, and the
//! types solvers report with.

mod backend;
pub mod cpu;
pub mod gpu;
mod later;
pub mod objects;
mod stats;

pub use backend::{make_solver, BackendChoice, BackendError, Device, UnknownBackend};
pub use cpu::CpuSolver;
pub use gpu::{GpuContext, GpuSolver};
pub use later::LaterField;
pub use stats::{Pass, PassStat, StepStats};

use glam::{DVec2, Vec2};
use serde::Serialize;

use crate::field::{HeightField, PointSample, RasterSpec};
use crate::scene::{Boundary, Integrator, Scene, SceneError, Seeding, TimeStep};
use crate::sph::smoothing::GRID_CELLS_PER_H;
use crate::sph::{AdaptiveSmoothing, AxisWrap, GridGeometry, KernelSet, Smoothing, Walls};
use crate::terrain::{Bed, Ground};

/// Why a step was not taken or went wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StepError {
    /// The fixed time step is too large for the current state; the state is unchanged.
    #[error(
        "step refused at t = {time:.4} s: dt = {dt:.3e} s amounts to a stability number of {number:.3}, \
         above solver.max_cfl = {max_cfl}; use a smaller solver.dt or an adaptive solver.cfl"
    )]
    Unstable {
        /// Simulated time, s.
        time: f64,
        /// The step that was refused, s.
        dt: f64,
        /// `max(dt·(|u| + √(gh))/H, dt·√(|a|/H))`.
        number: f64,
        /// The limit in force.
        max_cfl: f64,
    },
    /// The device failed (a GPU read-back did not complete); the state is unknown.
    #[error(transparent)]
    Device(#[from] DeviceError),
    /// A step took no time (the time step vanished: something moves absurdly fast), so
    /// stepping on would never reach the target; the state is as far as it got.
    #[error("stepping stalled at t = {time} s: the time step vanished (is something moving absurdly fast?)")]
    Stalled {
        /// Simulated time reached.
        time: f64,
    },
    /// A value became NaN or infinite.
    #[error("non-finite {quantity} at step {step}: the simulation diverged")]
    NonFinite {
        /// What was not finite.
        quantity: &'static str,
        /// Step count when it was found.
        step: u64,
    },
}

/// A device that did not hand back what it was asked for. What it held is unknown, and no
/// value stands in for what could not be read: a caller gets this error, never an empty
/// particle list, diagnostics of no water or a field of zeros.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DeviceError {
    /// The GPU did not finish the submitted work in the time allowed.
    #[error("the GPU did not finish its work in time")]
    Timeout,
    /// Waiting for a submission failed otherwise (wgpu's reason).
    #[error("waiting for the GPU failed: {0}")]
    Poll(String),
    /// Mapping a read-back buffer failed.
    #[error("mapping a GPU read-back buffer failed")]
    Map,
    /// The read-back was dropped before it completed (the device was lost).
    #[error("the GPU dropped a read-back before it completed (device lost?)")]
    Dropped,
    /// A failure injected with [`GpuContext::fail_readbacks`], for tests of failure paths.
    #[error("GPU read-back failed (injected)")]
    Injected,
}

/// Errors of calls that change a solver between steps.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SolverError {
    /// The scene is not acceptable.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// No object with this index.
    #[error("no object {index}: the scene has {count}")]
    UnknownObject {
        /// Index asked for.
        index: usize,
        /// Objects the solver has.
        count: usize,
    },
    /// A pose or velocity that is not finite.
    #[error("object motion must be finite, got {0:?}")]
    BadMotion(ObjectMotion),
    /// An impulse or its point that is not finite.
    #[error("an impulse and its point must be finite, got {impulse:?} at {at:?}")]
    BadImpulse {
        /// N·s.
        impulse: [f64; 2],
        /// World point, m.
        at: [f64; 2],
    },
    /// An impulse that would move an object faster than a scene may set it moving
    /// (`scene::bounds`): the next step would diverge.
    #[error(
        "the impulse would move object {index} at {velocity:?} m/s and {angular_velocity} rad/s, beyond the \
         bounds of {max_speed:e} m/s and {max_angular_speed:e} rad/s"
    )]
    TooFast {
        /// The object.
        index: usize,
        /// The velocity it would have, m/s.
        velocity: [f64; 2],
        /// The angular velocity it would have, rad/s.
        angular_velocity: f64,
        /// The bound on a velocity component.
        max_speed: f64,
        /// The bound on the angular velocity.
        max_angular_speed: f64,
    },
    /// An impulse for a kinematic object, which no force moves.
    #[error("object {index} is kinematic: only dynamic objects (`dynamic = true`) take impulses")]
    Kinematic {
        /// The object.
        index: usize,
    },
    /// The device failed while the change was applied (a GPU read-back did not complete).
    #[error(transparent)]
    Device(#[from] DeviceError),
}

/// Pose and velocity of an object: set by the caller between steps, advanced by the solver
/// during them (a dynamic object's velocity by the water's load too).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct ObjectMotion {
    /// World position of the centroid, m.
    pub position: DVec2,
    /// Orientation, radians counter-clockwise from the shape as given.
    pub angle: f64,
    /// Velocity of the centroid, m/s.
    pub velocity: DVec2,
    /// Angular velocity, rad/s.
    pub angular_velocity: f64,
}

impl ObjectMotion {
    fn is_finite(&self) -> bool {
        self.position.is_finite()
            && self.angle.is_finite()
            && self.velocity.is_finite()
            && self.angular_velocity.is_finite()
    }
}

/// Totals over the water, for conservation checks. Sums are in f64.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Diagnostics {
    /// Water particles.
    pub particles: usize,
    /// `Σ V_j`, m³.
    pub volume: f64,
    /// Volume removed through open boundaries so far, m³.
    pub outflow_volume: f64,
    /// `Σ V_j u_j`, m⁴/s (momentum over water density).
    pub momentum: [f64; 2],
    /// `Σ ½ V_j |u_j|²`, m⁵/s².
    pub kinetic_energy: f64,
    /// `Σ ½ g V_j h_j` (plus `Σ g V_j b(x_j)` over terrain), m⁵/s²: the energy the consistent
    /// scheme conserves with the kinetic.
    pub potential_energy: f64,
    /// Largest particle speed, m/s.
    pub max_speed: f64,
}

impl Diagnostics {
    /// Totals over particle arrays (same order on every backend, so the same f64 sums), with
    /// the outflow the backend counted.
    pub fn of(vel: &[Vec2], h: &[f32], vol: &[f32], gravity: f32, outflow_volume: f64) -> Diagnostics {
        let g = gravity as f64;
        let (mut volume, mut momentum, mut kinetic, mut potential, mut max_speed) =
            (0.0, DVec2::ZERO, 0.0, 0.0, 0.0f64);
        for ((u, &h), &v) in vel.iter().zip(h).zip(vol) {
            let (v, u, h) = (v as f64, u.as_dvec2(), h as f64);
            volume += v;
            momentum += v * u;
            kinetic += 0.5 * v * u.length_squared();
            potential += 0.5 * g * v * h;
            max_speed = max_speed.max(u.length());
        }
        Diagnostics {
            particles: vel.len(),
            volume,
            outflow_volume,
            momentum: momentum.to_array(),
            kinetic_energy: kinetic,
            potential_energy: potential,
            max_speed,
        }
    }

    /// Adds the bed's part of the potential energy, `Σ g V_j b(x_j)`, where there is a bed
    /// (`pos` relative to the domain minimum, in the order of `vol`).
    pub fn with_bed(mut self, bed: Option<&Bed>, pos: &[Vec2], vol: &[f32], gravity: f32) -> Diagnostics {
        if let Some(bed) = bed {
            let g = gravity as f64;
            self.potential_energy +=
                pos.iter().zip(vol).map(|(&x, &v)| g * v as f64 * bed.elevation(x) as f64).sum::<f64>();
        }
        self
    }
}

/// What a backend is and where it runs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BackendInfo {
    /// `"cpu"` or `"gpu"`.
    pub backend: &'static str,
    /// Device: the CPU's worker threads, or the GPU adapter's name.
    pub adapter: String,
    /// What kind of device runs it: `"cpu"` for the CPU backend; for the GPU backend the
    /// adapter's type, `"discrete-gpu"`, `"integrated-gpu"`, `"virtual-gpu"`, `"software"`
    /// (lavapipe and other CPU adapters) or `"other"`. A run meant for a card can check it
    /// did not land on a software adapter.
    pub adapter_type: &'static str,
}

/// The effects a scene calls for; each turns on the passes it needs and nothing else.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Effects {
    /// Some axis has walls: mirror-image height and pressure passes.
    pub walls: bool,
    /// Some axis is open: particles are removed (in the integrate pass, no pass of its own).
    pub open: bool,
    /// `solver.viscosity > 0`: the viscous pass.
    pub viscosity: bool,
    /// `solver.artificial_viscosity > 0`: fused into the pressure passes.
    pub artificial_viscosity: bool,
    /// The scene has objects: virtual-particle passes.
    pub objects: bool,
    /// `solver.smoothing = "adaptive"`: each particle's smoothing length is solved with its
    /// height, and the height and pressure passes gather the wall images themselves (a
    /// particle's `H` depends on them), so there are no separate wall passes.
    pub adaptive_smoothing: bool,
    /// The scene has a `[terrain]`: the bed's slope pass. A flat bed runs none.
    pub terrain: bool,
}

impl Effects {
    /// The effects of `scene`, as seeded.
    pub fn of(scene: &Scene) -> Effects {
        let s = &scene.solver;
        let axes = [scene.domain.boundary_x, scene.domain.boundary_y];
        Effects {
            walls: axes.contains(&Boundary::Wall),
            open: axes.contains(&Boundary::Open),
            viscosity: s.viscosity > 0.0,
            artificial_viscosity: s.artificial_viscosity > 0.0,
            objects: !scene.object.is_empty(),
            adaptive_smoothing: s.smoothing == Smoothing::Adaptive,
            terrain: !scene.terrain.is_empty(),
        }
    }

    /// The passes of one step, in order, for these effects and `integrator`.
    pub fn plan(&self, integrator: Integrator) -> Vec<Pass> {
        let mut plan = vec![Pass::Integrate];
        if self.objects {
            plan.push(Pass::ObjectMove);
        }
        plan.extend([Pass::GridCount, Pass::GridScan, Pass::GridScatter, Pass::Height]);
        let wall_passes = self.walls && !self.adaptive_smoothing;
        if wall_passes {
            plan.push(Pass::WallHeight);
        }
        plan.push(Pass::Pressure);
        if wall_passes {
            plan.push(Pass::WallPressure);
        }
        if self.viscosity {
            plan.push(Pass::Viscosity);
        }
        if self.objects {
            plan.extend([Pass::ObjectGrid, Pass::ObjectForce]);
        }
        if self.terrain {
            plan.push(Pass::Terrain);
        }
        if integrator == Integrator::Leapfrog {
            plan.push(Pass::Kick);
        }
        plan.push(Pass::TimeStep);
        plan
    }
}

/// The scene's solver settings in the form the passes use (f32, relative coordinates).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    /// Kernels and smoothing length.
    pub kernels: KernelSet,
    /// Gravity, m/s².
    pub gravity: f32,
    /// Kinematic viscosity, m²/s.
    pub viscosity: f32,
    /// Artificial viscosity α.
    pub alpha: f32,
    /// Integration scheme.
    pub integrator: Integrator,
    /// Fixed or adaptive time step.
    pub time_step: TimeStep,
    /// Largest adaptive step, s.
    pub max_dt: f64,
    /// Largest stability number a step may have.
    pub max_cfl: f64,
    /// World position of the domain minimum (particle positions are relative to it).
    pub origin: DVec2,
    /// Domain extent, m.
    pub size: Vec2,
    /// Boundary per axis.
    pub boundary: [Boundary; 2],
    /// The adaptive smoothing length's law and calibration, or `None` where `H` is fixed.
    pub adaptive: Option<AdaptiveParams>,
}

/// What the adaptive smoothing length needs besides its law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptiveParams {
    /// `H_i = H₀ (h⁰_i / h_i)^½` and its bounds.
    pub law: AdaptiveSmoothing,
    /// The lattice's kernel sum at `H₀` for unit volumes ([`crate::sph::Lattice::kernel_sum`]):
    /// seeding gives a particle of a still body of depth `d` the volume `d / rest_sum`, so
    /// the height it stands for at rest is `h⁰_i = V_i · rest_sum`, and a still body keeps
    /// `H = H₀` exactly.
    pub rest_sum: f32,
    /// Newton steps per time step, from the last step's `H` (see [`AdaptiveSmoothing::solve`]).
    pub iterations: u32,
}

/// Newton steps of the adaptive smoothing length per time step, from the last step's `H`,
/// which the step has moved little from the solution.
pub const SMOOTHING_ITERATIONS: u32 = 1;

impl Params {
    /// Seconds of the accelerations the first kick of a step of `dt` applies: half the step for
    /// leapfrog, which kicks again at its end, the whole step for symplectic Euler. The water's
    /// and the dynamic objects' first kicks, on both backends.
    pub fn first_kick(&self, dt: f64) -> f64 {
        if self.integrator == Integrator::Leapfrog {
            0.5 * dt
        } else {
            dt
        }
    }

    /// Parameters of a validated scene.
    pub fn of(scene: &Scene) -> Params {
        let s = &scene.solver;
        let boundary = [scene.domain.boundary_x, scene.domain.boundary_y];
        let (size, wrap) = (scene.extent().as_vec2(), Self::wrap_of(boundary));
        Params {
            kernels: scene.kernels(),
            gravity: s.gravity as f32,
            viscosity: s.viscosity as f32,
            alpha: s.artificial_viscosity as f32,
            integrator: s.integrator,
            time_step: s.time_step(),
            max_dt: s.max_dt,
            max_cfl: s.max_cfl,
            origin: DVec2::from(scene.domain.min),
            size,
            boundary,
            adaptive: (s.smoothing == Smoothing::Adaptive).then(|| AdaptiveParams {
                law: AdaptiveSmoothing {
                    choice: s.kernel,
                    h0: s.smoothing_length() as f32,
                    max_growth: Self::smoothing_growth(scene, size, wrap) as f32,
                    max_shrink: s.max_smoothing_growth as f32,
                },
                rest_sum: scene.lattice().kernel_sum(&scene.kernels()) as f32,
                iterations: SMOOTHING_ITERATIONS,
            }),
        }
    }

    /// The adaptive smoothing length's cap on `H / H₀`: `solver.max_smoothing_growth`, or less
    /// where the domain is too small for it:
    /// - on a periodic axis a query block must not wrap onto itself: at most `⌊(n − 1)/2⌋`
    ///   cells each side on an axis of `n` (see [`crate::sph::Neighbourhood::for_each_within`]);
    ///   validation keeps periodic axes at least `3 H₀` long (six cells of `H₀ / 2`), which
    ///   leaves at least `H₀`;
    /// - on a walled axis a particle sees one image across each wall, which is every image
    ///   while the support is at most the axis's length (an image of an image lies at least
    ///   that far away).
    fn smoothing_growth(scene: &Scene, size: Vec2, wrap: [AxisWrap; 2]) -> f64 {
        let s = &scene.solver;
        let h0 = s.smoothing_length();
        let geo = GridGeometry::new(size, (h0 / GRID_CELLS_PER_H) as f32, wrap);
        let boundary = [scene.domain.boundary_x, scene.domain.boundary_y];
        let most = |axis: usize| match boundary[axis] {
            Boundary::Periodic => ((geo.dims[axis] - 1) / 2) as f64 * geo.cell[axis] as f64,
            Boundary::Wall => size[axis] as f64,
            Boundary::Open => f64::INFINITY,
        };
        (0..2).map(|a| most(a) / h0).fold(s.max_smoothing_growth, f64::min).max(1.0)
    }

    /// The largest support of any particle's kernel: `H`, or the adaptive law's cap.
    pub fn support(&self) -> f32 {
        self.adaptive.map_or(self.kernels.h, |a| a.law.bounds().1)
    }

    /// How the neighbour grid wraps each axis.
    pub fn wrap(&self) -> [AxisWrap; 2] {
        Self::wrap_of(self.boundary)
    }

    fn wrap_of(boundary: [Boundary; 2]) -> [AxisWrap; 2] {
        boundary.map(|b| if b == Boundary::Periodic { AxisWrap::Periodic } else { AxisWrap::Clamp })
    }

    /// The neighbour grid over the domain: cells of `H`, or of `H₀ / 2` with an adaptive
    /// smoothing length, whose queries span as many cells as each particle's reach needs.
    pub fn grid(&self) -> GridGeometry {
        let cell = match self.adaptive {
            Some(a) => a.law.h0 / GRID_CELLS_PER_H as f32,
            None => self.kernels.h,
        };
        GridGeometry::new(self.size, cell, self.wrap())
    }

    /// The kernels a raster or a sample reads the particles with: this scene's fixed ones, or
    /// with an adaptive smoothing length each particle's own `smoothing` (in cell order),
    /// gathered within the per-cell `reach` of the last height solve.
    pub fn raster_support<'a>(&self, smoothing: &'a [f32], reach: &'a [f32]) -> crate::field::raster::Support<'a> {
        use crate::field::raster::Support;
        match self.adaptive {
            Some(_) => Support::PerParticle { choice: self.kernels.choice, smoothing, reach },
            None => Support::Fixed(self.kernels),
        }
    }

    /// The walls whose mirror images the passes gather.
    pub fn walls(&self) -> Walls {
        Walls {
            x: self.boundary[0] == Boundary::Wall,
            y: self.boundary[1] == Boundary::Wall,
            size: self.size,
            reach: self.support(),
        }
    }
}

/// The time step both backends take, in f32 exactly as `choose_dt` in `shaders/integrate.wgsl`
/// computes it, so the two agree to the bit on the step sizes: adaptive
/// `dt = cfl · min(H / speed, √(H / accel))` capped by `max_dt`; a fixed `dt` whose stability
/// number `max(dt·speed/H, dt·√(accel/H))` exceeds `max_cfl` is refused (`Err((dt, number))`).
/// `speed` is `max |u| + √(g h)` (and the objects' fastest point), `accel` is `max |a|`; `left`
/// is the time still allowed, rounded down to f32 so a step never overshoots it. `h` is the
/// smoothing length: `H`, or with an adaptive one the smallest `H_i`.
pub fn choose_dt(p: &Params, h: f32, speed: f32, accel: f32, left: f64) -> Result<f32, (f32, f32)> {
    let left = round_down_f32(left.max(0.0));
    match p.time_step {
        TimeStep::Adaptive(cfl) => {
            let unit = (speed / h).max((accel / h).sqrt());
            let mut dt = p.max_dt as f32;
            if unit > 0.0 {
                dt = (cfl as f32 / unit).min(p.max_dt as f32);
            }
            Ok(dt.min(left))
        }
        TimeStep::Fixed(fixed) => {
            let dt = (fixed as f32).min(left);
            let number = (dt * speed / h).max(dt * (accel / h).sqrt());
            if number > p.max_cfl as f32 {
                return Err((dt, number));
            }
            Ok(dt)
        }
    }
}

/// Simulated time within this of a target counts as having reached it. Steps are f32 and
/// their sum f64, so a run of `max_dt` steps lands a few 1e-10 s short of a round target; one
/// slack for every such test (a Step's end, a frame's due time, a batch's end), so the step
/// that ends a Step to `t` is also the one that publishes the frame due at `t`.
pub const TIME_SLACK: f64 = 5e-10;

/// The largest f32 not above `x` (`x ≥ 0`).
pub fn round_down_f32(x: f64) -> f32 {
    let f = x as f32;
    if f as f64 > x && f > 0.0 {
        f32::from_bits(f.to_bits() - 1)
    } else {
        f
    }
}

/// One water particle as outputs report it: `[x, y, h, u, v]` in world coordinates.
pub type ParticleRecord = [f32; 5];

/// A Shallow Water Particles solver. The CPU backend is the reference; the GPU backend
/// implements the same trait and is tested against it.
pub trait Solver: Send {
    /// Which backend and device.
    fn backend(&self) -> BackendInfo;
    /// Simulated time, s.
    fn time(&self) -> f64;
    /// Takes one step of at most `max_dt` seconds and returns the step taken. On error the
    /// state is unchanged when the step was refused ([`StepError::Unstable`]).
    fn step(&mut self, max_dt: f64) -> Result<f64, StepError>;
    /// Water particles ordered by their stable id.
    fn particles(&self) -> Result<Vec<ParticleRecord>, DeviceError>;
    /// Height field over a region by gathering over the neighbour grid, written into `out`
    /// (`nx · ny`, row-major): the daemon passes a shared-memory sample, so the field is
    /// written where renderers read it. On an error `out` holds no field.
    fn raster_into(&mut self, spec: &RasterSpec, out: &mut [f32]) -> Result<(), DeviceError>;
    /// The same raster into a field of its own.
    fn raster(&mut self, spec: &RasterSpec) -> Result<HeightField, DeviceError> {
        let mut data = vec![0.0; spec.nx * spec.ny];
        self.raster_into(spec, &mut data)?;
        Ok(HeightField::new(spec, data))
    }
    /// The same raster without waiting for a device read-back: the GPU backend returns as soon
    /// as the pass and its copy are submitted (the next steps run while it is in flight), the
    /// CPU backend with the field computed.
    fn raster_later(&mut self, spec: &RasterSpec) -> LaterField {
        match self.raster(spec) {
            Ok(field) => LaterField::ready(field),
            Err(e) => LaterField::new(*spec, move |_| Err(e)),
        }
    }
    /// Whether [`raster_later`](Solver::raster_later) returns before the field exists (a
    /// device read-back in flight): a caller that can wait should hold the field across the
    /// next step instead of waiting for it at once.
    fn defers_raster(&self) -> bool {
        false
    }
    /// Heights and velocities at world points, gathered like the raster.
    fn sample(&mut self, points: &[DVec2]) -> Result<Vec<PointSample>, StepError>;
    /// The whole state (particles, object poses, time, outflow) as a seeding that a solver of
    /// the same scene resumes from: heights and forces are recomputed from the same positions,
    /// so the next step is the one this solver would have taken. Editing a running scene
    /// (adding water or objects) goes through it.
    fn snapshot(&self) -> Result<Seeding, StepError>;
    /// Conservation totals.
    fn diagnostics(&self) -> Result<Diagnostics, DeviceError>;
    /// Asks for per-pass times (`on`) or stops asking. The CPU backend times every pass
    /// anyway (a clock read each); the GPU backend writes timestamps between its passes only
    /// while asked, since they cost the step its single compute pass, and only where the
    /// adapter has them.
    fn time_passes(&mut self, on: bool) {
        let _ = on;
    }
    /// Whether the passes' times in [`stats`](Solver::stats) are measured: always on the CPU;
    /// on the GPU while asked for and where the adapter has timestamps (otherwise the passes
    /// count runs with no time).
    fn times_passes(&self) -> bool {
        true
    }
    /// Pass and step counters.
    fn stats(&self) -> &StepStats;
    /// The effects the step is assembled from.
    fn effects(&self) -> Effects;
    /// Number of objects.
    fn object_count(&self) -> usize;
    /// Current motion of object `index`.
    fn object_motion(&self, index: usize) -> Result<ObjectMotion, SolverError>;
    /// Moves object `index` (between steps): the caller's pose and velocity replace the
    /// solver's. A dynamic object then moves on from them under the water's load.
    fn set_object_motion(&mut self, index: usize, motion: ObjectMotion) -> Result<(), SolverError>;
    /// Applies `impulse` (N·s) at the world point `at` to dynamic object `index` (between
    /// steps); a kinematic one refuses it ([`SolverError::Kinematic`]).
    fn apply_impulse(&mut self, index: usize, impulse: DVec2, at: DVec2) -> Result<(), SolverError>;
    /// The water's force and torque on each object in the current state, in object order: the
    /// reactions `−ρ V_i a_ij` of the pair terms the object-force pass gives the water (so
    /// equal and opposite to them), the torque about each centroid. Newtons, with water of
    /// [`objects::WATER_DENSITY`]; every object has one, kinematic or not. With the leapfrog
    /// integrator and the artificial viscosity the pass reads the step's mid-point velocities
    /// and the loads its end's, so their viscous parts differ by half a step's change.
    fn object_loads(&mut self) -> Result<Vec<objects::Load>, StepError>;
    /// The bed and its rasters, where the scene has terrain: what surface fields add to the
    /// depths and renderers draw as the ground.
    fn ground(&mut self) -> Option<&mut Ground>;

    /// Takes `n` steps, each as long as the time-step rule allows (backends batch them).
    fn run_steps(&mut self, n: u64) -> Result<(), StepError> {
        for _ in 0..n {
            self.step(f64::INFINITY)?;
        }
        Ok(())
    }

    /// One step of at most `until − time`; [`StepError::Stalled`] if it took no time, so
    /// that no loop towards `until` can spin for ever.
    fn step_toward(&mut self, until: f64) -> Result<(), StepError> {
        let before = self.time();
        self.step(until - before)?;
        if self.time() <= before {
            return Err(StepError::Stalled { time: before });
        }
        Ok(())
    }

    /// Steps until simulated time reaches `until` exactly (the last step is shortened),
    /// calling `progress(time)` after each step.
    fn advance_to(&mut self, until: f64, progress: &mut dyn FnMut(f64)) -> Result<(), StepError> {
        self.advance_while(until, &mut |t| {
            progress(t);
            true
        })
    }

    /// [`advance_to`](Solver::advance_to), stopping early where `go_on(time)` returns false
    /// (called after each step, or each batch of steps on the GPU): the steps taken are the
    /// ones `advance_to` takes, so a caller that stops to save and then goes on changes
    /// nothing.
    fn advance_while(&mut self, until: f64, go_on: &mut dyn FnMut(f64) -> bool) -> Result<(), StepError> {
        // The slack keeps rounding from leaving a vanishing last step.
        while self.time() < until - TIME_SLACK {
            self.step_toward(until)?;
            if !go_on(self.time()) {
                break;
            }
        }
        Ok(())
    }
}
