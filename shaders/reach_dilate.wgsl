// The separable running maximum of adaptive::reach: each cell takes the largest value of the
// cells within reach_cells of it along one axis (wrapping on periodic axes), x then y, so that
// a gather from any point of a cell within its reach finds every pair either kernel reaches.
@group(0) @binding(1) var<storage, read> from_cells: array<f32>;
@group(0) @binding(2) var<storage, read_write> to_cells: array<f32>;

fn dilate(c: u32, k: i32, len: i32, periodic: bool, stride: i32) {
    let at = (i32(c) / stride) % len;
    var most = 0.0;
    for (var d = -k; d < k + 1; d = d + 1) {
        var q = at + d;
        if (periodic) { q = ((q % len) + len) % len; }
        if (q >= 0 && q < len) { most = max(most, from_cells[i32(c) + (q - at) * stride]); }
    }
    to_cells[c] = most;
}

@compute @workgroup_size(64)
fn dilate_x(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (gid.x >= params.n_cells) { return; }
    dilate(gid.x, i32(params.reach_cells_x), i32(params.dims_x), params.boundary_x == PERIODIC, 1);
}

@compute @workgroup_size(64)
fn dilate_y(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (gid.x >= params.n_cells) { return; }
    dilate(gid.x, i32(params.reach_cells_y), i32(params.dims_y), params.boundary_y == PERIODIC, i32(params.dims_x));
}
