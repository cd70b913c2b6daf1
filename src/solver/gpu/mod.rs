//! The wgpu backend: every pass of the step, from the neighbour sort to the time-step choice,
//! in compute shaders (`shaders/`, one pass per file), so nothing but requested outputs is read
//! back. Each GPU pass has a CPU twin in [`super::cpu`] and a test that the two agree.
//!
//! Layout follows the CPU backend: particle state in cell order (structure of arrays),
//! re-sorted every step by a counting sort whose scatter is made stable by sorting each cell's
//! slots, so the permutation equals the CPU's exactly. The time step is chosen on the GPU from
//! a max-reduction of the signal speed; the host records many steps into one command encoder
//! and reads back only the step sizes (a few bytes) after each batch.

mod context;
mod params;

pub use context::{AdapterChoice, GpuContext, GpuError};

use std::sync::Arc;
use std::time::Instant;

use bytemuck::Pod;
use glam::DVec2;
use wgpu::util::DeviceExt;

use self::params::{Control, GpuParams, FLAG_NON_FINITE, FLAG_UNSTABLE};
use super::{
    BackendInfo, Diagnostics, Effects, ObjectMotion, Params, ParticleRecord, Pass, Solver, SolverError, StepError,
    StepStats,
};
use crate::field::{HeightField, RasterSpec};
use crate::scene::{Boundary, Scene, Seeding};
use crate::sph::{GridGeometry, Particles};

/// Workgroup size of the per-particle passes (`@workgroup_size(64)` in the shaders).
const WG: u32 = 64;
/// Elements per workgroup of the prefix sum (`scan_block.wgsl`).
const SCAN_BLOCK: u32 = 512;
/// Most steps recorded into one submission (the length of the step-size log).
const MAX_BATCH: u32 = 256;

/// One level of the multi-level prefix sum: its length and block-sum buffer.
#[derive(Debug)]
struct ScanLevel {
    len: u32,
    block: wgpu::BindGroup,
    add: wgpu::BindGroup,
}

/// Per-scene buffers and the bind groups that tie them to the shared pipelines.
#[derive(Debug)]
struct Buffers {
    params: wgpu::Buffer,
    control: wgpu::Buffer,
    dt_log: wgpu::Buffer,
    pos: wgpu::Buffer,
    vel: wgpu::Buffer,
    acc: wgpu::Buffer,
    h: wgpu::Buffer,
    vol: wgpu::Buffer,
    id: wgpu::Buffer,
    scratch: [wgpu::Buffer; 6],
    cell: wgpu::Buffer,
    counts: wgpu::Buffer,
    start: wgpu::Buffer,
    cursor: wgpu::Buffer,
    perm: wgpu::Buffer,
}

#[derive(Debug)]
struct BindGroups {
    time_step: wgpu::BindGroup,
    integrate: wgpu::BindGroup,
    kick: wgpu::BindGroup,
    grid_count: wgpu::BindGroup,
    scan: Vec<ScanLevel>,
    grid_scatter: wgpu::BindGroup,
    cell_order: wgpu::BindGroup,
    reorder_vec2: wgpu::BindGroup,
    reorder_scalar: wgpu::BindGroup,
    height: wgpu::BindGroup,
    wall_height: wgpu::BindGroup,
    pressure: wgpu::BindGroup,
    wall_pressure: wgpu::BindGroup,
    viscosity: wgpu::BindGroup,
    signal: wgpu::BindGroup,
}

/// Shallow Water Particles on a GPU.
#[derive(Debug)]
pub struct GpuSolver {
    ctx: Arc<GpuContext>,
    params: Params,
    gpu_params: GpuParams,
    effects: Effects,
    plan: Vec<Pass>,
    capacity: u32,
    n_cells: u32,
    buf: Buffers,
    bind: BindGroups,
    stats: StepStats,
    time: f64,
    initial_volume: f64,
    last_dt: f64,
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

/// One labelled compute pass of one dispatch.
fn dispatch(
    enc: &mut wgpu::CommandEncoder,
    label: &str,
    pipeline: &wgpu::ComputePipeline,
    group: &wgpu::BindGroup,
    x: u32,
) {
    let mut cp = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some(label), timestamp_writes: None });
    cp.set_pipeline(pipeline);
    cp.set_bind_group(0, group, &[]);
    cp.dispatch_workgroups(x, 1, 1);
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

