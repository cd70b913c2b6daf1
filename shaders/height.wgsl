// Height, eq. (13): h_i = sum_j V_j W(x_i - x_j), gathered over the 3x3 neighbour cells in
// the order the CPU sums (CPU twin: cpu/height.rs).
@group(0) @binding(1) var<storage, read> pos: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read> vol: array<f32>;
@group(0) @binding(3) var<storage, read> start: array<u32>;
@group(0) @binding(4) var<storage, read_write> h: array<f32>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= start[params.n_cells]) { return; }
    let p = pos[i];
    let c = cell_coords(p);
    var sum = 0.0;
    for (var k = 0; k < 9; k = k + 1) {
        let run = neighbour_run(c, k);
        let q = p + run.shift;
        for (var j = start[run.first]; j < start[run.last]; j = j + 1u) {
            let d = q - pos[j];
            sum = sum + vol[j] * kernel_w(dot(d, d));
        }
    }
    h[i] = sum;
}
