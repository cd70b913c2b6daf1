//! Rigid contact: dynamic objects against the domain's walls, against kinematic objects and
//! against each other.
//!
//! The model is the simplest that keeps solids apart. Two objects' exact (convex) shapes are
//! tested by the separating axis theorem, and each shape's extreme point against a wall's side
//! of the domain; an overlap is undone by the shortest push that separates them (a position
//! projection shared by the two bodies in proportion to their inverse effective masses), and
//! the approaching part of their velocities along that normal is removed by an impulse:
//! frictionless and perfectly inelastic. Sweeps over all contacts, in object order, let a body
//! pushed off one contact settle against the next (Gauss–Seidel), until one finds none. Nothing here is
//! random or parallel, so it is the same on every run and every backend that calls it.
//!
//! The water sees the solids through their virtual particles, which push it away, and the
//! time step keeps a body from moving more than a fraction of a smoothing length per step
//! (see [`Object::max_point_accel`]); water that gets into a dynamic object all the same is
//! moved out by [`push_water_out`].

use glam::{DVec2, Vec2};

use super::{Object, WATER_DENSITY};
use crate::scene::{Boundary, Shape};
use crate::solver::Params;
use crate::sph::grid::REACH;
use crate::sph::{AxisWrap, GridGeometry};

/// Most sweeps over all contacts per placement; they stop at the first that finds none. A body
/// pinned between another and a wall needs the most: 32 leave 5e-8 m of a 6 cm overlap (tested).
pub const SWEEPS: usize = 32;

/// The domain's walled sides and periodic seams in world coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Walls {
    /// Lower corner of the domain, m.
    pub lo: DVec2,
    /// Upper corner, m.
    pub hi: DVec2,
    /// Whether each axis has walls at both ends.
    pub walled: [bool; 2],
    /// Whether each axis is periodic: bodies touch across its seam.
    pub periodic: [bool; 2],
}

impl Walls {
    /// The walls and seams of the domain `p` solves in.
    pub fn of(p: &Params) -> Walls {
        Walls {
            lo: p.origin,
            hi: p.origin + p.size.as_dvec2(),
            walled: p.boundary.map(|b| b == Boundary::Wall),
            periodic: p.boundary.map(|b| b == Boundary::Periodic),
        }
    }

    /// The shift that takes a point at `b` to its periodic image nearest `a`.
    fn nearest_image(&self, a: DVec2, b: DVec2) -> DVec2 {
        let size = self.hi - self.lo;
        super::image_shift(b - a, [0, 1].map(|k| if self.periodic[k] { size[k] } else { 0.0 }))
    }
}

/// One side of a contact: where it is, how it moves and how hard it is to move.
#[derive(Debug, Clone, Copy)]
struct Side {
    position: DVec2,
    angle: f64,
    velocity: DVec2,
    angular_velocity: f64,
    inv_mass: f64,
    inv_inertia: f64,
}

impl Side {
    /// A wall: still and immovable.
    const WALL: Side = Side {
        position: DVec2::ZERO,
        angle: 0.0,
        velocity: DVec2::ZERO,
        angular_velocity: 0.0,
        inv_mass: 0.0,
        inv_inertia: 0.0,
    };

    /// An object: a kinematic one moves but nothing moves it.
    fn of(o: &Object) -> Side {
        let (inv_mass, inv_inertia) = o.body().map_or((0.0, 0.0), |b| (1.0 / b.mass, 1.0 / b.inertia));
        let m = &o.motion;
        Side {
            position: m.position,
            angle: m.angle,
            velocity: m.velocity,
            angular_velocity: m.angular_velocity,
            inv_mass,
            inv_inertia,
        }
    }

    /// Writes a dynamic side back into its object (a kinematic one is left to the bit).
    fn store(&self, o: &mut Object) {
        if o.body().is_some() {
            let m = &mut o.motion;
            (m.position, m.angle, m.velocity, m.angular_velocity) =
                (self.position, self.angle, self.velocity, self.angular_velocity);
        }
    }

