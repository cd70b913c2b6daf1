//! A scene edited while it runs: water bodies and objects added and removed by id, without
//! losing what was simulated.
//!
//! An edit takes the solver's [`snapshot`](Solver::snapshot), changes the particles or objects
//! in it, and builds a new solver for the edited scene from it on the same device. The new
//! solver is built before the old one is dropped, so an edit that fails leaves the world as it
//! was. Step statistics carry over.

use std::ops::Range;
use std::sync::atomic::AtomicBool;

use glam::DVec2;

use crate::scene::{ObjectSpec, Scene, SceneError, Seeding, Shape, TerrainKeys, WaterBody};
use crate::snapshot::{RunState, SavedBody, SavedObject, SavedSteps, Snapshot};
use crate::solver::{BackendError, Device, ObjectMotion, Solver, SolverError, StepError, StepStats};
use crate::sph::{CellSort, ParticleScratch, Particles};
use crate::terrain::{Heightmap, Terrain};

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
    /// A snapshot's state does not fit its scene.
    #[error(transparent)]
    Snapshot(#[from] crate::snapshot::SnapshotError),
    /// No water body with this id.
    #[error("no water body {0}")]
    UnknownBody(u64),
    /// No object with this id.
    #[error("no object {0}")]
    UnknownObject(u64),
    /// The particles would need more ids than a scene has, even renumbered.
    #[error("{live} particles in the world and {added} more need more than the {limit} particle ids a scene has")]
    OutOfIds {
        /// Particles in the world.
        live: u64,
        /// Particles the edit would add.
        added: u64,
        /// Ids a scene has.
        limit: u64,
    },
}

/// Where a world comes from: a scene to seed, or a snapshot to restore.
#[derive(Debug, Clone)]
pub enum Start {
    /// Seeded from a scene.
    Scene(Box<Scene>),
    /// Restored from a snapshot.
    Snapshot(Box<Snapshot>),
}

impl Start {
    /// The scene it starts.
    pub fn scene(&self) -> &Scene {
        match self {
            Start::Scene(s) => s,
            Start::Snapshot(s) => &s.scene,
        }
    }

    /// The scene, to change its settings before the world is built (a limit applied).
    pub fn scene_mut(&mut self) -> &mut Scene {
        match self {
            Start::Scene(s) => s,
            Start::Snapshot(s) => &mut s.scene,
        }
    }

    /// The world: seeded ([`World::seeded`], `cancel` as there) or restored
    /// ([`World::restore`]).
    pub fn build(self, device: Device, fallback: bool, cancel: &AtomicBool) -> Result<World, WorldError> {
        match self {
            Start::Scene(scene) => World::seeded(*scene, device, fallback, cancel),
            Start::Snapshot(s) => World::restore(*s, device, fallback),
        }
    }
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
    /// Each object's virtual particles, in the same order.
    virtuals: Vec<usize>,
    next_id: u64,
    /// The id the next seeded particle gets. Ids are not reused while there are fresh ones:
    /// when `id_limit` would be passed, the live particles are renumbered (see
    /// [`renumber`]), so a long-running scene that spawns and removes water never wraps.
    next_particle: u32,
    /// Particle ids run from 0 to this (exclusive): u32 ids, as the GPU stores them.
    id_limit: u32,
    /// Counters of the solvers that edits replaced.
    earlier: StepStats,
    /// The step count when an object was last moved or pushed between steps, while no step
    /// has followed: the solver then holds forces of the state before the change, which a
    /// solver built from a snapshot would compute afresh (see [`World::save`]).
    changed_at: Option<u64>,
    /// Whether per-pass times are asked for ([`Solver::time_passes`]): kept for the solvers
    /// that edits build.
    pass_times: bool,
}

impl std::fmt::Debug for World {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("World").field("bodies", &self.bodies).field("objects", &self.objects).finish_non_exhaustive()
    }
}

impl World {
    /// Seeds `scene` on `device`; with `fallback`, a GPU that cannot run it hands it to the CPU.
    pub fn new(scene: Scene, device: Device, fallback: bool) -> Result<World, WorldError> {
        World::seeded(scene, device, fallback, &AtomicBool::new(false))
    }

