//! Seeding: water bodies become particles on the domain lattice with calibrated volumes,
//! objects become sets of virtual particles.

use std::ops::Range;

use glam::{DVec2, Vec2};

use super::{invalid, Scene, SceneError, Shape};
use crate::sph::{kernel_sum, KernelSet, Lattice, Particles};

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
}

impl Scene {
    /// The kernels this scene's solver uses.
    pub fn kernels(&self) -> KernelSet {
        KernelSet::new(self.solver.kernel, self.solver.smoothing_length() as f32)
    }

    /// The seeding lattice over the domain.
    pub fn lattice(&self) -> Lattice {
        Lattice::for_domain(self.extent(), self.solver.spacing)
    }

    /// Domain extent, m.
    pub fn extent(&self) -> DVec2 {
        DVec2::from(self.domain.max) - DVec2::from(self.domain.min)
    }

    /// Volume a particle of a still body of `depth` gets on `lattice` (see [`kernel_sum`]).
    pub fn particle_volume(&self, depth: f64, lattice: &Lattice) -> f32 {
        (depth / kernel_sum(&self.kernels(), lattice.step)) as f32
    }

    /// Seeds water and objects. Validates first; refuses scenes over `solver.max_particles`
    /// (water and virtual particles together) before allocating anything for them.
    pub fn seed(&self) -> Result<Seeding, SceneError> {
        self.validate()?;
        let (particles, _) = self.seed_water(0, 0)?;
        let objects = self.seed_objects(particles.len())?;
        Ok(Seeding { particles, objects, time: 0.0, outflow_volume: 0.0 })
    }

    /// Particles of every water body of a validated scene, with ids from `first_id` on, and
    /// the id range each body got (in body order). `present` particles already exist, and
    /// count against `solver.max_particles`.
    pub fn seed_water(&self, first_id: u32, present: usize) -> Result<(Particles, Vec<Range<u32>>), SceneError> {
        let lattice = self.lattice();
        let origin = DVec2::from(self.domain.min);
        let limit = self.solver.max_particles;
        let shapes: Vec<Shape> = self.water.iter().map(|w| water_shape(w).expect("validated")).collect();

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
        for (k, (body, shape)) in self.water.iter().zip(&shapes).enumerate() {
            let vol = self.particle_volume(body.depth, &lattice);
            let vel = DVec2::from(body.velocity).as_vec2();
            let (lo, hi) = shape.bbox();
            let [rx, ry] = lattice.index_box(lo - origin, hi - origin);
            let first = first_id + particles.len() as u32;
            for j in ry {
                for i in rx.clone() {
                    let local = lattice.site(i, j);
                    let world = local + origin;
                    // A site inside several bodies belongs to the first that lists it.
                    if !shape.contains(world) || shapes[..k].iter().any(|s| s.contains(world)) {
                        continue;
                    }
                    if (present + particles.len()) as u64 >= limit {
                        return Err(SceneError::TooManyParticles {
                            count: bound.max(limit as f64 + 1.0) as u64,
                            limit,
                        });
                    }
                    let id = first_id + particles.len() as u32;
                    particles.push(local.as_vec2(), vel, vol, id);
                }
            }
            ranges.push(first..first_id + particles.len() as u32);
        }
        Ok((particles, ranges))
    }

    /// Virtual particles of every object of a validated scene. `present` particles (water,
    /// and virtual ones of objects already in the world) count against
    /// `solver.max_particles` with them; an object that would pass it is refused before its
    /// points are allocated.
    pub fn seed_objects(&self, present: usize) -> Result<Vec<ObjectSeed>, SceneError> {
        let deepest = self.water.iter().map(|w| w.depth).fold(0.0, f64::max);
        let mut used = present as u64;
        self.object
            .iter()
            .enumerate()
            .map(|(i, o)| {
                let shape = o.shape().expect("validated");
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

fn water_shape(w: &super::WaterBody) -> Result<Shape, (&'static str, String)> {
    Shape::from_keys(w.rect.as_ref(), w.rotated.as_ref(), w.circle.as_ref(), w.polygon.as_ref())
}

/// Virtual particles on a square lattice of the scene's spacing, centred on the centroid, or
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
    let (lo, hi) = shape.bbox();
    let (i0, i1) = (((lo.x - c.x) / s).floor() as i64, ((hi.x - c.x) / s).ceil() as i64);
    let (j0, j1) = (((lo.y - c.y) / s).floor() as i64, ((hi.y - c.y) / s).ceil() as i64);
    let estimate = shape.area() / (s * s);
    if estimate > 2.0 * room as f64 {
        return Err(estimate.min(u64::MAX as f64) as u64);
    }
    let mut points = Vec::new();
    for j in j0..=j1 {
        for i in i0..=i1 {
            let d = DVec2::new(i as f64 * s, j as f64 * s);
            if shape.contains(c + d) {
                if points.len() as u64 >= room {
                    return Err(room + 1);
                }
                points.push(d.as_vec2());
            }
        }
    }
    let volume = (depth / kernel_sum(&scene.kernels(), DVec2::splat(s))) as f32;
    Ok(ObjectSeed { position: c, angle: 0.0, velocity, angular_velocity, points, volume, depth: depth as f32, shape })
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
max_particles = 130
[[water]]
rect = { min = [0.0, 0.0], max = [1.0, 1.0] }
depth = 0.5
[[object]]
rect = { min = [0.2, 0.2], max = [0.6, 0.6] }
"#;
        let s = Scene::from_toml(text).unwrap();
        let seed = s.seed().unwrap();
        let virtuals: usize = seed.objects.iter().map(|o| o.points.len()).sum();
        assert_eq!((seed.particles.len(), virtuals), (100, 16), "fits: 116 of 130");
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
}
