// Chooses the step's dt and takes it: u += kick * a; x += dt * u; then each axis's boundary:
// walls reflect, periodic wraps, open leaves the particle outside for the grid pass to remove
// (CPU twin: cpu/integrate.rs). Reads the sorted state and writes the moved one (`SortedSet`),
// which the sort gathers back into cell order: no copy of the state after the sort.
//
// Every thread chooses dt from the last step's signal itself, exactly as CpuSolver::choose_dt:
// adaptive dt = cfl * min(H / speed, sqrt(H / accel)), capped by max_dt and the batch's
// remaining time; a fixed dt over max_cfl is refused (dt = 0, flag set). H is the smallest H_i
// where the smoothing length is adaptive. The same inputs give every thread the same dt, so the
// choice needs no dispatch of its own; thread 0 records it (control.dt, the step-size log),
// and the height pass after the sort counts the step (`step_close.wgsl`), since no thread here
// may change what the others read.
@group(0) @binding(1) var<storage, read> pos: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read> vel: array<vec2<f32>>;
@group(0) @binding(3) var<storage, read> acc: array<vec2<f32>>;
@group(0) @binding(4) var<storage, read> start: array<u32>;
@group(0) @binding(5) var<storage, read_write> control: Control;
@group(0) @binding(6) var<storage, read_write> pos_out: array<vec2<f32>>;
@group(0) @binding(7) var<storage, read_write> vel_out: array<vec2<f32>>;
@group(0) @binding(8) var<storage, read_write> dt_log: array<f32>;

// The step (x) and, where a fixed step is refused, its stability number (y; 0 otherwise).
fn choose_dt() -> vec2<f32> {
    let speed = max(bitcast<f32>(atomicLoad(&control.speed_bits)), params.object_speed);
    let accel = bitcast<f32>(atomicLoad(&control.accel_bits));
    var h = params.support;
    if (params.smoothing == 1u) { h = bitcast<f32>(atomicLoad(&control.smoothing_bits)); }
    let left = max(control.remaining - control.elapsed, 0.0);
    var dt = 0.0;
    var refused = 0.0;
    if (atomicLoad(&control.flags) == 0u) {
        if (params.host_dt > 0.0) {
            // Scenes with dynamic objects: the host chose this step (it moves the objects).
            dt = min(params.host_dt, left);
        } else if (params.adaptive == 1u) {
            let unit = max(speed / h, sqrt(accel / h));
            dt = params.max_dt;
            if (unit > 0.0) { dt = min(params.cfl / unit, params.max_dt); }
            dt = min(dt, left);
        } else {
            dt = min(params.fixed_dt, left);
            let number = max(dt * speed / h, dt * sqrt(accel / h));
            if (number > params.max_cfl) {
                refused = number;
                dt = 0.0;
            }
        }
    }
    return vec2<f32>(dt, refused);
}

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
    let chosen = choose_dt();
    let dt = chosen.x;
    // A thread that sees the flag thread 0 sets below takes dt = 0, which is the refused
    // step's dt anyway: every thread takes the same step.
    if (i == 0u) {
        if (chosen.y > 0.0) {
            atomicOr(&control.flags, FLAG_UNSTABLE);
            control.refused_number = chosen.y;
        }
        control.dt = dt;
        dt_log[control.steps] = dt;
        control.stepping = 1u;
    }
    if (i >= start[params.n_cells]) { return; }
    let kick = select(dt, 0.5 * dt, params.integrator == 1u);
    var u = vel[i] + kick * acc[i];
    var p = pos[i] + dt * u;
    var px = p.x; var py = p.y; var ux = u.x; var uy = u.y;
    boundary(&px, &ux, params.size_x, params.boundary_x);
    boundary(&py, &uy, params.size_y, params.boundary_y);
    pos_out[i] = vec2<f32>(px, py);
    vel_out[i] = vec2<f32>(ux, uy);
}
