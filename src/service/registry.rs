//! The scenes of one daemon: ids, worker threads, limits, and the devices they run on.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, SyncSender, TrySendError};
use std::sync::{Arc, Mutex, OnceLock};
use std::thread::JoinHandle;

use tokio::sync::oneshot;
use tonic::Status;

use super::config::Config;
use super::frames::{Encoder, StreamCount};
use super::worker::{world_status, Budget, Command, Mode, Reply, Summary, Worker};
use crate::field::RasterSpec;
use crate::scene::Scene;
use crate::shm::HeightPublisher;
use crate::solver::{BackendChoice, Device};
use crate::world::World;

/// A live scene as handlers see it.
#[derive(Debug)]
struct Handle {
    tx: SyncSender<Command>,
    /// The scene as created: its domain and output settings never change.
    scene: Arc<Scene>,
    summary: Arc<Mutex<Summary>>,
    thread: Option<JoinHandle<()>>,
}

/// A handle to one scene's worker.
#[derive(Debug, Clone)]
pub struct SceneRef {
    id: String,
    tx: SyncSender<Command>,
    /// The scene as created (domain, solver and output settings).
    pub scene: Arc<Scene>,
}

impl SceneRef {
    /// Sends a command without waiting for the worker; a full queue is RESOURCE_EXHAUSTED.
    pub fn send(&self, c: Command) -> Result<(), Status> {
        self.tx.try_send(c).map_err(|e| match e {
            TrySendError::Full(_) => Status::resource_exhausted(format!(
                "scene {}: its command queue is full (limits.command_queue); slow down",
                self.id
            )),
            TrySendError::Disconnected(_) => Status::not_found(format!("scene {} was deleted", self.id)),
        })
    }

    /// Sends the command `make` builds around a reply and awaits the reply.
    pub async fn ask<T>(&self, make: impl FnOnce(Reply<T>) -> Command) -> Result<T, Status> {
        let (tx, rx) = oneshot::channel();
        self.send(make(tx))?;
        rx.await.map_err(|_| Status::internal(format!("scene {} stopped before replying", self.id)))?
    }
}

/// Most cells along one side of a frame: what one GPU raster dispatch covers (65,535
/// workgroups of 8).
const MAX_FRAME_SIDE: usize = 65_535 * 8;

/// A scene just created.
#[derive(Debug, Clone, PartialEq)]
pub struct Created {
    /// Its id.
    pub id: String,
    /// Water particles seeded.
    pub particles: u64,
    /// The backend it runs on.
    pub backend: String,
    /// Its shared-memory height service, empty unless the scene asked for one.
    pub shm_service: String,
}

/// Every scene of the daemon.
#[derive(Debug)]
pub struct Registry {
    scenes: Mutex<BTreeMap<String, Handle>>,
    next_id: AtomicU64,
    config: Config,
    /// The device `auto` scenes run on.
    auto: Device,
    /// A GPU for scenes that ask for one, opened on first request.
    gpu: OnceLock<Result<Device, String>>,
    budget: Arc<Budget>,
    /// Scenes held or being created, against `limits.max_scenes`: a slot is taken before a
    /// scene is seeded, so concurrent creates cannot pass the limit together.
    slots: Arc<Budget>,
    /// Open height-field streams.
    pub streams: Arc<StreamCount>,
}

impl Registry {
    /// A registry whose `auto` scenes run on the device `config.backend` names.
    pub fn new(config: Config) -> Result<Registry, crate::solver::BackendError> {
        let auto = Device::choose(config.backend)?;
        let gpu = OnceLock::new();
        if let Device::Gpu(_) = &auto {
            let _ = gpu.set(Ok(auto.clone()));
        }
        let budget = Arc::new(Budget::new(config.limits.max_particles, "limits.max_particles", "particles"));
        let slots = Arc::new(Budget::new(config.limits.max_scenes as u64, "limits.max_scenes", "scenes"));
        Ok(Registry {
            scenes: Mutex::new(BTreeMap::new()),
            next_id: AtomicU64::new(1),
            config,
            auto,
            gpu,
            budget,
            slots,
            streams: Arc::new(StreamCount::default()),
        })
    }