    /// [`World::new`], giving up with [`SceneError::Cancelled`] once `cancel` is set: what the
    /// daemon seeds a scene with, so a client that cancels its create stops the seeding.
    pub fn seeded(scene: Scene, device: Device, fallback: bool, cancel: &AtomicBool) -> Result<World, WorldError> {
        scene.validate()?;
        let (particles, ranges) = scene.seed_water(0, 0, cancel)?;
        let next_particle = particles.len() as u32;
        let objects = scene.seed_objects(particles.len())?;
        let virtuals = objects.iter().map(|o| o.points.len()).collect();
        let seeding = Seeding { particles, objects, time: 0.0, outflow_volume: 0.0 };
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
            virtuals,
            next_id,
            next_particle,
            id_limit: u32::MAX,
            earlier: StepStats::default(),
            changed_at: None,
            pass_times: false,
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

    /// The objects' virtual particles: they cost what water particles cost, and count with
    /// them against the particle limits.
    pub fn virtual_particles(&self) -> usize {
        self.virtuals.iter().sum()
    }

    /// Ids and specs of the objects, in solver order.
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
        let fresh = World::seed_body(&self.scene, &spec, &AtomicBool::new(false))?;
        self.join_body(spec, fresh)
    }

    /// The particles the water body `spec` seeds in a world of `scene` (any state of it: only
    /// its domain and solver settings matter), ids from 0, checked against
    /// `solver.max_particles` on its own; [`World::join_body`] adds them. Apart, so that the
    /// seeding, which takes time in proportion to the body, can run off the thread that steps
    /// the world. Errors name the field as `body.…`; `cancel` as in [`World::seeded`].
    pub fn seed_body(scene: &Scene, spec: &WaterBody, cancel: &AtomicBool) -> Result<Particles, WorldError> {
        let mut probe = scene.clone();
        probe.water = vec![spec.clone()];
        probe.object.clear();
        probe.validate().map_err(|e| rename(e, "water[0]", "body"))?;
        let (fresh, _) = probe.seed_water(0, 0, cancel).map_err(|e| rename(e, "water[0]", "body"))?;
        Ok(fresh)
    }

    /// Adds the particles [`World::seed_body`] seeded for `spec` as a new body; returns its id
    /// and its particles. Refused if they and the particles there pass `solver.max_particles`.
    pub fn join_body(&mut self, spec: WaterBody, mut fresh: Particles) -> Result<(u64, usize), WorldError> {
        let mut seeding = self.solver.snapshot()?;
        let limit = self.scene.solver.max_particles;
        let count = (seeding.present() + fresh.len()) as u64;
        if count > limit {
            return Err(SceneError::TooManyParticles { count, limit }.into());
        }
        let added = fresh.len() as u64;
        let (mut first, mut renumbered) = (self.next_particle as u64, None);
        if first + added > self.id_limit as u64 {
            let (ranges, live) = renumber(&mut seeding.particles, &self.bodies);
            if live + added > self.id_limit as u64 {
                return Err(WorldError::OutOfIds { live, added, limit: self.id_limit as u64 });
            }
            (first, renumbered) = (live, Some(ranges));
        }
        // Fits: `first + added` is at most `id_limit`.
        let first = first as u32;
        fresh.id.iter_mut().for_each(|id| *id += first);
        let range = first..first + added as u32;
        seeding.particles.append(fresh);
        let mut scene = self.scene.clone();
        scene.water.push(spec.clone());
        self.replace(scene, seeding)?;
        if let Some(ranges) = renumbered {
            self.bodies.iter_mut().zip(ranges).for_each(|(b, r)| b.particles = r);
            tracing::info!(live = first, "particle ids renumbered");
        }
        let id = self.take_id();
        self.bodies.push(Body { id, spec, particles: range });
        self.next_particle = first + added as u32;
        Ok((id, added as usize))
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
        let mut seeding = self.solver.snapshot()?;
        // Water and the virtual particles of the objects already there count with the new ones.
        let seed = probe.seed_objects(seeding.present()).map_err(fix)?.remove(0);
        let points = seed.points.len();
        seeding.objects.push(seed);
        let mut scene = self.scene.clone();
        scene.object.push(spec);
        self.replace(scene, seeding)?;
        let id = self.take_id();
        self.objects.push(id);
        self.virtuals.push(points);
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
        self.virtuals.remove(k);
        Ok(())
    }

