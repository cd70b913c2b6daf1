//! The wgpu backend: every pass of the step, from the neighbour sort to the time-step choice,
//! in compute shaders (`shaders/`, one pass per file), so nothing but requested outputs is read
//! back. Each GPU pass has a CPU twin in [`super::cpu`] and a test that the two agree.
//!
//! Layout follows the CPU backend: particle state in cell order (structure of arrays),
//! re-sorted every step by a counting sort whose scatter is made stable by sorting each cell's
//! slots, so the permutation equals the CPU's exactly. The time step is chosen on the GPU from
//! a max-reduction of the signal speed; the host records many steps into one command encoder
//! and reads back only the control block and the step log (about 1 KiB; 33 KiB with pass times)
//! after each batch.

mod context;
mod params;
mod set;
mod trusted;

pub use context::{
    adapter_type, adapters, quiet_vulkan_loader, AdapterChoice, AdapterReport, Adapters, GpuContext, GpuError,
};

use std::marker::PhantomData;
use std::sync::Arc;
use std::time::Instant;

use bytemuck::Pod;
use glam::{DVec2, Vec2};
use wgpu::util::DeviceExt;

use self::params::{
    Control, GpuBed, GpuHull, GpuParams, GpuPose, FLAG_NON_FINITE, FLAG_UNSTABLE, HULL_DISC, HULL_POLYGON,
    IMPULSE_WORDS,
};
use self::set::SortedSet;
use super::objects::{self, contact, Load, Object, WATER_DENSITY};
use super::{
    BackendInfo, DeviceError, Diagnostics, Effects, LaterField, ObjectMotion, Params, ParticleRecord, Pass, Solver,
    SolverError, StepError, StepStats,
};
use crate::field::{raster, Height, PointSample, RasterSpec};
use crate::scene::{Boundary, Integrator, Scene, Seeding, Shape};
use crate::sph::smoothing::STEP_GROWTH;
use crate::sph::{Neighbourhood, Particles};
use crate::terrain::{BedLayer, Ground, Slope};

/// Workgroup size of the per-particle passes (`@workgroup_size(64)` in the shaders).
const WG: u32 = 64;
/// `GpuParams::effects` bits (`EFFECT_*` in `shaders/common.wgsl`).
const EFFECT_WALLS: u32 = 1;
const EFFECT_VISCOSITY: u32 = 2;

/// Passes of the plan whose work the GPU does in another pass's dispatch, and that pass: the
/// walls' images in the height and force dispatches, viscosity with fixed `H` in the force
/// dispatch, and with leapfrog the time step's reduction in the closing kick's dispatch. Such a
/// pass runs (the statistics count it) but records no command of its own. Each fused dispatch
/// adds the terms in the order the CPU's separate passes do, so the twins agree bit for bit
/// where the adapter rounds as the CPU does.
pub const FUSED: [(Pass, Pass); 4] = [
    (Pass::WallHeight, Pass::Height),
    (Pass::WallPressure, Pass::Pressure),
    (Pass::Viscosity, Pass::Pressure),
    (Pass::TimeStep, Pass::Kick),
];

/// Most steps in one batch, between the host's reads of the control block (the length of the
/// step-size log).
const MAX_BATCH: u32 = 256;
/// Steps per submission within a batch: the GPU runs one chunk while the host records the
/// next, so it does not wait for the whole batch to be recorded.
const CHUNK: u32 = 8;

/// Solver-wide buffers and the bind groups of the physics passes over the water set.
#[derive(Debug)]
struct Physics {
    control: wgpu::Buffer,
    dt_log: wgpu::Buffer,
    integrate: wgpu::BindGroup,
    /// Heights, with the walls' images where the scene has walls (`shaders/height.wgsl`).
    height: wgpu::BindGroup,
    /// Pressure, the walls' images and viscosity, as the scene has them (`shaders/forces.wgsl`).
    forces: wgpu::BindGroup,
    signal: wgpu::BindGroup,
    /// The passes of an adaptive smoothing length, which replace the fixed-`H` ones.
    adaptive: Option<AdaptivePasses>,
    /// The bed's slope pass, where the scene has terrain.
    terrain: Option<TerrainPass>,
}

/// The bed on the GPU (`shaders/terrain.wgsl`, CPU twin: `cpu/terrain.rs`): its header, layers,
/// heightmap and, for the kernel slope, its stencil, bound with the water's positions and
/// accelerations (and smoothing lengths, where they are adaptive).
#[derive(Debug)]
struct TerrainPass {
    pipeline: wgpu::ComputePipeline,
    group: wgpu::BindGroup,
}

impl TerrainPass {
    fn new(ctx: &GpuContext, w: &SortedSet, ground: &Ground) -> TerrainPass {
        let d = &ctx.device;
        let bed = &ground.bed;
        let stencil = match &ground.slope {
            Slope::Point => None,
            Slope::Kernel(s) => Some(s),
        };
        let header = storage(d, "bed", bytemuck::bytes_of(&GpuBed::of(bed, stencil.map_or(0, |s| s.len()))));
        // Bindings cannot be empty: a bed without layers or a map binds one unused element.
        let layers = match bed.layers.is_empty() {
            true => zeroed(d, "bed-layers", std::mem::size_of::<BedLayer>() as u64),
            false => storage(d, "bed-layers", bytemuck::cast_slice(&bed.layers)),
        };
        let map = match &bed.map {
            Some(m) => storage(d, "bed-map", bytemuck::cast_slice(&m.data)),
            None => zeroed(d, "bed-map", 4),
        };
        let pl = &ctx.pipelines;
        let common: [&wgpu::Buffer; 7] = [&w.params, &w.pos, &w.start, &w.acc, &header, &layers, &map];
        let (pipeline, group) = match stencil {
            None => (pl.terrain.clone(), bind(d, &pl.terrain, "terrain", &common)),
            Some(s) => {
                let points = storage(d, "bed-stencil", bytemuck::cast_slice(s.as_ref()));
                let unused = zeroed(d, "no-smoothing", 4);
                let smoothing = w.smoothing.as_ref().map_or(&unused, |c| &c.values);
                let buffers: Vec<&wgpu::Buffer> = common.iter().copied().chain([&points, smoothing]).collect();
                (pl.terrain_kernel.clone(), bind(d, &pl.terrain_kernel, "terrain-kernel", &buffers))
            }
        };
        TerrainPass { pipeline, group }
    }
}

/// The buffers and bind groups of an adaptive smoothing length (`shaders/*_adaptive.wgsl`,
/// CPU twin: `cpu/adaptive.rs`). Each particle's `H` is state the water set's sort carries.
#[derive(Debug)]
struct AdaptivePasses {
    /// Per particle `(H, 1/H, grad_scale(H)/Ω, h)`, written by the height solve: what the
    /// force passes read of each side of a pair, in one load.
    lengths: wgpu::Buffer,
    /// Per grid cell, the radius that finds every pair (`adaptive::reach`).
    reach: wgpu::Buffer,
    height: wgpu::BindGroup,
    reach_own: wgpu::BindGroup,
    dilate_x: wgpu::BindGroup,
    dilate_y: wgpu::BindGroup,
    pressure: wgpu::BindGroup,
    viscosity: wgpu::BindGroup,
}

/// The objects on the GPU: poses, the virtual particles' layout and their sorted set.
#[derive(Debug)]
struct GpuObjects {
    /// Host copy of each object (seed and motion), synchronised after every batch.
    objects: Vec<Object>,
    /// The object of each virtual particle, by its index in the layout (the sorted set's id).
    owner: Vec<u32>,
    poses: wgpu::Buffer,
    set: SortedSet,
    place_group: wgpu::BindGroup,
    force_group: wgpu::BindGroup,
    /// Per sorted virtual particle, the water's force on it and its position
    /// (`shaders/object_loads*.wgsl`).
    loads: wgpu::Buffer,
    loads_group: wgpu::BindGroup,
    /// Moving water out of the dynamic objects, where the scene has any.
    push: Option<Push>,
}

/// Water moved out of dynamic objects and the impulse it gives them (`shaders/object_push.wgsl`
/// and `object_impulse.wgsl`, CPU twin: `objects::contact::push_water_out`). The host moves
/// the bodies each step (contacts included, with the CPU's code) and uploads their poses; the
/// GPU moves the water out of them, sums the impulses and gives them to the bodies before their
/// virtual particles are laid out; the host reads the sums and the loads back after the step.
#[derive(Debug)]
struct Push {
    /// Per object, three 64-bit fixed-point sums (x, y, angular) as pairs of words.
    impulses: wgpu::Buffer,
    /// The push within a step, on the water the integrate pass moved (before the sort).
    push_group: wgpu::BindGroup,
    /// The push when a pose is set between steps, on the sorted water.
    push_sorted: wgpu::BindGroup,
    impulse_group: wgpu::BindGroup,
    /// Per object, the fixed-point units per N·s and per N·m·s (0 for kinematic objects).
    scales: Vec<[f64; 2]>,
}

impl Push {
    /// Relative speed of water into a body, m/s, at which the largest particle's impulse
    /// saturates a term of the fixed-point sum (2^52 units: 2^11 such terms before the i64
    /// sum could overflow, and a resolution far below an f32 term's rounding).
    const MOST_SPEED: f64 = 1000.0;

