//! The snapshot's bytes (docs/snapshots.md has the layout for readers in other languages).
//!
//! A 24-byte header — [`MAGIC`], the format version, flags (0), the payload's length — then
//! the payload as one zstd frame with its content checksum. The payload is a little-endian
//! `u32` length and that many bytes of JSON (the scene as TOML, ids, motions, counters), then
//! the particle arrays as little-endian f32/u32, then the heightmap's elevations.
//!
//! Nothing is trusted: the header is checked before anything is decompressed, the payload's
//! length against [`Limits::max_bytes`] (and memory grows with what the frame really holds),
//! the zstd checksum catches damaged bytes, the scene is validated, and
//! [`Snapshot::check`] holds every value against the scene it claims to belong to (particles
//! inside the domain, ids unique, speeds within the scene bounds, …) before a solver sees it.
//! A snapshot of a newer format version is refused by name.

use glam::{DVec2, Vec2};
use serde::{Deserialize, Serialize};

use super::{RunState, SavedBody, SavedObject, SavedSteps, Snapshot};
use crate::scene::{bounds, Scene, SceneError};
use crate::solver::Params;
use crate::sph::Particles;
use crate::terrain::Heightmap;

/// The first eight bytes of every snapshot.
pub const MAGIC: [u8; 8] = *b"SWPSNAP\0";

/// The format version this build writes, and the newest it reads.
pub const FORMAT_VERSION: u32 = 1;

/// Bytes before the compressed payload.
const HEADER_BYTES: usize = 24;

/// Most bytes of the JSON description (the scene as TOML, ids and motions): what parsing it
/// may cost is bounded by this, not by the payload, which the arrays fill. A scene whose
/// description is larger (thousands of polygons of hundreds of vertices) cannot be saved.
pub const MAX_DESCRIPTION_BYTES: usize = 16 << 20;

/// zstd level of the payload: fast (a 1M-particle snapshot compresses in well under a second),
/// and the arrays of f32 gain little from higher levels.
const LEVEL: i32 = 3;

/// What decoding may allocate: a snapshot beyond these is refused before it is expanded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Payload bytes, decompressed.
    pub max_bytes: u64,
    /// Water particles.
    pub max_particles: u64,
    /// Heightmap cells.
    pub max_terrain_cells: u64,
}

impl Limits {
    /// Limits that admit any snapshot of up to `max_particles` particles and a heightmap of
    /// `max_terrain_cells`: room for their arrays and the largest description.
    pub fn for_counts(max_particles: u64, max_terrain_cells: u64) -> Limits {
        let arrays = max_particles.saturating_mul(PARTICLE_BYTES).saturating_add(max_terrain_cells.saturating_mul(4));
        let max_bytes = arrays.saturating_add(4 + MAX_DESCRIPTION_BYTES as u64);
        Limits { max_bytes, max_particles, max_terrain_cells }
    }
}

/// Latest simulated time a snapshot may hold, s: a century, past which a step of f32 size no
/// longer moves an f64 time.
const MAX_TIME: f64 = 3.2e9;

/// Bytes per particle in the payload: position, velocity, volume, id, smoothing length.
const PARTICLE_BYTES: u64 = 8 + 8 + 4 + 4 + 4;

/// Why bytes are not a snapshot this build can restore.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SnapshotError {
    /// The bytes do not start with [`MAGIC`].
    #[error("not a swp snapshot (it does not start with the bytes \"SWPSNAP\\0\")")]
    NotASnapshot,
    /// Written by a newer build.
    #[error("snapshot format version {version} is newer than this swp reads (up to {FORMAT_VERSION}): restore it with a newer swp")]
    NewerVersion {
        /// The snapshot's version.
        version: u32,
    },
    /// The payload would need more memory than the limits allow.
    #[error("the snapshot holds {what} {count}, more than the limit of {limit}{hint}")]
    TooLarge {
        /// What is counted.
        what: &'static str,
        /// How many it holds.
        count: u64,
        /// The limit in force.
        limit: u64,
        /// Which setting raises the limit, if any.
        hint: &'static str,
    },
    /// Damaged or cut short: the bytes are not what a snapshot's writer wrote.
    #[error("the snapshot is corrupt or truncated: {0}")]
    Corrupt(String),
    /// The scene inside is refused (the error names the key).
    #[error("the snapshot's scene is refused: {0}")]
    Scene(#[from] SceneError),
    /// A value is out of the range the scene allows.
    #[error("the snapshot's {what} is refused: {reason}")]
    Invalid {
        /// Which value.
        what: String,
        /// What is wrong with it.
        reason: String,
    },
}

