//! Validation against analytic solutions, written once and run for every backend. The bounds
//! are measured values with a margin; the README records the figures.

#[macro_use]
mod common;

use common::*;
use glam::DVec2;
use swp::analytic::{relative_l1, Ritter, Seiche, Stoker};
use swp::field::RasterSpec;
use swp::scene::{Boundary, Integrator, RasterMode, Scene, SolverSettings};
use swp::solver::Solver;
use swp::sph::{KernelChoice, LatticeKind, Smoothing};

const G: f64 = 9.81;

/// Relative L1 error of the y-averaged raster profile against `exact(x)`.
fn profile_error(solver: &mut dyn Solver, scene: &Scene, exact: impl Fn(f64) -> f64) -> f64 {
    let s = scene.solver.spacing;
    let spec = RasterSpec::covering(DVec2::ZERO, DVec2::from(scene.domain.max), s, RasterMode::Sum);
    let profile = solver.raster(&spec).unwrap().column_means();
    let reference: Vec<f64> = (0..spec.nx).map(|i| exact(spec.centre(i, 0).x)).collect();
    relative_l1(&profile, &reference)
}

fn ritter_run(backend: &Backend, spacing: f64, kernel: KernelChoice, integrator: Integrator) -> (f64, f64) {
    let scene = channel(settings(spacing, 2.0, kernel, integrator), vec![rect([0.0, 0.0], [5.0, 1.0], 1.0)]);
    let mut solver = backend.solver(&scene);
    let t = 0.4;
    solver.advance_to(t, &mut |_| {}).unwrap();
    let exact = Ritter { h0: 1.0, x0: 5.0, g: G };
    let l1 = profile_error(solver.as_mut(), &scene, |x| exact.height(x, t));
    let front = solver.particles().unwrap().iter().map(|p| p[0] as f64).fold(0.0, f64::max);
    (l1, exact.front(t) - front)
}

backend_tests! {
    fn dry_dam_break_matches_ritter(b) {
        for kernel in KERNELS {
            for integrator in INTEGRATORS {
                let (coarse, _) = ritter_run(&b, 0.04, kernel, integrator);
                let (fine, lag) = ritter_run(&b, 0.02, kernel, integrator);
                println!(
                    "{} {kernel:?} {integrator:?}: L1 {coarse:.4} (s=0.04) {fine:.4} (s=0.02), front lag {lag:.3} m",
                    b.name
                );
                assert!(fine < 0.06, "{kernel:?} {integrator:?}: L1 {fine}");
                // Measured: halving the spacing cuts L1 by 20–33 % for every pair and integrator.
                assert!(
                    fine < 0.9 * coarse,
                    "{kernel:?} {integrator:?}: halving the spacing cut L1 by less than 10 %: {coarse} -> {fine}"
                );
                // SPH fronts lag: the leading particles become isolated and coast.
                assert!(lag > 0.0 && lag < 1.5, "{kernel:?} {integrator:?}: front lag {lag}");
            }
        }
    }
}

backend_tests! {
    fn wet_dam_break_matches_stoker(b) {
        for kernel in KERNELS {
            let scene = channel(
                settings(0.02, 2.0, kernel, Integrator::SymplecticEuler),
                vec![rect([0.0, 0.0], [5.0, 1.0], 1.0), rect([5.0, 0.0], [10.0, 1.0], 0.1)],
            );
            let mut solver = b.solver(&scene);
            let t = 0.4;
            solver.advance_to(t, &mut |_| {}).unwrap();
            let exact = Stoker::new(1.0, 0.1, 5.0, G);
            let l1 = profile_error(solver.as_mut(), &scene, |x| exact.height(x, t));
            println!(
                "{} {kernel:?}: Stoker L1 {l1:.4} (h_m = {:.4}, bore at {:.3} m/s)",
                b.name, exact.hm, exact.shock_speed
            );
            assert!(l1 < 0.05, "{kernel:?}: Stoker L1 {l1}");
        }
    }
}

backend_tests! {
    fn seiche_keeps_its_period_and_amplitude(b) {
        let length = 2.0;
        let depth = 0.5;
        let mut results = Vec::new();
        // A software adapter (lavapipe) reads the state back every step, seconds per period: it
        // runs the default kernel only (the paper pair's passes are in the twin tests).
        let kernels: &[KernelChoice] = if b.software { &[KernelChoice::Consistent] } else { &KERNELS };
        for &kernel in kernels {
            let mut scene = channel(
                settings(0.02, 2.0, kernel, Integrator::Leapfrog),
                vec![rect([0.0, 0.0], [length, 1.0], depth)],
            );
            scene.domain.max[0] = length;
            scene.solver.artificial_viscosity = 0.0;
            let wave = Seiche { length, depth, amplitude: 0.01, g: G };
            let mut seeding = scene.seed().unwrap();
            for (x, u) in seeding.particles.pos.iter().zip(seeding.particles.vel.iter_mut()) {
                u.x = wave.velocity(x.x as f64) as f32;
            }
            let mut solver = b.seeded(&scene, seeding);
            // Mode amplitude: projection of the surface on cos(πx/L).
            let amplitude = |s: &dyn Solver| {
                let p = s.particles().unwrap();
                let k = std::f64::consts::PI / length;
                2.0 * p.iter().map(|r| (r[2] as f64 - depth) * (k * r[0] as f64).cos()).sum::<f64>() / p.len() as f64
            };
            let period = wave.period();
            let (mut samples, mut t) = (Vec::new(), 0.0);
            while t < 1.3 * period {
                solver.step(f64::INFINITY).unwrap();
                t = solver.time();
                samples.push((t, amplitude(solver.as_ref())));
            }
            // The mode goes η ∝ sin(ωt): the second zero crossing (upward) is one period.
            let crossing = samples
                .windows(2)
                .filter(|w| w[0].1 < 0.0 && w[1].1 >= 0.0)
                .map(|w| w[0].0 + (w[1].0 - w[0].0) * (-w[0].1) / (w[1].1 - w[0].1))
                .next()
                .expect("an upward crossing");
            let peak = |from: f64, to: f64| {
                samples.iter().filter(|s| s.0 >= from && s.0 <= to).map(|s| s.1).fold(f64::MIN, f64::max)
            };
            let first = peak(0.0, 0.5 * period);
            let second = peak(period, 1.3 * period);
            let period_error = (crossing - period) / period;
            println!(
                "{} {kernel:?}: period {crossing:.4} s vs {period:.4} s ({:+.2}%), amplitude {first:.5} -> {second:.5} ({:.1}% kept)",
                b.name,
                100.0 * period_error,
                100.0 * second / first
            );
            results.push((kernel, period_error, second / first));
        }
        for (kernel, period_error, kept) in results {
            match kernel {
                KernelChoice::Consistent => {
                    assert!(period_error.abs() < 0.03, "consistent: period off by {period_error}");
                    assert!(kept > 0.95 && kept < 1.05, "consistent: amplitude kept {kept}");
                }
                // The published pair measures its pressure gradient with a kernel (spiky)
                // whose lattice sum differs from the height kernel's (poly6), so waves run
                // slow: a known bias, recorded here so that a fix shows up.
                KernelChoice::Paper => {
                    assert!(period_error > 0.04 && period_error < 0.12, "paper: period off by {period_error}");
                    assert!(kept > 0.8 && kept < 1.05, "paper: amplitude kept {kept}");
                }
            }
        }
    }
}

backend_tests! {
    fn lake_at_rest_stays_at_rest_next_to_walls(b) {
        let depth = 0.4;
        let solver = settings(0.025, 2.0, KernelChoice::Consistent, Integrator::SymplecticEuler);
        let scene = basin([1.0, 1.0], depth, SolverSettings { lattice: LatticeKind::Square, ..solver });
        let mut solver = b.solver(&scene);
        let initial = max_height_error(solver.as_ref(), depth);
        assert!(initial < 1e-3, "a still body must read its own depth to 0.1%, walls included: {initial}");
        let steps = long_run(&b);
        let max_speed = max_speed_over(solver.as_mut(), steps, 10);
        let after = max_height_error(solver.as_ref(), depth);
        let c = (G * depth).sqrt();
        println!("{}: {steps} steps ({:.1} s): height error {initial:.2e} -> {after:.2e}, max speed {max_speed:.2e} m/s ({:.1e} c)", b.name, solver.time(), max_speed / c);
        assert!(after < 1e-3, "height error after {steps} steps: {after}");
        assert!(max_speed < 1e-3 * c, "velocity noise {max_speed}");
    }
}

/// Steps of the long runs at rest: 10⁴ (the figures in docs/validation.md), 2,000 on a
/// software adapter (lavapipe), where each step costs milliseconds of dispatch and the GPU's
/// passes agree with the CPU's within the twin tests' bounds (tests/gpu.rs).
fn long_run(b: &Backend) -> u64 {
    if b.software {
        2_000
    } else {
        10_000
    }
}

/// A still body's scene on `lattice` at the smoothing ratio given, the domain's axes ending as
/// `ends` says.
fn still_body(lattice: LatticeKind, ratio: f64, ends: (Boundary, Boundary), depth: f64) -> Scene {
    let solver =
        SolverSettings { lattice, ..settings(0.02, ratio, KernelChoice::Consistent, Integrator::SymplecticEuler) };
    let mut scene = basin([0.8, 0.6], depth, solver);
    (scene.domain.boundary_x, scene.domain.boundary_y) = ends;
    scene
}

