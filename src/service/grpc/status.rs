//! The one place a domain error becomes a gRPC status code.
//!
//! - INVALID_ARGUMENT: a field is missing or has a bad value (the message names it), a
//!   snapshot is damaged or does not fit its scene.
//! - RESOURCE_EXHAUSTED: a configured limit would be passed (a `Step` ran past
//!   `limits.max_step_seconds`), or a scene's queue is full.
//! - ABORTED: a `Step` stopped because its scene was deleted or the daemon is shutting down.
//! - CANCELLED: a `Step` stopped because its caller went away (nobody reads this one).
//! - NOT_FOUND: no such scene, body or object.
//! - FAILED_PRECONDITION: the request does not fit the scene's state or the daemon's config
//!   (`Step` in real time, a refused unstable step, shared memory off, no GPU, a snapshot of a
//!   newer format version).
//! - UNAVAILABLE: a new scene while the daemon drains at shutdown (another instance can take it).
//! - INTERNAL: the daemon or its device failed (a GPU read-back, a thread that would not start).

use tonic::{Code, Status};

use crate::scene::SceneError;
use crate::service::error::{Halt, ServiceError};
use crate::snapshot::SnapshotError;
use crate::solver::{SolverError, StepError};
use crate::world::WorldError;

/// Most bytes of a status message: errors quote client values short (`error::quoted`), but a
/// parser's message may quote a whole value (an unknown variant of 4 MB), and grpc-core clients
/// refuse metadata past a few kilobytes, reporting their own RESOURCE_EXHAUSTED instead.
pub const MAX_MESSAGE_BYTES: usize = 1024;

impl From<ServiceError> for Status {
    fn from(e: ServiceError) -> Status {
        Status::new(code(&e), bounded(e.to_string()))
    }
}

/// `message` cut at [`MAX_MESSAGE_BYTES`] (on a character boundary), saying how long it was.
fn bounded(mut message: String) -> String {
    if message.len() > MAX_MESSAGE_BYTES {
        let mut end = MAX_MESSAGE_BYTES;
        while !message.is_char_boundary(end) {
            end -= 1;
        }
        let len = message.len();
        message.truncate(end);
        message.push_str(&format!("… ({len} bytes)"));
    }
    message
}

fn code(e: &ServiceError) -> Code {
    use ServiceError as E;
    match e {
        E::BadRequest { .. } => Code::InvalidArgument,
        E::Scene(s) => scene_code(s),
        E::Snapshot(s) => snapshot_code(s),
        E::Limit(_) | E::QueueFull(_) => Code::ResourceExhausted,
        E::NoScene(_) | E::Deleted(_) => Code::NotFound,
        E::World(w) => world_code(w),
        E::Step(s) => step_code(s),
        E::RealTimeStep | E::TooManySteps { .. } | E::ShmOff { .. } | E::NoGpu(_) => Code::FailedPrecondition,
        E::StepStopped { why, .. } => match why {
            Halt::Stopping => Code::Aborted,
            Halt::CallerGone => Code::Cancelled,
            Halt::TooLong(_) => Code::ResourceExhausted,
        },
        E::Draining => Code::Unavailable,
        E::Stopped(_) | E::Device(_) | E::Shm(_) | E::Internal { .. } => Code::Internal,
    }
}

fn scene_code(e: &SceneError) -> Code {
    match e {
        SceneError::TooManyParticles { .. } | SceneError::TooManyVirtualParticles { .. } => Code::ResourceExhausted,
        _ => Code::InvalidArgument,
    }
}

fn world_code(e: &WorldError) -> Code {
    match e {
        WorldError::Scene(s) => scene_code(s),
        WorldError::OutOfIds { .. } => Code::ResourceExhausted,
        WorldError::Solver(
            SolverError::BadMotion(_)
            | SolverError::Scene(_)
            | SolverError::BadImpulse { .. }
            | SolverError::TooFast { .. },
        ) => Code::InvalidArgument,
        WorldError::Solver(SolverError::Kinematic { .. }) => Code::FailedPrecondition,
        WorldError::Solver(SolverError::Device(_)) => Code::Internal,
        WorldError::UnknownBody(_) | WorldError::UnknownObject(_) | WorldError::Solver(_) => Code::NotFound,
        WorldError::Step(s) => step_code(s),
        WorldError::Backend(_) => Code::FailedPrecondition,
        WorldError::Snapshot(s) => snapshot_code(s),
    }
}

fn snapshot_code(e: &SnapshotError) -> Code {
    match e {
        SnapshotError::TooLarge { .. } => Code::ResourceExhausted,
        SnapshotError::NewerVersion { .. } => Code::FailedPrecondition,
        SnapshotError::Scene(s) => scene_code(s),
        SnapshotError::NotASnapshot | SnapshotError::Corrupt(_) | SnapshotError::Invalid { .. } => {
            Code::InvalidArgument
        }
    }
}

fn step_code(e: &StepError) -> Code {
    match e {
        StepError::Unstable { .. } | StepError::Stalled { .. } => Code::FailedPrecondition,
        StepError::Device(_) | StepError::NonFinite { .. } => Code::Internal,
    }
}
