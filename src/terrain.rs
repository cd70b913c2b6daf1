//! The bed elevation `b(x, y)` under the water: a heightmap sampled bilinearly between its cell
//! centres, plus analytic layers, each with its exact gradient. The shallow water equations
//! over a bed add one source term, `du/dt = −g ∇(h + b)`; this module is what that term, the
//! seeding of bodies filled to a surface and the outputs read of the ground (the `[terrain]`
//! table of a scene file: its keys are `heightmap`, `min`, `max`, `scale`, `offset` and
//! `[[terrain.layer]]` with `plane`, `bump` or `paraboloid`).
//!
//! A scene's [`Terrain`] is in world coordinates and f64, as the scene file gives it; the
//! solvers evaluate its [`Bed`], the same ground relative to the domain minimum in f32, with the
//! operations of `shaders/terrain.wgsl` in the same order, so that both backends compute the same
//! bed term to the bit. Every value is checked finite when the terrain is built, so a sampled
//! bed is always finite.

use std::sync::Arc;

use bytemuck::{Pod, Zeroable};
use glam::{DVec2, Vec2};
use serde::{Deserialize, Serialize};

use crate::field::{read_npy_f32, Height, HeightField, RasterSpec};
use crate::scene::SceneError;

/// Most cells a heightmap may have: 2¹⁴ × 2¹⁴, 1 GiB of f32. The daemon's own limit on the
/// cells it holds (`max_terrain_cells`) is lower.
pub const MAX_HEIGHTMAP_CELLS: u64 = 1 << 28;

/// Largest size of an elevation a layer or a heightmap gives, m: ten kilometres, as deep as
/// water may be ([`crate::scene::bounds::MAX_DEPTH`]).
pub const MAX_ELEVATION: f64 = 1e4;
/// Steepest a layer may be, `|∇b|`: a rise of a kilometre per metre, a cliff. The bed term
/// accelerates water by `g |∇b|`, so this bounds it as gravity's bound bounds `g`.
pub const MAX_SLOPE: f64 = 1e3;
/// Smallest radius of a bump or a bowl, m: a micron (the `1/R²` the solvers evaluate in `f32`
/// stays a number).
pub const MIN_RADIUS: f64 = 1e-6;

