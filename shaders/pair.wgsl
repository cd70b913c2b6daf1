
// The weight w of one pair in a_i += w * d_ij (CPU twin: PressureParams::pair): pressure,
// eq. (20), plus Monaghan's artificial viscosity for approaching pairs when alpha > 0.
fn pair_weight(d: vec2<f32>, r2: f32, vol_j: f32, du: vec2<f32>, hi: f32, hj: f32) -> f32 {
    let f = kernel_grad_over_r(r2);
    var p = params.gravity;
    if (params.alpha > 0.0) {
        let vr = min(dot(du, d), 0.0);
        let hl = params.support;
        let ci = sqrt(params.gravity * hi);
        let cj = sqrt(params.gravity * hj);
        p = p - params.alpha * (ci + cj) * hl * vr / ((r2 + 0.01 * hl * hl) * (hi + hj));
    }
    return 0.0 - vol_j * p * f;
}
