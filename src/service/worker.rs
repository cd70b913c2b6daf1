//! The scene worker: one OS thread per scene owns its [`World`] and does everything that
//! touches it — steps, edits, rasters, encodes — in the order commands arrive.
//!
//! gRPC handlers never touch a solver: they send a [`Command`] with a oneshot reply and await
//! it. In real time the worker steps to `anchor_time + wall_elapsed · factor`, handing the
//! commands that arrived a turn at least every [`TURN`]; when it cannot keep up it gives up the
//! backlog (counted as `lag_dropped`) instead of spiralling. Paused and lock-step scenes block
//! on the command queue and cost nothing (with the shared-memory path on, they wake every
//! [`TEND_EVERY`] to connect new renderers).

use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, TryRecvError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use glam::DVec2;
use tokio::sync::oneshot;
use tonic::Status;

use super::frames::{Encoder, FrameSpec, Slot, Subscription};
use super::proto as pb;
use crate::field::{next_due, LaterField, PointSample, RasterSpec};
use crate::scene::{ObjectSpec, SceneError, WaterBody};
use crate::shm::{FrameHeader, HeightPublisher, ObjectOutline, ShmSettings, OUTLINE_VERTICES, TEND_EVERY};
use crate::solver::{ObjectMotion, StepError, StepStats};
use crate::world::{World, WorldError};

/// Longest the worker steps before it looks at its queue again.
const TURN: Duration = Duration::from_millis(20);
/// Most steps one `Step` request may ask for.
pub const MAX_STEP_STEPS: u64 = 1_000_000;
/// Most simulated seconds one `Step` request may ask for.
pub const MAX_STEP_SECONDS: f64 = 3600.0;

/// A reply to a handler.
pub type Reply<T> = oneshot::Sender<Result<T, Status>>;

/// How a scene advances.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Time stands still.
    Paused,
    /// Advances with the wall clock times the real-time factor.
    RealTime,
    /// Advances only on `Step`.
    LockStep,
}

impl Mode {
    /// The wire enum.
    pub fn message(self) -> pb::RunMode {
        match self {
            Mode::Paused => pb::RunMode::Paused,
            Mode::RealTime => pb::RunMode::RealTime,
            Mode::LockStep => pb::RunMode::LockStep,
        }
    }
}

/// How far a `Step` goes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Amount {
    /// This many steps.
    Steps(u64),
    /// This much simulated time.
    Seconds(f64),
}

/// What `ListScenes` shows; kept current by the worker so listing needs no round trip.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// Scene id.
    pub id: String,
    /// Name given at creation.
    pub name: String,
    /// Run mode.
    pub mode: Mode,
    /// Simulated time, s.
    pub time: f64,
    /// Water particles.
    pub particles: u64,
}

/// Requests to a scene worker.
#[derive(Debug)]
pub enum Command {
    /// Add water.
    Spawn(WaterBody, Reply<(u64, u64)>),
    /// Remove a body's particles.
    RemoveBody(u64, Reply<u64>),
    /// Add an object.
    AddObject(ObjectSpec, Reply<u64>),
    /// Remove an object.
    RemoveObject(u64, Reply<()>),
    /// Set an object's pose; replies with the time it took effect at.
    Move(u64, ObjectMotion, Reply<f64>),
    /// Change mode and factor.
    Control(Option<Mode>, Option<f64>, Reply<(Mode, f64, f64)>),
    /// Advance a lock-step or paused scene.
    Step(Amount, Reply<pb::StepResponse>),
    /// Open a height-field stream.
    Subscribe(FrameSpec, Reply<Arc<Slot>>),
    /// Heights and velocities at points.
    Sample(Vec<DVec2>, Reply<(f64, Vec<PointSample>)>),
    /// The scene's description.
    Info(Reply<pb::SceneInfo>),
    /// Counters.
    Stats(Reply<pb::SceneStats>),
    /// Turn the shared-memory path on (or change it): cells and frames per simulated second.
    EnableShm(RasterSpec, f64, Reply<pb::EnableSharedMemoryResponse>),
    /// Turn the shared-memory path off; replies whether it was on.
    DisableShm(Reply<bool>),
    /// Stop: streams end, the thread exits.
    Shutdown,
}

