//! Seeding: water bodies become particles on the domain lattice with calibrated volumes,
//! objects become sets of virtual particles.

use std::collections::HashSet;
use std::ops::Range;
use std::sync::atomic::{AtomicBool, Ordering};

use glam::{DVec2, Vec2};

use super::{invalid, Body, Boundary, Scene, SceneError, Shape};
use crate::sph::{lattice_sum, Ends, KernelSet, Lattice, Particles};

/// The state a solver starts from: a scene's initial particles, or a running solver's
/// [`snapshot`](crate::solver::Solver::snapshot) to resume from after the scene was edited.
#[derive(Debug, Clone)]
pub struct Seeding {
    /// Water particles, positions relative to the domain minimum, in body order.
    pub particles: Particles,
    /// Objects with their virtual particles.
    pub objects: Vec<ObjectSeed>,
    /// Simulated time of this state, s (0 for a fresh scene).
    pub time: f64,
    /// Volume already lost through open boundaries, m³.
    pub outflow_volume: f64,
}

impl Seeding {
    /// Particles this state holds against `solver.max_particles`: water and the objects'
    /// virtual particles.
    pub fn present(&self) -> usize {
        self.particles.len() + self.objects.iter().map(|o| o.points.len()).sum::<usize>()
    }
}

/// An object ready for the solver: virtual particles in its own frame plus its initial motion.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectSeed {
    /// World position of the centroid, m.
    pub position: DVec2,
    /// Orientation, radians (the shape as given has angle 0).
    pub angle: f64,
    /// Velocity of the centroid, m/s.
    pub velocity: DVec2,
    /// Angular velocity, rad/s.
    pub angular_velocity: f64,
    /// Virtual particle positions relative to the centroid at angle 0, m.
    pub points: Vec<Vec2>,
    /// Volume of each virtual particle, m³: a lattice of them reads `depth`.
    pub volume: f32,
    /// The water depth the object stands for, m.
    pub depth: f32,
    /// The shape, in world coordinates at angle 0.
    pub shape: Shape,
    /// Mass, inertia and damping of a dynamic object; `None`: kinematic.
    pub body: Option<Body>,
}

impl Scene {
    /// The kernels this scene's solver uses.
    pub fn kernels(&self) -> KernelSet {
        KernelSet::new(self.solver.kernel, self.solver.smoothing_length() as f32)
    }

    /// The seeding lattice over the domain, of the scene's `solver.lattice`, meeting the
    /// domain's ends as its boundaries ask (see [`Lattice`]).
    pub fn lattice(&self) -> Lattice {
        let ends = |b: Boundary| match b {
            Boundary::Wall => Ends::Mirror,
            Boundary::Periodic => Ends::Tile,
            Boundary::Open => Ends::Open,
        };
        let ends = [ends(self.domain.boundary_x), ends(self.domain.boundary_y)];
        Lattice::for_domain(self.solver.lattice, self.extent(), self.solver.spacing, ends)
    }

    /// Domain extent, m.
    pub fn extent(&self) -> DVec2 {
        DVec2::from(self.domain.max) - DVec2::from(self.domain.min)
    }

    /// Volume a full particle of a still body of `depth` gets on `lattice` (see
    /// [`Lattice::kernel_sum`]); a site on a wall carries its [`Lattice::weight`] of it.
    pub fn particle_volume(&self, depth: f64, lattice: &Lattice) -> f64 {
        depth / lattice.kernel_sum(&self.kernels())
    }

    /// Seeds water and objects. Validates first; refuses scenes over `solver.max_particles`
    /// (water and virtual particles together) before allocating anything for them.
    pub fn seed(&self) -> Result<Seeding, SceneError> {
        self.validate()?;
        let (particles, _) = self.seed_water(0, 0, &AtomicBool::new(false))?;
        let objects = self.seed_objects(particles.len())?;
        Ok(Seeding { particles, objects, time: 0.0, outflow_volume: 0.0 })
    }

    /// At most how many particles seeding this scene makes, water and virtual, known before
    /// anything is seeded so that the daemon can reserve them first: per body, the sites of its
    /// bounding box (exact for a rectangle) or, for a shape that fills its box poorly,
    /// [`Shape::max_sites`].
    pub fn max_particles_seeded(&self) -> u64 {
        let water = self.water.iter().filter_map(|w| w.shape().ok()).map(|s| self.water_sites(&s));
        let objects = self.object.iter().filter_map(|o| o.shape().ok()).map(|s| object_sites(&s, self.solver.spacing));
        water.chain(objects).sum::<f64>().ceil().min(u64::MAX as f64) as u64
    }

