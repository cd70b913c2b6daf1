//! Whose fault an error is: the caller's input (a scene, a flag, a time step the scene asks
//! for) or the machine (I/O, a device, a diverged run). `swp` exits 2 for the first and 1 for
//! the second, so scripts can tell "fix your arguments" from "try again"; every error the
//! commands of [`crate::bench`] and [`crate::simulate`] return says which it is through
//! [`IsInput`].
//!
//! [`ArgError`] is the one error for an argument out of range: it names the flag as the
//! command line spells it, so the message points at what to change.

use crate::scene::SceneError;
use crate::solver::gpu::GpuError;
use crate::solver::{BackendError, StepError};

/// An error that knows whether the input caused it.
pub trait IsInput {
    /// Whether the caller's input is at fault (and running again unchanged would fail again).
    fn is_input(&self) -> bool;
}

/// Every scene error is the scene's.
impl IsInput for SceneError {
    fn is_input(&self) -> bool {
        true
    }
}

/// The scene's fault, or a GPU asked for something it does not support; a device that fails
/// is the machine's.
impl IsInput for BackendError {
    fn is_input(&self) -> bool {
        matches!(self, BackendError::Scene(_) | BackendError::Gpu(GpuError::Unsupported(_)))
    }
}

/// A time step the scene fixes too large for stability is the scene's; a divergence, a stall
/// or a device failure is not.
impl IsInput for StepError {
    fn is_input(&self) -> bool {
        matches!(self, StepError::Unstable { .. })
    }
}

/// An argument out of range, named by its flag: `"{flag} {reason}"`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{flag} {reason}")]
pub struct ArgError {
    /// The flag, as the command line spells it (`--tick-hz`).
    pub flag: &'static str,
    /// What is wrong with its value.
    pub reason: String,
}

impl IsInput for ArgError {
    fn is_input(&self) -> bool {
        true
    }
}

impl ArgError {
    /// `flag` is refused for `reason`.
    pub fn new(flag: &'static str, reason: impl Into<String>) -> ArgError {
        ArgError { flag, reason: reason.into() }
    }
}

/// `value` if it is positive and finite (a rate, a duration).
pub fn positive(flag: &'static str, value: f64) -> Result<f64, ArgError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(ArgError::new(flag, format!("must be positive and finite, got {value}")))
    }
}

/// Checks that a list is not empty and each of its values positive and finite.
pub fn all_positive(flag: &'static str, values: &[f64]) -> Result<(), ArgError> {
    if values.is_empty() {
        return Err(ArgError::new(flag, "must list at least one value"));
    }
    match values.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
        Some(v) => Err(ArgError::new(flag, format!("must be positive numbers, got {v}"))),
        None => Ok(()),
    }
}

/// `count` if it is at least 1 (particles, steps, repetitions).
pub fn at_least_one<T: Copy + Default + PartialOrd>(flag: &'static str, count: T) -> Result<T, ArgError> {
    if count > T::default() {
        Ok(count)
    } else {
        Err(ArgError::new(flag, "must be at least 1"))
    }
}

/// `count` if it is within `1..=max`.
pub fn within(flag: &'static str, count: usize, max: usize) -> Result<usize, ArgError> {
    match count {
        0 => Err(ArgError::new(flag, "must be at least 1")),
        n if n > max => Err(ArgError::new(flag, format!("must be at most {max} on this machine, got {n}"))),
        n => Ok(n),
    }
}

/// Checks that every size is within `1..=max` (square frames, cells along a side).
pub fn sizes(flag: &'static str, sizes: &[usize], max: usize) -> Result<(), ArgError> {
    match sizes.iter().find(|&&n| n == 0 || n > max) {
        Some(n) => Err(ArgError::new(flag, format!("must be within 1..={max}, got {n}"))),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checks_name_the_flag_and_the_value() {
        assert_eq!(positive("--moves", 2.0), Ok(2.0));
        let e = positive("--moves", f64::INFINITY).unwrap_err();
        assert_eq!(e.to_string(), "--moves must be positive and finite, got inf");
        assert!(all_positive("--cfls", &[]).is_err());
        assert_eq!(all_positive("--cfls", &[0.5, -1.0]).unwrap_err().flag, "--cfls");
        assert_eq!(at_least_one("--rounds", 0usize).unwrap_err().to_string(), "--rounds must be at least 1");
        assert_eq!(at_least_one("--steps", 3u64), Ok(3));
        assert!(sizes("--sizes", &[256, 0], 4096).is_err() && sizes("--sizes", &[4096], 4096).is_ok());
        assert!(e.is_input());
    }
}