fn corrupt(reason: impl Into<String>) -> SnapshotError {
    SnapshotError::Corrupt(reason.into())
}

fn invalid(what: impl Into<String>, reason: impl Into<String>) -> SnapshotError {
    SnapshotError::Invalid { what: what.into(), reason: reason.into() }
}

/// The JSON part of the payload.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Meta {
    /// The build that wrote it, for people reading a file.
    writer: String,
    /// The scene as TOML.
    scene: String,
    /// The heightmap's shape, its elevations following the particle arrays.
    heightmap: Option<MapShape>,
    /// Water particles in the arrays.
    particles: u64,
    /// Whether the arrays carry each particle's smoothing length.
    smoothing: bool,
    objects: Vec<SavedObject>,
    bodies: Vec<SavedBody>,
    time: f64,
    outflow_volume: f64,
    next_id: u64,
    next_particle: u32,
    steps: SavedSteps,
    run: RunState,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct MapShape {
    nx: u64,
    ny: u64,
    min: [f64; 2],
    max: [f64; 2],
}

impl Snapshot {
    /// The snapshot as bytes; refused (as a decoder would refuse it) where its description
    /// passes [`MAX_DESCRIPTION_BYTES`].
    pub fn encode(&self) -> Result<Vec<u8>, SnapshotError> {
        let p = &self.particles;
        let mut scene = self.scene.clone();
        let map = scene.terrain.map.take();
        let meta = Meta {
            writer: format!("swp {}", env!("CARGO_PKG_VERSION")),
            scene: scene.to_toml(),
            heightmap: map.as_ref().map(|m| MapShape {
                nx: m.nx as u64,
                ny: m.ny as u64,
                min: m.min.to_array(),
                max: m.max.to_array(),
            }),
            particles: p.len() as u64,
            smoothing: !p.smoothing.is_empty(),
            objects: self.objects.clone(),
            bodies: self.bodies.clone(),
            time: self.time,
            outflow_volume: self.outflow_volume,
            next_id: self.next_id,
            next_particle: self.next_particle,
            steps: self.steps,
            run: self.run.clone(),
        };
        let json = serde_json::to_vec(&meta).expect("a snapshot's description always serialises");
        check_description(json.len())?;
        let cells = map.as_ref().map_or(0, |m| m.data.len());
        let mut payload = Vec::with_capacity(4 + json.len() + p.len() * PARTICLE_BYTES as usize + 4 * cells);
        payload.extend((json.len() as u32).to_le_bytes());
        payload.extend(&json);
        let vec2s = |v: &[Vec2], out: &mut Vec<u8>| {
            v.iter().for_each(|x| x.to_array().iter().for_each(|c| out.extend(c.to_le_bytes())))
        };
        let f32s = |v: &[f32], out: &mut Vec<u8>| v.iter().for_each(|x| out.extend(x.to_le_bytes()));
        vec2s(&p.pos, &mut payload);
        vec2s(&p.vel, &mut payload);
        f32s(&p.vol, &mut payload);
        p.id.iter().for_each(|x| payload.extend(x.to_le_bytes()));
        f32s(&p.smoothing, &mut payload);
        if let Some(m) = &map {
            f32s(&m.data, &mut payload);
        }
        let compressed = compress(&payload);
        let mut out = Vec::with_capacity(HEADER_BYTES + compressed.len());
        out.extend(MAGIC);
        out.extend(FORMAT_VERSION.to_le_bytes());
        out.extend(0u32.to_le_bytes());
        out.extend((payload.len() as u64).to_le_bytes());
        out.extend(compressed);
        Ok(out)
    }

