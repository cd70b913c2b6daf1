//! The shared-memory path end to end: a real daemon, real iceoryx2 services (a unique prefix
//! per test), Rust subscribers in this process and in child processes.

mod common;

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::daemon::{cpu_config, create, local_field, step, stepped_fields, Daemon, DAM};
use swp::service::proto as pb;
use swp::service::Config;
use swp::shm::{Frame, HeightSubscriber, ShmSettings};
use tonic::Code;

/// A daemon config whose services no other test (or run) shares.
fn config(test: &str) -> Config {
    let shm = ShmSettings {
        prefix: format!("swp-test-{}-{test}", std::process::id()),
        cleanup_seconds: 0.1,
        ..ShmSettings::default()
    };
    Config { shm, ..cpu_config() }
}

fn enable(id: &str, rate: f64, cell: f64) -> pb::EnableSharedMemoryRequest {
    pb::EnableSharedMemoryRequest {
        scene_id: id.into(),
        region: None,
        cell,
        rate,
        raster: pb::RasterMode::Sum as i32,
        height: 0,
    }
}

/// The next frame, waiting up to 10 s for it.
fn next_frame(sub: &HeightSubscriber) -> Frame {
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        if let Some(f) = sub.receive().unwrap() {
            return f;
        }
        assert!(Instant::now() < deadline, "no frame within 10 s");
        std::thread::sleep(Duration::from_millis(1));
    }
}

async fn stats(d: &mut Daemon, id: &str) -> pb::SceneStats {
    d.client.get_stats(pb::GetStatsRequest { scene_id: id.into() }).await.unwrap().into_inner()
}

fn raster_runs(s: &pb::SceneStats) -> u64 {
    s.passes.iter().find(|p| p.name == "raster").map_or(0, |p| p.runs)
}

