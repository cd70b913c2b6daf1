// Height-field raster with each particle's own smoothing length (CPU twin: field/raster.rs
// with Support::PerParticle): each cell centre gathers V_j W(r, H_j) within its cell's reach,
// wall images included; periodic axes wrap.
@group(0) @binding(1) var<storage, read> pos: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read> vol: array<f32>;
@group(0) @binding(3) var<storage, read> start: array<u32>;
@group(0) @binding(4) var<storage, read> h: array<f32>;
@group(0) @binding(5) var<storage, read> smoothing: array<f32>;
@group(0) @binding(6) var<storage, read> reach: array<f32>;
@group(0) @binding(7) var<storage, read_write> field: array<f32>;

@compute @workgroup_size(8, 8)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (gid.x >= params.raster_nx || gid.y >= params.raster_ny) { return; }
    let p = raster_cell_centre(gid.xy);
    // x: sum of V_j W, y: Shepard weight sum of V_j W / h_j.
    var sum = vec2<f32>(0.0, 0.0);
    let im = images_of(p);
    for (var m = 0u; m < im.count; m = m + 1u) {
        let q = image_point(im, m);
        let radius = reach[cell_of(q)];
        let r2max = radius * radius;
        let b = block_within(q, radius);
        for (var k = 0; k < b.count; k = k + 1) {
            let run = block_run(b, k);
            let qq = q + run.shift;
            for (var j = start[run.first]; j < start[run.last]; j = j + 1u) {
                let d = qq - pos[j];
                let r2 = dot(d, d);
                if (r2 < r2max) {
                    let w = vol[j] * kernel_w_at(r2, smoothing[j]);
                    sum = sum + vec2<f32>(w, w / h[j]);
                }
            }
        }
    }
    field[gid.y * params.raster_nx + gid.x] = raster_value(sum);
}
