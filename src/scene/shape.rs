//! Shapes of water bodies and objects: what the scene keys `rect`, `box`, `circle` and
//! `polygon` describe, in world coordinates.

use glam::DVec2;
use serde::{Deserialize, Serialize};

/// `rect = { min = [x, y], max = [x, y] }`: an axis-aligned rectangle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RectKeys {
    /// Lower-left corner, m.
    pub min: [f64; 2],
    /// Upper-right corner, m.
    pub max: [f64; 2],
}

/// `box = { center = [x, y], size = [w, h], angle = 0.3 }`: a rectangle rotated by `angle`
/// radians (counter-clockwise) about its centre.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxKeys {
    /// Centre, m.
    pub center: [f64; 2],
    /// Full width and height before rotation, m.
    pub size: [f64; 2],
    /// Rotation, radians counter-clockwise.
    #[serde(default)]
    pub angle: f64,
}

/// `circle = { center = [x, y], radius = r }`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CircleKeys {
    /// Centre, m.
    pub center: [f64; 2],
    /// Radius, m.
    pub radius: f64,
}

/// A validated shape.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// Axis-aligned rectangle `[min, max]`.
    Rect {
        /// Lower-left corner.
        min: DVec2,
        /// Upper-right corner.
        max: DVec2,
    },
    /// Disc.
    Circle {
        /// Centre.
        center: DVec2,
        /// Radius.
        radius: f64,
    },
    /// Simple polygon (convex where an object needs it), counter-clockwise.
    Polygon(Vec<DVec2>),
}

/// Why a shape is not acceptable; the caller adds the key.
pub type ShapeProblem = String;

impl Shape {
    /// Builds the one shape given among the four optional keys.
    pub fn from_keys(
        rect: Option<&RectKeys>,
        rotated: Option<&BoxKeys>,
        circle: Option<&CircleKeys>,
        polygon: Option<&Vec<[f64; 2]>>,
    ) -> Result<Shape, (&'static str, ShapeProblem)> {
        let given = rect.is_some() as u8 + rotated.is_some() as u8 + circle.is_some() as u8 + polygon.is_some() as u8;
        if given != 1 {
            return Err(("", format!("give exactly one of `rect`, `box`, `circle`, `polygon` (got {given})")));
        }
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if let Some(r) = rect {
            if !finite(&r.min) || !finite(&r.max) {
                return Err(("rect", "coordinates must be finite".into()));
            }
            if r.max[0] <= r.min[0] || r.max[1] <= r.min[1] {
                return Err(("rect", format!("max {:?} must exceed min {:?} on both axes", r.max, r.min)));
            }
            return Ok(Shape::Rect { min: r.min.into(), max: r.max.into() });
        }
        if let Some(b) = rotated {
            if !finite(&b.center) || !finite(&b.size) || !b.angle.is_finite() {
                return Err(("box", "center, size and angle must be finite".into()));
            }
            if b.size[0] <= 0.0 || b.size[1] <= 0.0 {
                return Err(("box.size", format!("must be positive, got {:?}", b.size)));
            }
            let c = DVec2::from(b.center);
            let half = DVec2::from(b.size) * 0.5;
            let rot = DVec2::from_angle(b.angle);
            let corners = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
                .map(|(sx, sy)| c + rot.rotate(DVec2::new(sx * half.x, sy * half.y)));
            return Ok(Shape::Polygon(corners.to_vec()));
        }
        if let Some(c) = circle {
            if !finite(&c.center) || !c.radius.is_finite() || c.radius <= 0.0 {
                return Err(("circle", format!("needs a finite centre and a positive radius, got {c:?}")));
            }
            return Ok(Shape::Circle { center: c.center.into(), radius: c.radius });
        }
        let pts = polygon.expect("one shape key is present");
        if pts.len() < 3 {
            return Err(("polygon", format!("needs at least 3 vertices, got {}", pts.len())));
        }
        if !pts.iter().all(|p| finite(p)) {
            return Err(("polygon", "vertices must be finite".into()));
        }
        let mut v: Vec<DVec2> = pts.iter().map(|&p| p.into()).collect();
        let area = signed_area(&v);
        if area.abs() <= f64::EPSILON * bbox_of(&v).1.length_squared().max(1e-300) {
            return Err(("polygon", "has zero area".into()));
        }
        if area < 0.0 {
            v.reverse();
        }
        Ok(Shape::Polygon(v))
    }

