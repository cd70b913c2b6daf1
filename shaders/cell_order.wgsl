// Counting sort, phase 3b: sorts each cell's slots by old particle index (insertion sort; a
// live cell holds a handful of particles, a dead cell at most DEAD_BLOCK), so the permutation
// equals the CPU's stable scatter exactly and the result never depends on atomic timing.
@group(0) @binding(1) var<storage, read> start: array<u32>;
@group(0) @binding(2) var<storage, read_write> perm: array<u32>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = gid.x;
    if (c >= sort_cells()) { return; }
    let first = start[c];
    let last = start[c + 1u];
    for (var k = first + 1u; k < last; k = k + 1u) {
        let v = perm[k];
        var j = k;
        while (j > first && perm[j - 1u] > v) {
            perm[j] = perm[j - 1u];
            j = j - 1u;
        }
        perm[j] = v;
    }
}
