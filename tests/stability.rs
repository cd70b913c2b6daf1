//! Hard cases that must stay numerically stable: no NaN, no blow-up, no lost water. Written
//! once over every backend.

#[macro_use]
mod common;

use common::*;
use proptest::prelude::*;
use swp::scene::{
    preset, Boundary, CircleKeys, Domain, Integrator, ObjectSpec, OutputSettings, Scene, SolverSettings, WaterBody,
};
use swp::solver::{CpuSolver, Solver, StepError};
use swp::sph::{KernelChoice, LatticeKind, Smoothing};

/// The settings every hard case runs on at `spacing`: both kernels at the paper's `H/s = 2`
/// (CFL 0.25), the defaults (`balanced`: `H/s = 4`, CFL 0.5), whose longer step is the one a
/// scene without a preset takes, the hex lattice at the defaults but for a ratio where it
/// is stable at rest (`H/s = 4.5`, docs/validation.md), and the adaptive smoothing length at
/// the defaults.
fn configs(spacing: f64) -> Vec<(String, SolverSettings)> {
    let mut all: Vec<(String, SolverSettings)> = KERNELS
        .iter()
        .map(|&k| (format!("{k:?} H/s 2"), settings(spacing, 2.0, k, Integrator::SymplecticEuler)))
        .collect();
    let defaults = SolverSettings { spacing, ..SolverSettings::default() };
    all.push((
        "hex H/s 4.5".into(),
        SolverSettings { lattice: LatticeKind::Hex, smoothing_ratio: 4.5, ..defaults.clone() },
    ));
    all.push(("adaptive".into(), SolverSettings { smoothing: Smoothing::Adaptive, ..defaults.clone() }));
    all.push(("defaults".into(), defaults));
    all
}

/// Runs `until` and checks the water is finite, inside, and of constant volume.
fn run_sane(b: &Backend, scene: &Scene, until: f64, what: &str) -> Box<dyn Solver> {
    let mut solver = b.solver(scene);
    let v0 = solver.diagnostics().unwrap().volume;
    solver.advance_to(until, &mut |_| {}).unwrap_or_else(|e| panic!("{what}: {e}"));
    let d = solver.diagnostics().unwrap();
    assert!(((d.volume + d.outflow_volume) - v0).abs() <= 1e-9 * v0, "{what}: volume {v0} -> {}", d.volume);
    assert_sane(solver.as_ref(), scene, what);
    solver
}

backend_tests! {
    fn dry_front_thins_out_and_reflects_without_blowing_up(b) {
        for (what, solver) in configs(0.04) {
            let scene = channel(solver, vec![rect([0.0, 0.0], [5.0, 1.0], 1.0)]);
            // Past the front reaching the far wall at ~0.8 s and reflecting.
            let solver = run_sane(&b, &scene, 2.0, &format!("{what} dry front"));
            let max_speed = solver.diagnostics().unwrap().max_speed;
            assert!(max_speed < 20.0, "{what}: max speed {max_speed}");
        }
    }
}

backend_tests! {
    /// Two particles at one point feel no force from each other (the pair direction is undefined
    /// at r = 0, so both kernels give zero), so they move as one particle of twice the volume.
    /// What must hold is that the doubled particle does not blow up its neighbourhood.
    fn two_particles_at_one_point_stay_stable(b) {
        for (what, solver) in configs(0.025) {
            let scene = basin([0.5, 0.5], 0.3, solver);
            let mut seeding = scene.seed().unwrap();
            let p = &mut seeding.particles;
            let (x, v, vol) = (p.pos[50], p.vel[50], p.vol[50]);
            let id = p.len() as u32;
            p.push(x, v, vol, id);
            let mut solver = b.seeded(&scene, seeding);
            let v0 = solver.diagnostics().unwrap().volume;
            solver.advance_to(1.0, &mut |_| {}).unwrap();
            assert_sane(solver.as_ref(), &scene, "coincident");
            let d = solver.diagnostics().unwrap();
            assert_eq!(d.volume, v0);
            let c = (9.81f64 * 0.3).sqrt();
            assert!(d.max_speed < 0.5 * c, "{what}: the doubled particle stirred the basin to {}", d.max_speed);
        }
    }
}

backend_tests! {
    fn depth_ratio_of_a_thousand_to_one(b) {
        for (what, solver) in configs(0.02) {
            let scene = channel(solver, vec![rect([0.0, 0.0], [5.0, 1.0], 1.0), rect([5.0, 0.0], [10.0, 1.0], 0.001)]);
            run_sane(&b, &scene, 0.5, &format!("{what} 1000:1"));
        }
    }
}

