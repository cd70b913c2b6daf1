//! Shared-memory height maps for renderers on the same machine, through iceoryx2 0.10.
//!
//! A scene with the path on publishes each height field on an iceoryx2 publish-subscribe
//! service of `[f32]` (row-major, `nx · ny` cells) with a [`FrameHeader`] user header, and the
//! objects (state and outline) on a sibling service of `[ShmObject]` under the same header. The
//! raster is written straight into the loaned sample (the CPU backend gathers into it; the GPU
//! backend copies its mapped read-back into it): there is no other copy, and a renderer maps
//! the sample without one.
//!
//! Service names: `{prefix}/{scene_id}/height`, `{prefix}/{scene_id}/objects` and
//! `{prefix}/{scene_id}/terrain` (the bed at the height field's cells, under the same header,
//! published when the path opens and after every change of the terrain: what a renderer draws
//! the ground from), with the daemon's `[shm] prefix` (default `swp`), e.g. `swp/scene-1/height`.
//!
//! The publisher never waits for a reader:
//! - *safe overflow* is on: a subscriber that does not keep up loses its oldest frame, the
//!   publisher never blocks;
//! - every buffer is bounded, so the shared memory a scene takes is fixed when the path is
//!   turned on ([`HeightPublisher::shared_memory_bytes`]);
//! - dead nodes (a renderer killed with SIGKILL, a daemon that crashed) are cleaned up when a
//!   publisher opens and every [`ShmSettings::cleanup_seconds`] after, so their connections
//!   and samples come back, and a restarted daemon reopens the services of its scenes.

use std::time::{Duration, Instant};

use glam::DVec2;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSub;
use serde::Deserialize;

use crate::field::RasterSpec;
use crate::solver::objects::ObjectAt;
use crate::solver::ObjectMotion;

/// The service type: inter-process, and safe to move between threads (a scene's publisher
/// lives on its worker thread, created from a request).
pub type Ipc = ipc_threadsafe::Service;

/// Header of every shared-memory frame. Mirrored by `clients/python/swp_client/shm.py`; the
/// type name is part of the contract: a subscriber must use the same one.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("SwpFrameHeader")]
#[repr(C)]
pub struct FrameHeader {
    /// 0, 1, 2, … from when the path was turned on; a gap is a frame the reader missed.
    pub sequence: u64,
    /// Simulated time of the field, s.
    pub time: f64,
    /// World x of the lower-left corner of cell (0, 0), m.
    pub origin_x: f64,
    /// World y of that corner, m.
    pub origin_y: f64,
    /// Cell size, m.
    pub cell: f64,
    /// Columns.
    pub nx: u32,
    /// Rows.
    pub ny: u32,
    /// Wall clock when the field was ready and went out, µs since the Unix epoch (latency).
    pub published_unix_micros: u64,
    /// Objects published for this frame on the sibling service (sent before the
    /// heights, so a reader holding this frame finds them there); 0: none.
    pub objects: u32,
    /// Padding, 0.
    pub reserved: u32,
    /// The scene id, UTF-8, NUL-padded.
    pub scene_id: [u8; 32],
}

impl FrameHeader {
    /// The scene id as text.
    pub fn scene_id(&self) -> String {
        let end = self.scene_id.iter().position(|&b| b == 0).unwrap_or(self.scene_id.len());
        String::from_utf8_lossy(&self.scene_id[..end]).into_owned()
    }
}

/// Most vertices of one object outline (a circle is drawn as this many).
pub const OUTLINE_VERTICES: usize = 32;

