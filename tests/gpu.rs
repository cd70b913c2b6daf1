//! The GPU backend against its CPU twin: every pass agrees (sort exactly, floats within a
//! stated tolerance), on sizes that are not powers of two, 0 and 1 particles, and a cell
//! holding every particle.
//!
//! Without an adapter these tests are skipped with a line saying so, unless SWP_REQUIRE_GPU=1
//! (CI sets it, with Mesa's lavapipe installed), in which case a missing adapter fails them.

mod common;

use std::sync::Arc;

use common::twin::{Fields, Twin};
use common::*;
use glam::DVec2;
use swp::scene::{Boundary, Integrator, Scene};
use swp::solver::{CpuSolver, GpuContext, GpuSolver, ParticleRecord, Pass, Solver};
use swp::sph::{KernelChoice, Smoothing};
use swp::terrain::{BedSlope, Heightmap, Layer};

fn gpu() -> Option<Arc<GpuContext>> {
    gpu_context()
}

fn pair(ctx: &Arc<GpuContext>, scene: &Scene) -> (CpuSolver, GpuSolver) {
    let seeding = scene.seed().unwrap();
    let gpu = GpuSolver::from_seeding(ctx.clone(), scene, seeding.clone()).unwrap();
    (CpuSolver::from_seeding(scene, seeding), gpu)
}

/// Largest |a − b| / scale over two arrays.
fn worst(a: &[f32], b: &[f32], scale: f32) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs() / scale).fold(0.0, f32::max)
}

/// Largest differences of two backends' particle records (`[x, y, h, u, v]`): in position
/// (either coordinate) and in height, m.
fn position_and_height_errors(c: &[ParticleRecord], g: &[ParticleRecord]) -> (f32, f32) {
    let col = |p: &[ParticleRecord], k: usize| p.iter().map(|r| r[k]).collect::<Vec<f32>>();
    let ex = worst(&col(c, 0), &col(g, 0), 1.0).max(worst(&col(c, 1), &col(g, 1), 1.0));
    (ex, worst(&col(c, 2), &col(g, 2), 1.0))
}

#[test]
fn sort_height_and_forces_agree_after_priming() {
    let Some(ctx) = gpu() else { return };
    for kernel in KERNELS {
        let mut scene = channel(
            settings(0.05, 2.0, kernel, Integrator::SymplecticEuler),
            vec![rect([0.0, 0.0], [5.0, 1.0], 1.0), rect([5.0, 0.0], [10.0, 1.0], 0.2)],
        );
        scene.domain.max[0] = 9.73;
        scene.water[1].rect.as_mut().unwrap().max[0] = 9.73;
        // Viscous, between walls: the force dispatch's three terms (pressure, the walls'
        // images, viscosity) are summed as the CPU's three passes sum them.
        scene.solver.viscosity = 1e-3;
        let (cpu, gpu) = pair(&ctx, &scene);
        let c = cpu.state();
        let twin = Twin::new(&ctx);
        twin.states(&format!("{kernel:?}, primed"), c, &gpu.state().unwrap(), 0, Fields { acc: true, ..Fields::BASIC });
        let g = twin.align(&format!("{kernel:?}"), c, &gpu.state().unwrap());
        let eh = worst(&c.h, &g.h, 1.0);
        let acc = |p: &swp::sph::Particles| p.acc.iter().flat_map(|a| [a.x, a.y]).collect::<Vec<f32>>();
        let ea = worst(&acc(c), &acc(&g), 9.81);
        println!("{kernel:?}: {} particles, height error {eh:.2e} m, acceleration error {ea:.2e} g", c.id.len());
        assert!(eh < 1e-5, "{kernel:?}: height differs by {eh}");
        assert!(ea < 1e-4, "{kernel:?}: acceleration differs by {ea} g");
    }
}

#[test]
fn a_thousand_dam_break_steps_agree() {
    let Some(ctx) = gpu() else { return };
    for integrator in INTEGRATORS {
        let mut scene = channel(
            settings(0.05, 2.0, KernelChoice::Consistent, integrator),
            vec![rect([0.0, 0.0], [5.0, 1.0], 1.0), rect([5.0, 0.0], [10.0, 1.0], 0.1)],
        );
        scene.solver.viscosity = 1e-3;
        let (mut cpu, mut gpu) = pair(&ctx, &scene);
        cpu.run_steps(1000).unwrap();
        gpu.run_steps(1000).unwrap();
        let twin = Twin::new(&ctx);
        let c = cpu.state();
        let all = Fields { acc: true, vel: true, ..Fields::BASIC };
        twin.states(&format!("{integrator:?}, 1,000 steps"), c, &gpu.state().unwrap(), 1000, all);
        let g = twin.align(&format!("{integrator:?}"), c, &gpu.state().unwrap());
        let pos = |p: &swp::sph::Particles| p.pos.iter().flat_map(|x| [x.x, x.y]).collect::<Vec<f32>>();
        let ex = worst(&pos(c), &pos(&g), 1.0);
        let eh = worst(&c.h, &g.h, 1.0);
        println!(
            "{integrator:?}: {} vs {} steps to t = {:.4} s; position error {ex:.2e} m, height error {eh:.2e} m",
            cpu.stats().steps,
            gpu.stats().steps,
            cpu.time()
        );
        twin.times(&format!("{integrator:?}"), cpu.time(), gpu.time(), 1000);
        assert!(ex < 1e-3 && eh < 1e-3, "{integrator:?}: positions off by {ex}, heights by {eh}");
    }
}

/// Every kind of ground at once: a heightmap (whose span ends inside the domain, so that some
/// water lies beyond it, on its clamped edge), a plane, a bump, a hollow and a bowl.
fn terrain_scene(smoothing: Smoothing, bed_slope: BedSlope) -> Scene {
    let layers = vec![
        Layer::Plane { origin: [0.0, 0.0], elevation: 0.05, slope: [0.03, -0.02] },
        Layer::Bump { center: [0.7, 0.8], radius: 0.3, height: 0.08 },
        Layer::Bump { center: [1.4, 0.5], radius: 0.25, height: -0.06 },
        Layer::Paraboloid { center: [1.0, 0.6], radius: 1.5, depth: 0.05 },
    ];
    let mut s = settings(0.04, 4.0, KernelChoice::Consistent, Integrator::SymplecticEuler);
    (s.smoothing, s.bed_slope) = (smoothing, bed_slope);
    let mut scene = lake_over([2.0, 1.2], Boundary::Wall, layers, 0.25, s);
    let (nx, ny) = (7, 5);
    let data = (0..nx * ny).map(|k| 0.02 * ((k * 7919) % 11) as f32 / 11.0).collect();
    let map = Heightmap::new("terrain.heightmap", nx, ny, DVec2::new(0.3, 0.2), DVec2::new(1.6, 1.0), data);
    scene.terrain.map = Some(map.unwrap());
    scene.water[0].velocity = [0.3, -0.1];
    scene
}

