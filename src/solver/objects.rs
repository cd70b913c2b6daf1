//! Kinematic objects: the pose and velocity of a solid and where its virtual particles are.
//! Backend-neutral: both backends place virtual particles from this.

use glam::{DVec2, Vec2};

use super::{ObjectMotion, SolverError};
use crate::scene::ObjectSeed;

/// Density of water, kg/m³: a particle of volume `V` has mass `ρ V`, so that forces on
/// objects are in newtons.
pub const WATER_DENSITY: f64 = 1000.0;

/// The water's force and torque on an object.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Load {
    /// Force, N.
    pub force: DVec2,
    /// Torque about the object's centroid, N·m (counter-clockwise positive).
    pub torque: f64,
}

/// An object's state as outputs report it (`objects.json`, the daemon's object streams): its
/// motion and the water's load on it, in world coordinates.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ObjectState {
    /// The object's place among the scene's objects.
    pub id: u64,
    /// Centroid, m.
    pub position: [f64; 2],
    /// Orientation, rad.
    pub angle: f64,
    /// Centroid velocity, m/s.
    pub velocity: [f64; 2],
    /// rad/s.
    pub angular_velocity: f64,
    /// The water's force on it, N.
    pub force: [f64; 2],
    /// The water's torque about its centroid, N·m.
    pub torque: f64,
}

impl ObjectState {
    /// The state of object `id` in `motion` under `load`.
    pub fn new(id: u64, motion: &ObjectMotion, load: &Load) -> ObjectState {
        ObjectState {
            id,
            position: motion.position.to_array(),
            angle: motion.angle,
            velocity: motion.velocity.to_array(),
            angular_velocity: motion.angular_velocity,
            force: load.force.to_array(),
            torque: load.torque,
        }
    }
}

/// Every object's state in `solver`, in object order, its id its index.
pub fn states(solver: &mut dyn super::Solver) -> Result<Vec<ObjectState>, super::StepError> {
    let loads = solver.object_loads()?;
    // (An index below the count always has a motion.)
    let motions = (0..loads.len()).filter_map(|index| solver.object_motion(index).ok());
    Ok(motions.zip(&loads).enumerate().map(|(index, (m, load))| ObjectState::new(index as u64, &m, load)).collect())
}

/// An object's state and the free surface under its centroid: what a renderer heaves and
/// tilts the body by.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectAt {
    /// Pose, velocity, force and torque.
    pub state: ObjectState,
    /// Free-surface elevation `h + b` at the centroid, m (the depth on a flat bed).
    pub surface: f64,
    /// Its gradient there, by central differences `delta` either side.
    pub surface_gradient: [f64; 2],
}

/// [`states`] with the free surface under each centroid, its gradient by central differences
/// `delta` either side (one gather of five points per object).
pub fn states_at(solver: &mut dyn super::Solver, delta: f64) -> Result<Vec<ObjectAt>, super::StepError> {
    let states = states(solver)?;
    if states.is_empty() {
        return Ok(Vec::new());
    }
    let mut points = Vec::with_capacity(5 * states.len());
    for s in &states {
        let c = DVec2::from(s.position);
        points.extend([c, c + DVec2::X * delta, c - DVec2::X * delta, c + DVec2::Y * delta, c - DVec2::Y * delta]);
    }
    let samples = solver.sample(&points)?;
    Ok(states
        .into_iter()
        .zip(samples.chunks(5))
        .map(|(state, p)| {
            let (s, ds) = (|k: usize| p[k].surface as f64, 2.0 * delta);
            ObjectAt { state, surface: s(0), surface_gradient: [(s(1) - s(2)) / ds, (s(3) - s(4)) / ds] }
        })
        .collect())
}

/// One object: its virtual particles in its own frame and its motion.
#[derive(Debug, Clone, PartialEq)]
pub struct Object {
    /// Virtual particles, volume, depth and shape.
    pub seed: ObjectSeed,
    /// Current pose and velocity.
    pub motion: ObjectMotion,
    /// Largest distance of a virtual particle from the centroid, m.
    radius: f64,
}

impl Object {
    /// An object at its seeded pose.
    pub fn new(seed: ObjectSeed) -> Object {
        let motion = ObjectMotion {
            position: seed.position,
            angle: seed.angle,
            velocity: seed.velocity,
            angular_velocity: seed.angular_velocity,
        };
        let radius = seed.points.iter().map(|p| p.length() as f64).fold(0.0, f64::max);
        Object { seed, motion, radius }
    }

    /// The object as a seed at its current pose and velocity.
    pub fn current_seed(&self) -> ObjectSeed {
        let m = &self.motion;
        ObjectSeed {
            position: m.position,
            angle: m.angle,
            velocity: m.velocity,
            angular_velocity: m.angular_velocity,
            ..self.seed.clone()
        }
    }

    /// Moves the pose on by `dt` at the current velocity (kinematic: no force acts on it).
    pub fn advance(&mut self, dt: f64) {
        self.motion.position += self.motion.velocity * dt;
        self.motion.angle += self.motion.angular_velocity * dt;
    }

    /// Calls `f(position, velocity)` for each virtual particle, positions relative to `origin`.
    pub fn for_each_point(&self, origin: DVec2, mut f: impl FnMut(Vec2, Vec2)) {
        let m = &self.motion;
        let rot = DVec2::from_angle(m.angle);
        let centre = m.position - origin;
        for &p in &self.seed.points {
            let r = rot.rotate(p.as_dvec2());
            let v = m.velocity + m.angular_velocity * r.perp();
            f((centre + r).as_vec2(), v.as_vec2());
        }
    }

    /// Fastest speed of any virtual particle, m/s: it bounds the time step like the water's
    /// wave speed does, so a fast object cannot jump over water in one step.
    pub fn max_point_speed(&self) -> f64 {
        self.motion.velocity.length() + self.motion.angular_velocity.abs() * self.radius
    }
}

/// The motion of object `index` among `objects`: what both backends answer
/// [`Solver::object_motion`](super::Solver::object_motion) with.
pub fn motion(objects: &[Object], index: usize) -> Result<ObjectMotion, SolverError> {
    objects.get(index).map(|o| o.motion).ok_or(SolverError::UnknownObject { index, count: objects.len() })
}

/// Sets the motion of object `index` among `objects`, refusing a pose that is not finite:
/// what both backends do for [`Solver::set_object_motion`](super::Solver::set_object_motion).
pub fn set_motion(objects: &mut [Object], index: usize, motion: ObjectMotion) -> Result<(), SolverError> {
    if !motion.is_finite() {
        return Err(SolverError::BadMotion(motion));
    }
    let count = objects.len();
    objects.get_mut(index).ok_or(SolverError::UnknownObject { index, count })?.motion = motion;
    Ok(())
}
