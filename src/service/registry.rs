//! The scenes of one daemon: ids, worker threads, limits, and the devices they run on.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, SyncSender, TrySendError};
use std::sync::{Arc, Mutex, OnceLock};
use std::thread::JoinHandle;

use tokio::sync::{oneshot, OwnedSemaphorePermit};

use super::budget::{Budget, LimitError};
use super::clock::{Clock, SystemClock};
use super::config::Config;
use super::error::ServiceError;
use super::frames::{
    max_frame_bytes, max_object_frame_bytes, Encoder, FrameSpec, StreamCount, StreamPermit, HELD_FRAMES,
};
use super::request;
use super::worker::{Command, Mode, Reply, Setup, Summary, Worker};
use crate::field::RasterSpec;
use crate::scene::{Scene, WaterBody};
use crate::snapshot::Snapshot;
use crate::solver::{BackendChoice, BackendError, Device};
use crate::world::Start;
use crate::world::World;
/// A live scene as handlers see it.
#[derive(Debug)]
struct Handle {
    tx: SyncSender<Command>,
    /// The scene as created: its domain and output settings never change.
    scene: Arc<Scene>,
    summary: Arc<Mutex<Summary>>,
    /// Tells the worker to stop at its next step (see [`Setup::stop`]).
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

/// A handle to one scene's worker.
#[derive(Debug, Clone)]
pub struct SceneRef {
    id: String,
    tx: SyncSender<Command>,
    summary: Arc<Mutex<Summary>>,
    stop: Arc<AtomicBool>,
    /// The scene as created (domain, solver and output settings).
    pub scene: Arc<Scene>,
}

impl SceneRef {
    /// What `ListScenes` shows of it now.
    pub fn summary(&self) -> Summary {
        self.summary.lock().expect("summary lock").clone()
    }

    /// Sends a command without waiting for the worker: a full queue is refused, not waited on.
    pub fn send(&self, c: Command) -> Result<(), ServiceError> {
        self.tx.try_send(c).map_err(|e| match e {
            TrySendError::Full(_) => ServiceError::QueueFull(self.id.clone()),
            TrySendError::Disconnected(_) => ServiceError::Deleted(self.id.clone()),
        })
    }

    /// Sends the command `make` builds around a reply and awaits the reply.
    pub async fn ask<T>(&self, make: impl FnOnce(Reply<T>) -> Command) -> Result<T, ServiceError> {
        let (tx, rx) = oneshot::channel();
        self.send(make(tx))?;
        // A worker told to stop drops what is still queued unanswered.
        rx.await.map_err(|_| match self.stop.load(Ordering::Acquire) {
            true => ServiceError::Deleted(self.id.clone()),
            false => ServiceError::Stopped(self.id.clone()),
        })?
    }
}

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
    gpu: OnceLock<Result<Device, BackendError>>,
    /// The clock real-time scenes follow.
    clock: Arc<dyn Clock>,
    budget: Arc<Budget>,
    /// Scenes held or being created, against `limits.max_scenes`: a slot is taken before a
    /// scene is seeded, so concurrent creates cannot pass the limit together.
    slots: Arc<Budget>,
    /// Open height-field streams.
    streams: Arc<StreamCount>,
    /// What open streams may hold, against `limits.max_stream_bytes`.
    stream_bytes: Arc<Budget>,
    /// One snapshot encoded or decoded at a time: what the memory budget charges for them.
    snapshots: Arc<tokio::sync::Semaphore>,
    /// Set by [`Registry::drain`].
    draining: Arc<AtomicBool>,
    /// The same, for tasks that wait for it.
    drained: tokio::sync::watch::Sender<bool>,
    /// The health service's reporter, once the daemon serves: a scene's status is set as it
    /// is created and cleared as it is deleted.
    health: OnceLock<tonic_health::server::HealthReporter>,
    /// Every RPC's duration and status, for the metrics port.
    rpc: Arc<super::metrics::RpcMetrics>,
}

impl Registry {
    /// A registry whose `auto` scenes run on the device `config.backend` names, in real time
    /// on the wall clock.
    pub fn new(config: Config) -> Result<Registry, BackendError> {
        let auto = Device::choose(config.backend)?;
        Ok(Registry::on(config, auto, Arc::new(SystemClock)))
    }

