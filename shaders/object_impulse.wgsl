// Gives each dynamic object the impulse object_push.wgsl summed for it (CPU twin: the
// `apply_impulse` that closes objects::contact::push_water_out): velocity + J / m, angular
// velocity + L / I, before its virtual particles are laid out. One thread per object.
@group(0) @binding(1) var<storage, read_write> poses: array<Pose>;
@group(0) @binding(2) var<storage, read> hulls: array<Hull>;
@group(0) @binding(3) var<storage, read> impulses: array<u32>;

// The 64-bit integer at word `w` (low, high), as f32.
fn fixed(w: u32) -> f32 {
    return f32(bitcast<i32>(impulses[w + 1u])) * 4294967296.0 + f32(impulses[w]);
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let o = gid.x;
    if (o >= params.n_objects) { return; }
    let h = hulls[o];
    if (h.kind == HULL_NONE) { return; }
    let w = o * IMPULSE_WORDS;
    var p = poses[o];
    p.vx = p.vx + fixed(w) / h.scale * h.inv_mass;
    p.vy = p.vy + fixed(w + 2u) / h.scale * h.inv_mass;
    p.omega = p.omega + fixed(w + 4u) / h.scale_torque * h.inv_inertia;
    poses[o] = p;
}