backend_tests! {
    /// Every quality preset keeps a still body still: a preset is a setting a user picks
    /// without reading the stability tables, so none may sit at a smoothing ratio where the
    /// lattice is unstable at rest (docs/validation.md#seeding-lattice), walls or not. `paper`
    /// is the published method, kept as it is: its kernel pair's lattice sums differ, so a
    /// still body next to walls moves (5·10⁻² c, the section "Lake at rest next to walls").
    fn every_quality_preset_keeps_a_still_body_at_rest(b) {
        use swp::scene::Quality;
        use Boundary::{Periodic, Wall};
        let depth = 0.3;
        let c = (G * depth).sqrt();
        for q in [Quality::Fast, Quality::Balanced, Quality::Accurate] {
            for ends in [(Wall, Wall), (Periodic, Periodic)] {
                let mut scene = still_body(LatticeKind::Square, 4.0, ends, depth);
                scene.solver = swp::scene::SolverSettings { spacing: 0.02, ..q.settings() };
                let mut solver = b.solver(&scene);
                let max_speed = max_speed_over(solver.as_mut(), 500, 100);
                println!("{} {} {ends:?}: max speed over 500 steps {:.1e} c", b.name, q.name(), max_speed / c);
                assert!(max_speed < 1e-4 * c, "{} {ends:?}: still water moves at {:.1e} c", q.name(), max_speed / c);
            }
        }
    }
}

backend_tests! {
    /// Both lattices read a still body's depth at every particle however the domain's axes
    /// end: at walls (where the hex lattice's sites sit on the wall with their shares of a
    /// volume) and across periodic seams (where the lattice must tile); and the body stays at
    /// rest, each lattice at a smoothing ratio where it is stable (docs/validation.md), except
    /// the hex lattice between walls on both axes, which the next test records.
    fn a_still_body_reads_its_depth_on_every_lattice_and_boundary(b) {
        use Boundary::{Periodic, Wall};
        let depth = 0.3;
        let c = (G * depth).sqrt();
        for (lattice, ratio) in [(LatticeKind::Square, 4.0), (LatticeKind::Hex, 4.5)] {
            for ends in [(Wall, Wall), (Wall, Periodic), (Periodic, Wall), (Periodic, Periodic)] {
                let mut solver = b.solver(&still_body(lattice, ratio, ends, depth));
                let initial = max_height_error(solver.as_ref(), depth);
                let max_speed = max_speed_over(solver.as_mut(), 500, 100);
                println!("{} {lattice} H/s {ratio} {ends:?}: height error {initial:.2e}, max speed over 500 steps {:.1e} c", b.name, max_speed / c);
                assert!(initial < 1e-5, "{lattice} {ends:?}: still water reads {initial} off its depth");
                if (lattice, ends) != (LatticeKind::Hex, (Wall, Wall)) {
                    assert!(max_speed < 1e-4 * c, "{lattice} {ends:?}: still water moves at {max_speed} m/s");
                }
            }
        }
    }
}

backend_tests! {
    /// Why `square` is the default lattice, recorded so that a fix shows. At rest, in a
    /// periodic domain (no walls to confound it), each lattice is stable at some smoothing
    /// ratios and not at others: the hex lattice at 2.5, 3.5, 4.5 and 5, not at 2, 3, 4, where
    /// its noise grows from rounding to percents of the wave speed; the square lattice at 2, 4
    /// and 5, not at 2.5, 3, 3.5, 4.5. And between walls on both axes the hex lattice flares up
    /// next to the corners.
    fn the_hex_lattice_at_rest_is_unstable_at_ratios_2_3_4_and_flares_in_walled_corners(b) {
        use Boundary::{Periodic, Wall};
        let depth = 0.3;
        let c = (G * depth).sqrt();
        let noise = |lattice, ratio, ends| {
            let mut solver = b.solver(&still_body(lattice, ratio, ends, depth));
            max_speed_over(solver.as_mut(), 1000, 100) / c
        };
        let stable = |ratios: &[f64], ratio: f64| ratios.contains(&ratio);
        // A software adapter (lavapipe) runs two ratios where each lattice is stable at one and
        // unstable at the other.
        let ratios: &[f64] = if b.software { &[4.0, 4.5] } else { &[2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0] };
        for &ratio in ratios {
            let (hex, square) = (noise(LatticeKind::Hex, ratio, (Periodic, Periodic)), noise(LatticeKind::Square, ratio, (Periodic, Periodic)));
            println!("{}: at rest, periodic, H/s {ratio}: max speed over 1000 steps hex {hex:.1e} c, square {square:.1e} c", b.name);
            for (lattice, speed, stable) in [("hex", hex, stable(&[2.5, 3.5, 4.5, 5.0], ratio)), ("square", square, stable(&[2.0, 4.0, 5.0], ratio))] {
                if stable {
                    assert!(speed < 1e-4, "the {lattice} lattice at H/s = {ratio} moves at {speed} c");
                } else {
                    assert!(speed > 1e-3, "the {lattice} lattice became stable at H/s = {ratio}: update docs/validation.md");
                }
            }
        }
        let walled = noise(LatticeKind::Hex, 4.5, (Wall, Wall));
        println!("{}: hex at rest between walls, H/s 4.5: max speed over 1000 steps {walled:.1e} c", b.name);
        assert!(walled > 1e-4 && walled < 0.05, "walled hex lattice: {walled} c");
    }
}

backend_tests! {
    /// The published kernel pair is not lattice-stable: the rest state decays into noise that
    /// saturates. This records that (so a fix would show) and bounds it.
    fn paper_kernels_at_rest_saturate_but_stay_bounded(b) {
        let depth = 0.4;
        let scene = basin([1.0, 1.0], depth, settings(0.025, 2.0, KernelChoice::Paper, Integrator::SymplecticEuler));
        let mut solver = b.solver(&scene);
        let steps = long_run(&b);
        let max_speed = max_speed_over(solver.as_mut(), steps, 10);
        let c = (G * depth).sqrt();
        println!(
            "{}: paper kernels, {steps} steps: max speed {max_speed:.3} m/s = {:.3} c, height error {:.2e}",
            b.name,
            max_speed / c,
            max_height_error(solver.as_ref(), depth)
        );
        assert!(max_speed > 1e-3 * c, "the paper pair became lattice-stable: update the README");
        assert!(max_speed < 0.2 * c, "noise {max_speed} beyond saturation");
    }
}

backend_tests! {
    fn seam_between_bodies_reads_both_depths(b) {
        let s = 0.02;
        let bodies = vec![rect([0.0, 0.0], [5.0, 1.0], 1.0), rect([5.0, 0.0], [10.0, 1.0], 0.25)];
        for (lattice, ratio) in [(LatticeKind::Square, 2.0), (LatticeKind::Hex, 4.5)] {
            let solver = SolverSettings { lattice, ..settings(s, ratio, KernelChoice::Consistent, Integrator::SymplecticEuler) };
            let scene = channel(solver.clone(), bodies.clone());
            // One lattice under both bodies: together they hold exactly the sites one body over
            // the whole channel holds, none missing at the seam and none doubled.
            let whole = channel(solver, vec![rect([0.0, 0.0], [10.0, 1.0], 1.0)]);
            let sites = |scene: &Scene| {
                let mut p: Vec<[u32; 2]> = scene.seed().unwrap().particles.pos.iter().map(|x| [x.x.to_bits(), x.y.to_bits()]).collect();
                p.sort_unstable();
                p
            };
            assert_eq!(sites(&scene), sites(&whole), "{lattice}: the two bodies are not one lattice");
            let solver = b.solver(&scene);
            let h = scene.solver.smoothing_length();
            // Row by row (a hex lattice's two kinds of row sample the seam half a step apart),
            // the height falls monotonically across the seam.
            let mut by_row: Vec<[f32; 5]> = solver.particles().unwrap();
            by_row.sort_by(|a, b| a[1].total_cmp(&b[1]).then(a[0].total_cmp(&b[0])));
            let mut previous = (f32::NAN, f64::INFINITY);
            for p in by_row {
                let (x, hp) = (p[0] as f64, p[2] as f64);
                if p[1] != previous.0 {
                    previous = (p[1], f64::INFINITY);
                }
                let expect = if x < 5.0 { 1.0 } else { 0.25 };
                if (x - 5.0).abs() > h {
                    assert!((hp - expect).abs() / expect < 1e-3, "{lattice} x = {x}: h = {hp}, expected {expect}");
                } else {
                    assert!(
                        hp <= previous.1 + 1e-5 && (0.25 - 1e-5..=1.0 + 1e-5).contains(&hp),
                        "{lattice}: seam not monotone at ({x}, {}): {hp} after {}",
                        p[1],
                        previous.1
                    );
                }
                previous.1 = hp;
            }
        }
    }
}

backend_tests! {
    fn volume_count_and_momentum_are_conserved_when_periodic(b) {
        for kernel in KERNELS {
            let mut scene = channel(
                settings(0.04, 2.0, kernel, Integrator::SymplecticEuler),
                vec![rect([0.0, 0.0], [4.0, 1.0], 1.0)],
            );
            scene.domain.boundary_x = Boundary::Periodic;
            scene.water[0].velocity = [0.5, 0.2];
            scene.solver.viscosity = 1e-3;
            let mut solver = b.solver(&scene);
            let d0 = solver.diagnostics().unwrap();
            solver.advance_to(1.0, &mut |_| {}).unwrap();
            let d1 = solver.diagnostics().unwrap();
            assert_eq!(d1.particles, d0.particles);
            assert_eq!(d1.volume, d0.volume, "volume is a sum of constant particle volumes");
            let scale = d0.volume * 0.5;
            for a in 0..2 {
                let drift = (d1.momentum[a] - d0.momentum[a]).abs() / scale;
                println!(
                    "{} {kernel:?}: momentum[{a}] {} -> {} (drift {drift:.2e})",
                    b.name, d0.momentum[a], d1.momentum[a]
                );
                assert!(drift < 1e-5, "{kernel:?}: momentum[{a}] drifted by {drift}");
            }
        }
    }
}

