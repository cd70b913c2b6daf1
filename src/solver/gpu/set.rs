//! A particle set on the GPU sorted by cell: its state buffers and the counting sort that keeps
//! them in cell order. The water is one set; the objects' virtual particles are another, sorted
//! by the same pipelines with their own parameter block.

use wgpu::util::DeviceExt;

use super::context::GpuContext;
use super::params::GpuParams;
use super::{bind, storage, zeroed, Recorder, WG};
use crate::sph::Particles;

/// Elements per workgroup of the prefix sum (`scan_block.wgsl`).
const SCAN_BLOCK: u32 = 512;

/// Consecutive particle indices that share one dead cell (`DEAD_BLOCK` in `common.wgsl`). A
/// step's deaths are split over `ceil(capacity / DEAD_BLOCK)` dead cells in index order, so no
/// single counter takes them all and `cell_order.wgsl` insertion-sorts at most this many per
/// thread: linear in the deaths, where one dead cell would be quadratic (an object's virtual
/// points outside the domain die every step).
const DEAD_BLOCK: u32 = 64;

/// Cells the counting sort orders for `capacity` particles on `n_cells` live cells: the live
/// cells, then the dead ones (`sort_cells` in `common.wgsl`).
pub fn sort_cells(n_cells: u32, capacity: u32) -> u32 {
    n_cells + capacity.div_ceil(DEAD_BLOCK)
}

/// One level of the multi-level prefix sum.
#[derive(Debug)]
struct ScanLevel {
    len: u32,
    block: wgpu::BindGroup,
    add: wgpu::BindGroup,
}

/// State arrays (structure of arrays, cell order) and the counting sort's buffers.
#[derive(Debug)]
pub struct SortedSet {
    /// This set's parameter block (capacity and sort rules differ between sets).
    pub params: wgpu::Buffer,
    pub capacity: u32,
    /// Live and dead cells (`sort_cells`).
    sort_cells: u32,
    pub pos: wgpu::Buffer,
    pub vel: wgpu::Buffer,
    pub acc: wgpu::Buffer,
    pub h: wgpu::Buffer,
    pub vol: wgpu::Buffer,
    pub id: wgpu::Buffer,
    scratch: [wgpu::Buffer; 6],
    counts: wgpu::Buffer,
    /// Cell starts; `start[n_cells]` is the live count.
    pub start: wgpu::Buffer,
    cursor: wgpu::Buffer,
    scan: Vec<ScanLevel>,
    grid_count: wgpu::BindGroup,
    grid_scatter: wgpu::BindGroup,
    cell_order: wgpu::BindGroup,
    reorder_vec2: wgpu::BindGroup,
    reorder_scalar: wgpu::BindGroup,
    /// Each particle's smoothing length, where it is adaptive: state that the sort carries.
    pub smoothing: Option<Carried>,
}

/// One more f32 per particle that the sort reorders with the state, and its scratch.
#[derive(Debug)]
pub struct Carried {
    pub values: wgpu::Buffer,
    scratch: wgpu::Buffer,
    reorder: wgpu::BindGroup,
}

/// Pads an array so no binding is empty (wgpu refuses zero-sized bindings).
fn at_least_one<T: bytemuck::Pod + Default>(v: &[T]) -> Vec<T> {
    if v.is_empty() {
        vec![T::default()]
    } else {
        v.to_vec()
    }
}

