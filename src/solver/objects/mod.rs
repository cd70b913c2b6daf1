//! Objects: the pose and velocity of a solid, where its virtual particles are, and for a
//! dynamic one how the water's force and torque move it. Backend-neutral: both backends
//! place virtual particles from this.

pub mod contact;

use glam::{DVec2, Vec2};

use super::{ObjectMotion, SolverError};
use crate::scene::{Body, Boundary, ObjectSeed, Shape};

/// Density of water, kg/m³: a particle of volume `V` has mass `ρ V`, so that forces on
/// objects are in newtons.
pub const WATER_DENSITY: f64 = 1000.0;

/// The shift that takes the displacement `d` to its shortest periodic image: per axis, minus
/// the multiple of that axis's period (0: not periodic) nearest `d`. The loads' lever arms and
/// the contacts across seams take their images by this one rule.
pub fn image_shift(d: DVec2, periods: [f64; 2]) -> DVec2 {
    let mut shift = DVec2::ZERO;
    for axis in (0..2).filter(|&k| periods[k] > 0.0) {
        shift[axis] = -periods[axis] * (d[axis] / periods[axis]).round();
    }
    shift
}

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
    /// The water's load of the last force pass: what a dynamic object's next kick applies.
    pub load: Load,
    /// Largest distance of a virtual particle from the centroid, m.
    radius: f64,
    /// The shape about its centroid at angle 0: what contacts test points against.
    local: Shape,
    /// A bound on the shape's distance from the centroid at any angle, m.
    extent: f64,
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
        let local = seed.shape.translated(-seed.shape.centroid());
        let (lo, hi) = local.bbox();
        let extent = lo.abs().max(hi.abs()).length();
        Object { seed, motion, load: Load::default(), radius, local, extent }
    }

    /// The shape about its centroid at angle 0, and a bound on its distance from the centroid
    /// at any angle, m: what water is moved out of.
    pub fn hull(&self) -> (&Shape, f64) {
        (&self.local, self.extent)
    }

    /// The periods its virtual particles wrap across in a domain of `size` with `boundary`
    /// (0: none): a dynamic object's particles past a periodic seam are its part across it (a
    /// kinematic one's are dropped, as in the paper's scenes).
    pub fn periods(&self, boundary: [Boundary; 2], size: Vec2) -> [f64; 2] {
        let wraps = |axis: usize| boundary[axis] == Boundary::Periodic && self.body().is_some();
        [0, 1].map(|a| if wraps(a) { size[a] as f64 } else { 0.0 })
    }

    /// Mass, inertia and damping, for a dynamic object.
    pub fn body(&self) -> Option<&Body> {
        self.seed.body.as_ref()
    }

    /// Changes a dynamic object's velocity by the water's load over `dt` (the integrator's
    /// kick, as the water's velocities are kicked by their accelerations), then damps it
    /// exactly, `e^(−c dt)`, so that no damping can reverse a velocity. A kinematic object
    /// keeps its velocity.
    pub fn kick(&mut self, dt: f64) {
        if let Some(b) = self.seed.body {
            let m = &mut self.motion;
            m.velocity = (m.velocity + self.load.force * (dt / b.mass)) * (-b.linear_damping * dt).exp();
            m.angular_velocity =
                (m.angular_velocity + self.load.torque * (dt / b.inertia)) * (-b.angular_damping * dt).exp();
        }
    }

    /// The motion after `impulse` (N·s) at the world point `at`: the velocity changed by
    /// `J / m`, the angular velocity by `(at − c) × J / I`. `None` for a kinematic object,
    /// which takes no impulse.
    pub fn after_impulse(&self, impulse: DVec2, at: DVec2) -> Option<ObjectMotion> {
        let b = self.seed.body?;
        let mut m = self.motion;
        m.velocity += impulse / b.mass;
        m.angular_velocity += (at - m.position).perp_dot(impulse) / b.inertia;
        Some(m)
    }

    /// Applies [`after_impulse`](Self::after_impulse); `false` for a kinematic object.
    pub fn apply_impulse(&mut self, impulse: DVec2, at: DVec2) -> bool {
        self.after_impulse(impulse, at).map(|m| self.motion = m).is_some()
    }

    /// Largest acceleration of any virtual particle under the last load, m/s²: a dynamic
    /// object's linear and angular acceleration and the centripetal one of its spin. It bounds
    /// the time step like the water's accelerations do, so that a light object in fast flow
    /// moves at most a fraction of a smoothing length in a step. 0 for kinematic objects.
    pub fn max_point_accel(&self) -> f64 {
        self.seed.body.map_or(0.0, |b| {
            let w = self.motion.angular_velocity;
            self.load.force.length() / b.mass + (self.load.torque.abs() / b.inertia + w * w) * self.radius
        })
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

    /// Kicks a dynamic object by `kick` (see [`Object::kick`]), then moves the pose on by `dt`
    /// at the velocity: the integrator's kick and drift. A kinematic object only drifts.
    pub fn advance(&mut self, kick: f64, dt: f64) {
        self.kick(kick);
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

/// The objects' fastest point speed and largest point acceleration (0 for kinematic ones),
/// which bound the time step beside the water's signal on both backends.
pub fn signal(objects: &[Object]) -> (f32, f32) {
    let fold = |f: fn(&Object) -> f64| objects.iter().map(f).fold(0.0, f64::max) as f32;
    (fold(Object::max_point_speed), fold(Object::max_point_accel))
}

/// Advances every object by `dt`, a dynamic one first kicked by `kick` seconds of its load
/// (see [`Object::advance`]); where the scene has dynamic objects, then resolves their contacts
/// with each other and the `walls`, and brings one that crossed a periodic seam in at the other
/// side, `size` from the domain minimum `origin`. Both backends move their objects by this,
/// before the water is moved out of the bodies.
pub fn advance_all(
    objects: &mut [Object],
    kick: f64,
    dt: f64,
    dynamic: bool,
    walls: &contact::Walls,
    origin: DVec2,
    size: DVec2,
) {
    for o in objects.iter_mut() {
        o.advance(kick, dt);
    }
    if !dynamic {
        return;
    }
    contact::resolve(objects, walls);
    for o in objects.iter_mut().filter(|o| o.body().is_some()) {
        for axis in (0..2).filter(|&a| walls.periodic[a]) {
            let x = &mut o.motion.position[axis];
            *x = origin[axis] + (*x - origin[axis]).rem_euclid(size[axis]);
        }
    }
}

/// The motion of object `index` among `objects`: what both backends answer
/// [`Solver::object_motion`](super::Solver::object_motion) with.
pub fn motion(objects: &[Object], index: usize) -> Result<ObjectMotion, SolverError> {
    objects.get(index).map(|o| o.motion).ok_or(SolverError::UnknownObject { index, count: objects.len() })
}

/// Applies `impulse` (N·s) at the world point `at` to object `index` among `objects`: what both
/// backends do for [`Solver::apply_impulse`](super::Solver::apply_impulse).
pub fn apply_impulse(objects: &mut [Object], index: usize, impulse: DVec2, at: DVec2) -> Result<(), SolverError> {
    if !impulse.is_finite() || !at.is_finite() {
        return Err(SolverError::BadImpulse { impulse: impulse.to_array(), at: at.to_array() });
    }
    use crate::scene::bounds::{MAX_ANGULAR_SPEED, MAX_SPEED};
    let count = objects.len();
    let object = objects.get_mut(index).ok_or(SolverError::UnknownObject { index, count })?;
    let m = object.after_impulse(impulse, at).ok_or(SolverError::Kinematic { index })?;
    // Written so that a NaN (an `inf − inf` from a point 1e306 m away) is refused too.
    let within = [m.velocity.x, m.velocity.y].iter().all(|v| v.abs() <= MAX_SPEED)
        && m.angular_velocity.abs() <= MAX_ANGULAR_SPEED;
    if !within {
        return Err(SolverError::TooFast {
            index,
            velocity: m.velocity.to_array(),
            angular_velocity: m.angular_velocity,
            max_speed: MAX_SPEED,
            max_angular_speed: MAX_ANGULAR_SPEED,
        });
    }
    object.motion = m;
    Ok(())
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