    fn new(ctx: &GpuContext, w: &SortedSet, poses: &wgpu::Buffer, objects: &[Object], largest_volume: f64) -> Push {
        let d = &ctx.device;
        let pl = &ctx.pipelines;
        let (mut hulls, mut corners, mut scales) = (Vec::new(), Vec::new(), Vec::new());
        // The largest impulse one particle gives, and the power of two that puts it at 2^52
        // units (a power of two, so the scale is exact in f32 too).
        let most = (WATER_DENSITY * largest_volume * Self::MOST_SPEED).max(1e-30);
        let scale_for = |bound: f64| 2f64.powi((2f64.powi(52) / bound).log2().floor().clamp(-120.0, 120.0) as i32);
        for o in objects {
            let (shape, extent) = o.hull();
            let Some(b) = o.body() else {
                hulls.push(GpuHull::default());
                scales.push([0.0; 2]);
                continue;
            };
            let (kind, vertices, radius) = match shape {
                Shape::Circle { radius, .. } => (HULL_DISC, Vec::new(), *radius),
                Shape::Rect { min, max } => {
                    (HULL_POLYGON, vec![*min, DVec2::new(max.x, min.y), *max, DVec2::new(min.x, max.y)], 0.0)
                }
                Shape::Polygon(v) => (HULL_POLYGON, v.clone(), 0.0),
            };
            let scale = [scale_for(most), scale_for(most * extent.max(1e-30))];
            hulls.push(GpuHull {
                kind,
                first: corners.len() as u32,
                count: vertices.len() as u32,
                radius: radius as f32,
                extent: extent as f32,
                inv_mass: (1.0 / b.mass) as f32,
                inv_inertia: (1.0 / b.inertia) as f32,
                scale: scale[0] as f32,
                scale_torque: scale[1] as f32,
            });
            corners.extend(vertices.iter().map(|v| v.as_vec2()));
            scales.push(scale);
        }
        let hulls = storage(d, "hulls", bytemuck::cast_slice(&hulls));
        let corners = match corners.is_empty() {
            true => zeroed(d, "hull-corners", 8),
            false => storage(d, "hull-corners", bytemuck::cast_slice(&corners)),
        };
        let impulses = zeroed(d, "impulses", (objects.len() * IMPULSE_WORDS * 4) as u64);
        // Within a step the water is pushed where the integrate pass moved it; the volumes are
        // the sorted state's, which before the sort are in the same order.
        let push = |pos, vel, label| {
            bind(
                d,
                &pl.object_push,
                label,
                &[&w.params, pos, vel, &w.vol, &w.start, poses, &hulls, &corners, &impulses],
            )
        };
        Push {
            push_group: push(&w.moved.pos, &w.moved.vel, "object-push"),
            push_sorted: push(&w.pos, &w.vel, "object-push-sorted"),
            impulse_group: bind(d, &pl.object_impulse, "object-impulse", &[&w.params, poses, &hulls, &impulses]),
            impulses,
            scales,
        }
    }
}

/// Timestamps written before and after each pass of a batch, when the device has them.
#[derive(Debug)]
struct Timer {
    queries: wgpu::QuerySet,
    resolved: wgpu::Buffer,
    /// Nanoseconds per timestamp tick.
    period: f64,
}

/// What one submitted batch did.
#[derive(Debug)]
struct Batch {
    /// Steps recorded (some may have taken dt = 0 at the end of the time budget).
    recorded: u32,
    /// The sizes of the steps that advanced time.
    taken: Vec<f64>,
}

/// What a submitted batch read back.
#[derive(Debug)]
struct Submitted {
    /// The control block as the batch left it.
    control: Control,
    /// The sizes of the steps that advanced time.
    taken: Vec<f64>,
    /// The objects' parts ([`GpuSolver::object_parts`]), where asked for.
    objects: Vec<Vec<u32>>,
}

/// Most timestamps one batch writes (wgpu's limit on a query set).
const MAX_QUERIES: u32 = wgpu::QUERY_SET_MAX_QUERIES;

/// A read-back in flight: the copy is submitted and the mapping requested. [`Readback::wait`]
/// blocks until the data is on the host, for that submission only, and may be called on
/// another thread while the solver records further steps.
pub struct Readback<T> {
    device: wgpu::Device,
    /// Fails on [`Readback::wait_into`] without reading: a failure injected by
    /// [`GpuContext::fail_readbacks`].
    injected: bool,
    staging: Option<wgpu::Buffer>,
    /// Where the staging buffer goes once read, for the next read-back of its size.
    pool: Option<StagingPool>,
    bytes: u64,
    index: Option<wgpu::SubmissionIndex>,
    mapped: Option<std::sync::mpsc::Receiver<Result<(), wgpu::BufferAsyncError>>>,
    _of: PhantomData<T>,
}

impl<T: Pod> Readback<T> {
    /// The data, once the copy has run.
    pub fn wait(self) -> Result<Vec<T>, DeviceError> {
        let mut data = vec![T::zeroed(); self.bytes as usize / std::mem::size_of::<T>()];
        self.wait_into(&mut data)?;
        Ok(data)
    }

    /// Copies the data, once the copy has run, from the mapped staging buffer into `out`,
    /// which must hold exactly as many values as were read back.
    pub fn wait_into(self, out: &mut [T]) -> Result<(), DeviceError> {
        if self.injected {
            return Err(DeviceError::Injected);
        }
        let (Some(staging), Some(rx)) = (self.staging, self.mapped) else { return Ok(()) };
        self.device.poll(wgpu::PollType::Wait { submission_index: self.index, timeout: None }).map_err(
            |e| match e {
                wgpu::PollError::Timeout => DeviceError::Timeout,
                other => DeviceError::Poll(other.to_string()),
            },
        )?;
        rx.recv().map_err(|_| DeviceError::Dropped)?.map_err(|_| DeviceError::Map)?;
        {
            let view = staging.slice(..).get_mapped_range().map_err(|_| DeviceError::Map)?;
            out.copy_from_slice(bytemuck::cast_slice::<u8, T>(&view[..self.bytes as usize]));
        }
        staging.unmap();
        if let Some(pool) = self.pool {
            pool.give(staging);
        }
        Ok(())
    }
}

/// Staging buffers that read-backs which repeat (a batch's control block and step sizes, a
/// stream's frames) have finished with, kept for the next read-back of the same size instead
/// of mapping a fresh buffer each time. At most [`SPARE_STAGING`] are kept, and at most
/// [`SPARE_STAGING_BYTES`] in all, the oldest dropped first: what a solver holds beyond its
/// read-backs in flight is bounded, and a frame larger than the cap maps a fresh buffer.
#[derive(Debug, Clone, Default)]
struct StagingPool(Arc<Staging>);

#[derive(Debug, Default)]
struct Staging {
    spare: std::sync::Mutex<Vec<wgpu::Buffer>>,
    /// Buffers this pool has made.
    made: std::sync::atomic::AtomicU64,
}

/// Most spare staging buffers a solver keeps.
const SPARE_STAGING: usize = 4;
/// Most bytes of spare staging buffers a solver keeps: four frames of 1024 × 1024 cells. Spares
/// of at most [`SMALL_STAGING`] bytes (a batch's control block and step log) do not count, so a
/// large frame does not push them out.
const SPARE_STAGING_BYTES: u64 = 16 << 20;
/// A staging buffer the byte cap leaves out.
const SMALL_STAGING: u64 = 64 << 10;

/// A staging buffer of `size` bytes for a read-back.
fn staging_buffer(device: &wgpu::Device, size: u64) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("readback"),
        size,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

impl StagingPool {
    fn spare(&self) -> std::sync::MutexGuard<'_, Vec<wgpu::Buffer>> {
        self.0.spare.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// A spare buffer of `size` bytes, or a new one.
    fn take(&self, device: &wgpu::Device, size: u64) -> wgpu::Buffer {
        let mut spare = self.spare();
        match spare.iter().position(|b| b.size() == size) {
            Some(i) => spare.remove(i),
            None => {
                self.0.made.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                staging_buffer(device, size)
            }
        }
    }

    /// Keeps `buffer` (unmapped) for a later read-back, within the pool's caps.
    fn give(&self, buffer: wgpu::Buffer) {
        if buffer.size() > SPARE_STAGING_BYTES {
            return;
        }
        let counted = |b: &wgpu::Buffer| if b.size() > SMALL_STAGING { b.size() } else { 0 };
        let mut spare = self.spare();
        while spare.len() == SPARE_STAGING
            || spare.iter().map(counted).sum::<u64>() + counted(&buffer) > SPARE_STAGING_BYTES
        {
            // The oldest of the buffers that count, or the oldest of all.
            let oldest = spare.iter().position(|b| counted(b) > 0).filter(|_| counted(&buffer) > 0);
            spare.remove(oldest.unwrap_or(0));
        }
        spare.push(buffer);
    }
}

/// Shallow Water Particles on a GPU.
#[derive(Debug)]
pub struct GpuSolver {
    ctx: Arc<GpuContext>,
    params: Params,
    gpu_params: GpuParams,
    effects: Effects,
    plan: Vec<Pass>,
    water: SortedSet,
    physics: Physics,
    objects: Option<GpuObjects>,
    timer: Option<Timer>,
    stats: StepStats,
    time: f64,
    initial_volume: f64,
    last_dt: f64,
    /// The bed relative to the domain minimum, where the scene has terrain.
    ground: Option<Ground>,
    /// The control block as the last step left it, holding its signal: what the host chooses a
    /// dynamic scene's next step from (read after each of its steps; `None` until then).
    signal: Option<Control>,
    /// The last raster's target, parameter block and bind group, kept for the next raster of
    /// as many cells (a stream's every frame): only its parameters are written again.
    raster: Option<RasterTarget>,
    /// Staging buffers of the read-backs that repeat.
    staging: StagingPool,
}

