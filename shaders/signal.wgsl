// Reduces max |u| + sqrt(g h) and max |a| over the water, and flags any non-finite value; with
// an adaptive smoothing length also min H_i, which the next dt is chosen with. With leapfrog it
// first closes the step with the half kick, u += dt/2 * a (CPU twin: the Kick pass), in the same
// dispatch: the reduction reads the kicked velocity where it has it.
//
// Each workgroup reduces its 64 particles in shared memory first (atomics on workgroup words,
// which WGSL zero-initialises, so one barrier suffices: max and min do not depend on order, so
// the result equals the CPU's reduction bit for bit) and then one thread takes one atomic per
// word onto the control block. Per-thread atomics onto the same two global words serialise on
// hardware that does not merge them (2·10⁶ of them at 1M particles). The atomics compare f32
// bit patterns, which order like the floats for non-negative values: the sign bit is masked so
// a -0.0 (bits 0x80000000) cannot win the maximum. The minimum is taken as a maximum of
// INFINITE_BITS - bits, so that it too starts from the zero the workgroup words start at.
@group(0) @binding(1) var<storage, read_write> vel: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read> acc: array<vec2<f32>>;
@group(0) @binding(3) var<storage, read> h: array<f32>;
@group(0) @binding(4) var<storage, read> start: array<u32>;
@group(0) @binding(5) var<storage, read_write> control: Control;
@group(0) @binding(6) var<storage, read> smoothing: array<f32>;

var<workgroup> wg_speed: atomic<u32>;
var<workgroup> wg_accel: atomic<u32>;
var<workgroup> wg_below_infinity: atomic<u32>;

fn finite(x: f32) -> bool {
    // NaN fails x == x; +-inf has the exponent bits all set.
    return x == x && (bitcast<u32>(x) & 0x7f800000u) != 0x7f800000u;
}

// Bits of a non-negative float for the atomic maximum and minimum (sign masked).
fn order_bits(x: f32) -> u32 {
    return bitcast<u32>(x) & 0x7fffffffu;
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = gid.x;
    // Threads past the water (and any with a non-finite value) reduce the neutral elements,
    // so every thread reaches the barrier.
    var speed = 0.0;
    var accel = 0.0;
    var least = bitcast<f32>(INFINITE_BITS);
    if (i < start[params.n_cells]) {
        var u = vel[i];
        // Not in the prime, which runs this pass before any step (dt 0): a kick of no time
        // leaves the velocity as it is, signed zeros included.
        if (params.integrator == 1u && control.dt > 0.0) {
            u = u + 0.5 * control.dt * acc[i];
            vel[i] = u;
        }
        let a = acc[i];
        let hi = h[i];
        if (finite(u.x) && finite(u.y) && finite(a.x) && finite(a.y) && finite(hi)) {
            speed = length(u) + sqrt(params.gravity * max(hi, 0.0));
            accel = length(a);
            if (params.smoothing == 1u) { least = smoothing[i]; }
        } else {
            atomicOr(&control.flags, FLAG_NON_FINITE);
        }
    }
    atomicMax(&wg_speed, order_bits(speed));
    atomicMax(&wg_accel, order_bits(accel));
    // (A NaN's bits order above infinity's: clamped, it cannot wrap the difference.)
    atomicMax(&wg_below_infinity, INFINITE_BITS - min(order_bits(least), INFINITE_BITS));
    workgroupBarrier();
    if (lid.x == 0u) {
        atomicMax(&control.speed_bits, atomicLoad(&wg_speed));
        atomicMax(&control.accel_bits, atomicLoad(&wg_accel));
        if (params.smoothing == 1u) {
            atomicMin(&control.smoothing_bits, INFINITE_BITS - atomicLoad(&wg_below_infinity));
        }
    }
}
