//! The scene worker: one OS thread per scene owns its [`World`] and does everything that
//! touches it — steps, edits, rasters, encodes — in the order commands arrive.
//!
//! Handlers never touch a solver: they send a [`Command`] with a oneshot reply and await it.
//! In real time the worker steps to `anchor_time + elapsed · factor` on the [`Clock`] it was
//! handed, handing the commands that arrived a turn at least every [`TURN`]; when it cannot
//! keep up it gives up the backlog (counted as `lag_dropped`) instead of spiralling. Paused
//! and lock-step scenes block on the command queue and cost nothing (with the shared-memory
//! path on, they wake every [`TEND_EVERY`] to connect new renderers).
//!
//! This file is the loop; [`protocol`] is what a handler can ask, [`commands`] answers each
//! command, [`shm`] is the shared-memory frame path and [`report`] what `GetScene` and
//! `GetStats` show.

mod commands;
mod protocol;
mod report;
mod shm;

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, TryRecvError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

pub use self::protocol::{Command, Controlled, Mode, Reply, Stepped, Summary, TerrainEditing};
pub use self::report::{SceneInfo, SceneStats, ShmStats};
pub use self::shm::ShmOpened;
use self::shm::ShmPath;
use super::budget::Budget;
use super::clock::Clock;
use super::error::ServiceError;
use super::frames::{self, Encoder, ObjectSubscription, Subscription};
use crate::field::RasterSpec;
use crate::shm::{ShmSettings, TEND_EVERY};
use crate::solver::{DeviceError, StepError};
use crate::world::World;

/// Longest the worker steps before it looks at its queue again.
const TURN: Duration = Duration::from_millis(20);

/// What a worker starts with besides its world.
#[derive(Debug)]
pub struct Setup {
    /// Its commands.
    pub rx: Receiver<Command>,
    /// How it starts.
    pub mode: Mode,
    /// Its real-time factor (1 for a new scene, a restored scene's own).
    pub factor: f64,
    /// Where `Step { seconds }` requests had taken a restored scene (its time for a new one).
    pub requested: Option<f64>,
    /// Where it keeps what `ListScenes` shows.
    pub summary: Arc<Mutex<Summary>>,
    /// The daemon's particle budget, of which `reserved` is this scene's.
    pub budget: Arc<Budget>,
    /// Particles already reserved for the world.
    pub reserved: u64,
    /// Its frame encoder.
    pub encoder: Encoder,
    /// The daemon's shared-memory settings.
    pub shm: ShmSettings,
    /// The clock real time follows.
    pub clock: Arc<dyn Clock>,
    /// Set when the scene is deleted or the daemon shuts down: a `Step` stops at the next step
    /// and the worker winds down without answering what is still queued.
    pub stop: Arc<AtomicBool>,
    /// Wall time one `Step` may take (`limits.max_step_seconds`).
    pub max_step: Duration,
    /// Set when the daemon drains: a `Step` stops at its next step.
    pub draining: Arc<AtomicBool>,
    /// Water bodies and objects the scene may hold (`limits.max_bodies`).
    pub max_bodies: usize,
    /// Cells of the scene's heightmap (`limits.max_terrain_cells`).
    pub max_terrain_cells: usize,
    /// Whether the passes are timed (the config's `pass_times`).
    pub pass_times: bool,
}

/// One scene's thread.
pub struct Worker {
    id: String,
    world: World,
    rx: Receiver<Command>,
    clock: Arc<dyn Clock>,
    mode: Mode,
    factor: f64,
    /// Clock and simulated time when real time last (re)started.
    anchor: (Instant, f64),
    /// Where `Step { seconds }` requests have taken the scene, exactly: steps are f32 and
    /// land within 0.5 ns of a target, so targets are summed here rather than from the
    /// reached time, and a run of 1/60 s Steps stays on the 1/60 s grid frames are due on.
    requested: f64,
    subs: Vec<Subscription>,
    object_subs: Vec<ObjectSubscription>,
    encoder: Encoder,
    shm: ShmPath,
    lag_dropped: f64,
    /// Wall time spent stepping (measured, not scheduled: always the real clock).
    step_wall: Duration,
    /// (when, total steps) over the last wall second of stepping, for the step rate.
    recent: VecDeque<(Instant, u64)>,
    /// Why the scene was paused by a failure; empty otherwise.
    error: String,
    summary: Arc<Mutex<Summary>>,
    budget: Arc<Budget>,
    /// Particles this scene holds in the budget: water and objects' virtual particles.
    reserved: u64,
    /// A command that arrived while stepping in real time, handled next.
    pending: Option<Command>,
    stop: Arc<AtomicBool>,
    draining: Arc<AtomicBool>,
    max_step: Duration,
    max_bodies: usize,
    max_terrain_cells: usize,
}