/// A raster pass's buffers and bind group, reused across frames of one size. Safe while a
/// read-back of the last frame is in flight: the queue runs that frame's copy out of `field`
/// before the next frame's dispatch writes it.
#[derive(Debug)]
struct RasterTarget {
    cells: usize,
    field: wgpu::Buffer,
    params: wgpu::Buffer,
    group: wgpu::BindGroup,
}

fn storage(device: &wgpu::Device, label: &str, bytes: &[u8]) -> wgpu::Buffer {
    device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some(label),
        contents: bytes,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC,
    })
}

fn zeroed(device: &wgpu::Device, label: &str, size: u64) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: size.max(4).next_multiple_of(4),
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    })
}

/// Records GPU commands for the passes of a step, counting what each pass records: the
/// statistics then say which shaders a pass ran and how many commands a step takes, not what
/// the plan meant to run.
///
/// Dispatches go into one open compute pass, shared by every pass of the step: wgpu inserts the
/// barriers its dispatches need between them (each dispatch is a usage scope of its own), so
/// the step is one compute pass where the encoder allows. A command that cannot be recorded
/// inside a compute pass (a clear, a timestamp between passes) closes it, and the next
/// dispatch opens another.
pub(crate) struct Recorder<'a> {
    enc: &'a mut wgpu::CommandEncoder,
    /// The compute pass dispatches are recorded into, until a command outside it closes it.
    open: Option<wgpu::ComputePass<'static>>,
    /// The pass of the step being recorded.
    pass: Pass,
    /// Compute dispatches recorded for `pass`.
    dispatches: u64,
    /// Commands recorded for `pass`: dispatches and clears.
    commands: u64,
    /// Compute passes begun.
    compute_passes: u64,
}

impl<'a> Recorder<'a> {
    fn new(enc: &'a mut wgpu::CommandEncoder, pass: Pass) -> Recorder<'a> {
        Recorder { enc, open: None, pass, dispatches: 0, commands: 0, compute_passes: 0 }
    }

    /// Starts recording `pass`; returns the dispatches and commands the last pass recorded.
    fn begin(&mut self, pass: Pass) -> (u64, u64) {
        self.pass = pass;
        (std::mem::take(&mut self.dispatches), std::mem::take(&mut self.commands))
    }

    /// A dispatch of `x` workgroups of `shader`'s pipeline over `group`, marked with the
    /// shader's name for GPU debuggers.
    pub(crate) fn dispatch(&mut self, shader: &str, pipeline: &wgpu::ComputePipeline, group: &wgpu::BindGroup, x: u32) {
        let cp = self.open.get_or_insert_with(|| {
            self.compute_passes += 1;
            self.enc
                .begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("step"), timestamp_writes: None })
                .forget_lifetime()
        });
        cp.insert_debug_marker(shader);
        cp.set_pipeline(pipeline);
        cp.set_bind_group(0, group, &[]);
        cp.dispatch_workgroups(x, 1, 1);
        self.dispatches += 1;
        self.commands += 1;
    }

    /// Ends the open compute pass, if any: what must come before a command outside one.
    fn close(&mut self) -> &mut wgpu::CommandEncoder {
        self.open = None;
        self.enc
    }

    /// Zeroes a buffer.
    pub(crate) fn clear(&mut self, buffer: &wgpu::Buffer) {
        self.close().clear_buffer(buffer, 0, None);
        self.commands += 1;
    }
}

fn bind(
    device: &wgpu::Device,
    pipeline: &wgpu::ComputePipeline,
    label: &str,
    buffers: &[&wgpu::Buffer],
) -> wgpu::BindGroup {
    let entries: Vec<wgpu::BindGroupEntry> = buffers
        .iter()
        .enumerate()
        .map(|(i, b)| wgpu::BindGroupEntry { binding: i as u32, resource: b.as_entire_binding() })
        .collect();
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some(label),
        layout: &pipeline.get_bind_group_layout(0),
        entries: &entries,
    })
}

impl Timer {
    fn new(ctx: &GpuContext) -> Timer {
        let d = &ctx.device;
        Timer {
            queries: d.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("pass-times"),
                ty: wgpu::QueryType::Timestamp,
                count: MAX_QUERIES,
            }),
            resolved: d.create_buffer(&wgpu::BufferDescriptor {
                label: Some("pass-times"),
                size: MAX_QUERIES as u64 * 8,
                usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            }),
            period: ctx.queue.get_timestamp_period() as f64,
        }
    }
}

impl GpuSolver {
    /// Validates and seeds `scene` on the GPU of `ctx`.
    pub fn new(ctx: Arc<GpuContext>, scene: &Scene) -> Result<GpuSolver, GpuError> {
        let seeding = scene.seed()?;
        GpuSolver::from_seeding(ctx, scene, seeding)
    }

