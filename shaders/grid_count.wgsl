// Counting sort, phase 1 (CPU twin: CellSort::assign + count): the cell of every particle and
// a histogram by atomics. Particles that die now (past an open boundary, and for virtual
// particles every point outside the domain) go to a dead cell after the n_cells live ones: one
// dead cell per block of DEAD_BLOCK consecutive indices (dead_cell), so the dead cells in order
// hold this step's deaths in index order up to a block, the insertion sort of cell_order.wgsl
// sorts at most DEAD_BLOCK of them per thread, and no one counter takes every death. Particles
// already dead (slot >= the live count of the last sort) are the sorted tail and stay where they
// are: they are marked TAIL and counted nowhere, so a scene that has lost many particles pays
// nothing for them.
//
// The water's integrate pass writes the moved state's position and velocity only; its volume,
// id and smoothing length are copied here from the sorted state (COPY_UNMOVED), in the same
// pass, so the sort gathers every carried array from one place.
@group(0) @binding(1) var<storage, read> pos: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read> start: array<u32>;
@group(0) @binding(3) var<storage, read_write> cell: array<u32>;
@group(0) @binding(4) var<storage, read_write> counts: array<atomic<u32>>;
@group(0) @binding(5) var<storage, read> sorted_vol: array<f32>;
@group(0) @binding(6) var<storage, read> sorted_id: array<u32>;
@group(0) @binding(7) var<storage, read> sorted_smoothing: array<f32>;
@group(0) @binding(8) var<storage, read_write> vol: array<f32>;
@group(0) @binding(9) var<storage, read_write> id: array<u32>;
@group(0) @binding(10) var<storage, read_write> smoothing: array<f32>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= params.capacity) { return; }
    let live = start[params.n_cells];
    if (i >= live) {
        cell[i] = TAIL;
        return;
    }
    if ((params.sort_carry & COPY_UNMOVED) != 0u) {
        vol[i] = sorted_vol[i];
        id[i] = sorted_id[i];
        if ((params.sort_carry & CARRY_SMOOTHING) != 0u) { smoothing[i] = sorted_smoothing[i]; }
    }
    let p = pos[i];
    let out_x = params.boundary_x == OPEN && !(p.x >= 0.0 && p.x < params.size_x);
    let out_y = params.boundary_y == OPEN && !(p.y >= 0.0 && p.y < params.size_y);
    let out = params.drop_outside == 1u && !(p.x >= 0.0 && p.x <= params.size_x && p.y >= 0.0 && p.y <= params.size_y);
    var c = dead_cell(i);
    if (!(out_x || out_y || out)) { c = cell_of(p); }
    cell[i] = c;
    atomicAdd(&counts[c], 1u);
}
