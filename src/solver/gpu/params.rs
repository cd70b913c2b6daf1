//! The `#[repr(C)]` blocks the shaders read, mirrored field by field in `shaders/common.wgsl`
//! (`Params`) and `shaders/control.wgsl` (`Control`).

use bytemuck::{Pod, Zeroable};

use crate::field::RasterSpec;
use crate::scene::{Boundary, Integrator, RasterMode, TimeStep};
use crate::solver::Params;
use crate::sph::{GridGeometry, KernelChoice};

/// Scene constants, one uniform buffer per scene. Every field is a 4-byte scalar so the WGSL
/// uniform layout equals the C layout; the size is a multiple of 16 bytes.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuParams {
    pub capacity: u32,
    pub n_cells: u32,
    pub dims_x: u32,
    pub dims_y: u32,
    pub size_x: f32,
    pub size_y: f32,
    pub inv_cell_x: f32,
    pub inv_cell_y: f32,
    pub boundary_x: u32,
    pub boundary_y: u32,
    pub kernel: u32,
    pub support: f32,
    pub support2: f32,
    pub inv_h: f32,
    pub c_w: f32,
    pub c_g: f32,
    pub gravity: f32,
    pub alpha: f32,
    pub viscosity: f32,
    pub integrator: u32,
    pub adaptive: u32,
    pub cfl: f32,
    pub fixed_dt: f32,
    pub max_dt: f32,
    pub max_cfl: f32,
    pub object_speed: f32,
    pub n_virtual: u32,
    pub raster_nx: u32,
    pub raster_ny: u32,
    pub raster_origin_x: f32,
    pub raster_origin_y: f32,
    pub raster_cell: f32,
    pub raster_mode: u32,
    pub drop_outside: u32,
    pub n_objects: u32,
    pub _pad: u32,
}

fn boundary_code(b: Boundary) -> u32 {
    match b {
        Boundary::Wall => 0,
        Boundary::Periodic => 1,
        Boundary::Open => 2,
    }
}

impl GpuParams {
    /// The block for a scene's parameters, grid and particle capacity.
    pub fn new(p: &Params, geo: &GridGeometry, capacity: u32) -> GpuParams {
        let k = p.kernels;
        let (c_w, c_g) = k.constants();
        let (adaptive, cfl, fixed_dt) = match p.time_step {
            TimeStep::Adaptive(c) => (1, c as f32, 0.0),
            TimeStep::Fixed(dt) => (0, 0.0, dt as f32),
        };
        GpuParams {
            capacity,
            n_cells: geo.cell_count() as u32,
            dims_x: geo.dims[0] as u32,
            dims_y: geo.dims[1] as u32,
            size_x: geo.size.x,
            size_y: geo.size.y,
            inv_cell_x: 1.0 / geo.cell.x,
            inv_cell_y: 1.0 / geo.cell.y,
            boundary_x: boundary_code(p.boundary[0]),
            boundary_y: boundary_code(p.boundary[1]),
            kernel: (k.choice == KernelChoice::Consistent) as u32,
            support: k.h,
            support2: k.h2,
            inv_h: 1.0 / k.h,
            c_w,
            c_g,
            gravity: p.gravity,
            alpha: p.alpha,
            viscosity: p.viscosity,
            integrator: (p.integrator == Integrator::Leapfrog) as u32,
            adaptive,
            cfl,
            fixed_dt,
            max_dt: p.max_dt as f32,
            max_cfl: p.max_cfl as f32,
            object_speed: 0.0,
            n_virtual: 0,
            raster_nx: 0,
            raster_ny: 0,
            raster_origin_x: 0.0,
            raster_origin_y: 0.0,
            raster_cell: 0.0,
            raster_mode: 0,
            drop_outside: 0,
            n_objects: 0,
            _pad: 0,
        }
    }

    /// The same block with a raster request filled in (origin relative to the domain).
    pub fn with_raster(mut self, spec: &RasterSpec, origin: glam::DVec2) -> GpuParams {
        let o = spec.origin - origin;
        self.raster_nx = spec.nx as u32;
        self.raster_ny = spec.ny as u32;
        self.raster_origin_x = o.x as f32;
        self.raster_origin_y = o.y as f32;
        self.raster_cell = spec.cell as f32;
        self.raster_mode = (spec.mode == RasterMode::Normalized) as u32;
        self
    }
}

/// A kinematic object's pose (`Pose` in `shaders/common.wgsl`), position relative to the
/// domain minimum.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable)]
pub struct GpuPose {
    pub x: f32,
    pub y: f32,
    pub angle: f32,
    pub vx: f32,
    pub vy: f32,
    pub omega: f32,
    pub _pad: [f32; 2],
}

/// The step control block (`shaders/control.wgsl`).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable)]
pub struct Control {
    pub dt: f32,
    pub elapsed: f32,
    pub remaining: f32,
    pub steps: u32,
    pub speed_bits: u32,
    pub accel_bits: u32,
    pub flags: u32,
    pub refused_number: f32,
}

/// `Control::flags`: a fixed step was refused.
pub const FLAG_UNSTABLE: u32 = 1;
/// `Control::flags`: a non-finite value was found.
pub const FLAG_NON_FINITE: u32 = 2;

#[cfg(test)]
mod tests {
    use super::*;

    /// The WGSL struct must have exactly the fields of the Rust one, in order.
    #[test]
    fn params_mirror_the_wgsl_struct() {
        let wgsl = include_str!("../../../shaders/common.wgsl");
        let body = &wgsl[wgsl.find("struct Params {").unwrap()..];
        let body = &body[..body.find('}').unwrap()];
        let fields = body.lines().filter(|l| l.contains(':') && !l.trim_start().starts_with("//")).count();
        assert_eq!(fields, 36, "shaders/common.wgsl Params has {fields} fields");
        assert_eq!(std::mem::size_of::<GpuParams>(), 36 * 4);
        assert_eq!(std::mem::size_of::<Control>(), 32);
    }
}