    /// A solver for `scene` starting from `seeding`.
    pub fn from_seeding(ctx: Arc<GpuContext>, scene: &Scene, seeding: Seeding) -> Result<GpuSolver, GpuError> {
        let params = Params::of(scene);
        let effects = Effects::of(scene);
        let h = params.kernels.h;
        // The fixed-`H` wall passes see one image per axis; the adaptive passes every image.
        for (axis, b) in params.boundary.iter().enumerate() {
            if *b == Boundary::Wall && params.size[axis] < 2.0 * h && params.adaptive.is_none() {
                return Err(GpuError::Unsupported(format!(
                    "a walled axis shorter than two smoothing lengths (axis {axis})"
                )));
            }
        }
        let geo = params.grid();
        let n_cells = geo.cell_count() as u32;
        let p = &seeding.particles;
        let n_virtual: usize = seeding.objects.iter().map(|o| o.points.len()).sum();
        let most = p.len().max(n_virtual) as u32;
        let widest = most.max(set::sort_cells(n_cells, most));
        if widest.div_ceil(WG) > 65_535 {
            return Err(GpuError::Unsupported(
                "more than 4,194,240 particles or sort cells (grid and dead cells) in one dispatch".into(),
            ));
        }
        let mut gpu_params = GpuParams::new(&params, &geo, p.len() as u32);
        gpu_params.n_objects = seeding.objects.len() as u32;
        gpu_params.sort_carry = set::water_carry(params.adaptive.is_some());
        let plan = effects.plan(params.integrator);
        let walls = if plan.contains(&Pass::WallHeight) { EFFECT_WALLS } else { 0 };
        let viscous = plan.contains(&Pass::Viscosity) && params.adaptive.is_none();
        gpu_params.effects = walls | if viscous { EFFECT_VISCOSITY } else { 0 };
        let water = SortedSet::new(&ctx, "water", &gpu_params, p);
        let ground = scene.ground();
        let mut physics = Self::physics(&ctx, &gpu_params, &water);
        physics.terrain = ground.as_ref().map(|g| TerrainPass::new(&ctx, &water, g));
        let objects = (!seeding.objects.is_empty()).then(|| {
            Self::gpu_objects(
                &ctx,
                &gpu_params,
                &water,
                &physics,
                seeding.objects.into_iter().map(Object::new).collect(),
                params.origin,
                p.vol.iter().fold(0.0f32, |a, &v| a.max(v)) as f64,
            )
        });
        let mut s = GpuSolver {
            plan,
            initial_volume: p.vol.iter().map(|&v| v as f64).sum::<f64>() + seeding.outflow_volume,
            last_dt: params.max_dt,
            ground,
            ctx,
            params,
            gpu_params,
            effects,
            water,
            physics,
            objects,
            timer: None,
            stats: StepStats::default(),
            time: seeding.time,
            signal: None,
            raster: None,
            staging: StagingPool::default(),
        };
        let dynamic = s.objects.iter().flat_map(|o| &o.objects).filter(|o| o.body().is_some());
        s.gpu_params.push_reach = 2.0 * dynamic.map(|o| o.hull().1).fold(0.0, f64::max) as f32;
        // Dynamic objects are moved by the host first (contacts, at dt = 0), as the CPU's are.
        match s.dynamic() {
            true => s.move_objects(0.0),
            false => s.upload_motion(0.0),
        }
        // Heights, forces and the signal of the initial state, as the CPU backend primes. The
        // CPU's prime moves no water out of dynamic bodies (there is no sort yet to find it
        // by), so neither does this one: the objects are laid out only.
        let mut enc = s.ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("prime") });
        let mut r = Recorder::new(&mut enc, Pass::Integrate);
        for pass in s.plan.clone() {
            match pass {
                Pass::Integrate | Pass::Kick => {}
                Pass::ObjectMove => s.record_with(&mut r, pass, |s, r| s.record_place(r)),
                // The signal alone: with leapfrog the steps record it with the kick.
                Pass::TimeStep => s.record_with(&mut r, pass, |s, r| {
                    r.dispatch("signal", &s.ctx.pipelines.signal, &s.physics.signal, s.water.groups())
                }),
                _ => s.record_pass(&mut r, pass),
            }
        }
        drop(r);
        match s.dynamic() {
            true => {
                let first = s.settle_objects(enc);
                first.map_err(|e| GpuError::Device(format!("reading the objects' first loads back: {e}")))?;
            }
            false => {
                s.ctx.queue.submit([enc.finish()]);
            }
        }
        // The prime's solve re-read the heights at the lengths the seeding carried, so that a
        // resumed scene takes the steps the saved one would have; from now on each step's
        // solve moves them as the CPU's does.
        if let Some(a) = s.params.adaptive {
            s.gpu_params.solve_iterations = a.iterations;
            s.gpu_params.solve_growth = STEP_GROWTH;
            s.ctx.queue.write_buffer(&s.water.params, 0, bytemuck::bytes_of(&s.gpu_params));
        }
        Ok(s)
    }

    fn physics(ctx: &GpuContext, gp: &GpuParams, w: &SortedSet) -> Physics {
        let d = &ctx.device;
        let pl = &ctx.pipelines;
        let control = storage(d, "control", bytemuck::bytes_of(&Control::new()));
        // The signal reads the smoothing lengths only where they are adaptive.
        let unused = zeroed(d, "no-smoothing", 4);
        let smoothing = w.smoothing.as_ref().map_or(&unused, |c| &c.values);
        let adaptive = w.smoothing.as_ref().map(|c| {
            let lengths = zeroed(d, "lengths", w.capacity.max(1) as u64 * 16);
            let reach = zeroed(d, "reach", gp.n_cells as u64 * 4);
            let scratch = zeroed(d, "reach-scratch", gp.n_cells as u64 * 4);
            let forces = |p: &wgpu::ComputePipeline, label: &str| {
                bind(d, p, label, &[&w.params, &w.pos, &w.vel, &w.vol, &w.start, &lengths, &reach, &w.acc])
            };
            AdaptivePasses {
                height: bind(
                    d,
                    &pl.height_adaptive,
                    "height-adaptive",
                    &[&w.params, &w.pos, &w.vol, &w.start, &c.values, &w.h, &lengths, &control],
                ),
                reach_own: bind(d, &pl.reach_own, "reach-own", &[&w.params, &w.start, &c.values, &reach]),
                dilate_x: bind(d, &pl.reach_dilate_x, "reach-dilate-x", &[&w.params, &reach, &scratch]),
                dilate_y: bind(d, &pl.reach_dilate_y, "reach-dilate-y", &[&w.params, &scratch, &reach]),
                pressure: forces(&pl.pressure_adaptive, "pressure-adaptive"),
                viscosity: forces(&pl.viscosity_adaptive, "viscosity-adaptive"),
                lengths,
                reach,
            }
        });
        let dt_log = zeroed(d, "dt-log", MAX_BATCH as u64 * 4);
        // (u, V, h) per particle, packed by the height dispatch for the force dispatch's pairs;
        // the adaptive passes, which pack their own, leave it unused (one element bound).
        let packed = if w.smoothing.is_none() { w.capacity.max(1) } else { 1 };
        let pair_state = zeroed(d, "pair-state", packed as u64 * 16);
        let forces = |p: &wgpu::ComputePipeline, label: &str| {
            bind(d, p, label, &[&w.params, &w.pos, &pair_state, &w.start, &w.acc])
        };
        Physics {
            integrate: bind(
                d,
                &pl.integrate,
                "integrate",
                &[&w.params, &w.pos, &w.vel, &w.acc, &w.start, &control, &w.moved.pos, &w.moved.vel, &dt_log],
            ),
            height: bind(
                d,
                &pl.height,
                "height",
                &[&w.params, &w.pos, &w.vol, &w.start, &w.h, &control, &w.vel, &pair_state],
            ),
            forces: forces(&pl.forces, "forces"),
            signal: bind(d, &pl.signal, "signal", &[&w.params, &w.vel, &w.acc, &w.h, &w.start, &control, smoothing]),
            control,
            dt_log,
            adaptive,
            terrain: None,
        }
    }

    fn gpu_objects(
        ctx: &GpuContext,
        water_params: &GpuParams,
        w: &SortedSet,
        physics: &Physics,
        objects: Vec<Object>,
        origin: DVec2,
        largest_volume: f64,
    ) -> GpuObjects {
        let d = &ctx.device;
        let pl = &ctx.pipelines;
        let (mut local, mut owner, mut props) = (Vec::new(), Vec::new(), Vec::new());
        for (o, obj) in objects.iter().enumerate() {
            for &p in &obj.seed.points {
                local.push(p);
                owner.push(o as u32);
                props.push(Vec2::new(obj.seed.volume, obj.seed.depth));
            }
        }
        let mut vp = *water_params;
        vp.capacity = local.len() as u32;
        vp.drop_outside = 1;
        vp.sort_carry = set::VIRTUAL_CARRY;
        let mut seed = Particles::default();
        for (k, &p) in local.iter().enumerate() {
            seed.push(p, Vec2::ZERO, props[k].x, k as u32);
        }
        let set = SortedSet::new(ctx, "virtual", &vp, &seed);
        let control = &physics.control;
        let poses = storage(
            d,
            "poses",
            bytemuck::cast_slice(&objects.iter().map(|o| pose_of(o, origin, 0.0)).collect::<Vec<_>>()),
        );
        let push =
            objects.iter().any(|o| o.body().is_some()).then(|| Push::new(ctx, w, &poses, &objects, largest_volume));
        let local = storage(d, "virtual-local", bytemuck::cast_slice(&local));
        let owners = storage(d, "virtual-owner", bytemuck::cast_slice(&owner));
        let props = storage(d, "virtual-props", bytemuck::cast_slice(&props));
        let loads = zeroed(d, "virtual-loads", set.capacity as u64 * 16);
        let loads_group = match &physics.adaptive {
            None => bind(
                d,
                &pl.object_loads,
                "object-loads",
                &[
                    &w.params, &w.pos, &w.vel, &w.h, &w.vol, &w.start, &set.start, &set.pos, &set.vel, &set.h,
                    &set.vol, &loads,
                ],
            ),
            Some(a) => bind(
                d,
                &pl.object_loads_adaptive,
                "object-loads-adaptive",
                &[
                    &w.params, &w.pos, &w.vel, &w.vol, &w.start, &a.lengths, &set.start, &set.pos, &set.vel, &set.h,
                    &set.vol, &loads,
                ],
            ),
        };
        GpuObjects {
            place_group: bind(
                d,
                &pl.object_place,
                "object-place",
                &[
                    &set.params,
                    &poses,
                    &local,
                    &owners,
                    &props,
                    &set.moved.pos,
                    &set.moved.vel,
                    &set.moved.h,
                    &set.moved.vol,
                    &set.start,
                    control,
                    &set.moved.id,
                ],
            ),
            force_group: match &physics.adaptive {
                None => bind(
                    d,
                    &pl.object_force,
                    "object-force",
                    &[
                        &w.params, &w.pos, &w.vel, &w.h, &w.start, &set.start, &set.pos, &set.vel, &set.h, &set.vol,
                        &w.acc,
                    ],
                ),
                Some(a) => bind(
                    d,
                    &pl.object_force_adaptive,
                    "object-force-adaptive",
                    &[
                        &w.params, &w.pos, &w.vel, &w.start, &a.lengths, &set.start, &set.pos, &set.vel, &set.h,
                        &set.vol, &w.acc,
                    ],
                ),
            },
            objects,
            owner,
            poses,
            set,
            loads,
            loads_group,
            push,
        }
    }
}

/// `angle` brought into [-π, π].
fn wrap_angle(angle: f64) -> f64 {
    angle - std::f64::consts::TAU * (angle / std::f64::consts::TAU).round()
}

/// An object's pose block: its motion as the pose at the batch's elapsed time `since`.
fn pose_of(o: &Object, origin: DVec2, since: f32) -> GpuPose {
    let (m, rel) = (&o.motion, o.motion.position - origin);
    GpuPose {
        x: rel.x as f32,
        y: rel.y as f32,
        // Wrapped into [-π, π] (where hardware sin and cos are bounded), in f64 before the
        // cast so a spinning object keeps its f32 angle's precision: `wrap_angle` in
        // `shaders/common.wgsl`.
        angle: wrap_angle(m.angle) as f32,
        vx: m.velocity.x as f32,
        vy: m.velocity.y as f32,
        omega: m.angular_velocity as f32,
        since,
        wraps: o.body().is_some() as u32,
    }
}

impl GpuSolver {
    /// Records `pass` of a step into `r`, and what it recorded into the statistics.
    fn record_pass(&mut self, r: &mut Recorder, pass: Pass) {
        self.record_with(r, pass, |s, r| s.record_into(r));
    }

    /// Records `pass` into `r` by `record`, and what it recorded into the statistics.
    fn record_with(&mut self, r: &mut Recorder, pass: Pass, record: impl FnOnce(&Self, &mut Recorder)) {
        r.begin(pass);
        record(self, r);
        let (dispatches, commands) = r.begin(pass);
        self.stats.record_commands(pass, dispatches, commands);
    }

