//! The scene format's `[terrain]` table and the `surface` a water body may be filled to, and
//! reading a heightmap file named relative to the scene file.
//!
//! ```toml
//! [terrain]
//! heightmap = "bed.npy"     # or a 16-bit greyscale "bed.png"; relative to the scene file
//! min = [0.0, 0.0]          # the rectangle the map's cell centres span (default: the domain)
//! max = [10.0, 10.0]
//! scale = 1.0               # elevation = offset + scale · value (a PNG's value is v / 65535)
//! offset = 0.0
//! [[terrain.layer]]
//! bump = { center = [5.0, 5.0], radius = 1.0, height = 0.3 }
//! ```

use std::path::Path;

use glam::DVec2;
use serde::{Deserialize, Serialize};

use super::{invalid, SceneError};
use crate::terrain::{Heightmap, Layer, Terrain};

/// `[terrain]`: the bed elevation `b(x, y)`; absent, the bed is flat at 0.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TerrainKeys {
    /// A heightmap file (`.npy` float `[ny, nx]`, or a greyscale PNG of 16 or 8 bits), relative
    /// to the scene file. Only a scene read from a file can name one; the daemon takes its maps
    /// through `SetTerrain`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub heightmap: Option<String>,
    /// Where the map's first cell centre lies, m. Default: the domain's minimum.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub min: Option<[f64; 2]>,
    /// Where its last cell centre lies, m. Default: the domain's maximum.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max: Option<[f64; 2]>,
    /// Elevation per unit of the map's values (a PNG's values run from 0 to 1). Default 1.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scale: Option<f64>,
    /// Elevation of the value 0, m. Default 0.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub offset: Option<f64>,
    /// `[[terrain.layer]]`: analytic layers added to the map, in order.
    #[serde(default, rename = "layer", skip_serializing_if = "Vec::is_empty")]
    pub layers: Vec<Layer>,
    /// The map once read, from the file `heightmap` names ([`TerrainKeys::load_heightmap`]) or
    /// given whole (the daemon's `SetTerrain`); a scene's TOML names the file, not the data.
    #[serde(skip)]
    pub map: Option<Heightmap>,
}

impl TerrainKeys {
    /// Whether the table says nothing: a flat bed.
    pub fn is_empty(&self) -> bool {
        self.heightmap.is_none() && self.map.is_none() && self.layers.is_empty()
    }

    /// The rectangle the map's centres span, for a domain of `[dmin, dmax]`.
    pub fn span(&self, dmin: [f64; 2], dmax: [f64; 2]) -> (DVec2, DVec2) {
        (DVec2::from(self.min.unwrap_or(dmin)), DVec2::from(self.max.unwrap_or(dmax)))
    }

    /// Reads the file `heightmap` names, relative to `dir` (the scene file's folder). A scene
    /// without one is left as it is.
    pub fn load_heightmap(&mut self, dir: &Path, domain: ([f64; 2], [f64; 2])) -> Result<(), SceneError> {
        let Some(name) = &self.heightmap else { return Ok(()) };
        let path = dir.join(name);
        let bytes = std::fs::read(&path)
            .map_err(|e| invalid("terrain.heightmap", format!("cannot read {}: {e}", path.display())))?;
        let (scale, offset) = (self.scale.unwrap_or(1.0), self.offset.unwrap_or(0.0));
        self.map =
            Some(Heightmap::from_bytes("terrain.heightmap", &bytes, self.span(domain.0, domain.1), scale, offset)?);
        Ok(())
    }

    /// The terrain these keys describe, checked: every layer valid, a named heightmap read.
    pub fn terrain(&self) -> Result<Terrain, SceneError> {
        if self.heightmap.is_some() && self.map.is_none() {
            return Err(invalid(
                "terrain.heightmap",
                "names a file, which only a scene read from a file can load (swp simulate SCENE); \
                 the daemon takes a heightmap through SetTerrain",
            ));
        }
        if (self.min.is_some() || self.max.is_some() || self.scale.is_some() || self.offset.is_some())
            && self.heightmap.is_none()
            && self.map.is_none()
        {
            let key = ["min", "max", "scale", "offset"]
                .into_iter()
                .zip([self.min.is_some(), self.max.is_some(), self.scale.is_some(), self.offset.is_some()])
                .find_map(|(k, given)| given.then_some(k))
                .unwrap_or("min");
            return Err(invalid(format!("terrain.{key}"), "describes a heightmap, and terrain.heightmap is not given"));
        }
        Terrain::new(self.map.clone(), self.layers.clone())
    }
}

