// Counting sort, phase 3a: each particle takes a slot in its cell with an atomic cursor, at
// the cell's scanned start plus its block's offset (see cell_order.wgsl). The order within a
// cell is then arbitrary; cell_order.wgsl restores the CPU's stable order. The dead tail (TAIL,
// see grid_count.wgsl) keeps its slots: the scan ends this step's last dead cell where the tail
// begins, and the stable order puts the tail, in index order, last.
@group(0) @binding(1) var<storage, read> cell: array<u32>;
@group(0) @binding(2) var<storage, read> partial: array<u32>;
@group(0) @binding(3) var<storage, read> offsets: array<u32>;
@group(0) @binding(4) var<storage, read_write> cursor: array<atomic<u32>>;
@group(0) @binding(5) var<storage, read_write> perm: array<u32>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= params.capacity) { return; }
    let c = cell[i];
    if (c == TAIL) {
        perm[i] = i;
        return;
    }
    perm[partial[c] + offsets[c / SCAN_BLOCK] + atomicAdd(&cursor[c], 1u)] = i;
}