backend_tests! {
    fn open_boundaries_count_outflow(b) {
        let mut scene = channel(
            settings(0.04, 2.0, KernelChoice::Consistent, Integrator::SymplecticEuler),
            vec![rect([5.0, 0.0], [10.0, 1.0], 0.5)],
        );
        scene.domain.boundary_x = Boundary::Open;
        let mut solver = b.solver(&scene);
        let d0 = solver.diagnostics().unwrap();
        solver.advance_to(1.0, &mut |_| {}).unwrap();
        let d1 = solver.diagnostics().unwrap();
        assert!(d1.particles < d0.particles, "water should have left through x = 10");
        let total = d1.volume + d1.outflow_volume;
        assert!((total - d0.volume).abs() < 1e-9 * d0.volume, "{} + {} != {}", d1.volume, d1.outflow_volume, d0.volume);
        assert_sane(solver.as_ref(), &scene, "open channel");
    }
}

backend_tests! {
    /// What rules out H/s = 3 on a square lattice: the seeding lattice at rest is stable
    /// under Wendland C2 at H/s = 2 and 4 but not at 3, while larger ratios cut the dam-break
    /// error (the lattice sum approaches the continuum integral, so calibrated volumes are closer
    /// to `depth·s²`).
    fn smoothing_ratio_study(b) {
        let depth = 0.4;
        let c = (G * depth).sqrt();
        let mut noise = Vec::new();
        for ratio in [2.0, 3.0, 4.0] {
            let scene =
                basin([1.0, 1.0], depth, settings(0.025, ratio, KernelChoice::Consistent, Integrator::SymplecticEuler));
            let mut solver = b.solver(&scene);
            let max_speed = max_speed_over(solver.as_mut(), 1000, 10);
            let dam = channel(
                settings(0.04, ratio, KernelChoice::Consistent, Integrator::SymplecticEuler),
                vec![rect([0.0, 0.0], [5.0, 1.0], 1.0)],
            );
            let mut s = b.solver(&dam);
            s.advance_to(0.4, &mut |_| {}).unwrap();
            let exact = Ritter { h0: 1.0, x0: 5.0, g: G };
            let l1 = profile_error(s.as_mut(), &dam, |x| exact.height(x, 0.4));
            println!(
                "{} consistent H/s = {ratio}: lake noise {:.1e} c after 1000 steps; Ritter L1 {l1:.4} at s = 0.04",
                b.name,
                max_speed / c
            );
            noise.push((ratio, max_speed / c, l1));
        }
        assert!(noise[0].1 < 1e-3 && noise[2].1 < 1e-3, "ratios 2 and 4 should be lattice-stable: {noise:?}");
        assert!(noise[1].1 > 1e-3, "ratio 3 became lattice-stable: revisit the default: {noise:?}");
        assert!(noise[2].2 < noise[0].2, "ratio 4 should beat ratio 2 on the dam break: {noise:?}");
    }
}

backend_tests! {
    /// Stabilisers for the paper's pair at rest: they damp the lattice mode but do not stop the
    /// lattice rearranging; the figures go in the README.
    fn paper_kernel_stabilisers(b) {
        let depth = 0.4;
        let c = (G * depth).sqrt();
        let mut results = Vec::new();
        // A software adapter (lavapipe) runs the two the assertions compare.
        let stabilisers: &[(f64, f64)] =
            if b.software { &[(0.0, 0.0), (0.0, 0.02)] } else { &[(0.0, 0.0), (0.1, 0.0), (1.0, 0.0), (0.0, 0.02)] };
        for &(alpha, nu) in stabilisers {
            let mut scene =
                basin([1.0, 1.0], depth, settings(0.025, 2.0, KernelChoice::Paper, Integrator::SymplecticEuler));
            scene.solver.artificial_viscosity = alpha;
            scene.solver.viscosity = nu;
            let mut solver = b.solver(&scene);
            let max_speed = max_speed_over(solver.as_mut(), 2000, 10);
            let herr = max_height_error(solver.as_ref(), depth);
            println!("{} paper, α = {alpha}, ν = {nu}: max speed {max_speed:.3} m/s ({:.3} c), height error {herr:.2e} after 2000 steps", b.name, max_speed / c);
            results.push(max_speed);
        }
        assert!(results.iter().all(|&v| v < 0.2 * c), "{results:?}");
        assert!(results[results.len() - 1] < results[0], "viscosity should damp the lattice mode: {results:?}");
    }
}

backend_tests! {
    fn raster_reads_still_water_up_to_the_walls_and_covers_sub_rectangles(b) {
        let depth = 0.4;
        let scene =
            basin([1.0, 0.6], depth, settings(0.025, 2.0, KernelChoice::Consistent, Integrator::SymplecticEuler));
        let mut solver = b.solver(&scene);
        for mode in [RasterMode::Sum, RasterMode::Normalized] {
            // Cell centres on the particle lattice (cell = spacing, same origin).
            let spec = RasterSpec::covering(DVec2::ZERO, DVec2::new(1.0, 0.6), 0.025, mode);
            let f = solver.raster(&spec).unwrap();
            assert_eq!((f.nx, f.ny), (40, 24));
            let worst = f.data.iter().map(|&h| (h as f64 - depth).abs() / depth).fold(0.0, f64::max);
            assert!(worst < 1e-3, "{mode:?}: raster off by {worst} somewhere");
        }
        let spec = RasterSpec::covering(DVec2::new(0.2, 0.1), DVec2::new(0.5, 0.3), 0.05, RasterMode::Sum);
        let f = solver.raster(&spec).unwrap();
        assert_eq!((f.nx, f.ny, f.origin), (6, 4, [0.2, 0.1]));
        assert!(f.data.iter().all(|&h| h > 0.35 && h < 0.45), "{:?}", f.data);
    }
}

backend_tests! {
    /// A still lake must raster flat at any cell size with the scene's default raster mode and
    /// default settings: a renderer streams at its own cell, rarely the spacing, and the lattice
    /// sum sampled between sites ripples at the lattice's period. Over the whole basin, walls
    /// included; the figures for both modes go in docs/validation.md.
    fn a_still_lake_rasters_flat_at_any_cell_size_with_the_default_mode(b) {
        let depth = 0.5;
        let lake = "[domain]\nmin = [0.0, 0.0]\nmax = [2.0, 2.0]\n[solver]\nspacing = 0.04\n\
                    [[water]]\nrect = { min = [0.0, 0.0], max = [2.0, 2.0] }\ndepth = 0.5\n";
        // The defaults, asserted; the paper preset, printed for comparison.
        for (what, text) in [("defaults", lake.to_string()), ("paper", lake.replace("spacing = 0.04", "spacing = 0.04\nquality = \"paper\""))] {
            let scene = Scene::from_toml(&text).unwrap();
            let mut solver = b.solver(&scene);
            let mut worst_default = 0.0f64;
            for cell in [0.01, 0.013, 0.02, 0.025, 0.03, 0.035, 0.04, 0.05, 0.06, 0.07, 0.08, 0.1, 0.13, 0.2] {
                let mut line = format!("{} {what}, cell {cell}:", b.name);
                for mode in [RasterMode::Sum, RasterMode::Normalized] {
                    let spec = RasterSpec::covering(DVec2::ZERO, DVec2::new(2.0, 2.0), cell, mode);
                    let f = solver.raster(&spec).unwrap();
                    let worst = f.data.iter().map(|&h| (h as f64 - depth).abs() / depth).fold(0.0, f64::max);
                    line += &format!(" {mode:?} {:.4} %", 100.0 * worst);
                    if mode == scene.output.raster {
                        worst_default = worst_default.max(worst);
                    }
                }
                println!("{line}");
            }
            if what == "defaults" {
                assert!(worst_default < 0.005, "the default raster is {:.3} % off a still lake", 100.0 * worst_default);
            }
        }
    }
}

/// `scene` with an adaptive smoothing length.
fn adaptive(mut scene: Scene) -> Scene {
    scene.solver.smoothing = Smoothing::Adaptive;
    scene
}

/// An adaptive smoothing length keeps a still body exactly as a fixed one does: every
/// particle solves to `H₀` and reads its depth, at walls and across periodic seams, the body
/// stays at rest, and it rasters flat. (CPU only: the GPU step refuses it.)
#[test]
fn an_adaptive_still_body_reads_its_depth_stays_at_rest_and_rasters_flat() {
    use Boundary::{Periodic, Wall};
    let (b, depth) = (Backend::cpu(), 0.3);
    let c = (G * depth).sqrt();
    for ends in [(Wall, Wall), (Wall, Periodic), (Periodic, Wall), (Periodic, Periodic)] {
        let scene = adaptive(still_body(LatticeKind::Square, 4.0, ends, depth));
        let mut solver = b.solver(&scene);
        let initial = max_height_error(solver.as_ref(), depth);
        let spec = RasterSpec::covering(DVec2::ZERO, DVec2::new(0.8, 0.6), 0.03, RasterMode::Sum);
        let f = solver.raster(&spec).unwrap();
        let flat = f.data.iter().map(|&h| (h as f64 - depth).abs() / depth).fold(0.0, f64::max);
        let max_speed = max_speed_over(solver.as_mut(), 500, 100);
        println!("adaptive {ends:?}: height error {initial:.2e}, raster at cell 0.03 {flat:.2e}, max speed over 500 steps {:.1e} c", max_speed / c);
        assert!(initial < 1e-5, "{ends:?}: still water reads {initial} off its depth");
        assert!(flat < 5e-3, "{ends:?}: the raster of still water is {flat} off its depth");
        assert!(max_speed < 1e-4 * c, "{ends:?}: still water moves at {max_speed} m/s");
    }
}

