// Viscous acceleration, eq. (24), at the pair's mean smoothing length (CPU twin:
// adaptive::viscosity): a_i += nu * sum_j V_j (u_j - u_i) 2/(h_i + h_j) L(r_ij, (H_i + H_j)/2).
@group(0) @binding(1) var<storage, read> pos: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read> vel: array<vec2<f32>>;
@group(0) @binding(3) var<storage, read> vol: array<f32>;
@group(0) @binding(4) var<storage, read> start: array<u32>;
@group(0) @binding(5) var<storage, read> lengths: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read> reach: array<f32>;
@group(0) @binding(7) var<storage, read_write> acc: array<vec2<f32>>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= start[params.n_cells]) { return; }
    let p = pos[i];
    let u = vel[i];
    let hi = lengths[i].w;
    let si = lengths[i].x;
    let radius = reach[cell_of(p)];
    let r2max = radius * radius;
    let b = block_within(p, radius);
    var a = vec2<f32>(0.0, 0.0);
    for (var k = 0; k < b.count; k = k + 1) {
        let run = block_run(b, k);
        let q = p + run.shift;
        for (var j = start[run.first]; j < start[run.last]; j = j + 1u) {
            let d = q - pos[j];
            let r2 = dot(d, d);
            if (r2 < r2max) {
                let lj = lengths[j];
                let l = viscosity_weight_at(r2, 0.5 * (si + lj.x));
                a = a + (vel[j] - u) * (2.0 * vol[j] / (hi + lj.w) * l);
            }
        }
    }
    acc[i] = acc[i] + params.viscosity * a;
}
