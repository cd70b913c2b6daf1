// Counting sort, phase 3b, one thread per cell (live and dead): the cell's range is its
// scanned start plus its block's offset (`scan_block.wgsl` scans blocks of 2,048 cells; the
// block offsets are the second level's scan, or 0 where one block covers every cell), written
// to `start` for every later pass. The cell's slots are then sorted by old particle index
// (insertion sort; a live cell holds a handful of particles, a dead cell at most DEAD_BLOCK), so
// the permutation equals the CPU's stable scatter exactly and the result never depends on
// atomic timing; and the cell's particles' positions and velocities are gathered from the moved
// state into their sorted slots (phase 4a; reorder_scalar.wgsl gathers the rest). Each thread
// last zeroes its cell's scatter cursor, so the next scatter starts from zero without a clear.
@group(0) @binding(1) var<storage, read> partial: array<u32>;
@group(0) @binding(2) var<storage, read> offsets: array<u32>;
@group(0) @binding(3) var<storage, read_write> start: array<u32>;
@group(0) @binding(4) var<storage, read_write> perm: array<u32>;
@group(0) @binding(5) var<storage, read_write> cursor: array<u32>;
@group(0) @binding(6) var<storage, read> pos: array<vec2<f32>>;
@group(0) @binding(7) var<storage, read> vel: array<vec2<f32>>;
@group(0) @binding(8) var<storage, read_write> pos_out: array<vec2<f32>>;
@group(0) @binding(9) var<storage, read_write> vel_out: array<vec2<f32>>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = gid.x;
    let cells = sort_cells();
    if (c >= cells) { return; }
    let first = partial[c] + offsets[c / SCAN_BLOCK];
    let last = partial[c + 1u] + offsets[(c + 1u) / SCAN_BLOCK];
    start[c] = first;
    if (c + 1u == cells) { start[cells] = last; }
    for (var k = first + 1u; k < last; k = k + 1u) {
        let v = perm[k];
        var j = k;
        while (j > first && perm[j - 1u] > v) {
            perm[j] = perm[j - 1u];
            j = j - 1u;
        }
        perm[j] = v;
    }
    for (var k = first; k < last; k = k + 1u) {
        let i = perm[k];
        pos_out[k] = pos[i];
        vel_out[k] = vel[i];
    }
    cursor[c] = 0u;
}
