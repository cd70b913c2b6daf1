//! Every check of what a client asks for, in one place: a request arrives here decoded from
//! the wire but unchecked, and leaves as the spec a scene worker runs (or as an error that
//! names the field). The gRPC edge only decodes; the registry and the workers only run what
//! passed.

use glam::DVec2;

use super::budget::LimitError;
use super::config::Limits;
use super::error::ServiceError;
use super::frames::{Encoding, FrameSpec};
use crate::field::{Height, RasterSpec};
use crate::scene::bounds::{components_at_most, size_at_most, MAX_ANGULAR_SPEED, MAX_COORDINATE, MAX_SPEED};
use crate::scene::{RasterMode, Scene, SceneError};
use crate::solver::ObjectMotion;

/// Most steps one `Step` request may ask for.
pub const MAX_STEP_STEPS: u64 = 1_000_000;
/// Most simulated seconds one `Step` request may ask for.
pub const MAX_STEP_SECONDS: f64 = 3600.0;
/// Most cells along one side of a frame: what one GPU raster dispatch covers (65,535
/// workgroups of 8).
pub const MAX_FRAME_SIDE: usize = 65_535 * 8;

/// The cells a stream or the shared-memory path asks for, as sent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RasterRequest {
    /// Corners of the region; the whole domain if `None`.
    pub region: Option<(DVec2, DVec2)>,
    /// Cell size, m; 0 for the scene's output cell.
    pub cell: f64,
    /// Raster mode.
    pub mode: RasterMode,
    /// Depth or free surface.
    pub height: Height,
}

/// How a stream asks for its frames to be encoded, as sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CodecRequest {
    /// Little-endian f32.
    Raw,
    /// SWPZ, which needs a positive `max_error`.
    Swpz,
}

/// A height-field stream, as sent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StreamRequest {
    /// The cells.
    pub raster: RasterRequest,
    /// The codec.
    pub codec: CodecRequest,
    /// SWPZ's bound, m.
    pub max_error: f64,
    /// Frames per simulated second.
    pub rate: f64,
}

/// Most bytes of a scene's name: names are listed by every `ListScenes`, so a few long ones
/// must not push the listing past a client's message limit.
pub const MAX_NAME_BYTES: usize = 256;

/// A scene name, checked.
pub fn name(name: String) -> Result<String, ServiceError> {
    match name.len() {
        n if n > MAX_NAME_BYTES => Err(ServiceError::bad("name", format!("at most {MAX_NAME_BYTES} bytes, got {n}"))),
        _ => Ok(name),
    }
}

/// Refuses a polygon (`polygon` at `field`, if given) with more than
/// `limits.max_shape_vertices` vertices.
pub fn shape_vertices(
    field: impl FnOnce() -> String,
    polygon: Option<&Vec<[f64; 2]>>,
    limits: &Limits,
) -> Result<(), LimitError> {
    let (n, limit) = (polygon.map_or(0, Vec::len), limits.max_shape_vertices);
    match n > limit {
        true => Err(LimitError::ShapeVertices { field: field(), n, limit }),
        false => Ok(()),
    }
}

/// Refuses a scene that would hold `n` water bodies and objects, more than `limit`
/// (`limits.max_bodies`): at create, and at every spawn or added object.
pub fn bodies(n: usize, limit: usize) -> Result<(), LimitError> {
    match n > limit {
        true => Err(LimitError::Bodies { n, limit }),
        false => Ok(()),
    }
}

/// A scene as a client sent it, against the limits on its shapes: at most
/// `limits.max_bodies` bodies and objects, each polygon within `limits.max_shape_vertices`.
/// Checked before the scene is seeded, which costs in proportion to both.
pub fn scene_shapes(scene: &Scene, limits: &Limits) -> Result<(), LimitError> {
    bodies(scene.water.len() + scene.object.len(), limits.max_bodies)?;
    for (k, w) in scene.water.iter().enumerate() {
        shape_vertices(|| format!("water[{k}].polygon"), w.polygon.as_ref(), limits)?;
    }
    for (k, o) in scene.object.iter().enumerate() {
        shape_vertices(|| format!("object[{k}].polygon"), o.polygon.as_ref(), limits)?;
    }
    Ok(())
}

