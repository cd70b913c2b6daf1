//! Every `swp bench …` as a library module: figures, not pass/fail tests.
//!
//! Each benchmark has the same three parts, so that the binary only parses flags and prints:
//! an arguments struct whose `check` refuses values out of range with an [`ArgError`] naming
//! the flag (`run` checks before it does anything), a `run`, and a report that prints its
//! table (`Display`) and serialises (serde) to exactly the object or list `--json` prints.
//!
//! - [`step`]: particle-steps per second of the dam-break scene (`swp bench step`).
//! - [`effects`]: what each effect a scene can ask for costs in passes and time.
//! - [`codec`]: ratio and speed of the SWPZ height-field codec.
//! - [`accuracy`]: error against analytic solutions, and the wall time it costs.
//! - [`load`]: a scene's step rate in a daemon on loopback, alone and under streams and calls.
//! - [`shm`]: frames through shared memory and through gRPC: latency and throughput.
//! - [`cpu`]: where the CPU time went, by thread group (the load benchmark's split).
//!
//! [`ArgError`]: crate::input::ArgError

pub mod accuracy;
pub mod codec;
pub mod cpu;
mod daemon;
pub mod effects;
mod error;
pub mod load;
mod scenes;
pub mod shm;
mod stats;
pub mod step;

pub use error::BenchError;
pub use scenes::{channel, dam_break_scene};
use stats::passes_since;
pub use stats::{median, Latency};

/// The name a unit enum has in `--json` output, for the tables: serde's, so the two cannot
/// differ.
fn wire_name(v: impl serde::Serialize) -> String {
    serde_json::to_value(v).ok().and_then(|v| v.as_str().map(String::from)).unwrap_or_default()
}