/// The bed's slope pass read at the point agrees bit for bit: the same accelerations after
/// the prime, the same positions, heights and step sizes after 200 steps, with a fixed and an
/// adaptive `H`.
#[test]
fn the_point_bed_slope_agrees_bit_for_bit() {
    let Some(ctx) = gpu() else { return };
    for smoothing in [Smoothing::Fixed, Smoothing::Adaptive] {
        let scene = terrain_scene(smoothing, BedSlope::Point);
        let (mut cpu, mut gpu) = pair(&ctx, &scene);
        assert!(cpu.plan().contains(&Pass::Terrain), "the scene has terrain");
        let twin = Twin::new(&ctx);
        let what = format!("{smoothing:?}");
        let accelerations = Fields { acc: true, ..Fields::BASIC };
        twin.states(&format!("{what}, primed"), cpu.state(), &gpu.state().unwrap(), 0, accelerations);
        cpu.run_steps(200).unwrap();
        gpu.run_steps(200).unwrap();
        let (c, g) = (cpu.state(), gpu.state().unwrap());
        println!("{smoothing:?}: {} particles, {} steps to t = {:.4} s", c.len(), cpu.stats().steps, cpu.time());
        twin.states(&format!("{what}, 200 steps"), c, &g, 200, Fields::BASIC);
        twin.times(&what, cpu.time(), gpu.time(), 200);
        let (dc, dg) = (cpu.diagnostics().unwrap(), gpu.diagnostics().unwrap());
        let energy = twin.bound(200, dc.potential_energy.abs() as f32) as f64;
        assert!(
            (dc.potential_energy - dg.potential_energy).abs() <= energy,
            "{smoothing:?}: the bed's potential energy {} against {}",
            dc.potential_energy,
            dg.potential_energy
        );
    }
}

/// The kernel slope sums a few hundred bed values per particle, and lavapipe's compiler
/// reassociates sums it sees whole, so the two agree within that rounding rather than to the
/// bit: after the prime each acceleration within `g · 4ε · max|b| · Σ|Ĝ| / H` (every value off
/// by at most 2 ulps, each difference weighted), positions and heights after 100 steps within
/// 1e-5 m; the measured differences are printed.
#[test]
fn the_kernel_bed_slope_agrees_within_its_rounding() {
    let Some(ctx) = gpu() else { return };
    for smoothing in [Smoothing::Fixed, Smoothing::Adaptive] {
        let scene = terrain_scene(smoothing, BedSlope::Kernel);
        let (mut cpu, mut gpu) = pair(&ctx, &scene);
        let c = cpu.state().clone();
        let g = Twin::new(&ctx).align(&format!("{smoothing:?}"), &c, &gpu.state().unwrap());
        let stencil = swp::terrain::bed_stencil(scene.solver.kernel, scene.solver.smoothing_ratio);
        let weights: f32 = stencil.iter().map(|q| q[2].abs() + q[3].abs()).sum();
        let (bed, h_min) = (scene.bed().unwrap(), scene.solver.smoothing_length() as f32 / 3.0);
        let most_b = c.pos.iter().map(|&p| bed.elevation(p).abs()).fold(0.1f32, f32::max);
        let bound = 9.81 * 4.0 * f32::EPSILON * most_b * weights / h_min;
        let worst_acc = (0..c.len()).map(|i| (c.acc[i] - g.acc[i]).length()).fold(0.0, f32::max);
        cpu.run_steps(100).unwrap();
        gpu.run_steps(100).unwrap();
        let (ex, eh) = position_and_height_errors(&cpu.particles().unwrap(), &gpu.particles().unwrap());
        println!(
            "{smoothing:?}: accelerations after the prime within {worst_acc:.2e} (bound {bound:.2e}); after 100 steps \
             positions within {ex:.2e} m, heights within {eh:.2e} m"
        );
        assert!(worst_acc <= bound, "{smoothing:?}: accelerations differ by {worst_acc}, more than {bound}");
        assert!(ex < 1e-5 && eh < 1e-5, "{smoothing:?}: positions off by {ex}, heights by {eh}");
    }
}

/// One step on both backends with the given water, then exact sort and equal state.
fn agree_after_a_step(ctx: &Arc<GpuContext>, scene: &Scene, what: &str) {
    let seeding = scene.seed().unwrap();
    let (mut cpu, mut gpu) = (
        CpuSolver::from_seeding(scene, seeding.clone()),
        GpuSolver::from_seeding(ctx.clone(), scene, seeding).unwrap(),
    );
    cpu.run_steps(3).unwrap();
    gpu.run_steps(3).unwrap();
    let twin = Twin::new(ctx);
    twin.states(what, cpu.state(), &gpu.state().unwrap(), 3, Fields::BASIC);
    twin.times(what, cpu.time(), gpu.time(), 3);
}

#[test]
fn edge_sizes_agree_zero_one_and_a_full_cell() {
    let Some(ctx) = gpu() else { return };
    let base = basin([1.0, 1.0], 0.3, settings(0.05, 2.0, KernelChoice::Consistent, Integrator::SymplecticEuler));
    let mut empty = base.clone();
    empty.water.clear();
    agree_after_a_step(&ctx, &empty, "no particles");
    let mut one = base.clone();
    one.water = vec![rect([0.5, 0.5], [0.55, 0.55], 0.3)];
    agree_after_a_step(&ctx, &one, "one particle");
    // Every particle in one cell: a 0.1 m block at spacing 0.01 with H = 0.2.
    let mut full = basin([2.0, 2.0], 0.3, settings(0.01, 20.0, KernelChoice::Consistent, Integrator::SymplecticEuler));
    full.solver.smoothing_ratio = 8.0;
    full.water = vec![rect([1.0, 1.0], [1.07, 1.07], 0.3)];
    agree_after_a_step(&ctx, &full, "one full cell");
}

