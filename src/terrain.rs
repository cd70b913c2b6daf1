//! The bed elevation `b(x, y)` under the water: a heightmap sampled bilinearly between its cell
//! centres, plus analytic layers, each with its exact gradient. The shallow water equations
//! over a bed add one source term, `du/dt = −g ∇(h + b)`; this module is what that term and
//! the outputs read of the ground (the `[terrain]` table of a scene file: its keys are
//! `heightmap`, `min`, `max` and `[[terrain.layer]]` with `plane`, `bump` or `paraboloid`).
//!
//! Every elevation is in metres above the scene's datum (a flat scene's bed is 0), and every
//! value is checked finite when the terrain is built, so a sampled bed is always finite.

use glam::DVec2;
use serde::{Deserialize, Serialize};

use crate::field::read_npy_f32;
use crate::scene::SceneError;

/// One analytic layer of the bed, added to the heightmap (or alone).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub enum Layer {
    /// `b = elevation + slope · (x − origin)`: a tilted plane.
    Plane {
        /// A point of the plane, m.
        origin: [f64; 2],
        /// Its elevation there, m.
        elevation: f64,
        /// `∂b/∂x, ∂b/∂y`.
        slope: [f64; 2],
    },
    /// `b = height · ½ (1 + cos(π r / radius))` within `radius` of `center`, 0 beyond: a round
    /// hill whose slope is continuous everywhere, 0 at its top and at its foot.
    Bump {
        /// Its top, m.
        center: [f64; 2],
        /// Its foot's radius, m (> 0).
        radius: f64,
        /// Its height at the top, m (negative: a hollow).
        height: f64,
    },
    /// `b = −depth · (1 − r²/radius²)`: Thacker's bowl, `depth` deep at `center` and at 0 on
    /// the circle of `radius`, rising beyond it.
    Paraboloid {
        /// Its lowest point, m.
        center: [f64; 2],
        /// The radius at which it reaches 0, m (> 0).
        radius: f64,
        /// Its depth at the centre, m.
        depth: f64,
    },
}

impl Layer {
    /// `b` at `p`.
    pub fn elevation(&self, p: DVec2) -> f64 {
        match *self {
            Layer::Plane { origin, elevation, slope } => elevation + DVec2::from(slope).dot(p - DVec2::from(origin)),
            Layer::Bump { center, radius, height } => {
                let r = p.distance(DVec2::from(center));
                if r >= radius {
                    0.0
                } else {
                    height * 0.5 * (1.0 + (std::f64::consts::PI * r / radius).cos())
                }
            }
            Layer::Paraboloid { center, radius, depth } => {
                -depth * (1.0 - p.distance_squared(DVec2::from(center)) / (radius * radius))
            }
        }
    }

    /// `∇b` at `p`, exact.
    pub fn gradient(&self, p: DVec2) -> DVec2 {
        match *self {
            Layer::Plane { slope, .. } => DVec2::from(slope),
            Layer::Bump { center, radius, height } => {
                let d = p - DVec2::from(center);
                let r = d.length();
                if r >= radius || r == 0.0 {
                    return DVec2::ZERO;
                }
                let k = std::f64::consts::PI / radius;
                d * (-height * 0.5 * k * (k * r).sin() / r)
            }
            Layer::Paraboloid { center, radius, depth } => {
                (p - DVec2::from(center)) * (2.0 * depth / (radius * radius))
            }
        }
    }

