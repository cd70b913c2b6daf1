// The bed's slope (Pass::Terrain): acc_i -= g grad b(x_i), the source term of the shallow water
// equations over a bed. CPU twin: src/solver/cpu/terrain.rs, with the bed of src/terrain.rs
// (`Bed::at`), whose operations these are, in the same order.

// Mirrors `GpuBed` in src/solver/gpu/params.rs.
struct Bed {
    map_min: vec2<f32>,       // the heightmap's first cell centre, relative to the domain minimum
    map_inv_cell: vec2<f32>,  // cells per metre between centres (0 on an axis of one cell)
    map_nx: u32,
    map_ny: u32,
    n_layers: u32,
    has_map: u32,
    n_stencil: u32,     // points of the kernel's half-stencil (BedSlope::Kernel)
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

// Mirrors `BedLayer` in src/terrain.rs.
struct BedLayer {
    kind: u32,      // 0 plane, 1 bump, 2 paraboloid
    a: f32,         // the plane's elevation, the bump's height, the bowl's depth
    b: f32,         // 1 / radius^2
    _pad: u32,
    point: vec2<f32>,
    slope: vec2<f32>,
}

@group(0) @binding(1) var<storage, read> pos: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read> start: array<u32>;
@group(0) @binding(3) var<storage, read_write> acc: array<vec2<f32>>;
@group(0) @binding(4) var<storage, read> bed: Bed;
@group(0) @binding(5) var<storage, read> layers: array<BedLayer>;
@group(0) @binding(6) var<storage, read> map: array<f32>;
// main_kernel only: the half-stencil [y_x, y_y, G_x, G_y] in units of H (`bed_stencil`) and,
// with an adaptive smoothing length, each particle's H.
@group(0) @binding(7) var<storage, read> stencil: array<vec4<f32>>;
@group(0) @binding(8) var<storage, read> smoothing: array<f32>;

// b and grad b of one evaluation, (b, db/dx, db/dy).
struct Slope {
    b: f32,
    g: vec2<f32>,
}

// Along one axis: the cell at or below c, the weights of its centre and the next ((i + 1) - t
// and t - i), whether c lies beyond the map (`BedMap::locate`). Two differences rather than
// 1 - f and f. Each slope is written as a sum of weighted differences, never as a difference of
// two weighted sums, which a shader compiler may factor (lavapipe's does) and round otherwise.
struct Axis {
    i: u32,
    w0: f32,
    w1: f32,
    out: bool,
}

fn locate(c: f32, lo: f32, inv_cell: f32, n: u32) -> Axis {
    let t = (c - lo) * inv_cell;
    let last = f32(max(n, 2u) - 1u);
    if (n < 2u || t <= 0.0) { return Axis(0u, 1.0, 0.0, true); }
    if (t >= last) { return Axis(n - 2u, 0.0, 1.0, true); }
    let i = min(u32(floor(t)), n - 2u);
    return Axis(i, f32(i + 1u) - t, t - f32(i), false);
}

fn map_value(i: u32, j: u32) -> f32 {
    return map[min(j, bed.map_ny - 1u) * bed.map_nx + min(i, bed.map_nx - 1u)];
}

// Bilinear between the four nearest centres and that patch's gradient (`BedMap::at`).
fn map_at(p: vec2<f32>) -> Slope {
    let x = locate(p.x, bed.map_min.x, bed.map_inv_cell.x, bed.map_nx);
    let y = locate(p.y, bed.map_min.y, bed.map_inv_cell.y, bed.map_ny);
    let b00 = map_value(x.i, y.i);
    let b10 = map_value(x.i + 1u, y.i);
    let b01 = map_value(x.i, y.i + 1u);
    let b11 = map_value(x.i + 1u, y.i + 1u);
    let lower = b00 * x.w0 + b10 * x.w1;
    let upper = b01 * x.w0 + b11 * x.w1;
    let elevation = lower * y.w0 + upper * y.w1;
    var dx = 0.0;
    if (!x.out) { dx = ((b10 - b00) * y.w0 + (b11 - b01) * y.w1) * bed.map_inv_cell.x; }
    var dy = 0.0;
    if (!y.out) { dy = ((b01 - b00) * x.w0 + (b11 - b10) * x.w1) * bed.map_inv_cell.y; }
    return Slope(elevation, vec2<f32>(dx, dy));
}

// One analytic layer (`BedLayer::at`).
fn layer_at(l: BedLayer, p: vec2<f32>) -> Slope {
    let d = vec2<f32>(p.x - l.point.x, p.y - l.point.y);
    if (l.kind == 0u) {
        return Slope(l.a + (l.slope.x * d.x + l.slope.y * d.y), l.slope);
    }
    let q = (d.x * d.x + d.y * d.y) * l.b;
    if (l.kind == 2u) {
        let k = 2.0 * l.a * l.b;
        return Slope(l.a * (q - 1.0), vec2<f32>(d.x * k, d.y * k));
    }
    if (q < 1.0) {
        let t = 1.0 - q;
        let k = -4.0 * l.a * t * l.b;
        return Slope(l.a * t * t, vec2<f32>(d.x * k, d.y * k));
    }
    return Slope(0.0, vec2<f32>(0.0, 0.0));
}

// b less the planes' constants a, which cancel in the kernel slope's differences; left in, the
// compiler may reassociate a + (x + y), which rounds otherwise (`Bed::relief`).
fn bed_relief(p: vec2<f32>) -> f32 {
    var b = 0.0;
    if (bed.has_map != 0u) { b = map_at(p).b; }
    for (var k = 0u; k < bed.n_layers; k = k + 1u) {
        let l = layers[k];
        if (l.kind == 0u) {
            b = b + (l.slope.x * (p.x - l.point.x) + l.slope.y * (p.y - l.point.y));
        } else {
            b = b + layer_at(l, p).b;
        }
    }
    return b;
}

// The map first, then each layer added in order (`Bed::at`).
fn bed_at(p: vec2<f32>) -> Slope {
    var s = Slope(0.0, vec2<f32>(0.0, 0.0));
    if (bed.has_map != 0u) { s = map_at(p); }
    for (var k = 0u; k < bed.n_layers; k = k + 1u) {
        let l = layer_at(layers[k], p);
        s.b = s.b + l.b;
        s.g = vec2<f32>(s.g.x + l.g.x, s.g.y + l.g.y);
    }
    return s;
}

fn push(i: u32, g: vec2<f32>) {
    let a = acc[i];
    acc[i] = vec2<f32>(a.x - params.gravity * g.x, a.y - params.gravity * g.y);
}

// BedSlope::Point: the exact gradient at the particle.
@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= start[params.n_cells]) { return; }
    push(i, bed_at(pos[i]).g);
}

