// The water's force on each virtual particle: the reactions -rho V_i a_ij of the pair terms
// the object-force pass gives the water (shaders/object_force.wgsl), gathered from the virtual
// particle's side over the same pairs (CPU twin: cpu::loads::force_and_loads's reactions).
// Writes (force, position) per sorted virtual particle; the host sums each object's force and
// its torque about the centroid in f64. Slots past the live count write zero.
@group(0) @binding(1) var<storage, read> pos: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read> vel: array<vec2<f32>>;
@group(0) @binding(3) var<storage, read> h: array<f32>;
@group(0) @binding(4) var<storage, read> vol: array<f32>;
@group(0) @binding(5) var<storage, read> start: array<u32>;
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
    let c = cell_coords(v);
    var f = vec2<f32>(0.0, 0.0);
    for (var k = 0; k < 9; k = k + 1) {
        let run = neighbour_run(c, k);
        // The virtual particle's image next to the run's cells: d = x_i - x_j as the pass has it.
        let q = v + run.shift;
        for (var i = start[run.first]; i < start[run.last]; i = i + 1u) {
            let d = pos[i] - q;
            let r2 = dot(d, d);
            if (r2 < params.support2) {
                f = f - (WATER_DENSITY * vol[i]) * (d * pair_weight(d, r2, vvol[j], vel[i] - uv, h[i], vdepth[j]));
            }
        }
    }
    vload[j] = vec4<f32>(f, v);
}
