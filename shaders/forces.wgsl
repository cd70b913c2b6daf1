// The water's accelerations, in one dispatch for the Pressure, WallPressure and Viscosity
// passes: the same sums, added to a_i in the same order, as the CPU's three passes.
//   pressure, eq. (20), with the artificial viscosity fused in (CPU twin: forces::pressure);
//   where the scene has walls, the pressure of their mirror images, whose velocity and
//   displacement are the source's flipped on each mirrored axis (CPU twin: wall_pressure);
//   where it is viscous, eq. (24) in the Galilean-invariant form with the pair's mean height,
//   a_i += nu * sum_j V_j (u_j - u_i) 2/(h_i + h_j) L(r_ij) (CPU twin: forces::viscosity).
// A pair reads the neighbour's position first, and only within the support its (u_j, V_j, h_j),
// packed by the height dispatch into one vec4.
@group(0) @binding(1) var<storage, read> pos: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read> pair_state: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> start: array<u32>;
@group(0) @binding(4) var<storage, read_write> acc: array<vec2<f32>>;

// L(r): the spiky Laplacian clamped at 0 (paper) or Brookshaw's -2 F(r)/r (consistent).
fn viscosity_weight(r2: f32) -> f32 {
    if (params.kernel == 1u) { return -2.0 * kernel_grad_over_r(r2); }
    let r = sqrt(r2);
    if (r >= params.support || r <= 1.1920929e-7 * params.support) { return 0.0; }
    // 30/(pi H^5) (H - r)(3r - H)/r; c_g holds -30/(pi H^5) for the paper kernels.
    return max(-params.c_g * (params.support - r) * (3.0 * r - params.support) / r, 0.0);
}

// `start_sum` + the pressure sum of eq. (20) at `point` (the particle, or a wall's image of it),
// each source's displacement and velocity flipped on the mirrored axes (`flip` (1, 1), which
// changes no bit, for the particle itself), added term by term.
fn pressure_sum(point: vec2<f32>, flip: vec2<f32>, u: vec2<f32>, hi: f32, start_sum: vec2<f32>) -> vec2<f32> {
    let c = cell_coords(point);
    var a = start_sum;
    for (var k = 0; k < 9; k = k + 1) {
        let run = neighbour_run(c, k);
        let q = point + run.shift;
        for (var j = start[run.first]; j < start[run.last]; j = j + 1u) {
            let dm = q - pos[j];
            let r2 = dot(dm, dm);
            if (r2 < params.support2) {
                let d = dm * flip;
                let s = pair_state[j];
                a = a + d * pair_weight(d, r2, s.z, u - s.xy * flip, hi, s.w);
            }
        }
    }
    return a;
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= start[params.n_cells]) { return; }
    let p = pos[i];
    let own = pair_state[i];
    let u = own.xy;
    let hi = own.w;
    var a = pressure_sum(p, vec2<f32>(1.0, 1.0), u, hi, vec2<f32>(0.0, 0.0));
    if ((params.effects & EFFECT_WALLS) != 0u) {
        var w = vec2<f32>(0.0, 0.0);
        var any = false;
        for (var m = 1u; m <= 3u; m = m + 1u) {
            let img = wall_image(p, m);
            if (img.flip.x == 0.0) { continue; }
            any = true;
            w = pressure_sum(img.point, img.flip, u, hi, w);
        }
        if (any) { a = a + w; }
    }
    if ((params.effects & EFFECT_VISCOSITY) != 0u) {
        let c = cell_coords(p);
        var v = vec2<f32>(0.0, 0.0);
        for (var k = 0; k < 9; k = k + 1) {
            let run = neighbour_run(c, k);
            let q = p + run.shift;
            for (var j = start[run.first]; j < start[run.last]; j = j + 1u) {
                let d = q - pos[j];
                let r2 = dot(d, d);
                if (r2 < params.support2) {
                    let s = pair_state[j];
                    v = v + (s.xy - u) * (2.0 * s.z / (hi + s.w) * viscosity_weight(r2));
                }
            }
        }
        a = a + params.viscosity * v;
    }
    acc[i] = a;
}