/// What every scene of a daemon holds of one limit (particles, or scenes), reserved before
/// it is used: the check and the count are one atomic step, so concurrent requests cannot
/// pass the limit together.
#[derive(Debug)]
pub struct Budget {
    used: AtomicU64,
    limit: u64,
    /// The limit's config key, for errors: `limits.max_particles`.
    key: &'static str,
    /// What is counted, plural: `particles`.
    unit: &'static str,
}

impl Budget {
    /// A budget of `limit` of `unit`, set by the config key `key`.
    pub fn new(limit: u64, key: &'static str, unit: &'static str) -> Budget {
        Budget { used: AtomicU64::new(0), limit, key, unit }
    }

    /// Reserves `n`, or says how many are in use.
    pub fn reserve(&self, n: u64) -> Result<(), Status> {
        self.used
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, |u| u.checked_add(n).filter(|&t| t <= self.limit))
            .map(|_| ())
            .map_err(|used| {
                Status::resource_exhausted(format!(
                    "{n} more {} would exceed the daemon's {} = {} ({used} in use)",
                    self.unit, self.key, self.limit
                ))
            })
    }

    /// Gives `n` back.
    pub fn release(&self, n: u64) {
        self.used.fetch_sub(n, Ordering::AcqRel);
    }

    /// Reserves `n` until the [`Held`] is dropped or [kept](Held::keep): a request that fails
    /// gives its reservation back. The guard owns its budget, so it can go where the work it
    /// reserved for goes (a blocking thread that outlives a cancelled request).
    pub fn hold(self: &Arc<Self>, n: u64) -> Result<Held, Status> {
        self.reserve(n)?;
        Ok(Held { budget: Some(self.clone()), n })
    }
}

/// A reservation of a [`Budget`], given back on drop unless kept.
#[derive(Debug)]
pub struct Held {
    budget: Option<Arc<Budget>>,
    n: u64,
}

impl Held {
    /// Keeps the reservation: whoever now holds the thing reserved gives it back.
    pub fn keep(mut self) {
        self.budget = None;
    }
}

impl Drop for Held {
    fn drop(&mut self) {
        if let Some(b) = self.budget.take() {
            b.release(self.n);
        }
    }
}

/// A world error as a status that says what was wrong.
pub fn world_status(e: WorldError) -> Status {
    match e {
        WorldError::Scene(SceneError::TooManyParticles { .. }) | WorldError::OutOfIds { .. } => {
            Status::resource_exhausted(e.to_string())
        }
        WorldError::Scene(_) | WorldError::Solver(crate::solver::SolverError::BadMotion(_)) => {
            Status::invalid_argument(e.to_string())
        }
        WorldError::UnknownBody(_) | WorldError::UnknownObject(_) => Status::not_found(e.to_string()),
        WorldError::Solver(_) => Status::not_found(e.to_string()),
        WorldError::Step(s) => step_status(s),
        WorldError::Backend(_) => Status::failed_precondition(e.to_string()),
    }
}

fn step_status(e: StepError) -> Status {
    match e {
        StepError::Unstable { .. } | StepError::Stalled { .. } => Status::failed_precondition(e.to_string()),
        StepError::Device(_) | StepError::NonFinite { .. } => Status::internal(e.to_string()),
    }
}

/// One scene's thread.
pub struct Worker {
    id: String,
    world: World,
    rx: Receiver<Command>,
    mode: Mode,
    factor: f64,
    /// Wall clock and simulated time when real time last (re)started.
    anchor: (Instant, f64),
    /// Where `Step { seconds }` requests have taken the scene, exactly: steps are f32 and
    /// land within 0.5 ns of a target, so targets are summed here rather than from the
    /// reached time, and a run of 1/60 s Steps stays on the 1/60 s grid frames are due on.
    requested: f64,
    subs: Vec<Subscription>,
    encoder: Encoder,
    /// The shared-memory path, when on, and how new ones are opened.
    shm: Option<HeightPublisher>,
    shm_settings: ShmSettings,
    /// A shared-memory frame whose GPU read-back is in flight, sent after the next step.
    shm_pending: Option<PendingFrame>,
    lag_dropped: f64,
    step_wall: Duration,
    /// (when, total steps) over the last second of stepping, for the step rate.
    recent: VecDeque<(Instant, u64)>,
    error: String,
    summary: Arc<Mutex<Summary>>,
    budget: Arc<Budget>,
    /// Particles this scene holds in the budget.
    reserved: u64,
    /// A command that arrived while stepping in real time, handled next.
    pending: Option<Command>,
}