    fn record_into(&self, r: &mut Recorder) {
        let ctx = &*self.ctx;
        let pl = &ctx.pipelines;
        let b = &self.physics;
        let w = &self.water;
        let n = w.groups();
        match r.pass {
            // Every thread chooses the step from the last step's signal (as the CPU's
            // integrate pass chooses it) and takes it: `shaders/integrate.wgsl`.
            Pass::Integrate => r.dispatch("kick-drift", &pl.integrate, &b.integrate, n),
            Pass::ObjectMove => self.record_object_move(r, false),
            Pass::GridCount => w.record_count(ctx, r),
            Pass::GridScan => w.record_scan(ctx, r),
            Pass::GridScatter => w.record_scatter(ctx, r),
            Pass::Height => match &b.adaptive {
                None => r.dispatch("height", &pl.height, &b.height, n),
                Some(a) => {
                    let cells = self.gpu_params.n_cells.div_ceil(WG);
                    r.dispatch("height-adaptive", &pl.height_adaptive, &a.height, n);
                    r.dispatch("reach-own", &pl.reach_own, &a.reach_own, cells);
                    r.dispatch("reach-dilate-x", &pl.reach_dilate_x, &a.dilate_x, cells);
                    r.dispatch("reach-dilate-y", &pl.reach_dilate_y, &a.dilate_y, cells);
                }
            },
            // Fused into the height dispatch (`EFFECT_WALLS`); the adaptive passes have no
            // wall pass of their own.
            Pass::WallHeight => {}
            Pass::Pressure => match &b.adaptive {
                None => r.dispatch("forces", &pl.forces, &b.forces, n),
                Some(a) => r.dispatch("pressure-adaptive", &pl.pressure_adaptive, &a.pressure, n),
            },
            // Fused into the force dispatch (`EFFECT_WALLS`, `EFFECT_VISCOSITY`).
            Pass::WallPressure => {}
            Pass::Viscosity => match &b.adaptive {
                None => {}
                Some(a) => r.dispatch("viscosity-adaptive", &pl.viscosity_adaptive, &a.viscosity, n),
            },
            Pass::ObjectGrid => {
                let o = self.objects.as_ref().expect("the plan has objects");
                o.set.record_count(ctx, r);
                o.set.record_scan(ctx, r);
                o.set.record_scatter(ctx, r);
            }
            Pass::ObjectForce => {
                let o = self.objects.as_ref().expect("the plan has objects");
                match b.adaptive {
                    None => r.dispatch("object-force", &pl.object_force, &o.force_group, n),
                    Some(_) => r.dispatch("object-force-adaptive", &pl.object_force_adaptive, &o.force_group, n),
                }
                // Dynamic objects' loads, for the kick that closes the step (read back with it).
                if o.push.is_some() {
                    self.record_loads(r);
                }
            }
            Pass::Terrain => {
                let t = b.terrain.as_ref().expect("the plan has terrain");
                r.dispatch("terrain", &t.pipeline, &t.group, n);
            }
            // Leapfrog's closing half kick and the reduction of signal speed and acceleration
            // the next step's dt is chosen from, in one dispatch (`shaders/signal.wgsl`): the
            // kick records it, and the time-step pass after it then records nothing.
            Pass::Kick => r.dispatch("kick-signal", &pl.signal, &b.signal, n),
            Pass::TimeStep if self.plan.contains(&Pass::Kick) => {}
            Pass::TimeStep => r.dispatch("signal", &pl.signal, &b.signal, n),
            Pass::Raster => unreachable!("the raster is not a step pass"),
        }
    }

    /// The object-move pass: water pushed out of the dynamic bodies (with the impulses that
    /// gives) and the virtual particles laid out. Within a step the push works on the water the
    /// integrate pass moved, and the impulses were zeroed before the step's first dispatch
    /// ([`clear_impulses`](Self::clear_impulses)); `between_steps` (a pose set) it works on the
    /// sorted water and zeroes them itself.
    fn record_object_move(&self, r: &mut Recorder, between_steps: bool) {
        let o = self.objects.as_ref().expect("the plan has objects");
        let pl = &self.ctx.pipelines;
        if let Some(push) = &o.push {
            if between_steps {
                r.clear(&push.impulses);
            }
            let group = if between_steps { &push.push_sorted } else { &push.push_group };
            r.dispatch("object-push", &pl.object_push, group, self.water.groups());
            let objects = (o.objects.len() as u32).div_ceil(WG);
            r.dispatch("object-impulse", &pl.object_impulse, &push.impulse_group, objects);
        }
        self.record_place(r);
    }

    /// Zeroes the dynamic bodies' impulses for a step's push, before the step's first dispatch:
    /// a clear cannot be recorded inside a compute pass, and there it splits none (the
    /// integrate dispatch before the push does not touch them). Nothing without dynamic bodies.
    fn clear_impulses(&mut self, r: &mut Recorder) {
        if self.dynamic() {
            self.record_with(r, Pass::ObjectMove, |s, r| {
                let push = s.objects.as_ref().and_then(|o| o.push.as_ref()).expect("dynamic");
                r.clear(&push.impulses);
            });
        }
    }

    /// The objects' layout: their virtual particles at the uploaded poses
    /// (`shaders/object_place.wgsl`).
    fn record_place(&self, r: &mut Recorder) {
        let o = self.objects.as_ref().expect("the scene has objects");
        r.dispatch("object-place", &self.ctx.pipelines.object_place, &o.place_group, o.set.groups());
    }

    /// The objects' loads pass: the reactions of the object-force pass's pairs, per virtual
    /// particle (`shaders/object_loads*.wgsl`).
    fn record_loads(&self, r: &mut Recorder) {
        let o = self.objects.as_ref().expect("the scene has objects");
        let pl = &self.ctx.pipelines;
        let pipeline = if self.physics.adaptive.is_some() { &pl.object_loads_adaptive } else { &pl.object_loads };
        r.dispatch("object-loads", pipeline, &o.loads_group, o.set.groups());
    }

    /// Whether the scene has dynamic objects, which the host moves step by step.
    fn dynamic(&self) -> bool {
        self.objects.as_ref().is_some_and(|o| o.push.is_some())
    }

    /// Uploads the host's object poses as those at the batch's elapsed time `since` (the GPU
    /// moves them on by the time elapsed after it) and the objects' fastest point speed, which
    /// bounds dt.
    fn upload_motion(&mut self, since: f32) {
        let Some(o) = &self.objects else { return };
        let poses: Vec<GpuPose> = o.objects.iter().map(|obj| pose_of(obj, self.params.origin, since)).collect();
        self.ctx.queue.write_buffer(&o.poses, 0, bytemuck::cast_slice(&poses));
        self.gpu_params.object_speed = objects::signal(&o.objects).0;
        self.ctx.queue.write_buffer(&self.water.params, 0, bytemuck::bytes_of(&self.gpu_params));
    }

    /// Sums the loads pass's `reactions` (by virtual particle `ids`) per object on the host in f64: the force, and the torque
    /// about the centroid at each virtual particle.
    fn sum_loads(&self, reactions: &[[f32; 4]], ids: &[u32]) -> Vec<Load> {
        let o = self.objects.as_ref().expect("the scene has objects");
        let centres: Vec<DVec2> = o.objects.iter().map(|obj| obj.motion.position - self.params.origin).collect();
        // A dynamic object's particles across a periodic seam are its part there: their lever
        // arms are taken to the nearest image, as the CPU's are.
        let periods: Vec<[f64; 2]> =
            o.objects.iter().map(|obj| obj.periods(self.params.boundary, self.params.size)).collect();
        let mut loads = vec![Load::default(); o.objects.len()];
        for (r, &id) in reactions.iter().zip(ids) {
            let force = DVec2::new(r[0] as f64, r[1] as f64);
            if force == DVec2::ZERO {
                continue;
            }
            let k = o.owner[id as usize] as usize;
            let arm = DVec2::new(r[2] as f64, r[3] as f64) - centres[k];
            loads[k].force += force;
            loads[k].torque += (arm + objects::image_shift(arm, periods[k])).perp_dot(force);
        }
        loads
    }

    /// Moves the objects on the host for a step of `dt`, as the CPU's do (the first kick, the
    /// drift, contacts, seams: [`objects::advance_all`]), and uploads the poses as those at the
    /// step's end, with the step itself for the GPU's time step to take.
    fn move_objects(&mut self, dt: f64) {
        let kick = self.params.first_kick(dt);
        let (origin, size) = (self.params.origin, self.params.size.as_dvec2());
        let walls = contact::Walls::of(&self.params);
        let o = self.objects.as_mut().expect("the scene has objects");
        objects::advance_all(&mut o.objects, kick, dt, true, &walls, origin, size);
        self.gpu_params.host_dt = dt as f32;
        self.upload_motion(dt as f32);
    }

