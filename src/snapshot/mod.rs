//! Scene snapshots: the whole state of a [`World`](crate::world::World) as bytes in a
//! versioned format (docs/snapshots.md), from which a world is restored whose next step is
//! the one the saved world would have taken — bit for bit on the CPU backend.
//!
//! [`Snapshot`] is the state, [`format`] its bytes (and every check a hostile or damaged file
//! meets before anything is built from it), [`file`] the atomic write autosave and
//! `swp simulate --save-every` use. `World::save` and `World::restore` turn a world into a
//! snapshot and back.

pub mod file;
pub mod format;

use serde::{Deserialize, Serialize};

pub use format::{Limits, SnapshotError, FORMAT_VERSION, MAGIC, MAX_DESCRIPTION_BYTES};

use crate::scene::Scene;
use crate::solver::ObjectMotion;
use crate::sph::Particles;

/// A world's whole state, and how its owner was running it.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    /// The scene as it stands: water bodies and objects as spawned, solver settings, terrain
    /// (a heightmap as data, never as the file a scene named), output settings.
    pub scene: Scene,
    /// The water particles: positions (relative to the domain minimum), velocities, volumes,
    /// ids and, with an adaptive smoothing length, each particle's own. Heights and
    /// accelerations are not kept (empty): a restored solver computes them from these, as the
    /// saved one did after its last step.
    pub particles: Particles,
    /// Each object's id and motion, in `scene.object` order.
    pub objects: Vec<SavedObject>,
    /// Each water body's id and the particle ids it seeded, in `scene.water` order.
    pub bodies: Vec<SavedBody>,
    /// Simulated time, s.
    pub time: f64,
    /// Volume lost through open boundaries so far, m³.
    pub outflow_volume: f64,
    /// The id the next body or object gets.
    pub next_id: u64,
    /// The id the next seeded particle gets.
    pub next_particle: u32,
    /// Step counters so far.
    pub steps: SavedSteps,
    /// How the scene was running.
    pub run: RunState,
}

/// An object's id and motion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SavedObject {
    /// Its id in the world.
    pub id: u64,
    /// Pose and velocity.
    pub motion: ObjectMotion,
}

/// A water body's id and the range of particle ids it seeded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SavedBody {
    /// Its id in the world.
    pub id: u64,
    /// First particle id it seeded.
    pub first: u32,
    /// One past its last particle id.
    pub end: u32,
}

/// The step counters a restored world continues from.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct SavedSteps {
    /// Steps taken.
    pub steps: u64,
    /// Smallest step, s (0 before the first).
    pub dt_min: f64,
    /// Largest step, s.
    pub dt_max: f64,
}

/// How a scene advances, as saved.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RunMode {
    /// Time stands still.
    #[default]
    Paused,
    /// Advances with the wall clock times the real-time factor.
    RealTime,
    /// Advances only on `Step`.
    LockStep,
}

/// What the daemon (or the CLI) that ran the scene knew about it besides the world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunState {
    /// The scene's name.
    pub name: String,
    /// Run mode.
    pub mode: RunMode,
    /// Real-time factor.
    pub real_time_factor: f64,
    /// Where `Step { seconds }` requests had taken the scene, exactly (the grid lock-step
    /// frames are due on; see the worker's `requested`).
    pub requested_time: f64,
}