#[test]
fn open_periodic_and_a_two_level_scan_agree() {
    let Some(ctx) = gpu() else { return };
    // 160 x 160 m at H = 0.2 m: 640,000 cells and the dead ones, a prefix sum over two levels
    // (313 blocks of 2,048, whose offsets every start adds).
    let mut wide = basin([160.0, 160.0], 0.3, settings(0.1, 2.0, KernelChoice::Paper, Integrator::Leapfrog));
    wide.water = vec![rect([10.0, 10.0], [12.3, 11.1], 0.5)];
    wide.domain.boundary_x = Boundary::Open;
    wide.domain.boundary_y = Boundary::Periodic;
    wide.output.cell = Some(1.0);
    agree_after_a_step(&ctx, &wide, "two-level scan");
    let mut open = channel(
        settings(0.05, 2.0, KernelChoice::Consistent, Integrator::SymplecticEuler),
        vec![rect([8.0, 0.0], [10.0, 1.0], 0.5)],
    );
    open.domain.boundary_x = Boundary::Open;
    open.water[0].velocity = [3.0, 0.0];
    let seeding = open.seed().unwrap();
    let (mut cpu, mut gpu) = (
        CpuSolver::from_seeding(&open, seeding.clone()),
        GpuSolver::from_seeding(ctx.clone(), &open, seeding).unwrap(),
    );
    cpu.run_steps(100).unwrap();
    gpu.run_steps(100).unwrap();
    let (dc, dg) = (cpu.diagnostics().unwrap(), gpu.diagnostics().unwrap());
    assert!(dc.particles < 640, "water should have left: {}", dc.particles);
    let twin = Twin::new(&ctx);
    twin.counts("open end", dc.particles, dg.particles, 0);
    assert!((dc.outflow_volume - dg.outflow_volume).abs() < 1e-9, "{} vs {}", dc.outflow_volume, dg.outflow_volume);
    twin.states("open end", cpu.state(), &gpu.state().unwrap(), 100, Fields { vel: true, ..Fields::BASIC });
}

/// Columns of 500 particles die at once (a fast sheet leaving through a long open end) and an
/// object sinks out through a wall, so its virtual points outside the domain die every step:
/// the sort spreads each step's deaths over many dead cells (`grid_count.wgsl`) and must still
/// give the CPU's stable order exactly.
#[test]
fn many_deaths_every_step_agree() {
    let Some(ctx) = gpu() else { return };
    let sheet = |object: &str| {
        Scene::from_toml(&format!(
            r#"
[domain]
min = [0.0, 0.0]
max = [2.0, 20.0]
boundary_x = "open"

[solver]
spacing = 0.04
dt = 0.0015

[[water]]
rect = {{ min = [0.0, 0.0], max = [1.5, 20.0] }}
depth = 0.3

[[water]]
rect = {{ min = [1.5, 0.0], max = [2.0, 20.0] }}
depth = 0.1
velocity = [20.0, 0.0]
{object}"#
        ))
        .unwrap()
    };
    let water = sheet("");
    let (mut cpu, mut gpu) = pair(&ctx, &water);
    let before = cpu.diagnostics().unwrap().particles;
    let mut most = 0;
    for _ in 0..10 {
        let was = cpu.diagnostics().unwrap().particles;
        cpu.run_steps(1).unwrap();
        gpu.run_steps(1).unwrap();
        most = most.max(was - cpu.diagnostics().unwrap().particles);
    }
    let (dc, dg) = (cpu.diagnostics().unwrap(), gpu.diagnostics().unwrap());
    println!("deaths: {} of {before} particles in 10 steps, up to {most} in one", before - dc.particles);
    assert!(most >= 500, "a step should lose a whole column of 500: {most}");
    let twin = Twin::new(&ctx);
    twin.counts("deaths", dc.particles, dg.particles, 0);
    twin.states("deaths", cpu.state(), &gpu.state().unwrap(), 10, Fields { vel: true, ..Fields::BASIC });

    // The object's virtual points are placed in f32 on the GPU (see objects_agree), so its
    // water agrees to a tolerance, not bit for bit. Its centre is off the lattice's rows: a row
    // of points that reaches y = 0 exactly is kept or dropped by the last bit of its position.
    let sinking = sheet("[[object]]\nbox = { center = [0.7, 0.3137], size = [0.6, 0.6] }\nvelocity = [0.0, -10.0]\n");
    let (mut cpu, mut gpu) = pair(&ctx, &sinking);
    cpu.run_steps(10).unwrap();
    gpu.run_steps(10).unwrap();
    let (ex, eh) = position_and_height_errors(&cpu.particles().unwrap(), &gpu.particles().unwrap());
    let y = gpu.object_motion(0).unwrap().position.y;
    println!("sinking object at y = {y:.3} m: position error {ex:.2e} m, height error {eh:.2e} m");
    assert!(y < 0.2, "the object should be half out: y = {y}");
    assert!(ex < 1e-4 && eh < 5e-4, "positions off by {ex}, heights by {eh}");
}

/// A 5 m column 1 m deep at one end of the channel, released: the scene the raster tests read.
fn column_in_channel() -> Scene {
    channel(
        settings(0.05, 2.0, KernelChoice::Consistent, Integrator::SymplecticEuler),
        vec![rect([0.0, 0.0], [5.0, 1.0], 1.0)],
    )
}

#[test]
fn rasters_agree_in_both_modes() {
    let Some(ctx) = gpu() else { return };
    let scene = column_in_channel();
    let (mut cpu, mut gpu) = pair(&ctx, &scene);
    cpu.run_steps(50).unwrap();
    gpu.run_steps(50).unwrap();
    for mode in [swp::scene::RasterMode::Sum, swp::scene::RasterMode::Normalized] {
        let spec =
            swp::field::RasterSpec::covering(glam::DVec2::new(-0.3, 0.1), glam::DVec2::new(7.7, 0.75), 0.037, mode);
        let (c, g) = (cpu.raster(&spec).unwrap(), gpu.raster(&spec).unwrap());
        let e = worst(&c.data, &g.data, 1.0);
        println!("{mode:?}: {} x {} cells, largest difference {e:.2e} m", c.nx, c.ny);
        assert!(e < 1e-5, "{mode:?}: rasters differ by {e}");
    }
}

#[test]
fn a_raster_read_back_in_flight_does_not_hold_up_the_steps() {
    let Some(ctx) = gpu() else { return };
    let scene = column_in_channel();
    let (mut cpu, mut gpu) = pair(&ctx, &scene);
    cpu.run_steps(30).unwrap();
    gpu.run_steps(30).unwrap();
    let spec = swp::field::RasterSpec::of_scene(&scene);
    let now = gpu.raster(&spec).unwrap();
    // Two read-backs in flight while 40 more steps are recorded and run.
    let (first, second) = (gpu.raster_later(&spec), gpu.raster_later(&spec));
    gpu.run_steps(40).unwrap();
    assert_eq!(first.wait().unwrap(), now, "a deferred raster is the state when it was asked for, bit for bit");
    assert_eq!(second.wait().unwrap(), now);
    cpu.run_steps(40).unwrap();
    let (c, g) = (cpu.raster(&spec).unwrap(), gpu.raster(&spec).unwrap());
    assert!(worst(&c.data, &g.data, 1.0) < 1e-5, "the steps taken meanwhile are the CPU's");
    assert_ne!(g, now, "and they moved the water");
}

