// Gathers height, volume and id into cell order through the permutation.
@group(0) @binding(1) var<storage, read> perm: array<u32>;
@group(0) @binding(2) var<storage, read> h: array<f32>;
@group(0) @binding(3) var<storage, read> vol: array<f32>;
@group(0) @binding(4) var<storage, read> id: array<u32>;
@group(0) @binding(5) var<storage, read_write> h_out: array<f32>;
@group(0) @binding(6) var<storage, read_write> vol_out: array<f32>;
@group(0) @binding(7) var<storage, read_write> id_out: array<u32>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let k = gid.x;
    if (k >= params.capacity) { return; }
    let i = perm[k];
    h_out[k] = h[i];
    vol_out[k] = vol[i];
    id_out[k] = id[i];
}