/// The adaptive pressure force is antisymmetric pair by pair, so a periodic channel keeps its
/// momentum as with a fixed `H`, while the dam break thins its water to the cap.
#[test]
fn an_adaptive_smoothing_length_conserves_volume_and_momentum_when_periodic() {
    for kernel in KERNELS {
        let mut scene = adaptive(channel(
            settings(0.04, 4.0, kernel, Integrator::SymplecticEuler),
            vec![rect([0.0, 0.0], [4.0, 1.0], 1.0)],
        ));
        scene.domain.boundary_x = Boundary::Periodic;
        scene.water[0].velocity = [0.5, 0.2];
        scene.solver.viscosity = 1e-3;
        let mut solver = Backend::cpu().solver(&scene);
        let d0 = solver.diagnostics().unwrap();
        solver.advance_to(1.0, &mut |_| {}).unwrap();
        let d1 = solver.diagnostics().unwrap();
        assert_eq!((d1.particles, d1.volume), (d0.particles, d0.volume));
        let scale = d0.volume * 0.5;
        for a in 0..2 {
            let drift = (d1.momentum[a] - d0.momentum[a]).abs() / scale;
            println!("adaptive {kernel:?}: momentum[{a}] {} -> {} (drift {drift:.2e})", d0.momentum[a], d1.momentum[a]);
            assert!(drift < 1e-5, "{kernel:?}: momentum[{a}] drifted by {drift}");
        }
    }
}

/// A sheet whose particles have spread five spacings apart (a thinned front's state) is a
/// field of dots to a fixed `H` of four spacings, which reaches only its diagonal neighbours'
/// kernels' edges (the raster dips to a tenth of its mean between them), and a continuous
/// film to an adaptive one, which grows to the cap of twelve (measured: 0.99 of the mean).
#[test]
fn a_thin_sheet_rasters_as_a_film_with_an_adaptive_smoothing_length() {
    let (s, depth) = (0.02, 0.2);
    let lake = still_body(LatticeKind::Square, 4.0, (Boundary::Periodic, Boundary::Periodic), depth);
    let mut spread = lake.seed().unwrap();
    // Keep every fifth site along each axis: the same particles, five times as far apart.
    let p = &spread.particles;
    let keep: Vec<usize> = (0..p.len())
        .filter(|&i| {
            ((p.pos[i].x as f64 / s - 0.5).round() as i64) % 5 == 0
                && ((p.pos[i].y as f64 / s - 0.5).round() as i64) % 5 == 0
        })
        .collect();
    let mut sheet = swp::sph::Particles::default();
    for (k, &i) in keep.iter().enumerate() {
        sheet.push(p.pos[i], p.vel[i], p.vol[i], k as u32);
    }
    spread.particles = sheet;
    let spec = RasterSpec::covering(DVec2::ZERO, DVec2::new(0.8, 0.6), s, RasterMode::Sum);
    let lowest = |scene: &Scene| {
        let f = Backend::cpu().seeded(scene, spread.clone()).raster(&spec).unwrap();
        let mean = f.data.iter().map(|&h| h as f64).sum::<f64>() / f.data.len() as f64;
        f.data.iter().map(|&h| h as f64 / mean).fold(f64::MAX, f64::min)
    };
    let (fixed, film) = (lowest(&lake), lowest(&adaptive(lake.clone())));
    println!("a sheet five spacings apart: lowest cell over the mean, fixed H {fixed:.3}, adaptive {film:.3}");
    assert!(fixed < 0.2, "a fixed H of 4 spacings should leave gaps between particles 5 apart: {fixed}");
    assert!(film > 0.9, "the adaptive film has holes: its lowest cell reads {film} of the mean");
}

// ---------------------------------------------------------------------------------------------
// Terrain: the bed's slope, well balanced at rest, exact on an incline, Thacker's bowl.

/// The bed under a particle's position (relative to the domain minimum, which these scenes put
/// at 0) and the free surface there.
fn surfaces(solver: &dyn Solver, scene: &Scene) -> Vec<([f64; 2], f64, f64)> {
    let bed = scene.bed().expect("a scene with terrain");
    let p = solver.particles().unwrap();
    p.iter()
        .map(|r| ([r[0] as f64, r[1] as f64], r[2] as f64, bed.elevation(glam::Vec2::new(r[0], r[1])) as f64))
        .collect()
}

