// Moves water out of dynamic objects (CPU twin: objects::contact::push_water_out): a water
// particle inside an object's hull goes to the nearest point of its surface, and a velocity
// into the surface, relative to the surface's own, loses its normal part. The impulse that
// takes from the water, -rho V (u - w).n n, is the object's, at that surface point: summed per
// object in 64-bit fixed point, so the sum is the same in every order the threads take. One
// thread per water particle visits the objects in order, as the CPU twin does object by
// object, so a particle pushed by one object is seen where it went by the next. Runs after the
// drift, on the last step's sort, with the poses the host moved this step (`since` = the step).
@group(0) @binding(1) var<storage, read_write> pos: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read_write> vel: array<vec2<f32>>;
@group(0) @binding(3) var<storage, read> vol: array<f32>;
@group(0) @binding(4) var<storage, read> start: array<u32>;
@group(0) @binding(5) var<storage, read> poses: array<Pose>;
@group(0) @binding(6) var<storage, read> hulls: array<Hull>;
@group(0) @binding(7) var<storage, read> corners: array<vec2<f32>>;
@group(0) @binding(8) var<storage, read_write> impulses: array<atomic<u32>>;

// The depth of `p` (in the hull's frame) below the hull's surface and the outward normal
// there, (depth, n); depth <= 0 outside (Shape::penetration).
fn penetration(h: Hull, p: vec2<f32>) -> vec3<f32> {
    if (h.kind == HULL_DISC) {
        let l = length(p);
        var n = vec2<f32>(1.0, 0.0);
        if (l > 0.0) { n = p / l; }
        return vec3<f32>(h.radius - l, n);
    }
    // Inside a convex polygon every edge's signed distance is negative; the largest is the
    // nearest edge.
    var best = vec3<f32>(-3.4e38, 0.0, 0.0);
    for (var k = 0u; k < h.count; k = k + 1u) {
        let a = corners[h.first + k];
        let b = corners[h.first + (k + 1u) % h.count];
        let e = vec2<f32>(b.y - a.y, a.x - b.x);
        let l = length(e);
        if (l == 0.0) { continue; }   // a repeated corner: an edge of no length and no side
        let n = e / l;
        let d = dot(p - a, n);
        if (d >= 0.0) { return vec3<f32>(0.0, 0.0, 0.0); }
        if (d > best.x) { best = vec3<f32>(d, n); }
    }
    return vec3<f32>(-best.x, best.yz);
}

// Adds `x` units, rounded to an integer, to the 64-bit integer at word `w` (low, high): the
// low word's carry goes into the high word, so the sum is exact in any order. `x` is split
// into words exactly: a rounded f32 below 2^52 (where the scale puts 1,000 m/s into a body
// for the largest particle) is an integer whose high and low parts f32 holds.
fn add_fixed(w: u32, x: f32) {
    let v = round(clamp(abs(x), 0.0, 4503599627370496.0));
    if (v == 0.0) { return; }
    let high_f = floor(v / 4294967296.0);
    var high = u32(high_f);
    var low = u32(v - high_f * 4294967296.0);
    if (x < 0.0) {
        // Two's complement of the pair.
        low = ~low + 1u;
        high = ~high + select(0u, 1u, low == 0u);
    }
    let old = atomicAdd(&impulses[w], low);
    if (old + low < old) { high = high + 1u; }
    if (high != 0u) { atomicAdd(&impulses[w + 1u], high); }
}

// Objects tested against a workgroup's bounding box at a time.
const PUSH_CHUNK: u32 = 256u;
var<workgroup> box_lo: array<vec2<f32>, 64>;
var<workgroup> box_hi: array<vec2<f32>, 64>;
var<workgroup> near: array<u32, PUSH_CHUNK>;