    /// Replaces the bed (between steps): the particles keep their places and volumes, so no
    /// water is lost; a column on raised ground stands on the new bed and flows off it. The
    /// terrain's errors name the field as `terrain.…`.
    pub fn set_terrain(&mut self, terrain: TerrainKeys) -> Result<(), WorldError> {
        let mut scene = self.scene.clone();
        scene.terrain = terrain;
        scene.validate()?;
        let seeding = self.solver.snapshot()?;
        self.replace(scene, seeding)
    }

    /// Raises, lowers or sets the bed inside `shape` (its heightmap's cells whose centres lie
    /// inside), between steps, as [`World::set_terrain`] does. A scene without a heightmap gets
    /// one over the domain first, of cells of `cell` m (a centre on each corner), flat at 0;
    /// refused (naming `cell`) if that map would have more than `max_cells` cells, and (naming
    /// `shape`) if the shape holds no cell centre, so an edit never silently does nothing.
    /// Returns the map's cells.
    pub fn edit_terrain(
        &mut self,
        shape: &Shape,
        edit: TerrainEdit,
        amount: f64,
        cell: f64,
        max_cells: usize,
    ) -> Result<usize, WorldError> {
        let mut keys = self.scene.terrain.clone();
        let map = match keys.map.take() {
            Some(m) => m,
            None => flat_map(&self.scene, cell, max_cells)?,
        };
        // The layers' part of the bed, at world points: `set` sets the whole bed.
        let layers = Terrain::new(None, keys.layers.clone())?.bed(DVec2::ZERO);
        let mut data = map.data.to_vec();
        let step = |axis: usize, n: usize| if n > 1 { (map.max[axis] - map.min[axis]) / (n - 1) as f64 } else { 0.0 };
        let (dx, dy) = (step(0, map.nx), step(1, map.ny));
        let (lo, hi) = shape.bbox();
        let range = |lo: f64, hi: f64, min: f64, d: f64, n: usize| match d > 0.0 {
            true => {
                (((lo - min) / d).floor().max(0.0) as usize, (((hi - min) / d).ceil().max(0.0) as usize).min(n - 1))
            }
            false => (0, 0),
        };
        let ((i0, i1), (j0, j1)) = (range(lo.x, hi.x, map.min.x, dx, map.nx), range(lo.y, hi.y, map.min.y, dy, map.ny));
        let mut edited = 0usize;
        for j in j0..=j1 {
            let y = map.min.y + j as f64 * dy;
            let row = shape.row(y);
            for i in i0..=i1 {
                let p = DVec2::new(map.min.x + i as f64 * dx, y);
                if !row.contains(p.x) {
                    continue;
                }
                edited += 1;
                let v = &mut data[j * map.nx + i];
                *v = match edit {
                    TerrainEdit::Raise => (*v as f64 + amount) as f32,
                    TerrainEdit::Lower => (*v as f64 - amount) as f32,
                    TerrainEdit::Set => (amount - layers.elevation(p.as_vec2()) as f64) as f32,
                };
            }
        }
        if edited == 0 {
            return Err(SceneError::Invalid {
                key: "shape".into(),
                reason: format!(
                    "holds no cell centre of the {} × {} heightmap (cells of {dx:.3} × {dy:.3} m): make it larger, \
                     or set a finer map first",
                    map.nx, map.ny
                ),
            }
            .into());
        }
        let cells = map.nx * map.ny;
        keys.map = Some(Heightmap::new("terrain.heightmap", map.nx, map.ny, map.min, map.max, data)?);
        // The map is data now, not the file the scene may have named.
        (keys.heightmap, keys.min, keys.max, keys.scale, keys.offset) = (None, None, None, None, None);
        self.set_terrain(keys)?;
        Ok(cells)
    }

