// Height and smoothing length together (CPU twin: adaptive::height): each particle solves
// H = H0 (rest / h(H))^(1/2) by Newton's method from its last H (growth at most
// solve_growth), or from H0 in first_iterations steps where its H is unknown (0), with
// AdaptiveSmoothing::solve_within's rules; its candidates within the largest H it may take,
// wall images included, are re-read for every evaluation in one fixed order. Writes H, h and
// (H, 1/H, grad_scale(H)/Omega, h) for the force passes. A step that takes dt = 0 (one a batch
// pads past its time budget, or a refused fixed step) moves nothing, so it only re-reads the
// heights at the lengths there are, as the prime does: it leaves the state as it was, and the
// steps a run takes do not depend on how it was cut into batches.
@group(0) @binding(1) var<storage, read> pos: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read> vol: array<f32>;
@group(0) @binding(3) var<storage, read> start: array<u32>;
@group(0) @binding(4) var<storage, read_write> smoothing: array<f32>;
@group(0) @binding(5) var<storage, read_write> h: array<f32>;
@group(0) @binding(6) var<storage, read_write> lengths: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read_write> control: Control;

// (sum V_j W(r_j, H), sum V_j dW(r_j, H)/dH) over the candidates of p within `most`:
// smoothing::height_sums, with its constants from the parameter block.
fn sums(p: vec2<f32>, most: f32, hk: f32) -> vec2<f32> {
    let inv_h = 1.0 / hk;
    let r2max = most * most;
    var w = 0.0;
    var dw = 0.0;
    let im = images_of(p);
    for (var m = 0u; m < im.count; m = m + 1u) {
        let q = image_point(im, m);
        let b = block_within(q, most);
        for (var k = 0; k < b.count; k = k + 1) {
            let run = block_run(b, k);
            let qq = q + run.shift;
            for (var j = start[run.first]; j < start[run.last]; j = j + 1u) {
                let d = qq - pos[j];
                let r2 = dot(d, d);
                if (r2 < r2max) {
                    let r = sqrt(r2);
                    let v = vol[j];
                    var kk = 0.0;
                    var rk = 0.0;
                    if (params.kernel == 0u) {
                        let q2 = (r * inv_h) * (r * inv_h);
                        let s = max(1.0 - q2, 0.0);
                        kk = params.sum_w * s * s * s;
                        rk = params.sum_rk * q2 * s * s;
                    } else {
                        let qr = r * inv_h;
                        let a = max(1.0 - qr, 0.0);
                        let a3 = a * a * a;
                        kk = params.sum_w * a3 * a * (1.0 + 4.0 * qr);
                        rk = params.sum_rk * qr * qr * a3;
                    }
                    w = w + v * kk;
                    dw = dw + v * (2.0 * kk + rk);
                }
            }
        }
    }
    let h2 = inv_h * inv_h;
    return vec2<f32>(w * h2, -dw * h2 * inv_h);
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i == 0u) { close_step(); }
    if (i >= start[params.n_cells]) { return; }
    let p = pos[i];
    let cap = params.h_cap;
    let known = smoothing[i];
    var guess = params.h0;
    var most = cap;
    var iterations = params.first_iterations;
    if (known > 0.0) {
        let moves = control.dt > 0.0;
        guess = known;
        most = min(select(1.0, params.solve_growth, moves) * known, cap);
        iterations = select(0u, params.solve_iterations, moves);
    }
    let rest = vol[i] * params.rest_sum;
    // AdaptiveSmoothing::solve_within.
    let lo = params.h_min;
    let hi = min(most, cap);
    var hk = clamp(guess, lo, hi);
    var s = sums(p, most, hk);
    for (var n = 0u; n < iterations; n = n + 1u) {
        let law = params.h0 * sqrt(rest / max(s.x, MIN_POSITIVE));
        let slope = max(1.0 + law / (2.0 * max(s.x, MIN_POSITIVE)) * s.y, params.min_omega);
        let next = clamp(hk - (hk - law) / slope, lo, hi);
        let moved = abs(next - hk);
        hk = next;
        s = sums(p, most, hk);
        if (moved < 1e-4 * hk) { break; }
    }
    var omega = 1.0;
    if (!(hk <= lo || hk >= cap)) { omega = max(1.0 + hk / (2.0 * s.x) * s.y, params.min_omega); }
    smoothing[i] = hk;
    h[i] = s.x;
    lengths[i] = vec4<f32>(hk, 1.0 / hk, grad_scale(hk) / omega, s.x);
}
