//! What `GetScene` and `GetStats` report, as domain types the gRPC edge converts.

use std::sync::atomic::Ordering;

use super::{Mode, Summary, Worker};
use crate::scene::{ObjectSpec, Scene, WaterBody};
use crate::solver::objects::Load;
use crate::solver::{DeviceError, ObjectMotion, PassStat};

pub use super::shm::ShmStats;

/// A scene's description.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneInfo {
    /// Id, name, mode, time, particles.
    pub summary: Summary,
    /// The scene as it stands (bodies and objects as spawned).
    pub scene: Scene,
    /// Water bodies by id.
    pub water: Vec<(u64, WaterBody)>,
    /// Objects by id, with their current pose and the water's load on them.
    pub objects: Vec<(u64, ObjectSpec, Option<ObjectMotion>, Option<Load>)>,
    /// The real-time factor.
    pub real_time_factor: f64,
}

/// A scene's counters.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneStats {
    /// Scene id.
    pub scene_id: String,
    /// Water particles.
    pub particles: u64,
    /// Steps taken.
    pub steps: u64,
    /// Simulated time, s.
    pub time: f64,
    /// Backend name.
    pub backend: String,
    /// Device description.
    pub adapter: String,
    /// Kind of device ([`crate::solver::BackendInfo::adapter_type`]).
    pub adapter_type: String,
    /// Each pass that ran: runs and seconds.
    pub passes: Vec<PassStat>,
    /// Wall time spent stepping, s.
    pub step_seconds: f64,
    /// Steps per wall second over the last second of stepping.
    pub steps_per_second: f64,
    /// Stream frames sent.
    pub frames_sent: u64,
    /// Stream frames dropped.
    pub frames_dropped: u64,
    /// Streams open.
    pub streams: u64,
    /// Water volume, m³.
    pub volume: f64,
    /// Volume gone through open boundaries, m³.
    pub outflow_volume: f64,
    /// Smallest step, s.
    pub dt_min: f64,
    /// Largest step, s.
    pub dt_max: f64,
    /// Simulated seconds given up because stepping fell behind real time.
    pub lag_dropped: f64,
    /// How far simulated time is behind the clock's target now, s (0 unless in real time).
    pub lag: f64,
    /// Why the scene was paused, if it was by a failure.
    pub error: String,
    /// Run mode.
    pub mode: Mode,
    /// The shared-memory path, while on.
    pub shm: Option<ShmStats>,
}

impl Worker {
    /// The scene's description; the objects' loads are evaluated for it (a device that fails
    /// to read back leaves them out rather than failing the description).
    pub(super) fn info(&mut self) -> SceneInfo {
        let loads = self.world.solver_mut().object_loads().unwrap_or_default();
        let world = &self.world;
        let objects = world
            .objects()
            .enumerate()
            .map(|(k, (id, spec))| (id, spec.clone(), world.object_motion(id).ok(), loads.get(k).copied()));
        SceneInfo {
            summary: self.summary.lock().expect("summary lock").clone(),
            scene: world.scene().clone(),
            water: world.bodies().iter().map(|b| (b.id, b.spec.clone())).collect(),
            objects: objects.collect(),
            real_time_factor: self.factor,
        }
    }

    pub(super) fn stats(&self) -> Result<SceneStats, DeviceError> {
        let s = self.world.stats();
        let solver = self.world.solver();
        let d = solver.diagnostics()?;
        let backend = solver.backend();
        let c = &self.encoder.counters;
        let (due, dropped) = (c.due.load(Ordering::Relaxed), c.dropped.load(Ordering::Relaxed));
        let rate = match (self.recent.front(), self.recent.back()) {
            (Some(a), Some(b)) if b.0 > a.0 => (b.1 - a.1) as f64 / (b.0 - a.0).as_secs_f64(),
            _ => 0.0,
        };
        Ok(SceneStats {
            scene_id: self.id.clone(),
            particles: d.particles as u64,
            steps: s.steps,
            time: solver.time(),
            backend: backend.backend.to_string(),
            adapter: backend.adapter,
            adapter_type: backend.adapter_type.to_string(),
            passes: s.passes(),
            step_seconds: self.step_wall.as_secs_f64(),
            steps_per_second: rate,
            frames_sent: due.saturating_sub(dropped),
            frames_dropped: dropped,
            streams: (self.subs.iter().filter(|s| !s.abandoned()).count()
                + self.object_subs.iter().filter(|s| !s.abandoned()).count()) as u64,
            volume: d.volume,
            outflow_volume: d.outflow_volume,
            dt_min: s.dt_min,
            dt_max: s.dt_max,
            lag_dropped: self.lag_dropped,
            lag: match self.mode {
                Mode::RealTime => (self.target_time() - solver.time()).max(0.0),
                Mode::Paused | Mode::LockStep => 0.0,
            },
            error: self.error.clone(),
            mode: self.mode,
            shm: self.shm.stats(),
        })
    }
}
