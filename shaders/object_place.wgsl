// Moves kinematic objects and lays out every virtual particle (CPU twin: Object::advance and
// Object::for_each_point). The pose is the one the host uploaded for the batch's elapsed time
// `since`, moved on by the time elapsed since: position centre + R(angle) r, velocity
// v + omega x r. (A dynamic object's pose is the host's for this step, `since` its elapsed time.) Keeping the
// pose on the host in f64 and only the batch's offset in f32 keeps the GPU's objects within
// f32 rounding of the CPU's. Runs on the virtual set, whose capacity is the number of virtual
// particles; all are live until the sort drops those outside the domain.
@group(0) @binding(1) var<storage, read> poses: array<Pose>;
@group(0) @binding(2) var<storage, read> local: array<vec2<f32>>;
@group(0) @binding(3) var<storage, read> owner: array<u32>;
@group(0) @binding(4) var<storage, read> props: array<vec2<f32>>;   // (volume, depth)
@group(0) @binding(5) var<storage, read_write> vpos: array<vec2<f32>>;
@group(0) @binding(6) var<storage, read_write> vvel: array<vec2<f32>>;
@group(0) @binding(7) var<storage, read_write> vdepth: array<f32>;
@group(0) @binding(8) var<storage, read_write> vvol: array<f32>;
@group(0) @binding(9) var<storage, read_write> vstart: array<u32>;
@group(0) @binding(10) var<storage, read_write> control: Control;
// Each slot's layout index: the sort carries it, so after the sort it names the particle (and
// through the host's table its object) that a slot holds, for the loads.
@group(0) @binding(11) var<storage, read_write> vid: array<u32>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let k = gid.x;
    if (k == 0u) { vstart[params.n_cells] = params.capacity; }
    if (k >= params.capacity) { return; }
    let p = poses[owner[k]];
    // Within a step the integrate pass has taken dt, which the height pass after the sort
    // adds to the elapsed time (`step_close.wgsl`); between steps no step is open.
    let elapsed = select(control.elapsed, control.elapsed + control.dt, control.stepping == 1u);
    let t = elapsed - p.since;
    let angle = wrap_angle(p.angle + p.omega * t);
    let c = cos(angle);
    let s = sin(angle);
    let l = local[k];
    let r = vec2<f32>(c * l.x - s * l.y, s * l.x + c * l.y);
    var x = vec2<f32>(p.x + p.vx * t, p.y + p.vy * t) + r;
    // A dynamic object's particles past a periodic seam are its part across it.
    if (p.wraps == 1u) {
        if (params.boundary_x == PERIODIC) { x.x = wrap_periodic(x.x, params.size_x); }
        if (params.boundary_y == PERIODIC) { x.y = wrap_periodic(x.y, params.size_y); }
    }
    vpos[k] = x;
    vvel[k] = vec2<f32>(p.vx - p.omega * r.y, p.vy + p.omega * r.x);
    vvol[k] = props[k].x;
    vdepth[k] = props[k].y;
    vid[k] = k;
}
