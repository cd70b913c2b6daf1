// Adds the pressure (and artificial viscosity) of the walls' mirror images: image velocity and
// displacement are the source's flipped on each mirrored axis (CPU twin: wall_pressure).
@group(0) @binding(1) var<storage, read> pos: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read> vel: array<vec2<f32>>;
@group(0) @binding(3) var<storage, read> h: array<f32>;
@group(0) @binding(4) var<storage, read> vol: array<f32>;
@group(0) @binding(5) var<storage, read> start: array<u32>;
@group(0) @binding(6) var<storage, read_write> acc: array<vec2<f32>>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= start[params.n_cells]) { return; }
    let p = pos[i];
    let u = vel[i];
    let hi = h[i];
    var a = vec2<f32>(0.0, 0.0);
    var any = false;
    for (var m = 1u; m <= 3u; m = m + 1u) {
        let img = wall_image(p, m);
        if (img.flip.x == 0.0) { continue; }
        any = true;
        let c = cell_coords(img.point);
        for (var k = 0; k < 9; k = k + 1) {
            let run = neighbour_run(c, k);
            let q = img.point + run.shift;
            for (var j = start[run.first]; j < start[run.last]; j = j + 1u) {
                let dm = q - pos[j];
                let r2 = dot(dm, dm);
                if (r2 < params.support2) {
                    let d = dm * img.flip;
                    a = a + d * pair_weight(d, r2, vol[j], u - vel[j] * img.flip, hi, h[j]);
                }
            }
        }
    }
    if (any) { acc[i] = acc[i] + a; }
}