/// Pads an array so no binding is empty (wgpu refuses zero-sized bindings).
fn at_least_one<T: Pod + Default>(v: &[T]) -> Vec<T> {
    if v.is_empty() {
        vec![T::default()]
    } else {
        v.to_vec()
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
        if !seeding.objects.is_empty() {
            return Err(GpuError::Unsupported("objects (virtual particles)".into()));
        }
        let params = Params::of(scene);
        let effects = Effects::of(scene);
        let h = params.kernels.h;
        for (axis, b) in params.boundary.iter().enumerate() {
            if *b == Boundary::Wall && params.size[axis] < 2.0 * h {
                return Err(GpuError::Unsupported(format!(
                    "a walled axis shorter than two smoothing lengths (axis {axis})"
                )));
            }
        }
        let geo = GridGeometry::new(params.size, h, params.wrap());
        let n_cells = geo.cell_count() as u32;
        let p = &seeding.particles;
        let capacity = p.len() as u32;
        let groups = |n: u32| n.div_ceil(WG);
        if groups(capacity.max(n_cells + 1)) > 65_535 {
            return Err(GpuError::Unsupported("more than 4,194,240 particles or grid cells in one dispatch".into()));
        }
        let gpu_params = GpuParams::new(&params, &geo, capacity);
        let d = &ctx.device;
        let buf = Self::buffers(d, &gpu_params, p, n_cells);
        let bind = Self::bind_groups(&ctx, &buf, n_cells);
        let s = GpuSolver {
            plan: effects.plan(params.integrator),
            initial_volume: p.vol.iter().map(|&v| v as f64).sum(),
            last_dt: params.max_dt,
            ctx,
            params,
            gpu_params,
            effects,
            capacity,
            n_cells,
            buf,
            bind,
            stats: StepStats::default(),
            time: 0.0,
        };
        // Heights, forces and the signal of the initial state, as the CPU backend primes.
        let mut enc = s.ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("prime") });
        for pass in s.plan.clone() {
            if !matches!(pass, Pass::Integrate | Pass::Kick) {
                s.record(&mut enc, pass);
            }
        }
        s.ctx.queue.submit([enc.finish()]);
        Ok(s)
    }

    fn buffers(d: &wgpu::Device, gp: &GpuParams, p: &Particles, n_cells: u32) -> Buffers {
        let cap = p.len().max(1) as u64;
        let cells = n_cells as u64;
        let mut start = vec![0u32; n_cells as usize + 2];
        start[n_cells as usize] = p.len() as u32;
        start[n_cells as usize + 1] = p.len() as u32;
        let scratch = |label: &str, bytes: u64| zeroed(d, label, cap * bytes);
        Buffers {
            params: d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("params"),
                contents: bytemuck::bytes_of(gp),
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            }),
            control: storage(d, "control", bytemuck::bytes_of(&Control::default())),
            dt_log: zeroed(d, "dt-log", MAX_BATCH as u64 * 4),
            pos: storage(d, "pos", bytemuck::cast_slice(&at_least_one(&p.pos))),
            vel: storage(d, "vel", bytemuck::cast_slice(&at_least_one(&p.vel))),
            acc: storage(d, "acc", bytemuck::cast_slice(&at_least_one(&p.acc))),
            h: storage(d, "h", bytemuck::cast_slice(&at_least_one(&p.h))),
            vol: storage(d, "vol", bytemuck::cast_slice(&at_least_one(&p.vol))),
            id: storage(d, "id", bytemuck::cast_slice(&at_least_one(&p.id))),
            scratch: [
                scratch("pos-scratch", 8),
                scratch("vel-scratch", 8),
                scratch("acc-scratch", 8),
                scratch("h-scratch", 4),
                scratch("vol-scratch", 4),
                scratch("id-scratch", 4),
            ],
            cell: zeroed(d, "cell", cap * 4),
            counts: zeroed(d, "counts", (cells + 2) * 4),
            start: storage(d, "start", bytemuck::cast_slice(&start)),
            cursor: zeroed(d, "cursor", (cells + 1) * 4),
            perm: zeroed(d, "perm", cap * 4),
        }
    }

    fn bind_groups(ctx: &GpuContext, b: &Buffers, n_cells: u32) -> BindGroups {
        let d = &ctx.device;
        let pl = &ctx.pipelines;
        let forces = |p: &wgpu::ComputePipeline, label: &str| {
            bind(d, p, label, &[&b.params, &b.pos, &b.vel, &b.h, &b.vol, &b.start, &b.acc])
        };
        let heights =
            |p: &wgpu::ComputePipeline, label: &str| bind(d, p, label, &[&b.params, &b.pos, &b.vol, &b.start, &b.h]);
        // Multi-level scan: level 0 scans `start` in place, level k+1 scans level k's block sums.
        let mut scan = Vec::new();
        let mut data = b.start.clone();
        let mut len = n_cells + 2;
        loop {
            let blocks = len.div_ceil(SCAN_BLOCK);
            let sums = zeroed(d, "scan-sums", blocks as u64 * 4);
            let len_buf = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("scan-len"),
                contents: bytemuck::cast_slice(&[len, 0, 0, 0]),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            scan.push(ScanLevel {
                len,
                block: bind(d, &pl.scan_block, "scan-block", &[&len_buf, &data, &sums]),
                add: bind(d, &pl.scan_add, "scan-add", &[&len_buf, &data, &sums]),
            });
            if blocks == 1 {
                break;
            }
            data = sums;
            len = blocks;
        }
        let [ps, vs, as_, hs, ms, is] = &b.scratch;
        BindGroups {
            time_step: bind(d, &pl.time_step, "time-step", &[&b.params, &b.control, &b.dt_log]),
            integrate: bind(d, &pl.integrate, "integrate", &[&b.params, &b.pos, &b.vel, &b.acc, &b.start, &b.control]),
            kick: bind(d, &pl.kick, "kick", &[&b.params, &b.vel, &b.acc, &b.start, &b.control]),
            grid_count: bind(d, &pl.grid_count, "grid-count", &[&b.params, &b.pos, &b.start, &b.cell, &b.counts]),
            scan,
            grid_scatter: bind(
                d,
                &pl.grid_scatter,
                "grid-scatter",
                &[&b.params, &b.cell, &b.start, &b.cursor, &b.perm],
            ),
            cell_order: bind(d, &pl.cell_order, "cell-order", &[&b.params, &b.start, &b.perm]),
            reorder_vec2: bind(
                d,
                &pl.reorder_vec2,
                "reorder-vec2",
                &[&b.params, &b.perm, &b.pos, &b.vel, &b.acc, ps, vs, as_],
            ),
            reorder_scalar: bind(
                d,
                &pl.reorder_scalar,
                "reorder-scalar",
                &[&b.params, &b.perm, &b.h, &b.vol, &b.id, hs, ms, is],
            ),
            height: heights(&pl.height, "height"),
            wall_height: heights(&pl.wall_height, "wall-height"),
            pressure: forces(&pl.pressure, "pressure"),
            wall_pressure: forces(&pl.wall_pressure, "wall-pressure"),
            viscosity: forces(&pl.viscosity, "viscosity"),
            signal: bind(d, &pl.signal, "signal", &[&b.params, &b.vel, &b.acc, &b.h, &b.start, &b.control]),
        }
    }
}