/// A water body's `surface`: the free-surface elevation it is filled to, a level or a tilted
/// plane; the depth at each site is `max(0, surface − b)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Surface {
    /// `surface = 0.2`: a level surface at this elevation, m.
    Level(f64),
    /// `surface = { elevation = 0.2, slope = [0.01, 0.0], origin = [5.0, 5.0] }`.
    Plane(SurfacePlane),
}

/// A tilted free surface: `elevation + slope · (x − origin)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SurfacePlane {
    /// Its elevation at `origin`, m.
    pub elevation: f64,
    /// `∂η/∂x, ∂η/∂y`. Default `[0, 0]`.
    #[serde(default)]
    pub slope: [f64; 2],
    /// Where it has `elevation`, m. Default `[0, 0]`.
    #[serde(default)]
    pub origin: [f64; 2],
}

impl Surface {
    /// The surface's elevation at the world point `p`, m.
    pub fn at(&self, p: DVec2) -> f64 {
        match *self {
            Surface::Level(e) => e,
            Surface::Plane(s) => s.elevation + DVec2::from(s.slope).dot(p - DVec2::from(s.origin)),
        }
    }

    /// Refuses a surface that is not finite, naming `key` (`water[k].surface`).
    pub fn check(&self, key: &str, most: f64) -> Result<(), SceneError> {
        let values = match *self {
            Surface::Level(e) => vec![e],
            Surface::Plane(s) => vec![s.elevation, s.slope[0], s.slope[1], s.origin[0], s.origin[1]],
        };
        match values.iter().all(|v| v.is_finite() && v.abs() <= most) {
            true => Ok(()),
            false => Err(invalid(key, format!("must be finite and within ±{most:e}, got {self:?}"))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Scene;

    const DOMAIN: &str = "[domain]\nmin = [0.0, 0.0]\nmax = [2.0, 1.0]\n[solver]\nspacing = 0.05\n";

    fn scene(rest: &str) -> Result<Scene, SceneError> {
        Scene::from_toml(&format!("{DOMAIN}{rest}"))
    }

    fn refused(rest: &str, key: &str) {
        let e = scene(rest).and_then(|s| s.seed().map(|_| s)).expect_err(key).to_string();
        assert!(e.contains(&format!("`{key}`")), "{e:?} should name {key}");
    }

    /// The issue's spelling: layers, `depth` above the local bed, `surface` as a level and as a
    /// tilted plane; each site of a surface body as deep as the surface over the bed there.
    #[test]
    fn terrain_and_surfaces_read_as_the_format_spells_them() {
        let s = scene(
            "[[terrain.layer]]\nplane = { origin = [0.0, 0.0], elevation = 0.0, slope = [0.1, 0.0] }\n\
             [[terrain.layer]]\nbump = { center = [1.0, 0.5], radius = 0.3, height = 0.05 }\n\
             [[water]]\nrect = { min = [0.0, 0.0], max = [1.0, 1.0] }\nsurface = 0.08\n\
             [[water]]\nrect = { min = [1.0, 0.0], max = [2.0, 1.0] }\n\
             surface = { elevation = 0.3, slope = [0.02, 0.0], origin = [1.5, 0.5] }\n",
        )
        .unwrap();
        assert_eq!(s.terrain.layers.len(), 2);
        assert_eq!(s.water[0].surface, Some(Surface::Level(0.08)));
        assert_eq!(Scene::from_toml(&s.to_toml()).unwrap(), s, "round-trips through TOML");
        let seeded = s.seed().unwrap();
        let (bed, lattice) = (s.bed().unwrap(), s.lattice());
        let rest_sum = lattice.kernel_sum(&s.kernels());
        let p = &seeded.particles;
        // The first body ends where the plane reaches its level, x = 0.8: no particle beyond.
        let first: Vec<usize> = (0..p.len()).filter(|&i| p.pos[i].x < 0.999).collect();
        assert!(first.iter().all(|&i| p.pos[i].x < 0.8), "dry sites hold no water");
        for &i in first.iter().filter(|&&i| p.pos[i].x > 0.01 && p.pos[i].y > 0.01 && p.pos[i].y < 0.99) {
            let depth = 0.08 - bed.elevation(p.pos[i]) as f64;
            assert!((p.vol[i] as f64 * rest_sum - depth).abs() < 1e-6, "site {:?} holds its depth", p.pos[i]);
        }
        let deep = (0..p.len()).find(|&i| (p.pos[i] - glam::Vec2::new(1.8, 0.5)).length() < 0.05).unwrap();
        let depth = 0.3 + 0.02 * (p.pos[deep].x as f64 - 1.5) - bed.elevation(p.pos[deep]) as f64;
        assert!((p.vol[deep] as f64 * rest_sum - depth).abs() < 1e-6, "the tilted surface");
    }

    /// Wrong terrain and surfaces are refused by key, before anything runs.
    #[test]
    fn bad_terrain_and_surfaces_are_refused_by_key() {
        let body = "[[water]]\nrect = { min = [0.0, 0.0], max = [1.0, 1.0] }\n";
        let bump = "[[terrain.layer]]\nbump = { center = [1.0, 0.5], radius = 3.0, height = 1.0 }\n";
        let bowl = "[[terrain.layer]]\nparaboloid = { center = [1.0, 0.5], radius = -1.0, depth = 1.0 }\n";
        refused(&format!("{body}depth = 0.1\nsurface = 0.2\n"), "water[0].surface");
        refused(body, "water[0].depth");
        refused(&format!("{body}surface = nan\n"), "water[0].surface");
        refused(&format!("{bump}{body}surface = 0.0\n"), "water[0].surface");
        refused(&format!("[terrain]\nheightmap = \"bed.npy\"\n{body}depth = 0.1\n"), "terrain.heightmap");
        refused(&format!("[terrain]\nscale = 2.0\n{body}depth = 0.1\n"), "terrain.scale");
        refused(&format!("{bowl}{body}depth = 0.1\n"), "terrain.layer[0].paraboloid.radius");
        // A surface 10 km above a bed that falls away: deeper than any water may be.
        let cliff = "[[terrain.layer]]\nplane = { origin = [0.0, 0.0], elevation = -1e4, slope = [-1e3, 0.0] }\n";
        refused(&format!("{cliff}{body}surface = 0.0\n"), "water[0].surface");
        assert!(scene(&format!("[terrain]\nheight_map = \"x\"\n{body}depth = 0.1\n")).is_err(), "unknown keys");
    }

    /// A heightmap the scene names is read relative to the scene file's folder; one that is not
    /// there is refused by key with the path.
    #[test]
    fn a_heightmap_file_is_read_relative_to_the_scene() {
        let dir = tempfile::tempdir().unwrap();
        let mut npy = Vec::new();
        crate::field::write_npy_f32(&mut npy, &[2, 2], &[0.0, 0.1, 0.2, 0.3]).unwrap();
        std::fs::write(dir.path().join("bed.npy"), npy).unwrap();
        let water = "[[water]]\nrect = { min = [0.0, 0.0], max = [2.0, 1.0] }\nsurface = 1.25\n";
        let text = format!("{DOMAIN}[terrain]\nheightmap = \"bed.npy\"\noffset = 1.0\n{water}");
        let s = Scene::from_toml_in(&text, dir.path()).unwrap();
        let bed = s.bed().unwrap();
        assert!((bed.elevation(glam::Vec2::new(2.0, 1.0)) - 1.3).abs() < 1e-6, "the last centre at the domain's max");
        assert!(!s.seed().unwrap().particles.is_empty());
        let e = Scene::from_toml_in(&text.replace("bed.npy", "none.npy"), dir.path()).unwrap_err().to_string();
        assert!(e.contains("`terrain.heightmap`") && e.contains("none.npy"), "{e}");
    }
}
