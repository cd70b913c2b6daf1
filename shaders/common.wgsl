// Shared by every pass: the parameter block (mirrors `GpuParams` in src/solver/gpu/params.rs
// field by field), the kernels of src/sph/kernel.rs and the grid's cell arithmetic.

struct Params {
    capacity: u32,      // particles allocated; the live count is start[n_cells]
    n_cells: u32,
    dims_x: u32,
    dims_y: u32,
    size_x: f32,
    size_y: f32,
    inv_cell_x: f32,
    inv_cell_y: f32,
    boundary_x: u32,    // 0 wall, 1 periodic, 2 open
    boundary_y: u32,
    kernel: u32,        // 0 paper (poly6 / spiky), 1 consistent (Wendland C2)
    support: f32,       // H
    support2: f32,
    inv_h: f32,
    c_w: f32,
    c_g: f32,
    gravity: f32,
    alpha: f32,
    viscosity: f32,
    integrator: u32,    // 0 symplectic Euler, 1 leapfrog
    adaptive: u32,      // 1: dt from cfl; 0: fixed_dt
    cfl: f32,
    fixed_dt: f32,
    max_dt: f32,
    max_cfl: f32,
    object_speed: f32,
    n_virtual: u32,
    raster_nx: u32,
    raster_ny: u32,
    raster_origin_x: f32,  // relative to the domain minimum
    raster_origin_y: f32,
    raster_cell: f32,
    raster_mode: u32,   // 0 sum, 1 normalized
    drop_outside: u32,  // 1: points outside [0, size] go to the dead cell (virtual particles)
    n_objects: u32,
    smoothing: u32,     // 0 fixed H, 1 adaptive (shaders/adaptive.wgsl)
    h0: f32,            // adaptive: H0 and the law's bounds on H
    h_min: f32,
    h_cap: f32,
    rest_sum: f32,      // the lattice's kernel sum at H0 for unit volumes
    sum_w: f32,         // smoothing::height_sum_constants
    sum_rk: f32,
    solve_iterations: u32,  // Newton steps from a known H, and its growth bound
    solve_growth: f32,
    first_iterations: u32,  // Newton steps from H0 where H is unknown
    min_omega: f32,
    wall_reach: f32,    // the largest support: how far from a wall images count
    reach_cells_x: u32, // cells the per-cell reach is dilated over (cells_within(h_cap))
    reach_cells_y: u32,
    host_dt: f32,       // > 0: the step the host chose (scenes with dynamic objects); 0: the GPU chooses
    push_reach: f32,    // twice the largest extent of a dynamic object (object_push.wgsl's culling)
    sort_carry: u32,    // what the sort carries besides position, velocity, volume and id (CARRY_*)
    effects: u32,       // the fixed-H passes' optional terms (EFFECT_*)
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

// `Params::effects`: the fused height and force dispatches add the walls' mirror images, and
// the force dispatch the viscous term (the plan's WallHeight, WallPressure and Viscosity).
const EFFECT_WALLS: u32 = 1u;
const EFFECT_VISCOSITY: u32 = 2u;

// `Params::sort_carry`: the set's heights move with the sort (the virtual set's depths); its
// adaptive smoothing lengths do; the grid-count pass copies the state the integrate pass does not
// move (volume, id, smoothing length) into the moved state first (the water).
const CARRY_HEIGHT: u32 = 1u;
const CARRY_SMOOTHING: u32 = 2u;
const COPY_UNMOVED: u32 = 4u;

// Pose of an object, position relative to the domain minimum (mirrors `GpuPose`): the pose
// at the batch's elapsed time `since`, which the GPU moves on at the velocity.
struct Pose {
    x: f32,
    y: f32,
    angle: f32,
    vx: f32,
    vy: f32,
    omega: f32,
    since: f32,
    wraps: u32,   // 1: virtual particles past a periodic seam wrap (a dynamic object's); 0: dropped
}

// An angle brought into [-π, π]: where Vulkan bounds the error of hardware sin and cos (2⁻¹¹
// absolute); outside it a driver may approximate them as loosely as it likes. The host uploads
// wrapped angles (`pose_of`); a batch's rotation since can carry them past π again.
fn wrap_angle(a: f32) -> f32 {
    let turn = 6.2831855;
    return a - turn * round(a / turn);
}

// A dynamic object's hull and mass, for moving water out of it (mirrors `GpuHull`): kind 0 is
// an object water is not moved out of (a kinematic one), 1 a convex polygon of `count` corners
// from `first` in the corner list (counter-clockwise, about the centroid at angle 0), 2 a disc
// of `radius` about the centroid. `extent` bounds the hull's distance from the centroid. The
// impulses the water takes are summed in fixed point, `scale` units per N·s (`scale_torque`
// per N·m·s about the centroid), so that the sum is the same in any order.
struct Hull {
    kind: u32,
    first: u32,
    count: u32,
    radius: f32,
    extent: f32,
    inv_mass: f32,
    inv_inertia: f32,
    scale: f32,
    scale_torque: f32,
}

const HULL_NONE: u32 = 0u;
const HULL_POLYGON: u32 = 1u;
const HULL_DISC: u32 = 2u;
// Words of each object's impulse sum: (x, y, angular), each a 64-bit integer as (low, high).
const IMPULSE_WORDS: u32 = 6u;

// `x` brought into [0, len) on a periodic axis (a rounding onto len itself goes to 0, as the
// integrate pass's wrap does).
fn wrap_periodic(x: f32, len: f32) -> f32 {
    let y = x - len * floor(x / len);
    return select(y, 0.0, y >= len || y < 0.0);
}

// Water's density, kg/m³: a particle's mass is this times its volume (objects::WATER_DENSITY).
const WATER_DENSITY: f32 = 1000.0;
const WALL: u32 = 0u;
const PERIODIC: u32 = 1u;
const OPEN: u32 = 2u;
// The counting sort's cells after the n_cells live ones (grid_count.wgsl): one dead cell per
// DEAD_BLOCK consecutive particle indices, then TAIL, the mark of particles dead before this
// step, which are counted in no cell. Mirrors DEAD_BLOCK in src/solver/gpu/set.rs.
const DEAD_BLOCK: u32 = 64u;
// Cells per block of the prefix sum (scan_block.wgsl; SCAN_BLOCK in src/solver/gpu/set.rs).
const SCAN_BLOCK: u32 = 2048u;
const TAIL: u32 = 0xffffffffu;

// The dead cell of particle i, which dies this step: one of ceil(capacity / DEAD_BLOCK).
fn dead_cell(i: u32) -> u32 {
    return params.n_cells + i / DEAD_BLOCK;
}

// Cells the sort orders: the live ones and this set's dead ones.
fn sort_cells() -> u32 {
    return params.n_cells + (params.capacity + DEAD_BLOCK - 1u) / DEAD_BLOCK;
}

@group(0) @binding(0) var<uniform> params: Params;

// Height kernel W(r) of eq. (13), branch-free: exactly 0 for r >= H.
fn kernel_w(r2: f32) -> f32 {
    if (params.kernel == 0u) {
        let d = max(params.support2 - r2, 0.0);
        return params.c_w * d * d * d;
    }
    let q = sqrt(r2) * params.inv_h;
    let a = max(1.0 - q, 0.0);
    let a2 = a * a;
    return params.c_w * a2 * a2 * (1.0 + 4.0 * q);
}

// F(r)/r of the pressure-gradient kernel of eq. (20): grad W = F/r * d.
fn kernel_grad_over_r(r2: f32) -> f32 {
    let r = sqrt(r2);
    if (params.kernel == 0u) {
        let d = max(params.support - r, 0.0);
        let tiny = 1.1920929e-7 * params.support;
        return select(0.0, params.c_g * d * d / max(r, tiny), r > tiny);
    }
    let a = max(1.0 - r * params.inv_h, 0.0);
    return params.c_g * a * a * a;
}

// Unclamped cell coordinates of a point (relative to the domain minimum).
fn cell_coords(p: vec2<f32>) -> vec2<i32> {
    return vec2<i32>(floor(vec2<f32>(p.x * params.inv_cell_x, p.y * params.inv_cell_y)));
}

// Cell index of a point inside the domain, clamped into the grid.
fn cell_of(p: vec2<f32>) -> u32 {
    let c = cell_coords(p);
    let cx = clamp(c.x, 0, i32(params.dims_x) - 1);
    let cy = clamp(c.y, 0, i32(params.dims_y) - 1);
    return u32(cy) * params.dims_x + u32(cx);
}

// A neighbour cell coordinate on one axis mapped onto the grid: x = wrapped coordinate or -1
// when it does not exist; y = the shift to add to p - x_j for the minimum image.
fn wrap_axis(c: i32, n: i32, periodic: bool, len: f32) -> vec2<f32> {
    if (c >= 0 && c < n) { return vec2<f32>(f32(c), 0.0); }
    if (!periodic) { return vec2<f32>(-1.0, 0.0); }
    if (c < 0) { return vec2<f32>(f32(c + n), len); }
    return vec2<f32>(f32(c - n), -len);
}

// Run k (0..9) of the 3×3 neighbour block around p: particles start[first]..start[last]
// (cell order), and the shift that makes p + shift - x_j the minimum-image displacement.
// The cells come row by row, left to right, the order the CPU gather sums in. A row's cells
// are consecutive in cell order, so unless the row crosses a periodic seam (where each cell
// has its own shift) run 3r holds the whole row, its existing cells as one range of slots,
// and runs 3r+1 and 3r+2 are empty: the same particles in the same order, so the same sums,
// with one loop over contiguous memory where there were three.
struct Run {
    first: u32,
    last: u32,
    shift: vec2<f32>,
}

fn neighbour_run(c: vec2<i32>, k: i32) -> Run {
    var run: Run;
    run.first = 0u;
    run.last = 0u;
    run.shift = vec2<f32>(0.0, 0.0);
    let wy = wrap_axis(c.y + k / 3 - 1, i32(params.dims_y), params.boundary_y == PERIODIC, params.size_y);
    let n = i32(params.dims_x);
    let seam = params.boundary_x == PERIODIC && (c.x - 1 < 0 || c.x + 1 >= n);
    if (!seam) {
        if (wy.x < 0.0 || k % 3 != 0) { return run; }
        let first = max(c.x - 1, 0);
        let last = min(c.x + 1, n - 1);
        if (last < first) { return run; }
        let row = u32(wy.x) * params.dims_x;
        run.first = row + u32(first);
        run.last = row + u32(last) + 1u;
        run.shift = vec2<f32>(0.0, wy.y);
        return run;
    }
    let wx = wrap_axis(c.x + k % 3 - 1, n, true, params.size_x);
    if (wy.x < 0.0 || wx.x < 0.0) { return run; }
    let cell = u32(wy.x) * params.dims_x + u32(wx.x);
    run.first = cell;
    run.last = cell + 1u;
    run.shift = vec2<f32>(wx.y, wy.y);
    return run;
}

// The centre of raster cell `c` (field::raster::cell_centre), moved into the domain along
// periodic axes.
fn raster_cell_centre(c: vec2<u32>) -> vec2<f32> {
    var p = vec2<f32>(params.raster_origin_x, params.raster_origin_y)
        + (vec2<f32>(f32(c.x), f32(c.y)) + 0.5) * params.raster_cell;
    if (params.boundary_x == PERIODIC) { p.x = p.x - params.size_x * floor(p.x / params.size_x); }
    if (params.boundary_y == PERIODIC) { p.y = p.y - params.size_y * floor(p.y / params.size_y); }
    return p;
}

// A raster cell's value from (sum V_j W, sum V_j W / h_j) (field::raster::normalized): the
// plain sum, or normalised, blending from the plain sum (weight <= 1/4) to the Shepard ratio
// (>= 3/4).
fn raster_value(sum: vec2<f32>) -> f32 {
    var out = sum.x;
    if (params.raster_mode == 1u) {
        let t0 = clamp((sum.y - 0.25) * 2.0, 0.0, 1.0);
        let t = t0 * t0 * (3.0 - 2.0 * t0);
        if (t > 0.0) { out = t * sum.x / sum.y + (1.0 - t) * sum.x; }
    }
    return out;
}

// Mirror image m of p across walls: image `k` (1..3) of x, y and both; `flip` is -1 on each
// mirrored axis. Returns flip = (0, 0) when that image does not exist (not within H of a wall).
struct Image {
    point: vec2<f32>,
    flip: vec2<f32>,
}

fn mirror_axis(c: f32, len: f32, wall: bool) -> vec2<f32> {
    // x: the mirrored coordinate, y: 1 if it exists.
    if (!wall) { return vec2<f32>(c, 0.0); }
    if (c < params.support) { return vec2<f32>(-c, 1.0); }
    if (len - c < params.support) { return vec2<f32>(2.0 * len - c, 1.0); }
    return vec2<f32>(c, 0.0);
}

fn wall_image(p: vec2<f32>, k: u32) -> Image {
    let mx = mirror_axis(p.x, params.size_x, params.boundary_x == WALL);
    let my = mirror_axis(p.y, params.size_y, params.boundary_y == WALL);
    var img: Image;
    img.point = p;
    img.flip = vec2<f32>(0.0, 0.0);
    if (k == 1u && mx.y > 0.0) { img.point = vec2<f32>(mx.x, p.y); img.flip = vec2<f32>(-1.0, 1.0); }
    if (k == 2u && my.y > 0.0) { img.point = vec2<f32>(p.x, my.x); img.flip = vec2<f32>(1.0, -1.0); }
    if (k == 3u && mx.y > 0.0 && my.y > 0.0) { img.point = vec2<f32>(mx.x, my.x); img.flip = vec2<f32>(-1.0, -1.0); }
    return img;
}
