//! The `#[repr(C)]` blocks the shaders read, mirrored field by field in `shaders/common.wgsl`
//! (`Params`) and `shaders/control.wgsl` (`Control`).

use bytemuck::{Pod, Zeroable};

use crate::field::RasterSpec;
use crate::scene::{Boundary, Integrator, RasterMode, TimeStep};
use crate::solver::Params;
use crate::sph::smoothing::{height_sum_constants, FIRST_ITERATIONS, MIN_OMEGA};
use crate::sph::{GridGeometry, KernelChoice};
use crate::terrain::Bed;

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
    pub smoothing: u32,
    pub h0: f32,
    pub h_min: f32,
    pub h_cap: f32,
    pub rest_sum: f32,
    pub sum_w: f32,
    pub sum_rk: f32,
    pub solve_iterations: u32,
    pub solve_growth: f32,
    pub first_iterations: u32,
    pub min_omega: f32,
    pub wall_reach: f32,
    pub reach_cells_x: u32,
    pub reach_cells_y: u32,
    /// The step the host chose, in scenes with dynamic objects (it moves them before the
    /// GPU's step); 0: the GPU chooses (`choose_dt` in `shaders/integrate.wgsl`).
    pub host_dt: f32,
    /// Twice the largest extent of a dynamic object: how far beyond a workgroup's particles the
    /// push-out looks for objects (`shaders/object_push.wgsl`).
    pub push_reach: f32,
    /// What the sort carries beyond position, velocity, volume and id, and whether the count
    /// pass copies what the integrate pass does not move: `CARRY_*` and `COPY_UNMOVED` in
    /// `shaders/common.wgsl` ([`super::set::SortedSet`] sets it per set).
    pub sort_carry: u32,
    /// The optional terms the fused height and force dispatches add: `EFFECT_*` in
    /// `shaders/common.wgsl` (the plan's fixed-`H` wall passes and viscosity).
    pub effects: u32,
    pub _pad: [u32; 3],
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
        // The adaptive smoothing length's law; its first solve re-reads the heights at the
        // lengths there are (see `GpuSolver::from_seeding`), as the CPU's does.
        let (h_min, h_cap) = p.adaptive.map_or((k.h, k.h), |a| a.law.bounds());
        let (sum_w, sum_rk) = height_sum_constants(k.choice);
        let [reach_cells_x, reach_cells_y] = geo.cells_within(h_cap).map(|c| c as u32);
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
            smoothing: p.adaptive.is_some() as u32,
            h0: p.adaptive.map_or(k.h, |a| a.law.h0),
            h_min,
            h_cap,
            rest_sum: p.adaptive.map_or(0.0, |a| a.rest_sum),
            sum_w,
            sum_rk,
            solve_iterations: 0,
            solve_growth: 1.0,
            first_iterations: FIRST_ITERATIONS,
            min_omega: MIN_OMEGA,
            wall_reach: p.support(),
            reach_cells_x,
            reach_cells_y,
            host_dt: 0.0,
            push_reach: 0.0,
            sort_carry: 0,
            effects: 0,
            _pad: [0; 3],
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

/// An object's pose (`Pose` in `shaders/common.wgsl`), position relative to the domain
/// minimum: the pose at the batch's elapsed time `since`, which the GPU moves on at the
/// velocity.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable)]
pub struct GpuPose {
    pub x: f32,
    pub y: f32,
    pub angle: f32,
    pub vx: f32,
    pub vy: f32,
    pub omega: f32,
    pub since: f32,
    /// 1: the object's virtual particles past a periodic seam are its part across it (a
    /// dynamic object's); 0: they are dropped.
    pub wraps: u32,
}

/// A dynamic object's hull and mass (`Hull` in `shaders/common.wgsl`), for moving water out
/// of it: see the WGSL for the fields.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable)]
pub struct GpuHull {
    pub kind: u32,
    pub first: u32,
    pub count: u32,
    pub radius: f32,
    pub extent: f32,
    pub inv_mass: f32,
    pub inv_inertia: f32,
    pub scale: f32,
    pub scale_torque: f32,
}

/// `GpuHull::kind` 0 (the default) is an object water is not moved out of: a kinematic one.
/// `GpuHull::kind`: a convex polygon.
pub const HULL_POLYGON: u32 = 1;
/// `GpuHull::kind`: a disc.
pub const HULL_DISC: u32 = 2;
/// Words of each object's impulse sum (`IMPULSE_WORDS`): three 64-bit integers.
pub const IMPULSE_WORDS: usize = 6;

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
    /// The smallest `H_i` of the last signal pass, as f32 bits (adaptive smoothing length).
    pub smoothing_bits: u32,
    /// 1 from a step's integrate pass to its height pass (`shaders/step_close.wgsl`).
    pub stepping: u32,
}

impl Control {
    /// The block a solver starts with: no signal yet, and no smoothing length seen (`+∞`).
    pub fn new() -> Control {
        Control { smoothing_bits: f32::INFINITY.to_bits(), ..Control::default() }
    }
}

/// `Control::flags`: a fixed step was refused.
pub const FLAG_UNSTABLE: u32 = 1;
/// `Control::flags`: a non-finite value was found.
pub const FLAG_NON_FINITE: u32 = 2;