    /// After a dynamic scene's step of `dt` (or its prime, `dt` = 0): gives each dynamic object
    /// the impulse the water moved out of it gave (as the GPU gave it to its virtual
    /// particles), every object the loads of the step's force pass, and the dynamic ones the
    /// closing half kick of leapfrog; keeps the control block for the next step's choice.
    fn finish_objects(&mut self, dt: f64, parts: &[Vec<u32>]) {
        let [reactions, ids, words, control] = parts else { unreachable!("a dynamic scene's object parts") };
        let loads = self.sum_loads(bytemuck::cast_slice(reactions), ids);
        self.signal = Some(bytemuck::pod_read_unaligned(bytemuck::cast_slice(control)));
        let leapfrog = self.params.integrator == Integrator::Leapfrog;
        let o = self.objects.as_mut().expect("the scene has objects");
        let push = o.push.as_ref().expect("the scene has dynamic objects");
        for (k, obj) in o.objects.iter_mut().enumerate() {
            obj.load = loads[k];
            let Some(b) = obj.body().copied() else { continue };
            let sum = |w: usize, scale: f64| {
                let (low, high) = (words[k * IMPULSE_WORDS + w] as u64, words[k * IMPULSE_WORDS + w + 1] as u64);
                ((high << 32) | low) as i64 as f64 / scale
            };
            let [scale, scale_torque] = push.scales[k];
            let impulse = DVec2::new(sum(0, scale), sum(2, scale));
            obj.motion.velocity += impulse / b.mass;
            obj.motion.angular_velocity += sum(4, scale_torque) / b.inertia;
            if leapfrog {
                obj.kick(0.5 * dt);
            }
        }
    }

    /// Submits `enc` (which laid the objects out and ran the loads pass, and in a dynamic scene
    /// moved water out of the bodies first), reads the results back in one read-back and, in a
    /// dynamic scene, gives them to the bodies (a step of no time: no kick). The loads.
    fn settle_objects(&mut self, enc: wgpu::CommandEncoder) -> Result<Vec<Load>, DeviceError> {
        let parts = self.submit_and_read(enc, &self.object_parts())?;
        if self.dynamic() {
            self.finish_objects(0.0, &parts);
        }
        Ok(self.sum_loads(bytemuck::cast_slice(&parts[0]), &parts[1]))
    }

    /// One step of a scene with dynamic objects, at most `remaining` seconds: the host chooses
    /// it from the last step's signal and the objects' (as the CPU's `choose_dt` does), moves
    /// the objects, and the GPU takes the step; the impulses and loads come back after it.
    /// `None` where the step rounds to nothing.
    fn dynamic_step(&mut self, remaining: f64) -> Result<Option<f64>, StepError> {
        let c = match self.signal {
            Some(c) => c,
            None => self.read::<Control>(&self.physics.control, 1)?[0],
        };
        let h = match self.params.adaptive {
            Some(_) => f32::from_bits(c.smoothing_bits),
            None => self.params.kernels.h,
        };
        let (speed, accel) = objects::signal(&self.objects.as_ref().expect("the scene has objects").objects);
        let (speed, accel) = (f32::from_bits(c.speed_bits).max(speed), f32::from_bits(c.accel_bits).max(accel));
        let dt = super::choose_dt(&self.params, h, speed, accel, remaining).map_err(|(dt, number)| {
            StepError::Unstable { time: self.time, dt: dt as f64, number: number as f64, max_cfl: self.params.max_cfl }
        })?;
        if dt.is_nan() || dt <= 0.0 {
            return Ok(None);
        }
        self.move_objects(dt as f64);
        self.reset_control(dt);
        let Submitted { control: c, taken, objects: parts } = self.submit_steps_and_read(1, true)?;
        let dt = taken.first().copied().unwrap_or(0.0);
        self.finish_objects(dt, &parts);
        if dt > 0.0 {
            self.time += dt;
            self.stats.record_step(dt);
            self.last_dt = dt;
        }
        self.check_flags(&c, remaining)?;
        Ok((dt > 0.0).then_some(dt))
    }

    /// Copies `count` elements of `buffer` back to the host and waits for them.
    fn read<T: Pod>(&self, buffer: &wgpu::Buffer, count: usize) -> Result<Vec<T>, DeviceError> {
        self.read_later(buffer, count, false).wait()
    }

