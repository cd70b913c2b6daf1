// shaders/object_loads.wgsl with an adaptive smoothing length: the pairs of
// shaders/object_force_adaptive.wgsl (water with its own H, virtual particles keeping H0),
// gathered from the virtual side over every water particle within the largest H a particle
// may take (CPU twin: cpu::loads::force_and_loads's reactions).
@group(0) @binding(1) var<storage, read> pos: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read> vel: array<vec2<f32>>;
@group(0) @binding(3) var<storage, read> vol: array<f32>;
@group(0) @binding(4) var<storage, read> start: array<u32>;
@group(0) @binding(5) var<storage, read> lengths: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read> vstart: array<u32>;
@group(0) @binding(7) var<storage, read> vpos: array<vec2<f32>>;
@group(0) @binding(8) var<storage, read> vvel: array<vec2<f32>>;
@group(0) @binding(9) var<storage, read> vdepth: array<f32>;
@group(0) @binding(10) var<storage, read> vvol: array<f32>;
@group(0) @binding(11) var<storage, read_write> vload: array<vec4<f32>>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let j = gid.x;
    if (j >= arrayLength(&vload)) { return; }
    if (j >= vstart[params.n_cells]) {
        vload[j] = vec4<f32>(0.0, 0.0, 0.0, 0.0);
        return;
    }
    let v = vpos[j];
    let uv = vvel[j];
    let h0 = params.h0;
    let rest = vec4<f32>(h0, 1.0 / h0, grad_scale(h0), 0.0);
    let peer = side(vdepth[j], rest);
    // Water i reaches this particle within max(H_i, H0), and no H_i passes h_cap.
    let b = block_within(v, max(params.h_cap, h0));
    var f = vec2<f32>(0.0, 0.0);
    for (var m = 0; m < b.count; m = m + 1) {
        let run = block_run(b, m);
        let q = v + run.shift;
        for (var i = start[run.first]; i < start[run.last]; i = i + 1u) {
            let d = pos[i] - q;
            let r2 = dot(d, d);
            let me = side(lengths[i].w, lengths[i]);
            let radius = max(me.smoothing, h0);
            if (r2 < radius * radius) {
                f = f - (WATER_DENSITY * vol[i]) * adaptive_pair(me, peer, d, r2, vel[i] - uv, vvol[j]);
            }
        }
    }
    vload[j] = vec4<f32>(f, v);
}