    /// At most how many particles the water body `shape` seeds in this scene.
    pub fn water_sites(&self, shape: &Shape) -> f64 {
        let lattice = self.lattice();
        let origin = DVec2::from(self.domain.min);
        let (lo, hi) = shape.bbox();
        lattice.sites_in_box(lo - origin, hi - origin).min(shape.max_sites(lattice.step))
    }

    /// Particles of every water body of a validated scene, with ids from `first_id` on, and
    /// the id range each body got (in body order). `present` particles already exist, and
    /// count against `solver.max_particles`. Stops with [`SceneError::Cancelled`] at the next
    /// lattice row once `cancel` is set.
    ///
    /// The cost is linear in the sites of the bodies' bounding boxes (plus a polygon's
    /// vertices per row): a site inside several bodies belongs to the first that lists it,
    /// which a set of the sites taken so far answers in O(1), not by asking every earlier body.
    pub fn seed_water(
        &self,
        first_id: u32,
        present: usize,
        cancel: &AtomicBool,
    ) -> Result<(Particles, Vec<Range<u32>>), SceneError> {
        let lattice = self.lattice();
        let (origin, max) = (DVec2::from(self.domain.min), DVec2::from(self.domain.max));
        let limit = self.solver.max_particles;
        let shapes: Vec<Shape> = self.water.iter().map(|w| w.shape().expect("validated")).collect();

        // Upper bound from the bounding boxes: refuses absurd scenes without walking them.
        let cell_area = lattice.step.x * lattice.step.y;
        let bound: f64 = present as f64
            + shapes
                .iter()
                .map(|s| {
                    let (lo, hi) = s.bbox();
                    (hi - lo + lattice.step).element_product() / cell_area
                })
                .sum::<f64>();
        if bound > 4.0 * limit as f64 {
            return Err(SceneError::TooManyParticles { count: bound as u64, limit });
        }

        let mut particles = Particles::default();
        let mut ranges = Vec::with_capacity(shapes.len());
        // Sites of the bodies seeded so far; only kept when a later body could ask.
        let mut taken: HashSet<(u64, u64), rustc_hash::FxBuildHasher> = HashSet::default();
        let bed = self.bed();
        let rest_sum = lattice.kernel_sum(&self.kernels());
        // Dynamic objects displace their water: no site inside one (at the scene's pose) is
        // seeded, so a body at rest starts in a hole of its own shape, as a floating one sits in
        // a lake. (The water in a kinematic object is the paper's: seeded, and pushed out by
        // its virtual particles.)
        let solids: Vec<Shape> = self.object.iter().filter(|o| o.dynamic).filter_map(|o| o.shape().ok()).collect();
        for (k, (body, shape)) in self.water.iter().zip(&shapes).enumerate() {
            // A body of a depth: the same volume at every site, that depth above the local bed.
            // A body filled to a surface: each site's depth is the surface over the bed there.
            let fill = |local: DVec2| match (body.depth, body.surface) {
                (Some(depth), _) => depth,
                (None, Some(surface)) => {
                    let b = bed.as_ref().map_or(0.0, |b| b.elevation(local.as_vec2()) as f64);
                    surface.at(local + origin) - b
                }
                (None, None) => unreachable!("validated: a body has a depth or a surface"),
            };
            let mut wet = 0usize;
            let vel = DVec2::from(body.velocity).as_vec2();
            let (lo, hi) = shape.bbox();
            let (lo, hi) = (lo - origin, hi - origin);
            let first = first_id + particles.len() as u32;
            let (earlier, later) = (k > 0, k + 1 < shapes.len());
            for j in lattice.rows_in(lo.y, hi.y) {
                if cancel.load(Ordering::Relaxed) {
                    return Err(SceneError::Cancelled);
                }
                let row = shape.row(test_point(&lattice, 0, j, lattice.site(0, j), origin, max).y);
                for i in lattice.row_range(j, lo.x, hi.x) {
                    let local = lattice.site(i, j);
                    if !row.contains(test_point(&lattice, i, j, local, origin, max).x) {
                        continue;
                    }
                    // A site inside several bodies belongs to the first that lists it.
                    let first_claim = match (earlier, later) {
                        (_, true) => taken.insert((i, j)),
                        (true, false) => !taken.contains(&(i, j)),
                        (false, false) => true,
                    };
                    if !first_claim || solids.iter().any(|s| s.contains(local + origin)) {
                        continue;
                    }
                    let depth = fill(local);
                    if depth < super::bounds::MIN_DEPTH {
                        continue;
                    }
                    if depth.is_nan() || depth > super::bounds::MAX_DEPTH {
                        let at = local + origin;
                        return Err(invalid(
                            format!("water[{k}].surface"),
                            format!(
                                "lies {depth:e} m above the bed at ({:.3}, {:.3}): deeper than {:e} m",
                                at.x,
                                at.y,
                                super::bounds::MAX_DEPTH
                            ),
                        ));
                    }
                    wet += 1;
                    if (present + particles.len()) as u64 >= limit {
                        return Err(SceneError::TooManyParticles {
                            count: bound.max(limit as f64 + 1.0) as u64,
                            limit,
                        });
                    }
                    let id = first_id + particles.len() as u32;
                    particles.push(local.as_vec2(), vel, (depth / rest_sum * lattice.weight(i, j)) as f32, id);
                }
            }
            if wet == 0 && body.surface.is_some() {
                return Err(invalid(
                    format!("water[{k}].surface"),
                    "lies at or below the bed at every site of the body: it holds no water",
                ));
            }
            ranges.push(first..first_id + particles.len() as u32);
        }
        Ok((particles, ranges))
    }