    /// Submits the copy of `count` elements of `buffer` into a staging buffer and asks for it
    /// to be mapped, without waiting: steps recorded after it run while it is in flight. With
    /// `reuse` (a read-back that repeats) the staging buffer comes from and goes back to the
    /// solver's [`StagingPool`].
    fn read_later<T: Pod>(&self, buffer: &wgpu::Buffer, count: usize, reuse: bool) -> Readback<T> {
        let enc = self.ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("readback") });
        self.copy_out(enc, &[(buffer, (count * std::mem::size_of::<T>()) as u64)], reuse)
    }

    /// Submits `enc` with copies of `parts` (each a buffer and the bytes from its start, a
    /// multiple of 4) one after another into one staging buffer, and asks for it to be mapped:
    /// one read-back, one wait, for the lot. `reuse`: as in [`read_later`](Self::read_later).
    fn copy_out<T: Pod>(
        &self,
        mut enc: wgpu::CommandEncoder,
        parts: &[(&wgpu::Buffer, u64)],
        reuse: bool,
    ) -> Readback<T> {
        let bytes: u64 = parts.iter().map(|p| p.1).sum();
        let d = &self.ctx.device;
        let injected = self.ctx.injected_failure();
        if bytes == 0 || injected {
            self.ctx.queue.submit([enc.finish()]);
            return Readback {
                device: d.clone(),
                injected,
                staging: None,
                pool: None,
                bytes,
                index: None,
                mapped: None,
                _of: PhantomData,
            };
        }
        let pool = reuse.then(|| self.staging.clone());
        let size = bytes.next_multiple_of(4);
        let staging = match &pool {
            Some(p) => p.take(d, size),
            None => staging_buffer(d, size),
        };
        let mut at = 0;
        for &(buffer, part) in parts.iter().filter(|p| p.1 > 0) {
            enc.copy_buffer_to_buffer(buffer, 0, &staging, at, Some(part));
            at += part;
        }
        let index = self.ctx.queue.submit([enc.finish()]);
        let (tx, rx) = std::sync::mpsc::channel();
        staging.slice(..).map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        Readback {
            device: d.clone(),
            injected: false,
            staging: Some(staging),
            pool,
            bytes,
            index: Some(index),
            mapped: Some(rx),
            _of: PhantomData,
        }
    }

    /// Submits `enc` and reads `parts` back in one read-back ([`copy_out`](Self::copy_out)):
    /// the 32-bit words of each part.
    fn submit_and_read(
        &self,
        enc: wgpu::CommandEncoder,
        parts: &[(&wgpu::Buffer, u64)],
    ) -> Result<Vec<Vec<u32>>, DeviceError> {
        let words = self.copy_out::<u32>(enc, parts, true).wait()?;
        let mut at = 0;
        Ok(parts
            .iter()
            .map(|&(_, bytes)| {
                let n = bytes as usize / 4;
                at += n;
                words[at - n..at].to_vec()
            })
            .collect())
    }

    /// What a scene's objects read back after a step (or the prime, or a pose set): the loads
    /// pass's reactions and the ids of the virtual particles, and for a dynamic scene the
    /// impulse sums and the control block.
    fn object_parts(&self) -> Vec<(&wgpu::Buffer, u64)> {
        let o = self.objects.as_ref().expect("the scene has objects");
        let n = o.set.capacity as u64;
        let mut parts = vec![(&o.loads, n * 16), (&o.set.id, n * 4)];
        if let Some(push) = &o.push {
            parts.push((&push.impulses, (o.objects.len() * IMPULSE_WORDS * 4) as u64));
            parts.push((&self.physics.control, std::mem::size_of::<Control>() as u64));
        }
        parts
    }

    /// Live water particles (the scan's total).
    fn live(&self) -> Result<usize, DeviceError> {
        let n_cells = self.gpu_params.n_cells as usize;
        let start: Vec<u32> = self.read(&self.water.start, n_cells + 1)?;
        Ok(start[n_cells] as usize)
    }

    /// Runs up to `steps` steps that together advance at most `remaining` seconds, in one
    /// submission (a scene with dynamic objects: one per step), and returns the steps taken.
    fn batch(&mut self, remaining: f64, steps: u32) -> Result<Batch, StepError> {
        let steps = steps.clamp(1, MAX_BATCH);
        if self.dynamic() {
            let mut batch = Batch { recorded: 0, taken: Vec::new() };
            // Within the slack of the target the batch is done, as the CPU's `advance_to` is.
            let mut left = remaining;
            while batch.recorded < steps && left > super::TIME_SLACK {
                batch.recorded += 1;
                match self.dynamic_step(left)? {
                    Some(dt) => {
                        batch.taken.push(dt);
                        left -= dt;
                    }
                    None => break,
                }
            }
            return Ok(batch);
        }
        // Rounded down so the GPU never overshoots the host's target time.
        let left = super::round_down_f32(remaining.max(0.0));
        self.upload_motion(0.0);
        self.reset_control(left);
        // With timestamps, a batch is as long as its queries allow (two per pass and step).
        let steps = match &self.timer {
            Some(_) => steps.min(MAX_QUERIES / (2 * self.plan.len() as u32)).max(1),
            None => steps,
        };
        let (c, taken) = self.submit_steps(steps)?;
        for &dt in &taken {
            self.time += dt;
            self.stats.record_step(dt);
            // The host's (kinematic) objects take the same f64 steps as the CPU backend's.
            for o in self.objects.iter_mut().flat_map(|o| o.objects.iter_mut()) {
                o.advance(0.0, dt);
            }
        }
        if let Some(&dt) = taken.last() {
            self.last_dt = dt;
        }
        self.check_flags(&c, remaining)?;
        Ok(Batch { recorded: steps, taken })
    }

    /// Starts a batch that may advance `left` seconds: no time elapsed, no step taken, no flag.
    fn reset_control(&self, left: f32) {
        let q = &self.ctx.queue;
        q.write_buffer(&self.physics.control, 0, bytemuck::cast_slice(&[0.0f32, 0.0, left]));
        q.write_buffer(&self.physics.control, 12, bytemuck::cast_slice(&[0u32]));
        q.write_buffer(&self.physics.control, 24, bytemuck::cast_slice(&[0u32, 0]));
    }

    /// Records `steps` steps of the plan (submitted [`CHUNK`] steps at a time, so the GPU works
    /// while the host records), runs them, and reads back the control block and the sizes of
    /// the steps that advanced time (and each pass's GPU time, with timestamps) in one read-back.
    fn submit_steps(&mut self, steps: u32) -> Result<(Control, Vec<f64>), StepError> {
        let s = self.submit_steps_and_read(steps, false)?;
        Ok((s.control, s.taken))
    }

    /// [`submit_steps`](Self::submit_steps), with [`object_parts`](Self::object_parts) in the
    /// same read-back where `objects` (a dynamic scene's step).
    fn submit_steps_and_read(&mut self, steps: u32, objects: bool) -> Result<Submitted, DeviceError> {
        let ctx = self.ctx.clone();
        let encoder = || ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("steps") });
        let mut enc = encoder();
        let started = Instant::now();
        let mut query = 0;
        for step in 0..steps {
            if step > 0 && step % CHUNK == 0 {
                let chunk = std::mem::replace(&mut enc, encoder());
                self.ctx.queue.submit([chunk.finish()]);
            }
            // One compute pass for the step, unless timestamps between its passes split it.
            let mut r = Recorder::new(&mut enc, Pass::Integrate);
            self.clear_impulses(&mut r);
            for k in 0..self.plan.len() {
                let pass = self.plan[k];
                if let Some(t) = &self.timer {
                    r.close().write_timestamp(&t.queries, query);
                }
                self.record_pass(&mut r, pass);
                if let Some(t) = &self.timer {
                    r.close().write_timestamp(&t.queries, query + 1);
                    query += 2;
                }
            }
            self.stats.compute_passes += r.compute_passes;
        }
        if let Some(t) = &self.timer {
            enc.resolve_query_set(&t.queries, 0..query, &t.resolved, 0);
        }
        // One read-back: the control block, the step sizes, the timestamps, and what else asked.
        let mut parts = vec![
            (&self.physics.control, std::mem::size_of::<Control>() as u64),
            // The whole log, whatever the batch's length, so that every batch's read-back is
            // one size and reuses one staging buffer; only this batch's steps are read.
            (&self.physics.dt_log, MAX_BATCH as u64 * 4),
        ];
        // All the queries, whatever the batch's length: one size, one staging buffer.
        if let Some(t) = &self.timer {
            parts.push((&t.resolved, MAX_QUERIES as u64 * 8));
        }
        let timed = parts.len();
        if objects {
            parts.extend(self.object_parts());
        }
        let mut words = self.submit_and_read(enc, &parts)?;
        let extra = words.split_off(timed);
        let control: Control = bytemuck::pod_read_unaligned(bytemuck::cast_slice(&words[0]));
        let log: &[f32] = &bytemuck::cast_slice(&words[1])[..steps as usize];
        // Each pass's GPU time from its two timestamps; without timestamps runs are counted
        // with zero time and only the batches' wall time is known (`StepStats::batch_seconds`).
        let ticks: Vec<u64> = match words.get(2) {
            Some(w) => bytemuck::pod_collect_to_vec(w),
            None => Vec::new(),
        };
        let period = self.timer.as_ref().map_or(0.0, |t| t.period);
        let mut k = 0;
        for _ in 0..steps {
            for &pass in &self.plan {
                let ns = match (ticks.get(k), ticks.get(k + 1)) {
                    (Some(&a), Some(&b)) => b.saturating_sub(a) as f64 * period,
                    _ => 0.0,
                };
                self.stats.record(pass, std::time::Duration::from_nanos(ns as u64));
                k += 2;
            }
        }
        self.stats.batch_seconds += started.elapsed().as_secs_f64();
        let taken = log.iter().map(|&dt| dt as f64).filter(|&dt| dt > 0.0).collect();
        Ok(Submitted { control, taken, objects: extra })
    }

    /// The error a batch's flags report, if any: a non-finite value, or a fixed step over the
    /// stability limit (`remaining`: what the batch might still advance).
    fn check_flags(&self, c: &Control, remaining: f64) -> Result<(), StepError> {
        if c.flags & FLAG_NON_FINITE != 0 {
            return Err(StepError::NonFinite { quantity: "velocity, acceleration or height", step: self.stats.steps });
        }
        if c.flags & FLAG_UNSTABLE != 0 {
            let dt = match self.params.time_step {
                crate::scene::TimeStep::Fixed(dt) => dt.min(remaining),
                crate::scene::TimeStep::Adaptive(_) => 0.0,
            };
            return Err(StepError::Unstable {
                time: self.time,
                dt,
                number: c.refused_number as f64,
                max_cfl: self.params.max_cfl,
            });
        }
        Ok(())
    }

    /// Raw particle state in cell order, as [`super::CpuSolver::state`] gives it: what the
    /// agreement tests compare. Accelerations only when `with_acc` (outputs do not need them),
    /// adaptive smoothing lengths only when `with_smoothing` (snapshots and samples read them,
    /// particle dumps and diagnostics do not).
    fn read_state(&self, with_acc: bool, with_smoothing: bool) -> Result<Particles, DeviceError> {
        let n = self.live()?;
        Ok(Particles {
            pos: self.read(&self.water.pos, n)?,
            vel: self.read(&self.water.vel, n)?,
            acc: if with_acc { self.read(&self.water.acc, n)? } else { Vec::new() },
            h: self.read(&self.water.h, n)?,
            vol: self.read(&self.water.vol, n)?,
            id: self.read(&self.water.id, n)?,
            smoothing: match &self.water.smoothing {
                Some(c) if with_smoothing => self.read(&c.values, n)?,
                _ => Vec::new(),
            },
        })
    }

    /// Staging buffers made for the read-backs that repeat (batches' control blocks, rasters)
    /// since the solver was made: a few, however many batches and frames were read.
    pub fn staging_buffers_made(&self) -> u64 {
        self.staging.0.made.load(std::sync::atomic::Ordering::Relaxed)
    }

    /// The whole particle state, read back from the GPU.
    pub fn state(&self) -> Result<Particles, DeviceError> {
        self.read_state(true, true)
    }
}

impl Solver for GpuSolver {
    fn backend(&self) -> BackendInfo {
        BackendInfo {
            backend: "gpu",
            adapter: format!("{} ({:?}, {:?})", self.ctx.info.name, self.ctx.info.device_type, self.ctx.info.backend),
            adapter_type: self.ctx.adapter_type(),
        }
    }

    fn time(&self) -> f64 {
        self.time
    }

    fn step(&mut self, max_dt: f64) -> Result<f64, StepError> {
        Ok(self.batch(max_dt, 1)?.taken.first().copied().unwrap_or(0.0))
    }

    /// Records up to 256 steps per submission and reads back only their sizes.
    fn run_steps(&mut self, n: u64) -> Result<(), StepError> {
        let mut left = n;
        while left > 0 {
            let k = left.min(MAX_BATCH as u64) as u32;
            left -= self.batch(f64::INFINITY, k)?.recorded as u64;
        }
        Ok(())
    }

    /// Records many steps per submission and reads back only their sizes.
    fn advance_while(&mut self, until: f64, go_on: &mut dyn FnMut(f64) -> bool) -> Result<(), StepError> {
        while self.time < until - super::TIME_SLACK {
            let remaining = until - self.time;
            let estimate = (remaining / self.last_dt.max(1e-9)).ceil().min(MAX_BATCH as f64) as u32;
            let taken = self.batch(remaining, estimate.max(1))?.taken;
            if !go_on(self.time) {
                break;
            }
            if taken.is_empty() && self.time < until - super::TIME_SLACK {
                // Nothing advanced although time is left: the remaining budget rounds to zero.
                break;
            }
        }
        Ok(())
    }

    fn particles(&self) -> Result<Vec<ParticleRecord>, DeviceError> {
        let p = self.read_state(false, false)?;
        let o = self.params.origin;
        let mut out: Vec<(u32, ParticleRecord)> = (0..p.len())
            .map(|i| {
                let w = o + p.pos[i].as_dvec2();
                (p.id[i], [w.x as f32, w.y as f32, p.h[i], p.vel[i].x, p.vel[i].y])
            })
            .collect();
        out.sort_unstable_by_key(|r| r.0);
        Ok(out.into_iter().map(|r| r.1).collect())
    }

    fn defers_raster(&self) -> bool {
        true
    }

    /// Waits for the read-back and copies the mapped staging buffer straight into `out`.
    fn raster_into(&mut self, spec: &RasterSpec, out: &mut [f32]) -> Result<(), DeviceError> {
        self.raster_later(spec).wait_into(out)
    }

