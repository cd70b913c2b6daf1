// Shared by the passes of an adaptive smoothing length (`solver.smoothing = "adaptive"`, CPU
// twin: src/solver/cpu/adaptive.rs): queries of any radius on the grid of H0 / 2 cells, the
// walls' mirror images up to the law's cap, and the kernels at a particle's own H. Every loop
// visits candidates in the CPU's order (images, then rows, then columns, then sorted slots)
// and every formula is written in the CPU's order of operations, so the sums agree bit for
// bit where the device rounds as IEEE 754 says (lavapipe does).

const PI: f32 = 3.14159265358979;
// GridGeometry::coords holds cell coordinates within +-2^29 (FAR in src/sph/grid.rs).
const FAR: f32 = 536870912.0;
// f32::MIN_POSITIVE and f32::EPSILON.
const MIN_POSITIVE: f32 = 1.17549435e-38;
const EPSILON: f32 = 1.1920929e-7;

// The cells around q that hold every point within `radius` of it (GridGeometry::cells_within
// and Neighbourhood::for_each_within): (2k.x + 1) x (2k.y + 1) of them.
struct Block {
    c: vec2<i32>,
    k: vec2<i32>,
    count: i32,
}

fn cells_within(radius: f32, inv_cell: f32) -> i32 {
    return i32(ceil(clamp(radius * inv_cell - 1e-5, 1.0, FAR)));
}

fn block_within(q: vec2<f32>, radius: f32) -> Block {
    var b: Block;
    b.c = cell_coords(q);
    b.k = vec2<i32>(cells_within(radius, params.inv_cell_x), cells_within(radius, params.inv_cell_y));
    b.count = (2 * b.k.x + 1) * (2 * b.k.y + 1);
    return b;
}

// Cell m of the block, row by row and left to right: a run of one cell (empty where the cell
// does not exist) and the minimum-image shift, as neighbour_run gives them for the 3x3 block.
fn block_run(b: Block, m: i32) -> Run {
    var run: Run;
    run.first = 0u;
    run.last = 0u;
    run.shift = vec2<f32>(0.0, 0.0);
    let width = 2 * b.k.x + 1;
    let wy = wrap_axis(b.c.y - b.k.y + m / width, i32(params.dims_y), params.boundary_y == PERIODIC, params.size_y);
    let wx = wrap_axis(b.c.x - b.k.x + m % width, i32(params.dims_x), params.boundary_x == PERIODIC, params.size_x);
    if (wy.x < 0.0 || wx.x < 0.0) { return run; }
    let cell = u32(wy.x) * params.dims_x + u32(wx.x);
    run.first = cell;
    run.last = cell + 1u;
    run.shift = vec2<f32>(wx.y, wy.y);
    return run;
}

// The point and its mirror images on one axis (Walls::for_each_image): coordinates, flips and
// how many; a walled axis shorter than twice the reach gives a point near both walls two.
struct AxisImages {
    c: vec3<f32>,
    f: vec3<f32>,
    n: u32,
}

fn axis_images(wall: bool, c: f32, len: f32) -> AxisImages {
    var a: AxisImages;
    a.c = vec3<f32>(c, c, c);
    a.f = vec3<f32>(1.0, 1.0, 1.0);
    a.n = 1u;
    if (wall && c < params.wall_reach) {
        a.c[a.n] = -c;
        a.f[a.n] = -1.0;
        a.n = a.n + 1u;
    }
    if (wall && len - c < params.wall_reach) {
        a.c[a.n] = 2.0 * len - c;
        a.f[a.n] = -1.0;
        a.n = a.n + 1u;
    }
    return a;
}

// Query m of the point p: m = 0 is p itself (flip 1, 1), then its images in the CPU's order
// (rows of y images, each over the x images).
struct Images {
    x: AxisImages,
    y: AxisImages,
    count: u32,
}

fn images_of(p: vec2<f32>) -> Images {
    var im: Images;
    im.x = axis_images(params.boundary_x == WALL, p.x, params.size_x);
    im.y = axis_images(params.boundary_y == WALL, p.y, params.size_y);
    im.count = im.x.n * im.y.n;
    return im;
}