/// A stream's frames and the batches between them read back through a few staging buffers
/// kept by the solver, not a fresh one each: after the first frames no buffer is made, and a
/// frame read through a reused buffer is that moment's field, not an earlier frame's.
#[test]
fn frames_and_batches_reuse_their_staging_buffers() {
    let Some(ctx) = gpu() else { return };
    let scene = column_in_channel();
    let mut gpu = GpuSolver::new(ctx, &scene).unwrap();
    let spec = swp::field::RasterSpec::of_scene(&scene);
    // Batches of different lengths, as a daemon's are.
    let mut frame = |steps: u64| {
        gpu.run_steps(steps).unwrap();
        let (later, now) = (gpu.raster_later(&spec), gpu.raster(&spec).unwrap());
        assert_eq!(later.wait().unwrap(), now, "two read-backs of one moment agree");
        (now, gpu.staging_buffers_made())
    };
    let (mut last, warm) = frame(3);
    for k in 0..20 {
        let (field, made) = frame(1 + k % 5);
        assert_ne!(field, last, "frame {k} is a new moment's field");
        assert_eq!(made, warm, "frame {k} made a staging buffer");
        last = field;
    }
    println!("{warm} staging buffers for 21 frames and 21 batches");
    assert!(warm <= 3, "{warm} staging buffers made");
}

#[test]
fn a_refused_fixed_step_leaves_the_gpu_state_untouched() {
    let Some(ctx) = gpu() else { return };
    let mut scene = basin([1.0, 1.0], 0.5, settings(0.05, 2.0, KernelChoice::Consistent, Integrator::SymplecticEuler));
    (scene.solver.cfl, scene.solver.dt) = (None, Some(scene.solver.smoothing_length() / (9.81f64 * 0.5).sqrt()));
    let mut gpu = GpuSolver::new(ctx, &scene).unwrap();
    let before = gpu.particles().unwrap();
    assert!(matches!(gpu.step(f64::INFINITY), Err(swp::solver::StepError::Unstable { .. })));
    assert_eq!(gpu.time(), 0.0);
    assert_eq!(gpu.particles().unwrap(), before);
}

/// A 3 m column released into the channel with an adaptive smoothing length: its front thins
/// within a few dozen steps, so lengths differ from `H₀` soon.
fn adaptive_dam_break() -> Scene {
    let mut scene = channel(
        settings(0.05, 4.0, KernelChoice::Consistent, Integrator::SymplecticEuler),
        vec![rect([0.0, 0.0], [3.0, 0.8], 0.6)],
    );
    scene.solver.smoothing = swp::sph::Smoothing::Adaptive;
    scene
}

/// A step of dt = 0 (a refused fixed step here; `advance_to` pads its last batch with them)
/// leaves an adaptive scene's state as it was, its smoothing lengths included: the height
/// solve only re-reads the heights at the lengths there are.
#[test]
fn a_step_of_no_time_leaves_the_adaptive_lengths_untouched() {
    let Some(ctx) = gpu() else { return };
    let scene = adaptive_dam_break();
    let mut gpu = GpuSolver::new(ctx, &scene).unwrap();
    gpu.run_steps(40).unwrap();
    let before = gpu.state().unwrap();
    // The same solver with its step fixed far past the stability limit: refused, dt = 0.
    let mut refusing = GpuSolver::from_seeding(
        gpu_context().unwrap(),
        &{
            let mut s = scene.clone();
            (s.solver.cfl, s.solver.dt) = (None, Some(1.0));
            s
        },
        gpu.snapshot().unwrap(),
    )
    .unwrap();
    let primed = refusing.state().unwrap();
    assert_eq!(primed.smoothing, before.smoothing, "the resumed prime keeps the lengths");
    assert!(matches!(refusing.step(f64::INFINITY), Err(swp::solver::StepError::Unstable { .. })));
    let after = refusing.state().unwrap();
    assert_eq!(after.smoothing, before.smoothing, "a step of no time moved the smoothing lengths");
    assert_eq!((after.h, after.acc, after.pos), (before.h, before.acc, before.pos));
}

/// The GPU's loads pass (`shaders/object_loads*.wgsl`) against its CPU twin, the CPU's loads of
/// the GPU's own state. They differ by the GPU's f32 sum per virtual particle (the CPU sums each
/// pair in f64) and by its f32 placement of the virtual particles with its own cos/sin (one
/// ulp of a coordinate, carried through the pair terms' gradient).
fn loads_pass_agrees_with_its_twin(scene: &swp::scene::Scene, gpu: &mut dyn Solver, what: &str) {
    let state = gpu.snapshot().unwrap();
    let radii: Vec<f64> =
        state.objects.iter().map(|o| o.points.iter().map(|p| p.length()).fold(0.0, f32::max) as f64).collect();
    let twin = CpuSolver::from_seeding(scene, state).object_loads().unwrap();
    let own = gpu.object_loads().unwrap();
    assert_eq!(own.len(), twin.len());
    for (k, (g, c)) in own.iter().zip(&twin).enumerate() {
        let df = (g.force - c.force).length() / c.force.length();
        // Relative to the torque, or where that is near zero (a boat moving straight) to the
        // force's at the object's radius.
        let dt = (g.torque - c.torque).abs() / c.torque.abs().max(radii[k] * c.force.length());
        println!("{what}: object {k}'s loads pass against its twin: {df:.1e} in force, {dt:.1e} in torque");
        assert!(df < 1e-5 && dt < 1e-5, "{what}: object {k}: {g:?} on the GPU, {c:?} from its twin");
    }
}

/// Asking for the loads between steps changes nothing of the steps: the query lays the virtual
/// particles out and sorts them as the next step does again, and leaves the step's control
/// block to the next batch.
#[test]
fn loads_between_steps_leave_the_steps_unchanged() {
    let Some(ctx) = gpu() else { return };
    let mut scene = swp::scene::preset("pond-boat").unwrap().scene().unwrap();
    scene.object[0].angular_velocity = 1.5;
    let (_, mut asked) = pair(&ctx, &scene);
    let (_, mut left) = pair(&ctx, &scene);
    for _ in 0..3 {
        assert!(asked.object_loads().unwrap()[0].force.length() > 0.0);
        asked.run_steps(10).unwrap();
        left.run_steps(10).unwrap();
    }
    assert_eq!(asked.time(), left.time());
    assert_eq!(asked.object_motion(0).unwrap(), left.object_motion(0).unwrap());
    assert!(asked.particles().unwrap() == left.particles().unwrap(), "a loads query changed the water");
}