    /// The world's whole state as a [`Snapshot`] (its run state left at the default, for the
    /// caller to fill). A heightmap goes in as data: the file a scene named may not be there
    /// where the snapshot is restored.
    ///
    /// After a step, a solver built from the snapshot computes the forces, heights and the
    /// next step's size this one holds. An object moved (or pushed) since the last step is
    /// different: this solver still holds the forces of the state before the move, and water
    /// a dynamic body pushed out is out of cell order. Saving then rebuilds this world's solver
    /// from its own snapshot first, as every edit does, so that the saved world and the
    /// restored one take the same next step.
    pub fn save(&mut self) -> Result<Snapshot, WorldError> {
        let mut seeding = self.solver.snapshot()?;
        if self.changed_at.is_some_and(|at| at == self.stats().steps) {
            // On this world's device, never falling back: a GPU without room for a second
            // solver fails the save, and the scene runs on where it ran.
            let mut solver = self.device.solver(&self.scene, seeding.clone(), false)?;
            solver.time_passes(self.pass_times);
            let old = std::mem::replace(&mut self.solver, solver);
            self.earlier.absorb(old.stats());
        }
        self.changed_at = None;
        // Computed again by a restored solver: not kept.
        (seeding.particles.acc, seeding.particles.h) = (Vec::new(), Vec::new());
        let mut scene = self.scene.clone();
        let keys = &mut scene.terrain;
        if keys.map.is_some() {
            (keys.heightmap, keys.min, keys.max, keys.scale, keys.offset) = (None, None, None, None, None);
        }
        let objects = seeding.objects.iter().zip(&self.objects);
        let stats = self.stats();
        Ok(Snapshot {
            scene,
            particles: seeding.particles,
            objects: objects
                .map(|(o, &id)| SavedObject {
                    id,
                    motion: ObjectMotion {
                        position: o.position,
                        angle: o.angle,
                        velocity: o.velocity,
                        angular_velocity: o.angular_velocity,
                    },
                })
                .collect(),
            bodies: self
                .bodies
                .iter()
                .map(|b| SavedBody { id: b.id, first: b.particles.start, end: b.particles.end })
                .collect(),
            time: seeding.time,
            outflow_volume: seeding.outflow_volume,
            next_id: self.next_id,
            next_particle: self.next_particle,
            steps: SavedSteps { steps: stats.steps, dt_min: stats.dt_min, dt_max: stats.dt_max },
            run: RunState::default(),
        })
    }

    /// The world a [`Snapshot`] saved, on `device` (`fallback` as in [`World::new`]): the
    /// objects are seeded again from their specs and set at their saved motions, so its next
    /// step is the one the saved world would have taken. Refused (the world not built) if the
    /// state does not fit the scene ([`Snapshot::check`]) or the particles pass the scene's
    /// `solver.max_particles`.
    pub fn restore(snapshot: Snapshot, device: Device, fallback: bool) -> Result<World, WorldError> {
        snapshot.scene.validate()?;
        snapshot.check()?;
        let Snapshot {
            scene,
            mut particles,
            objects: saved,
            bodies,
            time,
            outflow_volume,
            next_id,
            next_particle,
            steps,
            ..
        } = snapshot;
        // Heights and accelerations are not kept: the solver computes them.
        let n = particles.len();
        particles.acc.resize(n, glam::Vec2::ZERO);
        particles.h.resize(n, 0.0);
        let mut objects = scene.seed_objects(particles.len())?;
        for (seed, o) in objects.iter_mut().zip(&saved) {
            let m = o.motion;
            (seed.position, seed.angle, seed.velocity, seed.angular_velocity) =
                (m.position, m.angle, m.velocity, m.angular_velocity);
        }
        let virtuals = objects.iter().map(|o| o.points.len()).collect();
        let seeding = Seeding { particles, objects, time, outflow_volume };
        let (count, limit) = (seeding.present() as u64, scene.solver.max_particles);
        if count > limit {
            return Err(SceneError::TooManyParticles { count, limit }.into());
        }
        let solver = device.solver(&scene, seeding, fallback)?;
        let bodies = scene
            .water
            .iter()
            .zip(&bodies)
            .map(|(spec, b)| Body { id: b.id, spec: spec.clone(), particles: b.first..b.end })
            .collect();
        Ok(World {
            objects: saved.iter().map(|o| o.id).collect(),
            scene,
            device,
            fallback,
            solver,
            bodies,
            virtuals,
            next_id,
            next_particle,
            id_limit: u32::MAX,
            earlier: StepStats::resumed(steps.steps, steps.dt_min, steps.dt_max),
            changed_at: None,
            pass_times: false,
        })
    }

