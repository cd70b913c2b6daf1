// Gathers position, velocity and acceleration into cell order through the permutation.
@group(0) @binding(1) var<storage, read> perm: array<u32>;
@group(0) @binding(2) var<storage, read> pos: array<vec2<f32>>;
@group(0) @binding(3) var<storage, read> vel: array<vec2<f32>>;
@group(0) @binding(4) var<storage, read> acc: array<vec2<f32>>;
@group(0) @binding(5) var<storage, read_write> pos_out: array<vec2<f32>>;
@group(0) @binding(6) var<storage, read_write> vel_out: array<vec2<f32>>;
@group(0) @binding(7) var<storage, read_write> acc_out: array<vec2<f32>>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let k = gid.x;
    if (k >= params.capacity) { return; }
    let i = perm[k];
    pos_out[k] = pos[i];
    vel_out[k] = vel[i];
    acc_out[k] = acc[i];
}