#[test]
fn objects_agree() {
    let Some(ctx) = gpu() else { return };
    let mut scene = swp::scene::preset("pond-boat").unwrap().scene().unwrap();
    scene.object[0].angular_velocity = 1.5;
    // A fixed step: with an adaptive one, dt follows max |a| next to the boat, which is
    // sensitive to the last bit of each virtual particle's position (the GPU places them in
    // f32 with its own cos/sin, the CPU in f64), and the two runs drift apart in time.
    scene.solver.dt = Some(0.002);
    let (mut cpu, mut gpu) = pair(&ctx, &scene);
    cpu.run_steps(100).unwrap();
    gpu.run_steps(100).unwrap();
    // A fixed step: the times are sums of the same f64 steps on both.
    assert_eq!(cpu.time(), gpu.time());
    let (ex, eh) = position_and_height_errors(&cpu.particles().unwrap(), &gpu.particles().unwrap());
    let (mc, mg) = (cpu.object_motion(0).unwrap(), gpu.object_motion(0).unwrap());
    println!(
        "objects, 100 steps: position error {ex:.2e} m, height error {eh:.2e} m, boat {:.6} vs {:.6}",
        mc.position, mg.position
    );
    assert!((mc.position - mg.position).length() < 1e-5 && (mc.angle - mg.angle).abs() < 1e-5, "{mc:?} vs {mg:?}");
    // Virtual particles are placed in f32 with the GPU's cos/sin (one ulp from the CPU's f64
    // placement), and the boat's strong pressure carries that into the water: measured on
    // lavapipe 5.5e-6 m in position and 5.8e-6 m in height on the defaults (`H/s = 4`), and
    // 2.4e-5 and 1.2e-4 m at `H/s = 2`.
    assert!(ex < 3e-5 && eh < 3e-5, "positions off by {ex}, heights by {eh}");
    // The water's load on the boat, evaluated from each backend's state: the states' difference
    // above carried through the boat's pressure.
    let (lc, lg) = (cpu.object_loads().unwrap()[0], gpu.object_loads().unwrap()[0]);
    let (df, dt) =
        ((lc.force - lg.force).length() / lc.force.length(), (lc.torque - lg.torque).abs() / lc.torque.abs());
    println!(
        "boat load: {:?} N, {:.4} N·m on the CPU; relative difference {df:.1e} in force, {dt:.1e} in torque",
        lc.force, lc.torque
    );
    // (measured on lavapipe: 1.7e-6 and 1.8e-6)
    assert!(df < 2e-5 && dt < 2e-5, "loads {lc:?} against {lg:?}");
    loads_pass_agrees_with_its_twin(&scene, &mut gpu, "objects");
    // Moving an object between steps reaches the GPU.
    let mut m = gpu.object_motion(0).unwrap();
    m.position.y += 0.5;
    m.velocity = glam::DVec2::ZERO;
    m.angular_velocity = 0.0;
    gpu.set_object_motion(0, m).unwrap();
    cpu.set_object_motion(0, m).unwrap();
    // The loads between steps are those of the pose just set, on both backends.
    let (lc, lg) = (cpu.object_loads().unwrap()[0], gpu.object_loads().unwrap()[0]);
    println!("moved boat load: {:?} N on the CPU, {:?} N on the GPU", lc.force, lg.force);
    assert!((lc.force - lg.force).length() < 2e-5 * lc.force.length(), "loads after a move: {lc:?} against {lg:?}");
    gpu.run_steps(3).unwrap();
    assert_eq!(gpu.object_motion(0).unwrap().position, m.position);
}

#[test]
fn a_failed_read_back_is_an_error_at_every_read_never_data() {
    if gpu().is_none() {
        return;
    }
    // A device of its own: the failures injected on it reach no other test's reads.
    let ctx = GpuContext::new(swp::solver::gpu::AdapterChoice::Any).unwrap();
    let scene = basin([1.0, 1.0], 0.5, settings(0.05, 2.0, KernelChoice::Consistent, Integrator::SymplecticEuler));
    let mut gpu = GpuSolver::new(ctx.clone(), &scene).unwrap();
    let spec = swp::field::RasterSpec::covering(glam::DVec2::ZERO, glam::DVec2::ONE, 0.05, swp::scene::RasterMode::Sum);
    use swp::solver::{DeviceError::Injected, StepError};
    ctx.fail_readbacks(1);
    assert_eq!(gpu.particles(), Err(Injected));
    ctx.fail_readbacks(1);
    assert_eq!(gpu.diagnostics(), Err(Injected));
    ctx.fail_readbacks(1);
    assert_eq!(gpu.raster(&spec), Err(Injected));
    ctx.fail_readbacks(1);
    assert_eq!(gpu.raster_later(&spec).wait(), Err(Injected));
    ctx.fail_readbacks(1);
    assert_eq!(gpu.sample(&[glam::DVec2::splat(0.5)]), Err(StepError::Device(Injected)));
    ctx.fail_readbacks(1);
    assert!(matches!(gpu.snapshot(), Err(StepError::Device(Injected))));
    ctx.fail_readbacks(1);
    assert_eq!(gpu.step(f64::INFINITY), Err(StepError::Device(Injected)));
    // Nothing left to fail: every read answers again.
    let d = gpu.diagnostics().unwrap();
    assert!(d.volume > 0.0 && d.particles > 0, "{d:?}");
    assert_eq!(gpu.particles().unwrap().len(), d.particles);
}

/// An adaptive smoothing length on both backends: a dam break whose front thins (walls at the
/// ends, periodic across), both kernel sets and both integrators, with and without viscosity.
/// The GPU solves the same lengths in the same order, so sort, smoothing lengths, heights,
/// accelerations, positions and step sizes agree bit for bit on lavapipe after the prime and
/// after 300 steps; the one exception is the `paper` set's viscous term (the clamped spiky
/// Laplacian), which lavapipe rounds 1 ulp off the CPU in a few pairs a step (measured: 19
/// of 1920 accelerations in the first step; not a fused multiply-add in `3r − H`, tried; the
/// cause is not found). The dam break's splashing front amplifies such bits (0.8 m apart
/// after 300 steps), so that run is compared after 5 steps, to a tolerance.
#[test]
fn an_adaptive_smoothing_length_agrees_bit_for_bit() {
    let Some(ctx) = gpu() else { return };
    for (kernel, integrator, viscosity) in [
        (KernelChoice::Consistent, Integrator::SymplecticEuler, 1e-3),
        (KernelChoice::Consistent, Integrator::Leapfrog, 1e-3),
        (KernelChoice::Paper, Integrator::Leapfrog, 0.0),
        (KernelChoice::Paper, Integrator::SymplecticEuler, 1e-3),
    ] {
        let mut scene = channel(
            settings(0.05, 4.0, kernel, integrator),
            vec![rect([0.0, 0.0], [3.0, 0.8], 0.6), rect([3.0, 0.0], [6.0, 0.8], 0.02)],
        );
        scene.solver.smoothing = swp::sph::Smoothing::Adaptive;
        scene.solver.viscosity = viscosity;
        let exact = !(kernel == KernelChoice::Paper && viscosity > 0.0);
        let twin = Twin::new(&ctx);
        let (mut cpu, mut gpu) = pair(&ctx, &scene);
        let what = format!("{kernel:?}, {integrator:?}, viscosity {viscosity}");
        let agree = |cpu: &CpuSolver, gpu: &GpuSolver, when: &str| {
            let (c, g) = (cpu.state(), gpu.state().unwrap());
            let lengths = g.smoothing.iter().fold((f32::INFINITY, 0.0f32), |(lo, hi), &h| (lo.min(h), hi.max(h)));
            println!("{what} {when}: {} particles, H in {:.4}..{:.4} m", g.id.len(), lengths.0, lengths.1);
            if exact {
                let steps = cpu.stats().steps;
                let fields = Fields { acc: true, smoothing: true, ..Fields::BASIC };
                twin.states(&format!("{what} {when}"), c, &g, steps, fields);
                twin.times(&format!("{what} {when}"), cpu.time(), gpu.time(), steps);
            } else {
                let (ex, eh) = position_and_height_errors(&cpu.particles().unwrap(), &gpu.particles().unwrap());
                println!("{what} {when}: position error {ex:.2e} m, height error {eh:.2e} m");
                assert!(ex < 1e-4 && eh < 1e-4, "{what} {when}: positions off by {ex}, heights by {eh}");
            }
            lengths
        };
        agree(&cpu, &gpu, "primed");
        let steps = if exact { 300 } else { 5 };
        cpu.run_steps(steps).unwrap();
        gpu.run_steps(steps).unwrap();
        let (_, longest) = agree(&cpu, &gpu, &format!("after {steps} steps"));
        let h0 = scene.solver.smoothing_length() as f32;
        assert!(longest > 1.2 * h0, "{what}: the thin water's H should have grown from {h0}: {longest}");
    }
}