    /// Whether `p` is inside (boundary included for rectangles and discs).
    pub fn contains(&self, p: DVec2) -> bool {
        match self {
            Shape::Rect { min, max } => p.x >= min.x && p.x <= max.x && p.y >= min.y && p.y <= max.y,
            Shape::Circle { center, radius } => (p - *center).length_squared() <= radius * radius,
            Shape::Polygon(v) => polygon_contains(v, p),
        }
    }

    /// The points of the line at height `y` inside the shape, to be asked of many points of
    /// that line: what seeding asks of a lattice's rows. A polygon's crossings with the line
    /// are found once (O(vertices)) and each point then costs a binary search, so seeding a
    /// polygon costs its vertices times its rows plus its sites, not vertices times sites.
    /// Point for point the same answer as [`Shape::contains`].
    pub fn row(&self, y: f64) -> Row<'_> {
        match self {
            Shape::Polygon(v) => {
                let mut crossings: Vec<f64> = v
                    .iter()
                    .zip(v.iter().cycle().skip(1))
                    .filter(|(a, b)| (a.y > y) != (b.y > y))
                    .map(|(a, b)| crossing(*a, *b, y))
                    .collect();
                crossings.sort_by(f64::total_cmp);
                Row::Crossings(crossings)
            }
            shape => Row::Direct(shape, y),
        }
    }

    /// The length of the boundary, m.
    pub fn perimeter(&self) -> f64 {
        match self {
            Shape::Rect { min, max } => 2.0 * (*max - *min).element_sum(),
            Shape::Circle { radius, .. } => std::f64::consts::TAU * radius,
            Shape::Polygon(v) => v.iter().zip(v.iter().cycle().skip(1)).map(|(a, b)| a.distance(*b)).sum(),
        }
    }

    /// At most how many sites of any lattice of cells `step` lie inside. Each site inside
    /// owns the cell centred on it, which lies wholly inside (the area counts those) or is
    /// crossed by the boundary; a straight edge crosses at most `(|dx| + |dy|) / s + 2` cells,
    /// at most `√2 · length / s + 2`, and a circle `8r / s + 4`, under `√2` of its perimeter
    /// plus four. Holds for any shape whose boundary does not cross itself; what the daemon
    /// reserves a body's particles by before it is seeded (a polygon that crosses itself
    /// may seed more, which is then reserved after).
    pub fn max_sites(&self, step: DVec2) -> f64 {
        let vertices = match self {
            Shape::Rect { .. } => 4,
            Shape::Circle { .. } => 0,
            Shape::Polygon(v) => v.len(),
        };
        let boundary = std::f64::consts::SQRT_2 * self.perimeter() / step.min_element() + 2.0 * vertices as f64 + 4.0;
        self.area() / step.element_product() + boundary
    }

    /// Bounding box `(min, max)`.
    pub fn bbox(&self) -> (DVec2, DVec2) {
        match self {
            Shape::Rect { min, max } => (*min, *max),
            Shape::Circle { center, radius } => (*center - *radius, *center + *radius),
            Shape::Polygon(v) => bbox_of(v),
        }
    }

    /// Area, m².
    pub fn area(&self) -> f64 {
        match self {
            Shape::Rect { min, max } => (*max - *min).element_product(),
            Shape::Circle { radius, .. } => std::f64::consts::PI * radius * radius,
            Shape::Polygon(v) => signed_area(v).abs(),
        }
    }

    /// Area centroid: the reference point an object's pose moves.
    pub fn centroid(&self) -> DVec2 {
        match self {
            Shape::Rect { min, max } => (*min + *max) * 0.5,
            Shape::Circle { center, .. } => *center,
            Shape::Polygon(v) => {
                let a = signed_area(v);
                let mut c = DVec2::ZERO;
                for (p, q) in v.iter().zip(v.iter().cycle().skip(1)) {
                    c += (*p + *q) * p.perp_dot(*q);
                }
                c / (6.0 * a)
            }
        }
    }

    /// `∫ |x − c|² dA / A` about the centroid `c`, m²: a uniform lamina of mass `m` has the
    /// moment of inertia `m` times this.
    pub fn gyration_squared(&self) -> f64 {
        match self {
            Shape::Rect { min, max } => (*max - *min).length_squared() / 12.0,
            Shape::Circle { radius, .. } => 0.5 * radius * radius,
            Shape::Polygon(v) => {
                // The polar second moment about the centroid, by triangles from it.
                let c = self.centroid();
                let mut moment = 0.0;
                for (p, q) in v.iter().zip(v.iter().cycle().skip(1)) {
                    let (p, q) = (*p - c, *q - c);
                    moment += p.perp_dot(q) * (p.length_squared() + p.dot(q) + q.length_squared());
                }
                moment / 12.0 / signed_area(v)
            }
        }
    }

    /// The shape moved by `d`.
    pub fn translated(&self, d: DVec2) -> Shape {
        match self {
            Shape::Rect { min, max } => Shape::Rect { min: *min + d, max: *max + d },
            Shape::Circle { center, radius } => Shape::Circle { center: *center + d, radius: *radius },
            Shape::Polygon(v) => Shape::Polygon(v.iter().map(|p| *p + d).collect()),
        }
    }

    /// How deep `p` lies inside a convex shape and the outward normal of the nearest edge
    /// there, `(depth, normal)`; `None` outside. What rigid contact pushes a point out along.
    pub fn penetration(&self, p: DVec2) -> Option<(f64, DVec2)> {
        let deepest_edge = |edges: &mut dyn Iterator<Item = (DVec2, DVec2)>| {
            // Inside a convex polygon every edge's signed distance is negative; the largest
            // is the nearest edge.
            let mut best = (f64::NEG_INFINITY, DVec2::ZERO);
            for (a, b) in edges {
                // (A repeated corner makes an edge of no length, and no side.)
                let Some(n) = (a - b).perp().try_normalize() else { continue };
                let d = (p - a).dot(n);
                if d >= 0.0 {
                    return None;
                }
                if d > best.0 {
                    best = (d, n);
                }
            }
            Some((-best.0, best.1))
        };
        match self {
            Shape::Rect { min, max } => {
                let v = [*min, DVec2::new(max.x, min.y), *max, DVec2::new(min.x, max.y)];
                deepest_edge(&mut v.iter().zip(v.iter().cycle().skip(1)).map(|(a, b)| (*a, *b)))
            }
            Shape::Circle { center, radius } => {
                let r = p - *center;
                let d = radius - r.length();
                (d > 0.0).then(|| (d, r.try_normalize().unwrap_or(DVec2::X)))
            }
            Shape::Polygon(v) => deepest_edge(&mut v.iter().zip(v.iter().cycle().skip(1)).map(|(a, b)| (*a, *b))),
        }
    }

    /// The boundary, counter-clockwise, as at most `segments` vertices (a disc as a regular
    /// polygon of `segments`; a polygon with more vertices keeps every k-th): what a renderer
    /// draws.
    pub fn outline(&self, segments: usize) -> Vec<DVec2> {
        let segments = segments.max(3);
        match self {
            Shape::Rect { min, max } => vec![*min, DVec2::new(max.x, min.y), *max, DVec2::new(min.x, max.y)],
            Shape::Circle { center, radius } => (0..segments)
                .map(|k| *center + *radius * DVec2::from_angle(std::f64::consts::TAU * k as f64 / segments as f64))
                .collect(),
            Shape::Polygon(v) => {
                let step = v.len().div_ceil(segments);
                v.iter().step_by(step).copied().collect()
            }
        }
    }

    /// Whether the shape is convex (rectangles, discs and rotated boxes always are).
    pub fn is_convex(&self) -> bool {
        match self {
            Shape::Polygon(v) => {
                let n = v.len();
                (0..n).all(|i| {
                    let (a, b, c) = (v[i], v[(i + 1) % n], v[(i + 2) % n]);
                    (b - a).perp_dot(c - b) >= 0.0
                })
            }
            _ => true,
        }
    }
}

