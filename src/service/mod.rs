//! `swpd`'s service: a registry of scenes, each run by its own worker thread, behind the
//! `swp.v1.Simulation` gRPC API (plus `grpc.health.v1` and server reflection, v1 and v1alpha).
//!
//! - [`config`]: `swpd.toml`; [`budget`]: the limits every scene shares; [`memory`]: what the
//!   limits let the daemon hold, in bytes; [`clock`]: the time real-time scenes follow;
//!   [`metrics`]: the Prometheus port.
//! - [`request`]: every check of what a client asks for; [`error`]: what can go wrong.
//! - [`registry`]: the scenes, their devices and threads; [`worker`]: one scene's loop;
//!   [`autosave`]: every scene saved to `[snapshots] dir` now and then, restored at start;
//!   [`frames`]: height-field streams and their encoder; [`demo`]: the scene swpd starts with.
//! - [`grpc`]: the edge, and the only module that knows tonic's `Status` and the generated
//!   wire types. [`serve`] is what the binary and the integration tests call: it serves on a
//!   listener the caller bound (tests bind `127.0.0.1:0`) until `shutdown` resolves, then
//!   stops every scene.

pub mod autosave;
pub mod budget;
pub mod clock;
pub mod config;
pub mod demo;
pub mod error;
pub mod frames;
pub mod grpc;
pub mod memory;
pub mod metrics;
pub mod registry;
pub mod request;
pub mod worker;

pub use clock::{Clock, ManualClock, SystemClock};
pub use config::{Config, ConfigError, Limits};
pub use error::ServiceError;
pub use grpc::{proto, serve, Background, ServeError};
pub use memory::MemoryBudget;
pub use registry::Registry;
pub use request::{MAX_STEP_SECONDS, MAX_STEP_STEPS};
pub use worker::Mode;