/// Objects, rasters in both modes and samples with an adaptive smoothing length: the GPU
/// reads each particle's own kernel as the CPU does.
#[test]
fn adaptive_objects_rasters_and_samples_agree() {
    let Some(ctx) = gpu() else { return };
    let mut scene = swp::scene::preset("pond-boat").unwrap().scene().unwrap();
    scene.solver.smoothing = swp::sph::Smoothing::Adaptive;
    scene.solver.dt = Some(0.002);
    let (mut cpu, mut gpu) = pair(&ctx, &scene);
    cpu.run_steps(60).unwrap();
    gpu.run_steps(60).unwrap();
    assert_eq!(cpu.time(), gpu.time());
    let (ex, eh) = position_and_height_errors(&cpu.particles().unwrap(), &gpu.particles().unwrap());
    println!("adaptive objects, 60 steps: position error {ex:.2e} m, height error {eh:.2e} m");
    // As `objects_agree`: the GPU places virtual particles in f32 with its own cos/sin.
    assert!(ex < 3e-5 && eh < 3e-5, "positions off by {ex}, heights by {eh}");
    // The gather reaches every water particle whose own smoothing length reaches the object.
    loads_pass_agrees_with_its_twin(&scene, &mut gpu, "adaptive objects");
    let (lo, hi) = (glam::DVec2::from(scene.domain.min), glam::DVec2::from(scene.domain.max));
    for mode in [swp::scene::RasterMode::Sum, swp::scene::RasterMode::Normalized] {
        let spec = swp::field::RasterSpec::covering(lo - 0.2, hi + 0.2, 0.071, mode);
        let (c, g) = (cpu.raster(&spec).unwrap(), gpu.raster(&spec).unwrap());
        let e = worst(&c.data, &g.data, 1.0);
        println!("adaptive raster {mode:?}: {} x {} cells, largest difference {e:.2e} m", c.nx, c.ny);
        assert!(e < 1e-5, "{mode:?}: rasters differ by {e}");
    }
    let points: Vec<glam::DVec2> = (0..40).map(|k| lo + (hi - lo) * (k as f64 + 0.5) / 40.0).collect();
    let (c, g) = (cpu.sample(&points).unwrap(), gpu.sample(&points).unwrap());
    for (a, b) in c.iter().zip(&g) {
        assert!((a.height - b.height).abs() < 1e-5, "samples differ: {a:?} vs {b:?}");
    }
}

/// A still lake in a walled basin with an adaptive smoothing length: the GPU keeps its depth
/// up to the walls (a still body keeps `H0` there too), with the CPU's lengths and heights.
#[test]
fn an_adaptive_still_lake_keeps_its_depth_on_the_gpu() {
    let Some(ctx) = gpu() else { return };
    let mut scene = basin([1.0, 0.7], 0.4, settings(0.025, 4.0, KernelChoice::Consistent, Integrator::SymplecticEuler));
    scene.solver.smoothing = swp::sph::Smoothing::Adaptive;
    let (mut cpu, mut gpu) = pair(&ctx, &scene);
    cpu.run_steps(20).unwrap();
    gpu.run_steps(20).unwrap();
    let (c, g) = (cpu.state(), gpu.state().unwrap());
    Twin::new(&ctx).states("still lake", c, &g, 20, Fields { smoothing: true, ..Fields::BASIC });
    let worst_h = g.h.iter().map(|h| (h / 0.4 - 1.0).abs()).fold(0.0f32, f32::max);
    println!("adaptive still lake on the GPU: heights within {worst_h:.2e} of the depth");
    assert!(worst_h < 1e-3, "a still lake should read its depth: {worst_h}");
}

/// A GPU snapshot of an adaptive scene carries each particle's `H`: a solver built from it
/// (on either backend) takes the steps the running one takes, bit for bit.
#[test]
fn an_adaptive_snapshot_resumes_bit_for_bit() {
    let Some(ctx) = gpu() else { return };
    let scene = adaptive_dam_break();
    let mut running = GpuSolver::new(ctx.clone(), &scene).unwrap();
    running.run_steps(40).unwrap();
    let snapshot = running.snapshot().unwrap();
    assert_eq!(snapshot.particles.smoothing.len(), snapshot.particles.len(), "the snapshot carries every H");
    assert!(snapshot.particles.smoothing.iter().any(|&h| h != scene.solver.smoothing_length() as f32));
    let mut resumed = GpuSolver::from_seeding(ctx.clone(), &scene, snapshot.clone()).unwrap();
    let mut on_cpu = CpuSolver::from_seeding(&scene, snapshot);
    for s in [&mut running as &mut dyn Solver, &mut resumed, &mut on_cpu] {
        s.run_steps(30).unwrap();
    }
    let want = running.particles().unwrap();
    assert_eq!(resumed.particles().unwrap(), want, "the resumed GPU solver continues bit-identically");
    assert_eq!(resumed.time(), running.time());
    // The CPU solver given the GPU's snapshot is the GPU's twin from there on.
    let twin = Twin::new(&ctx);
    twin.states(
        "resumed on the CPU",
        on_cpu.state(),
        &running.state().unwrap(),
        30,
        Fields { vel: true, smoothing: true, ..Fields::BASIC },
    );
    twin.times("resumed on the CPU", on_cpu.time(), running.time(), 30);
}