    /// Reads a snapshot, refusing anything damaged, newer or over `limits`, and a scene that
    /// does not validate. [`Snapshot::check`] (which `World::restore` runs) checks the state
    /// against the scene.
    pub fn decode(bytes: &[u8], limits: &Limits) -> Result<Snapshot, SnapshotError> {
        if bytes.len() < MAGIC.len() || bytes[..MAGIC.len()] != MAGIC {
            return Err(SnapshotError::NotASnapshot);
        }
        if bytes.len() < HEADER_BYTES {
            return Err(corrupt(format!("{} bytes is shorter than the {HEADER_BYTES}-byte header", bytes.len())));
        }
        let word = |at: usize| u32::from_le_bytes(bytes[at..at + 4].try_into().expect("four bytes"));
        let (version, flags) = (word(8), word(12));
        if version > FORMAT_VERSION {
            return Err(SnapshotError::NewerVersion { version });
        }
        if version == 0 || flags != 0 {
            return Err(corrupt(format!("version {version} with flags {flags:#x} is no format swp ever wrote")));
        }
        let length = u64::from_le_bytes(bytes[16..24].try_into().expect("eight bytes"));
        if length > limits.max_bytes {
            let hint = " (the particle and terrain limits set it)";
            return Err(SnapshotError::TooLarge {
                what: "payload bytes",
                count: length,
                limit: limits.max_bytes,
                hint,
            });
        }
        let payload = decompress(&bytes[HEADER_BYTES..], length)?;
        if payload.len() as u64 != length {
            return Err(corrupt(format!("the payload holds {} bytes, the header says {length}", payload.len())));
        }
        let mut r = Reader { bytes: &payload, at: 0 };
        let json_len = u32::from_le_bytes(r.take(4, "the description's length")?.try_into().expect("four bytes"));
        check_description(json_len as usize)?;
        let meta: Meta = serde_json::from_slice(r.take(json_len as usize, "the description")?)
            .map_err(|e| corrupt(format!("the description does not parse: {e}")))?;
        let n = meta.particles;
        if n > limits.max_particles {
            let hint = " (limits.max_particles_per_scene)";
            return Err(SnapshotError::TooLarge { what: "particles", count: n, limit: limits.max_particles, hint });
        }
        let n = n as usize;
        let particles = Particles {
            pos: r.vec2s(n, "positions")?,
            vel: r.vec2s(n, "velocities")?,
            vol: r.f32s(n, "volumes")?,
            id: r.u32s(n, "ids")?,
            smoothing: if meta.smoothing { r.f32s(n, "smoothing lengths")? } else { Vec::new() },
            ..Particles::default()
        };
        let mut scene = Scene::from_toml(&meta.scene)?;
        if let Some(shape) = &meta.heightmap {
            let cells = shape.nx.saturating_mul(shape.ny);
            if cells > limits.max_terrain_cells {
                let (limit, hint) = (limits.max_terrain_cells, " (limits.max_terrain_cells)");
                return Err(SnapshotError::TooLarge { what: "heightmap cells", count: cells, limit, hint });
            }
            let data = r.f32s(cells as usize, "heightmap")?;
            let (min, max) = (DVec2::from(shape.min), DVec2::from(shape.max));
            let map = Heightmap::new("terrain.heightmap", shape.nx as usize, shape.ny as usize, min, max, data)?;
            scene.terrain.map = Some(map);
            scene.validate()?;
        }
        if r.at != payload.len() {
            return Err(corrupt(format!("{} bytes follow the last array", payload.len() - r.at)));
        }
        let snapshot = Snapshot {
            scene,
            particles,
            objects: meta.objects,
            bodies: meta.bodies,
            time: meta.time,
            outflow_volume: meta.outflow_volume,
            next_id: meta.next_id,
            next_particle: meta.next_particle,
            steps: meta.steps,
            run: meta.run,
        };
        Ok(snapshot)
    }