impl Worker {
    /// A worker for `world`, which `reserved` particles of `budget` were reserved for.
    pub fn new(
        world: World,
        rx: Receiver<Command>,
        mode: Mode,
        summary: Arc<Mutex<Summary>>,
        budget: Arc<Budget>,
        reserved: u64,
        encoder: Encoder,
    ) -> Worker {
        let id = summary.lock().expect("summary lock").id.clone();
        let time = world.solver().time();
        Worker {
            id,
            world,
            rx,
            mode,
            factor: 1.0,
            anchor: (Instant::now(), time),
            requested: time,
            subs: Vec::new(),
            encoder,
            shm: None,
            shm_settings: ShmSettings::default(),
            shm_pending: None,
            lag_dropped: 0.0,
            step_wall: Duration::ZERO,
            recent: VecDeque::new(),
            error: String::new(),
            summary,
            budget,
            reserved,
            pending: None,
        }
    }

    /// The worker with the daemon's shared-memory settings and, for a scene that asked for
    /// it at creation, its open publisher.
    pub fn with_shm(mut self, settings: ShmSettings, publisher: Option<HeightPublisher>) -> Worker {
        self.shm_settings = settings;
        self.shm = publisher;
        self
    }

    /// Runs until shut down or every sender is gone.
    pub fn run(mut self) {
        let span = tracing::info_span!("scene", id = %self.id);
        let _enter = span.enter();
        // A renderer sees the field before the first step (a paused scene's too).
        self.publish_shm();
        loop {
            let mut command = match self.pending.take() {
                Some(c) => Some(c),
                None => match self.next_command() {
                    Some(Ok(c)) => Some(c),
                    Some(Err(())) => break,
                    None => None,
                },
            };
            // Everything queued gets its turn before the next stretch of stepping.
            let mut stop = false;
            while let Some(c) = command.take() {
                if matches!(c, Command::Shutdown) {
                    stop = true;
                    break;
                }
                self.handle(c);
                command = match self.rx.try_recv() {
                    Ok(c) => Some(c),
                    Err(TryRecvError::Empty) => None,
                    Err(TryRecvError::Disconnected) => Some(Command::Shutdown),
                };
            }
            if stop {
                break;
            }
            if self.mode == Mode::RealTime {
                self.real_time();
            }
            self.subs.retain(|s| !s.abandoned());
            self.flush_shm();
            if let Some(p) = &mut self.shm {
                p.tend();
            }
            self.update_summary();
        }
        self.finish();
    }

    /// The next command: waits until the next step is due in real time, until the
    /// shared-memory path needs tending when it is on, for ever otherwise. `Some(Err(()))`
    /// when every sender is gone.
    fn next_command(&mut self) -> Option<Result<Command, ()>> {
        let timeout = match self.mode {
            Mode::RealTime => Some(self.until_next_step()),
            Mode::Paused | Mode::LockStep => self.shm.as_ref().map(|_| TEND_EVERY),
        };
        let Some(timeout) = timeout else { return Some(self.rx.recv().map_err(|_| ())) };
        match self.rx.recv_timeout(timeout) {
            Ok(c) => Some(Ok(c)),
            Err(RecvTimeoutError::Timeout) => None,
            Err(RecvTimeoutError::Disconnected) => Some(Err(())),
        }
    }

    /// Ends the streams and gives the budget back; runs once, also when the thread unwinds.
    fn finish(&mut self) {
        // Frames still being encoded go out before the streams end.
        self.encoder.finish();
        self.flush_shm();
        self.shm = None;
        for s in &self.subs {
            s.slot.close();
        }
        self.subs.clear();
        self.budget.release(std::mem::take(&mut self.reserved));
        tracing::info!("scene stopped");
    }

    fn until_next_step(&self) -> Duration {
        let target = self.target_time();
        let ahead = (self.world.solver().time() - target).max(0.0) / self.factor;
        Duration::from_secs_f64(ahead.min(TURN.as_secs_f64()))
    }

    fn target_time(&self) -> f64 {
        self.anchor.1 + self.anchor.0.elapsed().as_secs_f64() * self.factor
    }