    /// Refuses a layer with a non-finite value or a radius that is not positive, naming
    /// `key` (`terrain.layer[k]`).
    fn check(&self, key: &str) -> Result<(), SceneError> {
        let bad = |what: &str, reason: String| SceneError::Invalid { key: format!("{key}.{what}"), reason };
        let finite = |what: &str, v: &[f64]| match v.iter().all(|x| x.is_finite()) {
            true => Ok(()),
            false => Err(bad(what, format!("must be finite, got {v:?}"))),
        };
        // A round layer: a finite centre and value, and a positive radius.
        let round = |kind: &str, center: [f64; 2], radius: f64, (name, value): (&str, f64)| {
            finite(&format!("{kind}.center"), &center)?;
            finite(&format!("{kind}.{name}"), &[value])?;
            match radius.is_finite() && radius > 0.0 {
                true => Ok(()),
                false => Err(bad(&format!("{kind}.radius"), format!("must be a positive length, got {radius}"))),
            }
        };
        match *self {
            Layer::Plane { origin, elevation, slope } => {
                finite("plane.origin", &origin)?;
                finite("plane.elevation", &[elevation])?;
                finite("plane.slope", &slope)
            }
            Layer::Bump { center, radius, height } => round("bump", center, radius, ("height", height)),
            Layer::Paraboloid { center, radius, depth } => round("paraboloid", center, radius, ("depth", depth)),
        }
    }
}

/// A bed sampled on a grid: `nx × ny` elevations whose cell centres span `[min, max]`,
/// bilinear between them and clamped beyond (the edge values continue outward, flat).
#[derive(Debug, Clone, PartialEq)]
pub struct Heightmap {
    /// Columns (along x).
    pub nx: usize,
    /// Rows (along y).
    pub ny: usize,
    /// The centre of cell (0, 0), m.
    pub min: DVec2,
    /// The centre of cell (nx − 1, ny − 1), m.
    pub max: DVec2,
    /// Row-major elevations, row `j` at `y = min.y + j · (max.y − min.y)/(ny − 1)`, m.
    pub data: Vec<f32>,
}

impl Heightmap {
    /// A heightmap of `data` (`[ny, nx]`, row `j` along y, as `heights.npy`) spanning
    /// `[min, max]`; `key` names it in errors. Refuses an empty or non-finite map and a span
    /// that is not increasing along an axis of more than one cell.
    pub fn new(
        key: &str,
        nx: usize,
        ny: usize,
        min: DVec2,
        max: DVec2,
        data: Vec<f32>,
    ) -> Result<Heightmap, SceneError> {
        let bad = |reason: String| SceneError::Invalid { key: key.to_string(), reason };
        if nx == 0 || ny == 0 || data.len() != nx * ny {
            return Err(bad(format!(
                "a heightmap of {nx} × {ny} cells must hold {} values, not {}",
                nx * ny,
                data.len()
            )));
        }
        if let Some(k) = data.iter().position(|v| !v.is_finite()) {
            return Err(bad(format!(
                "row {}, column {} is {}: every elevation must be finite",
                k / nx,
                k % nx,
                data[k]
            )));
        }
        for (axis, n) in [(0, nx), (1, ny)] {
            let (lo, hi) = (min[axis], max[axis]);
            if !(lo.is_finite() && hi.is_finite()) || (n > 1 && hi <= lo) {
                return Err(bad(format!(
                    "its cell centres must span an increasing range, got {lo} to {hi} along axis {axis}"
                )));
            }
        }
        Ok(Heightmap { nx, ny, min, max, data })
    }

    /// Reads a `.npy` float array `[ny, nx]` (`<f4` or `<f8`), as `swp simulate` writes
    /// `heights.npy`.
    pub fn from_npy(key: &str, bytes: &[u8], min: DVec2, max: DVec2) -> Result<Heightmap, SceneError> {
        let array =
            read_npy_f32(bytes).map_err(|e| SceneError::Invalid { key: key.to_string(), reason: e.to_string() })?;
        match array.shape[..] {
            [ny, nx] => Heightmap::new(key, nx, ny, min, max, array.data),
            ref shape => Err(SceneError::Invalid {
                key: key.to_string(),
                reason: format!("a heightmap is a 2-D array [ny, nx], got shape {shape:?}"),
            }),
        }
    }