    /// A registry whose `auto` scenes run on `auto` (and GPU scenes on it, if it is a GPU)
    /// and whose real-time scenes follow `clock`: what tests that hold the device (to inject
    /// failures) or the clock (to run real time by hand) start.
    pub fn on(config: Config, auto: Device, clock: Arc<dyn Clock>) -> Registry {
        let gpu = OnceLock::new();
        if let Device::Gpu(_) = &auto {
            let _ = gpu.set(Ok(auto.clone()));
        }
        let budget = Arc::new(Budget::new(config.limits.max_particles, "limits.max_particles", "particles"));
        let stream_bytes = Arc::new(Budget::new(config.limits.max_stream_bytes, "limits.max_stream_bytes", "bytes"));
        let slots = Arc::new(Budget::new(config.limits.max_scenes as u64, "limits.max_scenes", "scenes"));
        Registry {
            scenes: Mutex::new(BTreeMap::new()),
            next_id: AtomicU64::new(1),
            config,
            auto,
            gpu,
            clock,
            budget,
            slots,
            streams: Arc::new(StreamCount::default()),
            stream_bytes,
            snapshots: Arc::new(tokio::sync::Semaphore::new(1)),
            draining: Arc::default(),
            drained: tokio::sync::watch::channel(false).0,
            health: OnceLock::new(),
            rpc: Arc::default(),
        }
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
    fn device(&self, backend: BackendChoice) -> Result<(Device, bool), ServiceError> {
        match backend {
            BackendChoice::Auto => Ok((self.auto.clone(), self.config.backend == BackendChoice::Auto)),
            BackendChoice::Cpu => Ok((Device::Cpu, false)),
            BackendChoice::Gpu => match self.gpu.get_or_init(|| Device::choose(BackendChoice::Gpu)) {
                Ok(device) => Ok((device.clone(), false)),
                Err(e) => Err(ServiceError::NoGpu(e.clone())),
            },
        }
    }

    /// A place among the daemon's `limits.max_streams` streams for a stream of `spec`, with
    /// what it may hold reserved in `limits.max_stream_bytes`.
    pub fn stream_permit(&self, spec: &FrameSpec) -> Result<StreamPermit, ServiceError> {
        self.permit(max_frame_bytes(spec))
    }

    /// [`stream_permit`](Self::stream_permit) for an object stream, charged for frames of as
    /// many objects as a scene may hold (`limits.max_bodies`).
    pub fn object_stream_permit(&self) -> Result<StreamPermit, ServiceError> {
        self.permit(max_object_frame_bytes(self.config.limits.max_bodies))
    }

    /// A stream's place, with [`HELD_FRAMES`] frames of `frame_bytes` reserved.
    fn permit(&self, frame_bytes: u64) -> Result<StreamPermit, ServiceError> {
        let bytes = self.stream_bytes.hold(HELD_FRAMES * frame_bytes)?;
        let limit = self.config.limits.max_streams;
        Ok(self.streams.acquire(limit, bytes).ok_or(LimitError::Streams { limit })?)
    }

    /// Streams open now.
    pub fn open_streams(&self) -> usize {
        self.streams.open()
    }

    /// Seeds `scene` and starts its worker.
    pub async fn create(
        self: &Arc<Self>,
        scene: Scene,
        name: String,
        backend: BackendChoice,
        mode: Mode,
    ) -> Result<Created, ServiceError> {
        self.start(Start::Scene(Box::new(scene)), name, backend, Some(mode), None, None).await
    }

    /// Restores a snapshot as a new scene and starts its worker: under `id` where given (the
    /// autosaved scenes restored at start keep theirs), a fresh id otherwise. An empty `name`
    /// and no `mode` keep the snapshot's. `permit` (the [`snapshot_permit`](Self::snapshot_permit)
    /// the snapshot was decoded under) is held until the world is built, also when the request
    /// that asked is gone.
    pub async fn restore(
        self: &Arc<Self>,
        snapshot: Snapshot,
        name: String,
        backend: BackendChoice,
        mode: Option<Mode>,
        id: Option<String>,
        permit: OwnedSemaphorePermit,
    ) -> Result<Created, ServiceError> {
        self.start(Start::Snapshot(Box::new(snapshot)), name, backend, mode, id, Some(permit)).await
    }

    /// The RPC metrics the gRPC edge records into.
    pub fn rpc_metrics(&self) -> &Arc<super::metrics::RpcMetrics> {
        &self.rpc
    }

    /// The daemon's one place for a snapshot being saved or restored, waited for: a snapshot
    /// holds a copy of its scene's particles while it is encoded or decoded. The work that
    /// holds the copy holds the permit (a blocking thread runs on when its request is gone).
    pub async fn snapshot_permit(&self) -> OwnedSemaphorePermit {
        self.snapshots.clone().acquire_owned().await.expect("the snapshot semaphore is never closed")
    }

    /// Starts draining: new scenes are refused (UNAVAILABLE) and every `Step` in progress stops
    /// at its next step (ABORTED), so that the last autosave and the scenes' shutdown need not
    /// wait for them.
    pub fn drain(&self) {
        self.draining.store(true, Ordering::Release);
        self.drained.send_replace(true);
    }

    /// Turns true when the daemon starts draining.
    pub fn drained(&self) -> tokio::sync::watch::Receiver<bool> {
        self.drained.subscribe()
    }

    /// The health reporter scenes' statuses go to (set once, when the daemon serves).
    pub fn report_health_to(&self, reporter: tonic_health::server::HealthReporter) {
        let _ = self.health.set(reporter);
    }

    /// The health reporter, once the daemon serves.
    pub fn health(&self) -> Option<&tonic_health::server::HealthReporter> {
        self.health.get()
    }

    /// Whether the daemon is draining.
    pub fn draining(&self) -> bool {
        self.draining.load(Ordering::Acquire)
    }

    /// Moves fresh ids past `scene-N`: those of snapshots in the autosave folder, so that a
    /// new scene never takes (and overwrites) the file of one saved before. Numbers past 2⁵³
    /// are not ids this daemon gives and move nothing.
    pub fn reserve_id(&self, id: &str) {
        if let Some(n) = id.strip_prefix("scene-").and_then(|n| n.parse::<u64>().ok()).filter(|&n| n < 1 << 53) {
            self.next_id.fetch_max(n + 1, Ordering::Relaxed);
        }
    }

    /// The limits a snapshot given to this daemon is decoded within.
    pub fn snapshot_limits(&self) -> crate::snapshot::Limits {
        let l = &self.config.limits;
        crate::snapshot::Limits::for_counts(l.max_particles_per_scene, l.max_terrain_cells as u64)
    }

    /// Builds the world of `source` off the async threads and starts its worker.
    async fn start(
        self: &Arc<Self>,
        mut source: Start,
        name: String,
        backend: BackendChoice,
        mode: Option<Mode>,
        id: Option<String>,
        permit: Option<OwnedSemaphorePermit>,
    ) -> Result<Created, ServiceError> {
        if self.draining() {
            return Err(ServiceError::Draining);
        }
        let limits = &self.config.limits;
        let run = match &source {
            Start::Scene(_) => None,
            Start::Snapshot(s) => Some(s.run.clone()),
        };
        let name = match (&run, name.is_empty()) {
            (Some(run), true) => request::name(run.name.clone())?,
            _ => name,
        };
        let mode = mode.or(run.as_ref().map(|r| r.mode)).unwrap_or(Mode::Paused);
        if let Some(id) = &id {
            if self.scenes.lock().expect("registry lock").contains_key(id) {
                return Err(ServiceError::Internal { what: "restoring a scene", reason: format!("{id} exists") });
            }
        }
        // The scene's own shared-memory frame, checked before any work.
        let scene = source.scene();
        let shm = match scene.output.shared_memory {
            false => None,
            true => {
                self.check_shm_enabled("output.shared_memory: ")?;
                let spec = RasterSpec::of_scene(scene);
                request::check_frame(&spec, "output.cell", limits)?;
                Some((spec, scene.output.shared_memory_rate()))
            }
        };
        request::scene_shapes(scene, limits)?;
        // Taken before seeding, which awaits: concurrent creates each hold a slot meanwhile.
        // The slot goes with the seeding to its blocking thread and comes back with the world:
        // a client that gives up mid-seeding cannot start more seedings than there are slots.
        let slot = self.slots.hold(1)?;
        let settings = &mut source.scene_mut().solver;
        settings.max_particles = settings.max_particles.min(limits.max_particles_per_scene);
        // The particles too are reserved before they exist, by a bound known from the shapes,
        // so concurrent creates cannot seed more than the budget between them.
        let estimate = match &source {
            Start::Scene(scene) => scene.max_particles_seeded(),
            Start::Snapshot(s) => s.particles.len() as u64,
        };
        let mut held = self.budget.hold(estimate.min(source.scene().solver.max_particles))?;
        let (device, fallback) = self.device(backend)?;
        let base = Arc::new(source.scene().clone());
        // Seeding, restoring and (on a GPU) buffer creation block: keep them off the async
        // threads. A client that gives up stops the seeding at its next row.
        let build = move |cancel: &AtomicBool| {
            let world = source.build(device, fallback, cancel);
            drop(permit);
            (world, slot, held)
        };
        let (world, slot, held_back) = cancellable("seeding the scene", build).await?;
        held = held_back;
        let world = world?;
        // Water particles are what a client is told; water and virtual ones are what is held.
        let particles = world.solver().particles()?.len() as u64;
        let held_particles = particles + world.virtual_particles() as u64;
        held.resize(held_particles)?;
        let backend = world.solver().backend().backend.to_string();
        let id = id.unwrap_or_else(|| format!("scene-{}", self.next_id.fetch_add(1, Ordering::Relaxed)));
        let time = world.solver().time();
        let summary = Arc::new(Mutex::new(Summary { id: id.clone(), name, mode, time, particles, failed: false }));
        let (tx, rx) = sync_channel(limits.command_queue);
        let encoder = Encoder::new(&id)
            .map_err(|e| ServiceError::Internal { what: "starting the frame encoder", reason: e.to_string() })?;
        // From here the worker owns the particles' reservation and gives it back when dropped,
        // even if its thread never starts.
        held.keep();
        let stop = Arc::new(AtomicBool::new(false));
        let setup = Setup {
            rx,
            mode,
            factor: run.as_ref().map_or(1.0, |r| r.real_time_factor),
            requested: run.as_ref().map(|r| r.requested_time),
            summary: summary.clone(),
            budget: self.budget.clone(),
            reserved: held_particles,
            encoder,
            shm: self.config.shm.clone(),
            clock: self.clock.clone(),
            stop: stop.clone(),
            max_step: limits.max_step(),
            draining: self.draining.clone(),
            max_bodies: limits.max_bodies,
            max_terrain_cells: limits.max_terrain_cells,
            pass_times: self.config.pass_times,
        };
        let mut worker = Worker::new(world, setup);
        let shm_service = match shm {
            Some((spec, rate)) => worker.enable_shm(spec, rate)?.service_name,
            None => String::new(),
        };
        // The slot is the thread's: it is free again only when the thread is gone (a deleted
        // scene whose thread still runs holds it), and also when the thread unwinds.
        let thread = std::thread::Builder::new()
            .name(crate::threads::scene(&id))
            .spawn(move || {
                worker.run();
                drop(slot);
            })
            .map_err(|e| ServiceError::Internal { what: "starting the scene thread", reason: e.to_string() })?;
        let handle = Handle { tx, scene: base, summary, stop, thread: Some(thread) };
        if let Err(refused) = self.insert(id.clone(), handle) {
            let (handle, why) = *refused;
            self::stop(handle).await;
            return Err(why);
        }
        if let Some(h) = self.health() {
            h.set_service_status(&id, tonic_health::ServingStatus::Serving).await;
        }
        tracing::info!(scene = %id, particles, backend, "scene created");
        Ok(Created { id, particles, backend, shm_service })
    }

    /// Adds a started scene under `id`, unless one has that id (a restore that raced a create
    /// for it) or the daemon started draining meanwhile (the drain's save and shutdown would
    /// miss it): then the handle comes back with the error. A fresh id also moves the next
    /// fresh id past it.
    fn insert(&self, id: String, handle: Handle) -> Result<(), Box<(Handle, ServiceError)>> {
        let mut scenes = self.scenes.lock().expect("registry lock");
        if self.draining() {
            return Err(Box::new((handle, ServiceError::Draining)));
        }
        if scenes.contains_key(&id) {
            let why = ServiceError::Internal { what: "restoring a scene", reason: format!("{id} exists") };
            return Err(Box::new((handle, why)));
        }
        self.reserve_id(&id);
        scenes.insert(id, handle);
        Ok(())
    }

    /// Spawns `body` into `scene`: its particles are reserved by their bound and seeded on a
    /// blocking thread (a large body never holds up the scene's steps, and a client that gives
    /// up stops the seeding), then the scene's worker adds them.
    pub async fn spawn(&self, scene: &SceneRef, body: WaterBody) -> Result<(u64, u64), ServiceError> {
        let limits = &self.config.limits;
        request::shape_vertices(|| "body.shape.polygon".into(), body.polygon.as_ref(), limits)?;
        let settings = scene.scene.clone();
        let bound = body.shape().map_or(0.0, |s| settings.water_sites(&s)).ceil() as u64;
        let held = self.budget.hold(bound.min(settings.solver.max_particles))?;
        let seeding = move |cancel: &AtomicBool| (World::seed_body(&settings, &body, cancel), body);
        let (fresh, body) = cancellable("seeding the body", seeding).await?;
        let fresh = fresh?;
        scene.ask(|reply| Command::Spawn(Box::new(body), fresh, held, reply)).await
    }

    /// Refuses (naming the field that asked, after `prefix`) when the daemon's config turns
    /// the shared-memory path off.
    pub fn check_shm_enabled(&self, prefix: &'static str) -> Result<(), ServiceError> {
        match self.config.shm.enabled {
            true => Ok(()),
            false => Err(ServiceError::ShmOff { prefix }),
        }
    }

    /// The scene with this id.
    pub fn get(&self, id: &str) -> Result<SceneRef, ServiceError> {
        let scenes = self.scenes.lock().expect("registry lock");
        let h = scenes.get(id).ok_or_else(|| ServiceError::no_scene(id))?;
        Ok(SceneRef {
            id: id.to_string(),
            tx: h.tx.clone(),
            summary: h.summary.clone(),
            stop: h.stop.clone(),
            scene: h.scene.clone(),
        })
    }

    /// Stops and removes a scene; its streams end. A `Step` in progress stops at its next step;
    /// the scene's slot and particles are free once its thread has wound down, which this
    /// waits for.
    pub async fn delete(self: &Arc<Self>, id: &str) -> Result<(), ServiceError> {
        let handle = self.scenes.lock().expect("registry lock").remove(id).ok_or_else(|| ServiceError::no_scene(id))?;
        // On a task of its own, which finishes when the request is gone: the autosave file
        // must go, and only after an autosave that took the scene's state before it stopped
        // has written it (under the snapshot permit).
        let (registry, id) = (self.clone(), id.to_string());
        let done = tokio::spawn(async move {
            stop(handle).await;
            if let Some(h) = registry.health() {
                h.clone().clear_service_status(&id).await;
            }
            let _permit = registry.snapshot_permit().await;
            super::autosave::forget(&registry.config.snapshots, &id);
            tracing::info!(scene = %id, "scene deleted");
        });
        done.await.map_err(|e| ServiceError::Internal { what: "deleting the scene", reason: e.to_string() })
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

    /// Stops every scene (at shutdown): each is told at once, so `Step`s in progress stop
    /// together.
    pub async fn shutdown(&self) {
        let all: Vec<Handle> = std::mem::take(&mut *self.scenes.lock().expect("registry lock")).into_values().collect();
        for h in &all {
            h.stop.store(true, Ordering::Release);
        }
        for h in all {
            stop(h).await;
        }
    }
}

/// Set when dropped: a request's future that is dropped (its client gave up) tells the
/// blocking work it started to stop.
#[derive(Debug, Default)]
struct CancelOnDrop(Arc<AtomicBool>);

impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Release);
    }
}

/// Runs `work` on a blocking thread and awaits it; `work` is asked to stop (its flag set) when
/// this future is dropped, as tonic drops a request's future when its client goes away.
async fn cancellable<T: Send + 'static>(
    what: &'static str,
    work: impl FnOnce(&AtomicBool) -> T + Send + 'static,
) -> Result<T, ServiceError> {
    let cancel = CancelOnDrop::default();
    let flag = cancel.0.clone();
    let done = tokio::task::spawn_blocking(move || work(&flag)).await;
    drop(cancel);
    done.map_err(|e| ServiceError::Internal { what, reason: e.to_string() })
}

/// Tells a scene's worker to stop and waits for its thread. The wait runs on a blocking
/// thread that finishes even when the request that started it is cancelled.
async fn stop(mut h: Handle) {
    h.stop.store(true, Ordering::Release);
    let tx = h.tx.clone();
    let thread = h.thread.take();
    let _ = tokio::task::spawn_blocking(move || {
        // Wakes a worker that waits on its queue; a full queue means it is busy and sees the
        // flag at its next command or step.
        let _ = tx.try_send(Command::Shutdown);
        drop(tx);
        if let Some(t) = thread {
            let _ = t.join();
        }
    })
    .await;
}
