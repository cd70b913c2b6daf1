//! Wire messages to and from the domain. A proto scene, body or object is turned into the
//! same TOML tables the scene file uses and read by the same deserializer and validation, so
//! the defaults and the error messages (which name the key) are those of the scene file.
//! Decoding checks only what the wire allows and the domain cannot express (a missing
//! message, an unknown enum value, a non-finite coordinate); what a value may be is checked
//! in [`crate::service::request`].

use glam::DVec2;
use serde::de::DeserializeOwned;
use toml::{Table, Value};

use super::proto as pb;
use crate::field::Height;
use crate::scene::bounds::MAX_COORDINATE;
use crate::scene::{
    Boundary, ObjectSpec, RasterMode, Scene, SceneError, Shape, Surface, SurfacePlane, TerrainKeys, WaterBody,
};
use crate::service::budget::check_terrain_cells;
use crate::service::error::ServiceError;
use crate::service::frames::{Encoding, Frame, ObjectFrame};
use crate::service::request::{CodecRequest, RasterRequest, StreamRequest};
use crate::service::worker::{Mode, SceneInfo, SceneStats, ShmOpened, Summary, TerrainEditing};
use crate::solver::objects::ObjectAt;
use crate::solver::ObjectMotion;
use crate::terrain::{png_size, scaled, Heightmap, Layer};
use crate::world::TerrainEdit;

fn invalid(field: &str, what: impl std::fmt::Display) -> ServiceError {
    ServiceError::bad(field, what)
}

fn required<'a, T>(v: &'a Option<T>, field: &str) -> Result<&'a T, ServiceError> {
    v.as_ref().ok_or_else(|| invalid(field, "is required"))
}

/// A finite point; `field` names it in the error.
pub fn point(v: &pb::Vec2, field: &str) -> Result<DVec2, ServiceError> {
    let p = DVec2::new(v.x, v.y);
    if !p.is_finite() {
        return Err(invalid(field, format!("must be finite, got ({}, {})", v.x, v.y)));
    }
    Ok(p)
}

fn pair(v: &pb::Vec2) -> Value {
    Value::Array(vec![Value::Float(v.x), Value::Float(v.y)])
}

fn opt_pair(v: &Option<pb::Vec2>, field: &str) -> Result<Value, ServiceError> {
    Ok(pair(required(v, field)?))
}

fn table<const N: usize>(entries: [(&str, Value); N]) -> Table {
    entries.into_iter().map(|(k, v)| (k.to_string(), v)).collect()
}

