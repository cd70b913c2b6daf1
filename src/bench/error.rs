//! Why a benchmark did not finish. One enum for every `swp bench …`: they fail in the same
//! few ways (an argument, a scene, a backend, a step, a file, the daemon they talk to), and
//! [`IsInput`] sorts each way into the caller's fault or the machine's.

use std::path::{Path, PathBuf};

use super::accuracy::{AccuracyError, ReferenceError};
use crate::field::codec::CodecError;
use crate::input::{ArgError, IsInput};
use crate::scene::SceneError;
use crate::service::ServeError;
use crate::shm::ShmError;
use crate::solver::{BackendError, DeviceError, StepError};

/// A benchmark's failure.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// An argument is out of range (it names the flag).
    #[error(transparent)]
    Arg(#[from] ArgError),
    /// A benchmark scene is refused (the knobs given make an invalid scene).
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// No solver for the backend asked for.
    #[error(transparent)]
    Backend(#[from] BackendError),
    /// A step failed.
    #[error(transparent)]
    Step(#[from] StepError),
    /// The device did not hand back a result (a GPU read-back failed).
    #[error(transparent)]
    Device(#[from] DeviceError),
    /// A run of the accuracy study failed (it names the case).
    #[error(transparent)]
    Accuracy(#[from] AccuracyError),
    /// The reference runs given to the accuracy study do not read.
    #[error("--reference")]
    Reference(#[from] ReferenceError),
    /// A file or folder could not be written.
    #[error("{what} {path}")]
    Io {
        /// What was being done (`"writing"`, `"creating"`).
        what: &'static str,
        /// The file or folder.
        path: PathBuf,
        /// Why it failed.
        #[source]
        source: std::io::Error,
    },
    /// Shared memory failed.
    #[error(transparent)]
    Shm(#[from] ShmError),
    /// A frame did not encode or decode.
    #[error(transparent)]
    Codec(#[from] CodecError),
    /// The daemon on loopback did not start or stop cleanly.
    #[error("the daemon under test")]
    Serve(#[from] ServeError),
    /// The connection to the daemon failed.
    #[error("connecting to the daemon under test")]
    Transport(#[from] tonic::transport::Error),
    /// A call to the daemon failed.
    #[error("a call to the daemon under test")]
    Rpc(#[from] tonic::Status),
    /// A task of the benchmark panicked or was cancelled.
    #[error("a benchmark task")]
    Task(#[from] tokio::task::JoinError),
    /// A runtime for the daemon or the load could not start.
    #[error("starting a runtime")]
    Runtime(#[source] std::io::Error),
    /// One transport at one frame size of `swp bench shm` failed.
    #[error("{path:?} at {size}²")]
    OnPath {
        /// The transport.
        path: super::shm::Path,
        /// Cells along a side.
        size: usize,
        /// Why.
        #[source]
        source: Box<BenchError>,
    },
}

impl BenchError {
    /// An I/O error while `what`-ing `path`, for `map_err`.
    pub fn io(what: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> BenchError {
        let path = path.to_path_buf();
        move |source| BenchError::Io { what, path, source }
    }
}

impl IsInput for BenchError {
    fn is_input(&self) -> bool {
        match self {
            BenchError::Arg(_) | BenchError::Scene(_) | BenchError::Reference(_) => true,
            BenchError::Backend(e) => e.is_input(),
            BenchError::Step(e) => e.is_input(),
            BenchError::Accuracy(e) => e.is_input(),
            BenchError::OnPath { source, .. } => source.is_input(),
            _ => false,
        }
    }
}