impl std::fmt::Debug for Worker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Worker").field("id", &self.id).field("mode", &self.mode).finish_non_exhaustive()
    }
}

impl Worker {
    /// A worker for `world`.
    pub fn new(mut world: World, setup: Setup) -> Worker {
        let Setup {
            rx,
            mode,
            factor,
            requested,
            summary,
            budget,
            reserved,
            encoder,
            shm,
            clock,
            stop,
            max_step,
            draining,
            max_bodies,
            max_terrain_cells,
            pass_times,
        } = setup;
        world.time_passes(pass_times);
        let id = summary.lock().expect("summary lock").id.clone();
        let time = world.solver().time();
        Worker {
            id,
            world,
            rx,
            anchor: (clock.now(), time),
            clock,
            mode,
            factor,
            requested: requested.unwrap_or(time),
            subs: Vec::new(),
            object_subs: Vec::new(),
            encoder,
            shm: ShmPath::new(shm),
            lag_dropped: 0.0,
            step_wall: Duration::ZERO,
            recent: VecDeque::new(),
            error: String::new(),
            summary,
            budget,
            reserved,
            pending: None,
            stop,
            draining,
            max_step,
            max_bodies,
            max_terrain_cells,
        }
    }

    /// Whether the scene is being deleted or the daemon shut down.
    fn stopping(&self) -> bool {
        self.stop.load(Ordering::Acquire)
    }

    /// Turns the shared-memory path on: what `EnableSharedMemory` does, and what creation does
    /// for a scene whose `[output]` asks for it. A renderer sees the field at once (a paused
    /// scene's too).
    pub fn enable_shm(&mut self, spec: RasterSpec, rate: f64) -> Result<ShmOpened, ServiceError> {
        let opened = self.shm.open(&self.id, spec, rate)?;
        self.shm.publish_terrain(&mut self.world);
        self.shm.publish(&mut self.world).map_err(|e| self.device_failed(e))?;
        Ok(opened)
    }