fn signed_area(v: &[DVec2]) -> f64 {
    v.iter().zip(v.iter().cycle().skip(1)).map(|(p, q)| p.perp_dot(*q)).sum::<f64>() * 0.5
}

fn bbox_of(v: &[DVec2]) -> (DVec2, DVec2) {
    v.iter()
        .fold((DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY)), |(lo, hi), p| (lo.min(*p), hi.max(*p)))
}

/// Even-odd rule by ray casting: works for any simple polygon.
/// Where the edge `a`–`b` crosses the line at height `y` (which it crosses).
fn crossing(a: DVec2, b: DVec2, y: f64) -> f64 {
    a.x + (y - a.y) / (b.y - a.y) * (b.x - a.x)
}

/// Even-odd rule: inside when a ray to +x crosses the boundary an odd number of times.
fn polygon_contains(v: &[DVec2], p: DVec2) -> bool {
    let mut inside = false;
    for (a, b) in v.iter().zip(v.iter().cycle().skip(1)) {
        if (a.y > p.y) != (b.y > p.y) && p.x < crossing(*a, *b, p.y) {
            inside = !inside;
        }
    }
    inside
}

/// One line of a shape, from [`Shape::row`].
#[derive(Debug, Clone)]
pub enum Row<'a> {
    /// A rectangle or disc, asked point by point (each costs O(1)).
    Direct(&'a Shape, f64),
    /// A polygon's crossings with the line, sorted.
    Crossings(Vec<f64>),
}

