//! A scene edited while it runs: water bodies and objects added and removed by id, without
//! losing what was simulated.
//!
//! An edit takes the solver's [`snapshot`](Solver::snapshot), changes the particles or objects
//! in it, and builds a new solver for the edited scene from it on the same device. The new
//! solver is built before the old one is dropped, so an edit that fails leaves the world as it
//! was. Step statistics carry over.

use std::ops::Range;

use glam::DVec2;

use crate::scene::{ObjectSpec, Scene, SceneError, Seeding, WaterBody};
use crate::solver::{BackendError, Device, ObjectMotion, Solver, SolverError, StepError, StepStats};
use crate::sph::ParticleScratch;

/// Why an edit was refused; the world is unchanged.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WorldError {
    /// The scene, body or object is not acceptable (the key names the field).
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// No solver could be built.
    #[error(transparent)]
    Backend(#[from] BackendError),
    /// The solver's state could not be read.
    #[error(transparent)]
    Step(#[from] StepError),
    /// The solver refused the change.
    #[error(transparent)]
    Solver(#[from] SolverError),
    /// No water body with this id.
    #[error("no water body {0}")]
    UnknownBody(u64),
    /// No object with this id.
    #[error("no object {0}")]
    UnknownObject(u64),
}

/// A water body in the world and the particles it seeded.
#[derive(Debug, Clone, PartialEq)]
pub struct Body {
    /// Id, unique within the world, from 1.
    pub id: u64,
    /// The body as spawned.
    pub spec: WaterBody,
    /// Ids of the particles it seeded (some may have left through open boundaries).
    particles: Range<u32>,
}

/// A scene with ids for its bodies and objects, and a solver running it.
pub struct World {
    /// The current description: `water` and `object` list what is in the world now.
    scene: Scene,
    device: Device,
    fallback: bool,
    solver: Box<dyn Solver>,
    bodies: Vec<Body>,
    /// Object ids in solver (and `scene.object`) order.
    objects: Vec<u64>,
    next_id: u64,
    next_particle: u32,
    /// Counters of the solvers that edits replaced.
    earlier: StepStats,
}

impl std::fmt::Debug for World {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("World").field("bodies", &self.bodies).field("objects", &self.objects).finish_non_exhaustive()
    }
}

impl World {
    /// Seeds `scene` on `device`; with `fallback`, a GPU that cannot run it hands it to the CPU.
    pub fn new(scene: Scene, device: Device, fallback: bool) -> Result<World, WorldError> {
        scene.validate()?;
        let (particles, ranges) = scene.seed_water(0, 0)?;
        let next_particle = particles.len() as u32;
        let seeding = Seeding { particles, objects: scene.seed_objects()?, time: 0.0, outflow_volume: 0.0 };
        let solver = device.solver(&scene, seeding, fallback)?;
        let bodies = scene
            .water
            .iter()
            .zip(ranges)
            .enumerate()
            .map(|(k, (spec, particles))| Body { id: k as u64 + 1, spec: spec.clone(), particles })
            .collect::<Vec<_>>();
        let objects: Vec<u64> = (0..scene.object.len() as u64).map(|k| bodies.len() as u64 + k + 1).collect();
        let next_id = (bodies.len() + objects.len()) as u64 + 1;
        Ok(World {
            scene,
            device,
            fallback,
            solver,
            bodies,
            objects,
            next_id,
            next_particle,
            earlier: StepStats::default(),
        })
    }

    /// The scene as it stands (bodies and objects as spawned; poses move on in the solver).
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The solver.
    pub fn solver(&self) -> &dyn Solver {
        self.solver.as_ref()
    }

    /// The solver, to step it.
    pub fn solver_mut(&mut self) -> &mut dyn Solver {
        self.solver.as_mut()
    }

    /// Water bodies, in spawn order.
    pub fn bodies(&self) -> &[Body] {
        &self.bodies
    }

    /// Object ids with their specs, in solver order.
    pub fn objects(&self) -> impl Iterator<Item = (u64, &ObjectSpec)> {
        self.objects.iter().copied().zip(&self.scene.object)
    }

    /// Step counters since the world was created, across edits.
    pub fn stats(&self) -> StepStats {
        let mut s = self.earlier.clone();
        s.absorb(self.solver.stats());
        s
    }

    /// Adds water; returns the body's id and how many particles it seeded. Errors name the
    /// field as `body.…`.
    pub fn spawn_body(&mut self, spec: WaterBody) -> Result<(u64, usize), WorldError> {
        let mut probe = self.scene.clone();
        probe.water = vec![spec.clone()];
        probe.object.clear();
        probe.validate().map_err(|e| rename(e, "water[0]", "body"))?;
        let mut seeding = self.solver.snapshot()?;
        let (fresh, mut ranges) =
            probe.seed_water(self.next_particle, seeding.particles.len()).map_err(|e| rename(e, "water[0]", "body"))?;
        let added = fresh.len();
        seeding.particles.append(fresh);
        let mut scene = self.scene.clone();
        scene.water.push(spec.clone());
        self.replace(scene, seeding)?;
        let id = self.take_id();
        self.bodies.push(Body { id, spec, particles: ranges.remove(0) });
        self.next_particle += added as u32;
        Ok((id, added))
    }

    /// Removes the particles body `id` seeded that are still in the world; returns how many.
    pub fn remove_body(&mut self, id: u64) -> Result<usize, WorldError> {
        let k = self.bodies.iter().position(|b| b.id == id).ok_or(WorldError::UnknownBody(id))?;
        let ids = self.bodies[k].particles.clone();
        let mut seeding = self.solver.snapshot()?;
        let before = seeding.particles.len();
        let p = &mut seeding.particles;
        let kept: Vec<u32> = (0..p.len() as u32).filter(|&k| !ids.contains(&p.id[k as usize])).collect();
        p.permute(&kept, kept.len(), &mut ParticleScratch::default());
        let removed = before - seeding.particles.len();
        let mut scene = self.scene.clone();
        scene.water.remove(k);
        self.replace(scene, seeding)?;
        self.bodies.remove(k);
        Ok(removed)
    }

    /// Adds an object; returns its id. Errors name the field as `object.…`.
    pub fn add_object(&mut self, spec: ObjectSpec) -> Result<u64, WorldError> {
        let mut probe = self.scene.clone();
        probe.object = vec![spec.clone()];
        let fix = |e| rename(e, "object[0]", "object");
        probe.validate().map_err(fix)?;
        let seed = probe.seed_objects().map_err(fix)?.remove(0);
        let mut seeding = self.solver.snapshot()?;
        seeding.objects.push(seed);
        let mut scene = self.scene.clone();
        scene.object.push(spec);
        self.replace(scene, seeding)?;
        let id = self.take_id();
        self.objects.push(id);
        Ok(id)
    }

    /// Removes object `id`.
    pub fn remove_object(&mut self, id: u64) -> Result<(), WorldError> {
        let k = self.object_index(id)?;
        let mut seeding = self.solver.snapshot()?;
        seeding.objects.remove(k);
        let mut scene = self.scene.clone();
        scene.object.remove(k);
        self.replace(scene, seeding)?;
        self.objects.remove(k);
        Ok(())
    }

    /// Where object `id` is now.
    pub fn object_motion(&self, id: u64) -> Result<ObjectMotion, WorldError> {
        Ok(self.solver.object_motion(self.object_index(id)?)?)
    }

    /// Every object's outline at its current pose, world coordinates, with at most `segments`
    /// vertices each: what a renderer draws over the water.
    pub fn object_outlines(&self, segments: usize) -> Vec<(u64, Vec<DVec2>)> {
        self.objects()
            .enumerate()
            .filter_map(|(k, (id, spec))| {
                let shape = spec.shape().ok()?;
                let m = self.solver.object_motion(k).ok()?;
                let (centroid, rot) = (shape.centroid(), DVec2::from_angle(m.angle));
                Some((id, shape.outline(segments).into_iter().map(|v| m.position + rot.rotate(v - centroid)).collect()))
            })
            .collect()
    }

    /// Sets object `id`'s pose and velocity (between steps).
    pub fn move_object(&mut self, id: u64, motion: ObjectMotion) -> Result<(), WorldError> {
        let k = self.object_index(id)?;
        Ok(self.solver.set_object_motion(k, motion)?)
    }

    fn object_index(&self, id: u64) -> Result<usize, WorldError> {
        self.objects.iter().position(|&o| o == id).ok_or(WorldError::UnknownObject(id))
    }

    fn take_id(&mut self) -> u64 {
        self.next_id += 1;
        self.next_id - 1
    }

    /// Builds the solver for `scene` from `seeding`, then (only on success) swaps it in.
    fn replace(&mut self, scene: Scene, seeding: Seeding) -> Result<(), WorldError> {
        let solver = self.device.solver(&scene, seeding, self.fallback)?;
        let old = std::mem::replace(&mut self.solver, solver);
        self.earlier.absorb(old.stats());
        self.scene = scene;
        Ok(())
    }
}

/// The error with the key prefix `from` (the probe scene's) replaced by `to` (the request's).
fn rename(e: SceneError, from: &str, to: &str) -> SceneError {
    match e {
        SceneError::Invalid { key, reason } => match key.strip_prefix(from) {
            Some(rest) => SceneError::Invalid { key: format!("{to}{rest}"), reason },
            None => SceneError::Invalid { key, reason },
        },
        e => e,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::CircleKeys;

    fn pond() -> Scene {
        Scene::from_toml(
            r#"
[domain]
min = [0.0, 0.0]
max = [2.0, 1.0]
[solver]
spacing = 0.05
[[water]]
rect = { min = [0.0, 0.0], max = [1.0, 1.0] }
depth = 0.2
"#,
        )
        .unwrap()
    }

    fn body(min: [f64; 2], max: [f64; 2], depth: f64) -> WaterBody {
        WaterBody::rect(min, max, depth)
    }

    #[test]
    fn edits_keep_time_and_particles_and_undo_exactly() {
        let mut w = World::new(pond(), Device::Cpu, false).unwrap();
        w.solver_mut().run_steps(20).unwrap();
        let (t, before) = (w.solver().time(), w.solver().particles());
        let (id, added) = w.spawn_body(body([1.5, 0.0], [2.0, 0.5], 0.3)).unwrap();
        assert!(added > 0);
        assert_eq!(w.solver().time(), t, "an edit keeps the simulated time");
        assert_eq!(w.solver().particles().len(), before.len() + added);
        assert_eq!(w.remove_body(id).unwrap(), added);
        assert_eq!(w.solver().particles(), before, "removing the body leaves exactly the state before it");
        assert_eq!(w.stats().steps, 20, "counters carry over edits");
    }

    #[test]
    fn resumed_solver_takes_the_same_steps() {
        let mut a = World::new(pond(), Device::Cpu, false).unwrap();
        let mut b = World::new(pond(), Device::Cpu, false).unwrap();
        a.solver_mut().run_steps(10).unwrap();
        b.solver_mut().run_steps(10).unwrap();
        // An object added and removed again in `b` rebuilds its solver twice.
        let spec = ObjectSpec {
            rect: None,
            rotated: None,
            circle: Some(CircleKeys { center: [1.5, 0.5], radius: 0.1 }),
            polygon: None,
            velocity: [0.0, 0.0],
            angular_velocity: 0.0,
            depth: None,
        };
        let id = b.add_object(spec).unwrap();
        assert!(b.solver().effects().objects);
        b.remove_object(id).unwrap();
        a.solver_mut().run_steps(10).unwrap();
        b.solver_mut().run_steps(10).unwrap();
        assert_eq!(a.solver().particles(), b.solver().particles(), "a rebuilt solver continues bit-identically");
    }

    #[test]
    fn bad_edits_name_the_field_and_change_nothing() {
        let mut w = World::new(pond(), Device::Cpu, false).unwrap();
        let before = w.solver().particles();
        match w.spawn_body(body([0.0, 0.0], [1.0, 1.0], -1.0)) {
            Err(WorldError::Scene(SceneError::Invalid { key, .. })) => assert_eq!(key, "body.depth"),
            other => panic!("expected an invalid depth, got {other:?}"),
        }
        assert!(matches!(w.spawn_body(body([3.0, 0.0], [4.0, 1.0], 0.1)), Err(WorldError::Scene(_))));
        assert_eq!(w.remove_body(99), Err(WorldError::UnknownBody(99)));
        assert_eq!(w.remove_object(99), Err(WorldError::UnknownObject(99)));
        let mut tight = pond();
        tight.solver.max_particles = 500;
        let mut t = World::new(tight, Device::Cpu, false).unwrap();
        assert!(matches!(
            t.spawn_body(body([1.0, 0.0], [2.0, 1.0], 0.2)),
            Err(WorldError::Scene(SceneError::TooManyParticles { limit: 500, .. }))
        ));
        assert_eq!(w.solver().particles(), before);
        assert_eq!(w.bodies().len(), 1);
    }
}