/// The shape keys of a body or object (`rect`, `box`, `circle` or `polygon`).
fn shape_keys(shape: &Option<pb::Shape>, field: &str, into: &mut Table) -> Result<(), ServiceError> {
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

fn body_table(b: &pb::WaterBody, field: &str) -> Result<Table, ServiceError> {
    let mut t = match &b.surface {
        None => table([("depth", Value::Float(b.depth))]),
        Some(_) if b.depth != 0.0 => {
            return Err(invalid(
                &format!("{field}.surface"),
                format!("give depth or surface, not both (depth = {})", b.depth),
            ))
        }
        Some(s) => {
            let mut plane = table([("elevation", Value::Float(s.elevation))]);
            for (key, v) in [("slope", &s.slope), ("origin", &s.origin)] {
                if let Some(v) = v {
                    plane.insert(key.into(), pair(v));
                }
            }
            table([("surface", Value::Table(plane))])
        }
    };
    if let Some(v) = &b.velocity {
        t.insert("velocity".into(), pair(v));
    }
    shape_keys(&b.shape, &format!("{field}.shape"), &mut t)?;
    Ok(t)
}

fn object_table(o: &pb::ObjectSpec, field: &str) -> Result<Table, ServiceError> {
    let mut t = table([("angular_velocity", Value::Float(o.angular_velocity))]);
    if let Some(v) = &o.velocity {
        t.insert("velocity".into(), pair(v));
    }
    if o.dynamic {
        t.insert("dynamic".into(), Value::Boolean(true));
    }
    let optional = [
        ("depth", o.depth),
        ("mass", o.mass),
        ("density", o.density),
        ("draft", o.draft),
        ("inertia", o.inertia),
        ("linear_damping", o.linear_damping),
        ("angular_damping", o.angular_damping),
    ];
    for (key, value) in optional {
        if let Some(v) = value {
            t.insert(key.into(), Value::Float(v));
        }
    }
    shape_keys(&o.shape, &format!("{field}.shape"), &mut t)?;
    Ok(t)
}

fn read<T: DeserializeOwned>(t: Table, field: &str) -> Result<T, ServiceError> {
    Value::Table(t).try_into().map_err(|e: toml::de::Error| invalid(field, e.message().trim()))
}

/// A water body from the wire (validated when spawned).
pub fn water_body(b: &Option<pb::WaterBody>) -> Result<WaterBody, ServiceError> {
    read(body_table(required(b, "body")?, "body")?, "body")
}

/// An object from the wire (validated when added).
pub fn object_spec(o: &Option<pb::ObjectSpec>) -> Result<ObjectSpec, ServiceError> {
    read(object_table(required(o, "spec")?, "spec")?, "spec")
}

fn boundary(b: i32, field: &str) -> Result<Value, ServiceError> {
    let name = match pb::Boundary::try_from(b) {
        Ok(pb::Boundary::Unspecified | pb::Boundary::Wall) => "wall",
        Ok(pb::Boundary::Periodic) => "periodic",
        Ok(pb::Boundary::Open) => "open",
        Err(_) => return Err(invalid(field, format!("unknown boundary {b}"))),
    };
    Ok(Value::String(name.into()))
}

/// A scene from a `SceneSpec`, validated like a scene file.
pub fn scene_spec(s: &pb::SceneSpec) -> Result<Scene, ServiceError> {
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
            ("max_smoothing_growth", v.max_smoothing_growth),
        ];
        for (k, x) in floats {
            if let Some(x) = x {
                solver.insert(k.into(), Value::Float(x));
            }
        }
        let words = [
            ("kernel", &v.kernel),
            ("integrator", &v.integrator),
            ("quality", &v.quality),
            ("lattice", &v.lattice),
            ("smoothing", &v.smoothing),
            ("bed_slope", &v.bed_slope),
        ];
        for (k, x) in words {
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
    scene.validate()?;
    Ok(scene)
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
        depth: b.depth.unwrap_or(0.0),
        velocity: vec2(b.velocity),
        surface: b.surface.map(|s| {
            let plane = match s {
                Surface::Level(elevation) => SurfacePlane { elevation, slope: [0.0; 2], origin: [0.0; 2] },
                Surface::Plane(p) => p,
            };
            pb::SurfacePlane { elevation: plane.elevation, slope: vec2(plane.slope), origin: vec2(plane.origin) }
        }),
    }
}