impl Row<'_> {
    /// Whether the point at `x` of this line is inside.
    pub fn contains(&self, x: f64) -> bool {
        match self {
            Row::Direct(shape, y) => shape.contains(DVec2::new(x, *y)),
            // The crossings right of x, as `polygon_contains` counts them.
            Row::Crossings(c) => (c.len() - c.partition_point(|&cx| cx <= x)) % 2 == 1,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_laminas_gyration_and_a_points_penetration_are_those_of_its_shape() {
        let rect = Shape::Rect { min: DVec2::new(1.0, 2.0), max: DVec2::new(1.3, 2.2) };
        let as_polygon = Shape::Polygon(rect.outline(4));
        let box_inertia = (0.3f64 * 0.3 + 0.2 * 0.2) / 12.0;
        assert!((rect.gyration_squared() - box_inertia).abs() < 1e-15);
        assert!((as_polygon.gyration_squared() - box_inertia).abs() < 1e-14, "{}", as_polygon.gyration_squared());
        let disc = Shape::Circle { center: DVec2::new(5.0, 5.0), radius: 0.4 };
        assert!((disc.gyration_squared() - 0.08).abs() < 1e-16, "{}", disc.gyration_squared());
        // 0.05 inside the bottom edge; outside; on the edge does not count.
        for shape in [&rect, &as_polygon] {
            let (depth, normal) = shape.penetration(DVec2::new(1.1, 2.05)).unwrap();
            assert!((depth - 0.05).abs() < 1e-12 && normal.abs_diff_eq(DVec2::NEG_Y, 1e-12), "{depth} {normal}");
            assert_eq!(shape.penetration(DVec2::new(1.1, 1.99)), None);
            assert_eq!(shape.penetration(DVec2::new(1.0, 2.1)), None);
        }
        let (depth, normal) = disc.penetration(DVec2::new(5.3, 5.0)).unwrap();
        assert!((depth - 0.1).abs() < 1e-12 && normal == DVec2::X);
        assert_eq!(disc.translated(DVec2::new(-5.0, -5.0)).penetration(DVec2::new(0.5, 0.0)), None);
    }

    #[test]
    fn rotated_box_contains_its_centre_and_not_its_unrotated_corner() {
        let b = BoxKeys { center: [1.0, 1.0], size: [2.0, 0.2], angle: std::f64::consts::FRAC_PI_2 };
        let s = Shape::from_keys(None, Some(&b), None, None).unwrap();
        assert!(s.contains(DVec2::new(1.0, 1.0)));
        assert!(s.contains(DVec2::new(1.0, 1.9)));
        assert!(!s.contains(DVec2::new(1.9, 1.0)));
        assert!(s.is_convex());
        assert!((s.centroid() - DVec2::new(1.0, 1.0)).length() < 1e-12);
    }

    #[test]
    fn clockwise_polygons_are_reoriented_and_concave_ones_detected() {
        let cw = vec![[0.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, 0.0]];
        let s = Shape::from_keys(None, None, None, Some(&cw)).unwrap();
        assert!(s.is_convex());
        let l = vec![[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [1.0, 1.0], [1.0, 2.0], [0.0, 2.0]];
        let s = Shape::from_keys(None, None, None, Some(&l)).unwrap();
        assert!(!s.is_convex());
        assert!(s.contains(DVec2::new(0.5, 1.5)) && !s.contains(DVec2::new(1.5, 1.5)));
    }

    #[test]
    fn shape_keys_are_exclusive_and_checked() {
        let r = RectKeys { min: [0.0, 0.0], max: [1.0, 1.0] };
        let c = CircleKeys { center: [0.0, 0.0], radius: 1.0 };
        assert!(Shape::from_keys(Some(&r), None, Some(&c), None).is_err());
        assert!(Shape::from_keys(None, None, None, None).is_err());
        let bad = RectKeys { min: [0.0, 0.0], max: [f64::NAN, 1.0] };
        assert_eq!(Shape::from_keys(Some(&bad), None, None, None).unwrap_err().0, "rect");
        let line = vec![[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]];
        assert!(Shape::from_keys(None, None, None, Some(&line)).is_err());
    }

    proptest::proptest! {
        /// Seeding asks rows; everything else asks points: the two must agree everywhere,
        /// on vertices and edges too (points on the lattice of the vertices).
        #[test]
        fn a_row_answers_as_contains(
            v in proptest::collection::vec((0i32..8, 0i32..8), 3..12),
            points in proptest::collection::vec((0i32..16, 0i32..16), 1..64),
        ) {
            let v: Vec<[f64; 2]> = v.iter().map(|&(x, y)| [x as f64, y as f64]).collect();
            let Ok(shape) = Shape::from_keys(None, None, None, Some(&v)) else { return Ok(()) };
            for (x, y) in points {
                let p = DVec2::new(x as f64 * 0.5, y as f64 * 0.5);
                proptest::prop_assert_eq!(shape.row(p.y).contains(p.x), shape.contains(p), "{:?}", p);
            }
        }

        #[test]
        fn max_sites_bounds_the_sites_inside(
            radii in proptest::collection::vec(0.05f64..2.0, 3..10),
            step in 0.05f64..1.0,
        ) {
            // Star-shaped about (2, 2), so simple.
            let n = radii.len() as f64;
            let v: Vec<[f64; 2]> = radii.iter().enumerate().map(|(k, r)| {
                let a = std::f64::consts::TAU * k as f64 / n;
                [2.0 + r * a.cos(), 2.0 + r * a.sin()]
            }).collect();
            let Ok(shape) = Shape::from_keys(None, None, None, Some(&v)) else { return Ok(()) };
            let n = (4.0 / step).ceil() as i64 + 1;
            let inside = (0..n).flat_map(|j| (0..n).map(move |i| (i, j)))
                .filter(|&(i, j)| shape.contains(DVec2::new(i as f64 * step, j as f64 * step)))
                .count();
            proptest::prop_assert!(inside as f64 <= shape.max_sites(DVec2::splat(step)), "{inside} sites");
        }
    }
}
