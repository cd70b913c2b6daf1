//! The step is assembled from the passes a scene's effects call for, and nothing else runs.

#[macro_use]
mod common;

use common::*;
use swp::scene::{preset, Boundary, Integrator};
use swp::solver::{Pass, StepStats};
use swp::sph::KernelChoice;
use swp::terrain::Layer;

/// The step passes that only an effect turns on (walls, viscosity, objects, terrain, leapfrog).
const OPTIONAL_PASSES: [Pass; 8] = [
    Pass::WallHeight,
    Pass::WallPressure,
    Pass::Viscosity,
    Pass::ObjectMove,
    Pass::ObjectGrid,
    Pass::ObjectForce,
    Pass::Terrain,
    Pass::Kick,
];

/// How often `pass` did work: on the GPU the compute dispatches it recorded (a pass in the
/// plan whose recording dispatched nothing counts 0, whatever the plan says), or for a pass the
/// GPU fuses into another (`swp::solver::gpu::FUSED`) and that dispatched nothing of its own
/// the runs that other pass's dispatches covered (a leapfrog time step, which dispatches once in
/// the prime, counts that one); on the CPU the times it ran.
fn work(b: &Backend, s: &StepStats, pass: Pass) -> u64 {
    let fused = swp::solver::gpu::FUSED.iter().find(|(fused, _)| *fused == pass);
    match (b.name, fused) {
        ("gpu", Some((_, into))) if s.dispatches(pass) == 0 => s.runs(pass).min(s.dispatches(*into)),
        ("gpu", _) => s.dispatches(pass),
        _ => s.runs(pass),
    }
}

/// On the GPU every pass that ran recorded at least one dispatch each time, and commands
/// only in passes that ran, but for a pass whose work another pass's dispatch does
/// (`swp::solver::gpu::FUSED`): that one may record nothing (the time step of a leapfrog scene
/// records its dispatch in the prime only), and the pass it is fused into did record.
fn dispatches_match_runs(b: &Backend, s: &StepStats) {
    for pass in Pass::ALL {
        let (runs, dispatches, commands) = (s.runs(pass), s.dispatches(pass), s.commands(pass));
        let into = swp::solver::gpu::FUSED.iter().find(|(fused, into)| *fused == pass && s.runs(*into) > 0);
        match b.name {
            "gpu" if into.is_some() && dispatches < runs => {
                let into = into.unwrap().1;
                assert!(dispatches <= 1, "{}: fused, yet {dispatches} dispatches", pass.name());
                assert!(s.dispatches(into) >= s.runs(into), "{} (fused into {})", pass.name(), into.name());
            }
            "gpu" => {
                assert!(dispatches >= runs, "{}: {runs} runs recorded {dispatches} dispatches", pass.name());
                assert!(commands >= dispatches, "{}: {commands} commands, {dispatches} dispatches", pass.name());
                assert_eq!(runs == 0, commands == 0, "{}: {runs} runs, {commands} commands", pass.name());
            }
            _ => assert_eq!((dispatches, commands), (0, 0), "the CPU records no GPU commands"),
        }
    }
}

backend_tests! {
    fn a_bare_scene_runs_no_optional_pass(b) {
        let mut scene = channel(
            settings(0.04, 2.0, KernelChoice::Consistent, Integrator::SymplecticEuler),
            vec![rect([0.0, 0.0], [5.0, 1.0], 1.0)],
        );
        scene.domain.boundary_x = Boundary::Periodic;
        let mut solver = b.solver(&scene);
        for _ in 0..10 {
            solver.step(f64::INFINITY).unwrap();
        }
        let s = solver.stats();
        for pass in OPTIONAL_PASSES.into_iter().chain([Pass::Raster]) {
            assert_eq!(work(&b, s, pass), 0, "{} ran in a scene without its effect", pass.name());
        }
        for pass in [Pass::Integrate, Pass::Height, Pass::Pressure, Pass::TimeStep] {
            assert!(work(&b, s, pass) >= 10, "{} did not run", pass.name());
        }
        dispatches_match_runs(&b, s);
    }
}

backend_tests! {
    fn each_effect_adds_its_passes(b) {
        let mut scene = preset("pond-boat").unwrap().scene().unwrap();
        scene.solver.viscosity = 1e-3;
        scene.solver.integrator = Integrator::Leapfrog;
        scene.terrain.layers = vec![Layer::Bump { center: [2.0, 2.0], radius: 0.5, height: 0.02 }];
        let mut solver = b.solver(&scene);
        for _ in 0..5 {
            solver.step(f64::INFINITY).unwrap();
        }
        let s = solver.stats();
        for pass in OPTIONAL_PASSES {
            assert!(work(&b, s, pass) >= 5, "{} did not run", pass.name());
        }
        assert_eq!(work(&b, s, Pass::Raster), 0, "nobody asked for a height field");
        dispatches_match_runs(&b, s);
        let names: Vec<&str> = s.passes().iter().map(|p| p.name).collect();
        assert!(names.contains(&"viscosity") && names.contains(&"object-force") && names.contains(&"terrain"));
    }
}

backend_tests! {
    fn a_moving_object_pushes_water_up_ahead_and_down_behind(b) {
        let scene = preset("pond-boat").unwrap().scene().unwrap();
        let mut solver = b.solver(&scene);
        solver.advance_to(0.6, &mut |_| {}).unwrap();
        let boat = solver.object_motion(0).unwrap().position;
        assert!((boat.x - 1.4).abs() < 1e-6, "boat at {boat}");
        let depth = 0.3;
        let mean_h = |x0: f64, x1: f64| {
            let ps: Vec<_> = solver
                .particles()
                .unwrap()
                .into_iter()
                .filter(|p| (p[0] as f64) > x0 && (p[0] as f64) < x1 && (p[1] as f64 - 2.0).abs() < 0.08)
                .collect();
            ps.iter().map(|p| p[2] as f64).sum::<f64>() / ps.len() as f64
        };
        let ahead = mean_h(boat.x + 0.3, boat.x + 0.45);
        let behind = mean_h(boat.x - 0.45, boat.x - 0.3);
        assert!(ahead > depth * 1.01, "ahead of the boat: {ahead}");
        assert!(behind < depth * 0.99, "behind the boat: {behind}");
    }
}