    /// A body's depth, or for one filled to a surface the depth over `bed` at its shape's
    /// centroid.
    fn nominal_depth(&self, w: &super::WaterBody, bed: Option<&crate::terrain::Bed>) -> f64 {
        match (w.depth, w.surface, w.shape()) {
            (Some(depth), _, _) => depth,
            (None, Some(surface), Ok(shape)) => {
                let c = shape.centroid();
                let local = c - DVec2::from(self.domain.min);
                let b = bed.map_or(0.0, |b| b.elevation(local.as_vec2()) as f64);
                (surface.at(c) - b).max(0.0)
            }
            _ => 0.0,
        }
    }

    /// Virtual particles of every object of a validated scene. `present` particles (water,
    /// and virtual ones of objects already in the world) count against
    /// `solver.max_particles` with them; an object that would pass it is refused before its
    /// points are allocated.
    pub fn seed_objects(&self, present: usize) -> Result<Vec<ObjectSeed>, SceneError> {
        let bed = self.bed();
        let deepest = self.water.iter().map(|w| self.nominal_depth(w, bed.as_ref())).fold(0.0, f64::max);
        let mut used = present as u64;
        self.object
            .iter()
            .enumerate()
            .map(|(i, o)| {
                let shape = o.shape().expect("validated");
                let body = o.body(&format!("object[{i}]"), &shape)?;
                let depth = o.depth.unwrap_or(if deepest > 0.0 { 2.0 * deepest } else { 1.0 });
                let room = self.solver.max_particles.saturating_sub(used);
                let seed =
                    object_seed(self, shape, depth, o.velocity.into(), o.angular_velocity, room).map_err(|count| {
                        SceneError::TooManyVirtualParticles {
                            key: format!("object[{i}]"),
                            count,
                            present: used,
                            limit: self.solver.max_particles,
                        }
                    })?;
                let seed = ObjectSeed { body, ..seed };
                used += seed.points.len() as u64;
                if seed.points.is_empty() {
                    return Err(invalid(
                        format!("object[{i}]"),
                        "is smaller than the particle spacing: it holds no virtual particle",
                    ));
                }
                Ok(seed)
            })
            .collect()
    }
}

/// Where site `(i, j)` of `lattice`, at `local`, is tested against the bodies' shapes, in world
/// coordinates: at the site, except that a site on a far wall is tested a hair inside the wall.
/// A shape's edges are not all inclusive (a polygon's right and top edges are outside it, as
/// [`Shape::row`] counts crossings), and `min + (max − min)` may round past `max`; a body that
/// ends at the wall must hold the wall's sites all the same. (A near wall's site is `0 + min`,
/// which every shape that reaches the wall contains.)
fn test_point(lattice: &Lattice, i: u64, j: u64, local: DVec2, min: DVec2, max: DVec2) -> DVec2 {
    let [far_x, far_y] = lattice.far_wall(i, j);
    let at = |far: bool, l: f64, lo: f64, hi: f64, step: f64| if far { hi - 1e-6 * step } else { l + lo };
    DVec2::new(at(far_x, local.x, min.x, max.x, lattice.step.x), at(far_y, local.y, min.y, max.y, lattice.step.y))
}

