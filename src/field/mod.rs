//! Height fields: the regular grid renderers and outputs read, rastered from particles by a
//! gather over the neighbour grid.

pub mod codec;
mod npy;
pub mod raster;

pub use npy::{read_npy_f32, write_npy_f32, NpyArray, NpyError};
pub use raster::PointSample;

use glam::DVec2;
use serde::Serialize;

use crate::scene::{RasterMode, Scene};

/// Which cells to raster and how.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RasterSpec {
    /// World position of the lower-left corner of cell (0, 0), m.
    pub origin: DVec2,
    /// Cell size, m.
    pub cell: f64,
    /// Columns.
    pub nx: usize,
    /// Rows.
    pub ny: usize,
    /// Plain sum or Shepard-normalised.
    pub mode: RasterMode,
    /// The water's depth, or the free surface `h + b` over terrain (the bed where it is dry).
    pub height: Height,
}

/// What a height field holds: the water's depth `h` (the default, and all there is over a flat
/// bed) or the free-surface elevation `h + b`, which over dry ground is the ground.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Height {
    /// `h`, m.
    #[default]
    Depth,
    /// `h + b`, m above the scene's datum.
    Surface,
}

impl RasterSpec {
    /// Cells of `cell` covering `[min, max]` (the last row and column may overhang by less
    /// than half a cell).
    pub fn covering(min: DVec2, max: DVec2, cell: f64, mode: RasterMode) -> RasterSpec {
        let n = |len: f64| ((len / cell).round() as usize).max(1);
        RasterSpec { origin: min, cell, nx: n(max.x - min.x), ny: n(max.y - min.y), mode, height: Height::Depth }
    }

    /// The `[output]` raster of a validated scene.
    pub fn of_scene(scene: &Scene) -> RasterSpec {
        let (lo, hi) = scene.output_region();
        RasterSpec::covering(lo.into(), hi.into(), scene.output_cell(), scene.output.raster)
    }

    /// The same cells holding `height`.
    pub fn with_height(self, height: Height) -> RasterSpec {
        RasterSpec { height, ..self }
    }

    /// Whether `other` covers the same cells (whatever they hold and however rastered).
    pub fn same_cells(&self, other: &RasterSpec) -> bool {
        (self.origin, self.cell, self.nx, self.ny) == (other.origin, other.cell, other.nx, other.ny)
    }

    /// World position of the centre of cell `(i, j)`: `origin + (i + ½, j + ½) · cell`.
    pub fn centre(&self, i: usize, j: usize) -> DVec2 {
        self.origin + (DVec2::new(i as f64, j as f64) + 0.5) * self.cell
    }
}

/// The first frame time on the grid `k / rate` after `time`. Every stream and shared-memory
/// path of a rate shares the grid, so streams opened at different times still share each
/// frame's raster and encoding, and lock-step runs publish at the same simulated times.
pub fn next_due(time: f64, rate: f64) -> f64 {
    ((time * rate + 1e-6).floor() + 1.0) / rate
}

/// A rastered height field, row-major: `data[j * nx + i]` is the height at the centre of
/// column `i`, row `j`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HeightField {
    /// World position of the lower-left corner, m.
    pub origin: [f64; 2],
    /// Cell size, m.
    pub cell: f64,
    /// Columns.
    pub nx: usize,
    /// Rows.
    pub ny: usize,
    /// Heights, m.
    #[serde(skip)]
    pub data: Vec<f32>,
}

impl HeightField {
    /// The field of `spec` with these values.
    pub fn new(spec: &RasterSpec, data: Vec<f32>) -> HeightField {
        debug_assert_eq!(data.len(), spec.nx * spec.ny);
        HeightField { origin: spec.origin.to_array(), cell: spec.cell, nx: spec.nx, ny: spec.ny, data }
    }

    /// Height at column `i`, row `j`.
    pub fn at(&self, i: usize, j: usize) -> f32 {
        self.data[j * self.nx + i]
    }

    /// Mean over each column (what a channel problem's 1D profile is).
    pub fn column_means(&self) -> Vec<f64> {
        (0..self.nx).map(|i| (0..self.ny).map(|j| self.at(i, j) as f64).sum::<f64>() / self.ny as f64).collect()
    }
}