#[cfg(test)]
mod tests {
    use super::*;

    /// `(name, byte offset)` of each named field of a WGSL struct in `source`, and the
    /// struct's size, by WGSL's layout rules for the types these structs use (4-byte scalars,
    /// their atomics, and `vec2<f32>`). Padding fields (`_…`) count for the layout only.
    fn wgsl_layout(source: &str, name: &str) -> (Vec<(String, usize)>, usize) {
        let start = source.find(&format!("struct {name} {{")).unwrap_or_else(|| panic!("no struct {name}"));
        let body = &source[start..];
        let body = &body[body.find('{').unwrap() + 1..body.find('}').unwrap()];
        let (mut fields, mut offset, mut align_max) = (Vec::new(), 0usize, 4usize);
        for line in body.lines().map(|l| l.split("//").next().unwrap().trim()).filter(|l| !l.is_empty()) {
            let (field, ty) = line.trim_end_matches(',').split_once(':').expect("name: type");
            let (size, align) = match ty.trim() {
                "u32" | "f32" | "i32" | "atomic<u32>" | "atomic<i32>" => (4, 4),
                "vec2<f32>" | "vec2<u32>" => (8, 8),
                other => panic!("{name}.{field}: type {other} not handled"),
            };
            offset = offset.next_multiple_of(align);
            align_max = align_max.max(align);
            if !field.trim().starts_with('_') {
                fields.push((field.trim().to_string(), offset));
            }
            offset += size;
        }
        (fields, offset.next_multiple_of(align_max))
    }

    /// Each named field of a Rust struct with its offset.
    macro_rules! layout {
        ($t:ty: $($f:ident),* $(,)?) => {
            vec![$((stringify!($f).to_string(), std::mem::offset_of!($t, $f))),*]
        };
    }

    /// The WGSL structs must have the Rust ones' fields, by name, at the same offsets, and
    /// the same size: a field renamed, moved, added or dropped on either side fails.
    #[test]
    fn params_pose_hull_and_control_mirror_their_wgsl_structs() {
        let common = include_str!("../../../shaders/common.wgsl");
        let control = include_str!("../../../shaders/control.wgsl");
        let params = layout!(GpuParams: capacity, n_cells, dims_x, dims_y, size_x, size_y, inv_cell_x, inv_cell_y,
            boundary_x, boundary_y, kernel, support, support2, inv_h, c_w, c_g, gravity, alpha, viscosity,
            integrator, adaptive, cfl, fixed_dt, max_dt, max_cfl, object_speed, n_virtual, raster_nx, raster_ny,
            raster_origin_x, raster_origin_y, raster_cell, raster_mode, drop_outside, n_objects, smoothing, h0,
            h_min, h_cap, rest_sum, sum_w, sum_rk, solve_iterations, solve_growth, first_iterations, min_omega,
            wall_reach, reach_cells_x, reach_cells_y, host_dt, push_reach, sort_carry,
            effects);
        let pose = layout!(GpuPose: x, y, angle, vx, vy, omega, since, wraps);
        let hull = layout!(GpuHull: kind, first, count, radius, extent, inv_mass, inv_inertia, scale, scale_torque);
        let ctrl = layout!(Control: dt, elapsed, remaining, steps, speed_bits, accel_bits, flags, refused_number,
            smoothing_bits, stepping);
        for (name, source, rust, size) in [
            ("Params", common, params, std::mem::size_of::<GpuParams>()),
            ("Pose", common, pose, std::mem::size_of::<GpuPose>()),
            ("Hull", common, hull, std::mem::size_of::<GpuHull>()),
            ("Control", control, ctrl, std::mem::size_of::<Control>()),
        ] {
            let (wgsl, wgsl_size) = wgsl_layout(source, name);
            assert_eq!(rust, wgsl, "{name}: the Rust fields (left) and the WGSL fields (right) differ");
            assert_eq!(size, wgsl_size, "{name}: sizes differ");
        }
        assert_eq!(std::mem::size_of::<GpuParams>() % 16, 0, "a uniform buffer is a multiple of 16 bytes");
    }
}

/// The bed's header (`Bed` in `shaders/terrain.wgsl`); its layers and heightmap go in buffers
/// of their own.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable)]
pub struct GpuBed {
    pub map_min: [f32; 2],
    pub map_inv_cell: [f32; 2],
    pub map_nx: u32,
    pub map_ny: u32,
    pub n_layers: u32,
    pub has_map: u32,
    pub n_stencil: u32,
    pub _pad: [u32; 3],
}

impl GpuBed {
    /// The header of `bed` with a kernel stencil of `n_stencil` points (0 for the point slope).
    pub fn of(bed: &Bed, n_stencil: usize) -> GpuBed {
        let m = bed.map.as_ref();
        GpuBed {
            map_min: m.map_or([0.0; 2], |m| m.min.to_array()),
            map_inv_cell: m.map_or([0.0; 2], |m| m.inv_cell.to_array()),
            map_nx: m.map_or(0, |m| m.nx),
            map_ny: m.map_or(0, |m| m.ny),
            n_layers: bed.layers.len() as u32,
            has_map: m.is_some() as u32,
            n_stencil: n_stencil as u32,
            _pad: [0; 3],
        }
    }
}