    /// Runs until shut down or every sender is gone.
    pub fn run(mut self) {
        let span = tracing::info_span!("scene", id = %self.id);
        let _enter = span.enter();
        while !self.stopping() {
            let mut command = match self.pending.take() {
                Some(c) => Some(c),
                None => match self.next_command() {
                    Some(Ok(c)) => Some(c),
                    Some(Err(())) => break,
                    None => None,
                },
            };
            // Everything queued gets its turn before the next stretch of stepping.
            while let Some(c) = command.take() {
                if matches!(c, Command::Shutdown) || self.stopping() {
                    self.finish();
                    return;
                }
                self.handle(c);
                command = match self.rx.try_recv() {
                    Ok(c) => Some(c),
                    Err(TryRecvError::Empty) => None,
                    Err(TryRecvError::Disconnected) => Some(Command::Shutdown),
                };
            }
            if self.mode == Mode::RealTime {
                self.real_time();
            }
            self.subs.retain(|s| !s.abandoned());
            self.object_subs.retain(|s| !s.abandoned());
            if let Err(e) = self.shm.flush() {
                self.device_failed(e);
            }
            self.shm.tend();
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
            Mode::Paused | Mode::LockStep => self.shm.is_on().then_some(TEND_EVERY),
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
        let _ = self.shm.close();
        for s in &self.subs {
            s.slot.close();
        }
        for s in &self.object_subs {
            s.slot.close();
        }
        self.subs.clear();
        self.object_subs.clear();
        self.budget.release(std::mem::take(&mut self.reserved));
        tracing::info!("scene stopped");
    }

    fn until_next_step(&self) -> Duration {
        let target = self.target_time();
        let ahead = (self.world.solver().time() - target).max(0.0) / self.factor;
        Duration::from_secs_f64(ahead.min(TURN.as_secs_f64()))
    }

    fn target_time(&self) -> f64 {
        self.anchor.1 + (self.clock.now() - self.anchor.0).as_secs_f64() * self.factor
    }

    /// Real time starts again from now.
    fn reanchor(&mut self) {
        self.anchor = (self.clock.now(), self.world.solver().time());
    }

    /// Steps towards the clock's target for at most one turn.
    fn real_time(&mut self) {
        let started = self.clock.now();
        let target = self.target_time();
        while self.mode == Mode::RealTime && self.world.solver().time() < target && self.clock.now() - started < TURN {
            if let Err(e) = self.step_once(f64::INFINITY) {
                tracing::warn!(%e, "step failed; the scene is paused");
                self.pause(e.to_string());
                return;
            }
            // A command waiting gets its turn after this step, not after the turn: a MoveObject
            // waits at most one step.
            if let Ok(c) = self.rx.try_recv() {
                self.pending = Some(c);
                break;
            }
        }
        // More than a quarter second (of the clock's time) behind: give up the backlog.
        let behind = target - self.world.solver().time();
        if self.mode == Mode::RealTime && behind > 0.25 * self.factor {
            self.lag_dropped += behind;
            self.reanchor();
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
        self.publish()?;
        Ok(())
    }

    /// The frames that fell due: streams' and the shared-memory path's. Nothing is rastered
    /// for a path that is off. A stream frame the device failed to deliver (found by the
    /// encoder, a frame or two later) has ended its streams with the error; the next step
    /// reports it (the step itself stands), so a `Step` gets it and real time pauses.
    fn publish(&mut self) -> Result<(), StepError> {
        // A reader gone since the last step gets no raster: nothing is rastered nobody reads.
        self.subs.retain(|s| !s.abandoned());
        if !self.subs.is_empty() {
            let time = self.world.solver().time();
            let solver = self.world.solver_mut();
            self.encoder.publish_due(&mut self.subs, time, |spec| solver.raster_later(spec));
        }
        if let Some(e) = self.encoder.counters.take_failure() {
            return Err(e.into());
        }
        // Both paths publish whichever fails: an object read the device failed is no reason to
        // skip the renderers' frame.
        let objects = self.publish_objects();
        let shm = self.shm.publish(&mut self.world);
        objects?;
        Ok(shm?)
    }

    /// The object streams' frames that fell due, the states read once for all of them; counted
    /// with the height-field frames in the scene's frames sent and dropped.
    fn publish_objects(&mut self) -> Result<(), StepError> {
        self.object_subs.retain(|s| !s.abandoned());
        let time = self.world.solver().time();
        let world = &mut self.world;
        let (sent, dropped) = frames::publish_objects(&mut self.object_subs, &self.id, time, || world.objects_at())?;
        let c = &self.encoder.counters;
        c.due.fetch_add(sent, Ordering::Relaxed);
        c.dropped.fetch_add(dropped, Ordering::Relaxed);
        Ok(())
    }

    /// Pauses the scene with `reason`, which `GetStats` shows until real time is resumed.
    fn pause(&mut self, reason: String) {
        self.error = reason;
        self.mode = Mode::Paused;
    }

    /// A device that failed to hand back state pauses the scene (stepping on would build on
    /// state nobody can read) and becomes the request's error.
    fn device_failed(&mut self, e: DeviceError) -> ServiceError {
        tracing::error!(%e, "the device failed; the scene is paused");
        self.pause(e.to_string());
        ServiceError::Device(e)
    }

    fn update_summary(&self) {
        let mut s = self.summary.lock().expect("summary lock");
        s.mode = self.mode;
        s.time = self.world.solver().time();
        // Water particles, as listed: the reservation less the objects' virtual ones.
        s.particles = self.reserved.saturating_sub(self.world.virtual_particles() as u64);
        s.failed = !self.error.is_empty();
    }
}

impl Drop for Worker {
    /// Should the worker thread panic (a bug, never input: requests are checked before they
    /// reach it), its streams still end and its particles go back to the daemon's budget.
    fn drop(&mut self) {
        if !self.subs.is_empty() || !self.object_subs.is_empty() || self.reserved > 0 {
            self.finish();
        }
    }
}
