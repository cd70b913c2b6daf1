// Gathers one f32 per particle into cell order through the permutation: the smoothing
// lengths an adaptive scene carries from step to step.
@group(0) @binding(1) var<storage, read> perm: array<u32>;
@group(0) @binding(2) var<storage, read> from_slots: array<f32>;
@group(0) @binding(3) var<storage, read_write> to_slots: array<f32>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let k = gid.x;
    if (k >= params.capacity) { return; }
    to_slots[k] = from_slots[perm[k]];
}