fn image_point(im: Images, m: u32) -> vec2<f32> {
    var x = im.x;
    var y = im.y;
    return vec2<f32>(x.c[m % x.n], y.c[m / x.n]);
}

fn image_flip(im: Images, m: u32) -> vec2<f32> {
    var x = im.x;
    var y = im.y;
    return vec2<f32>(x.f[m % x.n], y.f[m / x.n]);
}

// Height kernel W(r, H) of KernelChoice::w (poly6 or Wendland C2 at smoothing length h).
fn kernel_w_at(r2: f32, h: f32) -> f32 {
    if (params.kernel == 0u) {
        let h2 = h * h;
        if (r2 >= h2) { return 0.0; }
        let d = h2 - r2;
        return 4.0 / (PI * h2 * h2 * h2 * h2) * d * d * d;
    }
    let q = sqrt(r2) / h;
    if (q >= 1.0) { return 0.0; }
    let a = 1.0 - q;
    let a2 = a * a;
    return 7.0 / (PI * h * h) * a2 * a2 * (1.0 + 4.0 * q);
}

// KernelChoice::grad_scale: the factor of F(r)/r that depends on H alone.
fn grad_scale(h: f32) -> f32 {
    if (params.kernel == 0u) { return -30.0 / (PI * h * h * h); }
    return -140.0 / (PI * h * h * h * h);
}

// KernelChoice::grad_shape: the factor of F(r)/r that depends on r.
fn grad_shape(r: f32, inv_h: f32) -> f32 {
    let a = max(1.0 - r * inv_h, 0.0);
    if (params.kernel == 0u) {
        if (r * inv_h <= EPSILON) { return 0.0; }
        return a * a / r;
    }
    return a * a * a;
}

// KernelChoice::viscosity_weight: the clamped spiky Laplacian (paper) or -2 F(r)/r of
// Wendland C2 (consistent), at smoothing length h.
fn viscosity_weight_at(r2: f32, h: f32) -> f32 {
    let r = sqrt(r2);
    if (params.kernel == 0u) {
        if (r >= h || r <= EPSILON * h) { return 0.0; }
        let h2 = h * h;
        return max(30.0 / (PI * (h2 * h2 * h)) * (h - r) * (3.0 * r - h) / r, 0.0);
    }
    let q = r / h;
    if (q >= 1.0) { return 0.0; }
    let a = 1.0 - q;
    let h2 = h * h;
    return -2.0 * (-140.0 / (PI * h2 * h2) * a * a * a);
}

// One side of a pair (adaptive::Side): height, wave speed (0 without artificial viscosity),
// H, 1/H and grad_scale(H)/Omega. A water particle's `lengths` (height_adaptive.wgsl) hold
// (H, 1/H, grad_scale(H)/Omega, h): side(l.w, l).
struct Side {
    height: f32,
    wave: f32,
    smoothing: f32,
    inv_h: f32,
    scale: f32,
}

fn side(height: f32, lengths: vec4<f32>) -> Side {
    var s: Side;
    s.height = height;
    s.wave = 0.0;
    if (params.alpha > 0.0) { s.wave = sqrt(params.gravity * height); }
    s.smoothing = lengths.x;
    s.inv_h = lengths.y;
    s.scale = lengths.z;
    return s;
}

// a_i of one pair (adaptive::pair): the pressure along the pair's mean gradient, and the
// artificial viscosity at the pair's mean H; d = x_i - x_j, du = u_i - u_j.
fn adaptive_pair(me: Side, peer: Side, d: vec2<f32>, r2: f32, du: vec2<f32>, vol_j: f32) -> vec2<f32> {
    let r = sqrt(r2);
    let f = 0.5 * (me.scale * grad_shape(r, me.inv_h) + peer.scale * grad_shape(r, peer.inv_h));
    var p = params.gravity;
    if (params.alpha > 0.0) {
        let hl = 0.5 * (me.smoothing + peer.smoothing);
        let vr = min(dot(du, d), 0.0);
        p = p - params.alpha * (me.wave + peer.wave) * hl * vr / ((r2 + 0.01 * hl * hl) * (me.height + peer.height));
    }
    return d * (-vol_j * p * f);
}
