//! Wire messages to and from the scene model. A proto scene, body or object is turned into the
//! same TOML tables the scene file uses and read by the same deserializer and validation, so
//! the defaults and the error messages (which name the key) are those of the scene file.

use glam::DVec2;
use serde::de::DeserializeOwned;
use toml::{Table, Value};
use tonic::Status;

use super::proto as pb;
use crate::scene::{Boundary, ObjectSpec, Scene, SceneError, WaterBody};
use crate::solver::ObjectMotion;

/// A request that is missing a field or gives a bad value; becomes INVALID_ARGUMENT.
pub fn invalid(field: &str, what: impl std::fmt::Display) -> Status {
    Status::invalid_argument(format!("{field}: {what}"))
}

fn required<'a, T>(v: &'a Option<T>, field: &str) -> Result<&'a T, Status> {
    v.as_ref().ok_or_else(|| invalid(field, "is required"))
}

/// A finite point; `field` names it in the error.
pub fn point(v: &pb::Vec2, field: &str) -> Result<DVec2, Status> {
    let p = DVec2::new(v.x, v.y);
    if !p.is_finite() {
        return Err(invalid(field, format!("must be finite, got ({}, {})", v.x, v.y)));
    }
    Ok(p)
}

fn pair(v: &pb::Vec2) -> Value {
    Value::Array(vec![Value::Float(v.x), Value::Float(v.y)])
}

fn opt_pair(v: &Option<pb::Vec2>, field: &str) -> Result<Value, Status> {
    Ok(pair(required(v, field)?))
}

fn table<const N: usize>(entries: [(&str, Value); N]) -> Table {
    entries.into_iter().map(|(k, v)| (k.to_string(), v)).collect()
}

/// The shape keys of a body or object (`rect`, `box`, `circle` or `polygon`).
fn shape_keys(shape: &Option<pb::Shape>, field: &str, into: &mut Table) -> Result<(), Status> {
    use pb::shape::Kind;
    let kind = required(shape, field)?.kind.as_ref().ok_or_else(|| invalid(field, "names no shape"))?;
    let (key, value) = match kind {
        Kind::Rect(r) => (
            "rect",
            table([
                ("min", opt_pair(&r.min, &format!("{field}.rect.min"))?),
                ("max", opt_pair(&r.max, &format!("{field}.rect.max"))?),
            ]),
        ),
        Kind::Box(b) => (
            "box",
            table([
                ("center", opt_pair(&b.center, &format!("{field}.box.center"))?),
                ("size", opt_pair(&b.size, &format!("{field}.box.size"))?),
                ("angle", Value::Float(b.angle)),
            ]),
        ),
        Kind::Circle(c) => (
            "circle",
            table([
                ("center", opt_pair(&c.center, &format!("{field}.circle.center"))?),
                ("radius", Value::Float(c.radius)),
            ]),
        ),
        Kind::Polygon(p) => {
            into.insert("polygon".into(), Value::Array(p.vertices.iter().map(pair).collect()));
            return Ok(());
        }
    };
    into.insert(key.into(), Value::Table(value));
    Ok(())
}

fn body_table(b: &pb::WaterBody, field: &str) -> Result<Table, Status> {
    let mut t = table([("depth", Value::Float(b.depth))]);
    if let Some(v) = &b.velocity {
        t.insert("velocity".into(), pair(v));
    }
    shape_keys(&b.shape, &format!("{field}.shape"), &mut t)?;
    Ok(t)
}

fn object_table(o: &pb::ObjectSpec, field: &str) -> Result<Table, Status> {
    let mut t = table([("angular_velocity", Value::Float(o.angular_velocity))]);
    if let Some(v) = &o.velocity {
        t.insert("velocity".into(), pair(v));
    }
    if let Some(d) = o.depth {
        t.insert("depth".into(), Value::Float(d));
    }
    shape_keys(&o.shape, &format!("{field}.shape"), &mut t)?;
    Ok(t)
}

fn read<T: DeserializeOwned>(t: Table, field: &str) -> Result<T, Status> {
    Value::Table(t).try_into().map_err(|e: toml::de::Error| invalid(field, e.message().trim()))
}