/// Virtual particles on a square lattice of the scene's spacing, centred on the centroid
/// (whatever the water's lattice: an object moves through it, so no lattice of the domain's
/// would stay aligned with it, and its water-facing edge is what matters), or
/// `Err(about how many)` if that would be more than `room`. The bound is checked before
/// anything is allocated: from the area first (a shape of more than twice `room` sites' worth,
/// `area / s²`, is refused at once, so a huge shape costs nothing; the sites inside a shape
/// differ from that by its perimeter over `s`), then site by site, so the points never outgrow
/// `room`.
pub fn object_seed(
    scene: &Scene,
    shape: Shape,
    depth: f64,
    velocity: DVec2,
    angular_velocity: f64,
    room: u64,
) -> Result<ObjectSeed, u64> {
    let s = scene.solver.spacing;
    let c = shape.centroid();
    let [(i0, i1), (j0, j1)] = object_box(&shape, s);
    let estimate = shape.area() / (s * s);
    if estimate > 2.0 * room as f64 {
        return Err(estimate.min(u64::MAX as f64) as u64);
    }
    let mut points = Vec::new();
    // A site on the shape's edge belongs to it on every side: tested a hair nearer the centroid
    // (by more than the rounding of coordinates as large as the centroid's), so that rounding
    // (`1.0 + 5 × 0.04` is above 1.2, `1.0 − 5 × 0.04` not below 0.8) cannot keep one edge's
    // row and drop the opposite one, which would leave a symmetric shape lopsided and a still
    // one pushed by a lake at rest.
    let toward = |c: f64, d: f64| c + d - d.signum() * (1e-9 * s + 8.0 * f64::EPSILON * c.abs());
    for j in j0..=j1 {
        let row = shape.row(toward(c.y, j as f64 * s));
        for i in i0..=i1 {
            let d = DVec2::new(i as f64 * s, j as f64 * s);
            if row.contains(toward(c.x, d.x)) {
                if points.len() as u64 >= room {
                    return Err(room + 1);
                }
                points.push(d.as_vec2());
            }
        }
    }
    let volume = (depth / lattice_sum(&scene.kernels(), DVec2::splat(s), 0.0)) as f32;
    let depth = depth as f32;
    Ok(ObjectSeed { position: c, angle: 0.0, velocity, angular_velocity, points, volume, depth, shape, body: None })
}

/// The index ranges (inclusive) of an object's lattice, spacing `s` centred on its
/// centroid, over its bounding box.
fn object_box(shape: &Shape, s: f64) -> [(i64, i64); 2] {
    let c = shape.centroid();
    let (lo, hi) = shape.bbox();
    [
        (((lo.x - c.x) / s).floor() as i64, ((hi.x - c.x) / s).ceil() as i64),
        (((lo.y - c.y) / s).floor() as i64, ((hi.y - c.y) / s).ceil() as i64),
    ]
}