// Each workgroup (64 particles in cell order: a compact patch) first bounds its particles and
// marks the objects whose hull can reach the box, so a particle visits only those, in order.
// An object is marked where its extent reaches the box grown by `push_reach` (twice the
// largest extent): a particle moved out of one object lands within that object's extent, so
// the objects it is moved into next, up to two more, are marked too (a longer chain needs
// bodies overlapping each other, which the contacts keep apart).
@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(local_invocation_index) t: u32) {
    let j = gid.x;
    let live = j < start[params.n_cells];
    let size = vec2<f32>(params.size_x, params.size_y);
    let periodic = vec2<bool>(params.boundary_x == PERIODIC, params.boundary_y == PERIODIC);
    var x = vec2<f32>(0.0, 0.0);
    var u = vec2<f32>(0.0, 0.0);
    if (live) {
        x = pos[j];
        u = vel[j];
    }
    box_lo[t] = select(vec2<f32>(3.4e38, 3.4e38), x, live);
    box_hi[t] = select(vec2<f32>(-3.4e38, -3.4e38), x, live);
    workgroupBarrier();
    for (var s = 32u; s > 0u; s = s >> 1u) {
        if (t < s) {
            box_lo[t] = min(box_lo[t], box_lo[t + s]);
            box_hi[t] = max(box_hi[t], box_hi[t + s]);
        }
        workgroupBarrier();
    }
    let lo = box_lo[0];
    let hi = box_hi[0];
    let middle = 0.5 * (lo + hi);
    let half = 0.5 * (hi - lo);
    var moved = false;
    for (var first = 0u; first < params.n_objects; first = first + PUSH_CHUNK) {
        let count = min(PUSH_CHUNK, params.n_objects - first);
        for (var k = t; k < count; k = k + 64u) {
            let h = hulls[first + k];
            var mark = 0u;
            if (h.kind != HULL_NONE && lo.x <= hi.x) {
                let p = poses[first + k];
                var d = vec2<f32>(p.x, p.y) - middle;
                if (periodic.x) { d.x = d.x - size.x * round(d.x / size.x); }
                if (periodic.y) { d.y = d.y - size.y * round(d.y / size.y); }
                let reach = half + vec2<f32>(h.extent + params.push_reach);
                mark = select(0u, 1u, abs(d.x) <= reach.x && abs(d.y) <= reach.y);
            }
            near[k] = mark;
        }
        workgroupBarrier();
        for (var k = 0u; k < count; k = k + 1u) {
            if (!live || near[k] == 0u) { continue; }
            let o = first + k;
            let h = hulls[o];
            let p = poses[o];
            let centre = vec2<f32>(p.x, p.y);
            // The particle's image nearest the centre, relative to it.
            var r = x - centre;
            if (periodic.x) { r.x = r.x - size.x * round(r.x / size.x); }
            if (periodic.y) { r.y = r.y - size.y * round(r.y / size.y); }
            if (dot(r, r) >= h.extent * h.extent) { continue; }
            let c = cos(p.angle);
            let s = sin(p.angle);
            let local = vec2<f32>(c * r.x + s * r.y, -s * r.x + c * r.y);
            let pen = penetration(h, local);
            let depth = pen.x;
            if (depth <= 0.0) { continue; }
            let n = vec2<f32>(c * pen.y - s * pen.z, s * pen.y + c * pen.z);
            let surface = r + n * depth;
            x = x + n * depth;
            if (periodic.x) { x.x = wrap_periodic(x.x, size.x); }
            if (periodic.y) { x.y = wrap_periodic(x.y, size.y); }
            moved = true;
            let wall = vec2<f32>(p.vx - p.omega * surface.y, p.vy + p.omega * surface.x);
            let into = dot(u - wall, n);
            if (into < 0.0) {
                u = u - n * into;
                let impulse = n * (WATER_DENSITY * vol[j] * into);
                let torque = surface.x * impulse.y - surface.y * impulse.x;
                let w = o * IMPULSE_WORDS;
                add_fixed(w, impulse.x * h.scale);
                add_fixed(w + 2u, impulse.y * h.scale);
                add_fixed(w + 4u, torque * h.scale_torque);
            }
        }
        // The next chunk's marks overwrite these.
        workgroupBarrier();
    }
    if (moved) {
        pos[j] = x;
        vel[j] = u;
    }
}