/// A water body from the wire (validated when spawned).
pub fn water_body(b: &Option<pb::WaterBody>) -> Result<WaterBody, Status> {
    read(body_table(required(b, "body")?, "body")?, "body")
}

/// An object from the wire (validated when added).
pub fn object_spec(o: &Option<pb::ObjectSpec>) -> Result<ObjectSpec, Status> {
    read(object_table(required(o, "spec")?, "spec")?, "spec")
}

fn boundary(b: i32, field: &str) -> Result<Value, Status> {
    let name = match pb::Boundary::try_from(b) {
        Ok(pb::Boundary::Unspecified | pb::Boundary::Wall) => "wall",
        Ok(pb::Boundary::Periodic) => "periodic",
        Ok(pb::Boundary::Open) => "open",
        Err(_) => return Err(invalid(field, format!("unknown boundary {b}"))),
    };
    Ok(Value::String(name.into()))
}

/// A scene from a `SceneSpec`, validated like a scene file.
pub fn scene_spec(s: &pb::SceneSpec) -> Result<Scene, Status> {
    let d = required(&s.domain, "spec.domain")?;
    let domain = table([
        ("min", opt_pair(&d.min, "spec.domain.min")?),
        ("max", opt_pair(&d.max, "spec.domain.max")?),
        ("boundary_x", boundary(d.boundary_x, "spec.domain.boundary_x")?),
        ("boundary_y", boundary(d.boundary_y, "spec.domain.boundary_y")?),
    ]);
    let mut solver = Table::new();
    if let Some(v) = &s.solver {
        let floats = [
            ("spacing", v.spacing),
            ("smoothing_ratio", v.smoothing_ratio),
            ("gravity", v.gravity),
            ("viscosity", v.viscosity),
            ("artificial_viscosity", v.artificial_viscosity),
            ("cfl", v.cfl),
            ("dt", v.dt),
            ("max_dt", v.max_dt),
            ("max_cfl", v.max_cfl),
        ];
        for (k, x) in floats {
            if let Some(x) = x {
                solver.insert(k.into(), Value::Float(x));
            }
        }
        for (k, x) in [("kernel", &v.kernel), ("integrator", &v.integrator), ("quality", &v.quality)] {
            if let Some(x) = x {
                solver.insert(k.into(), Value::String(x.clone()));
            }
        }
        if let Some(m) = v.max_particles {
            let m = i64::try_from(m).map_err(|_| invalid("spec.solver.max_particles", "is too large"))?;
            solver.insert("max_particles".into(), Value::Integer(m));
        }
    }
    let water = s
        .water
        .iter()
        .enumerate()
        .map(|(i, b)| body_table(b, &format!("spec.water[{i}]")).map(Value::Table))
        .collect::<Result<_, _>>()?;
    let objects = s
        .objects
        .iter()
        .enumerate()
        .map(|(i, o)| object_table(o, &format!("spec.objects[{i}]")).map(Value::Table))
        .collect::<Result<_, _>>()?;
    let mut t = table([
        ("domain", Value::Table(domain)),
        ("solver", Value::Table(solver)),
        ("water", Value::Array(water)),
        ("object", Value::Array(objects)),
    ]);
    if let Some(c) = s.output_cell {
        t.insert("output".into(), Value::Table(table([("cell", Value::Float(c))])));
    }
    let scene: Scene = read(t, "spec")?;
    scene.validate().map_err(scene_error)?;
    Ok(scene)
}

/// A scene error as a status: limits are RESOURCE_EXHAUSTED, the rest INVALID_ARGUMENT.
pub fn scene_error(e: SceneError) -> Status {
    match e {
        SceneError::TooManyParticles { .. } => Status::resource_exhausted(e.to_string()),
        e => Status::invalid_argument(e.to_string()),
    }
}

fn vec2(p: [f64; 2]) -> Option<pb::Vec2> {
    Some(pb::Vec2 { x: p[0], y: p[1] })
}

