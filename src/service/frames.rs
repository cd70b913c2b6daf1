//! Height-field and object streams: what a stream asks for, the one-frame slot that decouples
//! the simulation from a slow reader, and the encoded frames shared between streams.
//!
//! The scene worker never waits for a reader. Each stream owns a [`Slot`] holding at most one
//! frame: publishing replaces a frame the reader has not taken yet and counts a drop, so a
//! slow reader always gets the newest frame and a stream holds at most two frames (one in the
//! slot, one in flight). Streams asking for the same region, cell, raster, codec and bound
//! share one raster and one encoding per frame time; the bytes are shared, not copied. The
//! raster is taken on the scene's thread (it reads the solver); the encoding runs on an
//! [`Encoder`] thread of the scene's own, so a large frame never delays a step.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use bytes::Bytes;
use tokio::sync::Notify;

use super::budget::Held;
use crate::field::{codec, next_due, HeightField, RasterSpec};
use crate::scene::RasterMode;
use crate::shm::unix_micros;
use crate::solver::objects::ObjectAt;
use crate::solver::{DeviceError, LaterField};

/// How a stream wants its frames encoded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Encoding {
    /// Little-endian f32.
    Raw,
    /// SWPZ within this bound, m.
    Swpz(f64),
}

/// One stream's request, checked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameSpec {
    /// Cells to raster.
    pub raster: RasterSpec,
    /// Codec.
    pub encoding: Encoding,
    /// Frames per simulated second.
    pub rate: f64,
}

impl FrameSpec {
    /// Streams with equal keys share a raster and an encoding.
    fn key(&self) -> [u64; 9] {
        let r = &self.raster;
        let (codec, bound) = match self.encoding {
            Encoding::Raw => (0, 0.0),
            Encoding::Swpz(e) => (1, e),
        };
        [
            r.origin.x.to_bits(),
            r.origin.y.to_bits(),
            r.cell.to_bits(),
            r.nx as u64,
            r.ny as u64,
            (r.mode == RasterMode::Normalized) as u64,
            codec,
            bound.to_bits(),
            (r.height == crate::field::Height::Surface) as u64,
        ]
    }
}

/// One encoded height field as a stream delivers it.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// The scene's id.
    pub scene_id: Arc<str>,
    /// 0, 1, 2, … per stream; a gap is a frame this reader missed.
    pub sequence: u64,
    /// Simulated time of the field, s.
    pub time: f64,
    /// World position of the lower-left corner of cell (0, 0), m.
    pub origin: [f64; 2],
    /// Cell size, m.
    pub cell: f64,
    /// Columns.
    pub nx: usize,
    /// Rows.
    pub ny: usize,
    /// How `data` is encoded (with SWPZ's bound).
    pub encoding: Encoding,
    /// The encoded field, shared by every stream that asked for the same.
    pub data: Bytes,
    /// Frames this stream has dropped so far.
    pub dropped: u64,
    /// Wall clock when the field was rastered, µs since the Unix epoch (latency).
    pub published_unix_micros: u64,
}

/// A frame a stream delivers, which carries the count of frames its stream dropped so far.
pub trait Counted {
    /// Stamps the stream's dropped count on the frame.
    fn set_dropped(&mut self, dropped: u64);
}

impl Counted for Frame {
    fn set_dropped(&mut self, dropped: u64) {
        self.dropped = dropped;
    }
}

/// The newest unread frame of one stream: a height field ([`Frame`]) or the objects' states
/// ([`ObjectFrame`]).
#[derive(Debug)]
pub struct Slot<T = Frame> {
    frame: Mutex<Option<T>>,
    /// Why the stream ended, if a frame's field could not be read.
    failure: Mutex<Option<DeviceError>>,
    notify: Notify,
    dropped: AtomicU64,
    closed: AtomicBool,
}

impl<T> Default for Slot<T> {
    fn default() -> Self {
        Slot {
            frame: Mutex::new(None),
            failure: Mutex::new(None),
            notify: Notify::new(),
            dropped: AtomicU64::new(0),
            closed: AtomicBool::new(false),
        }
    }
}