    /// Steps towards the wall-clock target for at most one turn.
    fn real_time(&mut self) {
        let started = Instant::now();
        let target = self.target_time();
        while self.world.solver().time() < target && started.elapsed() < TURN {
            if let Err(e) = self.step_once(f64::INFINITY) {
                tracing::warn!(%e, "step failed; the scene is paused");
                self.error = e.to_string();
                self.mode = Mode::Paused;
                return;
            }
            // A command waiting gets its turn after this step, not after the turn: a MoveObject
            // waits at most one step.
            if let Ok(c) = self.rx.try_recv() {
                self.pending = Some(c);
                break;
            }
        }
        // More than a quarter second (of wall time) behind: give up the backlog.
        let behind = target - self.world.solver().time();
        if behind > 0.25 * self.factor {
            self.lag_dropped += behind;
            self.anchor = (Instant::now(), self.world.solver().time());
        }
    }

    /// One step towards `until`, then the frames that fell due.
    fn step_once(&mut self, until: f64) -> Result<(), StepError> {
        let started = Instant::now();
        self.world.solver_mut().step_toward(until)?;
        let now = Instant::now();
        self.step_wall += now - started;
        let steps = self.world.stats().steps;
        self.recent.push_back((now, steps));
        while self.recent.front().is_some_and(|(t, _)| now.duration_since(*t) > Duration::from_secs(1)) {
            self.recent.pop_front();
        }
        self.publish();
        Ok(())
    }

    /// The frames that fell due: streams' and the shared-memory path's. Nothing is rastered
    /// for a path that is off.
    fn publish(&mut self) {
        if !self.subs.is_empty() {
            let time = self.world.solver().time();
            let solver = self.world.solver_mut();
            self.encoder.publish_due(&mut self.subs, time, |spec| solver.raster_later(spec));
        }
        self.publish_shm();
    }

    /// The shared-memory frame, if one is due: rastered straight into the loaned sample, or,
    /// where the raster is a device read-back, sent after the next step (or when the worker
    /// next looks at its queue) so the read-back never stalls the steps.
    fn publish_shm(&mut self) {
        self.flush_shm();
        let time = self.world.solver().time();
        let Some(shm) = self.shm.as_mut().filter(|p| p.is_due(time)) else { return };
        let outlines: Vec<ObjectOutline> =
            self.world.object_outlines(OUTLINE_VERTICES).iter().map(|(id, pts)| ObjectOutline::new(*id, pts)).collect();
        let solver = self.world.solver_mut();
        if solver.defers_raster() {
            let header = shm.claim(time, outlines.len());
            let field = solver.raster_later(shm.spec());
            self.shm_pending = Some(PendingFrame { header, field, outlines });
        } else if let Err(e) = shm.publish(time, |spec, out| solver.raster_into(spec, out), &outlines) {
            tracing::debug!(%e, "shared-memory frame not sent");
        }
    }

    /// Sends the frame whose read-back was in flight, if there is one.
    fn flush_shm(&mut self) {
        let (Some(p), Some(shm)) = (self.shm_pending.take(), self.shm.as_mut()) else { return };
        if let Err(e) = shm.send(p.header, |_, out| p.field.wait_into(out), &p.outlines) {
            tracing::debug!(%e, "shared-memory frame not sent");
        }
    }

    fn update_summary(&self) {
        let mut s = self.summary.lock().expect("summary lock");
        s.mode = self.mode;
        s.time = self.world.solver().time();
        s.particles = self.reserved;
    }