    /// The cell whose lower-left centre is at or below `p` on one axis and the fraction of the
    /// way to the next centre, and whether `p` lies beyond the map there (then the value is
    /// clamped and the slope along the axis 0).
    fn locate(&self, axis: usize, c: f64) -> (usize, f64, bool) {
        let n = [self.nx, self.ny][axis];
        let (lo, hi) = (self.min[axis], self.max[axis]);
        if n == 1 {
            return (0, 0.0, true);
        }
        if c <= lo || c >= hi {
            return if c <= lo { (0, 0.0, true) } else { (n - 2, 1.0, true) };
        }
        let t = (c - lo) / (hi - lo) * (n - 1) as f64;
        let i = (t.floor() as usize).min(n - 2);
        (i, t - i as f64, false)
    }

    fn at(&self, i: usize, j: usize) -> f64 {
        self.data[j.min(self.ny - 1) * self.nx + i.min(self.nx - 1)] as f64
    }

    /// `b` at `p`: bilinear between the four nearest centres.
    pub fn elevation(&self, p: DVec2) -> f64 {
        let ((i, tx, _), (j, ty, _)) = (self.locate(0, p.x), self.locate(1, p.y));
        let row = |j| self.at(i, j) * (1.0 - tx) + self.at(i + 1, j) * tx;
        row(j) * (1.0 - ty) + row(j + 1) * ty
    }

    /// `∇b` at `p`: the bilinear patch's gradient (0 along an axis beyond the map).
    pub fn gradient(&self, p: DVec2) -> DVec2 {
        let ((i, tx, out_x), (j, ty, out_y)) = (self.locate(0, p.x), self.locate(1, p.y));
        let cell = (self.max - self.min) / DVec2::new((self.nx.max(2) - 1) as f64, (self.ny.max(2) - 1) as f64);
        let (b00, b10, b01, b11) = (self.at(i, j), self.at(i + 1, j), self.at(i, j + 1), self.at(i + 1, j + 1));
        let dx = if out_x { 0.0 } else { ((b10 - b00) * (1.0 - ty) + (b11 - b01) * ty) / cell.x };
        let dy = if out_y { 0.0 } else { ((b01 - b00) * (1.0 - tx) + (b11 - b10) * tx) / cell.y };
        DVec2::new(dx, dy)
    }
}

/// The whole bed: an optional heightmap plus layers.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Terrain {
    /// The sampled part, if any.
    pub heightmap: Option<Heightmap>,
    /// The analytic parts, added in order.
    pub layers: Vec<Layer>,
}

impl Terrain {
    /// A bed of `heightmap` and `layers`, each layer checked (`terrain.layer[k]` in errors).
    pub fn new(heightmap: Option<Heightmap>, layers: Vec<Layer>) -> Result<Terrain, SceneError> {
        for (k, l) in layers.iter().enumerate() {
            l.check(&format!("terrain.layer[{k}]"))?;
        }
        Ok(Terrain { heightmap, layers })
    }

    /// Whether the bed is flat at 0 (no heightmap and no layer): a scene without terrain.
    pub fn is_flat(&self) -> bool {
        self.heightmap.is_none() && self.layers.is_empty()
    }

    /// `b` at `p`, m.
    pub fn elevation(&self, p: DVec2) -> f64 {
        self.heightmap.as_ref().map_or(0.0, |m| m.elevation(p))
            + self.layers.iter().map(|l| l.elevation(p)).sum::<f64>()
    }