backend_tests! {
    /// A lake at rest over a bump and a hollow, in a bowl whose shore is a dry slope, and over
    /// a beach that rises from a wall, stays at rest with either way of reading the bed's slope:
    /// the water still, the rastered surface `h + b` level, no volume lost, the bowl's shore where
    /// it was (no creeping up the dry slope). 10⁴ steps of 0.01 s on the CPU and on a hardware
    /// GPU, 500 on lavapipe (CI minutes: the twin tests in `tests/gpu.rs` hold the GPU to the
    /// CPU step by step). Spacing 0.04 m, H/s 4. The bounds are the measured
    /// figures (docs/terrain.md) with a margin; the kernel slope's equilibrium is its seeding,
    /// the point slope's lies a slosh away from it (the summed height smooths the depth), so they
    /// differ by form.
    fn a_lake_at_rest_over_uneven_ground_stays_at_rest(b) {
        use swp::terrain::{BedSlope, Layer};
        let steps = if b.software { 500 } else { 10_000 };
        let cases = [
            ("bump", Layer::Bump { center: [1.0, 1.0], radius: 0.5, height: 0.1 }, 0.3),
            ("hollow", Layer::Bump { center: [1.0, 1.0], radius: 0.5, height: -0.1 }, 0.3),
            ("bowl", Layer::Paraboloid { center: [1.0, 1.0], radius: 0.8, depth: 0.2 }, 0.0),
            ("walled beach", Layer::Plane { origin: [0.0, 0.0], elevation: 0.0, slope: [0.2, 0.0] }, 0.2),
        ];
        // Per form and case: the largest root-mean-square speed over the run, and at its end
        // (hardware only), m/s; how far the rastered surface may stand off level, m.
        let bounds = |slope: BedSlope, name: &str| match (slope, name) {
            (BedSlope::Kernel, "bowl") | (BedSlope::Point, "bowl") => (1e-2, 2e-3, 2e-3),
            (BedSlope::Kernel, "walled beach") => (5e-3, 3e-3, 6e-3),
            (BedSlope::Point, "walled beach") => (2e-2, 2e-2, 2e-3),
            (BedSlope::Kernel, _) => (5e-4, 2e-5, 5e-3),
            (BedSlope::Point, _) => (4e-3, 1e-3, 2e-3),
        };
        for slope in BedSlope::ALL {
            for (name, layer, level) in cases {
                let solver_settings = SolverSettings { spacing: 0.04, bed_slope: slope, ..SolverSettings::default() };
                let scene = lake_over([2.0, 2.0], Boundary::Wall, vec![layer], level, solver_settings);
                let mut solver = b.solver(&scene);
                let reach = |s: &dyn Solver| {
                    surfaces(s, &scene).iter().map(|(p, ..)| (p[0] - 1.0).hypot(p[1] - 1.0)).fold(0.0, f64::max)
                };
                let (v0, shore0) = (solver.diagnostics().unwrap().volume, reach(solver.as_ref()));
                // The volume-weighted root-mean-square speed, `√(2 KE / V)`.
                let (mut rms, mut farthest) = (0.0f64, shore0);
                for _ in 0..steps / 500 {
                    solver.run_steps(500).unwrap();
                    let d = solver.diagnostics().unwrap();
                    rms = rms.max((2.0 * d.kinetic_energy / d.volume).sqrt());
                    farthest = farthest.max(reach(solver.as_ref()));
                }
                let d = solver.diagnostics().unwrap();
                let settled = (2.0 * d.kinetic_energy / d.volume).sqrt();
                // The rastered surface, as a renderer sees it, where the raster reads at least
                // 0.05 m of water (a shore's cells read a kernel's worth of deeper water).
                let spec = RasterSpec::covering(DVec2::ZERO, DVec2::new(2.0, 2.0), 0.04, RasterMode::Sum);
                let depth = solver.raster(&spec).unwrap();
                let ground = scene.bed().unwrap().raster(&spec, DVec2::ZERO);
                let tilt = depth
                    .data
                    .iter()
                    .zip(&ground.data)
                    .filter(|(h, _)| **h > 0.05)
                    .map(|(h, g)| ((h + g) as f64 - level).abs())
                    .fold(0.0, f64::max);
                let shore = reach(solver.as_ref());
                println!(
                    "{} {slope} {name}: {} particles, {steps} steps: rms speed at most {rms:.2e} m/s ({settled:.2e} at \
                     the end), rastered surface within {tilt:.2e} m of level, shore {shore0:.3} -> {shore:.3} m \
                     (farthest {farthest:.3}), volume change {:.1e}",
                    b.name,
                    d.particles,
                    (d.volume - v0) / v0
                );
                let (most, end, flat) = bounds(slope, name);
                assert!(rms < most, "{slope} {name}: the lake moves at {rms} m/s (root mean square)");
                // On lavapipe the run is too short to settle (the settled state is checked on the
                // CPU, and the twin tests hold the GPU to it).
                if !b.software {
                    assert!(settled < end, "{slope} {name}: the lake still moves at {settled} m/s after {steps} steps");
                    assert!(tilt < flat, "{slope} {name}: the surface is {tilt} m off level");
                }
                assert!(((d.volume - v0) / v0).abs() < 1e-6, "{name}: volume {} -> {}", v0, d.volume);
                if name == "bowl" {
                    assert!(farthest < shore0 + 0.01, "the water crept up the dry slope: {shore0} -> {farthest}");
                    assert!(shore > shore0 - 0.08, "the shore retreated by more than half H: {shore0} -> {shore}");
                }
            }
        }
    }

    /// A dam break runs into a ridge thinner than the kernel (0.1 m at its foot against H = 0.16 m)
    /// and higher than the water can climb: it piles up and falls back, and no water passes it
    /// (the kernel reaches across the ridge, but there is no water beyond it to push on), with
    /// either form of the bed's slope (on lavapipe the default's only, for CI minutes).
    fn water_does_not_leak_through_a_thin_ridge(b) {
        use swp::terrain::{BedSlope, Heightmap};
        let forms: &[BedSlope] = if b.software { &[BedSlope::Point] } else { &BedSlope::ALL };
        for &slope in forms {
            let solver_settings = SolverSettings { spacing: 0.04, bed_slope: slope, ..SolverSettings::default() };
            let mut scene = lake_over([2.0, 0.48], Boundary::Wall, vec![], 0.0, solver_settings);
            (scene.water[0].depth, scene.water[0].surface) = (Some(0.2), None);
            scene.water[0].rect.as_mut().unwrap().max[0] = 0.6;
            // Cells of 0.05 m along x: zero but one column of 0.5 m at x = 1.0.
            let (nx, ny) = (41, 2);
            let data = (0..ny).flat_map(|_| (0..nx).map(|i| if i == 20 { 0.5 } else { 0.0 })).collect();
            let map = Heightmap::new("terrain.heightmap", nx, ny, DVec2::ZERO, DVec2::new(2.0, 0.48), data).unwrap();
            scene.terrain.map = Some(map);
            let mut solver = b.solver(&scene);
            let v0 = solver.diagnostics().unwrap().volume;
            let mut farthest = 0.0f32;
            for _ in 0..10 {
                solver.advance_to(solver.time() + 0.1, &mut |_| {}).unwrap();
                farthest = solver.particles().unwrap().iter().map(|p| p[0]).fold(farthest, f32::max);
            }
            let d = solver.diagnostics().unwrap();
            println!("{} {slope}: farthest particle at x = {farthest:.3} m after 1 s, volume change {:.1e}", b.name, (d.volume - v0) / v0);
            assert!(farthest < 1.05, "{slope}: water passed the ridge at x = 1: a particle at {farthest}");
            assert!(((d.volume - v0) / v0).abs() < 1e-6);
        }
    }

    /// Water on a uniform frictionless incline (periodic both ways, so nothing holds it)
    /// accelerates as a whole at `g · slope`: every particle feels the same bed term and the
    /// pressure forces cancel pair by pair. The mean velocity after 1 s, against `−g s t`.
    fn water_on_a_frictionless_incline_accelerates_at_g_slope(b) {
        use swp::terrain::Layer;
        let slope = [0.05, -0.02];
        let solver_settings = SolverSettings { spacing: 0.04, ..SolverSettings::default() };
        let mut scene = lake_over([1.0, 0.8], Boundary::Periodic, vec![], 0.0, solver_settings);
        scene.terrain.layers = vec![Layer::Plane { origin: [0.0, 0.0], elevation: 0.0, slope }];
        (scene.water[0].depth, scene.water[0].surface) = (Some(0.1), None);
        let mut solver = b.solver(&scene);
        solver.advance_to(1.0, &mut |_| {}).unwrap();
        let d = solver.diagnostics().unwrap();
        let t = solver.time();
        for (axis, (momentum, slope)) in d.momentum.iter().zip(slope).enumerate() {
            let mean = momentum / d.volume;
            let exact = -G * slope * t;
            let error = (mean - exact).abs() / exact.abs();
            println!("{} axis {axis}: mean velocity {mean:.7} m/s at t = {t:.4} s, exact {exact:.7}: {error:.1e}", b.name);
            assert!(error < 1e-5, "axis {axis}: {mean} against {exact}");
        }
    }

    /// Thacker's planar oscillation in a paraboloid: the water's centroid circles the bowl at
    /// radius η with period `2π a / √(2 g h₀)`, the surface stays a plane. Three periods at
    /// spacing 0.04 m (H/s 4): the centroid's phase (as a period error), its radius (as the
    /// amplitude) and the particles' depth against the exact depth where they are.
    fn thackers_planar_oscillation_circles_the_bowl(b) {
        use swp::analytic::Thacker;
        use swp::scene::{Surface, SurfacePlane};
        use swp::terrain::Layer;
        let exact = Thacker { h0: 0.1, a: 1.0, eta: 0.5, center: [2.0, 2.0], g: G };
        let solver_settings = SolverSettings { spacing: 0.04, ..SolverSettings::default() };
        let mut scene = lake_over([4.0, 4.0], Boundary::Wall, vec![], 0.0, solver_settings);
        scene.terrain.layers = vec![Layer::Paraboloid { center: exact.center, radius: exact.a, depth: exact.h0 }];
        let k = exact.eta * exact.h0 / (exact.a * exact.a);
        scene.water[0].surface =
            Some(Surface::Plane(SurfacePlane { elevation: -k * exact.eta, slope: [2.0 * k, 0.0], origin: exact.center }));
        scene.water[0].velocity = exact.velocity(0.0);
        let mut solver = b.solver(&scene);
        let period = exact.period();
        for periods in [1.0, 3.0] {
            solver.advance_to(periods * period, &mut |_| {}).unwrap();
            let p = solver.particles().unwrap();
            let d = solver.diagnostics().unwrap();
            let t = solver.time();
            let (vol, mut c) = (d.volume, [0.0, 0.0]);
            let vols = solver.snapshot().unwrap().particles;
            let by_id: std::collections::HashMap<u32, f32> = vols.id.iter().copied().zip(vols.vol.iter().copied()).collect();
            for (i, r) in p.iter().enumerate() {
                let v = by_id[&(i as u32)] as f64;
                c[0] += v * r[0] as f64 / vol;
                c[1] += v * r[1] as f64 / vol;
            }
            let (x, y) = (c[0] - exact.center[0], c[1] - exact.center[1]);
            let radius = x.hypot(y);
            let lag = -y.atan2(x);
            let period_error = lag / (2.0 * std::f64::consts::PI * periods);
            let depth_l1 = p.iter().map(|r| (r[2] as f64 - exact.depth([r[0] as f64, r[1] as f64], t)).abs()).sum::<f64>()
                / (p.len() as f64 * exact.h0);
            // The surface's flatness and the velocity's uniformity where the water is 1 cm deep.
            let bed = scene.bed().unwrap();
            let (u, speed) = (exact.velocity(t), exact.eta * exact.omega());
            let wet = p.iter().filter(|r| r[2] > 0.01);
            let (mut tilt, mut shear) = (0.0f64, 0.0f64);
            for r in wet {
                let eta = r[2] as f64 + bed.elevation(glam::Vec2::new(r[0], r[1])) as f64;
                tilt = tilt.max((eta - exact.surface([r[0] as f64, r[1] as f64], t)).abs());
                shear = shear.max((r[3] as f64 - u[0]).hypot(r[4] as f64 - u[1]) / speed);
            }
            println!(
                "{} after {periods} periods ({t:.3} s, T = {period:.4} s): period error {:+.2} %, amplitude {radius:.4} m \
                 (exact {}), depth error {:.2} % of h0, surface within {:.2} % of h0, velocity within {:.1} % of η ω",
                b.name,
                100.0 * period_error,
                exact.eta,
                100.0 * depth_l1,
                100.0 * tilt / exact.h0,
                100.0 * shear
            );
            // The centroid moves by the bed term alone (the pair forces cancel), which is linear in
            // the position in a paraboloid, so its orbit is exact to rounding for any particles.
            assert!(period_error.abs() < 1e-4, "period error {period_error}");
            assert!((radius - exact.eta).abs() < 1e-4 * exact.eta, "amplitude {radius}");
            assert!(depth_l1 < 0.01, "depth error {depth_l1} of h0");
            assert!(tilt < 0.03 * exact.h0, "the surface is {tilt} m off the exact plane");
            assert!(shear < 0.1, "the velocity is {shear} of η ω off uniform");
        }
    }
}

/// A file of the repository: under the package root cargo runs the tests from, or, for a test
/// binary run by hand (`scripts/gpu-check.sh` on another machine), under the working folder.
fn repo_path(relative: &str) -> std::path::PathBuf {
    let root = std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_else(|| ".".into());
    std::path::Path::new(&root).join(relative)
}

/// ANUGA's y-averaged depth profiles of the hump dam break (`scripts/anuga_hump.py`, its finest
/// mesh), per output time: columns of 0.04 m along the 38 m channel.
fn anuga_hump_profiles() -> Vec<(f64, Vec<f64>)> {
    let text = std::fs::read_to_string(repo_path("docs/terrain/anuga-hump.csv")).expect("docs/terrain/anuga-hump.csv");
    let rows: Vec<(f64, f64, f64)> = text
        .lines()
        .skip(1)
        .map(|line| {
            let f: Vec<&str> = line.split(',').collect();
            (f[1].parse().unwrap(), f[2].parse().unwrap(), f[4].parse().unwrap())
        })
        .collect();
    let finest = rows.iter().map(|r| r.0).fold(f64::INFINITY, f64::min);
    let mut out: Vec<(f64, Vec<f64>)> = Vec::new();
    for &(dx, t, depth) in &rows {
        if dx != finest {
            continue;
        }
        match out.last_mut() {
            Some((last, profile)) if *last == t => profile.push(depth),
            _ => out.push((t, vec![depth])),
        }
    }
    out
}

