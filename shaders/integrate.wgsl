// u += kick * a; x += dt * u; then each axis's boundary: walls reflect, periodic wraps, open
// leaves the particle outside for the grid pass to remove (CPU twin: cpu/integrate.rs).
@group(0) @binding(1) var<storage, read_write> pos: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read_write> vel: array<vec2<f32>>;
@group(0) @binding(3) var<storage, read> acc: array<vec2<f32>>;
@group(0) @binding(4) var<storage, read> start: array<u32>;
@group(0) @binding(5) var<storage, read_write> control: Control;

fn boundary(x: ptr<function, f32>, u: ptr<function, f32>, len: f32, kind: u32) {
    if (kind == WALL) {
        if (*x < 0.0) { *x = -*x; *u = -*u; } else if (*x > len) { *x = 2.0 * len - *x; *u = -*u; }
        *x = clamp(*x, 0.0, len);
    } else if (kind == PERIODIC) {
        if (*x < 0.0 || *x >= len) {
            *x = *x - len * floor(*x / len);
            if (*x >= len || *x < 0.0) { *x = 0.0; }
        }
    }
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= start[params.n_cells]) { return; }
    let dt = control.dt;
    let kick = select(dt, 0.5 * dt, params.integrator == 1u);
    var u = vel[i] + kick * acc[i];
    var p = pos[i] + dt * u;
    var px = p.x; var py = p.y; var ux = u.x; var uy = u.y;
    boundary(&px, &ux, params.size_x, params.boundary_x);
    boundary(&py, &uy, params.size_y, params.boundary_y);
    pos[i] = vec2<f32>(px, py);
    vel[i] = vec2<f32>(ux, uy);
}