    /// The daemon's configuration.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The backend `auto` scenes get, for logs.
    pub fn auto_backend(&self) -> &'static str {
        match self.auto {
            Device::Cpu => "cpu",
            Device::Gpu(_) => "gpu",
        }
    }

    /// The device a scene asks for (the request's empty `backend` is `auto`), and whether a
    /// GPU that cannot run it may hand it to the CPU.
    fn device(&self, backend: BackendChoice) -> Result<(Device, bool), Status> {
        match backend {
            BackendChoice::Auto => Ok((self.auto.clone(), self.config.backend == BackendChoice::Auto)),
            BackendChoice::Cpu => Ok((Device::Cpu, false)),
            BackendChoice::Gpu => {
                let gpu = self.gpu.get_or_init(|| Device::choose(BackendChoice::Gpu).map_err(|e| e.to_string()));
                match gpu {
                    Ok(device) => Ok((device.clone(), false)),
                    Err(e) => Err(Status::failed_precondition(format!("backend \"gpu\": {e}"))),
                }
            }
        }
    }

    /// Seeds `scene` and starts its worker.
    pub async fn create(
        self: &Arc<Self>,
        mut scene: Scene,
        name: String,
        backend: BackendChoice,
        mode: Mode,
    ) -> Result<Created, Status> {
        let limits = &self.config.limits;
        if scene.output.shared_memory {
            self.check_scene_shm(&scene)?;
        }
        // Taken before seeding, which awaits: concurrent creates each hold a slot meanwhile.
        // The slot goes with the seeding to its blocking thread and comes back with the world:
        // a client that gives up mid-seeding cannot start more seedings than there are slots.
        let slot = self.slots.hold(1)?;
        scene.solver.max_particles = scene.solver.max_particles.min(limits.max_particles_per_scene);
        let (device, fallback) = self.device(backend)?;
        let base = Arc::new(scene.clone());
        // Seeding and (on a GPU) buffer creation block: keep them off the async threads.
        let (world, slot) = tokio::task::spawn_blocking(move || (World::new(scene, device, fallback), slot))
            .await
            .map_err(|e| Status::internal(format!("seeding the scene failed: {e}")))?;
        let world = world.map_err(world_status)?;
        let particles = world.solver().particles().len() as u64;
        let held = self.budget.hold(particles)?;
        let backend = world.solver().backend().backend.to_string();
        let id = format!("scene-{}", self.next_id.fetch_add(1, Ordering::Relaxed));
        let summary = Arc::new(Mutex::new(Summary { id: id.clone(), name, mode, time: 0.0, particles }));
        let (tx, rx) = sync_channel(limits.command_queue);
        let encoder =
            Encoder::new(&id).map_err(|e| Status::internal(format!("starting the frame encoder failed: {e}")))?;
        let shm = self.scene_shm(&base, &id)?;
        let shm_service = shm.as_ref().map_or(String::new(), |p| p.service_name().to_string());
        // From here the worker owns the particles' reservation and gives it back when dropped,
        // even if its thread never starts.
        held.keep();
        let worker = Worker::new(world, rx, mode, summary.clone(), self.budget.clone(), particles, encoder)
            .with_shm(self.config.shm.clone(), shm);
        let thread = std::thread::Builder::new()
            .name(crate::threads::scene(&id))
            .spawn(move || worker.run())
            .map_err(|e| Status::internal(format!("starting the scene thread failed: {e}")))?;
        self.scenes
            .lock()
            .expect("registry lock")
            .insert(id.clone(), Handle { tx, scene: base, summary, thread: Some(thread) });
        // The slot is the scene's until it is deleted.
        slot.keep();
        tracing::info!(scene = %id, particles, backend, "scene created");
        Ok(Created { id, particles, backend, shm_service })
    }

    /// Refuses a scene whose `[output] shared_memory` this daemon cannot serve.
    fn check_scene_shm(&self, scene: &Scene) -> Result<(), Status> {
        self.check_shm_enabled("output.shared_memory: ")?;
        self.check_frame(&RasterSpec::of_scene(scene), "output.cell")
    }

    /// FAILED_PRECONDITION (after `prefix`, the field that asked) if the daemon's config
    /// turns the shared-memory path off.
    pub fn check_shm_enabled(&self, prefix: &str) -> Result<(), Status> {
        if self.config.shm.enabled {
            return Ok(());
        }
        Err(Status::failed_precondition(format!("{prefix}shared memory is off in this daemon's config (shm.enabled)")))
    }

    /// RESOURCE_EXHAUSTED, naming `field`, for a frame wider than one GPU raster dispatch
    /// or with more cells than `limits.max_frame_cells`: the one check for streams, the
    /// shared-memory path and scenes that publish from their `[output]`.
    pub fn check_frame(&self, spec: &RasterSpec, field: &str) -> Result<(), Status> {
        let (nx, ny, limit) = (spec.nx, spec.ny, self.config.limits.max_frame_cells);
        if nx.max(ny) > MAX_FRAME_SIDE {
            return Err(Status::resource_exhausted(format!(
                "{field}: {nx} × {ny} cells, more than {MAX_FRAME_SIDE} along a side"
            )));
        }
        // In f64: the product of two huge sides must not overflow.
        if nx as f64 * ny as f64 > limit as f64 {
            return Err(Status::resource_exhausted(format!(
                "{field}: {nx} × {ny} cells, more than limits.max_frame_cells = {limit}"
            )));
        }
        Ok(())
    }

    /// The publisher of a scene created with `[output] shared_memory = true`.
    fn scene_shm(&self, scene: &Scene, id: &str) -> Result<Option<HeightPublisher>, Status> {
        if !scene.output.shared_memory {
            return Ok(None);
        }
        HeightPublisher::open(&self.config.shm, id, RasterSpec::of_scene(scene), scene.output.shared_memory_rate())
            .map(Some)
            .map_err(|e| Status::internal(e.to_string()))
    }

    /// The scene with this id, or NOT_FOUND.
    pub fn get(&self, id: &str) -> Result<SceneRef, Status> {
        let scenes = self.scenes.lock().expect("registry lock");
        let h = scenes.get(id).ok_or_else(|| Status::not_found(format!("scene_id: no scene {id:?}")))?;
        Ok(SceneRef { id: id.to_string(), tx: h.tx.clone(), scene: h.scene.clone() })
    }

    /// Stops and removes a scene; its streams end.
    pub async fn delete(&self, id: &str) -> Result<(), Status> {
        let handle = self
            .scenes
            .lock()
            .expect("registry lock")
            .remove(id)
            .ok_or_else(|| Status::not_found(format!("scene_id: no scene {id:?}")))?;
        // The scene is gone for clients now, so its slot is free; its particles go back to the
        // budget when its worker has wound down.
        self.slots.release(1);
        stop(handle).await;
        tracing::info!(scene = %id, "scene deleted");
        Ok(())
    }

    /// Summaries of every scene, by id.
    pub fn list(&self) -> Vec<Summary> {
        self.scenes
            .lock()
            .expect("registry lock")
            .values()
            .map(|h| h.summary.lock().expect("summary lock").clone())
            .collect()
    }

    /// Stops every scene (at shutdown).
    pub async fn shutdown(&self) {
        let all: Vec<Handle> = std::mem::take(&mut *self.scenes.lock().expect("registry lock")).into_values().collect();
        for h in all {
            stop(h).await;
        }
    }
}

async fn stop(mut h: Handle) {
    // The worker drains its queue first; a blocking send is fine off the async threads.
    let tx = h.tx.clone();
    let thread = h.thread.take();
    let _ = tokio::task::spawn_blocking(move || {
        let _ = tx.send(Command::Shutdown);
        if let Some(t) = thread {
            let _ = t.join();
        }
    })
    .await;
}
