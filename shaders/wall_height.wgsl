// Adds the share of the walls' mirror images to eq. (13) for particles within H of a wall,
// gathering around the mirror image of the receiving particle (CPU twin: wall_height).
@group(0) @binding(1) var<storage, read> pos: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read> vol: array<f32>;
@group(0) @binding(3) var<storage, read> start: array<u32>;
@group(0) @binding(4) var<storage, read_write> h: array<f32>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= start[params.n_cells]) { return; }
    let p = pos[i];
    var sum = 0.0;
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
                let d = q - pos[j];
                sum = sum + vol[j] * kernel_w(dot(d, d));
            }
        }
    }
    if (any) { h[i] = h[i] + sum; }
}