    fn handle(&mut self, command: Command) {
        match command {
            Command::Spawn(body, reply) => {
                // Particles that left through open boundaries give their budget back first.
                let live = self.world.solver().diagnostics().particles as u64;
                if live < self.reserved {
                    self.budget.release(self.reserved - live);
                    self.reserved = live;
                }
                let r = self.world.spawn_body(body).map_err(world_status).and_then(|(id, added)| {
                    let added = added as u64;
                    match self.budget.reserve(added) {
                        Ok(()) => {
                            self.reserved += added;
                            Ok((id, added))
                        }
                        Err(status) => {
                            // Over the daemon's limit: undo exactly.
                            self.world.remove_body(id).map_err(world_status)?;
                            Err(status)
                        }
                    }
                });
                let _ = reply.send(r);
            }
            Command::RemoveBody(id, reply) => {
                let r = self.world.remove_body(id).map_err(world_status).map(|n| {
                    let n = n as u64;
                    self.budget.release(n.min(self.reserved));
                    self.reserved -= n.min(self.reserved);
                    n
                });
                let _ = reply.send(r);
            }
            Command::AddObject(spec, reply) => {
                let _ = reply.send(self.world.add_object(spec).map_err(world_status));
            }
            Command::RemoveObject(id, reply) => {
                let _ = reply.send(self.world.remove_object(id).map_err(world_status));
            }
            Command::Move(id, motion, reply) => {
                let r = self.world.move_object(id, motion).map_err(world_status).map(|()| self.world.solver().time());
                let _ = reply.send(r);
            }
            Command::Control(mode, factor, reply) => {
                if let Some(f) = factor {
                    self.factor = f;
                }
                if let Some(m) = mode {
                    if m == Mode::RealTime {
                        self.error.clear();
                    }
                    self.mode = m;
                }
                self.anchor = (Instant::now(), self.world.solver().time());
                let _ = reply.send(Ok((self.mode, self.factor, self.world.solver().time())));
            }
            Command::Step(amount, reply) => {
                let _ = reply.send(self.step_request(amount));
            }
            Command::Subscribe(spec, reply) => {
                let slot = Arc::new(Slot::default());
                let time = self.world.solver().time();
                // The first frame at once (a late joiner needs no other), then on the rate's grid.
                let mut first = [Subscription { spec, slot: slot.clone(), sequence: 0, due: time }];
                let solver = self.world.solver_mut();
                self.encoder.publish_due(&mut first, time, |spec| solver.raster_later(spec));
                let [mut sub] = first;
                sub.due = next_due(time, spec.rate);
                self.subs.push(sub);
                let _ = reply.send(Ok(slot));
            }
            Command::Sample(points, reply) => {
                let time = self.world.solver().time();
                let r = self.world.solver_mut().sample(&points).map(|s| (time, s)).map_err(step_status);
                let _ = reply.send(r);
            }
            Command::Info(reply) => {
                let _ = reply.send(Ok(self.info()));
            }
            Command::Stats(reply) => {
                let _ = reply.send(Ok(self.stats()));
            }
            Command::EnableShm(spec, rate, reply) => {
                // The old publisher goes first (a service has one publisher place), its last
                // frame sent.
                self.flush_shm();
                self.shm = None;
                let r = HeightPublisher::open(&self.shm_settings, &self.id, spec, rate).map(|p| {
                    let response = shm_response(&p);
                    self.shm = Some(p);
                    self.publish_shm();
                    response
                });
                let _ = reply.send(r.map_err(|e| Status::internal(e.to_string())));
            }
            Command::DisableShm(reply) => {
                self.flush_shm();
                let _ = reply.send(Ok(self.shm.take().is_some()));
            }
            Command::Shutdown => unreachable!("handled by the loop"),
        }
    }

    fn step_request(&mut self, amount: Amount) -> Result<pb::StepResponse, Status> {
        if self.mode == Mode::RealTime {
            return Err(Status::failed_precondition(
                "Step: the scene runs in real time; switch it to lock-step or pause it with Control first",
            ));
        }
        let before = self.world.stats().steps;
        let result = match amount {
            Amount::Steps(n) => (0..n).try_for_each(|_| self.step_once(f64::INFINITY)),
            Amount::Seconds(s) => {
                let until = self.requested.max(self.world.solver().time()) + s;
                self.requested = until;
                let mut r = Ok(());
                let mut taken = 0u64;
                while r.is_ok() && self.world.solver().time() < until - 5e-10 {
                    r = self.step_once(until);
                    taken += 1;
                    // Steps so small that a request would take unboundedly many: refuse, the
                    // state stays as far as it got (a step of no time is StepError::Stalled).
                    if r.is_ok() && taken >= MAX_STEP_STEPS {
                        return Err(Status::failed_precondition(format!(
                            "Step: stopped at t = {} s after {taken} steps; more than {MAX_STEP_STEPS} steps \
                             would be needed",
                            self.world.solver().time()
                        )));
                    }
                }
                r
            }
        };
        // The last frame is out when the Step returns, read-back or not.
        self.flush_shm();
        result.map_err(step_status)?;
        if let Amount::Steps(_) = amount {
            self.requested = self.world.solver().time();
        }
        let total = self.world.stats().steps;
        Ok(pb::StepResponse { time: self.world.solver().time(), steps: total - before, total_steps: total })
    }