impl GpuSolver {
    /// Records one pass of the plan (and its part of the step) into `enc`.
    fn record(&self, enc: &mut wgpu::CommandEncoder, pass: Pass) {
        let pl = &self.ctx.pipelines;
        let b = &self.bind;
        let per_particle = self.capacity.max(1).div_ceil(WG);
        match pass {
            Pass::Integrate => {
                // The step size is chosen first, on the GPU, from the last step's signal.
                dispatch(enc, "time-step", &pl.time_step, &b.time_step, 1);
                dispatch(enc, "integrate", &pl.integrate, &b.integrate, per_particle);
            }
            Pass::GridCount => {
                enc.clear_buffer(&self.buf.counts, 0, None);
                dispatch(enc, "grid-count", &pl.grid_count, &b.grid_count, per_particle);
            }
            Pass::GridScan => {
                enc.copy_buffer_to_buffer(&self.buf.counts, 0, &self.buf.start, 0, None);
                for level in &b.scan {
                    dispatch(enc, "scan-block", &pl.scan_block, &level.block, level.len.div_ceil(SCAN_BLOCK));
                }
                for level in b.scan.iter().rev().skip(1) {
                    dispatch(enc, "scan-add", &pl.scan_add, &level.add, level.len.div_ceil(256));
                }
            }
            Pass::GridScatter => {
                enc.clear_buffer(&self.buf.cursor, 0, None);
                dispatch(enc, "grid-scatter", &pl.grid_scatter, &b.grid_scatter, per_particle);
                dispatch(enc, "cell-order", &pl.cell_order, &b.cell_order, (self.n_cells + 1).div_ceil(WG));
                dispatch(enc, "reorder-vec2", &pl.reorder_vec2, &b.reorder_vec2, per_particle);
                dispatch(enc, "reorder-scalar", &pl.reorder_scalar, &b.reorder_scalar, per_particle);
                let targets = [&self.buf.pos, &self.buf.vel, &self.buf.acc, &self.buf.h, &self.buf.vol, &self.buf.id];
                for (from, to) in self.buf.scratch.iter().zip(targets) {
                    enc.copy_buffer_to_buffer(from, 0, to, 0, None);
                }
            }
            Pass::Height => dispatch(enc, "height", &pl.height, &b.height, per_particle),
            Pass::WallHeight => dispatch(enc, "wall-height", &pl.wall_height, &b.wall_height, per_particle),
            Pass::Pressure => dispatch(enc, "pressure", &pl.pressure, &b.pressure, per_particle),
            Pass::WallPressure => dispatch(enc, "wall-pressure", &pl.wall_pressure, &b.wall_pressure, per_particle),
            Pass::Viscosity => dispatch(enc, "viscosity", &pl.viscosity, &b.viscosity, per_particle),
            Pass::Kick => dispatch(enc, "kick", &pl.kick, &b.kick, per_particle),
            Pass::TimeStep => dispatch(enc, "signal", &pl.signal, &b.signal, per_particle),
            Pass::ObjectMove | Pass::ObjectGrid | Pass::ObjectForce | Pass::Raster => {
                unreachable!("{} is not recorded by the GPU step", pass.name())
            }
        }
    }

