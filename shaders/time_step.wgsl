// Chooses dt for the coming step from the signal of the last one (one thread), exactly as
// CpuSolver::choose_dt: adaptive dt = cfl * min(H / speed, sqrt(H / accel)), capped by max_dt
// and the batch's remaining time; a fixed dt over max_cfl is refused (dt = 0, flag set). H is
// the smallest H_i where the smoothing length is adaptive.
@group(0) @binding(1) var<storage, read_write> control: Control;
@group(0) @binding(2) var<storage, read_write> dt_log: array<f32>;

@compute @workgroup_size(1)
fn main() {
    let speed = max(bitcast<f32>(atomicLoad(&control.speed_bits)), params.object_speed);
    let accel = bitcast<f32>(atomicLoad(&control.accel_bits));
    var h = params.support;
    if (params.smoothing == 1u) { h = bitcast<f32>(atomicLoad(&control.smoothing_bits)); }
    let left = max(control.remaining - control.elapsed, 0.0);
    var dt = 0.0;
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
                atomicOr(&control.flags, FLAG_UNSTABLE);
                control.refused_number = number;
                dt = 0.0;
            }
        }
    }
    control.dt = dt;
    dt_log[control.steps] = dt;
    control.steps = control.steps + 1u;
    control.elapsed = control.elapsed + dt;
    atomicStore(&control.speed_bits, 0u);
    atomicStore(&control.accel_bits, 0u);
    atomicStore(&control.smoothing_bits, INFINITE_BITS);
}