    fn info(&self) -> pb::SceneInfo {
        use super::convert::{body_message, domain_message, object_message, pose_message};
        let scene = self.world.scene();
        let water = self
            .world
            .bodies()
            .iter()
            .map(|b| pb::IdentifiedBody { body_id: b.id, body: Some(body_message(&b.spec)) })
            .collect();
        let objects = self
            .world
            .objects()
            .map(|(id, spec)| pb::IdentifiedObject {
                object_id: id,
                spec: Some(object_message(spec)),
                pose: self.world.object_motion(id).ok().map(|m| pose_message(&m)),
            })
            .collect();
        pb::SceneInfo {
            summary: Some(summary_message(&self.summary.lock().expect("summary lock"))),
            domain: Some(domain_message(scene)),
            water,
            objects,
            real_time_factor: self.factor,
            toml: scene.to_toml(),
        }
    }

    fn stats(&self) -> pb::SceneStats {
        let s: StepStats = self.world.stats();
        let solver = self.world.solver();
        let d = solver.diagnostics();
        let backend = solver.backend();
        let c = &self.encoder.counters;
        let (due, dropped) = (c.due.load(Ordering::Relaxed), c.dropped.load(Ordering::Relaxed));
        let rate = match (self.recent.front(), self.recent.back()) {
            (Some(a), Some(b)) if b.0 > a.0 => (b.1 - a.1) as f64 / (b.0 - a.0).as_secs_f64(),
            _ => 0.0,
        };
        pb::SceneStats {
            scene_id: self.id.clone(),
            particles: d.particles as u64,
            steps: s.steps,
            time: solver.time(),
            backend: backend.backend.to_string(),
            adapter: backend.adapter,
            passes: s
                .passes()
                .into_iter()
                .map(|p| pb::PassStats { name: p.name.to_string(), runs: p.runs, seconds: p.seconds })
                .collect(),
            step_seconds: self.step_wall.as_secs_f64(),
            steps_per_second: rate,
            frames_sent: due.saturating_sub(dropped),
            frames_dropped: dropped,
            streams: self.subs.iter().filter(|s| !s.abandoned()).count() as u64,
            volume: d.volume,
            outflow_volume: d.outflow_volume,
            dt_min: s.dt_min,
            dt_max: s.dt_max,
            lag_dropped: self.lag_dropped,
            error: self.error.clone(),
            mode: self.mode.message() as i32,
            shared_memory_service: self.shm.as_ref().map_or(String::new(), |p| p.service_name().to_string()),
            shared_memory_frames: self.shm.as_ref().map_or(0, |p| p.sent),
            shared_memory_failed: self.shm.as_ref().map_or(0, |p| p.failed),
            shared_memory_subscribers: self.shm.as_ref().map_or(0, |p| p.subscribers() as u64),
        }
    }
}

impl Drop for Worker {
    /// Should the worker thread panic (a bug, never input: requests are checked before they
    /// reach it), its streams still end and its particles go back to the daemon's budget.
    fn drop(&mut self) {
        if !self.subs.is_empty() || self.reserved > 0 {
            self.finish();
        }
    }
}

/// A claimed shared-memory frame waiting for its field.
#[derive(Debug)]
struct PendingFrame {
    header: FrameHeader,
    field: LaterField,
    outlines: Vec<ObjectOutline>,
}

/// What `EnableSharedMemory` answers for an open publisher.
pub fn shm_response(p: &HeightPublisher) -> pb::EnableSharedMemoryResponse {
    let spec = p.spec();
    pb::EnableSharedMemoryResponse {
        service_name: p.service_name().to_string(),
        objects_service_name: p.objects_service_name().to_string(),
        origin: Some(pb::Vec2 { x: spec.origin.x, y: spec.origin.y }),
        cell: spec.cell,
        nx: spec.nx as u32,
        ny: spec.ny as u32,
        shared_memory_bytes: p.shared_memory_bytes(),
    }
}

/// The wire form of a summary.
pub fn summary_message(s: &Summary) -> pb::SceneSummary {
    pb::SceneSummary {
        scene_id: s.id.clone(),
        name: s.name.clone(),
        mode: s.mode.message() as i32,
        time: s.time,
        particles: s.particles,
    }
}
