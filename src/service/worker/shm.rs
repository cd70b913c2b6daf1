//! A scene's shared-memory path: its publisher, opened in one place (at creation for a scene
//! that asks in its `[output]`, and by `EnableSharedMemory`), and the frame whose GPU
//! read-back is in flight.

use crate::field::RasterSpec;
use crate::shm::{FrameHeader, HeightPublisher, ShmError, ShmObject, ShmSettings, OUTLINE_VERTICES};
use crate::solver::{DeviceError, LaterField};
use crate::world::World;

/// What `EnableSharedMemory` answers for an open publisher.
#[derive(Debug, Clone, PartialEq)]
pub struct ShmOpened {
    /// The height service.
    pub service_name: String,
    /// The objects service.
    pub objects_service_name: String,
    /// The ground service.
    pub terrain_service_name: String,
    /// The cells each frame covers.
    pub spec: RasterSpec,
    /// Shared memory the publisher holds, bytes.
    pub shared_memory_bytes: u64,
}

/// The path's counters, while it is on.
#[derive(Debug, Clone, PartialEq)]
pub struct ShmStats {
    /// The height service.
    pub service_name: String,
    /// Frames sent.
    pub frames: u64,
    /// Frames that failed.
    pub failed: u64,
    /// Renderers connected.
    pub subscribers: u64,
}

/// A claimed shared-memory frame waiting for its field.
#[derive(Debug)]
struct PendingFrame {
    header: FrameHeader,
    field: LaterField,
    objects: Vec<ShmObject>,
}

/// The shared-memory path of one scene: off until [`open`](ShmPath::open)ed.
#[derive(Debug)]
pub struct ShmPath {
    settings: ShmSettings,
    publisher: Option<HeightPublisher>,
    /// A frame whose GPU read-back is in flight, sent after the next step.
    pending: Option<PendingFrame>,
}

impl ShmPath {
    /// A path that is off, which opens publishers with the daemon's `settings`.
    pub fn new(settings: ShmSettings) -> ShmPath {
        ShmPath { settings, publisher: None, pending: None }
    }

    /// Whether the path is on.
    pub fn is_on(&self) -> bool {
        self.publisher.is_some()
    }

    /// Opens (or reopens with new cells and rate) the publisher of the scene `id`. The old
    /// publisher goes first, its last frame sent: a service has one publisher place.
    pub fn open(&mut self, id: &str, spec: RasterSpec, rate: f64) -> Result<ShmOpened, ShmError> {
        // The old publisher's last frame: a failure to deliver it does not stop the new one.
        let _ = self.flush();
        self.publisher = None;
        let p = HeightPublisher::open(&self.settings, id, spec, rate)?;
        let opened = ShmOpened {
            service_name: p.service_name().to_string(),
            objects_service_name: p.objects_service_name().to_string(),
            terrain_service_name: p.terrain_service_name().to_string(),
            spec: *p.spec(),
            shared_memory_bytes: p.shared_memory_bytes(),
        };
        self.publisher = Some(p);
        Ok(opened)
    }

    /// Turns the path off after sending the frame in flight; says whether it was on.
    pub fn close(&mut self) -> Result<bool, DeviceError> {
        let flushed = self.flush();
        let was_on = self.publisher.take().is_some();
        flushed.map(|()| was_on)
    }

    /// The frame, if one is due at the world's time: rastered straight into the loaned sample,
    /// or, where the raster is a device read-back, sent after the next step (or when the
    /// worker next looks at its queue) so the read-back never stalls the steps.
    pub fn publish(&mut self, world: &mut World) -> Result<(), DeviceError> {
        self.flush()?;
        let time = world.solver().time();
        let Some(p) = self.publisher.as_mut().filter(|p| p.is_due(time)) else { return Ok(()) };
        let objects = shm_objects(world, p.object_readers() > 0);
        let solver = world.solver_mut();
        if solver.defers_raster() {
            let header = p.claim(time, objects.len());
            let field = solver.raster_later(p.spec());
            self.pending = Some(PendingFrame { header, field, objects });
            return Ok(());
        }
        delivered(p.publish(time, |spec, out| solver.raster_into(spec, out), &objects))
    }

    /// Publishes the world's ground at the path's cells, if the path is on: when it opens and
    /// after every change of the terrain. A flat bed is published as zeros, so a renderer that
    /// waits for the ground always gets one.
    pub fn publish_terrain(&mut self, world: &mut World) {
        let Some(p) = self.publisher.as_mut() else { return };
        let spec = *p.spec();
        let time = world.solver().time();
        let bed = match world.solver_mut().ground() {
            Some(g) => g.raster(&spec),
            None => vec![0.0; spec.nx * spec.ny].into(),
        };
        if let Err(e) = p.publish_terrain(time, &bed) {
            tracing::debug!(%e, "shared-memory ground not sent");
        }
    }

    /// Sends the frame whose read-back was in flight, if there is one.
    pub fn flush(&mut self) -> Result<(), DeviceError> {
        let (Some(f), Some(p)) = (self.pending.take(), self.publisher.as_mut()) else { return Ok(()) };
        delivered(p.send(f.header, |_, out| f.field.wait_into(out), &f.objects))
    }

    /// Connects new renderers and cleans up after dead ones.
    pub fn tend(&mut self) {
        if let Some(p) = &mut self.publisher {
            p.tend();
        }
    }

    /// The counters, while the path is on.
    pub fn stats(&self) -> Option<ShmStats> {
        self.publisher.as_ref().map(|p| ShmStats {
            service_name: p.service_name().to_string(),
            frames: p.sent,
            failed: p.failed,
            subscribers: p.subscribers() as u64,
        })
    }
}

/// The world's objects for a frame: poses and outlines always, the loads and the surface
/// under each centroid only `with_loads` (a reader is subscribed to the objects service: they
/// cost a visit of the water, on the GPU the loads pass and a read-back of the state for the
/// surface's sample). Loads that could
/// not be read leave the frame without them rather than without the frame.
fn shm_objects(world: &mut World, with_loads: bool) -> Vec<ShmObject> {
    let objects = world.object_outlines(OUTLINE_VERTICES);
    let objects = objects.iter().map(|(id, m, pts)| ShmObject::new(*id, m, pts));
    if !with_loads {
        return objects.collect();
    }
    let at = world.objects_at().unwrap_or_else(|e| {
        tracing::debug!(%e, "shared memory: object loads not read");
        Vec::new()
    });
    objects
        .map(|o| match at.iter().find(|a| a.state.id == o.object_id) {
            Some(a) => o.with_load(a),
            None => o,
        })
        .collect()
}

/// A frame the transport could not deliver is counted and logged (a renderer may have gone);
/// a field the device could not deliver is the scene's failure.
fn delivered(r: Result<(), ShmError>) -> Result<(), DeviceError> {
    match r {
        Err(ShmError::Raster(e)) => Err(e),
        Err(e) => {
            tracing::debug!(%e, "shared-memory frame not sent");
            Ok(())
        }
        Ok(()) => Ok(()),
    }
}