/// One object at the frame's time: its state, as an object stream's frame gives it, and its
/// outline, in world coordinates. Mirrored by `clients/python/swp_client/shm.py`; the type name
/// is part of the contract.
///
/// The pose and velocity are the solver's own, free to read. The load and the surface under
/// the centroid cost a visit of the water (on the GPU the loads pass, and a read-back of the
/// state for the surface's sample), so they are computed only for a frame made while some
/// reader is subscribed to the objects service, and are NaN in a frame made while none was
/// (which a reader that connects later may find in the history): see [`ShmObject::has_load`].
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("SwpObject")]
#[repr(C)]
pub struct ShmObject {
    /// The object's id in the scene.
    pub object_id: u64,
    /// Vertices used, at most [`OUTLINE_VERTICES`].
    pub vertices: u32,
    /// Padding, 0.
    pub reserved: u32,
    /// Centroid, m.
    pub position: [f64; 2],
    /// Orientation, rad.
    pub angle: f64,
    /// Centroid velocity, m/s.
    pub velocity: [f64; 2],
    /// rad/s, counter-clockwise.
    pub angular_velocity: f64,
    /// The water's force on the object, N (NaN: not computed for this frame).
    pub force: [f64; 2],
    /// The water's torque about the centroid, N·m (NaN: not computed).
    pub torque: f64,
    /// Free-surface elevation under the centroid, m (NaN: not computed).
    pub surface: f64,
    /// Its gradient there (NaN: not computed).
    pub surface_gradient: [f64; 2],
    /// Outline vertices `(x, y)`, m, counter-clockwise; those past `vertices` are 0.
    pub xy: [[f32; 2]; OUTLINE_VERTICES],
}

impl Default for ShmObject {
    fn default() -> ShmObject {
        ShmObject {
            object_id: 0,
            vertices: 0,
            reserved: 0,
            position: [0.0; 2],
            angle: 0.0,
            velocity: [0.0; 2],
            angular_velocity: 0.0,
            force: [f64::NAN; 2],
            torque: f64::NAN,
            surface: f64::NAN,
            surface_gradient: [f64::NAN; 2],
            xy: [[0.0; 2]; OUTLINE_VERTICES],
        }
    }
}

impl ShmObject {
    /// Object `object_id` in `motion` with its outline through `points` (the first
    /// [`OUTLINE_VERTICES`]), its load and surface not computed.
    pub fn new(object_id: u64, motion: &ObjectMotion, points: &[DVec2]) -> ShmObject {
        let mut o = ShmObject {
            object_id,
            position: motion.position.to_array(),
            angle: motion.angle,
            velocity: motion.velocity.to_array(),
            angular_velocity: motion.angular_velocity,
            ..ShmObject::default()
        };
        for (slot, p) in o.xy.iter_mut().zip(points) {
            *slot = p.as_vec2().to_array();
        }
        o.vertices = points.len().min(OUTLINE_VERTICES) as u32;
        o
    }

    /// Fills in the load and the surface of `at` (the same object's state, at the same time).
    pub fn with_load(mut self, at: &ObjectAt) -> ShmObject {
        self.force = at.state.force;
        self.torque = at.state.torque;
        self.surface = at.surface;
        self.surface_gradient = at.surface_gradient;
        self
    }

    /// Whether this frame carries the load and the surface.
    pub fn has_load(&self) -> bool {
        !self.torque.is_nan()
    }

    /// The outline's vertices in use.
    pub fn points(&self) -> &[[f32; 2]] {
        &self.xy[..(self.vertices as usize).min(OUTLINE_VERTICES)]
    }
}

/// `[shm]` of the daemon's config: names and sizes of the shared-memory path.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ShmSettings {
    /// Whether scenes may turn the path on at all.
    pub enabled: bool,
    /// First part of every service name: `{prefix}/{scene_id}/height`.
    pub prefix: String,
    /// Renderers per scene at once.
    pub max_subscribers: usize,
    /// Frames queued per renderer before the oldest is overwritten.
    pub subscriber_buffer: usize,
    /// Frames one renderer may hold at once (the one it draws and the next).
    pub subscriber_borrowed: usize,
    /// Seconds between sweeps for dead nodes.
    pub cleanup_seconds: f64,
}

impl Default for ShmSettings {
    fn default() -> ShmSettings {
        ShmSettings {
            enabled: true,
            prefix: "swp".into(),
            max_subscribers: 4,
            subscriber_buffer: 2,
            subscriber_borrowed: 2,
            cleanup_seconds: 1.0,
        }
    }
}

/// Frames the publisher keeps for a renderer that connects later (a paused scene still shows).
const HISTORY: usize = 1;
/// Samples the publisher loans at once: it writes one frame at a time.
const LOANED: usize = 1;

