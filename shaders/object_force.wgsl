// Adds the pressure (and artificial viscosity) of the objects' virtual particles on water, the
// same pair force as between water particles, sect. 4.5 (CPU twin: forces::object_force).
@group(0) @binding(1) var<storage, read> pos: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read> vel: array<vec2<f32>>;
@group(0) @binding(3) var<storage, read> h: array<f32>;
@group(0) @binding(4) var<storage, read> start: array<u32>;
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
    let hi = h[i];
    let c = cell_coords(p);
    var a = vec2<f32>(0.0, 0.0);
    for (var k = 0; k < 9; k = k + 1) {
        let run = neighbour_run(c, k);
        let q = p + run.shift;
        for (var j = vstart[run.first]; j < vstart[run.last]; j = j + 1u) {
            let d = q - vpos[j];
            let r2 = dot(d, d);
            if (r2 < params.support2) {
                a = a + d * pair_weight(d, r2, vvol[j], u - vvel[j], hi, vdepth[j]);
            }
        }
    }
    acc[i] = acc[i] + a;
}