    /// Where object `id` is now.
    pub fn object_motion(&self, id: u64) -> Result<ObjectMotion, WorldError> {
        Ok(self.solver.object_motion(self.object_index(id)?)?)
    }

    /// Every object's state under its id, with the free surface under its centroid and its
    /// gradient (central differences a particle spacing either side): an object stream's frame.
    pub fn objects_at(&mut self) -> Result<Vec<crate::solver::objects::ObjectAt>, StepError> {
        let delta = self.scene.solver.spacing;
        let mut states = crate::solver::objects::states_at(self.solver.as_mut(), delta)?;
        for (s, &id) in states.iter_mut().zip(&self.objects) {
            s.state.id = id;
        }
        Ok(states)
    }

    /// Every object's id, motion and outline at its current pose, world coordinates, with at
    /// most `segments` vertices each: what a renderer draws over the water.
    pub fn object_outlines(&self, segments: usize) -> Vec<(u64, ObjectMotion, Vec<DVec2>)> {
        self.objects()
            .enumerate()
            .filter_map(|(k, (id, spec))| {
                let shape = spec.shape().ok()?;
                let m = self.solver.object_motion(k).ok()?;
                let (centroid, rot) = (shape.centroid(), DVec2::from_angle(m.angle));
                let outline =
                    shape.outline(segments).into_iter().map(|v| m.position + rot.rotate(v - centroid)).collect();
                Some((id, m, outline))
            })
            .collect()
    }

    /// Sets object `id`'s pose and velocity (between steps).
    pub fn move_object(&mut self, id: u64, motion: ObjectMotion) -> Result<(), WorldError> {
        let k = self.object_index(id)?;
        self.changed_at = Some(self.stats().steps);
        Ok(self.solver.set_object_motion(k, motion)?)
    }

    /// Applies `impulse` (N·s) to dynamic object `id` at the world point `at` (default its
    /// centroid); returns its motion after.
    pub fn apply_impulse(&mut self, id: u64, impulse: DVec2, at: Option<DVec2>) -> Result<ObjectMotion, WorldError> {
        let k = self.object_index(id)?;
        let at = match at {
            Some(at) => at,
            None => self.solver.object_motion(k)?.position,
        };
        self.changed_at = Some(self.stats().steps);
        self.solver.apply_impulse(k, impulse, at)?;
        Ok(self.solver.object_motion(k)?)
    }

    /// Asks the solver, and every solver an edit builds, for per-pass times (`on`) or stops
    /// asking ([`Solver::time_passes`]).
    pub fn time_passes(&mut self, on: bool) {
        self.pass_times = on;
        self.solver.time_passes(on);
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
        let mut solver = self.device.solver(&scene, seeding, self.fallback)?;
        solver.time_passes(self.pass_times);
        let old = std::mem::replace(&mut self.solver, solver);
        self.earlier.absorb(old.stats());
        self.scene = scene;
        Ok(())
    }
}

/// What [`World::edit_terrain`] does to the bed inside its shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TerrainEdit {
    /// `b += amount`.
    Raise,
    /// `b −= amount`.
    Lower,
    /// `b = amount`, the layers included.
    Set,
}

/// The columns and rows of the heightmap [`World::edit_terrain`] gives a scene without one:
/// cells of about `cell` m over the domain, a centre on each corner.
pub fn flat_map_size(scene: &Scene, cell: f64) -> (f64, f64) {
    let n = |axis: usize| ((scene.domain.max[axis] - scene.domain.min[axis]) / cell).round() + 1.0;
    (n(0), n(1))
}

/// A heightmap flat at 0 of [`flat_map_size`], or an error naming `cell` where it would pass
/// `max_cells`.
fn flat_map(scene: &Scene, cell: f64, max_cells: usize) -> Result<Heightmap, WorldError> {
    let (min, max) = (DVec2::from(scene.domain.min), DVec2::from(scene.domain.max));
    let bad = |reason: String| SceneError::Invalid { key: "cell".into(), reason };
    if !(cell.is_finite() && cell > 0.0) {
        return Err(bad(format!("must be a positive length, got {cell}")).into());
    }
    let (nx, ny) = flat_map_size(scene, cell);
    if nx * ny > max_cells as f64 {
        return Err(bad(format!(
            "{cell} m makes a heightmap of {nx} × {ny} cells over the domain, more than {max_cells}"
        ))
        .into());
    }
    let (nx, ny) = (nx as usize, ny as usize);
    Ok(Heightmap::new("terrain.heightmap", nx, ny, min, max, vec![0.0; nx * ny])?)
}