/// How far a `Step` goes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Amount {
    /// This many steps.
    Steps(u64),
    /// This much simulated time.
    Seconds(f64),
}

/// A stream request checked against its scene and the daemon's limits.
pub fn frame_spec(r: &StreamRequest, scene: &Scene, limits: &Limits) -> Result<FrameSpec, ServiceError> {
    let rate = rate(r.rate)?;
    let raster = raster_spec(&r.raster, scene, limits)?;
    let encoding = match r.codec {
        CodecRequest::Raw => Encoding::Raw,
        CodecRequest::Swpz if r.max_error.is_finite() && r.max_error > 0.0 => Encoding::Swpz(r.max_error),
        CodecRequest::Swpz => {
            return Err(ServiceError::bad("max_error", format!("must be positive for CODEC_SWPZ, got {}", r.max_error)))
        }
    };
    Ok(FrameSpec { raster, encoding, rate })
}

/// The cells of `r` over `scene`: its region (the domain if unset) in cells of its size (the
/// scene's output cell if 0), within the frame limits.
pub fn raster_spec(r: &RasterRequest, scene: &Scene, limits: &Limits) -> Result<RasterSpec, ServiceError> {
    let cell = if r.cell == 0.0 { scene.output_cell() } else { r.cell };
    if !(cell.is_finite() && cell > 0.0) {
        return Err(ServiceError::bad("cell", format!("must be positive, got {}", r.cell)));
    }
    let (dmin, dmax) = domain(scene);
    let (lo, hi) = r.region.unwrap_or((dmin, dmax));
    if !(lo.cmplt(hi).all() && lo.cmpge(dmin).all() && hi.cmple(dmax).all()) {
        return Err(ServiceError::bad(
            "region",
            format!("must be a non-empty rectangle inside the domain {dmin}..{dmax}, got {lo}..{hi}"),
        ));
    }
    let spec = RasterSpec::covering(lo, hi, cell, r.mode).with_height(r.height);
    check_frame(&spec, "cell", limits)?;
    Ok(spec)
}

/// Refuses a frame wider than one GPU raster dispatch or with more cells than
/// `limits.max_frame_cells`, naming `field`: the one check for streams, the shared-memory path
/// and scenes that publish from their `[output]`.
pub fn check_frame(spec: &RasterSpec, field: &'static str, limits: &Limits) -> Result<(), LimitError> {
    let (nx, ny, limit) = (spec.nx, spec.ny, limits.max_frame_cells);
    if nx.max(ny) > MAX_FRAME_SIDE {
        return Err(LimitError::FrameSide { field, nx, ny, max: MAX_FRAME_SIDE });
    }
    // In f64: the product of two huge sides must not overflow.
    if nx as f64 * ny as f64 > limit as f64 {
        return Err(LimitError::FrameCells { field, nx, ny, limit });
    }
    Ok(())
}

/// A frame rate, checked.
pub fn rate(rate: f64) -> Result<f64, ServiceError> {
    if rate.is_finite() && rate > 0.0 {
        Ok(rate)
    } else {
        Err(ServiceError::bad("rate", format!("must be a positive number of frames per simulated second, got {rate}")))
    }
}

/// A `Step`'s amount, checked: `field` is `steps` or `seconds`.
pub fn amount(a: Amount) -> Result<Amount, ServiceError> {
    match a {
        Amount::Steps(n) if (1..=MAX_STEP_STEPS).contains(&n) => Ok(a),
        Amount::Steps(n) => Err(ServiceError::bad("steps", format!("must be in 1..={MAX_STEP_STEPS}, got {n}"))),
        Amount::Seconds(s) if s > 0.0 && s <= MAX_STEP_SECONDS => Ok(a),
        Amount::Seconds(s) => Err(ServiceError::bad("seconds", format!("must be in (0, {MAX_STEP_SECONDS}], got {s}"))),
    }
}