backend_tests! {
    /// The preset runs on the defaults (`H/s = 4`), with either kernel and either smoothing
    /// length.
    fn object_faster_than_the_waves(b) {
        for (kernel, smoothing) in KERNELS.into_iter().flat_map(|k| Smoothing::ALL.map(move |s| (k, s))) {
            let mut scene = preset("pond-boat").unwrap().scene().unwrap();
            (scene.solver.kernel, scene.solver.smoothing) = (kernel, smoothing);
            // sqrt(g h) is 1.7 m/s at 0.3 m: the boat runs at three times that.
            scene.object[0].velocity = [5.0, 0.0];
            scene.object[0].angular_velocity = 2.0;
            let solver = run_sane(&b, &scene, 0.5, &format!("{kernel:?} {smoothing} fast object"));
            assert!(solver.diagnostics().unwrap().max_speed < 50.0);
        }
    }
}

backend_tests! {
    fn fixed_step_at_cfl_one_is_refused_without_touching_the_state(b) {
        let mut scene =
            basin([1.0, 1.0], 0.5, settings(0.025, 2.0, KernelChoice::Consistent, Integrator::SymplecticEuler));
        let h = scene.solver.smoothing_length();
        let c = (9.81f64 * 0.5).sqrt();
        (scene.solver.cfl, scene.solver.dt) = (None, Some(h / c));
        let mut solver = b.solver(&scene);
        let before = solver.particles().unwrap();
        match solver.step(f64::INFINITY) {
            Err(StepError::Unstable { number, .. }) => assert!(number >= 0.99, "{number}"),
            other => panic!("CFL 1 was not refused: {other:?}"),
        }
        assert_eq!(solver.time(), 0.0);
        assert_eq!(solver.particles().unwrap(), before, "a refused step changed the state");
        // Under the limit the same scene runs.
        scene.solver.dt = Some(0.2 * h / c);
        run_sane(&b, &scene, 0.2, "fixed dt at CFL 0.2");
    }
}

backend_tests! {
    /// A lake at rest never gains energy: 10⁵ steps on the CPU and on a hardware GPU; 2,000 on
    /// a software one (lavapipe in CI), where each step costs milliseconds of dispatch
    /// overhead and the passes agree with the CPU's within the twin tests' bounds
    /// (tests/gpu.rs). The total (kinetic + potential) is checked after every 100 steps
    /// against its start, allowing only the resolution of the float32 state it is summed from: each
    /// height carries a rounding of at most half an f32 ulp, so the sum can read up to
    /// `f32::EPSILON / 2` relative off without any energy having been gained. (Measured: the
    /// Wendland pair's maximum sits 2.5e-8 relative above the start, the paper pair's at it.)
    ///
    /// An adaptive smoothing length adds the rounding of each step's solve for `H`, on which
    /// every height depends: its energy settles 1.4e-7 relative above the start within the
    /// first 1000 steps and then stays within 4e-8 of that for 10⁵ steps (measured). So its
    /// reference is the energy after 1000 steps, and the settling itself must stay below 1e-6.
    fn a_lake_at_rest_never_gains_energy_over_a_long_run(b) {
        for (what, solver) in configs(0.05) {
            let scene = basin([0.5, 0.5], 0.3, solver);
            let mut solver = b.solver(&scene);
            let energy = |s: &dyn Solver| {
                let d = s.diagnostics().unwrap();
                d.kinetic_energy + d.potential_energy
            };
            let start = energy(solver.as_ref());
            let settle = if scene.solver.smoothing == Smoothing::Adaptive { 1000 } else { 0 };
            solver.run_steps(settle).unwrap();
            let e0 = energy(solver.as_ref());
            assert!((e0 / start - 1.0).abs() < 1e-6, "{what}: energy settled from {start} to {e0}");
            let mut e_max = e0;
            let batches = if b.software { 20 } else { 1000 };
            for _ in 0..batches {
                solver.run_steps(100).unwrap();
                e_max = e_max.max(energy(solver.as_ref()));
            }
            let steps = batches * 100;
            println!("{} {what}: {steps} steps, energy {start:.9e} -> {e0:.9e} after {settle} -> max {e_max:.9e}", b.name);
            let resolution = f32::EPSILON as f64 / 2.0;
            assert!(
                e_max <= e0 * (1.0 + resolution),
                "{what}: energy grew from {e0} to {e_max} within {steps} steps, beyond float32 rounding"
            );
            assert_sane(solver.as_ref(), &scene, &format!("{steps} steps at rest"));
        }
    }
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let mut scene = channel(
        settings(0.04, 2.0, KernelChoice::Consistent, Integrator::SymplecticEuler),
        vec![rect([0.0, 0.0], [5.0, 1.0], 1.0), rect([5.0, 0.0], [10.0, 1.0], 0.1)],
    );
    scene.solver.viscosity = 1e-3;
    scene.object.push(ObjectSpec {
        circle: Some(CircleKeys { center: [3.0, 0.3], radius: 0.1 }),
        velocity: [1.0, 0.0],
        ..Default::default()
    });
    // A dynamic one, whose loads are summed in parallel and move it.
    scene.object.push(ObjectSpec {
        circle: Some(CircleKeys { center: [5.5, 0.32], radius: 0.1 }),
        dynamic: true,
        mass: Some(3.0),
        ..Default::default()
    });
    for smoothing in Smoothing::ALL {
        scene.solver.smoothing = smoothing;
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let mut solver = CpuSolver::from_seeding(&scene, scene.seed().unwrap());
                solver.advance_to(0.3, &mut |_| {}).unwrap();
                let body = solver.object_motion(1).unwrap();
                (solver.particles().unwrap(), solver.time(), body, solver.object_loads().unwrap())
            })
        };
        let one = run(1);
        assert_eq!(run(2), one, "{smoothing}");
        assert_eq!(run(3), one, "{smoothing}");
    }
}