backend_tests! {
    /// A dam break over a triangular hump (docs/terrain/hump.toml, the CADAM benchmark's
    /// geometry closed by walls) against ANUGA on the same bed, with either way of reading the
    /// bed's slope: the relative L1 difference of the y-averaged depth profile at 2, 5 and 10 s
    /// (the bore reaching the hump, overtopping it, and reflected by it and by the far wall).
    /// The bounds are the measured differences (1.7, 2.4 and 4.3–4.7 %, docs/terrain.md) with a
    /// margin; no volume is lost.
    fn a_dam_break_over_a_hump_follows_anuga(b) {
        use swp::terrain::BedSlope;
        let dir = repo_path("docs/terrain");
        let dir = dir.as_path();
        let text = std::fs::read_to_string(dir.join("hump.toml")).unwrap();
        let reference = anuga_hump_profiles();
        assert_eq!(reference.iter().map(|r| r.0).collect::<Vec<_>>(), [2.0, 5.0, 10.0]);
        // Lavapipe runs the default form only (CI minutes; the twin tests tie the kernel form's
        // GPU pass to the CPU's).
        let slopes: &[BedSlope] = if b.software { &[BedSlope::Point] } else { &BedSlope::ALL };
        for &slope in slopes {
            let mut scene = Scene::from_toml_in(&text, dir).unwrap();
            scene.solver.bed_slope = slope;
            let mut solver = b.solver(&scene);
            let volume = solver.diagnostics().unwrap().volume;
            let spec = RasterSpec::covering(scene.domain.min.into(), scene.domain.max.into(), 0.04, RasterMode::Sum);
            for (t, anuga) in &reference {
                solver.advance_to(*t, &mut |_| {}).unwrap();
                let profile = solver.raster(&spec).unwrap().column_means();
                assert_eq!(profile.len(), anuga.len());
                let l1 = relative_l1(&profile, anuga);
                println!("{} {slope:?} at {t} s: L1 against ANUGA {:.2} %", b.name, 100.0 * l1);
                let bound = match *t as u32 { 2 => 0.025, 5 => 0.035, _ => 0.06 };
                assert!(l1 < bound, "{slope:?} at {t} s: {l1} against ANUGA");
            }
            let lost = 1.0 - solver.diagnostics().unwrap().volume / volume;
            assert!(lost.abs() < 1e-6, "{slope:?}: {lost} of the volume lost");
            assert_sane(solver.as_ref(), &scene, "hump");
        }
    }
}

/// A 4 × 2 m basin 0.3 m deep, moving at `u` along x, with a 0.4 m square box held at its
/// centre.
fn held_box(boundary: &str, u: f64) -> Scene {
    Scene::from_toml(&format!(
        r#"
[domain]
min = [0.0, 0.0]
max = [4.0, 2.0]
boundary_x = "{boundary}"
boundary_y = "{boundary}"
[solver]
spacing = 0.04
[[water]]
rect = {{ min = [0.0, 0.0], max = [4.0, 2.0] }}
depth = 0.3
velocity = [{u}, 0.0]
[[object]]
box = {{ center = [2.0, 1.0], size = [0.4, 0.4] }}
"#
    ))
    .unwrap()
}

backend_tests! {
    /// The water's load on a box held still (`Solver::object_loads`): in a lake at rest the
    /// thrusts on opposite faces cancel, in a current the box is pushed downstream, and the
    /// torque on a box square to the flow stays near zero. Scale: the hydrostatic thrust on one
    /// face, `ρ g D² L / 2` = 176.6 N.
    fn a_held_box_feels_no_net_load_at_rest_and_is_pushed_downstream_by_a_current(b) {
        let thrust = 1000.0 * G * 0.3 * 0.3 / 2.0 * 0.4;
        for (boundary, u) in [("wall", 0.0), ("periodic", 0.5)] {
            let scene = held_box(boundary, u);
            let mut solver = b.solver(&scene);
            solver.advance_to(1.0, &mut |_| {}).unwrap();
            let load = solver.object_loads().unwrap()[0];
            println!("{} {boundary}, u = {u} m/s: force {:?} N, torque {:.3e} N·m", b.name, load.force, load.torque);
            if u == 0.0 {
                assert!(load.force.length() < 1e-2 * thrust, "a lake at rest pushes the box: {load:?}");
            } else {
                assert!(load.force.x > 0.05 * thrust, "the current does not push the box: {load:?}");
                assert!(load.force.y.abs() < 1e-2 * load.force.x, "a sideways load: {load:?}");
            }
            assert!(load.torque.abs() < 1e-3 * thrust * 0.4, "a torque on a square box: {load:?}");
        }
    }
}

/// A reservoir 0.3 m deep in a 1 m walled channel (periodic across, 0.64 m wide) held back by a
/// gate: a kinematic box spanning the channel from x = 1.0 to 1.2 m, at `spacing`.
fn gated_reservoir(spacing: f64) -> Scene {
    let gate_top = 0.64 - spacing;
    let water_end = 1.0 - spacing;
    Scene::from_toml(&format!(
        r#"
[domain]
min = [0.0, 0.0]
max = [2.0, 0.64]
boundary_x = "wall"
boundary_y = "periodic"
[solver]
spacing = {spacing}
[[water]]
rect = {{ min = [0.0, 0.0], max = [{water_end}, 0.64] }}
depth = 0.3
[[object]]
rect = {{ min = [1.0, 0.0], max = [1.2, {gate_top}] }}
"#
    ))
    .unwrap()
}

backend_tests! {
    /// The load's size against hydrostatics: a gate holding back still water is pushed with
    /// the thrust `ρ g h² W / 2` of the depth `h` against it over the channel's width `W`. After
    /// 2 s of settling, the force averaged over the next second (sampled every 0.05 s) against
    /// the thrust of the reservoir's rastered depth (mean over 0.2 < x < 0.7 m), at two
    /// spacings: the error and its fall with the spacing (docs/objects.md). A software adapter
    /// (lavapipe) runs the coarser only, and its thrust must be the CPU's.
    fn a_gate_holding_back_still_water_feels_its_hydrostatic_thrust(b) {
        let thrust_error = |b: &Backend, spacing: f64| {
            let scene = gated_reservoir(spacing);
            let mut solver = b.solver(&scene);
            solver.advance_to(2.0, &mut |_| {}).unwrap();
            let (mut force, mut samples) = (glam::DVec2::ZERO, 0);
            for k in 1..=20 {
                solver.advance_to(2.0 + 0.05 * k as f64, &mut |_| {}).unwrap();
                force += solver.object_loads().unwrap()[0].force;
                samples += 1;
            }
            force /= samples as f64;
            let spec = RasterSpec::covering(DVec2::new(0.2, 0.0), DVec2::new(0.7, 0.64), spacing, RasterMode::Sum);
            let column = solver.raster(&spec).unwrap().column_means();
            let h = column.iter().sum::<f64>() / column.len() as f64;
            let thrust = 1000.0 * G * h * h / 2.0 * 0.64;
            let error = force.x / thrust - 1.0;
            println!(
                "{} spacing {spacing}: force {:.2} N (sideways {:.2e} N) against ρ g h² W / 2 = {thrust:.2} N at h = {h:.4} m: {:+.2} %",
                b.name, force.x, force.y, 100.0 * error
            );
            assert!(force.y.abs() < 1e-3 * thrust, "a sideways load on the gate: {force}");
            error
        };
        if b.software {
            let (gpu, cpu) = (thrust_error(&b, 0.04), thrust_error(&Backend::cpu(), 0.04));
            assert!((gpu - cpu).abs() < 1e-4, "at 0.04 m the GPU's thrust is {gpu:+.5} off, the CPU's {cpu:+.5}");
            return;
        }
        let errors = [0.04, 0.02].map(|s| thrust_error(&b, s));
        // (measured: −1.81 % and −0.28 %)
        assert!(errors.iter().all(|e| e.abs() < 0.03), "thrust errors {errors:?}");
        assert!(errors[1].abs() < errors[0].abs(), "the thrust error does not fall with the spacing: {errors:?}");
    }
}

// Dynamic objects: moved by the water's force and torque, pushing back (two-way), on both
// backends (the GPU's host moves the bodies with the CPU's code; tests/gpu.rs compares them).

/// A `size` basin `depth` deep moving at `u` along x, with `objects` (TOML) in it.
fn basin_with(size: [f64; 2], boundary: &str, depth: f64, u: f64, spacing: f64, objects: &str) -> Scene {
    Scene::from_toml(&format!(
        r#"
[domain]
min = [0.0, 0.0]
max = [{}, {}]
boundary_x = "{boundary}"
boundary_y = "{boundary}"
[solver]
spacing = {spacing}
[[water]]
rect = {{ min = [0.0, 0.0], max = [{}, {}] }}
depth = {depth}
velocity = [{u}, 0.0]
{objects}
"#,
        size[0], size[1], size[0], size[1]
    ))
    .unwrap()
}

/// A 0.4 m square box of density 500 kg/m³ floating 0.15 m deep (12 kg) at `center`.
fn floating_box(center: [f64; 2]) -> String {
    format!(
        "[[object]]\nbox = {{ center = [{}, {}], size = [0.4, 0.4] }}\ndynamic = true\ndensity = 500.0\ndraft = 0.15\n",
        center[0], center[1]
    )
}

/// Total momentum of water (`ρ Σ V u`) and objects (`Σ m U`), kg·m/s.
fn total_momentum(solver: &mut dyn Solver, masses: &[f64]) -> (DVec2, DVec2) {
    let water = DVec2::from(solver.diagnostics().unwrap().momentum) * 1000.0;
    let bodies = (0..masses.len()).map(|i| solver.object_motion(i).unwrap().velocity * masses[i]).sum::<DVec2>();
    (water, bodies)
}

backend_tests! {
    /// A free box in a lake at rest stays where it is: the thrusts on its faces cancel as on a
    /// held box, so it neither drifts nor turns.
    fn a_free_body_in_a_lake_at_rest_stays_where_it_is(b) {
        let scene = basin_with([4.0, 2.0], "wall", 0.3, 0.0, 0.04, &floating_box([2.0, 1.0]));
        let mut solver = b.solver(&scene);
        solver.advance_to(3.0, &mut |_| {}).unwrap();
        let m = solver.object_motion(0).unwrap();
        let moved = m.position - DVec2::new(2.0, 1.0);
        println!("after 3 s: moved {moved:?} m, turned {:.2e} rad, speed {:.2e} m/s", m.angle, m.velocity.length());
        assert!(moved.length() < 2e-3, "the box drifts in a lake at rest: {m:?}");
        // (measured: 0.8 mm and 1.7 mrad; a face's thrust out of balance by 1 % would move the
        // 12 kg box 0.66 m in these 3 s)
        assert!(m.angle.abs() < 5e-3, "the box turns in a lake at rest: {m:?}");
        assert_sane(&*solver, &scene, "a free box in a lake at rest");
    }
}