impl ShmSettings {
    /// Checks the values; the error names the key.
    pub fn check(&self) -> Result<(), ShmError> {
        let bad = |key: &str, why: &str| Err(ShmError::Settings(format!("shm.{key} {why}")));
        if self.prefix.is_empty() || self.prefix.contains(char::is_whitespace) {
            return bad("prefix", "must be non-empty, without spaces");
        }
        if self.max_subscribers == 0 || self.subscriber_buffer == 0 || self.subscriber_borrowed == 0 {
            return bad("max_subscribers, subscriber_buffer and subscriber_borrowed", "must be at least 1");
        }
        if !(self.cleanup_seconds.is_finite() && self.cleanup_seconds > 0.0) {
            return bad("cleanup_seconds", "must be positive");
        }
        Ok(())
    }

    /// The height service of a scene.
    pub fn height_service(&self, scene_id: &str) -> String {
        format!("{}/{scene_id}/height", self.prefix)
    }

    /// The objects service of a scene.
    pub fn objects_service(&self, scene_id: &str) -> String {
        format!("{}/{scene_id}/objects", self.prefix)
    }

    /// The ground service of a scene.
    pub fn terrain_service(&self, scene_id: &str) -> String {
        format!("{}/{scene_id}/terrain", self.prefix)
    }

    /// Samples in a publisher's data segment: every renderer's queue and borrowed frames, the
    /// history and the publisher's own loan (iceoryx2 sizes the segment exactly so).
    pub fn samples(&self) -> usize {
        self.max_subscribers * (self.subscriber_buffer + self.subscriber_borrowed) + HISTORY + LOANED
    }

    /// Shared memory a publisher of frames of `cells` cells holds in its height and ground
    /// segments, bytes: [`samples`](Self::samples) frames of `cells` f32 and a header, in each.
    pub fn frame_segments_bytes(&self, cells: usize) -> u64 {
        2 * self.samples() as u64 * (4 * cells as u64 + std::mem::size_of::<FrameHeader>() as u64)
    }
}

/// What went wrong on the shared-memory path.
#[derive(Debug, thiserror::Error)]
pub enum ShmError {
    /// A setting is out of range.
    #[error("{0}")]
    Settings(String),
    /// The service name is not one iceoryx2 accepts.
    #[error("shared memory: bad service name {name:?}: {reason}")]
    Name {
        /// The name.
        name: String,
        /// iceoryx2's reason.
        reason: String,
    },
    /// Creating the node, the service or a port failed.
    #[error("shared memory: opening {what} failed: {reason}")]
    Open {
        /// What was being opened.
        what: String,
        /// iceoryx2's reason.
        reason: String,
    },
    /// The field could not be rastered (a GPU read-back failed); nothing was sent.
    #[error(transparent)]
    Raster(#[from] crate::solver::DeviceError),
    /// Loaning, sending or receiving a sample failed.
    #[error("shared memory: {what} failed: {reason}")]
    Transfer {
        /// The operation.
        what: &'static str,
        /// iceoryx2's reason.
        reason: String,
    },
}

fn open_err(what: impl Into<String>) -> impl FnOnce(&dyn std::fmt::Debug) -> ShmError {
    let what = what.into();
    move |e| ShmError::Open { what, reason: format!("{e:?}") }
}

fn transfer_err(what: &'static str) -> impl FnOnce(&dyn std::fmt::Debug) -> ShmError {
    move |e| ShmError::Transfer { what, reason: format!("{e:?}") }
}

fn service_name(name: &str) -> Result<ServiceName, ShmError> {
    ServiceName::new(name).map_err(|e| ShmError::Name { name: name.into(), reason: format!("{e:?}") })
}

/// A node that leaves signals to the program (swpd handles SIGINT/SIGTERM itself). iceoryx2
/// logs errors only, unless `IOX2_LOG_LEVEL` says otherwise (its one warning on every start is that no
/// config file was loaded, which is how swpd runs it).
pub fn node() -> Result<Node<Ipc>, ShmError> {
    static LOG: std::sync::Once = std::sync::Once::new();
    LOG.call_once(|| set_log_level_from_env_or(LogLevel::Error));
    NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(|e| open_err("the iceoryx2 node")(&e))
}

/// Microseconds since the Unix epoch.
pub fn unix_micros() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_micros() as u64)
}

/// Removes what dead nodes (killed renderers, crashed daemons) left in shared memory.
pub fn remove_dead_nodes() -> Result<(), ShmError> {
    cleanup(&node()?);
    Ok(())
}

/// Removes what dead nodes left behind.
fn cleanup(node: &Node<Ipc>) {
    let state = node.try_cleanup_dead_nodes();
    if state.cleanups > 0 || state.failed_cleanups > 0 {
        tracing::info!(cleaned = state.cleanups, failed = state.failed_cleanups, "shared memory: dead nodes removed");
    }
}