/// `slope` at most [`MAX_SLOPE`], else refused naming `key`.
fn steep_at_most(key: &str, slope: f64) -> Result<(), SceneError> {
    match slope <= MAX_SLOPE {
        true => Ok(()),
        false => Err(SceneError::Invalid {
            key: key.to_string(),
            reason: format!("makes the bed steeper than {MAX_SLOPE:e} (a slope of {slope:.3e})"),
        }),
    }
}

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
    /// `b = height · (1 − r²/radius²)²` within `radius` of `center`, 0 beyond: a round hill
    /// whose slope is continuous everywhere, 0 at its top and at its foot, and which needs no
    /// square root or cosine, so that every device evaluates it to the same bits.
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
    /// Refuses a layer with a value out of range, naming `key` (`terrain.layer[k]`): a centre
    /// or origin beyond [`MAX_COORDINATE`], an elevation, height or depth beyond
    /// [`MAX_ELEVATION`], a radius below [`MIN_RADIUS`] (whose `1/R²` is no number in `f32`),
    /// a plane steeper than [`MAX_SLOPE`] and a bump steeper than that at its steepest
    /// (`1.54 · height / radius`); a paraboloid, which steepens without end, is held to it over
    /// the domain by [`Layer::check_over`]. Finite but absurd values (an elevation of 1e308 m)
    /// would otherwise overflow the first step in `f32`.
    fn check(&self, key: &str) -> Result<(), SceneError> {
        use crate::scene::bounds::{components_at_most, size_at_most, MAX_COORDINATE};
        let bad = |what: &str, reason: String| SceneError::Invalid { key: format!("{key}.{what}"), reason };
        // A round layer: a centre in range, a value in range, a radius in range.
        let round = |kind: &str, center: [f64; 2], radius: f64, (name, value): (&str, f64)| {
            components_at_most(&format!("{key}.{kind}.center"), &center, MAX_COORDINATE, " m")?;
            size_at_most(&format!("{key}.{kind}.{name}"), value, MAX_ELEVATION, " m")?;
            match radius.is_finite() && (MIN_RADIUS..=2.0 * MAX_COORDINATE).contains(&radius) {
                true => Ok(()),
                false => Err(bad(
                    &format!("{kind}.radius"),
                    format!("must be a length from {MIN_RADIUS:e} to {:e} m, got {radius:?}", 2.0 * MAX_COORDINATE),
                )),
            }
        };
        match *self {
            Layer::Plane { origin, elevation, slope } => {
                components_at_most(&format!("{key}.plane.origin"), &origin, MAX_COORDINATE, " m")?;
                size_at_most(&format!("{key}.plane.elevation"), elevation, MAX_ELEVATION, " m")?;
                components_at_most(&format!("{key}.plane.slope"), &slope, MAX_SLOPE, "")?;
                steep_at_most(&format!("{key}.plane.slope"), DVec2::from(slope).length())
            }
            Layer::Bump { center, radius, height } => {
                round("bump", center, radius, ("height", height))?;
                steep_at_most(&format!("{key}.bump.radius"), 1.54 * height.abs() / radius)
            }
            Layer::Paraboloid { center, radius, depth } => round("paraboloid", center, radius, ("depth", depth)),
        }
    }

    /// Refuses a paraboloid that grows steeper than [`MAX_SLOPE`] or higher than
    /// [`MAX_ELEVATION`] within the domain `[min, max]`: beyond its radius it rises on (as
    /// Thacker's bowl does, whose water reaches past the rim), its slope `2 · depth · r / R²`
    /// largest at the domain's corner farthest from its centre.
    pub fn check_over(&self, key: &str, min: DVec2, max: DVec2) -> Result<(), SceneError> {
        let Layer::Paraboloid { center, radius, depth } = *self else { return Ok(()) };
        let c = DVec2::from(center);
        let far = [min, max, DVec2::new(min.x, max.y), DVec2::new(max.x, min.y)]
            .map(|corner| corner.distance(c))
            .into_iter()
            .fold(0.0, f64::max);
        let q = far * far / (radius * radius);
        steep_at_most(&format!("{key}.paraboloid.radius"), 2.0 * depth.abs() * far / (radius * radius))?;
        let highest = depth.abs() * (q - 1.0).abs().max(1.0);
        match highest <= MAX_ELEVATION {
            true => Ok(()),
            false => Err(SceneError::Invalid {
                key: format!("{key}.paraboloid.radius"),
                reason: format!(
                    "makes the bowl {highest:.3e} m high at the domain's corner {far:.3e} m from its centre: more than {MAX_ELEVATION:e} m"
                ),
            }),
        }
    }

    /// The layer relative to `origin`, in the form the solvers evaluate.
    fn local(&self, origin: DVec2) -> BedLayer {
        let at = |p: [f64; 2]| (DVec2::from(p) - origin).as_vec2().to_array();
        match *self {
            Layer::Plane { origin: o, elevation, slope } => BedLayer {
                kind: BedLayer::PLANE,
                a: elevation as f32,
                b: 0.0,
                _pad: 0,
                point: at(o),
                slope: DVec2::from(slope).as_vec2().to_array(),
            },
            Layer::Bump { center, radius, height } => {
                BedLayer::round(BedLayer::BUMP, at(center), height as f32, (1.0 / (radius * radius)) as f32)
            }
            Layer::Paraboloid { center, radius, depth } => {
                BedLayer::round(BedLayer::PARABOLOID, at(center), depth as f32, (1.0 / (radius * radius)) as f32)
            }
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
    pub data: Arc<[f32]>,
}

impl Heightmap {
    /// A heightmap of `data` (`[ny, nx]`, row `j` along y, as `heights.npy`) spanning
    /// `[min, max]`; `key` names it in errors. Refuses an empty or non-finite map, one of more
    /// than [`MAX_HEIGHTMAP_CELLS`] and a span that is not increasing along an axis of more than
    /// one cell.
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
        if (nx * ny) as u64 > MAX_HEIGHTMAP_CELLS {
            return Err(bad(format!("{nx} × {ny} cells is more than {MAX_HEIGHTMAP_CELLS}")));
        }
        if let Some(k) = data.iter().position(|v| !(v.is_finite() && (v.abs() as f64) <= MAX_ELEVATION)) {
            return Err(bad(format!(
                "row {}, column {} is {:?}: every elevation must be finite and within ±{MAX_ELEVATION:e} m",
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
        // Steepest between neighbouring cells, as the bilinear patches' slopes are.
        let step = |axis: usize, n: usize| if n > 1 { (max[axis] - min[axis]) / (n - 1) as f64 } else { f64::INFINITY };
        let (sx, sy) = (step(0, nx), step(1, ny));
        let steepest = |a: usize, b: usize, d: f64| (data[a] as f64 - data[b] as f64).abs() / d;
        for j in 0..ny {
            for i in 0..nx {
                let k = j * nx + i;
                let along_x = if i + 1 < nx { steepest(k, k + 1, sx) } else { 0.0 };
                let along_y = if j + 1 < ny { steepest(k, k + nx, sy) } else { 0.0 };
                let rise = along_x.max(along_y);
                if rise > MAX_SLOPE {
                    return Err(bad(format!(
                        "rises {rise:.3e} per metre from row {j}, column {i}: steeper than {MAX_SLOPE:e} (cells {sx:e} × {sy:e} m apart)"
                    )));
                }
            }
        }
        Ok(Heightmap { nx, ny, min, max, data: data.into() })
    }

    /// Reads a heightmap file's bytes: a `.npy` float array `[ny, nx]` (`<f4` or `<f8`, as
    /// `swp simulate` writes `heights.npy`), elevation `offset + scale · value`; or a greyscale
    /// PNG of 16 (or 8) bits, as terrain tools export them, elevation `offset + scale · v / vmax`
    /// (`vmax` = 65535 or 255: `scale` is the height of white above black). Row `j` of the map
    /// is at `y = min.y + j · …`: a PNG's first row is its top, so it becomes the last row.
    pub fn from_bytes(
        key: &str,
        bytes: &[u8],
        (min, max): (DVec2, DVec2),
        scale: f64,
        offset: f64,
    ) -> Result<Heightmap, SceneError> {
        let bad = |reason: String| SceneError::Invalid { key: key.to_string(), reason };
        let (nx, ny, values) = if bytes.starts_with(b"\x89PNG") {
            read_png(bytes).map_err(bad)?
        } else {
            let array = read_npy_f32(bytes).map_err(|e| bad(e.to_string()))?;
            match array.shape[..] {
                [ny, nx] => (nx, ny, array.data.iter().map(|&v| v as f64).collect::<Vec<_>>()),
                ref shape => return Err(bad(format!("a heightmap is a 2-D array [ny, nx], got shape {shape:?}"))),
            }
        };
        let data = scaled("terrain.", values.into_iter(), scale, offset)?;
        Heightmap::new(key, nx, ny, min, max, data)
    }

    /// The map relative to `origin`, in the form the solvers evaluate.
    fn local(&self, origin: DVec2) -> BedMap {
        let inv = |axis: usize, n: usize| match n {
            1 => 0.0,
            _ => ((n - 1) as f64 / (self.max[axis] - self.min[axis])) as f32,
        };
        BedMap {
            nx: self.nx as u32,
            ny: self.ny as u32,
            min: (self.min - origin).as_vec2(),
            inv_cell: Vec2::new(inv(0, self.nx), inv(1, self.ny)),
            data: self.data.clone(),
        }
    }
}

/// `offset + scale · v` of each value, once `scale` and `offset` are found finite (refused naming
/// `{prefix}scale` or `{prefix}offset`): how a heightmap's values become elevations, from a file
/// or from a request's list.
pub fn scaled(
    prefix: &str,
    values: impl Iterator<Item = f64>,
    scale: f64,
    offset: f64,
) -> Result<Vec<f32>, SceneError> {
    for (name, v) in [("scale", scale), ("offset", offset)] {
        if !v.is_finite() {
            return Err(SceneError::Invalid {
                key: format!("{prefix}{name}"),
                reason: format!("must be finite, got {v}"),
            });
        }
    }
    Ok(values.map(|v| (offset + scale * v) as f32).collect())
}

/// The columns and rows a PNG's header declares, read without decoding it (`None` for bytes
/// that are not a PNG with a header): what a request's map is counted by before it is decoded.
pub fn png_size(bytes: &[u8]) -> Option<(u64, u64)> {
    if !(bytes.starts_with(b"\x89PNG\r\n\x1a\n") && bytes.len() >= 24 && &bytes[12..16] == b"IHDR") {
        return None;
    }
    let be = |k: usize| u32::from_be_bytes([bytes[k], bytes[k + 1], bytes[k + 2], bytes[k + 3]]) as u64;
    Some((be(16), be(20)))
}

/// A greyscale PNG's size and values, each in `[0, 1]` of its bit depth, rows flipped so that
/// row 0 is the image's bottom.
fn read_png(bytes: &[u8]) -> Result<(usize, usize, Vec<f64>), String> {
    let limits = png::Limits { bytes: (MAX_HEIGHTMAP_CELLS * 2) as usize };
    let decoder = png::Decoder::new_with_limits(std::io::Cursor::new(bytes), limits);
    let mut reader = decoder.read_info().map_err(|e| format!("not a readable PNG: {e}"))?;
    let info = reader.info();
    let (nx, ny, colour, depth) = (info.width as usize, info.height as usize, info.color_type, info.bit_depth);
    if colour != png::ColorType::Grayscale || !matches!(depth, png::BitDepth::Sixteen | png::BitDepth::Eight) {
        return Err(format!(
            "a PNG heightmap must be greyscale of 16 or 8 bits, got {colour:?} of {} bits",
            depth as u8
        ));
    }
    let size = reader.output_buffer_size().ok_or("the PNG is too large")?;
    let mut buf = vec![0u8; size];
    let frame = reader.next_frame(&mut buf).map_err(|e| format!("not a readable PNG: {e}"))?;
    let line = frame.line_size;
    let value = |row: &[u8], i: usize| match depth {
        png::BitDepth::Sixteen => u16::from_be_bytes([row[2 * i], row[2 * i + 1]]) as f64 / 65535.0,
        _ => row[i] as f64 / 255.0,
    };
    let values = (0..ny).rev().flat_map(|j| {
        let row = &buf[j * line..(j + 1) * line];
        (0..nx).map(move |i| value(row, i))
    });
    Ok((nx, ny, values.collect()))
}

/// The whole bed: an optional heightmap plus layers, in world coordinates.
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

    /// The bed relative to `origin` (the domain minimum), as the solvers evaluate it.
    pub fn bed(&self, origin: DVec2) -> Bed {
        Bed {
            map: self.heightmap.as_ref().map(|m| m.local(origin)),
            layers: self.layers.iter().map(|l| l.local(origin)).collect(),
        }
    }
}

/// An analytic layer as the solvers evaluate it, relative to the domain minimum; mirrored field
/// by field by `BedLayer` in `shaders/terrain.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct BedLayer {
    /// [`BedLayer::PLANE`], [`BedLayer::BUMP`] or [`BedLayer::PARABOLOID`].
    pub kind: u32,
    /// The plane's elevation at `point`, the bump's height, the bowl's depth.
    pub a: f32,
    /// `1 / radius²` of a round layer.
    pub b: f32,
    /// Keeps `point` 8-byte aligned, as WGSL lays out a `vec2<f32>`.
    pub _pad: u32,
    /// The plane's origin, a round layer's centre.
    pub point: [f32; 2],
    /// The plane's slope.
    pub slope: [f32; 2],
}

impl BedLayer {
    /// A tilted plane.
    pub const PLANE: u32 = 0;
    /// `height · (1 − q)²` for `q = r²/radius² < 1`.
    pub const BUMP: u32 = 1;
    /// `−depth · (1 − q)`.
    pub const PARABOLOID: u32 = 2;

    fn round(kind: u32, center: [f32; 2], a: f32, inv_r2: f32) -> BedLayer {
        BedLayer { kind, a, b: inv_r2, _pad: 0, point: center, slope: [0.0; 2] }
    }

    /// `b` at `p` less a plane's constant `a` (`layer_relief` in `shaders/terrain.wgsl`): what
    /// the kernel slope differences, in which the constant cancels. Left in, a shader compiler
    /// may reassociate `a + (x + y)` and round otherwise (lavapipe's does).
    #[inline]
    fn relief(&self, p: Vec2) -> f32 {
        match self.kind {
            BedLayer::PLANE => self.slope[0] * (p.x - self.point[0]) + self.slope[1] * (p.y - self.point[1]),
            _ => self.at(p).0,
        }
    }

    /// `b` and `∇b` at `p`: the operations of `layer_at` in `shaders/terrain.wgsl`, in order.
    #[inline]
    fn at(&self, p: Vec2) -> (f32, Vec2) {
        let d = Vec2::new(p.x - self.point[0], p.y - self.point[1]);
        match self.kind {
            BedLayer::PLANE => (self.a + (self.slope[0] * d.x + self.slope[1] * d.y), Vec2::from(self.slope)),
            _ => {
                let q = (d.x * d.x + d.y * d.y) * self.b;
                if self.kind == BedLayer::PARABOLOID {
                    let k = 2.0 * self.a * self.b;
                    (self.a * (q - 1.0), Vec2::new(d.x * k, d.y * k))
                } else if q < 1.0 {
                    let t = 1.0 - q;
                    let k = -4.0 * self.a * t * self.b;
                    (self.a * t * t, Vec2::new(d.x * k, d.y * k))
                } else {
                    (0.0, Vec2::ZERO)
                }
            }
        }
    }
}

/// A heightmap as the solvers evaluate it, relative to the domain minimum.
#[derive(Debug, Clone, PartialEq)]
pub struct BedMap {
    /// Columns and rows.
    pub nx: u32,
    /// Rows.
    pub ny: u32,
    /// The centre of cell (0, 0).
    pub min: Vec2,
    /// Cells per metre between centres along each axis (0 on an axis of one cell).
    pub inv_cell: Vec2,
    /// Row-major elevations.
    pub data: Arc<[f32]>,
}

impl BedMap {
    /// Along one axis: the cell at or below `c`, the weights of its centre and the next
    /// (`(i + 1) − t` and `t − i` for `t = (c − min) · inv_cell`), and whether `c` lies beyond the
    /// map (then the value is clamped and the slope along the axis 0): `locate` in
    /// `shaders/terrain.wgsl`. A shader compiler may rewrite float expressions that look
    /// algebraically simpler (lavapipe's factors `a b − a c` into `a (b − c)`, which rounds
    /// otherwise), so the slopes are written as sums of weighted differences, which it leaves as
    /// they are.
    #[inline]
    fn locate(c: f32, min: f32, inv_cell: f32, n: u32) -> (u32, [f32; 2], bool) {
        let t = (c - min) * inv_cell;
        let last = (n.max(2) - 1) as f32;
        if n < 2 || t <= 0.0 {
            return (0, [1.0, 0.0], true);
        }
        if t >= last {
            return (n - 2, [0.0, 1.0], true);
        }
        let i = (t.floor() as u32).min(n - 2);
        (i, [(i + 1) as f32 - t, t - i as f32], false)
    }

    #[inline]
    fn value(&self, i: u32, j: u32) -> f32 {
        self.data[(j.min(self.ny - 1) * self.nx + i.min(self.nx - 1)) as usize]
    }

    /// `b` and `∇b` at `p`: bilinear between the four nearest centres, and that patch's
    /// gradient; `map_at` in `shaders/terrain.wgsl`.
    #[inline]
    fn at(&self, p: Vec2) -> (f32, Vec2) {
        let (i, [x0, x1], out_x) = Self::locate(p.x, self.min.x, self.inv_cell.x, self.nx);
        let (j, [y0, y1], out_y) = Self::locate(p.y, self.min.y, self.inv_cell.y, self.ny);
        let (b00, b10) = (self.value(i, j), self.value(i + 1, j));
        let (b01, b11) = (self.value(i, j + 1), self.value(i + 1, j + 1));
        let (lower, upper) = (b00 * x0 + b10 * x1, b01 * x0 + b11 * x1);
        let elevation = lower * y0 + upper * y1;
        let dx = if out_x { 0.0 } else { ((b10 - b00) * y0 + (b11 - b01) * y1) * self.inv_cell.x };
        let dy = if out_y { 0.0 } else { ((b01 - b00) * x0 + (b11 - b10) * x1) * self.inv_cell.y };
        (elevation, Vec2::new(dx, dy))
    }
}

/// A solver's bed and the raster of it that outputs last asked for: a surface field adds it to
/// each frame's depths and a renderer's ground map is it, so it is computed once per set of
/// cells (and per terrain: an edit builds a new solver, and with it a new `Ground`).
#[derive(Debug, Clone)]
pub struct Ground {
    /// The bed, relative to the domain minimum.
    pub bed: Bed,
    /// How the step reads its slope.
    pub slope: Slope,
    /// The domain minimum, world coordinates.
    origin: DVec2,
    cached: Option<(RasterSpec, Arc<[f32]>)>,
}

/// [`BedSlope`] with what it needs.
#[derive(Debug, Clone, PartialEq)]
pub enum Slope {
    /// The exact gradient at the particle.
    Point,
    /// The kernel-smoothed gradient on this [`bed_stencil`].
    Kernel(Arc<[[f32; 4]]>),
}

impl Ground {
    /// The ground of a domain whose minimum is `origin`, its slope read as `slope` says.
    pub fn new(bed: Bed, origin: DVec2, slope: Slope) -> Ground {
        Ground { bed, slope, origin, cached: None }
    }

    /// The bed at `spec`'s cells.
    pub fn raster(&mut self, spec: &RasterSpec) -> Arc<[f32]> {
        match &self.cached {
            Some((cells, data)) if cells.same_cells(spec) => data.clone(),
            _ => {
                let data: Arc<[f32]> = self.bed.raster(spec, self.origin).data.into();
                self.cached = Some((*spec, data.clone()));
                data
            }
        }
    }

    /// Turns the depths `out` of `spec`'s cells into the free surface where `spec` asks for it.
    pub fn onto(&mut self, spec: &RasterSpec, out: &mut [f32]) {
        if spec.height == Height::Surface {
            let bed = self.raster(spec);
            out.iter_mut().zip(bed.iter()).for_each(|(h, b)| *h += b);
        }
    }
}

/// How the bed term reads the ground's slope at a particle: the key `solver.bed_slope`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BedSlope {
    /// `∇b(x_i)`: the exact gradient at the particle (the layers' own, the heightmap's bilinear
    /// patch's). With eq. (20) it is the force of the energy `Σ g V_i (h_i/2 + b(x_i))`. The
    /// default: it costs a few flops per particle.
    #[default]
    Point,
    /// `∇(W ∗ b)(x_i)`: the gradient of the bed smoothed by the kernel the summed height (13)
    /// smooths the depth with, on a stencil of the seeding lattice's spacing, mirrored at walls
    /// as the wall images mirror the water. A lake at rest then balances to the particle sum's
    /// own accuracy, at walls too, 10–100× stiller than `Point`, for two evaluations of the bed
    /// per stencil point (about 2.4× the step of a bare pond on the CPU; docs/terrain.md).
    Kernel,
}

impl BedSlope {
    /// Every choice, in the order help texts list them.
    pub const ALL: [BedSlope; 2] = [BedSlope::Point, BedSlope::Kernel];
}

crate::keyword_names!(BedSlope { Point => "point", Kernel => "kernel" });

/// The stencil of [`BedSlope::Kernel`] in units of `H`: per point `ŷ` of the half-disc `|ŷ| < 1`
/// on the lattice of step `1 / smoothing_ratio` (`ŷ_y > 0`, or `ŷ_y = 0` and `ŷ_x > 0`), the
/// weight `Ĝ = κ ∇W(ŷ)` of `∇b ≈ Σ (b(x − ŷH) − b(x + ŷH)) Ĝ / H`. `κ` makes a plane's slope exact
/// (`Σ −2 ŷ_x Ĝ_x = 1`); pairing `±ŷ` makes a level bed's an exact zero. `[ŷ_x, ŷ_y, Ĝ_x, Ĝ_y]`.
pub fn bed_stencil(choice: crate::sph::KernelChoice, smoothing_ratio: f64) -> Vec<[f32; 4]> {
    let unit = crate::sph::KernelSet::new(choice, 1.0);
    let n = smoothing_ratio.ceil() as i64;
    let mut points = Vec::new();
    for j in 0..=n {
        for i in -n..=n {
            if j == 0 && i <= 0 {
                continue;
            }
            let y = DVec2::new(i as f64, j as f64) / smoothing_ratio;
            if y.length_squared() >= 1.0 {
                continue;
            }
            points.push((y, unit.grad_over_r(y.length_squared() as f32) as f64));
        }
    }
    let moment: f64 = points.iter().map(|(y, f)| -2.0 * f * y.x * y.x).sum();
    points.iter().map(|(y, f)| [y.x as f32, y.y as f32, (f * y.x / moment) as f32, (f * y.y / moment) as f32]).collect()
}

/// Most points of a [`bed_stencil`]: `smoothing_ratio ≤ 8` gives at most 98 (`MAX_STENCIL` in
/// `shaders/terrain.wgsl`, which holds the stencil's elevations in arrays of this size).
pub const MAX_STENCIL: usize = 128;

/// `c` reflected into `[0, len]` across a wall at either end (the stencil's points beyond a
/// wall read the bed of their mirror image, as the wall images carry the water's height).
#[inline]
fn mirror(c: f32, len: f32, wall: bool) -> f32 {
    if !wall {
        return c;
    }
    let c = if c < 0.0 {
        -c
    } else if c > len {
        2.0 * len - c
    } else {
        c
    };
    c.clamp(0.0, len)
}

/// The bed relative to the domain minimum, in f32: what both backends evaluate per particle.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Bed {
    /// The heightmap, if any.
    pub map: Option<BedMap>,
    /// The analytic layers, added in order after the map.
    pub layers: Vec<BedLayer>,
}