backend_tests! {
    /// A free box in a uniform periodic current is carried: it accelerates toward the current's
    /// speed and then moves with the water, and the momentum of water and box together is
    /// conserved, since each pair force the box puts on the water it takes back (equal and
    /// opposite) and a periodic domain has no walls. The water's mean speed falls by what the box
    /// gains; the box's speed swings about it with the waves its start sent round the domain.
    fn a_free_body_in_a_periodic_current_is_carried_and_momentum_is_conserved(b) {
        let u = 0.5;
        let scene = basin_with([6.0, 2.0], "periodic", 0.3, u, 0.04, &floating_box([1.0, 1.0]));
        let mut solver = b.solver(&scene);
        let mass = 500.0 * 0.16 * 0.15;
        let (water0, bodies0) = total_momentum(&mut *solver, &[mass]);
        let mut early = Vec::new();
        for t in [0.01, 0.02, 0.05, 0.1] {
            solver.advance_to(t, &mut |_| {}).unwrap();
            early.push(solver.object_motion(0).unwrap().velocity.x);
        }
        let (mut mean, mut samples) = (0.0, 0);
        for k in 1..=40 {
            solver.advance_to(1.0 + 0.05 * k as f64, &mut |_| {}).unwrap();
            mean += solver.object_motion(0).unwrap().velocity.x;
            samples += 1;
        }
        mean /= samples as f64;
        let (water, bodies) = total_momentum(&mut *solver, &[mass]);
        let drift = (water + bodies) - (water0 + bodies0);
        let water_mass = 1000.0 * solver.diagnostics().unwrap().volume;
        let shared = (water0.x + bodies0.x) / (water_mass + mass);
        println!(
            "box speed at 0.01/0.02/0.05/0.1 s: {early:?} m/s, mean over 1–3 s {mean:.4} m/s (water and box together {shared:.4}); \
             box momentum {bodies} kg·m/s, total drift {drift} kg·m/s"
        );
        assert!(early.windows(2).all(|w| w[1] > w[0]), "the box does not accelerate from rest: {early:?}");
        assert!((mean - shared).abs() < 0.05 * u, "the box does not move with the current: {mean} against {shared}");
        assert!(drift.length() < 1e-3 * bodies.length(), "momentum of water and box is not conserved: {drift}");
    }
}

/// A dam break in an 8 × 1 m walled channel: water `depth` deep behind x = 2 m, dry beyond, and
/// `objects` (TOML).
fn dam_break_with(depth: f64, spacing: f64, objects: &str) -> Scene {
    Scene::from_toml(&format!(
        r#"
[domain]
min = [0.0, 0.0]
max = [8.0, 1.0]
[solver]
spacing = {spacing}
[[water]]
rect = {{ min = [0.0, 0.0], max = [2.0, 1.0] }}
depth = {depth}
{objects}
"#
    ))
    .unwrap()
}

/// How deep the square `a` (half-size `half`, pose `pa`) reaches into the square `b`: the
/// deepest of 40 points along each of `a`'s edges inside `b`, 0 where none is.
fn square_overlap(pa: &swp::solver::ObjectMotion, pb: &swp::solver::ObjectMotion, half: f64) -> f64 {
    let (ra, rb) = (DVec2::from_angle(pa.angle), DVec2::from_angle(-pb.angle));
    let corners = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)].map(|(x, y)| DVec2::new(x, y) * half);
    let mut deepest = 0.0f64;
    for k in 0..4 {
        let (c, d) = (corners[k], corners[(k + 1) % 4]);
        for s in 0..40 {
            let local = c + (d - c) * (s as f64 / 40.0);
            let q = rb.rotate(pa.position + ra.rotate(local) - pb.position);
            deepest = deepest.max(half - q.x.abs().max(q.y.abs()));
        }
    }
    deepest
}

/// Water particles inside a square of half-size `half` at `pose`, more than `skin` from its
/// edges: water trapped in a solid.
fn water_inside(particles: &[[f32; 5]], pose: &swp::solver::ObjectMotion, half: f64, skin: f64) -> usize {
    let to_local = DVec2::from_angle(-pose.angle);
    let inside = |p: &[f32; 5]| {
        let q = to_local.rotate(DVec2::new(p[0] as f64, p[1] as f64) - pose.position);
        q.x.abs().max(q.y.abs()) < half - skin
    };
    particles.iter().filter(|p| inside(p)).count()
}

backend_tests! {
    /// A free box in the path of a dam break is carried downstream, stays upright in the channel and
    /// holds no water.
    fn a_dam_break_carries_a_free_box_downstream(b) {
        let scene = dam_break_with(0.3, 0.04, &floating_box([3.0, 0.5]));
        let mut solver = b.solver(&scene);
        let mut xs = Vec::new();
        for t in [1.0, 2.0, 3.0] {
            solver.advance_to(t, &mut |_| {}).unwrap();
            xs.push(solver.object_motion(0).unwrap().position.x);
        }
        let m = solver.object_motion(0).unwrap();
        println!("box x at 1/2/3 s: {xs:?} m; at 3 s {m:?}");
        assert!(xs.windows(2).all(|w| w[1] > w[0]) && xs[2] > 4.0, "the box is not carried downstream: {xs:?}");
        assert!((m.position.y - 0.5).abs() < 0.3, "the box left the channel's middle: {m:?}");
        assert_eq!(water_inside(&solver.particles().unwrap(), &m, 0.2, 0.04), 0, "water inside the box");
        assert_sane(&*solver, &scene, "a dam break carrying a box");
    }
}

/// Runs `scene` (two free 0.4 m boxes) for `seconds`, checking every 0.02 s how deep one box
/// reaches into the other and past the channel's walls; returns the poses at each check and
/// the deepest of each.
fn two_boxes_run(b: &Backend, scene: &Scene, seconds: f64) -> (Vec<[swp::solver::ObjectMotion; 2]>, f64, f64) {
    let mut solver = b.solver(scene);
    let (mut deepest, mut past_wall, mut history) = (0.0f64, 0.0f64, Vec::new());
    let mut t = 0.0;
    while t < seconds - 1e-9 {
        t += 0.02;
        solver.advance_to(t, &mut |_| {}).unwrap();
        let (a, b) = (solver.object_motion(0).unwrap(), solver.object_motion(1).unwrap());
        deepest = deepest.max(square_overlap(&a, &b, 0.2)).max(square_overlap(&b, &a, 0.2));
        // One read of the water for both boxes (a read-back of the whole state on the GPU).
        let particles = solver.particles().unwrap();
        for m in [a, b] {
            let reach = 0.2 * (m.angle.cos().abs() + m.angle.sin().abs());
            past_wall = past_wall.max(reach - m.position.y).max(m.position.y + reach - 1.0);
            past_wall = past_wall.max(m.position.x + reach - 8.0);
            assert_eq!(water_inside(&particles, &m, 0.2, 0.04), 0, "water inside a box at {m:?}, t = {t}");
        }
        history.push([a, b]);
    }
    let poses = history[history.len() - 1];
    println!(
        "at {seconds} s: {:?}\n{:?}\ndeepest overlap {deepest:.2e} m, past a wall {past_wall:.2e} m",
        poses[0], poses[1]
    );
    assert_sane(&*solver, scene, "two boxes in a dam break");
    (history, deepest, past_wall)
}

backend_tests! {
    /// Two free boxes side by side across a dam break's path, 4 cm apart, are drawn together by
    /// the flow between them until they touch, and carried down the channel touching, the
    /// contact holding them apart against the flow that presses them together: neither ever
    /// reaches into the other or through a wall. (Where they meet the end wall, at 2.9 s, the
    /// outcome is sensitive: the CPU's pair is parted by the water the impact drives between
    /// them, the GPU's, a rounding away, stays together; neither is asserted.)
    fn two_boxes_side_by_side_are_drawn_together_and_never_pass_through_each_other(b) {
        let boxes = format!("{}{}", floating_box([3.0, 0.28]), floating_box([3.0, 0.72]));
        let (history, deepest, past_wall) = two_boxes_run(&b, &dam_break_with(0.3, 0.04, &boxes), 2.8);
        let gap = |p: &[swp::solver::ObjectMotion; 2]| p[1].position.y - p[0].position.y;
        let trace: Vec<String> = history.iter().step_by(10).map(|p| format!("{:.4}@{:.2}", gap(p), p[0].position.x)).collect();
        println!("{}: centres apart across the channel (@ x) every 0.2 s: {}", b.name, trace.join(" "));
        let touched = history.iter().position(|p| gap(p) < 0.4 + 1e-3).expect("the boxes never touch");
        let [a, b] = history[history.len() - 1];
        assert!(a.position.x > 7.0 && b.position.x > 7.0, "the boxes are not carried: {a:?} {b:?}");
        let widest = history[touched..].iter().map(gap).fold(0.0, f64::max);
        assert!(widest < 0.42, "the boxes part after touching ({widest} m) before the end wall");
        // The contacts leave the rounding of the projections (exactly 0 in the unit test).
        assert!(deepest < 1e-6, "one box reaches {deepest} m into the other");
        assert!(past_wall < 1e-6, "a box reaches {past_wall} m through a wall");
    }
}

backend_tests! {
    /// A box thrown by a dam break into another ahead of it pushes it on down the channel and
    /// never passes through it: the one behind stays behind.
    fn a_box_thrown_into_another_pushes_it_on_and_never_passes_through(b) {
        let boxes = format!("{}{}", floating_box([2.5, 0.5]), floating_box([3.2, 0.5]));
        let (history, deepest, past_wall) = two_boxes_run(&b, &dam_break_with(0.3, 0.04, &boxes), 2.5);
        let [a, b] = history[history.len() - 1];
        assert!(b.position.x > 4.0, "the box ahead is not carried on: {b:?}");
        assert!(b.position.x - a.position.x > 0.39, "the box behind passed into the one ahead: {a:?} {b:?}");
        assert!(deepest < 1e-6, "one box reaches {deepest} m into the other");
        assert!(past_wall < 1e-6, "a box reaches {past_wall} m through a wall");
    }
}