/// Longest a scene with the path on goes between [`HeightPublisher::tend`] calls while it
/// does not step: a renderer that subscribes to a paused scene sees its field this soon.
pub const TEND_EVERY: Duration = Duration::from_millis(20);

/// Opens (or creates) the service `name` of `[P]` under a [`FrameHeader`], sized by
/// `settings`, never blocking its publisher.
fn pubsub<P: std::fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<Ipc>,
    name: &str,
    settings: &ShmSettings,
) -> Result<PubSub<Ipc, [P], FrameHeader>, ShmError> {
    node.service_builder(&service_name(name)?)
        .publish_subscribe::<[P]>()
        .user_header::<FrameHeader>()
        .enable_safe_overflow(true)
        .max_publishers(1)
        .max_subscribers(settings.max_subscribers)
        .subscriber_max_borrowed_samples(settings.subscriber_borrowed)
        .subscriber_max_buffer_size(settings.subscriber_buffer)
        .history_size(HISTORY)
        .open_or_create()
        .map_err(|e| open_err(name)(&e))
}

/// The one publisher of `service`, for slices of `len` (growing by `strategy`).
fn publisher<P: std::fmt::Debug + ZeroCopySend + 'static>(
    service: &PubSub<Ipc, [P], FrameHeader>,
    name: &str,
    len: usize,
    strategy: AllocationStrategy,
) -> Result<Publisher<Ipc, [P], FrameHeader>, ShmError> {
    service
        .publisher_builder()
        .initial_max_slice_len(len)
        .allocation_strategy(strategy)
        .max_loaned_samples(LOANED)
        .create()
        .map_err(|e| open_err(format!("the publisher of {name}"))(&e))
}

/// A scene's shared-memory publisher: the height, objects and ground services.
pub struct HeightPublisher {
    node: Node<Ipc>,
    heights_service: PubSub<Ipc, [f32], FrameHeader>,
    heights: Publisher<Ipc, [f32], FrameHeader>,
    objects_service: PubSub<Ipc, [ShmObject], FrameHeader>,
    objects: Publisher<Ipc, [ShmObject], FrameHeader>,
    _terrain_service: PubSub<Ipc, [f32], FrameHeader>,
    terrain: Publisher<Ipc, [f32], FrameHeader>,
    /// Grounds sent: the sequence number of the next.
    terrain_sequence: u64,
    names: (String, String, String),
    spec: RasterSpec,
    rate: f64,
    scene_id: [u8; 32],
    bytes: u64,
    cleanup_every: Duration,
    last_cleanup: Instant,
    /// Next sequence number.
    pub sequence: u64,
    /// Simulated time the next frame is due at.
    pub due: f64,
    /// Frames sent.
    pub sent: u64,
    /// Frames that fell due but could not be loaned or sent.
    pub failed: u64,
}

impl std::fmt::Debug for HeightPublisher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HeightPublisher")
            .field("names", &self.names)
            .field("spec", &self.spec)
            .field("rate", &self.rate)
            .field("sequence", &self.sequence)
            .finish_non_exhaustive()
    }
}

impl HeightPublisher {
    /// Opens (or, after a crash, reopens) the services of scene `scene_id` for frames of
    /// `spec` at `rate` per simulated second; the first frame is due at once.
    pub fn open(settings: &ShmSettings, scene_id: &str, spec: RasterSpec, rate: f64) -> Result<Self, ShmError> {
        settings.check()?;
        if spec.nx * spec.ny == 0 {
            return Err(ShmError::Settings("shared memory: the frame has no cells".into()));
        }
        let node = node()?;
        // A crashed daemon's publisher would hold the service's only publisher place.
        cleanup(&node);
        let names =
            (settings.height_service(scene_id), settings.objects_service(scene_id), settings.terrain_service(scene_id));
        let heights_service = pubsub::<f32>(&node, &names.0, settings)?;
        let heights = publisher(&heights_service, &names.0, spec.nx * spec.ny, AllocationStrategy::Static)?;
        let objects_service = pubsub::<ShmObject>(&node, &names.1, settings)?;
        let objects = publisher(&objects_service, &names.1, 4, AllocationStrategy::PowerOfTwo)?;
        let terrain_service = pubsub::<f32>(&node, &names.2, settings)?;
        let terrain = publisher(&terrain_service, &names.2, spec.nx * spec.ny, AllocationStrategy::Static)?;
        let mut id = [0u8; 32];
        let n = scene_id.len().min(id.len());
        id[..n].copy_from_slice(&scene_id.as_bytes()[..n]);
        tracing::info!(service = %names.0, nx = spec.nx, ny = spec.ny, rate, "shared memory: publishing");
        Ok(HeightPublisher {
            node,
            heights_service,
            heights,
            objects_service,
            objects,
            _terrain_service: terrain_service,
            terrain,
            terrain_sequence: 0,
            names,
            spec,
            rate,
            scene_id: id,
            bytes: settings.frame_segments_bytes(spec.nx * spec.ny),
            cleanup_every: Duration::from_secs_f64(settings.cleanup_seconds),
            last_cleanup: Instant::now(),
            sequence: 0,
            due: f64::NEG_INFINITY,
            sent: 0,
            failed: 0,
        })
    }