// c reflected into [0, len] across a wall at either end (`mirror`).
fn mirror(c: f32, len: f32, wall: bool) -> f32 {
    if (!wall) { return c; }
    var m = c;
    if (c < 0.0) { m = -c; } else if (c > len) { m = 2.0 * len - c; }
    return clamp(m, 0.0, len);
}

fn mirrored(x: f32, y: f32) -> vec2<f32> {
    return vec2<f32>(mirror(x, params.size_x, params.boundary_x == WALL), mirror(y, params.size_y, params.boundary_y == WALL));
}

// Most points of the kernel's half-stencil: smoothing_ratio <= 8 gives at most 98.
const MAX_STENCIL: u32 = 128u;

// BedSlope::Kernel: the gradient of the kernel-smoothed bed (`Bed::kernel_gradient`). Every
// elevation is computed and stored first and the differences taken after: a shader compiler
// may reassociate `(x + y) - z` into `x + (y - z)` where it sees the whole expression, which
// rounds otherwise (lavapipe's does); across the array it cannot.
@compute @workgroup_size(64)
fn main_kernel(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= start[params.n_cells]) { return; }
    var h = params.support;
    if (params.smoothing == 1u) { h = smoothing[i]; }
    let p = pos[i];
    let n = min(bed.n_stencil, MAX_STENCIL);
    var behind: array<f32, MAX_STENCIL>;
    var ahead: array<f32, MAX_STENCIL>;
    for (var k = 0u; k < n; k = k + 1u) {
        let q = stencil[k];
        let dx = q.x * h;
        let dy = q.y * h;
        behind[k] = bed_relief(mirrored(p.x - dx, p.y - dy));
        ahead[k] = bed_relief(mirrored(p.x + dx, p.y + dy));
    }
    var g = vec2<f32>(0.0, 0.0);
    for (var k = 0u; k < n; k = k + 1u) {
        let q = stencil[k];
        let diff = behind[k] - ahead[k];
        g = vec2<f32>(g.x + diff * q.z, g.y + diff * q.w);
    }
    push(i, vec2<f32>(g.x / h, g.y / h));
}