impl SortedSet {
    /// A set holding `p` (all live), under the parameter block `gp`; with `smoothing`, it
    /// carries `p.smoothing` too (0, unknown, where that is shorter than the set).
    pub fn new(ctx: &GpuContext, label: &str, gp: &GpuParams, p: &Particles, smoothing: bool) -> SortedSet {
        let d = &ctx.device;
        let pl = &ctx.pipelines;
        let n_cells = gp.n_cells;
        let sort_cells = sort_cells(n_cells, gp.capacity);
        let cap = p.len().max(1) as u64;
        // Every particle live: the live cells start empty, every dead cell and the end at p.len().
        let mut start = vec![0u32; sort_cells as usize + 1];
        start[n_cells as usize..].fill(p.len() as u32);
        let name = |what: &str| format!("{label}-{what}");
        let params = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(&name("params")),
            contents: bytemuck::bytes_of(gp),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        });
        let pos = storage(d, &name("pos"), bytemuck::cast_slice(&at_least_one(&p.pos)));
        let vel = storage(d, &name("vel"), bytemuck::cast_slice(&at_least_one(&p.vel)));
        let acc = storage(d, &name("acc"), bytemuck::cast_slice(&at_least_one(&p.acc)));
        let h = storage(d, &name("h"), bytemuck::cast_slice(&at_least_one(&p.h)));
        let vol = storage(d, &name("vol"), bytemuck::cast_slice(&at_least_one(&p.vol)));
        let id = storage(d, &name("id"), bytemuck::cast_slice(&at_least_one(&p.id)));
        let scratch = [8, 8, 8, 4, 4, 4].map(|bytes| zeroed(d, &name("scratch"), cap * bytes));
        let cell = zeroed(d, &name("cell"), cap * 4);
        let counts = zeroed(d, &name("counts"), (sort_cells as u64 + 1) * 4);
        let start = storage(d, &name("start"), bytemuck::cast_slice(&start));
        let cursor = zeroed(d, &name("cursor"), sort_cells as u64 * 4);
        let perm = zeroed(d, &name("perm"), cap * 4);
        // Multi-level scan: level 0 scans `start` in place, level k+1 scans level k's block sums.
        let mut scan = Vec::new();
        let mut data = start.clone();
        let mut len = sort_cells + 1;
        loop {
            let blocks = len.div_ceil(SCAN_BLOCK);
            let sums = zeroed(d, &name("scan-sums"), blocks as u64 * 4);
            let len_buf = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(&name("scan-len")),
                contents: bytemuck::cast_slice(&[len, 0, 0, 0]),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            scan.push(ScanLevel {
                len,
                block: bind(d, &pl.scan_block, &name("scan-block"), &[&len_buf, &data, &sums]),
                add: bind(d, &pl.scan_add, &name("scan-add"), &[&len_buf, &data, &sums]),
            });
            if blocks == 1 {
                break;
            }
            data = sums;
            len = blocks;
        }
        let [ps, vs, as_, hs, ms, is] = &scratch;
        let smoothing = smoothing.then(|| {
            let mut lengths = p.smoothing.clone();
            lengths.resize(p.len(), 0.0);
            let values = storage(d, &name("smoothing"), bytemuck::cast_slice(&at_least_one(&lengths)));
            let scratch = zeroed(d, &name("smoothing-scratch"), cap * 4);
            let reorder = bind(d, &pl.reorder_f32, &name("reorder-smoothing"), &[&params, &perm, &values, &scratch]);
            Carried { values, scratch, reorder }
        });
        SortedSet {
            smoothing,
            grid_count: bind(d, &pl.grid_count, &name("grid-count"), &[&params, &pos, &start, &cell, &counts]),
            grid_scatter: bind(d, &pl.grid_scatter, &name("grid-scatter"), &[&params, &cell, &start, &cursor, &perm]),
            cell_order: bind(d, &pl.cell_order, &name("cell-order"), &[&params, &start, &perm]),
            reorder_vec2: bind(
                d,
                &pl.reorder_vec2,
                &name("reorder-vec2"),
                &[&params, &perm, &pos, &vel, &acc, ps, vs, as_],
            ),
            reorder_scalar: bind(
                d,
                &pl.reorder_scalar,
                &name("reorder-scalar"),
                &[&params, &perm, &h, &vol, &id, hs, ms, is],
            ),
            params,
            capacity: p.len() as u32,
            sort_cells,
            pos,
            vel,
            acc,
            h,
            vol,
            id,
            scratch,
            counts,
            start,
            cursor,
            scan,
        }
    }

    /// Workgroups of a per-particle pass over this set.
    pub fn groups(&self) -> u32 {
        self.capacity.max(1).div_ceil(WG)
    }

    /// Phase 1: the cell of every particle and a histogram by atomics.
    pub fn record_count(&self, ctx: &GpuContext, r: &mut Recorder) {
        r.clear(&self.counts);
        r.dispatch("grid-count", &ctx.pipelines.grid_count, &self.grid_count, self.groups());
    }

    /// Phase 2: exclusive prefix sum of the counts into `start`.
    pub fn record_scan(&self, ctx: &GpuContext, r: &mut Recorder) {
        let pl = &ctx.pipelines;
        r.copy(&self.counts, &self.start);
        for level in &self.scan {
            r.dispatch("scan-block", &pl.scan_block, &level.block, level.len.div_ceil(SCAN_BLOCK));
        }
        for level in self.scan.iter().rev().skip(1) {
            r.dispatch("scan-add", &pl.scan_add, &level.add, level.len.div_ceil(256));
        }
    }

    /// Phase 3: stable scatter into cell order, and every state array gathered through it.
    pub fn record_scatter(&self, ctx: &GpuContext, r: &mut Recorder) {
        let pl = &ctx.pipelines;
        r.clear(&self.cursor);
        r.dispatch("grid-scatter", &pl.grid_scatter, &self.grid_scatter, self.groups());
        r.dispatch("cell-order", &pl.cell_order, &self.cell_order, self.sort_cells.div_ceil(WG));
        r.dispatch("reorder-vec2", &pl.reorder_vec2, &self.reorder_vec2, self.groups());
        r.dispatch("reorder-scalar", &pl.reorder_scalar, &self.reorder_scalar, self.groups());
        let targets = [&self.pos, &self.vel, &self.acc, &self.h, &self.vol, &self.id];
        for (from, to) in self.scratch.iter().zip(targets) {
            r.copy(from, to);
        }
        if let Some(c) = &self.smoothing {
            r.dispatch("reorder-smoothing", &pl.reorder_f32, &c.reorder, self.groups());
            r.copy(&c.scratch, &c.values);
        }
    }
}
