//! A particle set on the GPU sorted by cell: its state buffers and the counting sort that keeps
//! them in cell order. The water is one set; the objects' virtual particles are another, sorted
//! by the same pipelines with their own parameter block.

use wgpu::util::DeviceExt;

use super::context::GpuContext;
use super::params::GpuParams;
use super::{bind, storage, zeroed, Recorder, WG};
use crate::sph::Particles;

/// Elements per workgroup of the prefix sum (`scan_block.wgsl`): 2,048, so that every sort
/// cell count a dispatch can cover (65,535 · 64) scans in two levels.
const SCAN_BLOCK: u32 = 2048;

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

/// `GpuParams::sort_carry` bits (`CARRY_*`, `COPY_UNMOVED` in `common.wgsl`).
const CARRY_HEIGHT: u32 = 1;
const CARRY_SMOOTHING: u32 = 2;
const COPY_UNMOVED: u32 = 4;

/// The water's `sort_carry`: the integrate pass moves position and velocity, so the count
/// pass copies volume, id (and an adaptive smoothing length, which the sort carries) into the
/// moved state; heights are recomputed after the sort, not carried.
pub fn water_carry(adaptive: bool) -> u32 {
    COPY_UNMOVED | if adaptive { CARRY_SMOOTHING } else { 0 }
}

/// The virtual set's `sort_carry`: the object-place pass writes its whole state, depths
/// (its heights) included, and the sort carries all of it.
pub const VIRTUAL_CARRY: u32 = CARRY_HEIGHT;

/// One level of the prefix sum: its length and its bind group.
#[derive(Debug)]
struct ScanLevel {
    len: u32,
    block: wgpu::BindGroup,
}

/// A set's state before the sort, in the last sort's order: what the integrate pass (the
/// water) or the object-place pass (the virtual set) writes and the sort gathers into cell
/// order. Two state buffers with fixed roles (moved, sorted), and no scratch to copy back:
/// every pass keeps one bind group, and a step moves each carried byte once.
#[derive(Debug)]
pub struct Moved {
    pub pos: wgpu::Buffer,
    pub vel: wgpu::Buffer,
    /// The virtual set's depths (4 bytes, unused, for the water).
    pub h: wgpu::Buffer,
    pub vol: wgpu::Buffer,
    pub id: wgpu::Buffer,
}

/// State arrays (structure of arrays, cell order) and the counting sort's buffers.
#[derive(Debug)]
pub struct SortedSet {
    /// This set's parameter block (capacity and sort rules differ between sets).
    pub params: wgpu::Buffer,
    pub capacity: u32,
    /// Live and dead cells (`sort_cells`).
    sort_cells: u32,
    /// The sorted state: what every pass after the sort reads and writes.
    pub pos: wgpu::Buffer,
    pub vel: wgpu::Buffer,
    pub acc: wgpu::Buffer,
    pub h: wgpu::Buffer,
    pub vol: wgpu::Buffer,
    pub id: wgpu::Buffer,
    /// The state before the sort.
    pub moved: Moved,
    /// Cell starts; `start[n_cells]` is the live count. (The counts and scatter cursors live in
    /// the bind groups that use them: the passes zero them behind themselves, so the host never
    /// touches them.)
    pub start: wgpu::Buffer,
    scan: Vec<ScanLevel>,
    grid_count: wgpu::BindGroup,
    grid_scatter: wgpu::BindGroup,
    cell_order: wgpu::BindGroup,
    reorder_scalar: wgpu::BindGroup,
    /// Each particle's smoothing length, where it is adaptive: state that the sort carries.
    pub smoothing: Option<Carried>,
}