impl Bed {
    /// `b` and `∇b` at `p` (relative to the domain minimum): the map first, then each layer
    /// added in order, as `bed_at` in `shaders/terrain.wgsl` sums them.
    #[inline]
    pub fn at(&self, p: Vec2) -> (f32, Vec2) {
        let (mut b, mut g) = self.map.as_ref().map_or((0.0, Vec2::ZERO), |m| m.at(p));
        for l in &self.layers {
            let (lb, lg) = l.at(p);
            b += lb;
            g = Vec2::new(g.x + lg.x, g.y + lg.y);
        }
        (b, g)
    }

    /// `b` at `p`, m.
    pub fn elevation(&self, p: Vec2) -> f32 {
        self.at(p).0
    }

    /// `b` at `p` less the planes' constants, which cancel in the kernel slope's differences
    /// (`bed_relief` in `shaders/terrain.wgsl`).
    fn relief(&self, p: Vec2) -> f32 {
        let mut b = self.map.as_ref().map_or(0.0, |m| m.at(p).0);
        for l in &self.layers {
            b += l.relief(p);
        }
        b
    }

    /// `∇b` at `p`.
    pub fn gradient(&self, p: Vec2) -> Vec2 {
        self.at(p).1
    }

    /// `∇(W ∗ b)` at `p` for the smoothing length `h` ([`BedSlope::Kernel`]) on `stencil`
    /// ([`bed_stencil`]), in a domain of `size` with walls on the axes `walls` says; the
    /// operations of `kernel_slope` in `shaders/terrain.wgsl`, in order.
    pub fn kernel_gradient(&self, p: Vec2, h: f32, stencil: &[[f32; 4]], size: Vec2, walls: [bool; 2]) -> Vec2 {
        let at = |x: f32, y: f32| self.relief(Vec2::new(mirror(x, size.x, walls[0]), mirror(y, size.y, walls[1])));
        let mut g = Vec2::ZERO;
        for q in &stencil[..stencil.len().min(MAX_STENCIL)] {
            let (dx, dy) = (q[0] * h, q[1] * h);
            let diff = at(p.x - dx, p.y - dy) - at(p.x + dx, p.y + dy);
            g = Vec2::new(g.x + diff * q[2], g.y + diff * q[3]);
        }
        Vec2::new(g.x / h, g.y / h)
    }