impl<T: Counted> Slot<T> {
    /// Puts `frame` in the slot, replacing (and counting as dropped) one not yet taken.
    /// Returns whether a frame was dropped.
    pub fn publish(&self, mut frame: T) -> bool {
        let mut held = self.frame.lock().expect("slot lock");
        let dropped = held.is_some();
        if dropped {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
        frame.set_dropped(self.dropped.load(Ordering::Relaxed));
        *held = Some(frame);
        drop(held);
        self.notify.notify_one();
        dropped
    }

    /// Ends the stream after any frame still in the slot.
    pub fn close(&self) {
        self.closed.store(true, Ordering::Release);
        self.notify.notify_one();
    }

    fn take(&self) -> Option<T> {
        self.frame.lock().expect("slot lock").take()
    }

    /// Ends the stream with `e`, after any frame still in the slot: a field the device
    /// could not deliver reaches the reader as an error, never as a frame.
    pub fn fail(&self, e: DeviceError) {
        *self.failure.lock().expect("slot lock") = Some(e);
        self.close();
    }

    /// The next frame: the one in the slot, or the next published; then the failure that
    /// ended the stream, if one did; `None` once the slot is closed and empty.
    pub async fn next(&self) -> Option<Result<T, DeviceError>> {
        loop {
            if let Some(frame) = self.take() {
                return Some(Ok(frame));
            }
            if self.closed.load(Ordering::Acquire) {
                return self.failure.lock().expect("slot lock").take().map(Err);
            }
            self.notify.notified().await;
        }
    }
}

/// One frame of an object stream: every object's state at a simulated time.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectFrame {
    /// The scene's id.
    pub scene_id: Arc<str>,
    /// 0, 1, 2, … per stream; a gap is a frame this reader missed.
    pub sequence: u64,
    /// Simulated time, s.
    pub time: f64,
    /// Each object's state (its daemon id as `id`) and the free surface under its centroid.
    pub objects: Arc<[ObjectAt]>,
    /// Frames this stream has dropped so far.
    pub dropped: u64,
    /// Wall clock when the states were read, µs since the Unix epoch (latency).
    pub published_unix_micros: u64,
}

impl Counted for ObjectFrame {
    fn set_dropped(&mut self, dropped: u64) {
        self.dropped = dropped;
    }
}

/// One object stream, as its scene's worker keeps it.
#[derive(Debug)]
pub struct ObjectSubscription {
    /// Frames per simulated second.
    pub rate: f64,
    /// Where its frames go.
    pub slot: Arc<Slot<ObjectFrame>>,
    /// The next frame's sequence number.
    pub sequence: u64,
    /// Simulated time of its next frame.
    pub due: f64,
}

impl ObjectSubscription {
    /// Whether its reader is gone (only the worker holds the slot).
    pub fn abandoned(&self) -> bool {
        Arc::strong_count(&self.slot) == 1
    }
}

/// Sends the frame at `time` to each of `subs` that is due, reading the states (`read`) once
/// for all of them and only if one is; returns how many frames went out and how many of those
/// replaced one not yet read.
pub fn publish_objects(
    subs: &mut [ObjectSubscription],
    scene_id: &str,
    time: f64,
    read: impl FnOnce() -> Result<Vec<ObjectAt>, crate::solver::StepError>,
) -> Result<(u64, u64), crate::solver::StepError> {
    let due = |s: &ObjectSubscription| time >= s.due - crate::solver::TIME_SLACK;
    if !subs.iter().any(due) {
        return Ok((0, 0));
    }
    let objects: Arc<[ObjectAt]> = read()?.into();
    let scene_id: Arc<str> = scene_id.into();
    let (mut sent, mut dropped) = (0, 0);
    for sub in subs.iter_mut().filter(|s| due(s)) {
        let frame = ObjectFrame {
            scene_id: scene_id.clone(),
            sequence: sub.sequence,
            time,
            objects: objects.clone(),
            dropped: 0,
            published_unix_micros: unix_micros(),
        };
        dropped += sub.slot.publish(frame) as u64;
        sent += 1;
        sub.sequence += 1;
        sub.due = next_due(time, sub.rate);
    }
    Ok((sent, dropped))
}

/// The most bytes one object frame takes on the wire with `objects` objects: an object
/// stream's charge is [`HELD_FRAMES`] of these.
pub fn max_object_frame_bytes(objects: usize) -> u64 {
    // The message around the states; per object its id, pose, velocity, load and surface
    // (13 numbers and their tags, with room).
    const ENVELOPE: u64 = 256;
    const PER_OBJECT: u64 = 192;
    ENVELOPE + PER_OBJECT * objects as u64
}

/// Frames of its largest size one stream is charged for against `limits.max_stream_bytes`:
/// what it can hold at once when its reader never reads. One waits in its slot; one is on
/// its way, in tonic's encoding buffer and HTTP/2's send queue, whose allocation may be up
/// to twice the frame (the buffer grows by doubling); and its scene's encoder holds up to
/// [`QUEUED`] rastered fields for it and encodes one more. The memory test in
/// `tests/daemon.rs` checks the daemon's RSS against this charge.
pub const HELD_FRAMES: u64 = 3 + QUEUED as u64 + 1;