/// At most how many virtual particles the object `shape` seeds at spacing `s`.
fn object_sites(shape: &Shape, s: f64) -> f64 {
    let [(i0, i1), (j0, j1)] = object_box(shape, s);
    ((i1 - i0 + 1) as f64 * (j1 - j0 + 1) as f64).min(shape.max_sites(DVec2::splat(s)))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Virtual particles count against `solver.max_particles` with the water, and a huge
    /// object is refused before its points exist: unbounded, an object over a domain at the
    /// neighbour grid's limit (3 km square at 0.1 m spacing and `H/s = 8`) asks for 9·10⁸
    /// points, 7 GB.
    #[test]
    fn objects_count_against_the_particle_limit_before_allocating() {
        let text = r#"
[domain]
min = [0.0, 0.0]
max = [1.0, 1.0]
[solver]
spacing = 0.1
lattice = "square"
max_particles = 130
[[water]]
rect = { min = [0.0, 0.0], max = [1.0, 1.0] }
depth = 0.5
[[object]]
rect = { min = [0.2, 0.2], max = [0.6, 0.6] }
"#;
        // On the square lattice, so that the counts are plain: 10 × 10 sites.
        let s = Scene::from_toml(text).unwrap();
        let seed = s.seed().unwrap();
        let virtuals: usize = seed.objects.iter().map(|o| o.points.len()).sum();
        // 5 × 5 sites: 0.2 to 0.6 every 0.1 m about the centroid, both edges included.
        assert_eq!((seed.particles.len(), virtuals), (100, 25), "fits: 125 of 130");
        let mut tight = s.clone();
        tight.solver.max_particles = 115;
        match tight.seed() {
            Err(SceneError::TooManyVirtualParticles { key, present: 100, limit: 115, .. }) => {
                assert_eq!(key, "object[0]")
            }
            other => panic!("water and objects together pass the limit: {other:?}"),
        }
        let huge = Scene::from_toml(
            r#"
[domain]
min = [0.0, 0.0]
max = [3000.0, 3000.0]
[solver]
spacing = 0.1
smoothing_ratio = 8.0
[output]
cell = 10.0
[[water]]
rect = { min = [0.0, 0.0], max = [1.0, 1.0] }
depth = 0.5
[[object]]
rect = { min = [0.0, 0.0], max = [3000.0, 3000.0] }
"#,
        )
        .unwrap();
        let e = huge.seed().unwrap_err();
        assert!(matches!(e, SceneError::TooManyVirtualParticles { .. }), "{e}");
        assert!(e.to_string().contains("solver.max_particles"), "{e}");
    }

    /// A thin rotated object fills a small part of its bounding box: the quick refusal goes by
    /// its area, so one that fits is seeded, and one that does not is refused site by site.
    #[test]
    fn a_thin_rotated_object_is_judged_by_its_area_not_its_box() {
        let scene = Scene::from_toml(
            "[domain]\nmin = [0.0, 0.0]\nmax = [20.0, 20.0]\n[solver]\nspacing = 0.04\n[output]\ncell = 0.1\n",
        )
        .unwrap();
        let keys =
            crate::scene::BoxKeys { center: [10.0, 10.0], size: [10.0, 0.1], angle: std::f64::consts::FRAC_PI_4 };
        let shape = || Shape::from_keys(None, Some(&keys), None, None).unwrap();
        // About 250 × 2.5 sites inside, in a box of 180² = 32,000.
        let seed = object_seed(&scene, shape(), 1.0, DVec2::ZERO, 0.0, 1000).unwrap();
        assert!((500..=800).contains(&seed.points.len()), "{} points", seed.points.len());
        let n = seed.points.len() as u64;
        assert_eq!(object_seed(&scene, shape(), 1.0, DVec2::ZERO, 0.0, n).map(|s| s.points.len() as u64), Ok(n));
        assert_eq!(object_seed(&scene, shape(), 1.0, DVec2::ZERO, 0.0, n - 1).map(|_| ()), Err(n));
    }

    #[test]
    fn overlapping_bodies_seed_each_site_once_and_limits_hold() {
        let text = r#"
[domain]
min = [0.0, 0.0]
max = [1.0, 1.0]
[solver]
spacing = 0.1
lattice = "square"
[[water]]
rect = { min = [0.0, 0.0], max = [1.0, 1.0] }
depth = 0.5
[[water]]
circle = { center = [0.5, 0.5], radius = 0.3 }
depth = 2.0
"#;
        let s = Scene::from_toml(text).unwrap();
        let seed = s.seed().unwrap();
        assert_eq!(seed.particles.len(), 100);
        let mut tight = s.clone();
        tight.solver.max_particles = 99;
        assert!(matches!(tight.seed(), Err(SceneError::TooManyParticles { limit: 99, .. })));
        let mut huge = s;
        // 2.5·10⁷ sites, refused from the bounding boxes before any is walked (a finer spacing
        // would already fail validation, for its neighbour grid).
        huge.solver.spacing = 2e-4;
        huge.output.cell = Some(0.1);
        assert!(matches!(huge.seed(), Err(SceneError::TooManyParticles { .. })));
    }

    /// Seeding decides which body a shared site belongs to with a set of the sites taken: the
    /// answer must be the first body that contains it, as asking every earlier body would say;
    /// and what the daemon reserves before seeding must bound what is seeded.
    #[test]
    fn shared_sites_go_to_the_first_body_and_the_bound_holds() {
        let text = r#"
[domain]
min = [0.0, 0.0]
max = [2.0, 2.0]
[solver]
spacing = 0.05
[[water]]
circle = { center = [1.0, 1.0], radius = 0.6 }
depth = 0.1
[[water]]
rect = { min = [0.3, 0.3], max = [1.2, 1.1] }
depth = 0.2
[[water]]
polygon = [[0.0, 0.0], [2.0, 0.2], [1.0, 1.9], [0.9, 0.8]]
depth = 0.3
[[water]]
box = { center = [1.0, 1.0], size = [1.5, 0.2], angle = 0.7 }
depth = 0.4
[[object]]
circle = { center = [1.5, 1.5], radius = 0.2 }
"#;
        for kind in crate::sph::LatticeKind::ALL {
            let mut scene = Scene::from_toml(text).unwrap();
            scene.solver.lattice = kind;
            let seeding = scene.seed().unwrap();
            let shapes: Vec<Shape> = scene.water.iter().map(|w| w.shape().unwrap()).collect();
            let (lattice, origin) = (scene.lattice(), DVec2::from(scene.domain.min));
            let mut want = Vec::new();
            for (k, shape) in shapes.iter().enumerate() {
                for j in 0..lattice.rows {
                    for i in 0..lattice.row_sites(j) {
                        let p = lattice.site(i, j) + origin;
                        if shape.contains(p) && !shapes[..k].iter().any(|s| s.contains(p)) {
                            let share = lattice.weight(i, j);
                            let vol = (scene.particle_volume(scene.water[k].depth.unwrap(), &lattice) * share) as f32;
                            want.push((vol, lattice.site(i, j).as_vec2()));
                        }
                    }
                }
            }
            let got: Vec<(f32, Vec2)> =
                (0..seeding.particles.len()).map(|n| (seeding.particles.vol[n], seeding.particles.pos[n])).collect();
            assert_eq!(got, want, "{kind} lattice");
            assert!(seeding.present() as u64 <= scene.max_particles_seeded(), "{kind}: {} seeded", seeding.present());
        }
        for p in crate::scene::PRESETS {
            for lattice in crate::sph::LatticeKind::ALL {
                let mut scene = p.scene().unwrap();
                scene.solver.lattice = lattice;
                let (seeded, bound) = (scene.seed().unwrap().present() as u64, scene.max_particles_seeded());
                assert!(
                    seeded <= bound && bound as f64 <= 1.5 * seeded as f64 + 100.0,
                    "{} on the {lattice} lattice: {seeded} seeded, bound {bound}",
                    p.name
                );
            }
        }
    }

    /// A body that fills a walled domain holds every site of the hex lattice, the far walls'
    /// included, whatever its kind of shape and wherever the domain lies: a polygon's far edges
    /// are outside it, and `min + (max − min)` rounds past `max` for this domain
    /// (`0.3 − (−0.7) − 0.7 = 0.30000000000000004`).
    #[test]
    fn a_body_filling_a_walled_domain_holds_the_far_walls_sites_on_the_hex_lattice() {
        let domain = "[domain]\nmin = [-0.7, -0.7]\nmax = [0.3, 0.3]\n[solver]\nspacing = 0.02\nlattice = \"hex\"\n";
        let bodies = [
            "rect = { min = [-0.7, -0.7], max = [0.3, 0.3] }",
            "polygon = [[-0.7, -0.7], [0.3, -0.7], [0.3, 0.3], [-0.7, 0.3]]",
            "box = { center = [-0.2, -0.2], size = [1.0, 1.0], angle = 0.0 }",
        ];
        for body in bodies {
            let scene = Scene::from_toml(&format!("{domain}[[water]]\n{body}\ndepth = 0.5\n")).unwrap();
            let lattice = scene.lattice();
            let all: u64 = (0..lattice.rows).map(|j| lattice.row_sites(j)).sum();
            let seeded = scene.seed().unwrap().particles;
            assert_eq!(seeded.len() as u64, all, "{body}");
            let size = scene.extent().as_vec2();
            let far = |a: usize| seeded.pos.iter().filter(|p| p[a] == size[a]).count();
            assert!(far(0) > 10 && far(1) > 10, "{body}: {} sites on the far wall of x, {} of y", far(0), far(1));
        }
    }

    #[test]
    fn a_cancelled_seeding_stops() {
        let scene = Scene::from_toml(
            "[domain]\nmin = [0.0, 0.0]\nmax = [10.0, 10.0]\n[[water]]\nrect = { min = [0.0, 0.0], max = [10.0, 10.0] }\ndepth = 0.1\n",
        )
        .unwrap();
        assert!(matches!(scene.seed_water(0, 0, &AtomicBool::new(true)), Err(SceneError::Cancelled)));
        assert!(scene.seed_water(0, 0, &AtomicBool::new(false)).is_ok());
    }
}
