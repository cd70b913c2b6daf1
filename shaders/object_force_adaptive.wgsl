// Adds the pressure (and artificial viscosity) of the objects' virtual particles, which keep
// H0, on water with its own H (CPU twin: adaptive::object_force).
@group(0) @binding(1) var<storage, read> pos: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read> vel: array<vec2<f32>>;
@group(0) @binding(3) var<storage, read> start: array<u32>;
@group(0) @binding(4) var<storage, read> lengths: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read> vstart: array<u32>;
@group(0) @binding(6) var<storage, read> vpos: array<vec2<f32>>;
@group(0) @binding(7) var<storage, read> vvel: array<vec2<f32>>;
@group(0) @binding(8) var<storage, read> vdepth: array<f32>;
@group(0) @binding(9) var<storage, read> vvol: array<f32>;
@group(0) @binding(10) var<storage, read_write> acc: array<vec2<f32>>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= start[params.n_cells]) { return; }
    let p = pos[i];
    let u = vel[i];
    let me = side(lengths[i].w, lengths[i]);
    let h0 = params.h0;
    let rest = vec4<f32>(h0, 1.0 / h0, grad_scale(h0), 0.0);
    let radius = max(me.smoothing, h0);
    let r2max = radius * radius;
    let b = block_within(p, radius);
    var a = vec2<f32>(0.0, 0.0);
    for (var k = 0; k < b.count; k = k + 1) {
        let run = block_run(b, k);
        let q = p + run.shift;
        for (var j = vstart[run.first]; j < vstart[run.last]; j = j + 1u) {
            let d = q - vpos[j];
            let r2 = dot(d, d);
            if (r2 < r2max) {
                a = a + adaptive_pair(me, side(vdepth[j], rest), d, r2, u - vvel[j], vvol[j]);
            }
        }
    }
    acc[i] = acc[i] + a;
}
