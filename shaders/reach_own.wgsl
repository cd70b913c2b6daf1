// Per grid cell, the largest H of the particles in it (CPU twin: the first step of
// adaptive::reach); reach_dilate.wgsl spreads it over the cells within the cap.
@group(0) @binding(1) var<storage, read> start: array<u32>;
@group(0) @binding(2) var<storage, read> smoothing: array<f32>;
@group(0) @binding(3) var<storage, read_write> reach: array<f32>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = gid.x;
    if (c >= params.n_cells) { return; }
    var most = 0.0;
    for (var j = start[c]; j < start[c + 1u]; j = j + 1u) {
        most = max(most, smoothing[j]);
    }
    reach[c] = most;
}