    /// The height service's name.
    pub fn service_name(&self) -> &str {
        &self.names.0
    }

    /// The objects service's name.
    pub fn objects_service_name(&self) -> &str {
        &self.names.1
    }

    /// The ground service's name.
    pub fn terrain_service_name(&self) -> &str {
        &self.names.2
    }

    /// Publishes the ground of simulated `time`: `bed` at the frames' cells (zeros over a flat
    /// bed), under a header whose sequence counts the grounds sent. The service keeps it in its
    /// history, so a renderer that connects later gets it at once.
    pub fn publish_terrain(&mut self, time: f64, bed: &[f32]) -> Result<(), ShmError> {
        let mut header = self.claim_header(self.terrain_sequence, time, 0);
        self.terrain_sequence += 1;
        let mut sample = self.terrain.loan_slice(self.spec.nx * self.spec.ny).map_err(|e| transfer_err("loan")(&e))?;
        sample.payload_mut().copy_from_slice(bed);
        header.published_unix_micros = unix_micros();
        *sample.user_header_mut() = header;
        sample.send().map_err(|e| transfer_err("send")(&e))?;
        Ok(())
    }

    /// The cells each frame covers.
    pub fn spec(&self) -> &RasterSpec {
        &self.spec
    }

    /// Shared memory the height and ground frames take: every sample of their two data
    /// segments, fixed when the path opens (the objects' segment, sized by the objects, is not
    /// counted).
    pub fn shared_memory_bytes(&self) -> u64 {
        self.bytes
    }

    /// Renderers connected now.
    pub fn subscribers(&self) -> usize {
        self.heights_service.dynamic_config().number_of_subscribers()
    }

    /// Readers subscribed to the objects service now: without one, a frame's objects carry no
    /// load and no surface (see [`ShmObject`]).
    pub fn object_readers(&self) -> usize {
        self.objects_service.dynamic_config().number_of_subscribers()
    }

    /// Housekeeping between frames, for a scene that is paused or waits for `Step`: connects
    /// renderers that subscribed since the last frame (they get the newest frame from the
    /// history at once) and sweeps dead nodes every [`ShmSettings::cleanup_seconds`]. Cheap:
    /// the scene worker calls it at least every [`TEND_EVERY`].
    pub fn tend(&mut self) {
        self.sweep();
        for (what, r) in [
            ("objects", self.objects.update_connections()),
            ("heights", self.heights.update_connections()),
            ("terrain", self.terrain.update_connections()),
        ] {
            if let Err(e) = r {
                tracing::debug!(?e, what, "shared memory: updating connections failed");
            }
        }
    }

    /// Cleans up dead nodes if the sweep is due.
    fn sweep(&mut self) {
        if self.last_cleanup.elapsed() >= self.cleanup_every {
            cleanup(&self.node);
            self.last_cleanup = Instant::now();
        }
    }

    /// Whether a frame is due at simulated `time`.
    pub fn is_due(&self, time: f64) -> bool {
        time >= self.due - crate::solver::TIME_SLACK
    }