    /// Refuses values no solver of the scene could have left: what a restored solver would
    /// otherwise step from (a particle outside the domain, a speed past the bounds, two
    /// particles with one id, ids for more or fewer bodies than the scene has).
    pub fn check(&self) -> Result<(), SnapshotError> {
        let finite_at_least_0 = |what: &str, v: f64| match v.is_finite() && v >= 0.0 {
            true => Ok(()),
            false => Err(invalid(what, format!("must be a finite number of at least 0, got {v}"))),
        };
        let most = |what: &str, v: f64| match v <= MAX_TIME {
            true => Ok(()),
            false => Err(invalid(what, format!("must be at most {MAX_TIME:e} s, got {v}"))),
        };
        finite_at_least_0("time", self.time)?;
        most("time", self.time)?;
        most("run.requested_time", self.run.requested_time)?;
        finite_at_least_0("outflow_volume", self.outflow_volume)?;
        finite_at_least_0("steps.dt_min", self.steps.dt_min)?;
        finite_at_least_0("steps.dt_max", self.steps.dt_max)?;
        finite_at_least_0("run.requested_time", self.run.requested_time)?;
        let f = self.run.real_time_factor;
        if !(f.is_finite() && f > 0.0) {
            return Err(invalid("run.real_time_factor", format!("must be a positive number, got {f}")));
        }
        self.check_particles()?;
        self.check_ids()?;
        for (k, o) in self.objects.iter().enumerate() {
            let m = &o.motion;
            let within = |v: f64, most: f64| v.is_finite() && v.abs() <= most;
            let ok = m.position.to_array().iter().all(|&x| within(x, bounds::MAX_COORDINATE))
                && m.angle.is_finite()
                && m.velocity.to_array().iter().all(|&v| within(v, bounds::MAX_SPEED))
                && within(m.angular_velocity, bounds::MAX_ANGULAR_SPEED);
            if !ok {
                return Err(invalid(
                    format!("objects[{k}].motion"),
                    format!("is not finite or past the scene bounds: {m:?}"),
                ));
            }
        }
        Ok(())
    }

    fn check_particles(&self) -> Result<(), SnapshotError> {
        let p = &self.particles;
        let size = self.scene.extent().as_vec2();
        let area = self.scene.extent().x * self.scene.extent().y;
        let most_volume = (bounds::MAX_DEPTH * area) as f32;
        for k in 0..p.len() {
            let (x, v, vol) = (p.pos[k], p.vel[k], p.vol[k]);
            if !(x.is_finite() && x.cmpge(Vec2::ZERO).all() && x.cmple(size).all()) {
                return Err(invalid(format!("particle {k}"), format!("lies outside the domain: {x} from its minimum")));
            }
            if !(v.is_finite() && v.abs().max_element() as f64 <= bounds::MAX_SPEED) {
                return Err(invalid(format!("particle {k}"), format!("has a velocity past the scene bounds: {v}")));
            }
            if !(vol.is_finite() && vol > 0.0 && vol <= most_volume) {
                return Err(invalid(format!("particle {k}"), format!("has a volume of {vol} m³")));
            }
        }
        let params = Params::of(&self.scene);
        match (params.adaptive, p.smoothing.is_empty()) {
            (Some(a), _) => {
                if p.smoothing.len() != p.len() {
                    return Err(invalid(
                        "smoothing lengths",
                        "the scene's smoothing is adaptive: every particle needs one",
                    ));
                }
                let (lo, hi) = a.law.bounds();
                if let Some(k) = p.smoothing.iter().position(|&s| !(s == 0.0 || (lo..=hi).contains(&s))) {
                    let s = p.smoothing[k];
                    return Err(invalid(
                        format!("particle {k}"),
                        format!("has a smoothing length of {s} m, outside [{lo}, {hi}]"),
                    ));
                }
            }
            (None, false) => return Err(invalid("smoothing lengths", "the scene's smoothing length is fixed")),
            (None, true) => {}
        }
        Ok(())
    }