    /// The bed at the centres of `spec`'s cells, for a domain whose minimum is `origin`: what
    /// `terrain.npy` and renderers' ground maps hold, cell for cell with the height field.
    pub fn raster(&self, spec: &RasterSpec, origin: DVec2) -> HeightField {
        let data = (0..spec.ny)
            .flat_map(|j| (0..spec.nx).map(move |i| (j, i)))
            .map(|(j, i)| self.elevation((spec.centre(i, j) - origin).as_vec2()))
            .collect();
        HeightField::new(spec, data)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The central difference of `b` at `p` along both axes, step `e`, in f64 of the f32 values.
    fn numeric_gradient(b: impl Fn(Vec2) -> f32, p: Vec2, e: f32) -> DVec2 {
        let d = |a: Vec2| (b(p + a * e) as f64 - b(p - a * e) as f64) / (2.0 * e as f64);
        DVec2::new(d(Vec2::X), d(Vec2::Y))
    }

    fn bed_of(layers: &[Layer]) -> Bed {
        Terrain::new(None, layers.to_vec()).unwrap().bed(DVec2::ZERO)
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
            let bed = bed_of(&[*l]);
            for p in [[5.0, 5.0], [5.3, 4.6], [5.9, 5.2], [6.5, 5.0], [1.0, 9.0], [8.9, 5.1]] {
                let p = Vec2::from(p);
                // A step of 1 cm: the f32 elevations' rounding over it stays below 1e-5, the
                // difference's own error (the step squared times the third derivative over 6) below 2e-4.
                let (exact, fd) = (bed.gradient(p).as_dvec2(), numeric_gradient(|q| bed.elevation(q), p, 1e-2));
                assert!((exact - fd).length() < 5e-4, "{l:?} at {p}: gradient {exact} against {fd}");
            }
        }
        let plane = bed_of(&layers[..1]);
        assert!((plane.elevation(Vec2::new(1.0, 2.0)) - 0.3).abs() < 1e-7);
        assert!((plane.elevation(Vec2::new(3.0, 2.0)) - 0.4).abs() < 1e-6);
        let bump = bed_of(&layers[1..2]);
        assert_eq!(bump.elevation(Vec2::new(5.0, 5.0)), 0.3, "the top");
        assert_eq!(bump.elevation(Vec2::new(6.0, 5.0)), 0.0, "the foot");
        assert_eq!(bump.gradient(Vec2::new(5.0, 5.0)), Vec2::ZERO, "flat on top");
        assert!(bump.gradient(Vec2::new(5.9999, 5.0)).length() < 1e-3, "and at the foot");
        let bowl = bed_of(&layers[3..]);
        assert_eq!(bowl.elevation(Vec2::new(5.0, 5.0)), -1.0, "the bottom");
        assert!(bowl.elevation(Vec2::new(9.0, 5.0)).abs() < 1e-6, "0 at the radius");
        assert!(bowl.elevation(Vec2::new(10.0, 5.0)) > 0.0, "rising beyond it");
        // Layers add up.
        let all = bed_of(&layers);
        let p = Vec2::new(5.3, 4.6);
        let sum: f32 = layers.iter().map(|l| bed_of(&[*l]).elevation(p)).sum();
        assert!((all.elevation(p) - sum).abs() < 1e-6);
    }

