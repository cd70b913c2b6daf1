//! The physical ranges a scene's values must lie in, beyond being finite.
//!
//! A finite but absurd value (a depth of 1e308 m) passes a finiteness check, seeds, and then
//! overflows the first step's arithmetic (`g·h`, `|u|²`, in `f32` on the GPU): every step fails
//! as a divergence, which reads as the daemon's fault rather than the scene's. Each bound is far
//! beyond what a real scene needs and far below overflow: at the bounds the products a step
//! forms from them (`g·h` up to 1e7 m²/s², `|u|²` up to 2e8 m²/s²) are small even in `f32`.
//! The scene key out of range is named, so the scene is refused when it is given.

use super::{invalid, SceneError};

/// Deepest water, and deepest an object may stand for, m: ten kilometres, about the ocean's
/// deepest point.
pub const MAX_DEPTH: f64 = 1e4;
/// Shallowest water, and shallowest an object may stand for, m: a nanometre, a few molecules.
/// The solver works in `f32`, where a depth of 5e-324 m (positive in f64) is 0: its particles
/// have no volume, and the first step divides by their height of 0.
pub const MIN_DEPTH: f64 = 1e-9;
/// Largest component of a water body's or an object's velocity, m/s: ten kilometres a
/// second, thirty times the speed of sound in air.
pub const MAX_SPEED: f64 = 1e4;
/// Largest angular velocity of an object, rad/s: more than 1,500 turns a second.
pub const MAX_ANGULAR_SPEED: f64 = 1e4;
/// Strongest gravity, m/s²: a hundred times the Earth's.
pub const MAX_GRAVITY: f64 = 1e3;
/// Largest kinematic viscosity, m²/s: a trillion times water's, several times pitch's.
pub const MAX_VISCOSITY: f64 = 1e6;
/// Largest artificial viscosity α: Monaghan's is of order 0.1 to 1.
pub const MAX_ARTIFICIAL_VISCOSITY: f64 = 1e3;
/// Largest distance of the domain's corners from the origin along either axis, m: ten
/// thousand kilometres, a quarter of the Earth's circumference.
pub const MAX_COORDINATE: f64 = 1e7;

/// Heaviest dynamic object, kg: a million tonnes, twice the largest ship afloat.
pub const MAX_MASS: f64 = 1e9;
/// Lightest dynamic object, kg: a gram. The time step shrinks with the square root of an
/// object's mass (it bounds the acceleration, see `Object::max_point_accel`), so a feather
/// of 1e-300 kg would stall every step; a gram in a metre of water still steps in tenths of
/// a millisecond.
pub const MIN_MASS: f64 = 1e-3;
/// Smallest moment of inertia of a dynamic object, kg·m²: a gram a millimetre out.
pub const MIN_INERTIA: f64 = 1e-9;
/// Densest dynamic object, kg/m³: four times osmium's.
pub const MAX_BODY_DENSITY: f64 = 1e5;
/// Largest moment of inertia of a dynamic object, kg·m²: a million tonnes a kilometre from
/// its centroid.
pub const MAX_INERTIA: f64 = 1e15;
/// Strongest damping of a dynamic object's motion, 1/s: it stops within a microsecond.
pub const MAX_DAMPING: f64 = 1e6;

// Values are quoted with `{:?}`, which writes 1e308 as `1e308` where `{}` writes 309 digits.

/// `v` in `(0, max]`.
pub(super) fn positive_at_most(key: &str, v: f64, max: f64, unit: &str) -> Result<(), SceneError> {
    if v.is_finite() && v > 0.0 && v <= max {
        Ok(())
    } else {
        Err(invalid(key, format!("must be positive and at most {max:e}{unit}, got {v:?}")))
    }
}

/// `v` in `[min, max]`, `min` positive: refused as by [`positive_at_most`] outside `(0, max]`,
/// with a message of its own in `(0, min)`.
pub(super) fn positive_within(key: &str, v: f64, min: f64, max: f64, unit: &str) -> Result<(), SceneError> {
    positive_at_most(key, v, max, unit)?;
    if v < min {
        return Err(invalid(key, format!("must be at least {min:e}{unit}, got {v:?}")));
    }
    Ok(())
}

/// `v` in `[0, max]`.
pub(super) fn non_negative_at_most(key: &str, v: f64, max: f64, unit: &str) -> Result<(), SceneError> {
    if v.is_finite() && v >= 0.0 && v <= max {
        Ok(())
    } else {
        Err(invalid(key, format!("must be zero or positive and at most {max:e}{unit}, got {v:?}")))
    }
}

/// Every component of `v` in `[-max, max]`.
pub(crate) fn components_at_most(key: &str, v: &[f64], max: f64, unit: &str) -> Result<(), SceneError> {
    if v.iter().all(|x| x.is_finite() && x.abs() <= max) {
        Ok(())
    } else {
        Err(invalid(key, format!("must be finite and at most {max:e}{unit} in size, got {v:?}")))
    }
}

/// `|v|` at most `max`.
pub(crate) fn size_at_most(key: &str, v: f64, max: f64, unit: &str) -> Result<(), SceneError> {
    if v.is_finite() && v.abs() <= max {
        Ok(())
    } else {
        Err(invalid(key, format!("must be finite and at most {max:e}{unit} in size, got {v:?}")))
    }
}