    /// Copies `count` elements of `buffer` back to the host and waits for them.
    fn read<T: Pod>(&self, buffer: &wgpu::Buffer, count: usize) -> Result<Vec<T>, GpuError> {
        let bytes = (count * std::mem::size_of::<T>()) as u64;
        if bytes == 0 {
            return Ok(Vec::new());
        }
        let d = &self.ctx.device;
        let staging = d.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: bytes.next_multiple_of(4),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut enc = d.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("readback") });
        enc.copy_buffer_to_buffer(buffer, 0, &staging, 0, Some(bytes.next_multiple_of(4)));
        self.ctx.queue.submit([enc.finish()]);
        let (tx, rx) = std::sync::mpsc::channel();
        staging.slice(..).map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        d.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| GpuError::Readback(e.to_string()))?;
        rx.recv().map_err(|e| GpuError::Readback(e.to_string()))?.map_err(|e| GpuError::Readback(e.to_string()))?;
        let data = {
            let view = staging.slice(..).get_mapped_range().map_err(|e| GpuError::Readback(e.to_string()))?;
            bytemuck::cast_slice::<u8, T>(&view[..bytes as usize]).to_vec()
        };
        staging.unmap();
        Ok(data)
    }

    /// Live particles (the scan's total).
    fn live(&self) -> Result<usize, GpuError> {
        let start: Vec<u32> = self.read(&self.buf.start, self.n_cells as usize + 1)?;
        Ok(start[self.n_cells as usize] as usize)
    }

    /// Runs up to `steps` steps that together advance at most `remaining` seconds, in one
    /// submission, and returns the steps taken.
    fn batch(&mut self, remaining: f64, steps: u32) -> Result<Vec<f64>, StepError> {
        let steps = steps.clamp(1, MAX_BATCH);
        // Rounded down so the GPU never overshoots the host's target time.
        let left = super::round_down_f32(remaining.max(0.0));
        let q = &self.ctx.queue;
        q.write_buffer(&self.buf.control, 0, bytemuck::cast_slice(&[0.0f32, 0.0, left]));
        q.write_buffer(&self.buf.control, 12, bytemuck::cast_slice(&[0u32]));
        q.write_buffer(&self.buf.control, 24, bytemuck::cast_slice(&[0u32, 0]));
        let mut enc = self.ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("steps") });
        let started = Instant::now();
        for _ in 0..steps {
            for &pass in &self.plan {
                self.record(&mut enc, pass);
            }
        }
        self.ctx.queue.submit([enc.finish()]);
        let control: Vec<Control> = self
            .read(&self.buf.control, 1)
            .map_err(|_| StepError::NonFinite { quantity: "GPU read-back", step: self.stats.steps })?;
        let log: Vec<f32> = self
            .read(&self.buf.dt_log, steps as usize)
            .map_err(|_| StepError::NonFinite { quantity: "GPU read-back", step: self.stats.steps })?;
        let c = control[0];
        // Runs are counted per pass; their GPU time would need timestamp queries, so the
        // batch's wall time is booked to the whole step (`StepStats::batch_seconds`).
        for &pass in &self.plan {
            for _ in 0..steps {
                self.stats.record(pass, std::time::Duration::ZERO);
            }
        }
        self.stats.batch_seconds += started.elapsed().as_secs_f64();
        let taken: Vec<f64> = log.iter().map(|&dt| dt as f64).filter(|&dt| dt > 0.0).collect();
        for &dt in &taken {
            self.time += dt;
            self.stats.record_step(dt);
        }
        if let Some(&dt) = taken.last() {
            self.last_dt = dt;
        }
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
        Ok(taken)
    }

    /// Raw particle state in cell order, as [`super::CpuSolver::state`] gives it: what the
    /// agreement tests compare. Accelerations only when `with_acc` (outputs do not need them).
    fn read_state(&self, with_acc: bool) -> Result<Particles, GpuError> {
        let n = self.live()?;
        Ok(Particles {
            pos: self.read(&self.buf.pos, n)?,
            vel: self.read(&self.buf.vel, n)?,
            acc: if with_acc { self.read(&self.buf.acc, n)? } else { Vec::new() },
            h: self.read(&self.buf.h, n)?,
            vol: self.read(&self.buf.vol, n)?,
            id: self.read(&self.buf.id, n)?,
        })
    }

    /// The whole particle state, read back from the GPU.
    pub fn state(&self) -> Result<Particles, GpuError> {
        self.read_state(true)
    }
}