/// The most bytes one frame of `spec` takes on the wire, whatever the heights: a stream's
/// charge is [`HELD_FRAMES`] of these.
pub fn max_frame_bytes(spec: &FrameSpec) -> u64 {
    // The message around the data: ids, shape, times, field tags.
    const ENVELOPE: u64 = 256;
    let cells = spec.raster.nx as u64 * spec.raster.ny as u64;
    let data = match spec.encoding {
        Encoding::Raw => 4 * cells,
        Encoding::Swpz(_) => codec::max_encoded_len(cells as usize) as u64,
    };
    ENVELOPE + data
}

/// Counts a daemon's open streams; a stream gives its place back when dropped.
#[derive(Debug, Default)]
pub struct StreamCount(AtomicUsize);

/// A place among the daemon's streams, and the bytes reserved for it; both go back when it
/// is dropped.
#[derive(Debug)]
pub struct StreamPermit {
    count: Arc<StreamCount>,
    _bytes: Held,
}

impl StreamCount {
    /// A place if fewer than `limit` streams are open, holding `bytes` with it.
    pub fn acquire(self: &Arc<Self>, limit: usize, bytes: Held) -> Option<StreamPermit> {
        self.0
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| (n < limit).then_some(n + 1))
            .ok()
            .map(|_| StreamPermit { count: self.clone(), _bytes: bytes })
    }

    /// Streams open now.
    pub fn open(&self) -> usize {
        self.0.load(Ordering::Acquire)
    }
}

impl Drop for StreamPermit {
    fn drop(&mut self) {
        self.count.0.fetch_sub(1, Ordering::AcqRel);
    }
}

/// A stream as the scene worker holds it.
#[derive(Debug)]
pub struct Subscription {
    /// What it asked for.
    pub spec: FrameSpec,
    /// Where its frames go.
    pub slot: Arc<Slot>,
    /// Next sequence number.
    pub sequence: u64,
    /// Simulated time the next frame is due at.
    pub due: f64,
}

impl Subscription {
    /// Whether the reader is gone (only the worker holds the slot).
    pub fn abandoned(&self) -> bool {
        Arc::strong_count(&self.slot) == 1
    }
}

/// One field encoded, shared by every stream with the same key.
fn encode(field: &HeightField, encoding: Encoding) -> Bytes {
    match encoding {
        Encoding::Raw => Bytes::from(field.data.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>()),
        Encoding::Swpz(e) => {
            Bytes::from(codec::encode(&field.data, field.nx, field.ny, e).expect("bound and shape were checked"))
        }
    }
}

/// Frames published and dropped, shared by a scene's worker and its encoder.
#[derive(Debug, Default)]
pub struct Counters {
    /// Frames that fell due (each stream's frame counts once).
    pub due: AtomicU64,
    /// Frames replaced unread in a slot, or not encoded because the encoder was behind.
    pub dropped: AtomicU64,
    /// A field the device failed to deliver, not yet seen by the worker.
    failure: Mutex<Option<DeviceError>>,
}

impl Counters {
    /// The device failure the encoder met since last asked, if any.
    pub fn take_failure(&self) -> Option<DeviceError> {
        self.failure.lock().expect("failure lock").take()
    }
}

/// One rastered field and the streams it goes to, with their sequence numbers.
struct Job {
    field: LaterField,
    encoding: Encoding,
    time: f64,
    targets: Vec<(Arc<Slot>, u64)>,
}

/// Frame times waiting for the encoder, each the fields of one publish: at most [`QUEUED`];
/// the oldest gives way to a newer one, whole, so a frame time is never half sent.
#[derive(Default)]
struct Queue {
    jobs: Mutex<(std::collections::VecDeque<Vec<Job>>, bool)>,
    ready: std::sync::Condvar,
}

/// Frame times the encoder queue holds.
const QUEUED: usize = 2;

/// Encodes a scene's frames on a thread of its own, so that compressing a large frame (about
/// 2 ms at 1024², see the README) never holds up the scene's steps. Its queue holds two
/// frame times; when a third comes the oldest is dropped (and counted, in the streams' own
/// drop counts too): the scene never waits, and the newest frame always goes out.
pub struct Encoder {
    queue: Arc<Queue>,
    thread: Option<std::thread::JoinHandle<()>>,
    /// Frame counters.
    pub counters: Arc<Counters>,
}

impl std::fmt::Debug for Encoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Encoder").field("counters", &self.counters).finish_non_exhaustive()
    }
}