const BOAT: &str = "\n[[object]]\ncircle = { center = [0.5, 0.2], radius = 0.08 }\n";

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn frames_are_the_solvers_field_exactly_and_arrive_without_gaps() {
    let mut d = Daemon::start(config("exact")).await;
    let toml = format!("{DAM}{BOAT}");
    let id = create(&mut d.client, &toml, pb::RunMode::LockStep).await;
    let on = d.client.enable_shared_memory(enable(&id, 50.0, 0.05)).await.unwrap().into_inner();
    assert!(on.service_name.ends_with(&format!("/{id}/height")), "{}", on.service_name);
    assert_eq!((on.nx, on.ny), (40, 12));
    let samples = ShmSettings::default().samples() as u64;
    assert_eq!(on.shared_memory_bytes, 2 * samples * (40 * 12 * 4 + 96), "every sample of both segments, counted");

    let sub = HeightSubscriber::open(&on.service_name, Some(&on.objects_service_name)).unwrap();
    // The first frame is the field at enable time (kept as history for late subscribers), then
    // one per 20 ms of simulated time: each Step of 20 ms publishes exactly one.
    for (k, (time, want)) in stepped_fields(&toml, 0.02, 12, 0.05).into_iter().enumerate() {
        let k = k as u64;
        if k > 0 {
            let r = pb::StepRequest { scene_id: id.clone(), amount: Some(pb::step_request::Amount::Seconds(0.02)) };
            d.client.step(r).await.unwrap();
        }
        let f = next_frame(&sub);
        let h = *f.header();
        assert_eq!(h.sequence, k, "no gap: a reader that keeps up gets every frame");
        assert_eq!(h.scene_id(), id);
        assert_eq!((h.nx, h.ny, h.cell), (40, 12, 0.05));
        assert_eq!(h.time, time, "the frame is of the time the Step reached");
        assert!(f.heights() == want.as_slice(), "frame {k} is the solver's field bit for bit");
        let (oh, objects) = sub.latest_objects().unwrap().expect("a scene with an object publishes it");
        assert_eq!(oh.sequence, k);
        assert_eq!(objects.len(), 1);
        let boat = &objects[0];
        let c = boat.points().iter().fold([0.0f32; 2], |a, p| [a[0] + p[0] / 32.0, a[1] + p[1] / 32.0]);
        assert!((c[0] - 0.5).abs() < 1e-4 && (c[1] - 0.2).abs() < 1e-4, "the boat's outline is where it is: {c:?}");
        assert_eq!((boat.position, boat.angle, boat.velocity), ([0.5, 0.2], 0.0, [0.0, 0.0]), "and its pose");
        // The first frame went out at enable time, before this reader subscribed to the
        // objects: it carries no load. Every later one carries the load GetScene reports.
        assert_eq!(boat.has_load(), k > 0, "frame {k}: loads only while an objects reader is subscribed");
        if k > 0 {
            let info = d.client.get_scene(pb::GetSceneRequest { scene_id: id.clone() }).await.unwrap().into_inner();
            let o = &info.objects[0];
            let f = o.force.unwrap();
            assert_eq!((boat.force, boat.torque), ([f.x, f.y], o.torque), "frame {k}: the load is GetScene's");
            assert!(boat.surface > 0.0 && boat.surface_gradient.iter().all(|g| g.is_finite()), "{boat:?}");
        }
    }
    assert!(sub.receive().unwrap().is_none(), "nothing but the frames that fell due");
    let s = stats(&mut d, &id).await;
    assert_eq!((s.shared_memory_frames, s.shared_memory_failed, s.shared_memory_subscribers), (12, 0, 1));
    assert_eq!(s.shared_memory_service, on.service_name);

    // Off: no frame, and no raster at all, however far the scene runs.
    let off = d.client.disable_shared_memory(pb::DisableSharedMemoryRequest { scene_id: id.clone() }).await.unwrap();
    assert!(off.into_inner().was_enabled);
    let rasters = raster_runs(&stats(&mut d, &id).await);
    step(&mut d.client, &id, 20).await;
    let s = stats(&mut d, &id).await;
    assert_eq!(raster_runs(&s), rasters, "with the path off nothing is rastered");
    assert_eq!(s.shared_memory_service, "");
    d.stop().await;
}

/// Starts `command` and returns once it prints a line containing `marker`; fails if it ends
/// first.
fn spawn_until(command: &mut Command, marker: &str) -> Child {
    let mut child = command.stdout(Stdio::piped()).stderr(Stdio::null()).spawn().unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    if !lines.by_ref().map_while(Result::ok).any(|line| line.contains(marker)) {
        let _ = child.kill();
        let _ = child.wait();
        panic!("{command:?} ended before printing {marker:?}");
    }
    // Keep reading, so that what it prints later never meets a closed pipe.
    std::thread::spawn(move || lines.for_each(drop));
    child
}

/// A subscriber in another process: this test binary run again as [`subscriber_child`].
fn spawn_subscriber(service: &str) -> Child {
    spawn_until(
        Command::new(std::env::current_exe().unwrap())
            .args(["--exact", "subscriber_child", "--ignored", "--nocapture", "--test-threads=1"])
            .env("SWP_SHM_CHILD_SERVICE", service),
        "child: subscribed",
    )
}