impl Default for RunState {
    fn default() -> RunState {
        RunState { name: String::new(), mode: RunMode::Paused, real_time_factor: 1.0, requested_time: 0.0 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{Shape, WaterBody};
    use crate::solver::Device;
    use crate::world::{TerrainEdit, World};
    use glam::DVec2;

    fn body(toml: &str) -> WaterBody {
        toml::from_str(toml).unwrap()
    }

    fn limits() -> Limits {
        Limits::for_counts(1 << 22, 1 << 22)
    }

    /// Dry fronts leaving through an open side over a heightmap, with an adaptive smoothing
    /// length (each particle's own goes in the snapshot), a body spawned and one removed.
    fn edited_world() -> World {
        let scene = Scene::from_toml(
            r#"
[domain]
min = [-1.0, 2.0]
max = [2.0, 3.2]
boundary_x = "open"
[solver]
spacing = 0.05
smoothing = "adaptive"
[[water]]
rect = { min = [-1.0, 2.0], max = [0.2, 3.2] }
depth = 0.3
[[water]]
circle = { center = [1.5, 2.6], radius = 0.2 }
depth = 0.1
[[object]]
circle = { center = [1.0, 2.6], radius = 0.1 }
dynamic = true
mass = 2.0
[[terrain.layer]]
bump = { center = [0.8, 2.4], radius = 0.4, height = 0.05 }
"#,
        )
        .unwrap();
        let mut w = World::new(scene, Device::Cpu, false).unwrap();
        w.solver_mut().run_steps(10).unwrap();
        let circle = Shape::Circle { center: DVec2::new(1.2, 2.9), radius: 0.2 };
        w.edit_terrain(&circle, TerrainEdit::Raise, 0.02, 0.05, 1 << 20).unwrap();
        w.spawn_body(body("circle = { center = [-0.5, 2.6], radius = 0.2 }\ndepth = 0.15")).unwrap();
        let first = w.bodies()[1].id;
        w.remove_body(first).unwrap();
        w
    }

    /// Saved, written as bytes, read and restored, a world takes the steps the saved one takes,
    /// to the bit: particles, time, outflow, the objects' motions, the step counters and ids.
    #[test]
    fn a_restored_world_takes_the_same_steps_to_the_bit() {
        let barrels = World::new(crate::scene::preset("barrels").unwrap().scene().unwrap(), Device::Cpu, false);
        for (name, mut a) in [("barrels", barrels.unwrap()), ("edited", edited_world())] {
            a.solver_mut().run_steps(15).unwrap();
            // An object moved (onto water) and one pushed since the last step: the saved
            // world must take the step the restored one takes from the state after them.
            let ids: Vec<u64> = a.objects().map(|(id, _)| id).collect();
            let m = a.object_motion(ids[0]).unwrap();
            let moved = crate::solver::ObjectMotion { position: m.position + DVec2::new(0.03, 0.01), ..m };
            a.move_object(ids[0], moved).unwrap();
            let last = *ids.last().unwrap();
            a.apply_impulse(last, DVec2::new(0.5, 0.2), None).unwrap();
            let bytes = a.save().unwrap().encode().unwrap();
            let n = a.solver().particles().unwrap().len();
            println!(
                "{name}: {n} particles in {} bytes ({:.1} a particle)",
                bytes.len(),
                bytes.len() as f64 / n as f64
            );
            let mut b = World::restore(Snapshot::decode(&bytes, &limits()).unwrap(), Device::Cpu, false).unwrap();
            assert_eq!(b.save().unwrap().encode().unwrap(), bytes, "{name}: a restored world saves the same bytes");
            a.solver_mut().run_steps(25).unwrap();
            b.solver_mut().run_steps(25).unwrap();
            let (pa, pb) = (a.solver().particles().unwrap(), b.solver().particles().unwrap());
            assert!(!pa.is_empty());
            assert_eq!(pa, pb, "{name}: particles");
            assert_eq!(a.solver().time(), b.solver().time(), "{name}: time");
            assert_eq!(a.solver().diagnostics().unwrap(), b.solver().diagnostics().unwrap(), "{name}");
            assert_eq!(a.stats().steps, b.stats().steps, "{name}: the step count carries over");
            for (id, _) in a.objects() {
                assert_eq!(a.object_motion(id).unwrap(), b.object_motion(id).unwrap(), "{name}: object {id}");
            }
            let ids = |w: &World| w.bodies().iter().map(|b| b.id).collect::<Vec<_>>();
            assert_eq!(ids(&a), ids(&b), "{name}: body ids");
            assert_eq!(a.scene(), b.scene(), "{name}: the scene");
            // New ids continue where the saved world's would have.
            if name == "edited" {
                let more = body("circle = { center = [-0.5, 2.6], radius = 0.1 }\ndepth = 0.1");
                assert_eq!(a.spawn_body(more.clone()).unwrap(), b.spawn_body(more).unwrap());
                assert!(a.solver().diagnostics().unwrap().outflow_volume > 0.0, "no water left through the open side");
            }
        }
    }

    /// Every cut and every damaged byte is refused with an error, never a panic or a scene.
    #[test]
    fn truncated_and_corrupt_snapshots_are_refused() {
        let bytes = edited_world().save().unwrap().encode().unwrap();
        for len in (0..bytes.len()).step_by(bytes.len() / 97 + 1).chain([bytes.len() - 1]) {
            let e = Snapshot::decode(&bytes[..len], &limits()).unwrap_err();
            assert!(matches!(e, SnapshotError::NotASnapshot | SnapshotError::Corrupt(_)), "cut at {len}: {e}");
        }
        for at in (0..bytes.len()).step_by(bytes.len() / 211 + 1) {
            let mut bad = bytes.clone();
            bad[at] ^= 0x20;
            assert!(Snapshot::decode(&bad, &limits()).is_err(), "byte {at} flipped, and the snapshot was read");
        }
        let mut longer = bytes.clone();
        longer.push(0);
        assert!(matches!(Snapshot::decode(&longer, &limits()), Err(SnapshotError::Corrupt(_))));
        let mut newer = bytes.clone();
        newer[8..12].copy_from_slice(&(FORMAT_VERSION + 1).to_le_bytes());
        let e = Snapshot::decode(&newer, &limits()).unwrap_err();
        assert_eq!(e, SnapshotError::NewerVersion { version: FORMAT_VERSION + 1 });
        assert!(e.to_string().contains(&format!("version {}", FORMAT_VERSION + 1)), "{e}");
        let e = Snapshot::decode(b"[domain]\nmin = [0, 0]\n", &limits()).unwrap_err();
        assert_eq!(e, SnapshotError::NotASnapshot);
    }

    /// A snapshot past the limits is refused before its arrays are read.
    #[test]
    fn a_snapshot_past_the_limits_is_refused() {
        let s = edited_world().save().unwrap();
        let bytes = s.encode().unwrap();
        let few = Limits { max_particles: 10, ..limits() };
        let e = Snapshot::decode(&bytes, &few).unwrap_err();
        assert!(matches!(e, SnapshotError::TooLarge { what: "particles", limit: 10, .. }), "{e}");
        assert!(e.to_string().contains("limits.max_particles_per_scene"), "{e}");
        let small = Limits { max_bytes: 1000, ..limits() };
        assert!(matches!(Snapshot::decode(&bytes, &small), Err(SnapshotError::TooLarge { what: "payload bytes", .. })));
        let no_map = Limits { max_terrain_cells: 4, ..limits() };
        let e = Snapshot::decode(&bytes, &no_map).unwrap_err();
        assert!(matches!(e, SnapshotError::TooLarge { what: "heightmap cells", .. }), "{e}");
    }

    /// Well-formed bytes of a state no solver could have left are refused by restore, naming
    /// the value, and build nothing.
    #[test]
    fn a_state_that_does_not_fit_its_scene_is_refused_by_name() {
        let good = edited_world().save().unwrap();
        let refused = |edit: &dyn Fn(&mut Snapshot), names: &str| {
            let mut s = good.clone();
            edit(&mut s);
            let s = Snapshot::decode(&s.encode().unwrap(), &limits()).unwrap();
            let e = World::restore(s, Device::Cpu, false).unwrap_err().to_string();
            assert!(e.contains(names), "{names}: {e}");
        };
        refused(&|s| s.particles.pos[3].x = -1.0, "particle 3");
        refused(&|s| s.particles.pos[4].y = f32::NAN, "particle 4");
        refused(&|s| s.particles.vel[5].x = 1e9, "particle 5");
        refused(&|s| s.particles.vol[6] = 0.0, "particle 6");
        refused(&|s| s.particles.smoothing[7] = 1e3, "particle 7");
        refused(&|s| s.particles.smoothing.clear(), "smoothing lengths");
        refused(&|s| s.particles.id[1] = s.particles.id[0], "particle ids");
        refused(&|s| s.next_particle = 3, "particle ids");
        refused(&|s| s.bodies.clear(), "ids");
        refused(&|s| s.objects[0].id = s.bodies[0].id, "ids");
        refused(&|s| s.objects[0].motion.velocity.x = 1e9, "objects[0].motion");
        refused(&|s| s.time = -1.0, "time");
        refused(&|s| s.run.real_time_factor = 0.0, "run.real_time_factor");
        refused(&|s| s.scene.solver.max_particles = 10, "max_particles");
    }
}