/// A real-time factor, checked.
pub fn real_time_factor(f: f64) -> Result<f64, ServiceError> {
    if f.is_finite() && f > 0.0 && f <= 1e6 {
        Ok(f)
    } else {
        Err(ServiceError::bad("real_time_factor", format!("must be in (0, 1e6], got {f}")))
    }
}

/// Refuses more points than `limits.max_sample_points`.
pub fn sample_count(n: usize, limits: &Limits) -> Result<(), LimitError> {
    let limit = limits.max_sample_points;
    match n > limit {
        true => Err(LimitError::SamplePoints { n, limit }),
        false => Ok(()),
    }
}

/// Sample points, checked: within `limits.max_sample_points` and each inside the domain.
pub fn sample_points(points: Vec<DVec2>, scene: &Scene, limits: &Limits) -> Result<Vec<DVec2>, ServiceError> {
    sample_count(points.len(), limits)?;
    let (lo, hi) = domain(scene);
    if let Some((i, x)) = points.iter().enumerate().find(|(_, x)| x.cmplt(lo).any() || x.cmpgt(hi).any()) {
        return Err(ServiceError::bad(
            format!("points[{i}]"),
            format!("({}, {}) is outside the domain {lo}..{hi}", x.x, x.y),
        ));
    }
    Ok(points)
}

/// An object's pose and velocity from `MoveObject` or `StreamObjectPoses`, checked against
/// the bounds the scene file holds an object to (`scene::bounds`): a finite but absurd
/// velocity (1e37 m/s) was taken, and the next step diverged, which read as the daemon's
/// failure (INTERNAL) rather than the request's. The position may leave the domain (a boat
/// sailing off) but not the coordinate range domains live in.
pub fn motion(m: ObjectMotion) -> Result<ObjectMotion, ServiceError> {
    let checked = components_at_most("pose.position", &m.position.to_array(), MAX_COORDINATE, " m")
        .and_then(|()| components_at_most("pose.velocity", &m.velocity.to_array(), MAX_SPEED, " m/s"))
        .and_then(|()| size_at_most("pose.angular_velocity", m.angular_velocity, MAX_ANGULAR_SPEED, " rad/s"));
    match checked {
        Ok(()) => Ok(m),
        Err(SceneError::Invalid { key, reason }) => Err(ServiceError::bad(key, reason)),
        Err(e) => Err(ServiceError::bad("pose", e)),
    }
}

/// The domain's corners.
fn domain(scene: &Scene) -> (DVec2, DVec2) {
    (scene.domain.min.into(), scene.domain.max.into())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pose_beyond_the_scene_files_bounds_is_refused_naming_the_field() {
        let at_rest =
            ObjectMotion { position: DVec2::new(1.0, 0.5), angle: 0.0, velocity: DVec2::ZERO, angular_velocity: 0.0 };
        assert_eq!(motion(at_rest).unwrap(), at_rest);
        let edge = ObjectMotion {
            position: DVec2::splat(-MAX_COORDINATE),
            angle: 1e300,
            velocity: DVec2::new(0.0, MAX_SPEED),
            angular_velocity: -MAX_ANGULAR_SPEED,
        };
        assert_eq!(motion(edge).unwrap(), edge, "at the bounds, and any finite angle");
        // The fuzzed pose whose next step diverged, and its neighbours.
        let cases = [
            (ObjectMotion { velocity: DVec2::new(0.0, 1.8454595359113345e37), ..at_rest }, "pose.velocity"),
            (ObjectMotion { position: DVec2::new(1e300, 0.0), ..at_rest }, "pose.position"),
            (ObjectMotion { angular_velocity: 1e5, ..at_rest }, "pose.angular_velocity"),
            (ObjectMotion { velocity: DVec2::new(f64::NAN, 0.0), ..at_rest }, "pose.velocity"),
        ];
        for (m, field) in cases {
            match motion(m) {
                Err(ServiceError::BadRequest { field: f, reason }) => {
                    assert_eq!(f, field);
                    assert!(reason.starts_with("must be finite and at most") && reason.len() < 80, "{reason}");
                }
                other => panic!("{m:?}: {other:?}"),
            }
        }
    }
}