impl Solver for GpuSolver {
    fn backend(&self) -> BackendInfo {
        BackendInfo {
            backend: "gpu",
            adapter: format!("{} ({:?}, {:?})", self.ctx.info.name, self.ctx.info.device_type, self.ctx.info.backend),
        }
    }

    fn time(&self) -> f64 {
        self.time
    }

    fn step(&mut self, max_dt: f64) -> Result<f64, StepError> {
        Ok(self.batch(max_dt, 1)?.first().copied().unwrap_or(0.0))
    }

    /// Records up to 256 steps per submission and reads back only their sizes.
    fn run_steps(&mut self, n: u64) -> Result<(), StepError> {
        let mut left = n;
        while left > 0 {
            let k = left.min(MAX_BATCH as u64) as u32;
            self.batch(f64::INFINITY, k)?;
            left -= k as u64;
        }
        Ok(())
    }

    /// Records many steps per submission and reads back only their sizes.
    fn advance_to(&mut self, until: f64, progress: &mut dyn FnMut(f64)) -> Result<(), StepError> {
        while self.time < until - 5e-10 {
            let remaining = until - self.time;
            let estimate = (remaining / self.last_dt.max(1e-9)).ceil().min(MAX_BATCH as f64) as u32;
            let taken = self.batch(remaining, estimate.max(1))?;
            progress(self.time);
            if taken.is_empty() && self.time < until - 5e-10 {
                // Nothing advanced although time is left: the remaining budget rounds to zero.
                break;
            }
        }
        Ok(())
    }

