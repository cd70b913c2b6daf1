// The variational pressure force of an adaptive smoothing length (CPU twin:
// adaptive::pressure): a_i = -(g/2) sum_j V_j [grad W(H_i)/Omega_i + grad W(H_j)/Omega_j],
// with the artificial viscosity along the same mean gradient, over the water and its wall
// images, each query within its cell's reach; overwrites acc.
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
    let me = side(lengths[i].w, lengths[i]);
    var a = vec2<f32>(0.0, 0.0);
    let im = images_of(p);
    for (var m = 0u; m < im.count; m = m + 1u) {
        let q = image_point(im, m);
        let flip = image_flip(im, m);
        let radius = reach[cell_of(q)];
        let r2max = radius * radius;
        let b = block_within(q, radius);
        for (var k = 0; k < b.count; k = k + 1) {
            let run = block_run(b, k);
            let qq = q + run.shift;
            for (var j = start[run.first]; j < start[run.last]; j = j + 1u) {
                let dm = qq - pos[j];
                let r2 = dot(dm, dm);
                if (r2 < r2max) {
                    let peer = side(lengths[j].w, lengths[j]);
                    a = a + adaptive_pair(me, peer, dm * flip, r2, u - vel[j] * flip, vol[j]);
                }
            }
        }
    }
    acc[i] = a;
}