/// Dynamic objects on the GPU take the CPU's steps: the host moves the bodies with the CPU's
/// code (kicks, drift, contacts, seams), the GPU moves the water out of them
/// (`shaders/object_push.wgsl`, twin `contact::push_water_out`) and sums the impulses and loads
/// they take. What differs is f32 rounding: the GPU's cos/sin and its fixed-point impulse sums
/// against the CPU's f64 ones, which the bodies feed back into the water step after step.
/// Two scenes: a dam break throwing a box into a box and a disc (contacts, water pushed out of
/// moving bodies), and a periodic current carrying a box across the seam.
#[test]
fn dynamic_objects_agree() {
    let Some(ctx) = gpu() else { return };
    let dam_break = "[domain]\nmin = [0.0, 0.0]\nmax = [3.0, 1.0]\n[solver]\nspacing = 0.04\n\
        [[water]]\nrect = { min = [0.0, 0.0], max = [1.0, 1.0] }\ndepth = 0.3\n\
        [[object]]\nbox = { center = [1.3, 0.5], size = [0.3, 0.3] }\ndynamic = true\ndensity = 500.0\ndraft = 0.15\n\
        [[object]]\nbox = { center = [1.75, 0.45], size = [0.3, 0.3] }\ndynamic = true\nmass = 5.0\n\
        [[object]]\ncircle = { center = [1.3, 0.15], radius = 0.1 }\ndynamic = true\nmass = 2.0\n\
        [[object]]\ncircle = { center = [2.5, 0.8], radius = 0.1 }\n";
    let current =
        "[domain]\nmin = [0.0, 0.0]\nmax = [2.0, 1.0]\nboundary_x = \"periodic\"\nboundary_y = \"periodic\"\n\
        [solver]\nspacing = 0.04\n\
        [[water]]\nrect = { min = [0.0, 0.0], max = [2.0, 1.0] }\ndepth = 0.3\nvelocity = [1.0, 0.0]\n\
        [[object]]\nbox = { center = [1.75, 0.5], size = [0.4, 0.3] }\ndynamic = true\ndensity = 500.0\ndraft = 0.15\n";
    for (what, toml, steps) in [("dam break", dam_break, 75), ("periodic current", current, 75)] {
        let scene = Scene::from_toml(toml).unwrap();
        let (mut cpu, mut gpu) = pair(&ctx, &scene);
        let starts: Vec<glam::DVec2> =
            (0..cpu.object_count()).map(|k| cpu.object_motion(k).unwrap().position).collect();
        // The first steps: the loads, which the GPU sums per virtual particle in f32, agree to
        // 5e-7 of the load (`loads_pass_agrees_with_its_twin`), and so do the kicks they give.
        cpu.run_steps(5).unwrap();
        gpu.run_steps(5).unwrap();
        for k in 0..cpu.object_count() {
            let (c, g) = (cpu.object_motion(k).unwrap(), gpu.object_motion(k).unwrap());
            let e = c.velocity.distance(g.velocity);
            assert!(e < 1e-5 * c.velocity.length().max(1e-3), "{what}: body {k} after 5 steps: {c:?} against {g:?}");
        }
        cpu.run_steps(steps - 5).unwrap();
        gpu.run_steps(steps - 5).unwrap();
        // The bodies' impulses are zeroed before each step's first dispatch: one compute pass.
        assert_eq!(gpu.stats().compute_passes, steps, "{what}: a dynamic step is one compute pass");
        let dt = (cpu.time() - gpu.time()).abs();
        let (ex, eh) = position_and_height_errors(&cpu.particles().unwrap(), &gpu.particles().unwrap());
        let (mut moved, mut worst_pose, mut worst_speed) = (0.0f64, 0.0f64, 0.0f64);
        for (k, start) in starts.iter().enumerate() {
            let (c, g) = (cpu.object_motion(k).unwrap(), gpu.object_motion(k).unwrap());
            moved = moved.max(c.position.distance(*start));
            worst_pose = worst_pose.max(c.position.distance(g.position)).max((c.angle - g.angle).abs() * 0.15);
            worst_speed = worst_speed.max(c.velocity.distance(g.velocity));
        }
        println!(
            "{what}, {steps} steps to t = {:.4} s (times differ by {dt:.2e} s): bodies moved up to {moved:.3} m; \
             poses differ by {worst_pose:.2e} m, velocities by {worst_speed:.2e} m/s; water positions by {ex:.2e} m, \
             heights by {eh:.2e} m",
            cpu.time()
        );
        assert!(moved > 0.05, "{what}: the bodies hardly moved ({moved} m): nothing tested");
        assert!(dt < 1e-4 * cpu.time(), "{what}: times differ by {dt} s");
        // f32 rounding (1e-7 of a step's terms) grows about tenfold every 0.2 s in the dam
        // break's contacts and bore (measured, the poses: 1.6e-10 m at 0.1 s, 6.7e-8 m at
        // 0.4 s, 3.5e-6 m at 1 s): at 0.75 s the bodies are within 1e-6 m, the water 1e-5 m.
        assert!(worst_pose < 1e-4 && worst_speed < 1e-3, "{what}: bodies differ by {worst_pose} m, {worst_speed} m/s");
        assert!(ex < 1e-3 && eh < 1e-3, "{what}: water differs by {ex} m in position, {eh} m in height");
    }
}

