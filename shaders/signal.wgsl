// Reduces max |u| + sqrt(g h) and max |a| over the water with atomicMax on the f32 bit
// patterns (non-negative floats order like their bits), and flags any non-finite value; with
// an adaptive smoothing length also min H_i, which the next dt is chosen with.
@group(0) @binding(1) var<storage, read> vel: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read> acc: array<vec2<f32>>;
@group(0) @binding(3) var<storage, read> h: array<f32>;
@group(0) @binding(4) var<storage, read> start: array<u32>;
@group(0) @binding(5) var<storage, read_write> control: Control;
@group(0) @binding(6) var<storage, read> smoothing: array<f32>;

fn finite(x: f32) -> bool {
    // NaN fails x == x; +-inf has the exponent bits all set.
    return x == x && (bitcast<u32>(x) & 0x7f800000u) != 0x7f800000u;
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= start[params.n_cells]) { return; }
    let u = vel[i];
    let a = acc[i];
    let hi = h[i];
    if (!(finite(u.x) && finite(u.y) && finite(a.x) && finite(a.y) && finite(hi))) {
        atomicOr(&control.flags, FLAG_NON_FINITE);
        return;
    }
    let speed = length(u) + sqrt(params.gravity * max(hi, 0.0));
    atomicMax(&control.speed_bits, bitcast<u32>(speed));
    atomicMax(&control.accel_bits, bitcast<u32>(length(a)));
    if (params.smoothing == 1u) { atomicMin(&control.smoothing_bits, bitcast<u32>(smoothing[i])); }
}