/// Run by [`spawn_subscriber`]: subscribes and reads until it is killed.
#[test]
#[ignore = "run as a child process by the shared-memory tests"]
fn subscriber_child() {
    let Ok(service) = std::env::var("SWP_SHM_CHILD_SERVICE") else { return };
    let sub = HeightSubscriber::open(&service, None).unwrap();
    println!("child: subscribed");
    loop {
        // Takes frames and holds none: a renderer that is killed mid-run.
        while sub.receive().unwrap().is_some() {}
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_subscriber_is_cleaned_up_and_does_not_stop_the_scene() {
    let mut d = Daemon::start(config("killed")).await;
    let id = create(&mut d.client, DAM, pb::RunMode::LockStep).await;
    let on = d.client.enable_shared_memory(enable(&id, 500.0, 0.05)).await.unwrap().into_inner();
    let mut child = spawn_subscriber(&on.service_name);
    step(&mut d.client, &id, 5).await;
    assert_eq!(stats(&mut d, &id).await.shared_memory_subscribers, 1);
    child.kill().unwrap(); // SIGKILL: no chance to unsubscribe
    child.wait().unwrap();
    let deadline = Instant::now() + Duration::from_secs(20);
    let before = stats(&mut d, &id).await.steps;
    loop {
        step(&mut d.client, &id, 5).await;
        let s = stats(&mut d, &id).await;
        if s.shared_memory_subscribers == 0 {
            assert!(s.steps >= before + 5 && s.shared_memory_failed == 0, "frames kept going out: {s:?}");
            break;
        }
        assert!(Instant::now() < deadline, "the dead subscriber was never cleaned up");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    // A renderer started now connects as if nothing had happened.
    let sub = HeightSubscriber::open(&on.service_name, None).unwrap();
    step(&mut d.client, &id, 5).await;
    let mut last = next_frame(&sub).header().sequence;
    while let Some(f) = sub.receive().unwrap() {
        last = f.header().sequence;
    }
    assert!(last >= 10, "the new subscriber reads the current frames (last {last})");
    d.stop().await;
}

/// A daemon process with the given config file and the pond-boat demo, which publishes to
/// shared memory; returns once it serves.
fn spawn_swpd(config: &std::path::Path) -> Child {
    spawn_until(Command::new(env!("CARGO_BIN_EXE_swpd")).arg("--config").arg(config), "serving swp.v1.Simulation")
}

#[test]
fn a_daemon_restarted_after_a_crash_reopens_its_services() {
    let dir = tempfile::tempdir().unwrap();
    let prefix = format!("swp-test-{}-restart", std::process::id());
    let path = dir.path().join("swpd.toml");
    let text =
        format!("listen = \"127.0.0.1:0\"\nbackend = \"cpu\"\ndemo = \"pond-boat\"\n[shm]\nprefix = \"{prefix}\"\n");
    std::fs::write(&path, text).unwrap();
    let service = format!("{prefix}/scene-1/height");

    let mut first = spawn_swpd(&path);
    let sub = HeightSubscriber::open(&service, None).unwrap();
    next_frame(&sub);
    first.kill().unwrap(); // a crash: nothing is closed
    first.wait().unwrap();
    let crashed_at = swp::shm::unix_micros();

    let mut second = spawn_swpd(&path);
    let fresh = HeightSubscriber::open(&service, None).unwrap();
    let f = next_frame(&fresh);
    assert_eq!(f.header().scene_id(), "scene-1");
    drop(f);
    // The renderer that outlived the crash reads the new daemon's frames too.
    let deadline = Instant::now() + Duration::from_secs(10);
    let resumed = loop {
        match sub.receive().unwrap() {
            Some(f) if f.header().published_unix_micros > crashed_at => break true,
            Some(_) => continue,
            None if Instant::now() > deadline => break false,
            None => std::thread::sleep(Duration::from_millis(2)),
        }
    };
    second.kill().unwrap();
    second.wait().unwrap();
    swp::shm::remove_dead_nodes().unwrap();
    assert!(resumed, "the surviving subscriber receives the restarted daemon's first frames");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_shared_memory_requests_get_the_right_status() {
    let mut d = Daemon::start(config("bad")).await;
    let id = create(&mut d.client, DAM, pb::RunMode::LockStep).await;
    let c = &mut d.client;
    let cases = [
        (enable(&id, 0.0, 0.05), Code::InvalidArgument, "rate"),
        (enable(&id, f64::NAN, 0.05), Code::InvalidArgument, "rate"),
        (enable(&id, 60.0, -1.0), Code::InvalidArgument, "cell"),
        (enable(&id, 60.0, 1e-5), Code::ResourceExhausted, "max_frame_cells"),
        (enable("scene-404", 60.0, 0.05), Code::NotFound, "scene_id"),
    ];
    for (request, code, field) in cases {
        let e = c.enable_shared_memory(request).await.unwrap_err();
        assert_eq!(e.code(), code, "{}", e.message());
        assert!(e.message().contains(field), "{:?} names {field}", e.message());
    }
    let off = c.disable_shared_memory(pb::DisableSharedMemoryRequest { scene_id: id.clone() }).await.unwrap();
    assert!(!off.into_inner().was_enabled);
    // A scene file asking for the path gets it at creation; a bad rate is refused by name.
    let toml = format!("{DAM}\n[output]\ncell = 0.1\nshared_memory = true\nshared_memory_rate = 30\n");
    let r = pb::CreateSceneRequest {
        source: Some(pb::create_scene_request::Source::Toml(toml.clone())),
        ..Default::default()
    };
    let created = c.create_scene(r).await.unwrap().into_inner();
    let sub = HeightSubscriber::open(&created.shared_memory_service, None).unwrap();
    let f = next_frame(&sub);
    assert_eq!((f.header().nx, f.header().ny, f.header().time), (20, 6, 0.0));
    assert!(f.heights() == local_field(&toml, 0.0, 0.1).as_slice());
    let bad = toml.replace("shared_memory_rate = 30", "shared_memory_rate = -1");
    let r = pb::CreateSceneRequest { source: Some(pb::create_scene_request::Source::Toml(bad)), ..Default::default() };
    let e = c.create_scene(r).await.unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(e.message().contains("output.shared_memory_rate"), "{}", e.message());
    d.stop().await;

    // A daemon with the path off refuses it, by its config key.
    let mut off =
        Daemon::start(Config { shm: ShmSettings { enabled: false, ..ShmSettings::default() }, ..cpu_config() }).await;
    let id = create(&mut off.client, DAM, pb::RunMode::LockStep).await;
    let e = off.client.enable_shared_memory(enable(&id, 60.0, 0.05)).await.unwrap_err();
    assert_eq!(e.code(), Code::FailedPrecondition);
    assert!(e.message().contains("shm.enabled"), "{}", e.message());
    off.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_gpu_scene_publishes_the_field_its_stream_sends() {
    if common::gpu_context().is_none() {
        return;
    }
    let mut d = Daemon::start(config("gpu")).await;
    let r = pb::CreateSceneRequest {
        source: Some(pb::create_scene_request::Source::Toml(format!("{DAM}{BOAT}"))),
        backend: "gpu".into(),
        start: pb::RunMode::LockStep as i32,
        ..Default::default()
    };
    let id = d.client.create_scene(r).await.unwrap().into_inner().scene_id;
    let on = d.client.enable_shared_memory(enable(&id, 50.0, 0.05)).await.unwrap().into_inner();
    let sub = HeightSubscriber::open(&on.service_name, None).unwrap();
    let raw = pb::StreamHeightFieldRequest {
        scene_id: id.clone(),
        cell: 0.05,
        rate: 50.0,
        codec: pb::Codec::RawF32 as i32,
        ..Default::default()
    };
    let mut stream = d.client.stream_height_field(raw).await.unwrap().into_inner();
    stream.message().await.unwrap().unwrap(); // the stream's first frame: the field now
    next_frame(&sub); // and the path's
    for k in 1..6u64 {
        let r = pb::StepRequest { scene_id: id.clone(), amount: Some(pb::step_request::Amount::Seconds(0.02)) };
        d.client.step(r).await.unwrap();
        // The read-back is in flight across the next step; the Step's last frame is out when
        // the Step returns.
        let f = next_frame(&sub);
        let g = stream.message().await.unwrap().unwrap();
        assert_eq!((f.header().sequence, f.header().time), (k, g.time), "frame {k}, no gap");
        let streamed: Vec<f32> = g.data.chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().unwrap())).collect();
        assert!(f.heights() == streamed.as_slice(), "frame {k}: the same GPU field as its RAW_F32 stream");
    }
    let s = stats(&mut d, &id).await;
    assert_eq!((s.backend.as_str(), s.shared_memory_frames, s.shared_memory_failed), ("gpu", 6, 0));
    d.stop().await;
}

/// The ground service: published when the path opens (for a renderer that connects later too,
/// from the history) and again after every change of the terrain, cell for cell the bed at the
/// height frames' cells; a surface height service adds it to the depths.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn renderers_get_the_ground_when_the_path_opens_and_after_every_change() {
    let mut d = Daemon::start(config("ground")).await;
    let toml = "[domain]\nmin = [0.0, 0.0]\nmax = [2.0, 0.6]\n[solver]\nspacing = 0.05\n\
                [[terrain.layer]]\nbump = { center = [1.0, 0.3], radius = 0.25, height = 0.04 }\n\
                [[water]]\nrect = { min = [0.0, 0.0], max = [2.0, 0.6] }\nsurface = 0.1\n";
    let id = create(&mut d.client, toml, pb::RunMode::LockStep).await;
    let r = pb::EnableSharedMemoryRequest { height: pb::HeightKind::Surface as i32, ..enable(&id, 50.0, 0.05) };
    let on = d.client.enable_shared_memory(r).await.unwrap().into_inner();
    assert!(on.terrain_service_name.ends_with(&format!("/{id}/terrain")), "{}", on.terrain_service_name);
    let scene = swp::scene::Scene::from_toml(toml).unwrap();
    let spec =
        swp::field::RasterSpec::covering(glam::DVec2::ZERO, glam::DVec2::new(2.0, 0.6), 0.05, Default::default());
    let bed = scene.bed().unwrap().raster(&spec, glam::DVec2::ZERO).data;

    let ground = HeightSubscriber::open(&on.terrain_service_name, None).unwrap();
    let heights = HeightSubscriber::open(&on.service_name, None).unwrap();
    let g = next_frame(&ground);
    assert_eq!((g.header().sequence, g.header().nx, g.header().ny), (0, 40, 12));
    assert!(g.heights() == bed.as_slice(), "the ground is the bed at the frames' cells");
    let h = next_frame(&heights);
    let mut solver = swp::solver::CpuSolver::new(&scene).unwrap();
    let depth = swp::solver::Solver::raster(&mut solver, &spec).unwrap().data;
    for (k, (s, (d, b))) in h.heights().iter().zip(depth.iter().zip(&bed)).enumerate() {
        assert_eq!(*s, d + b, "cell {k}: the surface is depth plus bed");
    }

    // A crater dug: the ground comes again, lowered inside the circle only.
    let crater = pb::EditTerrainRequest {
        scene_id: id.clone(),
        shape: Some(pb::Shape {
            kind: Some(pb::shape::Kind::Circle(pb::Circle { center: Some(pb::Vec2 { x: 0.5, y: 0.3 }), radius: 0.2 })),
        }),
        edit: pb::TerrainEdit::Lower as i32,
        amount: 0.05,
        cell: 0.05,
    };
    d.client.edit_terrain(crater).await.unwrap();
    let g = next_frame(&ground);
    assert_eq!(g.header().sequence, 1, "one ground per change");
    let (lowered, same) = g.heights().iter().zip(&bed).fold((0, 0), |(l, s), (now, was)| match now < was {
        true => (l + 1, s),
        false => (l, s + (now == was) as usize),
    });
    assert!(lowered > 20 && lowered + same == bed.len(), "{lowered} cells lowered, {same} as they were");
    assert!(ground.receive().unwrap().is_none(), "nothing else changed the ground");
}