    /// Publishes the frame of simulated `time`: `raster` writes the field into the loaned
    /// sample (a raster that fails sends nothing); `objects` are the scene's (none: no
    /// objects sample).
    pub fn publish(
        &mut self,
        time: f64,
        raster: impl FnOnce(&RasterSpec, &mut [f32]) -> Result<(), crate::solver::DeviceError>,
        objects: &[ShmObject],
    ) -> Result<(), ShmError> {
        let header = self.claim(time, objects.len());
        self.send(header, raster, objects)
    }

    /// Takes the next frame, of simulated `time` with `objects` objects, for a [`send`]
    /// that may come later (a GPU read-back in flight): the sequence and the next due time
    /// advance now, whether or not the frame goes out, so a reader sees any gap.
    ///
    /// [`send`]: HeightPublisher::send
    pub fn claim(&mut self, time: f64, objects: usize) -> FrameHeader {
        self.sweep();
        let header = self.claim_header(self.sequence, time, objects);
        self.sequence += 1;
        self.due = crate::field::next_due(time, self.rate);
        header
    }

    /// The header of frame `sequence` at `time` over this publisher's cells.
    fn claim_header(&self, sequence: u64, time: f64, objects: usize) -> FrameHeader {
        FrameHeader {
            sequence,
            time,
            origin_x: self.spec.origin.x,
            origin_y: self.spec.origin.y,
            cell: self.spec.cell,
            nx: self.spec.nx as u32,
            ny: self.spec.ny as u32,
            published_unix_micros: 0,
            objects: objects as u32,
            reserved: 0,
            scene_id: self.scene_id,
        }
    }

    /// Sends a claimed frame: the objects, then the heights `raster` writes into the loaned
    /// sample. Counted as sent or failed.
    pub fn send(
        &mut self,
        header: FrameHeader,
        raster: impl FnOnce(&RasterSpec, &mut [f32]) -> Result<(), crate::solver::DeviceError>,
        objects: &[ShmObject],
    ) -> Result<(), ShmError> {
        let result = self.transfer(header, raster, objects);
        match &result {
            Ok(()) => self.sent += 1,
            Err(_) => self.failed += 1,
        }
        result
    }

    fn transfer(
        &self,
        header: FrameHeader,
        raster: impl FnOnce(&RasterSpec, &mut [f32]) -> Result<(), crate::solver::DeviceError>,
        objects: &[ShmObject],
    ) -> Result<(), ShmError> {
        // Objects first: a reader that holds the heights of this frame finds them waiting.
        if !objects.is_empty() {
            let sample = self.objects.loan_slice_uninit(objects.len()).map_err(|e| transfer_err("loan")(&e))?;
            let mut sample = sample.write_from_slice(objects);
            *sample.user_header_mut() = header;
            sample.send().map_err(|e| transfer_err("send")(&e))?;
        }
        // `loan_slice` zeroes the sample (no uninitialised f32 is ever exposed); the raster
        // then writes every cell in place.
        let mut sample = self.heights.loan_slice(self.spec.nx * self.spec.ny).map_err(|e| transfer_err("loan")(&e))?;
        *sample.user_header_mut() = header;
        // A field that could not be rastered is not sent: the sample goes back unsent.
        raster(&self.spec, sample.payload_mut())?;
        sample.user_header_mut().published_unix_micros = unix_micros();
        sample.send().map_err(|e| transfer_err("send")(&e))?;
        Ok(())
    }
}

/// One received frame: the sample stays mapped (and borrowed from the publisher) while held.
pub struct Frame(Sample<Ipc, [f32], FrameHeader>);

impl Frame {
    /// The header.
    pub fn header(&self) -> &FrameHeader {
        self.0.user_header()
    }

    /// The heights, row-major, read in place from shared memory.
    pub fn heights(&self) -> &[f32] {
        self.0.payload()
    }
}

impl std::fmt::Debug for Frame {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Frame").field("header", self.header()).finish_non_exhaustive()
    }
}

/// A subscriber of the existing service `name` of `[P]` under a [`FrameHeader`].
fn subscriber<P: std::fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<Ipc>,
    name: &str,
) -> Result<Subscriber<Ipc, [P], FrameHeader>, ShmError> {
    node.service_builder(&service_name(name)?)
        .publish_subscribe::<[P]>()
        .user_header::<FrameHeader>()
        .open()
        .map_err(|e| open_err(name)(&e))?
        .subscriber_builder()
        .create()
        .map_err(|e| open_err(format!("a subscriber of {name}"))(&e))
}