    /// `∇b` at `p`.
    pub fn gradient(&self, p: DVec2) -> DVec2 {
        self.heightmap.as_ref().map_or(DVec2::ZERO, |m| m.gradient(p))
            + self.layers.iter().map(|l| l.gradient(p)).sum::<DVec2>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The central difference of `b` at `p` along both axes, step `e`.
    fn numeric_gradient(b: impl Fn(DVec2) -> f64, p: DVec2, e: f64) -> DVec2 {
        DVec2::new(
            (b(p + DVec2::X * e) - b(p - DVec2::X * e)) / (2.0 * e),
            (b(p + DVec2::Y * e) - b(p - DVec2::Y * e)) / (2.0 * e),
        )
    }

    /// Each layer's gradient is the derivative of its elevation (central differences at points
    /// inside, on and beyond each shape), and each has its documented values at its landmarks.
    #[test]
    fn every_layer_has_its_shape_and_its_exact_gradient() {
        let layers = [
            Layer::Plane { origin: [1.0, 2.0], elevation: 0.3, slope: [0.05, -0.02] },
            Layer::Bump { center: [5.0, 5.0], radius: 1.0, height: 0.3 },
            Layer::Bump { center: [5.0, 5.0], radius: 2.0, height: -0.5 },
            Layer::Paraboloid { center: [5.0, 5.0], radius: 4.0, depth: 1.0 },
        ];
        for l in &layers {
            for p in [[5.0, 5.0], [5.3, 4.6], [5.9, 5.2], [6.5, 5.0], [1.0, 9.0], [8.9, 5.1]] {
                let p = DVec2::from(p);
                let (exact, fd) = (l.gradient(p), numeric_gradient(|q| l.elevation(q), p, 1e-6));
                assert!((exact - fd).length() < 1e-6, "{l:?} at {p}: gradient {exact} against {fd}");
            }
        }
        let plane = layers[0];
        assert!((plane.elevation(DVec2::new(1.0, 2.0)) - 0.3).abs() < 1e-15);
        assert!((plane.elevation(DVec2::new(3.0, 2.0)) - 0.4).abs() < 1e-12);
        let bump = layers[1];
        assert_eq!(bump.elevation(DVec2::new(5.0, 5.0)), 0.3, "the top");
        assert_eq!(bump.elevation(DVec2::new(6.0, 5.0)), 0.0, "the foot");
        assert_eq!(bump.gradient(DVec2::new(5.0, 5.0)), DVec2::ZERO);
        let bowl = layers[3];
        assert_eq!(bowl.elevation(DVec2::new(5.0, 5.0)), -1.0, "the bottom");
        assert!(bowl.elevation(DVec2::new(9.0, 5.0)).abs() < 1e-15, "0 at the radius");
        assert!(bowl.elevation(DVec2::new(10.0, 5.0)) > 0.0, "rising beyond it");
    }

    /// Bilinear: the map's values at its centres, linear between them, its patch gradient
    /// inside, and clamped (flat) beyond its span.
    #[test]
    fn a_heightmap_is_bilinear_between_centres_and_flat_beyond() {
        // 3 × 2 cells over x 0..2, y 0..1: b = 0.5 x + 0.25 y + 0.1 x y exactly at the centres.
        let f = |x: f64, y: f64| 0.5 * x + 0.25 * y + 0.1 * x * y;
        let data: Vec<f32> = (0..2).flat_map(|j| (0..3).map(move |i| f(i as f64, j as f64) as f32)).collect();
        let m = Heightmap::new("terrain.heightmap", 3, 2, DVec2::ZERO, DVec2::new(2.0, 1.0), data).unwrap();
        for (x, y) in [(0.0, 0.0), (1.0, 1.0), (2.0, 0.0), (0.5, 0.5), (1.25, 0.75), (1.9, 0.1)] {
            let p = DVec2::new(x, y);
            assert!((m.elevation(p) - f(x, y)).abs() < 1e-6, "at {p}: {} against {}", m.elevation(p), f(x, y));
            if x > 0.0 && x < 2.0 && y > 0.0 && y < 1.0 {
                let fd = numeric_gradient(|q| m.elevation(q), p, 1e-7);
                assert!((m.gradient(p) - fd).length() < 1e-5, "at {p}: {} against {fd}", m.gradient(p));
            }
        }
        // Beyond the span the edge values continue, flat along the clamped axis.
        assert!((m.elevation(DVec2::new(-3.0, 0.5)) - f(0.0, 0.5)).abs() < 1e-6);
        assert!((m.elevation(DVec2::new(7.0, 4.0)) - f(2.0, 1.0)).abs() < 1e-6);
        let g = m.gradient(DVec2::new(-3.0, 0.5));
        assert_eq!(g.x, 0.0);
        assert!((g.y - (0.25 + 0.1 * 0.0)).abs() < 1e-6, "{g}");
    }

    /// Malformed maps and layers are refused with the key and what is wrong.
    #[test]
    fn bad_maps_and_layers_are_refused_by_key() {
        let key = "terrain.heightmap";
        let (lo, hi) = (DVec2::ZERO, DVec2::ONE);
        let says = |r: Result<Heightmap, SceneError>, what: &str| {
            let e = r.expect_err(what).to_string();
            assert!(e.contains(key) && e.contains(what), "{e:?} should name {key} and say {what:?}");
        };
        says(Heightmap::new(key, 2, 2, lo, hi, vec![0.0, 1.0, f32::NAN, 0.0]), "row 1, column 0 is NaN");
        says(Heightmap::new(key, 2, 2, lo, hi, vec![0.0; 3]), "must hold 4 values");
        says(Heightmap::new(key, 2, 2, hi, lo, vec![0.0; 4]), "increasing range");
        let mut npy = Vec::new();
        crate::field::write_npy_f32(&mut npy, &[4], &[0.0; 4]).unwrap();
        says(Heightmap::from_npy(key, &npy, lo, hi), "2-D array");
        says(Heightmap::from_npy(key, b"not numpy", lo, hi), "magic");
        let mut grid = Vec::new();
        crate::field::write_npy_f32(&mut grid, &[2, 3], &[0.0, 0.1, 0.2, 0.3, 0.4, 0.5]).unwrap();
        let m = Heightmap::from_npy(key, &grid, lo, hi).unwrap();
        assert_eq!((m.nx, m.ny), (3, 2), "[ny, nx]: rows along y");
        assert!((m.elevation(DVec2::new(0.5, 1.0)) - 0.4).abs() < 1e-6);

        let e = Terrain::new(None, vec![Layer::Bump { center: [0.0, 0.0], radius: 0.0, height: 1.0 }]).unwrap_err();
        assert!(e.to_string().contains("terrain.layer[0].bump.radius"), "{e}");
        let e = Terrain::new(None, vec![Layer::Plane { origin: [0.0, f64::NAN], elevation: 0.0, slope: [0.0; 2] }])
            .unwrap_err();
        assert!(e.to_string().contains("terrain.layer[0].plane.origin"), "{e}");
    }

    /// The layers' scene-file spelling: `plane = { … }`, `bump = { … }`, `paraboloid = { … }`,
    /// unknown keys refused.
    #[test]
    fn layers_read_from_toml_as_the_scene_format_spells_them() {
        #[derive(Deserialize)]
        struct Doc {
            layer: Vec<Layer>,
        }
        let doc: Doc = toml::from_str(
            "[[layer]]\nplane = { origin = [0.0, 0.0], elevation = 0.0, slope = [0.05, 0.0] }\n\
             [[layer]]\nbump = { center = [5.0, 5.0], radius = 1.0, height = 0.3 }\n\
             [[layer]]\nparaboloid = { center = [5.0, 5.0], radius = 4.0, depth = 1.0 }\n",
        )
        .unwrap();
        assert_eq!(doc.layer[1], Layer::Bump { center: [5.0, 5.0], radius: 1.0, height: 0.3 });
        let t = Terrain::new(None, doc.layer).unwrap();
        assert!(!t.is_flat() && Terrain::default().is_flat());
        assert!((t.elevation(DVec2::new(5.0, 5.0)) - (0.25 + 0.3 - 1.0)).abs() < 1e-12);
        assert!(
            toml::from_str::<Doc>("[[layer]]\nbump = { center = [0.0, 0.0], radius = 1.0, hieght = 1.0 }\n").is_err()
        );
    }
}