    /// Records and submits the raster pass and its read-back without waiting for either.
    fn raster_later(&mut self, spec: &RasterSpec) -> LaterField {
        let started = Instant::now();
        let d = &self.ctx.device;
        let cells = spec.nx * spec.ny;
        let gp = self.gpu_params.with_raster(spec, self.params.origin);
        let pl = &self.ctx.pipelines;
        let adaptive = match (&self.physics.adaptive, &self.water.smoothing) {
            (Some(a), Some(c)) => Some((a, c)),
            _ => None,
        };
        let pipeline = if adaptive.is_some() { &pl.raster_adaptive } else { &pl.raster };
        match &self.raster {
            Some(t) if t.cells == cells => self.ctx.queue.write_buffer(&t.params, 0, bytemuck::bytes_of(&gp)),
            _ => {
                let field = zeroed(d, "height-field", cells as u64 * 4);
                let params = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("raster-params"),
                    contents: bytemuck::bytes_of(&gp),
                    usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                });
                let w = &self.water;
                let group = match adaptive {
                    Some((a, c)) => bind(
                        d,
                        pipeline,
                        "raster",
                        &[&params, &w.pos, &w.vol, &w.start, &w.h, &c.values, &a.reach, &field],
                    ),
                    None => bind(d, pipeline, "raster", &[&params, &w.pos, &w.vol, &w.start, &w.h, &field]),
                };
                self.raster = Some(RasterTarget { cells, field, params, group });
            }
        }
        let target = self.raster.as_ref().expect("made above");
        let (field, group) = (&target.field, &target.group);
        let mut enc = d.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("raster") });
        {
            let mut cp =
                enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("raster"), timestamp_writes: None });
            cp.set_pipeline(pipeline);
            cp.set_bind_group(0, group, &[]);
            cp.dispatch_workgroups((spec.nx as u32).div_ceil(8), (spec.ny as u32).div_ceil(8), 1);
        }
        self.ctx.queue.submit([enc.finish()]);
        let pending = self.read_later::<f32>(field, cells, true);
        // The pass's time here is its recording and submission; the GPU runs it meanwhile.
        self.stats.record(Pass::Raster, started.elapsed());
        // The dispatch, and the copy into the read-back buffer `read_later` records.
        self.stats.record_commands(Pass::Raster, 1, 2);
        // A surface field adds the bed on the host, from a raster of it kept across frames.
        let mut ground = match (&mut self.ground, spec.height) {
            (Some(g), Height::Surface) => {
                g.raster(spec);
                Some(g.clone())
            }
            _ => None,
        };
        let spec = *spec;
        LaterField::new(spec, move |out| {
            pending.wait_into(out)?;
            if let Some(g) = &mut ground {
                g.onto(&spec, out);
            }
            Ok(())
        })
    }

    /// Reads the particles and cell starts back and gathers on the host: a sample is a few
    /// points, not worth a pass of its own.
    fn sample(&mut self, points: &[DVec2]) -> Result<Vec<PointSample>, StepError> {
        let p = self.read_state(false, true)?;
        let start: Vec<u32> = self.read(&self.water.start, self.gpu_params.n_cells as usize + 1)?;
        let geo = self.params.grid();
        let n = Neighbourhood { geo: &geo, start: &start, pos: &p.pos };
        let (walls, origin) = (&self.params.walls(), self.params.origin);
        let reach: Vec<f32> = match &self.physics.adaptive {
            Some(a) => self.read(&a.reach, geo.cell_count())?,
            None => Vec::new(),
        };
        let support = self.params.raster_support(&p.smoothing, &reach);
        let bed = self.ground.as_ref().map(|g| &g.bed);
        Ok(raster::sample(&n, &p.vol, &p.h, &p.vel, &support, walls, bed, origin, points))
    }

    fn snapshot(&self) -> Result<Seeding, StepError> {
        let particles = self.read_state(true, true)?;
        let objects =
            self.objects.as_ref().map_or(Vec::new(), |o| o.objects.iter().map(Object::current_seed).collect());
        let live: f64 = particles.vol.iter().map(|&v| v as f64).sum();
        Ok(Seeding { particles, objects, time: self.time, outflow_volume: self.initial_volume - live })
    }

    fn diagnostics(&self) -> Result<Diagnostics, DeviceError> {
        let Particles { pos, vel, h, vol, .. } = self.read_state(false, false)?;
        let live: f64 = vol.iter().map(|&v| v as f64).sum();
        let d = Diagnostics::of(&vel, &h, &vol, self.params.gravity, self.initial_volume - live);
        Ok(d.with_bed(self.ground.as_ref().map(|g| &g.bed), &pos, &vol, self.params.gravity))
    }

    /// Timestamps before and after every pass where the adapter has them; they split the
    /// step's one compute pass into one per pass that dispatches and make a batch at most
    /// 4096 / (2 × passes) steps long, so they are written only while asked for.
    fn time_passes(&mut self, on: bool) {
        self.timer = match (on && self.ctx.timestamps, self.timer.take()) {
            (false, _) => None,
            (true, Some(t)) => Some(t),
            (true, None) => Some(Timer::new(&self.ctx)),
        };
    }

    fn times_passes(&self) -> bool {
        self.timer.is_some()
    }

    fn stats(&self) -> &StepStats {
        &self.stats
    }

    fn effects(&self) -> Effects {
        self.effects
    }

    fn object_count(&self) -> usize {
        self.objects.as_ref().map_or(0, |o| o.objects.len())
    }

    fn object_motion(&self, index: usize) -> Result<ObjectMotion, SolverError> {
        super::objects::motion(self.objects.as_ref().map_or(&[], |o| &o.objects), index)
    }

    /// The reactions of the object-force pass's pairs, gathered per virtual particle on the
    /// GPU (`shaders/object_loads*.wgsl`) and summed per object on the host in f64: the force,
    /// and the torque about the centroid. Only when asked: the loads of a kinematic object are
    /// an output, not a part of the step. In a scene without dynamic objects the virtual
    /// particles are first laid out at the host's poses (one `set_object_motion` set between
    /// steps included) and sorted, as the next step lays them out again; what comes back is a
    /// `vec4` and an id per virtual particle, not the water.
    fn object_loads(&mut self) -> Result<Vec<Load>, StepError> {
        if self.object_count() == 0 {
            return Ok(Vec::new());
        }
        self.upload_motion(0.0);
        // No time has elapsed since the host's poses.
        self.ctx.queue.write_buffer(&self.physics.control, 4, bytemuck::cast_slice(&[0.0f32]));
        let mut enc = self.ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("loads") });
        // A dynamic scene's virtual particles are those the last step (or pose) laid out and
        // sorted, before the bodies' closing kick, as the CPU's are; a kinematic scene's are
        // laid out at the host's poses (a query moves no water out of the bodies).
        let mut r = Recorder::new(&mut enc, Pass::ObjectMove);
        if !self.dynamic() {
            self.record_place(&mut r);
            r.begin(Pass::ObjectGrid);
            self.record_into(&mut r);
        }
        r.begin(Pass::ObjectForce);
        self.record_loads(&mut r);
        drop(r);
        let parts = self.submit_and_read(enc, &self.object_parts()[..2])?;
        Ok(self.sum_loads(bytemuck::cast_slice(&parts[0]), &parts[1]))
    }

    fn ground(&mut self) -> Option<&mut Ground> {
        self.ground.as_mut()
    }

    /// In a scene with dynamic objects the new pose takes effect at once, as on the CPU: the
    /// contacts are resolved, water is moved out of the bodies (with the impulses that gives)
    /// and every load read again, for the next step's first kick. Otherwise the pose is
    /// uploaded when the next batch starts.
    fn set_object_motion(&mut self, index: usize, motion: ObjectMotion) -> Result<(), SolverError> {
        super::objects::set_motion(self.objects.as_mut().map_or(&mut [], |o| &mut o.objects), index, motion)?;
        if self.dynamic() {
            self.move_objects(0.0);
            // No time has elapsed since the poses.
            self.ctx.queue.write_buffer(&self.physics.control, 4, bytemuck::cast_slice(&[0.0f32]));
            let mut enc =
                self.ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("pose") });
            let mut r = Recorder::new(&mut enc, Pass::ObjectMove);
            self.record_object_move(&mut r, true);
            r.begin(Pass::ObjectGrid);
            self.record_into(&mut r);
            r.begin(Pass::ObjectForce);
            self.record_loads(&mut r);
            drop(r);
            self.settle_objects(enc)?;
        }
        Ok(())
    }

    fn apply_impulse(&mut self, index: usize, impulse: DVec2, at: DVec2) -> Result<(), SolverError> {
        super::objects::apply_impulse(self.objects.as_mut().map_or(&mut [], |o| &mut o.objects), index, impulse, at)
    }
}

#[cfg(test)]
mod tests {
    use super::wrap_angle;
    use std::f64::consts::PI;

    /// Object angles reach the GPU within [-π, π] and at f32's precision there: a spinning
    /// object's raw angle (1000.3 rad) cast to f32 would be up to 3e-5 rad off.
    #[test]
    fn object_angles_are_wrapped_before_the_cast() {
        for angle in [1000.3, -1000.3, 3.2, -3.2, 0.5, PI, -PI, 0.0] {
            let w = wrap_angle(angle);
            assert!((-PI..=PI).contains(&w), "{angle} wrapped to {w}");
            assert!((w.sin() - angle.sin()).abs() < 1e-12 && (w.cos() - angle.cos()).abs() < 1e-12, "{angle}: {w}");
            let sent = w as f32 as f64;
            assert!((sent.sin() - angle.sin()).abs() < 2e-7, "{angle}: the f32 angle {sent} is off");
        }
    }
}