    /// The bed a solver evaluates is the terrain moved by the domain minimum.
    #[test]
    fn the_bed_is_the_terrain_relative_to_the_domain_minimum() {
        let layers = vec![
            Layer::Plane { origin: [1.0, 2.0], elevation: 0.3, slope: [0.05, -0.02] },
            Layer::Bump { center: [5.0, 5.0], radius: 1.0, height: 0.3 },
        ];
        let map = Heightmap::new("m", 2, 2, DVec2::new(4.0, 4.0), DVec2::new(6.0, 6.0), vec![0.0, 0.2, 0.4, 0.6]);
        let t = Terrain::new(Some(map.unwrap()), layers).unwrap();
        let origin = DVec2::new(3.0, 2.5);
        let (world, local) = (t.bed(DVec2::ZERO), t.bed(origin));
        for p in [[5.2, 4.9], [4.5, 5.5], [0.0, 0.0], [7.0, 7.0]] {
            let p = DVec2::from(p);
            let (w, l) = (world.at(p.as_vec2()), local.at((p - origin).as_vec2()));
            assert!((w.0 - l.0).abs() < 1e-6 && (w.1 - l.1).length() < 1e-5, "at {p}: {w:?} against {l:?}");
        }
    }

    /// Bilinear: the map's values at its centres, linear between them, its patch gradient
    /// inside, and clamped (flat) beyond its span.
    #[test]
    fn a_heightmap_is_bilinear_between_centres_and_flat_beyond() {
        // 3 × 2 cells over x 0..2, y 0..1: b = 0.5 x + 0.25 y + 0.1 x y exactly at the centres.
        let f = |x: f32, y: f32| 0.5 * x + 0.25 * y + 0.1 * x * y;
        let data: Vec<f32> = (0..2).flat_map(|j| (0..3).map(move |i| f(i as f32, j as f32))).collect();
        let m = Heightmap::new("terrain.heightmap", 3, 2, DVec2::ZERO, DVec2::new(2.0, 1.0), data).unwrap();
        let bed = Terrain::new(Some(m), vec![]).unwrap().bed(DVec2::ZERO);
        for (x, y) in [(0.0, 0.0), (1.0, 1.0), (2.0, 0.0), (0.5, 0.5), (1.25, 0.75), (1.9, 0.1)] {
            let p = Vec2::new(x, y);
            assert!((bed.elevation(p) - f(x, y)).abs() < 1e-6, "at {p}: {} against {}", bed.elevation(p), f(x, y));
            if x > 0.0 && x < 2.0 && y > 0.0 && y < 1.0 {
                let fd = numeric_gradient(|q| bed.elevation(q), p, 1e-3);
                assert!((bed.gradient(p).as_dvec2() - fd).length() < 1e-4, "at {p}: {} against {fd}", bed.gradient(p));
            }
        }
        // Beyond the span the edge values continue, flat along the clamped axis.
        assert!((bed.elevation(Vec2::new(-3.0, 0.5)) - f(0.0, 0.5)).abs() < 1e-6);
        assert!((bed.elevation(Vec2::new(7.0, 4.0)) - f(2.0, 1.0)).abs() < 1e-6);
        let g = bed.gradient(Vec2::new(-3.0, 0.5));
        assert_eq!(g.x, 0.0);
        assert!((g.y - 0.25).abs() < 1e-6, "{g}");
    }