fn shape_of(
    rect: &Option<crate::scene::RectKeys>,
    rotated: &Option<crate::scene::BoxKeys>,
    circle: &Option<crate::scene::CircleKeys>,
    polygon: &Option<Vec<[f64; 2]>>,
) -> Option<pb::Shape> {
    use pb::shape::Kind;
    let kind = if let Some(r) = rect {
        Kind::Rect(pb::Rect { min: vec2(r.min), max: vec2(r.max) })
    } else if let Some(b) = rotated {
        Kind::Box(pb::RotatedBox { center: vec2(b.center), size: vec2(b.size), angle: b.angle })
    } else if let Some(c) = circle {
        Kind::Circle(pb::Circle { center: vec2(c.center), radius: c.radius })
    } else {
        let vertices = polygon.iter().flatten().map(|&p| pb::Vec2 { x: p[0], y: p[1] }).collect();
        Kind::Polygon(pb::Polygon { vertices })
    };
    Some(pb::Shape { kind: Some(kind) })
}

/// A body for the wire.
pub fn body_message(b: &WaterBody) -> pb::WaterBody {
    pb::WaterBody {
        shape: shape_of(&b.rect, &b.rotated, &b.circle, &b.polygon),
        depth: b.depth,
        velocity: vec2(b.velocity),
    }
}

/// An object for the wire.
pub fn object_message(o: &ObjectSpec) -> pb::ObjectSpec {
    pb::ObjectSpec {
        shape: shape_of(&o.rect, &o.rotated, &o.circle, &o.polygon),
        velocity: vec2(o.velocity),
        angular_velocity: o.angular_velocity,
        depth: o.depth,
    }
}

/// The domain for the wire.
pub fn domain_message(s: &Scene) -> pb::Domain {
    let b = |b: Boundary| match b {
        Boundary::Wall => pb::Boundary::Wall,
        Boundary::Periodic => pb::Boundary::Periodic,
        Boundary::Open => pb::Boundary::Open,
    } as i32;
    pb::Domain {
        min: vec2(s.domain.min),
        max: vec2(s.domain.max),
        boundary_x: b(s.domain.boundary_x),
        boundary_y: b(s.domain.boundary_y),
    }
}

/// An object pose for the wire.
pub fn pose_message(m: &ObjectMotion) -> pb::ObjectPose {
    pb::ObjectPose {
        position: vec2(m.position.to_array()),
        angle: m.angle,
        velocity: vec2(m.velocity.to_array()),
        angular_velocity: m.angular_velocity,
    }
}

/// A pose from the wire; position is required, velocity defaults to zero.
pub fn pose(p: &Option<pb::ObjectPose>) -> Result<ObjectMotion, Status> {
    let p = required(p, "pose")?;
    let position = point(required(&p.position, "pose.position")?, "pose.position")?;
    let velocity = match &p.velocity {
        Some(v) => point(v, "pose.velocity")?,
        None => DVec2::ZERO,
    };
    for (name, x) in [("pose.angle", p.angle), ("pose.angular_velocity", p.angular_velocity)] {
        if !x.is_finite() {
            return Err(invalid(name, format!("must be finite, got {x}")));
        }
    }
    Ok(ObjectMotion { position, angle: p.angle, velocity, angular_velocity: p.angular_velocity })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scene_spec_names_a_quality_preset_and_overrides_it() {
        let spec = pb::SceneSpec {
            domain: Some(pb::Domain {
                min: Some(pb::Vec2 { x: 0.0, y: 0.0 }),
                max: Some(pb::Vec2 { x: 1.0, y: 1.0 }),
                ..Default::default()
            }),
            solver: Some(pb::SolverSettings { quality: Some("balanced".into()), cfl: Some(0.3), ..Default::default() }),
            ..Default::default()
        };
        let scene = scene_spec(&spec).unwrap();
        assert_eq!(scene.solver.quality, Some(crate::scene::Quality::Balanced));
        assert_eq!(scene.solver.smoothing_ratio, 4.0, "from the preset");
        assert_eq!(scene.solver.cfl, Some(0.3), "the key given wins");
        let bad = pb::SceneSpec {
            solver: Some(pb::SolverSettings { quality: Some("best".into()), ..Default::default() }),
            ..spec
        };
        let e = scene_spec(&bad).unwrap_err();
        assert_eq!(e.code(), tonic::Code::InvalidArgument);
        assert!(e.message().contains("best"), "{}", e.message());
    }
}
