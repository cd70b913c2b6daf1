// Height, eq. (13): h_i = sum_j V_j W(x_i - x_j), gathered over the 3x3 neighbour cells in
// the order the CPU sums (CPU twin: cpu/height.rs); where the scene has walls, then the share
// of their mirror images, gathered around the mirror image of the receiving particle (CPU twin:
// wall_height). One dispatch for the Height and WallHeight passes: the same sums, added in the
// same order, as the CPU's two passes. It also packs what the force dispatch reads of a
// neighbour, (u_j, V_j, h_j), into one vec4 per particle, which that dispatch loads once per
// pair within the support.
@group(0) @binding(1) var<storage, read> pos: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read> vol: array<f32>;
@group(0) @binding(3) var<storage, read> start: array<u32>;
@group(0) @binding(4) var<storage, read_write> h: array<f32>;
@group(0) @binding(5) var<storage, read_write> control: Control;
@group(0) @binding(6) var<storage, read> vel: array<vec2<f32>>;
@group(0) @binding(7) var<storage, read_write> pair_state: array<vec4<f32>>;

// `start_sum` + sum_j V_j W over the 3x3 cells around `point`, added term by term (so the walls'
// images, gathered one after another into one sum, add as the CPU's wall pass adds them).
fn gather_height(point: vec2<f32>, start_sum: f32) -> f32 {
    let c = cell_coords(point);
    var sum = start_sum;
    for (var k = 0; k < 9; k = k + 1) {
        let run = neighbour_run(c, k);
        let q = point + run.shift;
        for (var j = start[run.first]; j < start[run.last]; j = j + 1u) {
            let d = q - pos[j];
            sum = sum + vol[j] * kernel_w(dot(d, d));
        }
    }
    return sum;
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i == 0u) { close_step(); }
    if (i >= start[params.n_cells]) { return; }
    let p = pos[i];
    var hi = gather_height(p, 0.0);
    if ((params.effects & EFFECT_WALLS) != 0u) {
        var sum = 0.0;
        var any = false;
        for (var m = 1u; m <= 3u; m = m + 1u) {
            let img = wall_image(p, m);
            if (img.flip.x == 0.0) { continue; }
            any = true;
            sum = gather_height(img.point, sum);
        }
        if (any) { hi = hi + sum; }
    }
    h[i] = hi;
    pair_state[i] = vec4<f32>(vel[i], vol[i], hi);
}
