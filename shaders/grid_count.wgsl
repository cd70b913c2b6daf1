// Counting sort, phase 1 (CPU twin: CellSort::assign + count): the cell of every particle and
// a histogram by atomics. Particles that die now (past an open boundary, and for virtual
// particles every point outside the domain) go to a dead cell after the n_cells live ones: one
// dead cell per block of DEAD_BLOCK consecutive indices (dead_cell), so the dead cells in order
// hold this step's deaths in index order up to a block, the insertion sort of cell_order.wgsl
// sorts at most DEAD_BLOCK of them per thread, and no one counter takes every death. Particles
// already dead (slot >= the live count of the last sort) are the sorted tail and stay where they
// are: they are marked TAIL and counted nowhere, so a scene that has lost many particles pays
// nothing for them.
@group(0) @binding(1) var<storage, read> pos: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read> start: array<u32>;
@group(0) @binding(3) var<storage, read_write> cell: array<u32>;
@group(0) @binding(4) var<storage, read_write> counts: array<atomic<u32>>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= params.capacity) { return; }
    let live = start[params.n_cells];
    if (i >= live) {
        cell[i] = TAIL;
        return;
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