/// Gives the particles `p` new ids from 0: body by body in spawn order, each body's in the
/// order they are stored, so each body's are again one range (returned, one per body), and
/// the particles of no body after them. Returns the ranges and how many ids were used.
///
/// That order is the neighbour grid's stable counting sort with bodies for cells (and "no
/// body" for the dead cell): the new id of a particle is its slot in the sorted order.
fn renumber(p: &mut Particles, bodies: &[Body]) -> (Vec<Range<u32>>, u64) {
    // Bodies' ranges are disjoint and ascending in spawn order, so a binary search finds a
    // particle's body; `bodies.len()` stands for none.
    let body_of = |id: u32| {
        let k = bodies.partition_point(|b| b.particles.end <= id);
        if bodies.get(k).is_some_and(|b| b.particles.contains(&id)) {
            k
        } else {
            bodies.len()
        }
    };
    let mut sort = CellSort::default();
    sort.cell_of = p.id.iter().map(|&id| body_of(id) as u32).collect();
    sort.count(bodies.len());
    sort.scan();
    sort.scatter();
    for (slot, &old) in sort.perm.iter().enumerate() {
        p.id[old as usize] = slot as u32;
    }
    let ranges = sort.start.windows(2).take(bodies.len()).map(|w| w[0]..w[1]).collect();
    (ranges, p.len() as u64)
}