/// A renderer's end: subscribes to a scene's height service (and its objects service).
pub struct HeightSubscriber {
    _node: Node<Ipc>,
    heights: Subscriber<Ipc, [f32], FrameHeader>,
    objects: Option<Subscriber<Ipc, [ShmObject], FrameHeader>>,
}

impl std::fmt::Debug for HeightSubscriber {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HeightSubscriber").finish_non_exhaustive()
    }
}

impl HeightSubscriber {
    /// Subscribes to the height service `name` (it must exist: the daemon creates it) and,
    /// if given, the objects service `objects`.
    pub fn open(name: &str, objects: Option<&str>) -> Result<HeightSubscriber, ShmError> {
        let node = node()?;
        let heights = subscriber::<f32>(&node, name)?;
        let objects = objects.map(|o| subscriber::<ShmObject>(&node, o)).transpose()?;
        Ok(HeightSubscriber { _node: node, heights, objects })
    }

    /// The oldest frame not yet received, if any.
    pub fn receive(&self) -> Result<Option<Frame>, ShmError> {
        Ok(self.heights.receive().map_err(|e| transfer_err("receive")(&e))?.map(Frame))
    }

    /// The newest objects waiting (older ones are skipped), with their frame's header.
    pub fn latest_objects(&self) -> Result<Option<(FrameHeader, Vec<ShmObject>)>, ShmError> {
        let Some(sub) = &self.objects else { return Ok(None) };
        let mut latest = None;
        while let Some(s) = sub.receive().map_err(|e| transfer_err("receive")(&e))? {
            latest = Some((*s.user_header(), s.payload().to_vec()));
        }
        Ok(latest)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_layout_is_the_documented_one() {
        // clients/python/swp_client/shm.py mirrors this layout byte for byte.
        assert_eq!(std::mem::size_of::<FrameHeader>(), 96);
        assert_eq!(std::mem::align_of::<FrameHeader>(), 8);
        assert_eq!(std::mem::size_of::<ShmObject>(), 16 + 8 * 12 + 8 * OUTLINE_VERTICES);
        assert_eq!(std::mem::align_of::<ShmObject>(), 8);
        let mut h = FrameHeader::default();
        h.scene_id[..7].copy_from_slice(b"scene-3");
        assert_eq!(h.scene_id(), "scene-3");
    }

    #[test]
    fn settings_name_services_and_size_segments() {
        let s = ShmSettings::default();
        assert_eq!(s.height_service("scene-1"), "swp/scene-1/height");
        assert_eq!(s.objects_service("scene-1"), "swp/scene-1/objects");
        assert_eq!(s.samples(), 4 * (2 + 2) + 1 + 1);
        assert!(ShmSettings { max_subscribers: 0, ..s.clone() }.check().is_err());
        assert!(ShmSettings { prefix: "a b".into(), ..s.clone() }.check().is_err());
        assert!(s.check().is_ok());
    }

    #[test]
    fn outlines_keep_at_most_the_fixed_vertex_count() {
        let pts: Vec<DVec2> = (0..40).map(|i| DVec2::new(i as f64, 1.0)).collect();
        let m = ObjectMotion::default();
        let o = ShmObject::new(7, &m, &pts);
        assert_eq!(o.points().len(), OUTLINE_VERTICES);
        assert_eq!(o.points()[3], [3.0, 1.0]);
        assert_eq!(ShmObject::new(1, &m, &pts[..3]).points().len(), 3);
    }

    #[test]
    fn an_object_carries_its_load_only_once_filled_in() {
        let m = ObjectMotion { position: DVec2::new(1.0, 2.0), angle: 0.5, ..ObjectMotion::default() };
        let o = ShmObject::new(3, &m, &[]);
        assert!(!o.has_load() && o.force[0].is_nan() && o.surface.is_nan());
        assert_eq!((o.position, o.angle), ([1.0, 2.0], 0.5));
        let state = crate::solver::objects::ObjectState::new(
            3,
            &m,
            &crate::solver::objects::Load { force: DVec2::new(4.0, -1.0), torque: 0.25 },
        );
        let o = o.with_load(&ObjectAt { state, surface: 0.1, surface_gradient: [0.0, -0.5] });
        assert!(o.has_load());
        assert_eq!((o.force, o.torque, o.surface, o.surface_gradient), ([4.0, -1.0], 0.25, 0.1, [0.0, -0.5]));
    }
}
