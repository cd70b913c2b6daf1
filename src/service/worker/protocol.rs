//! The command protocol between the gRPC edge and a scene worker: what a handler can ask,
//! and the domain types the worker answers with (the edge converts them to wire messages).

use std::sync::Arc;

use glam::DVec2;
use tokio::sync::oneshot;

use super::report::{SceneInfo, SceneStats};
use super::shm::ShmOpened;
use crate::field::{PointSample, RasterSpec};
use crate::scene::{ObjectSpec, Shape, TerrainKeys, WaterBody};
use crate::service::budget::Held;
use crate::service::error::ServiceError;
use crate::service::frames::{FrameSpec, ObjectFrame, Slot};
use crate::service::request::Amount;
use crate::solver::ObjectMotion;
use crate::sph::Particles;
use crate::world::TerrainEdit;

/// A reply to a handler.
pub type Reply<T> = oneshot::Sender<Result<T, ServiceError>>;

/// How a scene advances: the mode a snapshot saves.
pub use crate::snapshot::RunMode as Mode;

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
    /// Whether the scene paused itself on a failure (a refused or diverged step, a device
    /// that failed): what its health reports.
    pub failed: bool,
}

/// What a `Step` did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stepped {
    /// Simulated time reached, s.
    pub time: f64,
    /// Steps this request took.
    pub steps: u64,
    /// Steps since the scene was created.
    pub total_steps: u64,
}

/// What `Control` left the scene at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Controlled {
    /// Run mode.
    pub mode: Mode,
    /// Real-time factor.
    pub factor: f64,
    /// Simulated time, s.
    pub time: f64,
}

/// An `EditTerrain`, checked.
#[derive(Debug, Clone)]
pub struct TerrainEditing {
    /// Where.
    pub shape: Shape,
    /// What.
    pub edit: TerrainEdit,
    /// By (or to) how much, m.
    pub amount: f64,
    /// Cell size of a heightmap made for a scene without one, m (0: the particle spacing).
    pub cell: f64,
}

/// Requests to a scene worker.
#[derive(Debug)]
pub enum Command {
    /// Add water seeded off the worker's thread, with an estimate of its particles held in
    /// the daemon's budget; replies with the body's id and its particles.
    Spawn(Box<WaterBody>, Particles, Held, Reply<(u64, u64)>),
    /// Remove a body's particles.
    RemoveBody(u64, Reply<u64>),
    /// Add an object.
    AddObject(ObjectSpec, Reply<u64>),
    /// Remove an object.
    RemoveObject(u64, Reply<()>),
    /// Set an object's pose; replies with the time it took effect at.
    Move(u64, ObjectMotion, Reply<f64>),
    /// Apply an impulse (N·s) to a dynamic object at a world point (default its centroid);
    /// replies with the time it took effect at and the object's motion after it.
    Impulse(u64, DVec2, Option<DVec2>, Reply<(f64, ObjectMotion)>),
    /// Change mode and factor.
    Control(Option<Mode>, Option<f64>, Reply<Controlled>),
    /// Advance a lock-step or paused scene (the amount was checked).
    Step(Amount, Reply<Stepped>),
    /// Open a height-field stream.
    Subscribe(FrameSpec, Reply<Arc<Slot>>),
    /// Open an object stream at a rate (checked), in frames per simulated second.
    SubscribeObjects(f64, Reply<Arc<Slot<ObjectFrame>>>),
    /// Heights and velocities at points (checked to be inside the domain).
    Sample(Vec<DVec2>, Reply<(f64, Vec<PointSample>)>),
    /// The scene's description.
    Info(Reply<SceneInfo>),
    /// Counters.
    Stats(Reply<SceneStats>),
    /// Turn the shared-memory path on (or change it): cells and frames per simulated second.
    EnableShm(RasterSpec, f64, Reply<ShmOpened>),
    /// Turn the shared-memory path off; replies whether it was on.
    DisableShm(Reply<bool>),
    /// Replace the bed; replies with the time and the heightmap's cells.
    SetTerrain(Box<TerrainKeys>, Reply<(f64, u64)>),
    /// Edit the bed inside a shape; replies with the time and the heightmap's cells.
    EditTerrain(Box<TerrainEditing>, Reply<(f64, u64)>),
    /// The world's whole state with the worker's run state (name, mode, factor, the Step
    /// grid), for `SaveScene` and autosave.
    Save(Reply<Box<crate::snapshot::Snapshot>>),
    /// Stop: streams end, the thread exits.
    Shutdown,
}