impl Encoder {
    /// An encoder thread for the scene `scene_id`.
    pub fn new(scene_id: &str) -> std::io::Result<Encoder> {
        let queue = Arc::new(Queue::default());
        let counters = Arc::new(Counters::default());
        let (q, c, id) = (queue.clone(), counters.clone(), Arc::<str>::from(scene_id));
        let thread = std::thread::Builder::new().name(crate::threads::encoder(scene_id)).spawn(move || {
            while let Some(batch) = q.next() {
                for job in batch {
                    job.publish(&id, &c);
                }
            }
        })?;
        Ok(Encoder { queue, thread: Some(thread), counters })
    }

    /// Rasters (with `raster`, on the caller's thread: it needs the solver) one field per
    /// distinct spec among the subscriptions due at `time`, and queues them for encoding.
    pub fn publish_due(&self, subs: &mut [Subscription], time: f64, mut raster: impl FnMut(&RasterSpec) -> LaterField) {
        let mut jobs: HashMap<[u64; 9], Job> = HashMap::new();
        for sub in subs.iter_mut().filter(|s| time >= s.due - crate::solver::TIME_SLACK) {
            let job = jobs.entry(sub.spec.key()).or_insert_with(|| Job {
                field: raster(&sub.spec.raster),
                encoding: sub.spec.encoding,
                time,
                targets: Vec::new(),
            });
            job.targets.push((sub.slot.clone(), sub.sequence));
            self.counters.due.fetch_add(1, Ordering::Relaxed);
            // The sequence advances even if the frame is dropped: a gap tells the reader.
            sub.sequence += 1;
            sub.due = next_due(time, sub.spec.rate);
        }
        if jobs.is_empty() {
            return;
        }
        let batch: Vec<Job> = jobs.into_values().collect();
        let mut held = self.queue.jobs.lock().expect("encoder queue lock");
        let dropped = if held.1 {
            Some(batch)
        } else {
            held.0.push_back(batch);
            (held.0.len() > QUEUED).then(|| held.0.pop_front().expect("over capacity"))
        };
        drop(held);
        self.queue.ready.notify_one();
        for job in dropped.into_iter().flatten() {
            for (slot, _) in &job.targets {
                slot.dropped.fetch_add(1, Ordering::Relaxed);
            }
            self.counters.dropped.fetch_add(job.targets.len() as u64, Ordering::Relaxed);
        }
    }

    /// Encodes what is queued, then stops the thread; fields queued later are dropped.
    pub fn finish(&mut self) {
        self.queue.jobs.lock().expect("encoder queue lock").1 = true;
        self.queue.ready.notify_one();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Queue {
    /// The oldest batch, waiting for one; `None` once finished and empty.
    fn next(&self) -> Option<Vec<Job>> {
        let mut held = self.jobs.lock().expect("encoder queue lock");
        loop {
            if let Some(job) = held.0.pop_front() {
                return Some(job);
            }
            if held.1 {
                return None;
            }
            held = self.ready.wait(held).expect("encoder queue lock");
        }
    }
}

impl Job {
    /// Waits for the field (a GPU read-back may still be in flight), encodes it once and puts
    /// a frame into every target slot.
    /// A field the device failed to deliver sends nothing: its frames count as dropped, its
    /// streams end with the error, and the failure is kept for the worker, whose next step
    /// reports it.
    fn publish(self, scene_id: &Arc<str>, c: &Counters) {
        let field = match self.field.wait() {
            Ok(field) => field,
            Err(e) => {
                // Kept for the worker first: a reader that sees the error finds it known.
                *c.failure.lock().expect("failure lock") = Some(e.clone());
                c.dropped.fetch_add(self.targets.len() as u64, Ordering::Relaxed);
                for (slot, _) in &self.targets {
                    slot.dropped.fetch_add(1, Ordering::Relaxed);
                    slot.fail(e.clone());
                }
                return;
            }
        };
        // Stamped before encoding, as the shared-memory path stamps its frames once rastered:
        // a reader's latency counts the codec.
        let now = unix_micros();
        let data = encode(&field, self.encoding);
        for (slot, sequence) in self.targets {
            let frame = Frame {
                scene_id: scene_id.clone(),
                sequence,
                time: self.time,
                origin: field.origin,
                cell: field.cell,
                nx: field.nx,
                ny: field.ny,
                encoding: self.encoding,
                data: data.clone(),
                dropped: 0,
                published_unix_micros: now,
            };
            if slot.publish(frame) {
                c.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

impl Drop for Encoder {
    fn drop(&mut self) {
        self.finish();
    }
}