/// The error with the key prefix `from` (the probe scene's) replaced by `to` (the request's).
fn rename(mut e: SceneError, from: &str, to: &str) -> SceneError {
    if let SceneError::Invalid { key, .. } | SceneError::TooManyVirtualParticles { key, .. } = &mut e {
        if let Some(rest) = key.strip_prefix(from) {
            *key = format!("{to}{rest}");
        }
    }
    e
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

    /// The pond with each smoothing length: an adaptive one is state a snapshot must carry.
    fn ponds() -> impl Iterator<Item = Scene> {
        crate::sph::Smoothing::ALL.into_iter().map(|smoothing| {
            let mut scene = pond();
            scene.solver.smoothing = smoothing;
            scene
        })
    }

    #[test]
    fn edits_keep_time_and_particles_and_undo_exactly() {
        for pond in ponds() {
            let mut w = World::new(pond, Device::Cpu, false).unwrap();
            w.solver_mut().run_steps(20).unwrap();
            let (t, before) = (w.solver().time(), w.solver().particles().unwrap());
            let (id, added) = w.spawn_body(body([1.5, 0.0], [2.0, 0.5], 0.3)).unwrap();
            assert!(added > 0);
            assert_eq!(w.solver().time(), t, "an edit keeps the simulated time");
            assert_eq!(w.solver().particles().unwrap().len(), before.len() + added);
            assert_eq!(w.remove_body(id).unwrap(), added);
            let smoothing = w.scene().solver.smoothing;
            assert_eq!(w.solver().particles().unwrap(), before, "{smoothing}: removing the body restores the state");
            assert_eq!(w.stats().steps, 20, "counters carry over edits");
        }
    }

    #[test]
    fn resumed_solver_takes_the_same_steps() {
        for pond in ponds() {
            resumed_pond_takes_the_same_steps(pond);
        }
    }

    fn resumed_pond_takes_the_same_steps(pond: Scene) {
        let mut a = World::new(pond.clone(), Device::Cpu, false).unwrap();
        let mut b = World::new(pond.clone(), Device::Cpu, false).unwrap();
        a.solver_mut().run_steps(10).unwrap();
        b.solver_mut().run_steps(10).unwrap();
        // An object added and removed again in `b` rebuilds its solver twice.
        let spec = ObjectSpec {
            rect: None,
            rotated: None,
            circle: Some(CircleKeys { center: [1.5, 0.5], radius: 0.1 }),
            ..Default::default()
        };
        let id = b.add_object(spec).unwrap();
        assert!(b.solver().effects().objects);
        b.remove_object(id).unwrap();
        a.solver_mut().run_steps(10).unwrap();
        b.solver_mut().run_steps(10).unwrap();
        assert_eq!(
            a.solver().particles().unwrap(),
            b.solver().particles().unwrap(),
            "{}: a rebuilt solver continues bit-identically",
            pond.solver.smoothing
        );
    }

    #[test]
    fn particle_ids_are_renumbered_before_they_run_out() {
        let mut w = World::new(pond(), Device::Cpu, false).unwrap();
        let first = w.solver().particles().unwrap().len() as u32;
        // Ids for the pond and three and a half small bodies; the pond and two stay.
        let small = body([1.5, 0.0], [2.0, 0.5], 0.3);
        let (_, per_body) = w.spawn_body(small.clone()).unwrap();
        w.id_limit = first + (7 * per_body as u32) / 2;
        for round in 0..12 {
            let (id, _) = w.spawn_body(small.clone()).unwrap();
            w.solver_mut().run_steps(2).unwrap();
            // Keep the first, remove the rest: ids would run out from round 2 without renumbering.
            if round > 0 {
                let before = w.solver().particles().unwrap().len();
                assert_eq!(w.remove_body(id).unwrap(), per_body, "round {round}: the body's own particles go");
                assert_eq!(w.solver().particles().unwrap().len(), before - per_body);
            }
            let mut ids = w.solver().snapshot().unwrap().particles.id;
            assert!(ids.iter().all(|&id| id < w.id_limit), "round {round}: ids stay below the limit");
            let n = ids.len();
            ids.sort_unstable();
            ids.dedup();
            assert_eq!(ids.len(), n, "round {round}: ids stay unique");
        }
        // What is left: the pond and two small bodies; removing them all leaves
        // nothing, so each body's range still names exactly its particles.
        let all: Vec<u64> = w.bodies().iter().map(|b| b.id).collect();
        assert_eq!(all.len(), 3);
        for id in all {
            w.remove_body(id).unwrap();
        }
        assert_eq!(w.solver().particles().unwrap().len(), 0);
        // More water than the ids allow is refused, and changes nothing.
        w.id_limit = 10;
        assert!(matches!(w.spawn_body(small), Err(WorldError::OutOfIds { live: 0, limit: 10, .. })));
    }

    #[test]
    fn bad_edits_name_the_field_and_change_nothing() {
        let mut w = World::new(pond(), Device::Cpu, false).unwrap();
        let before = w.solver().particles().unwrap();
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
        assert_eq!(w.solver().particles().unwrap(), before);
        assert_eq!(w.bodies().len(), 1);
    }

    /// Objects' virtual particles count with the water against `solver.max_particles`, for
    /// edits in either order.
    #[test]
    fn water_and_objects_share_the_particle_limit() {
        let object = ObjectSpec {
            rect: Some(crate::scene::RectKeys { min: [1.2, 0.2], max: [1.4, 0.4] }),
            ..Default::default()
        };
        let small = body([1.5, 0.0], [1.6, 1.0], 0.2);
        // What each seeds, unlimited.
        let mut w = World::new(pond(), Device::Cpu, false).unwrap();
        let water = w.solver().particles().unwrap().len();
        w.add_object(object.clone()).unwrap();
        let virtuals = w.solver().snapshot().unwrap().objects[0].points.len();
        let added = w.spawn_body(small.clone()).unwrap().1;
        assert!(virtuals > 0 && added > 0);
        // Room for either edit, not for both.
        let mut scene = pond();
        scene.solver.max_particles = (water + virtuals + added - 1) as u64;
        let mut w = World::new(scene.clone(), Device::Cpu, false).unwrap();
        w.add_object(object.clone()).unwrap();
        assert!(
            matches!(w.spawn_body(small.clone()), Err(WorldError::Scene(SceneError::TooManyParticles { .. }))),
            "the spawn counts the object's virtual particles"
        );
        let mut w = World::new(scene, Device::Cpu, false).unwrap();
        w.spawn_body(small).unwrap();
        match w.add_object(object) {
            Err(WorldError::Scene(SceneError::TooManyVirtualParticles { key, present, .. })) => {
                assert_eq!((key.as_str(), present as usize), ("object", water + added), "the object counts the water")
            }
            other => panic!("{other:?}"),
        }
    }
}