/// An object for the wire.
pub fn object_message(o: &ObjectSpec) -> pb::ObjectSpec {
    pb::ObjectSpec {
        shape: shape_of(&o.rect, &o.rotated, &o.circle, &o.polygon),
        velocity: vec2(o.velocity),
        angular_velocity: o.angular_velocity,
        depth: o.depth,
        dynamic: o.dynamic,
        mass: o.mass,
        density: o.density,
        draft: o.draft,
        inertia: o.inertia,
        linear_damping: o.linear_damping,
        angular_damping: o.angular_damping,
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
pub fn pose(p: &Option<pb::ObjectPose>) -> Result<ObjectMotion, ServiceError> {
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

/// A run mode from the wire; `None` for unspecified.
pub fn run_mode(m: i32, field: &str) -> Result<Option<Mode>, ServiceError> {
    match pb::RunMode::try_from(m) {
        Ok(pb::RunMode::Unspecified) => Ok(None),
        Ok(pb::RunMode::Paused) => Ok(Some(Mode::Paused)),
        Ok(pb::RunMode::RealTime) => Ok(Some(Mode::RealTime)),
        Ok(pb::RunMode::LockStep) => Ok(Some(Mode::LockStep)),
        Err(_) => Err(invalid(field, format!("unknown run mode {m}"))),
    }
}

/// A run mode for the wire.
pub fn mode_message(m: Mode) -> pb::RunMode {
    match m {
        Mode::Paused => pb::RunMode::Paused,
        Mode::RealTime => pb::RunMode::RealTime,
        Mode::LockStep => pb::RunMode::LockStep,
    }
}

/// The cells a stream or the shared-memory path asks for, decoded.
pub fn raster_request(
    region: Option<&pb::Rect>,
    cell: f64,
    raster: i32,
    height: i32,
) -> Result<RasterRequest, ServiceError> {
    let region = match region {
        Some(r) => {
            let lo = point(required(&r.min, "region.min")?, "region.min")?;
            let hi = point(required(&r.max, "region.max")?, "region.max")?;
            Some((lo, hi))
        }
        None => None,
    };
    let mode = match pb::RasterMode::try_from(raster) {
        Ok(pb::RasterMode::Unspecified | pb::RasterMode::Sum) => RasterMode::Sum,
        Ok(pb::RasterMode::Normalized) => RasterMode::Normalized,
        Err(_) => return Err(invalid("raster", format!("unknown raster mode {raster}"))),
    };
    let height = match pb::HeightKind::try_from(height) {
        Ok(pb::HeightKind::Unspecified | pb::HeightKind::Depth) => Height::Depth,
        Ok(pb::HeightKind::Surface) => Height::Surface,
        Err(_) => return Err(invalid("height", format!("unknown height kind {height}"))),
    };
    Ok(RasterRequest { region, cell, mode, height })
}

/// A stream request, decoded.
pub fn stream_request(r: &pb::StreamHeightFieldRequest) -> Result<StreamRequest, ServiceError> {
    let codec = match pb::Codec::try_from(r.codec) {
        Ok(pb::Codec::RawF32) => CodecRequest::Raw,
        Ok(pb::Codec::Unspecified | pb::Codec::Swpz) => CodecRequest::Swpz,
        Err(_) => return Err(invalid("codec", format!("unknown codec {}", r.codec))),
    };
    let raster = raster_request(r.region.as_ref(), r.cell, r.raster, r.height)?;
    Ok(StreamRequest { raster, codec, max_error: r.max_error, rate: r.rate })
}

/// A frame for the wire.
pub fn frame_message(f: Frame) -> pb::HeightFrame {
    let (codec, max_error) = match f.encoding {
        Encoding::Raw => (pb::Codec::RawF32, 0.0),
        Encoding::Swpz(e) => (pb::Codec::Swpz, e),
    };
    pb::HeightFrame {
        scene_id: f.scene_id.to_string(),
        sequence: f.sequence,
        time: f.time,
        origin: vec2(f.origin),
        cell: f.cell,
        nx: f.nx as u32,
        ny: f.ny as u32,
        codec: codec as i32,
        max_error,
        data: f.data,
        dropped: f.dropped,
        published_unix_micros: f.published_unix_micros,
    }
}

/// An object stream's frame for the wire.
pub fn object_frame_message(f: ObjectFrame) -> pb::ObjectStatesFrame {
    let object = |o: &ObjectAt| {
        let s = &o.state;
        pb::ObjectState {
            object_id: s.id,
            pose: Some(pb::ObjectPose {
                position: vec2(s.position),
                angle: s.angle,
                velocity: vec2(s.velocity),
                angular_velocity: s.angular_velocity,
            }),
            force: vec2(s.force),
            torque: s.torque,
            surface: o.surface,
            surface_gradient: vec2(o.surface_gradient),
        }
    };
    pb::ObjectStatesFrame {
        scene_id: f.scene_id.to_string(),
        sequence: f.sequence,
        time: f.time,
        objects: f.objects.iter().map(object).collect(),
        dropped: f.dropped,
        published_unix_micros: f.published_unix_micros,
    }
}

/// A summary for the wire.
pub fn summary_message(s: &Summary) -> pb::SceneSummary {
    pb::SceneSummary {
        scene_id: s.id.clone(),
        name: s.name.clone(),
        mode: mode_message(s.mode) as i32,
        time: s.time,
        particles: s.particles,
    }
}

/// A scene's description for the wire.
pub fn info_message(i: &SceneInfo) -> pb::SceneInfo {
    pb::SceneInfo {
        summary: Some(summary_message(&i.summary)),
        domain: Some(domain_message(&i.scene)),
        water: i.water.iter().map(|(id, b)| pb::IdentifiedBody { body_id: *id, body: Some(body_message(b)) }).collect(),
        objects: i
            .objects
            .iter()
            .map(|(id, spec, pose, load)| pb::IdentifiedObject {
                object_id: *id,
                spec: Some(object_message(spec)),
                pose: pose.as_ref().map(pose_message),
                force: load.and_then(|l| vec2(l.force.to_array())),
                torque: load.map_or(0.0, |l| l.torque),
            })
            .collect(),
        real_time_factor: i.real_time_factor,
        toml: i.scene.to_toml(),
    }
}

/// A scene's counters for the wire.
pub fn stats_message(s: SceneStats) -> pb::SceneStats {
    let shm = s.shm.as_ref();
    pb::SceneStats {
        scene_id: s.scene_id,
        particles: s.particles,
        steps: s.steps,
        time: s.time,
        backend: s.backend,
        adapter: s.adapter,
        adapter_type: s.adapter_type,
        passes: s
            .passes
            .into_iter()
            .map(|p| pb::PassStats { name: p.name.to_string(), runs: p.runs, seconds: p.seconds })
            .collect(),
        step_seconds: s.step_seconds,
        steps_per_second: s.steps_per_second,
        frames_sent: s.frames_sent,
        frames_dropped: s.frames_dropped,
        streams: s.streams,
        volume: s.volume,
        outflow_volume: s.outflow_volume,
        dt_min: s.dt_min,
        dt_max: s.dt_max,
        lag_dropped: s.lag_dropped,
        real_time_lag: s.lag,
        error: s.error,
        mode: mode_message(s.mode) as i32,
        shared_memory_service: shm.map_or(String::new(), |p| p.service_name.clone()),
        shared_memory_frames: shm.map_or(0, |p| p.frames),
        shared_memory_failed: shm.map_or(0, |p| p.failed),
        shared_memory_subscribers: shm.map_or(0, |p| p.subscribers),
    }
}

/// What `EnableSharedMemory` answers, for the wire.
pub fn shm_message(o: ShmOpened) -> pb::EnableSharedMemoryResponse {
    pb::EnableSharedMemoryResponse {
        service_name: o.service_name,
        objects_service_name: o.objects_service_name,
        terrain_service_name: o.terrain_service_name,
        origin: Some(pb::Vec2 { x: o.spec.origin.x, y: o.spec.origin.y }),
        cell: o.spec.cell,
        nx: o.spec.nx as u32,
        ny: o.spec.ny as u32,
        shared_memory_bytes: o.shared_memory_bytes,
    }
}

/// A shape from the wire, checked; `field` names it in errors.
fn shape(shape: &Option<pb::Shape>, field: &str) -> Result<Shape, ServiceError> {
    // The shape keys of a body, read as the scene format reads them.
    let mut t = table([("depth", Value::Float(1.0))]);
    shape_keys(shape, field, &mut t)?;
    let body: WaterBody = read(t, field)?;
    body.shape().map_err(|(sub, reason)| {
        invalid(&if sub.is_empty() { field.to_string() } else { format!("{field}.{sub}") }, reason)
    })
}

fn vec_or_zero(v: &Option<pb::Vec2>) -> [f64; 2] {
    v.as_ref().map_or([0.0; 2], |v| [v.x, v.y])
}

/// One analytic layer from the wire (checked with the others by [`terrain_keys`]).
fn layer(l: &pb::TerrainLayer, field: &str) -> Result<Layer, ServiceError> {
    use pb::terrain_layer::Kind;
    match l.kind.as_ref().ok_or_else(|| invalid(field, "names no layer"))? {
        Kind::Plane(p) => {
            Ok(Layer::Plane { origin: vec_or_zero(&p.origin), elevation: p.elevation, slope: vec_or_zero(&p.slope) })
        }
        Kind::Bump(b) => {
            let c = point(required(&b.center, &format!("{field}.bump.center"))?, &format!("{field}.bump.center"))?;
            Ok(Layer::Bump { center: c.to_array(), radius: b.radius, height: b.height })
        }
        Kind::Paraboloid(b) => {
            let key = format!("{field}.paraboloid.center");
            let c = point(required(&b.center, &key)?, &key)?;
            Ok(Layer::Paraboloid { center: c.to_array(), radius: b.radius, depth: b.depth })
        }
    }
}

/// The bed of a `heightmap` and `layers` over `scene`'s domain (a `SetTerrain`, or a
/// `SceneSpec`'s with `prefix` = `spec.` and the layers called `terrain`): the map's cells counted
/// against `max_cells` before the map is decoded (RESOURCE_EXHAUSTED over it), every value
/// checked, errors naming the request's fields (`heightmap.elevations`, `layers[1].bump.radius`).
pub fn terrain_keys(
    (heightmap, layers): (&Option<pb::Heightmap>, &[pb::TerrainLayer]),
    (prefix, layers_field): (&str, &str),
    scene: &Scene,
    max_cells: usize,
) -> Result<TerrainKeys, ServiceError> {
    let name = |key: &str| match key.strip_prefix("layers") {
        Some(rest) => format!("{prefix}{layers_field}{rest}"),
        None => format!("{prefix}{key}"),
    };
    terrain_from_wire(heightmap, layers, scene, max_cells).map_err(|e| match e {
        ServiceError::Scene(SceneError::Invalid { key, reason }) => {
            ServiceError::Scene(SceneError::Invalid { key: name(&key), reason })
        }
        ServiceError::BadRequest { field, reason } => ServiceError::BadRequest { field: name(&field), reason },
        e => e,
    })
}

fn terrain_from_wire(
    heightmap: &Option<pb::Heightmap>,
    layers: &[pb::TerrainLayer],
    scene: &Scene,
    max_cells: usize,
) -> Result<TerrainKeys, ServiceError> {
    let layers =
        layers.iter().enumerate().map(|(k, l)| layer(l, &format!("layers[{k}]"))).collect::<Result<Vec<_>, _>>()?;
    let map = match heightmap {
        None => None,
        Some(h) => {
            let span = match &h.span {
                Some(s) => (
                    point(required(&s.min, "heightmap.span.min")?, "heightmap.span.min")?,
                    point(required(&s.max, "heightmap.span.max")?, "heightmap.span.max")?,
                ),
                None => (DVec2::from(scene.domain.min), DVec2::from(scene.domain.max)),
            };
            let (scale, offset) = (h.scale.unwrap_or(1.0), h.offset);
            let map = if h.file.is_empty() {
                check_terrain_cells("heightmap", h.nx as u64, h.ny as u64, max_cells)?;
                let values = h.elevations.iter().map(|&v| v as f64);
                let data = scaled("heightmap.", values, scale, offset)?;
                Heightmap::new("heightmap.elevations", h.nx as usize, h.ny as usize, span.0, span.1, data)?
            } else {
                // A PNG is counted from its header before it is decoded; a .npy holds its values
                // in the message already (within its size limit), so it is counted decoded.
                if let Some((nx, ny)) = png_size(&h.file) {
                    check_terrain_cells("heightmap.file", nx, ny, max_cells)?;
                }
                let map = Heightmap::from_bytes("heightmap.file", &h.file, span, scale, offset)
                    .map_err(|e| rename_key(e, "terrain.", "heightmap."))?;
                check_terrain_cells("heightmap.file", map.nx as u64, map.ny as u64, max_cells)?;
                map
            };
            Some(map)
        }
    };
    let keys = TerrainKeys { layers, map, ..TerrainKeys::default() };
    keys.terrain().map_err(|e| rename_key(e, "terrain.layer", "layers"))?;
    Ok(keys)
}

/// `e` with its key's prefix `from` replaced by `to`.
fn rename_key(mut e: SceneError, from: &str, to: &str) -> SceneError {
    if let SceneError::Invalid { key, .. } = &mut e {
        if let Some(rest) = key.strip_prefix(from) {
            *key = format!("{to}{rest}");
        }
    }
    e
}

/// An `EditTerrain`, checked; errors name the request's fields.
pub fn terrain_editing(r: &pb::EditTerrainRequest) -> Result<TerrainEditing, ServiceError> {
    let edit = match pb::TerrainEdit::try_from(r.edit) {
        Ok(pb::TerrainEdit::Raise) => TerrainEdit::Raise,
        Ok(pb::TerrainEdit::Lower) => TerrainEdit::Lower,
        Ok(pb::TerrainEdit::Set) => TerrainEdit::Set,
        Ok(pb::TerrainEdit::Unspecified) => return Err(invalid("edit", "is required: raise, lower or set")),
        Err(_) => return Err(invalid("edit", format!("unknown edit {}", r.edit))),
    };
    if !(r.amount.is_finite() && r.amount.abs() <= MAX_COORDINATE) {
        return Err(invalid("amount", format!("must be finite and within ±{MAX_COORDINATE:e} m, got {}", r.amount)));
    }
    if !(r.cell.is_finite() && r.cell >= 0.0) {
        return Err(invalid("cell", format!("must be 0 (the particle spacing) or a positive length, got {}", r.cell)));
    }
    Ok(TerrainEditing { shape: shape(&r.shape, "shape")?, edit, amount: r.amount, cell: r.cell })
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
        let e = tonic::Status::from(scene_spec(&bad).unwrap_err());
        assert_eq!(e.code(), tonic::Code::InvalidArgument);
        assert!(e.message().contains("best"), "{}", e.message());
    }

    #[test]
    fn a_scene_spec_names_its_smoothing() {
        let spec = |smoothing: &str, growth| pb::SceneSpec {
            domain: Some(pb::Domain {
                min: Some(pb::Vec2 { x: 0.0, y: 0.0 }),
                max: Some(pb::Vec2 { x: 1.0, y: 1.0 }),
                ..Default::default()
            }),
            solver: Some(pb::SolverSettings {
                smoothing: Some(smoothing.into()),
                max_smoothing_growth: growth,
                ..Default::default()
            }),
            ..Default::default()
        };
        let adaptive = scene_spec(&spec("adaptive", Some(2.5))).unwrap().solver;
        assert_eq!((adaptive.smoothing, adaptive.max_smoothing_growth), (crate::sph::Smoothing::Adaptive, 2.5));
        assert_eq!(scene_spec(&spec("fixed", None)).unwrap().solver.smoothing, crate::sph::Smoothing::Fixed);
        let err = scene_spec(&spec("adaptive", Some(9.0))).unwrap_err().to_string();
        assert!(err.contains("solver.max_smoothing_growth"), "{err}");
    }

    #[test]
    fn a_scene_spec_names_its_lattice() {
        let spec = |lattice: &str| pb::SceneSpec {
            domain: Some(pb::Domain {
                min: Some(pb::Vec2 { x: 0.0, y: 0.0 }),
                max: Some(pb::Vec2 { x: 1.0, y: 1.0 }),
                ..Default::default()
            }),
            solver: Some(pb::SolverSettings { lattice: Some(lattice.into()), ..Default::default() }),
            ..Default::default()
        };
        assert_eq!(scene_spec(&spec("hex")).unwrap().solver.lattice, crate::sph::LatticeKind::Hex);
        assert_eq!(scene_spec(&spec("square")).unwrap().solver.lattice, crate::sph::LatticeKind::Square);
        let e = tonic::Status::from(scene_spec(&spec("hexagonal")).unwrap_err());
        assert_eq!(e.code(), tonic::Code::InvalidArgument);
        assert!(e.message().contains("hexagonal"), "{}", e.message());
    }
}