    /// Moves this side by `amount` along `n` at the lever arm `r`: its pose where `positional`
    /// (a projection), else its velocity (an impulse), each per unit of effective mass.
    fn shift(&mut self, r: DVec2, n: DVec2, amount: f64, positional: bool) {
        let (linear, angular) = (n * amount * self.inv_mass, r.perp_dot(n) * amount * self.inv_inertia);
        if positional {
            self.position += linear;
            self.angle += angular;
        } else {
            self.velocity += linear;
            self.angular_velocity += angular;
        }
    }
}

/// Pushes `a` out of `b` along `n` by `depth` at the world point `p`, and removes their
/// approaching velocity along `n` there.
fn push(a: &mut Side, b: &mut Side, p: DVec2, n: DVec2, depth: f64) {
    let (ra, rb) = (p - a.position, p - b.position);
    let k = a.inv_mass + b.inv_mass + a.inv_inertia * ra.perp_dot(n).powi(2) + b.inv_inertia * rb.perp_dot(n).powi(2);
    if k <= 0.0 {
        return;
    }
    let approach = (a.velocity + a.angular_velocity * ra.perp() - b.velocity - b.angular_velocity * rb.perp()).dot(n);
    a.shift(ra, n, depth / k, true);
    b.shift(rb, n, -depth / k, true);
    if approach < 0.0 {
        a.shift(ra, n, -approach / k, false);
        b.shift(rb, n, approach / k, false);
    }
}

/// An object's shape where it is now, in world coordinates.
enum Convex {
    /// Corners, counter-clockwise.
    Polygon(Vec<DVec2>),
    /// Centre and radius.
    Disc(DVec2, f64),
}

impl Convex {
    fn of(o: &Object) -> Convex {
        let (rot, at) = (DVec2::from_angle(o.motion.angle), o.motion.position);
        let corners = match &o.local {
            Shape::Circle { center, radius } => return Convex::Disc(at + rot.rotate(*center), *radius),
            Shape::Polygon(v) => v.clone(),
            rect @ Shape::Rect { .. } => rect.outline(4),
        };
        Convex::Polygon(corners.iter().map(|p| at + rot.rotate(*p)).collect())
    }

    /// The interval the shape covers along the unit `axis`.
    fn project(&self, axis: DVec2) -> (f64, f64) {
        match self {
            Convex::Polygon(v) => v
                .iter()
                .map(|p| p.dot(axis))
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| (lo.min(x), hi.max(x))),
            Convex::Disc(c, r) => (c.dot(axis) - r, c.dot(axis) + r),
        }
    }

    /// The point of the shape farthest along `dir`.
    fn support(&self, dir: DVec2) -> DVec2 {
        match self {
            Convex::Polygon(v) => {
                *v.iter().max_by(|p, q| p.dot(dir).total_cmp(&q.dot(dir))).expect("a polygon has corners")
            }
            Convex::Disc(c, r) => *c + dir.normalize_or_zero() * *r,
        }
    }

    /// The outward normals of its edges (none for a disc).
    fn normals(&self) -> Vec<DVec2> {
        match self {
            Convex::Polygon(v) => {
                v.iter().zip(v.iter().cycle().skip(1)).filter_map(|(a, b)| (*a - *b).perp().try_normalize()).collect()
            }
            Convex::Disc(..) => Vec::new(),
        }
    }
}

