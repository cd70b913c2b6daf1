//! The scenes the benchmarks and the validation suites share, built in code so that their
//! size follows the arguments instead of a preset file.

use crate::scene::{Boundary, Domain, OutputSettings, Scene, SolverSettings, WaterBody};

/// The dam-break-like scene of `swp bench step`: a block of about `particles` particles
/// 1 m deep against the left wall of a walled basin twice its length, so the step includes
/// walls, a dry front and a rarefaction.
pub fn dam_break_scene(particles: usize, solver: SolverSettings) -> Scene {
    let s = solver.spacing;
    let nx = (particles as f64).sqrt().ceil().max(4.0);
    let ny = (particles as f64 / nx).ceil().max(4.0);
    let (lx, ly) = (nx * s, ny * s);
    Scene {
        domain: Domain { min: [0.0, 0.0], max: [2.0 * lx, ly], boundary_x: Boundary::Wall, boundary_y: Boundary::Wall },
        solver,
        water: vec![WaterBody::rect([0.0, 0.0], [lx, ly], 1.0)],
        object: vec![],
        output: OutputSettings::default(),
        terrain: Default::default(),
    }
}

/// A 1D channel `length` long for the analytic problems: walls at the ends, periodic across,
/// 16 spacings wide; each body's rectangle spans the width.
pub fn channel(length: f64, solver: SolverSettings, water: Vec<WaterBody>) -> Scene {
    let width = 16.0 * solver.spacing;
    let water = water
        .into_iter()
        .map(|mut w| {
            if let Some(r) = w.rect.as_mut() {
                r.max[1] = width;
            }
            w
        })
        .collect();
    Scene {
        domain: Domain {
            min: [0.0, 0.0],
            max: [length, width],
            boundary_x: Boundary::Wall,
            boundary_y: Boundary::Periodic,
        },
        solver,
        water,
        object: vec![],
        output: OutputSettings::default(),
        terrain: Default::default(),
    }
}