    /// Ids: each particle's unique and below `next_particle`; bodies' ranges ascending and
    /// apart; body and object ids unique, from 1 and below `next_id`; one per body and object.
    fn check_ids(&self) -> Result<(), SnapshotError> {
        let mut ids = self.particles.id.clone();
        ids.sort_unstable();
        if let Some(w) = ids.windows(2).find(|w| w[0] == w[1]) {
            return Err(invalid("particle ids", format!("{} is given to two particles", w[0])));
        }
        if let Some(&last) = ids.last() {
            if last >= self.next_particle {
                return Err(invalid(
                    "particle ids",
                    format!("{last} is not below next_particle {}", self.next_particle),
                ));
            }
        }
        let (water, objects) = (self.scene.water.len(), self.scene.object.len());
        if self.bodies.len() != water || self.objects.len() != objects {
            return Err(invalid(
                "ids",
                format!(
                    "{} body and {} object ids for a scene of {water} bodies and {objects} objects",
                    self.bodies.len(),
                    self.objects.len()
                ),
            ));
        }
        let mut end = 0;
        for (k, b) in self.bodies.iter().enumerate() {
            if b.first < end || b.end < b.first || b.end > self.next_particle {
                return Err(invalid(
                    format!("bodies[{k}]"),
                    format!("particle ids {}..{} overlap or run past the others", b.first, b.end),
                ));
            }
            end = b.end;
        }
        let mut all: Vec<u64> = self.bodies.iter().map(|b| b.id).chain(self.objects.iter().map(|o| o.id)).collect();
        all.sort_unstable();
        if all.first() == Some(&0)
            || all.windows(2).any(|w| w[0] == w[1])
            || all.last().is_some_and(|&l| l >= self.next_id)
        {
            return Err(invalid(
                "ids",
                format!("body and object ids must be unique, from 1 and below next_id {}", self.next_id),
            ));
        }
        Ok(())
    }
}

fn check_description(bytes: usize) -> Result<(), SnapshotError> {
    match bytes <= MAX_DESCRIPTION_BYTES {
        true => Ok(()),
        false => Err(SnapshotError::TooLarge {
            what: "description bytes",
            count: bytes as u64,
            limit: MAX_DESCRIPTION_BYTES as u64,
            hint: "",
        }),
    }
}

fn compress(payload: &[u8]) -> Vec<u8> {
    let mut c = zstd::bulk::Compressor::new(LEVEL).expect("a zstd compressor at a valid level");
    c.set_parameter(zstd::zstd_safe::CParameter::ChecksumFlag(true)).expect("zstd takes its checksum flag");
    c.compress(payload).expect("compressing into a growing buffer")
}

/// The payload, at most `length` bytes of it (checked against the limits before this), read
/// as a stream and checked against the frame's content checksum at its end.
fn decompress(compressed: &[u8], length: u64) -> Result<Vec<u8>, SnapshotError> {
    use std::io::Read;
    let fail = |e: std::io::Error| corrupt(format!("the compressed payload does not decode ({e})"));
    let decoder = zstd::stream::read::Decoder::with_buffer(compressed).map_err(fail)?;
    // The claimed length, bounded by the limits, is what the budget charges: reserved at once
    // rather than grown by doubling past it.
    let mut payload = Vec::with_capacity(length as usize);
    decoder.take(length.saturating_add(1)).read_to_end(&mut payload).map_err(fail)?;
    Ok(payload)
}

/// Reads the payload front to back; running out is corruption, naming what was cut short.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], SnapshotError> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len());
        let end = end.ok_or_else(|| corrupt(format!("the payload ends inside {what}")))?;
        let out = &self.bytes[self.at..end];
        self.at = end;
        Ok(out)
    }

    fn words(&mut self, n: usize, what: &str) -> Result<impl Iterator<Item = [u8; 4]> + 'a, SnapshotError> {
        let bytes = self.take(n.checked_mul(4).ok_or_else(|| corrupt(format!("{what}: too many")))?, what)?;
        Ok(bytes.chunks_exact(4).map(|c| c.try_into().expect("four bytes")))
    }

    fn f32s(&mut self, n: usize, what: &str) -> Result<Vec<f32>, SnapshotError> {
        Ok(self.words(n, what)?.map(f32::from_le_bytes).collect())
    }

    fn u32s(&mut self, n: usize, what: &str) -> Result<Vec<u32>, SnapshotError> {
        Ok(self.words(n, what)?.map(u32::from_le_bytes).collect())
    }

    fn vec2s(&mut self, n: usize, what: &str) -> Result<Vec<Vec2>, SnapshotError> {
        let flat = self.f32s(n.checked_mul(2).ok_or_else(|| corrupt(format!("{what}: too many")))?, what)?;
        Ok(flat.chunks_exact(2).map(|c| Vec2::new(c[0], c[1])).collect())
    }
}