/// How `a` overlaps `b`, by the separating axis theorem (exact for convex shapes): the
/// shortest push `(point, depth, n)` that separates them, `a` going along the unit `n` by
/// `depth`, and the point where they touch; `None` where they do not overlap.
fn overlap(a: &Convex, b: &Convex) -> Option<(DVec2, f64, DVec2)> {
    let mut axes: Vec<(DVec2, bool)> = b.normals().into_iter().map(|n| (n, true)).collect();
    axes.extend(a.normals().into_iter().map(|n| (n, false)));
    if let (Convex::Disc(..), Convex::Disc(..)) = (a, b) {
        // Two discs on one centre have no axis of their own.
        axes.push((DVec2::X, false));
    }
    // A disc's own axis: towards the other's nearest corner, or centre.
    for (disc, other, from_b) in [(a, b, false), (b, a, true)] {
        if let Convex::Disc(c, _) = disc {
            let nearest = match other {
                Convex::Polygon(v) => {
                    *v.iter().min_by(|p, q| p.distance_squared(*c).total_cmp(&q.distance_squared(*c))).expect("corners")
                }
                Convex::Disc(o, _) => *o,
            };
            if let Some(n) = (*c - nearest).try_normalize() {
                axes.push((n, from_b));
            }
        }
    }
    let mut best: Option<(f64, DVec2, bool)> = None;
    for (axis, from_b) in axes {
        let ((a0, a1), (b0, b1)) = (a.project(axis), b.project(axis));
        // a pushed up the axis undoes `b1 − a0`, down it `a1 − b0`: the shorter way out.
        let (up, down) = (b1 - a0, a1 - b0);
        let depth = up.min(down);
        if depth <= 0.0 {
            return None;
        }
        if best.is_none_or(|(d, _, _)| depth < d) {
            let n = if up <= down { axis } else { -axis };
            best = Some((depth, n, from_b));
        }
    }
    let (depth, n, from_b) = best?;
    // The corner that reaches in: a's into b's face, or b's into a's.
    let point = if from_b { a.support(-n) } else { b.support(n) };
    Some((point, depth, n))
}

/// How far `o` reaches past the wall on `axis` at its `upper` or lower end:
/// `(point, depth, the wall's inward normal)`.
fn past_wall(o: &Convex, walls: &Walls, axis: usize, upper: bool) -> Option<(DVec2, f64, DVec2)> {
    let mut n = DVec2::ZERO;
    n[axis] = if upper { -1.0 } else { 1.0 };
    let p = o.support(-n);
    let depth = if upper { p[axis] - walls.hi[axis] } else { walls.lo[axis] - p[axis] };
    (depth > 0.0).then_some((p, depth, n))
}

/// Resolves the contacts of the dynamic objects among `objects` with each other object and
/// with the walls, in up to [`SWEEPS`] sweeps, stopping at the first that finds none. Kinematic objects are never moved. Each sweep ends with
/// the walls, which nothing moves: what a body pinned against one leaves unresolved is an
/// overlap with the body pressing it there, never a way through the wall.
pub fn resolve(objects: &mut [Object], walls: &Walls) {
    for _ in 0..SWEEPS {
        let mut touching = false;
        for i in 0..objects.len() {
            for j in i + 1..objects.len() {
                let (head, tail) = objects.split_at_mut(j);
                let (a, b) = (&mut head[i], &mut tail[0]);
                if a.body().is_none() && b.body().is_none() {
                    continue;
                }
                // Two dynamic bodies meet across a periodic seam as their nearest images (a
                // kinematic object has no part across one: its virtual particles there are
                // dropped). `b` is tested at that image and, if pushed, moved back by the period.
                let shift = match (a.body(), b.body()) {
                    (Some(_), Some(_)) => walls.nearest_image(a.motion.position, b.motion.position),
                    _ => DVec2::ZERO,
                };
                if (a.motion.position - b.motion.position - shift).length() > a.extent + b.extent {
                    continue;
                }
                let original = b.motion.position;
                b.motion.position += shift;
                match overlap(&Convex::of(a), &Convex::of(b)) {
                    Some((p, depth, n)) => {
                        touching = true;
                        let (mut sa, mut sb) = (Side::of(a), Side::of(b));
                        push(&mut sa, &mut sb, p, n, depth);
                        sa.store(a);
                        sb.store(b);
                        b.motion.position -= shift;
                    }
                    None => b.motion.position = original,
                }
            }
        }
        for o in objects.iter_mut().filter(|o| o.body().is_some()) {
            for (axis, upper) in [(0, false), (0, true), (1, false), (1, true)] {
                if !walls.walled[axis] {
                    continue;
                }
                if let Some((p, depth, n)) = past_wall(&Convex::of(o), walls, axis, upper) {
                    touching = true;
                    let mut a = Side::of(o);
                    push(&mut a, &mut { Side::WALL }, p, n, depth);
                    a.store(o);
                }
            }
        }
        if !touching {
            break;
        }
    }
}