backend_tests! {
    /// A light body in fast flow stays stable: a 1 kg box, a tenth of what its area of water
    /// 0.1 m deep would weigh, hit by the bore of a dam break 1 m deep (the front runs at 6 m/s).
    /// The time step shrinks for its acceleration, so it neither explodes the step nor tunnels
    /// through the water or the walls.
    fn a_light_body_hit_by_a_one_metre_bore_stays_stable(b) {
        let light = "[[object]]\nbox = { center = [3.0, 0.5], size = [0.3, 0.3] }\ndynamic = true\nmass = 1.0\n";
        let scene = dam_break_with(1.0, 0.04, light);
        let mut solver = b.solver(&scene);
        let mut fastest = 0.0f64;
        let mut t = 0.0;
        while t < 2.0 - 1e-9 {
            t += 0.05;
            solver.advance_to(t, &mut |_| {}).unwrap();
            fastest = fastest.max(solver.object_motion(0).unwrap().velocity.length());
        }
        let m = solver.object_motion(0).unwrap();
        let steps = solver.stats().steps;
        println!("after 2 s in {steps} steps: fastest {fastest:.2} m/s, {m:?}");
        let reach = 0.15 * (m.angle.cos().abs() + m.angle.sin().abs());
        assert!(
            m.position.x > 4.0 && m.position.x + reach < 8.0 + 1e-3,
            "the box is not carried within the channel: {m:?}"
        );
        assert!(m.position.y - reach > -1e-3 && m.position.y + reach < 1.0 + 1e-3, "the box left the channel: {m:?}");
        assert!(fastest < 20.0, "the box was flung at {fastest} m/s by a 6 m/s front");
        assert!(steps < 20_000, "the step collapsed: {steps} steps for 2 s");
        assert_eq!(water_inside(&solver.particles().unwrap(), &m, 0.15, 0.04), 0, "water tunnelled into the box");
        assert_sane(&*solver, &scene, "a light box hit by a 1 m bore");
    }
}

backend_tests! {
    /// The `barrels` preset: a current carries five floating barrels past a moored boat. After 6 s
    /// every barrel is downstream of the boat, the barrels never overlap one another, none holds
    /// water, and the water is sane.
    fn the_barrels_preset_carries_every_barrel_past_the_boat(b) {
        let scene = swp::scene::preset("barrels").unwrap().scene().unwrap();
        let mut solver = b.solver(&scene);
        let (radius, mut closest) = (0.12, f64::INFINITY);
        let mut t = 0.0;
        while t < 6.0 - 1e-9 {
            t += 0.1;
            solver.advance_to(t, &mut |_| {}).unwrap();
            let barrels: Vec<DVec2> = (1..6).map(|k| solver.object_motion(k).unwrap().position).collect();
            for (i, a) in barrels.iter().enumerate() {
                for b in &barrels[i + 1..] {
                    closest = closest.min(a.distance(*b));
                }
            }
        }
        let boat = solver.object_motion(0).unwrap().position;
        let xs: Vec<f64> = (1..6).map(|k| solver.object_motion(k).unwrap().position.x).collect();
        println!("after 6 s: barrels at x = {xs:?} (the boat at {}), closest centres {closest:.4} m", boat.x);
        assert!(xs.iter().all(|&x| x > boat.x + 0.3), "a barrel is not past the boat: {xs:?}");
        assert!(closest > 2.0 * radius - 1e-6, "two barrels overlap: centres {closest} m apart");
        let inside = solver
            .particles()
            .unwrap()
            .iter()
            .filter(|p| {
                let x = DVec2::new(p[0] as f64, p[1] as f64);
                (1..6).any(|k| x.distance(solver.object_motion(k).unwrap().position) < radius - 0.04)
            })
            .count();
        assert_eq!(inside, 0, "water inside a barrel");
        assert_sane(&*solver, &scene, "the barrels preset");
    }
}

/// A supercritical stream `depth` deep at `speed` round a periodic 3 × 1.2 m channel, past a
/// kinematic cylinder of diameter 0.2 m held at (1, 0.6), at `spacing`.
fn cylinder_in_stream(spacing: f64, depth: f64, speed: f64) -> Scene {
    Scene::from_toml(&format!(
        r#"
[domain]
min = [0.0, 0.0]
max = [3.0, 1.2]
boundary_x = "periodic"
boundary_y = "periodic"
[solver]
spacing = {spacing}
[[water]]
rect = {{ min = [0.0, 0.0], max = [3.0, 1.2] }}
depth = {depth}
velocity = [{speed}, 0.0]
[[object]]
circle = {{ center = [1.0, 0.6], radius = 0.1 }}
"#
    ))
    .unwrap()
}

/// The drag on a cylinder in a supercritical shallow stream, by the modified Newtonian model of
/// hypersonic flow carried over to shallow water (the hydraulic analogy). A bow jump stands
/// ahead of the cylinder; behind it the depth is `h₂ = h₀ (√(1 + 8 Fr²) − 1)/2` and the speed
/// `u₂ = U h₀ / h₂` (mass and momentum across a normal jump), and the water comes to rest at the
/// nose at the stagnation depth `h_s = h₂ + u₂² / 2g` (Bernoulli behind the jump). On the front
/// half the depth-integrated pressure `½ ρ g h²` falls from the nose to the stream's at the
/// shoulders as `½ ρ g (h₀² + (h_s² − h₀²) cos²θ)`; the rear, which the stream at twice the wave
/// speed cannot turn into, is dry (as the runs find it). So
/// `F = ∫ ½ ρ g (h₀² + (h_s² − h₀²) cos²θ) cos θ r dθ = ρ g D (h_s² / 3 + h₀² / 6)`.
fn newtonian_drag(depth: f64, speed: f64, diameter: f64) -> f64 {
    let fr2 = speed * speed / (G * depth);
    let h2 = depth * ((1.0 + 8.0 * fr2).sqrt() - 1.0) / 2.0;
    let u2 = speed * depth / h2;
    let hs = h2 + u2 * u2 / (2.0 * G);
    1000.0 * G * diameter * (hs * hs / 3.0 + depth * depth / 6.0)
}

backend_tests! {
    /// The force on a kinematic cylinder held in a supercritical stream (Froude number 2,
    /// 0.1 m deep) against the modified Newtonian estimate ([`newtonian_drag`]), at three
    /// spacings: the force averaged over 0.3–0.6 s (the bow jump stands by 0.2 s), against the
    /// estimate for the water's mean speed then (the cylinder slows the periodic stream by a
    /// few per cent). The estimate is a model's, not an exact solution: the test asks that the
    /// error fall with each halving of the spacing, by less each time (convergence), and be
    /// under 30 % at the finest (docs/objects.md). A software adapter (lavapipe) runs the
    /// coarsest only (each finer one costs minutes of CI there), and its drag must be the CPU's.
    fn a_cylinder_in_a_supercritical_stream_feels_the_newtonian_drag(b) {
        let (depth, froude) = (0.1, 2.0);
        let speed = froude * (G * depth).sqrt();
        let drag_error = |b: &Backend, spacing: f64| {
            let scene = cylinder_in_stream(spacing, depth, speed);
            let mut solver = b.solver(&scene);
            solver.advance_to(0.3, &mut |_| {}).unwrap();
            let (mut force, mut mean_speed, mut samples) = (DVec2::ZERO, 0.0, 0);
            for k in 1..=10 {
                solver.advance_to(0.3 + 0.03 * k as f64, &mut |_| {}).unwrap();
                force += solver.object_loads().unwrap()[0].force;
                let d = solver.diagnostics().unwrap();
                mean_speed += d.momentum[0] / d.volume;
                samples += 1;
            }
            force /= samples as f64;
            mean_speed /= samples as f64;
            let estimate = newtonian_drag(depth, mean_speed, 0.2);
            let behind = solver.sample(&[DVec2::new(1.13, 0.6), DVec2::new(0.88, 0.6)]).unwrap();
            println!(
                "{} spacing {spacing}: drag {:.2} N (sideways {:.2e}) at a mean speed of {mean_speed:.3} m/s; \
                 Newtonian estimate {estimate:.2} N: {:+.1} %; depth 3 cm behind {:.4} m, 2 cm ahead {:.4} m",
                b.name, force.x, force.y, 100.0 * (force.x / estimate - 1.0), behind[0].height, behind[1].height
            );
            force.x / estimate - 1.0
        };
        if b.software {
            let (gpu, cpu) = (drag_error(&b, 0.04), drag_error(&Backend::cpu(), 0.04));
            assert!((gpu - cpu).abs() < 1e-3, "at 0.04 m the GPU's drag is {gpu:+.4} off, the CPU's {cpu:+.4}");
            return;
        }
        let forces: Vec<f64> = [0.04, 0.02, 0.01].map(|s| drag_error(&b, s)).to_vec();
        // (measured: +61 %, +34 %, +22 %; Richardson's extrapolation of the three: +11 %)
        let steps: Vec<f64> = forces.windows(2).map(|w| w[0] - w[1]).collect();
        println!("{}: errors {forces:?}, falling by {steps:?} with each halving of the spacing", b.name);
        assert!(steps.iter().all(|&s| s > 0.0), "the error does not fall with the spacing: {forces:?}");
        assert!(steps[1] < steps[0], "the drag does not converge: {forces:?}");
        assert!(forces[2].abs() < 0.3, "at 0.01 m the drag is {:+.0} % off the estimate", 100.0 * forces[2]);
    }
}
