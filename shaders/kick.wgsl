// Leapfrog's closing half kick, u += dt/2 * a.
@group(0) @binding(1) var<storage, read_write> vel: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read> acc: array<vec2<f32>>;
@group(0) @binding(3) var<storage, read> start: array<u32>;
@group(0) @binding(4) var<storage, read_write> control: Control;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= start[params.n_cells]) { return; }
    vel[i] = vel[i] + 0.5 * control.dt * acc[i];
}