/// One more f32 per particle that the sort carries with the state: sorted and moved.
#[derive(Debug)]
pub struct Carried {
    pub values: wgpu::Buffer,
    moved: wgpu::Buffer,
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
    /// A set holding `p` (all live), under the parameter block `gp`, carrying through the
    /// sort what `gp.sort_carry` says; an adaptive smoothing length (`CARRY_SMOOTHING`) starts
    /// at `p.smoothing` (0, unknown, where that is shorter than the set). Both the sorted and
    /// the moved state start as `p`: the first sort (the prime's) reads the moved one, and the
    /// count pass's copy reads the sorted one.
    pub fn new(ctx: &GpuContext, label: &str, gp: &GpuParams, p: &Particles) -> SortedSet {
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
        let both = |what: &str, bytes: &[u8]| (storage(d, &name(what), bytes), storage(d, &name(what), bytes));
        let (pos, moved_pos) = both("pos", bytemuck::cast_slice(&at_least_one(&p.pos)));
        let (vel, moved_vel) = both("vel", bytemuck::cast_slice(&at_least_one(&p.vel)));
        let (vol, moved_vol) = both("vol", bytemuck::cast_slice(&at_least_one(&p.vol)));
        let (id, moved_id) = both("id", bytemuck::cast_slice(&at_least_one(&p.id)));
        let acc = storage(d, &name("acc"), bytemuck::cast_slice(&at_least_one(&p.acc)));
        let h = storage(d, &name("h"), bytemuck::cast_slice(&at_least_one(&p.h)));
        let moved_h = match gp.sort_carry & CARRY_HEIGHT {
            0 => zeroed(d, &name("moved-h-unused"), 4),
            _ => storage(d, &name("moved-h"), bytemuck::cast_slice(&at_least_one(&p.h))),
        };
        let moved = Moved { pos: moved_pos, vel: moved_vel, h: moved_h, vol: moved_vol, id: moved_id };
        let cell = zeroed(d, &name("cell"), cap * 4);
        let counts = zeroed(d, &name("counts"), (sort_cells as u64 + 1) * 4);
        let start = storage(d, &name("start"), bytemuck::cast_slice(&start));
        let cursor = zeroed(d, &name("cursor"), sort_cells as u64 * 4);
        let perm = zeroed(d, &name("perm"), cap * 4);
        // The scan: level 0 scans the counts into each cell's start within its block of 2,048
        // (`partial`, zeroing the counts); where there are more blocks, level 1 scans their
        // totals in place into the blocks' offsets. One block needs no offsets: they stay 0.
        let len = sort_cells + 1;
        let blocks = len.div_ceil(SCAN_BLOCK);
        assert!(blocks <= SCAN_BLOCK, "{sort_cells} sort cells need a third scan level");
        let partial = zeroed(d, &name("scan-partial"), len as u64 * 4);
        let totals = zeroed(d, &name("scan-totals"), blocks as u64 * 4);
        let level = |len: u32, data: &wgpu::Buffer, sums: &wgpu::Buffer, counts: &wgpu::Buffer, first: bool| {
            let len_buf = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(&name("scan-len")),
                contents: bytemuck::cast_slice(&[len, first as u32, 0, 0]),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            ScanLevel { len, block: bind(d, &pl.scan_block, &name("scan-block"), &[&len_buf, data, sums, counts]) }
        };
        let mut scan = vec![level(len, &partial, &totals, &counts, true)];
        let offsets = match blocks {
            1 => zeroed(d, &name("scan-offsets"), 4),
            _ => {
                let (total, no_counts) = (zeroed(d, &name("scan-total"), 4), zeroed(d, &name("scan-no-counts"), 4));
                scan.push(level(blocks, &totals, &total, &no_counts, false));
                totals
            }
        };
        let smoothing = (gp.sort_carry & CARRY_SMOOTHING != 0).then(|| {
            let mut lengths = p.smoothing.clone();
            lengths.resize(p.len(), 0.0);
            let (values, moved) = both("smoothing", bytemuck::cast_slice(&at_least_one(&lengths)));
            Carried { values, moved }
        });
        // Sets without smoothing lengths bind these in their place (read and written ones
        // apart: one buffer may not be both in a dispatch).
        let (unused_in, unused_out) = (zeroed(d, &name("unused"), 4), zeroed(d, &name("unused"), 4));
        let (lengths, moved_lengths) = smoothing.as_ref().map_or((&unused_in, &unused_out), |c| (&c.values, &c.moved));
        SortedSet {
            grid_count: bind(
                d,
                &pl.grid_count,
                &name("grid-count"),
                &[
                    &params,
                    &moved.pos,
                    &start,
                    &cell,
                    &counts,
                    &vol,
                    &id,
                    lengths,
                    &moved.vol,
                    &moved.id,
                    moved_lengths,
                ],
            ),
            grid_scatter: bind(
                d,
                &pl.grid_scatter,
                &name("grid-scatter"),
                &[&params, &cell, &partial, &offsets, &cursor, &perm],
            ),
            cell_order: bind(
                d,
                &pl.cell_order,
                &name("cell-order"),
                &[&params, &partial, &offsets, &start, &perm, &cursor, &moved.pos, &moved.vel, &pos, &vel],
            ),
            reorder_scalar: bind(
                d,
                &pl.reorder_scalar,
                &name("reorder-scalar"),
                &[&params, &perm, &start, &moved.h, &moved.vol, &moved.id, moved_lengths, &h, &vol, &id, lengths],
            ),
            smoothing,
            params,
            capacity: p.len() as u32,
            sort_cells,
            pos,
            vel,
            acc,
            h,
            vol,
            id,
            moved,
            start,
            scan,
        }
    }

    /// Workgroups of a per-particle pass over this set.
    pub fn groups(&self) -> u32 {
        self.capacity.max(1).div_ceil(WG)
    }

    /// Phase 1: the cell of every particle and a histogram by atomics (into counts the last
    /// scan left zero).
    pub fn record_count(&self, ctx: &GpuContext, r: &mut Recorder) {
        r.dispatch("grid-count", &ctx.pipelines.grid_count, &self.grid_count, self.groups());
    }

    /// Phase 2: exclusive prefix sum of the counts, per block and (where there are several)
    /// of the blocks' totals: one or two dispatches.
    pub fn record_scan(&self, ctx: &GpuContext, r: &mut Recorder) {
        for level in &self.scan {
            r.dispatch("scan-block", &ctx.pipelines.scan_block, &level.block, level.len.div_ceil(SCAN_BLOCK));
        }
    }

    /// Phase 3: stable scatter into cell order, each cell's start and order (with position and
    /// velocity gathered through it), and the rest of the carried state gathered from the moved
    /// state into the sorted one.
    pub fn record_scatter(&self, ctx: &GpuContext, r: &mut Recorder) {
        let pl = &ctx.pipelines;
        r.dispatch("grid-scatter", &pl.grid_scatter, &self.grid_scatter, self.groups());
        r.dispatch("cell-order", &pl.cell_order, &self.cell_order, self.sort_cells.div_ceil(WG));
        r.dispatch("reorder-scalar", &pl.reorder_scalar, &self.reorder_scalar, self.groups());
    }
}
