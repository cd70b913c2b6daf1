// Height-field raster by gather (CPU twin: field/raster.rs), plain or normalised: each cell centre
// sums V_j W over the neighbour grid, wall images included; periodic axes wrap.
@group(0) @binding(1) var<storage, read> pos: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read> vol: array<f32>;
@group(0) @binding(3) var<storage, read> start: array<u32>;
@group(0) @binding(4) var<storage, read> h: array<f32>;
@group(0) @binding(5) var<storage, read_write> field: array<f32>;

// x: sum of V_j W, y: Shepard weight sum of V_j W / h_j.
fn gather(p: vec2<f32>) -> vec2<f32> {
    let c = cell_coords(p);
    var sum = vec2<f32>(0.0, 0.0);
    for (var k = 0; k < 9; k = k + 1) {
        let run = neighbour_run(c, k);
        let q = p + run.shift;
        for (var j = start[run.first]; j < start[run.last]; j = j + 1u) {
            let d = q - pos[j];
            let w = vol[j] * kernel_w(dot(d, d));
            sum = sum + vec2<f32>(w, w / h[j]);
        }
    }
    return sum;
}

@compute @workgroup_size(8, 8)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (gid.x >= params.raster_nx || gid.y >= params.raster_ny) { return; }
    let p = raster_cell_centre(gid.xy);
    var sum = gather(p);
    for (var m = 1u; m <= 3u; m = m + 1u) {
        let img = wall_image(p, m);
        if (img.flip.x != 0.0) { sum = sum + gather(img.point); }
    }
    field[gid.y * params.raster_nx + gid.x] = raster_value(sum);
}