fn arb_boundary() -> impl Strategy<Value = Boundary> {
    prop_oneof![Just(Boundary::Wall), Just(Boundary::Periodic), Just(Boundary::Open)]
}

fn arb_body(w: f64, h: f64) -> impl Strategy<Value = WaterBody> {
    (0.0..0.7f64, 0.0..0.7f64, 0.1..0.3f64, 0.02..1.0f64, -1.0..1.0f64, -1.0..1.0f64, any::<bool>()).prop_map(
        move |(fx, fy, fr, depth, u, v, round)| {
            let (x, y, r) = (fx * w, fy * h, fr * w.min(h));
            let mut body = rect([x, y], [(x + 2.0 * r).min(w), (y + 2.0 * r).min(h)], depth);
            if round {
                body.rect = None;
                body.circle =
                    Some(CircleKeys { center: [x + r, y + r], radius: r.min(w - x - r).min(h - y - r).max(0.05) });
            }
            body.velocity = [u, v];
            body
        },
    )
}

fn arb_scene() -> impl Strategy<Value = Scene> {
    (1.0..2.0f64, 1.0..2.0f64, arb_boundary(), arb_boundary(), 0.06..0.1f64, any::<bool>(), any::<bool>())
        .prop_flat_map(|(w, h, bx, by, spacing, paper, leapfrog)| {
            let kernel = if paper { KernelChoice::Paper } else { KernelChoice::Consistent };
            let integrator = if leapfrog { Integrator::Leapfrog } else { Integrator::SymplecticEuler };
            proptest::collection::vec(arb_body(w, h), 1..4).prop_map(move |water| Scene {
                domain: Domain { min: [0.0, 0.0], max: [w, h], boundary_x: bx, boundary_y: by },
                solver: settings(spacing, 2.0, kernel, integrator),
                water,
                object: vec![],
                output: OutputSettings::default(),
                terrain: Default::default(),
            })
        })
        .prop_filter("valid scene", |s| s.validate().is_ok())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    #[test]
    fn random_small_scenes_stay_finite_inside_and_conserve_volume_on_the_cpu(scene in arb_scene()) {
        random_scene_stays_sane(&Backend::cpu(), &scene)?;
    }

    #[test]
    fn random_small_scenes_stay_finite_inside_and_conserve_volume_on_the_gpu(scene in arb_scene()) {
        if let Some(b) = Backend::gpu() {
            random_scene_stays_sane(&b, &scene)?;
        }
    }
}

fn random_scene_stays_sane(b: &Backend, scene: &Scene) -> Result<(), TestCaseError> {
    let mut solver = b.solver(scene);
    let v0 = solver.diagnostics().unwrap().volume;
    solver.run_steps(150).unwrap();
    let d = solver.diagnostics().unwrap();
    prop_assert!(((d.volume + d.outflow_volume) - v0).abs() <= 1e-9 * v0.max(1e-12));
    assert_sane(solver.as_ref(), scene, "random scene");
    Ok(())
}