    /// A 16-bit greyscale PNG reads as `offset + scale · v / 65535`, its top row at `max.y`;
    /// a `.npy` as `offset + scale · value`.
    #[test]
    fn png_and_npy_heightmaps_read_with_scale_and_offset() {
        let (w, h) = (3u32, 2u32);
        let mut png_bytes = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut png_bytes, w, h);
            enc.set_color(png::ColorType::Grayscale);
            enc.set_depth(png::BitDepth::Sixteen);
            let mut writer = enc.write_header().unwrap();
            // Top row (y = max): 0, 32768, 65535; bottom row: all 0.
            let rows: [[u16; 3]; 2] = [[0, 32768, 65535], [0, 0, 0]];
            let bytes: Vec<u8> = rows.iter().flatten().flat_map(|v| v.to_be_bytes()).collect();
            writer.write_image_data(&bytes).unwrap();
        }
        let span = (DVec2::ZERO, DVec2::new(2.0, 1.0));
        let m = Heightmap::from_bytes("terrain.heightmap", &png_bytes, span, 2.0, -1.0).unwrap();
        assert_eq!((m.nx, m.ny), (3, 2));
        assert_eq!(&m.data[..3], &[-1.0; 3], "the image's bottom row is row 0");
        assert_eq!(m.data[5], 1.0, "white is offset + scale");
        assert!((m.data[4] - (-1.0 + 2.0 * 32768.0 / 65535.0) as f32).abs() < 1e-6);

        let mut npy = Vec::new();
        crate::field::write_npy_f32(&mut npy, &[2, 3], &[0.0, 0.1, 0.2, 0.3, 0.4, 0.5]).unwrap();
        let m = Heightmap::from_bytes("terrain.heightmap", &npy, span, 10.0, 1.0).unwrap();
        assert_eq!((m.nx, m.ny), (3, 2), "[ny, nx]: rows along y");
        assert!((m.data[4] - 5.0).abs() < 1e-6);

        let mut rgb = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut rgb, 1, 1);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            enc.write_header().unwrap().write_image_data(&[1, 2, 3]).unwrap();
        }
        let e = Heightmap::from_bytes("terrain.heightmap", &rgb, span, 1.0, 0.0).unwrap_err().to_string();
        assert!(e.contains("terrain.heightmap") && e.contains("greyscale"), "{e}");
        let e = Heightmap::from_bytes("terrain.heightmap", &npy, span, f64::NAN, 0.0).unwrap_err().to_string();
        assert!(e.contains("terrain.scale"), "{e}");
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
        says(Heightmap::from_bytes(key, &npy, (lo, hi), 1.0, 0.0), "2-D array");
        says(Heightmap::from_bytes(key, b"not numpy", (lo, hi), 1.0, 0.0), "magic");
        says(Heightmap::from_bytes(key, b"\x89PNG\r\n\x1a\nbroken", (lo, hi), 1.0, 0.0), "not a readable PNG");

        let e = Terrain::new(None, vec![Layer::Bump { center: [0.0, 0.0], radius: 0.0, height: 1.0 }]).unwrap_err();
        assert!(e.to_string().contains("terrain.layer[0].bump.radius"), "{e}");
        let e = Terrain::new(None, vec![Layer::Plane { origin: [0.0, f64::NAN], elevation: 0.0, slope: [0.0; 2] }])
            .unwrap_err();
        assert!(e.to_string().contains("terrain.layer[0].plane.origin"), "{e}");
        // Finite but absurd values, which would overflow the first step in f32 (the fuzzer's
        // find: an elevation of −1e308), are refused too.
        says(Heightmap::new(key, 2, 1, lo, hi, vec![0.0, -1e30]), "within ±1e4 m");
        says(Heightmap::new(key, 2, 1, lo, DVec2::new(1e-6, 1.0), vec![0.0, 1.0]), "steeper than 1e3");
        let refused = |layer: Layer, key: &str| {
            let e = Terrain::new(None, vec![layer]).unwrap_err().to_string();
            assert!(e.contains(key), "{e:?} should name {key}");
        };
        let plane = |elevation: f64, slope: f64| Layer::Plane { origin: [0.0; 2], elevation, slope: [slope, 0.0] };
        refused(plane(-1e308, 0.0), "terrain.layer[0].plane.elevation");
        refused(plane(0.0, 1e308), "terrain.layer[0].plane.slope");
        refused(Layer::Bump { center: [0.0; 2], radius: 1e-300, height: 0.15 }, "terrain.layer[0].bump.radius");
        refused(Layer::Bump { center: [1e308, 0.0], radius: 1.0, height: 0.15 }, "terrain.layer[0].bump.center");
        refused(Layer::Paraboloid { center: [0.0; 2], radius: 1.0, depth: 1e5 }, "terrain.layer[0].paraboloid.depth");
        refused(
            Layer::Paraboloid { center: [0.0; 2], radius: 1e-20, depth: 0.0 },
            "terrain.layer[0].paraboloid.radius",
        );
        assert!(Terrain::new(None, vec![plane(1e4, 1e3)]).is_ok(), "the bounds themselves are allowed");
        // A bowl steepens without end beyond its rim: held to the bounds over the domain.
        let bowl = Layer::Paraboloid { center: [0.0; 2], radius: 1.0, depth: 10.0 };
        assert!(bowl.check_over("terrain.layer[0]", DVec2::ZERO, DVec2::splat(20.0)).is_ok(), "slope 2·10·28/1 < 1e3");
        let e = bowl.check_over("terrain.layer[0]", DVec2::ZERO, DVec2::splat(100.0)).unwrap_err().to_string();
        assert!(e.contains("terrain.layer[0].paraboloid.radius") && e.contains("steeper"), "{e}");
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
        assert!((t.bed(DVec2::ZERO).elevation(Vec2::new(5.0, 5.0)) - (0.25 + 0.3 - 1.0)).abs() < 1e-6);
        assert!(
            toml::from_str::<Doc>("[[layer]]\nbump = { center = [0.0, 0.0], radius = 1.0, hieght = 1.0 }\n").is_err()
        );
    }
}