/// The push-out pass (`shaders/object_push.wgsl`) against its twin (`push_water_out`): dynamic
/// bodies moved onto water, one across a periodic seam and turned, one a disc, moving through
/// it. One step moves the water out of each; the water's positions and velocities and the
/// bodies' motion, which took the impulses, are the CPU's to f32 rounding, and no water is left
/// inside.
#[test]
fn water_inside_a_dynamic_body_is_moved_out_as_on_the_cpu() {
    let Some(ctx) = gpu() else { return };
    let scene = Scene::from_toml(
        "[domain]\nmin = [0.0, 0.0]\nmax = [2.0, 1.0]\nboundary_x = \"periodic\"\n[solver]\nspacing = 0.04\n\
         [[water]]\nrect = { min = [0.0, 0.0], max = [2.0, 1.0] }\ndepth = 0.2\n\
         [[object]]\nbox = { center = [1.0, 0.3], size = [0.3, 0.2] }\ndynamic = true\nmass = 4.0\n\
         [[object]]\ncircle = { center = [1.5, 0.7], radius = 0.12 }\ndynamic = true\nmass = 3.0\n",
    )
    .unwrap();
    let mut seeding = scene.seed().unwrap();
    // Onto the water: no water was seeded where they are now.
    let a = &mut seeding.objects[0];
    (a.position, a.angle, a.velocity) = (glam::DVec2::new(0.05, 0.4), 0.3, glam::DVec2::new(-0.5, 0.2));
    let b = &mut seeding.objects[1];
    (b.position, b.velocity, b.angular_velocity) = (glam::DVec2::new(0.8, 0.6), glam::DVec2::new(0.8, 0.0), 2.0);
    let mut cpu = CpuSolver::from_seeding(&scene, seeding.clone());
    let mut gpu = GpuSolver::from_seeding(ctx.clone(), &scene, seeding.clone()).unwrap();
    cpu.run_steps(1).unwrap();
    gpu.run_steps(1).unwrap();
    let (c, g) = (cpu.particles().unwrap(), gpu.particles().unwrap());
    let (ex, _) = position_and_height_errors(&c, &g);
    let ev = c.iter().zip(&g).map(|(a, b)| (a[3] - b[3]).abs().max((a[4] - b[4]).abs())).fold(0.0f32, f32::max);
    let mut kicked = 0.0f64;
    for (k, before) in seeding.objects.iter().enumerate() {
        let (mc, mg) = (cpu.object_motion(k).unwrap(), gpu.object_motion(k).unwrap());
        let (dv, dw) = (mc.velocity.distance(mg.velocity), (mc.angular_velocity - mg.angular_velocity).abs());
        kicked = kicked.max(mc.velocity.distance(before.velocity));
        println!(
            "body {k}: velocity {:?} (CPU) against {:?} (GPU): {dv:.2e} m/s, spin {dw:.2e} rad/s",
            mc.velocity, mg.velocity
        );
        assert!(dv < 1e-5 * mc.velocity.length() && dw < 1e-4 * mc.angular_velocity.abs().max(1.0), "body {k} differs");
    }
    println!("after one step: water positions differ by {ex:.2e} m, velocities by {ev:.2e} m/s; the bodies' velocities changed by up to {kicked:.3} m/s");
    assert!(kicked > 0.1, "the water moved out gave the bodies no impulse ({kicked} m/s): nothing tested");
    assert!(ex < 1e-5 && ev < 1e-4, "water differs by {ex} m, {ev} m/s");
    // None left inside either shape (by more than a quarter spacing), the box's images across
    // the seam included.
    let m = gpu.object_motion(0).unwrap();
    let to_local = glam::DVec2::from_angle(-m.angle);
    let inside = g.iter().filter(|p| {
        let mut d = glam::DVec2::new(p[0] as f64, p[1] as f64) - m.position;
        d.x -= 2.0 * (d.x / 2.0).round();
        let q = to_local.rotate(d);
        q.x.abs() < 0.15 - 0.01 && q.y.abs() < 0.1 - 0.01
    });
    assert_eq!(inside.count(), 0, "water left inside the box across the seam");
    let disc = gpu.object_motion(1).unwrap();
    let inside = g.iter().filter(|p| glam::DVec2::new(p[0] as f64, p[1] as f64).distance(disc.position) < 0.11).count();
    assert_eq!(inside, 0, "water left inside the disc");
    // A pose set between steps (`MoveObject`) moves the water out at once, on both.
    let pose = swp::solver::ObjectMotion {
        position: glam::DVec2::new(1.4, 0.5),
        velocity: glam::DVec2::new(0.0, -0.6),
        ..disc
    };
    cpu.set_object_motion(1, pose).unwrap();
    gpu.set_object_motion(1, pose).unwrap();
    let (mc, mg) = (cpu.object_motion(1).unwrap(), gpu.object_motion(1).unwrap());
    let (ex, _) = position_and_height_errors(&cpu.particles().unwrap(), &gpu.particles().unwrap());
    println!(
        "set onto the water: the disc moves at {:?} (CPU) against {:?} (GPU); water positions differ by {ex:.2e} m",
        mc.velocity, mg.velocity
    );
    assert!(mc.velocity.distance(pose.velocity) > 0.05, "setting the disc onto water gave it no impulse: {mc:?}");
    assert!(mc.velocity.distance(mg.velocity) < 1e-5 * mc.velocity.length(), "the set poses differ: {mc:?} {mg:?}");
    assert!(ex < 1e-5, "the water moved out differs by {ex} m");
    cpu.run_steps(1).unwrap();
    gpu.run_steps(1).unwrap();
    let (mc, mg) = (cpu.object_motion(1).unwrap(), gpu.object_motion(1).unwrap());
    assert!(mc.velocity.distance(mg.velocity) < 1e-5 * mc.velocity.length(), "the step after differs: {mc:?} {mg:?}");
}

/// The commands a step records, counted as they are recorded (not timed): the bench's dam break
/// (`swp bench step`: walls, a fixed `H`) at a size whose sort scans in one level and at one
/// that needs two (the figures docs/gpu.md quotes). Each step is the choice of dt with the
/// kick-drift, the cell count, the scan's levels, scatter, in-cell order with the positions'
/// and velocities' gather, the gather of the rest, the height with the walls' images, the forces
/// with them, and the signal; the walls' passes record nothing of their own (`FUSED`). All of
/// it is one compute pass unless per-pass times are asked for.
#[test]
fn a_step_records_its_commands_and_no_more() {
    let Some(ctx) = gpu() else { return };
    for (particles, levels) in [(4_096, 1), (262_144, 2)] {
        let scene = swp::bench::dam_break_scene(particles, Default::default());
        let mut gpu = GpuSolver::new(ctx.clone(), &scene).unwrap();
        // Every pass's count, those of the prime (which runs no pass in the statistics' sense)
        // included.
        let recorded = |s: &GpuSolver| Pass::ALL.iter().map(|&p| s.stats().commands(p)).sum::<u64>();
        let primed = recorded(&gpu);
        let steps = 3;
        gpu.run_steps(steps).unwrap();
        let commands = recorded(&gpu) - primed;
        let per_step = commands / steps;
        println!("{particles} particles: {per_step} commands per step");
        assert_eq!(commands % steps, 0, "every step records the same commands");
        assert_eq!(per_step, 8 + levels, "{particles} particles: {per_step} commands a step");
        for pass in [Pass::WallHeight, Pass::WallPressure] {
            assert!(gpu.stats().runs(pass) > 0, "{} is in the plan", pass.name());
        }
        assert_eq!(gpu.stats().compute_passes, steps, "untimed, a step is one compute pass");
        // Timed, the timestamps between the passes split it: one compute pass per pass that
        // dispatches, and not a command more.
        gpu.time_passes(true);
        if !gpu.times_passes() {
            println!("the adapter has no timestamps: the timed step is not checked");
            continue;
        }
        let dispatched = |s: &GpuSolver| Pass::ALL.map(|p| s.stats().dispatches(p));
        let (before, passes_before, recorded_before) = (dispatched(&gpu), gpu.stats().compute_passes, recorded(&gpu));
        gpu.run_steps(steps).unwrap();
        let dispatching = dispatched(&gpu).iter().zip(before).filter(|(after, before)| **after > *before).count();
        let split = (gpu.stats().compute_passes - passes_before) / steps;
        println!("{particles} particles, timed: {split} compute passes per step");
        assert_eq!(split, dispatching as u64, "timed, one compute pass per dispatching pass");
        assert_eq!((recorded(&gpu) - recorded_before) / steps, per_step, "timestamps add no command");
        gpu.time_passes(false);
        assert!(!gpu.times_passes());
    }
}
