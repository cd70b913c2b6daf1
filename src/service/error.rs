//! What can go wrong serving a request, as domain errors: the registry and the scene workers
//! answer with these, and the gRPC edge maps each to a status code in one place
//! (`grpc::status`).

use super::budget::LimitError;
use super::request::MAX_STEP_STEPS;
use crate::scene::SceneError;
use crate::shm::ShmError;
use crate::solver::{BackendError, DeviceError, StepError};
use crate::world::WorldError;

/// Why a request failed. Every message names what was wrong: the request field, the limit's
/// config key, or the scene.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    /// A request field is missing or has a bad value.
    #[error("{field}: {reason}")]
    BadRequest {
        /// The field, as the API spells it (`points[3]`, `region.min`).
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A scene, body or object is not acceptable (the message names the key).
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// A `CreateScene` snapshot is refused.
    #[error("snapshot: {0}")]
    Snapshot(#[from] crate::snapshot::SnapshotError),
    /// A configured limit would be passed.
    #[error(transparent)]
    Limit(#[from] LimitError),
    /// No scene with this id (the id as asked for, [`quoted`]).
    #[error("scene_id: no scene {0}")]
    NoScene(String),
    /// The scene was deleted while the request was on its way.
    #[error("scene {0} was deleted")]
    Deleted(String),
    /// The scene has more commands waiting than `limits.command_queue`.
    #[error("scene {0}: its command queue is full (limits.command_queue); slow down")]
    QueueFull(String),
    /// The scene's worker stopped before it answered.
    #[error("scene {0} stopped before replying")]
    Stopped(String),
    /// Editing or reading the world failed.
    #[error(transparent)]
    World(#[from] WorldError),
    /// Stepping failed.
    #[error(transparent)]
    Step(#[from] StepError),
    /// The device did not hand back what was asked (the scene is paused with the reason).
    #[error(transparent)]
    Device(#[from] DeviceError),
    /// `Step` was sent to a scene running in real time.
    #[error("Step: the scene runs in real time; switch it to lock-step or pause it with Control first")]
    RealTimeStep,
    /// A `Step { seconds }` would need more steps than one request may take.
    #[error("Step: stopped at t = {time} s after {steps} steps; more than {MAX_STEP_STEPS} steps would be needed")]
    TooManySteps {
        /// Simulated time reached.
        time: f64,
        /// Steps taken.
        steps: u64,
    },
    /// A `Step` stopped between two steps before it was done; the scene keeps what it
    /// simulated.
    #[error("Step: stopped at t = {time} s after {steps} steps: {why}")]
    StepStopped {
        /// Why it stopped.
        why: Halt,
        /// Simulated time reached.
        time: f64,
        /// Steps taken.
        steps: u64,
    },
    /// The daemon's config turns the shared-memory path off.
    #[error("{prefix}shared memory is off in this daemon's config (shm.enabled)")]
    ShmOff {
        /// The field that asked for it, with its separator (`output.shared_memory: `), or empty.
        prefix: &'static str,
    },
    /// The shared-memory service could not be opened.
    #[error(transparent)]
    Shm(#[from] ShmError),
    /// The scene asked for the GPU backend and there is none.
    #[error("backend \"gpu\": {0}")]
    NoGpu(BackendError),
    /// The daemon is shutting down and takes no new scenes.
    #[error(
        "the daemon is shutting down (draining): its scenes are saved and stopped; go on with them on another instance"
    )]
    Draining,
    /// A thread or task the daemon needed could not start or failed.
    #[error("{what} failed: {reason}")]
    Internal {
        /// What was being started or run.
        what: &'static str,
        /// Why it failed.
        reason: String,
    },
}

/// Why a `Step` stopped before it was done.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum Halt {
    /// `DeleteScene` or the daemon's shutdown is waiting for the scene's thread.
    #[error("the scene was deleted or the daemon is shutting down")]
    Stopping,
    /// Nobody waits for the answer: the caller cancelled or its deadline passed.
    #[error("the caller cancelled or its deadline passed")]
    CallerGone,
    /// It ran longer than `limits.max_step_seconds` of wall time.
    #[error("it ran past limits.max_step_seconds = {0} s of wall time; ask for less per Step")]
    TooLong(f64),
}

/// Most bytes of a client's value an error message quotes: a status message must stay small
/// enough for every client (grpc-core refuses metadata past a few kilobytes, and would report a
/// 16 KB id as its own RESOURCE_EXHAUSTED instead of our NOT_FOUND).
pub const QUOTE_BYTES: usize = 64;

/// `value` quoted for an error message, cut at [`QUOTE_BYTES`] (on a character boundary) with
/// the length it had.
pub fn quoted(value: &str) -> String {
    if value.len() <= QUOTE_BYTES {
        return format!("{value:?}");
    }
    let mut end = QUOTE_BYTES;
    while !value.is_char_boundary(end) {
        end -= 1;
    }
    format!("{:?}… ({} bytes)", &value[..end], value.len())
}

impl ServiceError {
    /// No scene called `id`.
    pub fn no_scene(id: &str) -> ServiceError {
        ServiceError::NoScene(quoted(id))
    }

    /// A bad value of the request field `field`.
    pub fn bad(field: impl Into<String>, reason: impl std::fmt::Display) -> ServiceError {
        ServiceError::BadRequest { field: field.into(), reason: reason.to_string() }
    }
}