    fn particles(&self) -> Vec<ParticleRecord> {
        let Ok(p) = self.read_state(false) else {
            tracing::error!("reading particles back from the GPU failed");
            return Vec::new();
        };
        let o = self.params.origin;
        let mut out: Vec<(u32, ParticleRecord)> = (0..p.len())
            .map(|i| {
                let w = o + p.pos[i].as_dvec2();
                (p.id[i], [w.x as f32, w.y as f32, p.h[i], p.vel[i].x, p.vel[i].y])
            })
            .collect();
        out.sort_unstable_by_key(|r| r.0);
        out.into_iter().map(|r| r.1).collect()
    }

    fn raster(&mut self, spec: &RasterSpec) -> HeightField {
        let started = Instant::now();
        let d = &self.ctx.device;
        let cells = spec.nx * spec.ny;
        let field = zeroed(d, "height-field", cells as u64 * 4);
        let gp = self.gpu_params.with_raster(spec, self.params.origin);
        let params = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("raster-params"),
            contents: bytemuck::bytes_of(&gp),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let b = &self.buf;
        let group = bind(d, &self.ctx.pipelines.raster, "raster", &[&params, &b.pos, &b.vol, &b.start, &b.h, &field]);
        let mut enc = d.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("raster") });
        {
            let mut cp =
                enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("raster"), timestamp_writes: None });
            cp.set_pipeline(&self.ctx.pipelines.raster);
            cp.set_bind_group(0, &group, &[]);
            cp.dispatch_workgroups((spec.nx as u32).div_ceil(8), (spec.ny as u32).div_ceil(8), 1);
        }
        self.ctx.queue.submit([enc.finish()]);
        let data = self.read(&field, cells).unwrap_or_else(|e| {
            tracing::error!(%e, "reading the height field back failed");
            vec![0.0; cells]
        });
        self.stats.record(Pass::Raster, started.elapsed());
        HeightField { origin: spec.origin.to_array(), cell: spec.cell, nx: spec.nx, ny: spec.ny, data }
    }

    fn diagnostics(&self) -> Diagnostics {
        let Particles { vel, h, vol, .. } = self.read_state(false).unwrap_or_default();
        let g = self.params.gravity as f64;
        let (mut volume, mut momentum, mut kinetic, mut potential, mut max_speed) =
            (0.0, DVec2::ZERO, 0.0, 0.0, 0.0f64);
        for i in 0..vel.len() {
            let (v, u, hh) = (vol[i] as f64, vel[i].as_dvec2(), h[i] as f64);
            volume += v;
            momentum += v * u;
            kinetic += 0.5 * v * u.length_squared();
            potential += 0.5 * g * v * hh;
            max_speed = max_speed.max(u.length());
        }
        Diagnostics {
            particles: vel.len(),
            volume,
            outflow_volume: self.initial_volume - volume,
            momentum: momentum.to_array(),
            kinetic_energy: kinetic,
            potential_energy: potential,
            max_speed,
        }
    }

    fn stats(&self) -> &StepStats {
        &self.stats
    }

    fn effects(&self) -> Effects {
        self.effects
    }

    fn object_count(&self) -> usize {
        0
    }

    fn object_motion(&self, index: usize) -> Result<ObjectMotion, SolverError> {
        Err(SolverError::UnknownObject { index, count: 0 })
    }

    fn set_object_motion(&mut self, index: usize, _motion: ObjectMotion) -> Result<(), SolverError> {
        Err(SolverError::UnknownObject { index, count: 0 })
    }
}