/// The water a step hands to [`push_water_out`]: particles in the order of the last sort
/// (positions relative to the domain minimum), which have moved less than a cell since.
pub struct Water<'a> {
    /// The grid of the last sort.
    pub geo: &'a GridGeometry,
    /// Its cell starts (empty before the first sort).
    pub start: &'a [u32],
    /// Positions, m.
    pub pos: &'a mut [Vec2],
    /// Velocities, m/s.
    pub vel: &'a mut [Vec2],
    /// Volumes, m³.
    pub vol: &'a [f32],
    /// World position of the domain minimum.
    pub origin: DVec2,
}

/// Moves water out of dynamic objects: each particle inside one goes to the nearest edge, and
/// the part of its velocity into the object (relative to the object's surface there) is
/// removed, the object taking the opposite impulse `ρ V Δu`, so momentum is kept.
///
/// The virtual particles' pressure is a soft barrier as strong as their depth: water that
/// strikes an object faster than `√(2 g depth)` (a reflected bore meeting a box carried the
/// other way) passes it, and once inside, surrounded by virtual particles, feels no net push
/// out. A kinematic object is the paper's, and left so (bit for bit); a dynamic one, which the
/// water must not fill, holds its water out with this hard constraint. Particles are found in
/// the cells the object covers, one cell wider for their motion since the sort, in a fixed
/// order, serially: the same on every run. On a periodic axis the cells searched are at most
/// the axis's, so an object wider than half a periodic domain is searched only about its
/// centre's half.
pub fn push_water_out(objects: &mut [Object], water: Water<'_>) {
    let geo = water.geo;
    if water.start.is_empty() {
        return;
    }
    for o in objects.iter_mut().filter(|o| o.body().is_some()) {
        let centre = (o.motion.position - water.origin).as_vec2();
        let [kx, ky] = geo.cells_within(o.extent as f32).map(|k| k + 1);
        let [cx, cy] = geo.coords(centre);
        // On a periodic axis the block must not wrap onto itself.
        let most = |k: i32, axis: usize| match geo.wrap[axis] {
            AxisWrap::Periodic => k.min((geo.dims[axis] - 2 * REACH - 1) / 2).max(0),
            AxisWrap::Clamp => k,
        };
        let (kx, ky) = (most(kx, 0), most(ky, 1));
        let (cols, rows) = ([cx - kx, cx + kx], [cy - ky, cy + ky]);
        let (to_body, from_body) = (DVec2::from_angle(-o.motion.angle), DVec2::from_angle(o.motion.angle));
        let mut impulses = Vec::new();
        geo.for_each_block_run(cols, rows, water.start, |first, last, shift| {
            for j in first..last {
                // The particle's image nearest the centre, relative to it.
                let r = (water.pos[j] - shift - centre).as_dvec2();
                let Some((depth, n)) = o.local.penetration(to_body.rotate(r)) else { continue };
                let n = from_body.rotate(n);
                let surface = r + n * depth;
                water.pos[j] += (n * depth).as_vec2();
                let size = geo.size;
                for axis in 0..2 {
                    if geo.wrap[axis] == AxisWrap::Periodic {
                        water.pos[j][axis] = water.pos[j][axis].rem_euclid(size[axis]);
                    }
                }
                let wall = o.motion.velocity + o.motion.angular_velocity * surface.perp();
                let into = (water.vel[j].as_dvec2() - wall).dot(n);
                if into < 0.0 {
                    water.vel[j] -= (n * into).as_vec2();
                    impulses.push((n * (WATER_DENSITY * water.vol[j] as f64 * into), surface));
                }
            }
        });
        for (impulse, at) in impulses {
            o.apply_impulse(impulse, o.motion.position + at);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Scene;

    /// Objects of a scene of dynamic boxes 0.4 m square at `poses` `(x, y, angle)`.
    fn boxes(poses: &[(f64, f64, f64)]) -> Vec<Object> {
        let mut text = "[domain]\nmin = [0.0, 0.0]\nmax = [8.0, 1.0]\n[solver]\nspacing = 0.04\n".to_string();
        for &(x, y, angle) in poses {
            text += &format!(
                "[[object]]\nbox = {{ center = [{x}, {y}], size = [0.4, 0.4], angle = {angle} }}\ndynamic = true\nmass = 10.0\n"
            );
        }
        let scene = Scene::from_toml(&text).unwrap();
        scene.seed().unwrap().objects.into_iter().map(Object::new).collect()
    }

    /// The deepest any point of 40 per edge of `a`'s square reaches into `b`'s.
    fn overlap(a: &Object, b: &Object) -> f64 {
        let corners = a.local.outline(4);
        let rot = DVec2::from_angle(a.motion.angle);
        let mut deepest = 0.0f64;
        for k in 0..4 {
            let (c, d) = (corners[k], corners[(k + 1) % 4]);
            for s in 0..=40 {
                let p = a.motion.position + rot.rotate(c + (d - c) * (s as f64 / 40.0));
                let q = DVec2::from_angle(-b.motion.angle).rotate(p - b.motion.position);
                deepest = deepest.max(b.local.penetration(q).map_or(0.0, |(d, _)| d));
            }
        }
        deepest
    }

    /// How far any corner of `o` is past the walls.
    fn past(o: &Object, walls: &Walls) -> f64 {
        let c = Convex::of(o);
        [(0, false), (0, true), (1, false), (1, true)]
            .iter()
            .filter_map(|&(axis, upper)| past_wall(&c, walls, axis, upper).map(|(_, d, _)| d))
            .fold(0.0, f64::max)
    }

    /// Boxes that overlap (faces nearly parallel, whose corners a test of corners alone
    /// misses; a corner in a face; one also through a wall) are pushed apart and off the walls.
    #[test]
    fn overlapping_boxes_are_pushed_apart_and_off_the_walls() {
        let walls = Walls { lo: DVec2::ZERO, hi: DVec2::new(8.0, 1.0), walled: [true, true], periodic: [false, false] };
        for (poses, lower) in [
            ([(3.0, 0.299, -0.0078), (3.0, 0.701, 0.0102)], 0.0),
            ([(3.0, 0.3, 0.0), (3.1, 0.65, 0.3)], 0.0),
            ([(3.0, 0.3, 0.1), (3.35, 0.3, -0.2)], 0.1),
        ] {
            let mut objects = boxes(&poses);
            objects[0].motion.position.y -= lower;
            let deepest = |o: &[Object]| overlap(&o[0], &o[1]).max(overlap(&o[1], &o[0]));
            let before = (deepest(&objects), past(&objects[0], &walls));
            resolve(&mut objects, &walls);
            let after = (deepest(&objects), past(&objects[0], &walls).max(past(&objects[1], &walls)));
            println!(
                "{poses:?}: overlap and past a wall {:.2e} {:.2e} → {:.2e} {:.2e} m",
                before.0, before.1, after.0, after.1
            );
            assert!(before.0 > 1e-3, "the case does not overlap: {before:?}");
            assert!(after.0 < 1e-6 && after.1 < 1e-6, "still {after:?} m deep after the contacts");
        }
    }

    /// A hexagon (every corner counts) and a disc that overlap, the disc also through a wall,
    /// are separated and pushed off it; the separating axis test then finds no overlap, and
    /// finds the hexagon's true extent (its corner 0.3 m out, not a sub-polygon's).
    #[test]
    fn a_hexagon_and_a_disc_are_pushed_apart_and_off_the_wall() {
        let hexagon: Vec<String> = (0..6)
            .map(|k| DVec2::from_angle(k as f64 * std::f64::consts::FRAC_PI_3) * 0.3 + DVec2::new(3.0, 0.55))
            .map(|p| format!("[{}, {}]", p.x, p.y))
            .collect();
        let text = format!(
            "[domain]\nmin = [0.0, 0.0]\nmax = [8.0, 1.0]\n[solver]\nspacing = 0.04\n\
             [[object]]\npolygon = [{}]\ndynamic = true\nmass = 10.0\n\
             [[object]]\ncircle = {{ center = [3.1, 0.85], radius = 0.15 }}\ndynamic = true\nmass = 5.0\n",
            hexagon.join(", ")
        );
        let scene = Scene::from_toml(&text).unwrap();
        let mut objects: Vec<Object> = scene.seed().unwrap().objects.into_iter().map(Object::new).collect();
        objects[1].motion.position.y = 0.9;
        let walls = Walls { lo: DVec2::ZERO, hi: DVec2::new(8.0, 1.0), walled: [true, true], periodic: [false, false] };
        let (a, b) = (Convex::of(&objects[0]), Convex::of(&objects[1]));
        assert!((a.project(DVec2::X).1 - 3.3).abs() < 1e-12, "the hexagon's corner: {:?}", a.project(DVec2::X));
        let before = super::overlap(&a, &b).map(|(_, d, _)| d);
        assert!(before.is_some_and(|d| d > 0.01) && past(&objects[1], &walls) > 0.04, "{before:?}");
        resolve(&mut objects, &walls);
        let after = super::overlap(&Convex::of(&objects[0]), &Convex::of(&objects[1])).map(|(_, d, _)| d);
        println!("overlap {before:?} → {after:?}; past the wall {:.2e} m", past(&objects[1], &walls));
        assert!(after.is_none_or(|d| d < 1e-6), "still overlapping by {after:?}");
        assert!(past(&objects[1], &walls) < 1e-9 && past(&objects[0], &walls) < 1e-9);
    }

    /// Boxes overlapping across a periodic seam (one at each end of the axis) are pushed apart
    /// across it, each moved out through its own end; the same boxes in a domain without seams
    /// (open at both ends), far apart there, are left alone.
    #[test]
    fn boxes_touch_across_a_periodic_seam() {
        let periodic =
            Walls { lo: DVec2::ZERO, hi: DVec2::new(8.0, 1.0), walled: [false, true], periodic: [true, false] };
        let mut objects = boxes(&[(1.0, 0.5, 0.0), (7.0, 0.5, 0.0)]);
        (objects[0].motion.position.x, objects[1].motion.position.x) = (0.1, 7.8);
        let mut open = objects.clone();
        // 0.1 m into each other across x = 0 (the second's image sits at -0.2).
        let image = |o: &[Object]| {
            let mut b = o[1].clone();
            b.motion.position.x -= 8.0;
            overlap(&o[0], &b).max(overlap(&b, &o[0]))
        };
        let before = image(&objects);
        resolve(&mut objects, &periodic);
        let (a, b) = (objects[0].motion.position.x, objects[1].motion.position.x);
        println!("across the seam: overlap {before:.2e} → {:.2e} m, at {a:.6} and {b:.6}", image(&objects));
        assert!(before > 0.05 && image(&objects) < 1e-6, "still {} m deep across the seam", image(&objects));
        assert!(a > 0.1 && b < 7.8, "each is pushed out through its own end: {a} {b}");
        let before = open.iter().map(|o| o.motion).collect::<Vec<_>>();
        resolve(&mut open, &Walls { periodic: [false, false], ..periodic });
        assert_eq!(open.iter().map(|o| o.motion).collect::<Vec<_>>(), before, "no seam, no contact");
    }

    /// Two discs on one centre, which have no axis of their own, are still pushed apart.
    #[test]
    fn discs_on_one_centre_are_pushed_apart() {
        let text = "[domain]\nmin = [0.0, 0.0]\nmax = [8.0, 1.0]\n[solver]\nspacing = 0.04\n\
                    [[object]]\ncircle = { center = [3.0, 0.5], radius = 0.1 }\ndynamic = true\nmass = 1.0\n\
                    [[object]]\ncircle = { center = [3.0, 0.5], radius = 0.1 }\ndynamic = true\nmass = 1.0\n";
        let scene = Scene::from_toml(text).unwrap();
        let mut objects: Vec<Object> = scene.seed().unwrap().objects.into_iter().map(Object::new).collect();
        let walls = Walls { lo: DVec2::ZERO, hi: DVec2::new(8.0, 1.0), walled: [true, true], periodic: [false, false] };
        resolve(&mut objects, &walls);
        let apart = objects[0].motion.position.distance(objects[1].motion.position);
        assert!((apart - 0.2).abs() < 1e-9, "centres {apart} m apart");
    }
}
