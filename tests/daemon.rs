//! The daemon end to end: a real server on 127.0.0.1:0 in-process, a real tonic client.

mod common;

use common::daemon::{cpu_config, create, local_field, step, until_time, Daemon, DAM, POND};

use std::sync::Arc;
use std::time::Duration;

use swp::field::codec;
use swp::scene::Scene;
use swp::service::proto::simulation_client::SimulationClient;
use swp::service::proto::{self as pb, shape::Kind};
use swp::service::{Config, Limits, ManualClock, Registry, SystemClock};
use swp::solver::gpu::AdapterChoice;
use swp::solver::{Device, GpuContext};
use tonic::transport::Channel;
use tonic::{Code, Request};

fn v(x: f64, y: f64) -> Option<pb::Vec2> {
    Some(pb::Vec2 { x, y })
}

fn rect_shape(min: [f64; 2], max: [f64; 2]) -> Option<pb::Shape> {
    Some(pb::Shape { kind: Some(Kind::Rect(pb::Rect { min: v(min[0], min[1]), max: v(max[0], max[1]) })) })
}

async fn sample(client: &mut SimulationClient<Channel>, id: &str, points: &[[f64; 2]]) -> Vec<pb::PointSample> {
    let points = points.iter().map(|p| pb::Vec2 { x: p[0], y: p[1] }).collect();
    client.sample_heights(pb::SampleHeightsRequest { scene_id: id.into(), points }).await.unwrap().into_inner().samples
}

fn stream_request(id: &str, codec: pb::Codec, rate: f64, max_error: f64) -> pb::StreamHeightFieldRequest {
    pb::StreamHeightFieldRequest {
        scene_id: id.into(),
        region: None,
        cell: 0.05,
        rate,
        max_error,
        codec: codec as i32,
        raster: pb::RasterMode::Sum as i32,
        height: pb::HeightKind::Depth as i32,
    }
}

fn decode(frame: &pb::HeightFrame) -> Vec<f32> {
    match pb::Codec::try_from(frame.codec).unwrap() {
        pb::Codec::RawF32 => frame.data.chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().unwrap())).collect(),
        _ => codec::decode(&frame.data).unwrap().data,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_whole_api_round_trips() {
    let mut d = Daemon::cpu().await;
    let c = &mut d.client;
    let id = create(c, POND, pb::RunMode::LockStep).await;

    let list = c.list_scenes(pb::ListScenesRequest {}).await.unwrap().into_inner();
    assert_eq!(list.scenes.len(), 1);
    assert_eq!(list.scenes[0].scene_id, id);

    let info = c.get_scene(pb::GetSceneRequest { scene_id: id.clone() }).await.unwrap().into_inner();
    assert_eq!(info.water.len(), 1);
    assert!(Scene::from_toml(&info.toml).is_ok(), "GetScene's TOML is a scene file");

    // Spawn a deeper body over part of the pond: the water there stands higher.
    let before = sample(c, &id, &[[0.5, 0.5]]).await[0].height;
    assert!((before - 0.2).abs() < 0.01, "the pond reads its depth, got {before}");
    let body = pb::WaterBody { shape: rect_shape([0.2, 0.2], [0.8, 0.8]), depth: 0.3, velocity: None, surface: None };
    let spawned = c
        .spawn_water_body(pb::SpawnWaterBodyRequest { scene_id: id.clone(), body: Some(body) })
        .await
        .unwrap()
        .into_inner();
    assert!(spawned.particles > 100);
    let raised = sample(c, &id, &[[0.5, 0.5]]).await[0].height;
    assert!(raised > before + 0.2, "spawned water adds its depth: {before} → {raised}");
    let removed = c
        .remove_water_body(pb::RemoveWaterBodyRequest { scene_id: id.clone(), body_id: spawned.body_id })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(removed.particles, spawned.particles);

    // An object, moved by MoveObject and by a pose stream.
    let spec = pb::ObjectSpec {
        shape: Some(pb::Shape { kind: Some(Kind::Circle(pb::Circle { center: v(1.5, 0.5), radius: 0.1 })) }),
        ..Default::default()
    };
    let object_id = c
        .add_object(pb::AddObjectRequest { scene_id: id.clone(), spec: Some(spec) })
        .await
        .unwrap()
        .into_inner()
        .object_id;
    let pose =
        |x: f64| pb::ObjectPose { position: v(x, 0.5), angle: 0.0, velocity: v(0.2, 0.0), angular_velocity: 0.0 };
    c.move_object(pb::MoveObjectRequest { scene_id: id.clone(), object_id, pose: Some(pose(1.4)) }).await.unwrap();
    let poses: Vec<pb::MoveObjectRequest> = (0..10)
        .map(|k| pb::MoveObjectRequest { scene_id: id.clone(), object_id, pose: Some(pose(1.3 + 0.01 * k as f64)) })
        .chain(std::iter::once(pb::MoveObjectRequest { scene_id: id.clone(), object_id: 999, pose: Some(pose(1.0)) }))
        .chain(std::iter::once(pb::MoveObjectRequest { scene_id: id.clone(), object_id, pose: None }))
        .collect();
    let streamed = c.stream_object_poses(tokio_stream::iter(poses)).await.unwrap().into_inner();
    assert_eq!(
        (streamed.applied, streamed.rejected),
        (10, 2),
        "a bad pose is counted, the stream goes on: {streamed:?}"
    );
    assert!(streamed.first_error.contains("999"), "{}", streamed.first_error);
    let info = c.get_scene(pb::GetSceneRequest { scene_id: id.clone() }).await.unwrap().into_inner();
    let now = info.objects[0].pose.as_ref().unwrap().position.as_ref().unwrap().x;
    assert!((now - 1.39).abs() < 1e-12, "the last streamed pose holds, got {now}");

    let stepped = step(c, &id, 5).await;
    assert_eq!(stepped.steps, 5);
    let stats = c.get_stats(pb::GetStatsRequest { scene_id: id.clone() }).await.unwrap().into_inner();
    assert_eq!(stats.backend, "cpu");
    assert_eq!(stats.steps, 5);
    // Each edit rebuilds the solver, which evaluates the forces of the state once more.
    assert!(stats.passes.iter().any(|p| p.name == "object-force" && p.runs >= 5), "{:?}", stats.passes);
    // An object sent off at 10³⁰ m/s would make the time step vanish: the pose is refused,
    // naming the field, and the scene steps on.
    let absurd = pb::ObjectPose { position: v(1.5, 0.5), angle: 0.0, velocity: v(1e30, 0.0), angular_velocity: 0.0 };
    let e =
        c.move_object(pb::MoveObjectRequest { scene_id: id.clone(), object_id, pose: Some(absurd) }).await.unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
    assert!(e.message().starts_with("pose.velocity"), "{}", e.message());
    step(c, &id, 2).await;
    // A time step that vanishes (a fixed dt of 5e-324 s, 0 in f32): Step refuses instead of
    // spinning for ever, and the scene still answers.
    let frozen = create(c, &POND.replace("spacing = 0.04", "spacing = 0.04\ndt = 5e-324"), pb::RunMode::LockStep).await;
    let stalled = c
        .step(pb::StepRequest { scene_id: frozen.clone(), amount: Some(pb::step_request::Amount::Seconds(1.0)) })
        .await
        .unwrap_err();
    assert_eq!(stalled.code(), Code::FailedPrecondition, "{}", stalled.message());
    assert!(stalled.message().contains("stalled"), "{}", stalled.message());
    c.get_stats(pb::GetStatsRequest { scene_id: frozen.clone() }).await.unwrap();
    c.delete_scene(pb::DeleteSceneRequest { scene_id: frozen }).await.unwrap();
    c.move_object(pb::MoveObjectRequest { scene_id: id.clone(), object_id, pose: Some(pose(1.4)) }).await.unwrap();
    c.remove_object(pb::RemoveObjectRequest { scene_id: id.clone(), object_id }).await.unwrap();
    let info = c.get_scene(pb::GetSceneRequest { scene_id: id.clone() }).await.unwrap().into_inner();
    assert!(info.objects.is_empty());

    c.delete_scene(pb::DeleteSceneRequest { scene_id: id.clone() }).await.unwrap();
    let gone = c.get_stats(pb::GetStatsRequest { scene_id: id }).await.unwrap_err();
    assert_eq!(gone.code(), Code::NotFound);
    d.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_moving_object_raises_the_water_in_front_of_it() {
    let mut d = Daemon::cpu().await;
    let c = &mut d.client;
    let boat = format!(
        "{POND}\n[[object]]\nbox = {{ center = [0.5, 0.5], size = [0.2, 0.3] }}\nvelocity = [0.8, 0.0]\ndepth = 0.4\n"
    );
    let id = create(c, &boat, pb::RunMode::LockStep).await;
    c.step(pb::StepRequest { scene_id: id.clone(), amount: Some(pb::step_request::Amount::Seconds(0.4)) })
        .await
        .unwrap();
    // The boat is at x ≈ 0.82 now: its bow wave is ahead, its wake behind.
    let s = sample(c, &id, &[[1.02, 0.5], [0.62, 0.5]]).await;
    let (front, behind) = (s[0].height, s[1].height);
    assert!(front > 0.2 + 0.01, "the water ahead of the boat is raised: {front}");
    assert!(front > behind + 0.02, "ahead {front} stands above behind {behind}");
    assert!(s[0].velocity.as_ref().unwrap().x > 0.05, "the water ahead is pushed forward");
    // GetScene gives the water's load on it: the water it pushes pushes back.
    let info = c.get_scene(pb::GetSceneRequest { scene_id: id.clone() }).await.unwrap().into_inner();
    let force = info.objects[0].force.as_ref().expect("the boat's force");
    assert!(force.x < -1.0 && force.y.abs() < 0.1 * force.x.abs(), "the water holds the boat back: {force:?}");
    d.stop().await;
}

/// `StreamObjectStates`: the first frame at once, then one per 1/rate of simulated time; per
/// object its id, pose, the water's load and the free surface under its centroid; a rate that
/// is not positive is refused naming it; deleting the scene ends the stream.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn object_states_stream_each_objects_pose_load_and_surface() {
    let mut d = Daemon::cpu().await;
    let c = &mut d.client;
    let boat = format!(
        "{POND}\n[[object]]\nbox = {{ center = [0.5, 0.5], size = [0.2, 0.3] }}\nvelocity = [0.8, 0.0]\ndepth = 0.4\n"
    );
    let id = create(c, &boat, pb::RunMode::LockStep).await;
    let object_id =
        c.get_scene(pb::GetSceneRequest { scene_id: id.clone() }).await.unwrap().into_inner().objects[0].object_id;
    for rate in [0.0, -1.0, f64::NAN] {
        let e = c.stream_object_states(pb::StreamObjectStatesRequest { scene_id: id.clone(), rate }).await.unwrap_err();
        assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
        assert!(e.message().starts_with("rate"), "{}", e.message());
    }
    let request = pb::StreamObjectStatesRequest { scene_id: id.clone(), rate: 10.0 };
    let mut s = c.stream_object_states(request).await.unwrap().into_inner();
    let first = s.message().await.unwrap().unwrap();
    assert_eq!((first.sequence, first.time, first.objects.len()), (0, 0.0, 1));
    c.step(pb::StepRequest { scene_id: id.clone(), amount: Some(pb::step_request::Amount::Seconds(0.4)) })
        .await
        .unwrap();
    // Frames fell due at 0.1, 0.2, 0.3 and 0.4 s while the Step ran; a reader this slow may
    // have missed some (the slot keeps the newest), which `sequence` and `dropped` account for.
    let mut times = Vec::new();
    let last = loop {
        let f = s.message().await.unwrap().unwrap();
        times.push((f.sequence, f.time));
        if (f.time - 0.4).abs() < 1e-6 {
            break f;
        }
    };
    // Each goes out with the first step that reaches its grid time (the pond steps 0.01 s).
    for &(sequence, time) in &times {
        let due = 0.1 * sequence as f64;
        assert!(time > due - 1e-6 && time < due + 0.01 + 1e-6, "frame {sequence} at {time} s: {times:?}");
    }
    assert_eq!((last.sequence, last.sequence - times.len() as u64), (4, last.dropped), "{times:?}");
    let o = &last.objects[0];
    assert_eq!(o.object_id, object_id);
    let x = o.pose.as_ref().unwrap().position.as_ref().unwrap().x;
    assert!((x - (0.5 + 0.8 * 0.4)).abs() < 1e-9, "the boat moved on at 0.8 m/s: {x}");
    let force = o.force.as_ref().unwrap();
    assert!(force.x < -1.0, "the water holds the boat back: {force:?}");
    let g = o.surface_gradient.as_ref().unwrap();
    println!(
        "boat at {x:.3} m: force {force:?} N, torque {:.3e} N·m, surface {:.4} m, gradient {g:?}",
        o.torque, o.surface
    );
    assert!(o.surface.is_finite() && o.surface >= 0.0 && g.x.is_finite() && g.y.is_finite(), "{o:?}");
    c.delete_scene(pb::DeleteSceneRequest { scene_id: id }).await.unwrap();
    loop {
        match s.message().await {
            Ok(Some(_)) => continue,
            Ok(None) => break,
            Err(e) => panic!("the stream should end cleanly when its scene goes: {e:?}"),
        }
    }
    d.stop().await;
}

/// A dynamic object over gRPC: added with its mass, pushed by `ApplyImpulse` (J / m), moved by
/// `MoveObject` once and then carried on by the water, reported by `GetScene`; an impulse for
/// a kinematic object is FAILED_PRECONDITION, one that is not finite or would fling the object
/// past the scene's speed bound INVALID_ARGUMENT, each naming what was wrong.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_dynamic_object_takes_impulses_and_moves_on_from_a_set_pose() {
    let mut d = Daemon::cpu().await;
    let c = &mut d.client;
    let objects = "[[object]]\ncircle = { center = [1.5, 0.5], radius = 0.1 }\n\
                   [[object]]\ncircle = { center = [0.5, 0.5], radius = 0.1 }\ndynamic = true\nmass = 2.0\n";
    let id = create(c, &format!("{POND}\n{objects}"), pb::RunMode::LockStep).await;
    let info = c.get_scene(pb::GetSceneRequest { scene_id: id.clone() }).await.unwrap().into_inner();
    let (kinematic, dynamic) = (info.objects[0].object_id, info.objects[1].object_id);
    // One added over the wire is dynamic too.
    let circle = Some(pb::Shape { kind: Some(Kind::Circle(pb::Circle { center: v(1.0, 0.5), radius: 0.1 })) });
    let spec = pb::ObjectSpec { shape: circle, dynamic: true, mass: Some(4.0), ..Default::default() };
    let added = c
        .add_object(pb::AddObjectRequest { scene_id: id.clone(), spec: Some(spec) })
        .await
        .unwrap()
        .into_inner()
        .object_id;
    let impulse = |object_id, x: f64, y: f64| pb::ApplyImpulseRequest {
        scene_id: id.clone(),
        object_id,
        impulse: v(x, y),
        point: None,
    };
    for (object_id, mass) in [(dynamic, 2.0), (added, 4.0)] {
        let after = c.apply_impulse(impulse(object_id, 1.0, -0.4)).await.unwrap().into_inner();
        let u = after.pose.unwrap().velocity.unwrap();
        assert_eq!((u.x, u.y), (1.0 / mass, -0.4 / mass), "an impulse of (1, −0.4) N·s on {mass} kg");
    }
    let e = c.apply_impulse(impulse(kinematic, 1.0, 0.0)).await.unwrap_err();
    assert_eq!(e.code(), Code::FailedPrecondition, "{e:?}");
    assert!(e.message().contains("kinematic"), "{}", e.message());
    for (x, what) in [(f64::NAN, "impulse"), (1e300, "1e4")] {
        let e = c.apply_impulse(impulse(dynamic, x, 0.0)).await.unwrap_err();
        assert_eq!(e.code(), Code::InvalidArgument, "{x}: {e:?}");
        assert!(e.message().contains(what), "{x}: {}", e.message());
    }
    // A set velocity, and then the water's: the disc sets off at 0.4 m/s and the pond, which
    // it must push aside (3 times its mass of water stands where it is), slows it at once.
    let pose = pb::ObjectPose { position: v(0.5, 0.5), angle: 0.0, velocity: v(0.4, 0.0), angular_velocity: 0.0 };
    c.move_object(pb::MoveObjectRequest { scene_id: id.clone(), object_id: dynamic, pose: Some(pose) }).await.unwrap();
    c.step(pb::StepRequest { scene_id: id.clone(), amount: Some(pb::step_request::Amount::Seconds(0.05)) })
        .await
        .unwrap();
    let info = c.get_scene(pb::GetSceneRequest { scene_id: id.clone() }).await.unwrap().into_inner();
    let o = info.objects.iter().find(|o| o.object_id == dynamic).unwrap();
    let (p, u) = (o.pose.as_ref().unwrap().position.unwrap(), o.pose.as_ref().unwrap().velocity.unwrap());
    println!("after 0.05 s: at {p:?}, {u:?} m/s, force {:?} N", o.force);
    assert!(p.x > 0.5 + 0.002 && p.x < 0.5 + 0.4 * 0.05, "the disc moved on from its pose, slowed by the water: {p:?}");
    assert!(u.x > 0.0 && u.x < 0.4, "the water slows the disc: {u:?}");
    d.stop().await;
}

/// Frames of `s` up to the one at simulated time `end`.
async fn newest(s: &mut tonic::Streaming<pb::HeightFrame>, end: f64) -> pb::HeightFrame {
    loop {
        let f = s.message().await.unwrap().unwrap();
        if f.time == end {
            return f;
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn streamed_frames_decode_to_the_solvers_field_within_the_bound() {
    let mut d = Daemon::cpu().await;
    let c = &mut d.client;
    let id = create(c, DAM, pb::RunMode::LockStep).await;
    let bound = 1e-3;
    let mut swpz =
        c.stream_height_field(stream_request(&id, pb::Codec::Swpz, 1000.0, bound)).await.unwrap().into_inner();
    let mut raw =
        c.stream_height_field(stream_request(&id, pb::Codec::RawF32, 1000.0, 0.0)).await.unwrap().into_inner();
    let first = swpz.message().await.unwrap().unwrap();
    assert_eq!((first.sequence, first.time), (0, 0.0), "a stream starts with the current field");
    raw.message().await.unwrap().unwrap();
    let end = step(c, &id, 25).await.time;
    // Frames are encoded off the scene's thread: read on to the newest, the end of the Step
    // (a reader that does not keep up gets the newest; it is never dropped).
    let f = newest(&mut swpz, end).await;
    let r = newest(&mut raw, end).await;
    assert_eq!((f.nx, f.ny), (40, 12));
    assert_eq!(f.time, r.time);
    assert!(f.time > 0.0);
    let truth = local_field(DAM, f.time, 0.05);
    assert_eq!(decode(&r), truth, "RAW_F32 frames are the solver's field exactly");
    let got = decode(&f);
    let worst = got.iter().zip(&truth).map(|(a, b)| (a - b).abs() as f64).fold(0.0, f64::max);
    assert!(worst <= bound, "decoded within the bound: worst {worst}");
    assert!(worst > 0.0, "the codec is lossy at this bound (else the test would not test it)");
    assert!(f.data.len() * 4 < r.data.len(), "compressed frames are at least 4× smaller");
    d.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lock_step_runs_repeat_bit_for_bit() {
    async fn run(toml: &str) -> Vec<(f64, Vec<u8>)> {
        let mut d = Daemon::cpu().await;
        let c = &mut d.client;
        let id = create(c, toml, pb::RunMode::LockStep).await;
        // One frame per Step: a frame is due every 20 simulated ms and each Step advances 20 ms.
        let mut s = c.stream_height_field(stream_request(&id, pb::Codec::Swpz, 50.0, 1e-4)).await.unwrap().into_inner();
        let mut frames = vec![];
        frames.push(s.message().await.unwrap().unwrap());
        for k in 0..8 {
            let boat = pb::ObjectPose {
                position: v(0.3 + 0.1 * k as f64, 0.2),
                angle: 0.1,
                velocity: v(1.0, 0.0),
                angular_velocity: 0.0,
            };
            c.move_object(pb::MoveObjectRequest { scene_id: id.clone(), object_id: 3, pose: Some(boat) })
                .await
                .unwrap();
            c.step(pb::StepRequest { scene_id: id.clone(), amount: Some(pb::step_request::Amount::Seconds(0.02)) })
                .await
                .unwrap();
            frames.push(s.message().await.unwrap().unwrap());
        }
        let seq: Vec<u64> = frames.iter().map(|f| f.sequence).collect();
        assert_eq!(seq, (0..9).collect::<Vec<_>>(), "no frame dropped or missed");
        d.stop().await;
        frames.into_iter().map(|f| (f.time, f.data.to_vec())).collect()
    }
    let scene = format!("{DAM}\n[[object]]\ncircle = {{ center = [0.3, 0.2], radius = 0.06 }}\n");
    let a = run(&scene).await;
    let b = run(&scene).await;
    assert_eq!(a.len(), 9);
    assert!(a == b, "same requests, same frames, bit for bit");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_slow_reader_gets_the_newest_frame_and_a_gone_one_costs_nothing() {
    let mut d = Daemon::cpu().await;
    let c = &mut d.client;
    let id = create(c, DAM, pb::RunMode::LockStep).await;
    // Raw frames of 400 × 80 cells (128 kB) fill HTTP/2's flow-control window at once, so
    // what the reader does not take stays in the daemon's one-frame slot.
    let mut fine = stream_request(&id, pb::Codec::RawF32, 1e6, 0.0);
    fine.cell = 0.005;
    let mut s = c.stream_height_field(fine).await.unwrap().into_inner();
    s.message().await.unwrap().unwrap();
    // 40 steps, a frame due after each; the reader takes none of them until the end.
    step(c, &id, 40).await;
    let mut last = 0;
    let mut received = 0;
    while let Ok(Ok(Some(f))) = tokio::time::timeout(Duration::from_millis(300), s.message()).await {
        last = f.sequence;
        received += 1;
    }
    assert_eq!(last, 40, "the newest frame arrives");
    assert!(received < 40, "frames the reader could not take were dropped, not queued ({received} arrived)");
    let stats = c.get_stats(pb::GetStatsRequest { scene_id: id.clone() }).await.unwrap().into_inner();
    assert!(stats.frames_dropped > 0, "drops are counted");
    assert_eq!(stats.streams, 1);
    drop(s);
    // The reader's going reaches the daemon through HTTP/2: wait for it, for a minute at most.
    let forgotten = async {
        loop {
            step(c, &id, 1).await;
            let stats = c.get_stats(pb::GetStatsRequest { scene_id: id.clone() }).await.unwrap().into_inner();
            if stats.streams == 0 {
                return stats;
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    };
    let stats =
        tokio::time::timeout(Duration::from_secs(60), forgotten).await.expect("a reader that went away is forgotten");
    let before = stats.passes.iter().find(|p| p.name == "raster").map_or(0, |p| p.runs);
    step(c, &id, 10).await;
    let stats = c.get_stats(pb::GetStatsRequest { scene_id: id }).await.unwrap().into_inner();
    let after = stats.passes.iter().find(|p| p.name == "raster").map_or(0, |p| p.runs);
    assert_eq!(before, after, "with nobody subscribed nothing is rastered");
    d.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_requests_get_the_right_status_and_name_the_field() {
    let limits = Limits {
        max_scenes: 2,
        max_particles_per_scene: 2000,
        max_particles: 2500,
        max_streams: 1,
        max_frame_cells: 10_000,
        ..Limits::default()
    };
    let mut d = Daemon::start(Config { limits, ..cpu_config() }).await;
    let c = &mut d.client;
    let id = create(c, POND, pb::RunMode::Paused).await;
    let status = |r: Result<(), tonic::Status>| {
        let e = r.expect_err("an error");
        (e.code(), e.message().to_string())
    };
    let check = |(code, msg): (Code, String), want: Code, names: &str| {
        assert_eq!(code, want, "{msg}");
        assert!(msg.contains(names), "the message names {names:?}: {msg}");
    };

    // INVALID_ARGUMENT
    let nan = pb::SampleHeightsRequest { scene_id: id.clone(), points: vec![pb::Vec2 { x: f64::NAN, y: 0.0 }] };
    check(status(c.sample_heights(nan).await.map(|_| ())), Code::InvalidArgument, "points[0]");
    let deep = |depth| pb::SpawnWaterBodyRequest {
        scene_id: id.clone(),
        body: Some(pb::WaterBody { shape: rect_shape([0.1, 0.1], [0.3, 0.3]), depth, velocity: None, surface: None }),
    };
    check(status(c.spawn_water_body(deep(-1.0)).await.map(|_| ())), Code::InvalidArgument, "body.depth");
    let outside = pb::SpawnWaterBodyRequest {
        scene_id: id.clone(),
        body: Some(pb::WaterBody {
            shape: rect_shape([3.0, 0.0], [4.0, 1.0]),
            depth: 0.1,
            velocity: None,
            surface: None,
        }),
    };
    check(status(c.spawn_water_body(outside).await.map(|_| ())), Code::InvalidArgument, "body");
    let no_shape = pb::AddObjectRequest { scene_id: id.clone(), spec: Some(pb::ObjectSpec::default()) };
    check(status(c.add_object(no_shape).await.map(|_| ())), Code::InvalidArgument, "spec.shape");
    check(
        status(c.stream_height_field(stream_request(&id, pb::Codec::Swpz, 0.0, 1e-3)).await.map(|_| ())),
        Code::InvalidArgument,
        "rate",
    );
    check(
        status(c.stream_height_field(stream_request(&id, pb::Codec::Swpz, 30.0, 0.0)).await.map(|_| ())),
        Code::InvalidArgument,
        "max_error",
    );
    let bad_toml = pb::CreateSceneRequest {
        source: Some(pb::create_scene_request::Source::Toml(
            "[domain]\nmin = [0.0, 0.0]\nmax = [1.0, 1.0]\n[solver]\nspacing = -1.0\n".into(),
        )),
        ..Default::default()
    };
    check(status(c.create_scene(bad_toml).await.map(|_| ())), Code::InvalidArgument, "solver.spacing");
    let bad_pose = pb::MoveObjectRequest {
        scene_id: id.clone(),
        object_id: 1,
        pose: Some(pb::ObjectPose { position: v(f64::INFINITY, 0.0), ..Default::default() }),
    };
    check(status(c.move_object(bad_pose).await.map(|_| ())), Code::InvalidArgument, "pose.position");
    let zero_steps = pb::StepRequest { scene_id: id.clone(), amount: Some(pb::step_request::Amount::Steps(0)) };
    check(status(c.step(zero_steps).await.map(|_| ())), Code::InvalidArgument, "steps");

    let far = pb::SampleHeightsRequest { scene_id: id.clone(), points: vec![pb::Vec2 { x: 1e12, y: 0.5 }] };
    check(status(c.sample_heights(far).await.map(|_| ())), Code::InvalidArgument, "outside the domain");
    let mut sliver = stream_request(&id, pb::Codec::Swpz, 30.0, 1e-3);
    sliver.region = Some(pb::Rect { min: v(0.0, 0.0), max: v(2.0, 1e-4) });
    sliver.cell = 2e-6;
    check(status(c.stream_height_field(sliver).await.map(|_| ())), Code::ResourceExhausted, "along a side");

    // NOT_FOUND
    check(
        status(c.get_scene(pb::GetSceneRequest { scene_id: "scene-99".into() }).await.map(|_| ())),
        Code::NotFound,
        "scene-99",
    );
    let no_object = pb::MoveObjectRequest {
        scene_id: id.clone(),
        object_id: 77,
        pose: Some(pb::ObjectPose { position: v(0.5, 0.5), ..Default::default() }),
    };
    check(status(c.move_object(no_object).await.map(|_| ())), Code::NotFound, "77");
    check(
        status(c.remove_water_body(pb::RemoveWaterBodyRequest { scene_id: id.clone(), body_id: 42 }).await.map(|_| ())),
        Code::NotFound,
        "42",
    );

    // RESOURCE_EXHAUSTED: frame size, streams, particles per scene and per daemon, scenes.
    let mut fine = stream_request(&id, pb::Codec::Swpz, 30.0, 1e-3);
    fine.cell = 0.001;
    check(status(c.stream_height_field(fine).await.map(|_| ())), Code::ResourceExhausted, "max_frame_cells");
    let _held = c.stream_height_field(stream_request(&id, pb::Codec::Swpz, 30.0, 1e-3)).await.unwrap();
    check(
        status(c.stream_height_field(stream_request(&id, pb::Codec::Swpz, 30.0, 1e-3)).await.map(|_| ())),
        Code::ResourceExhausted,
        "max_streams",
    );
    let big = POND.replace("spacing = 0.04", "spacing = 0.02");
    let big =
        pb::CreateSceneRequest { source: Some(pb::create_scene_request::Source::Toml(big)), ..Default::default() };
    check(status(c.create_scene(big).await.map(|_| ())), Code::ResourceExhausted, "max_particles");
    // The pond holds 1250 particles; 1250 more fit a scene but not the daemon's 2500 − 1250.
    let second = create(c, POND, pb::RunMode::Paused).await;
    check(status(c.spawn_water_body(deep(0.1)).await.map(|_| ())), Code::ResourceExhausted, "limits.max_particles");
    let info = c.get_scene(pb::GetSceneRequest { scene_id: id.clone() }).await.unwrap().into_inner();
    assert_eq!(info.water.len(), 1, "a refused spawn leaves no body behind");
    c.delete_scene(pb::DeleteSceneRequest { scene_id: second }).await.unwrap();
    let tiny = "[domain]\nmin = [0.0, 0.0]\nmax = [0.5, 0.5]\n";
    create(c, tiny, pb::RunMode::Paused).await;
    let third = pb::CreateSceneRequest {
        source: Some(pb::create_scene_request::Source::Toml(tiny.into())),
        ..Default::default()
    };
    check(status(c.create_scene(third).await.map(|_| ())), Code::ResourceExhausted, "max_scenes");

    // FAILED_PRECONDITION: Step while running in real time.
    c.control(pb::ControlRequest { scene_id: id.clone(), mode: pb::RunMode::RealTime as i32, real_time_factor: None })
        .await
        .unwrap();
    let one = pb::StepRequest { scene_id: id.clone(), amount: Some(pb::step_request::Amount::Steps(1)) };
    check(status(c.step(one).await.map(|_| ())), Code::FailedPrecondition, "real time");
    let fast = pb::ControlRequest { scene_id: id.clone(), mode: 0, real_time_factor: Some(f64::NAN) };
    check(status(c.control(fast).await.map(|_| ())), Code::InvalidArgument, "real_time_factor");
    d.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn concurrent_creates_never_pass_the_scene_limit() {
    let limits = Limits { max_scenes: 3, ..Limits::default() };
    let mut d = Daemon::start(Config { limits, ..cpu_config() }).await;
    // Eight at once: each seeds on a blocking thread, so all are in flight together and a
    // check made before seeding alone would let them all through.
    let creates = (0..8).map(|_| {
        let mut c = d.client.clone();
        let r = pb::CreateSceneRequest {
            source: Some(pb::create_scene_request::Source::Toml(DAM.into())),
            ..Default::default()
        };
        async move { c.create_scene(r).await }
    });
    let results = futures_util::future::join_all(creates).await;
    let created: Vec<String> =
        results.iter().filter_map(|r| r.as_ref().ok()).map(|r| r.get_ref().scene_id.clone()).collect();
    assert_eq!(created.len(), 3, "exactly limits.max_scenes scenes were created");
    for e in results.iter().filter_map(|r| r.as_ref().err()) {
        assert_eq!(e.code(), Code::ResourceExhausted, "{}", e.message());
        assert!(e.message().contains("limits.max_scenes"), "{}", e.message());
    }
    let c = &mut d.client;
    assert_eq!(c.list_scenes(pb::ListScenesRequest {}).await.unwrap().into_inner().scenes.len(), 3);
    // A deleted scene gives its slot back; a refused one took none.
    c.delete_scene(pb::DeleteSceneRequest { scene_id: created[0].clone() }).await.unwrap();
    create(c, POND, pb::RunMode::Paused).await;
    d.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_token_is_required_when_configured_and_health_and_reflection_answer() {
    let mut d = Daemon::start(Config { token: Some("s3cret".into()), ..cpu_config() }).await;
    let denied = d.client.list_scenes(pb::ListScenesRequest {}).await.unwrap_err();
    assert_eq!(denied.code(), Code::Unauthenticated);
    let mut wrong = Request::new(pb::ListScenesRequest {});
    wrong.metadata_mut().insert("authorization", "Bearer nope".parse().unwrap());
    assert_eq!(d.client.list_scenes(wrong).await.unwrap_err().code(), Code::Unauthenticated);
    let mut right = Request::new(pb::ListScenesRequest {});
    right.metadata_mut().insert("authorization", "Bearer s3cret".parse().unwrap());
    assert!(d.client.list_scenes(right).await.is_ok());

    let mut health = tonic_health::pb::health_client::HealthClient::new(d.channel.clone());
    let h = health
        .check(tonic_health::pb::HealthCheckRequest { service: "swp.v1.Simulation".into() })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(h.status, tonic_health::pb::health_check_response::ServingStatus::Serving as i32);

    use tonic_reflection::pb::v1alpha as ra;
    let mut reflection = ra::server_reflection_client::ServerReflectionClient::new(d.channel.clone());
    let ask = ra::ServerReflectionRequest {
        host: String::new(),
        message_request: Some(ra::server_reflection_request::MessageRequest::ListServices(String::new())),
    };
    let mut answers = reflection.server_reflection_info(tokio_stream::iter([ask])).await.unwrap().into_inner();
    let answer = answers.message().await.unwrap().unwrap();
    let Some(ra::server_reflection_response::MessageResponse::ListServicesResponse(list)) = answer.message_response
    else {
        panic!("expected a service list, got {answer:?}");
    };
    let names: Vec<_> = list.service.iter().map(|s| s.name.as_str()).collect();
    assert!(names.contains(&"swp.v1.Simulation"), "{names:?}");
    d.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_object_over_the_particle_limit_is_refused_before_it_is_seeded() {
    let limits = Limits { max_particles_per_scene: 2000, ..Limits::default() };
    let mut d = Daemon::start(Config { limits, ..cpu_config() }).await;
    let c = &mut d.client;
    // A 200 m square domain with a square metre of water in it: 100 particles.
    let lake = r#"
[domain]
min = [0.0, 0.0]
max = [200.0, 200.0]
[solver]
spacing = 0.1
[output]
cell = 1.0
[[water]]
rect = { min = [0.0, 0.0], max = [1.0, 1.0] }
depth = 0.2
"#;
    let id = create(c, lake, pb::RunMode::LockStep).await;
    let add = |shape| pb::AddObjectRequest {
        scene_id: id.clone(),
        spec: Some(pb::ObjectSpec { shape, ..Default::default() }),
    };
    // A request of a hundred bytes for an object over the whole domain: 4·10⁶ virtual
    // particles, refused from its area before one is allocated.
    let e = c.add_object(add(rect_shape([0.0, 0.0], [200.0, 200.0]))).await.unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted, "{e:?}");
    assert!(e.message().contains("object") && e.message().contains("`solver.max_particles` = 2000"), "{e:?}");
    // The water leaves room for 1900: a 5 m square (2500, within twice the room, so walked
    // site by site) does not fit.
    let e = c.add_object(add(rect_shape([10.0, 10.0], [15.0, 15.0]))).await.unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted, "{e:?}");
    // One that fits is added, and the scene steps on.
    c.add_object(add(rect_shape([0.2, 0.2], [0.6, 0.6]))).await.unwrap();
    step(c, &id, 2).await;
    d.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn long_strings_are_bounded_and_quoted_short() {
    let mut d = Daemon::cpu().await;
    let c = &mut d.client;
    let r = |name: String, backend: &str| pb::CreateSceneRequest {
        source: Some(pb::create_scene_request::Source::Toml(POND.into())),
        name,
        backend: backend.into(),
        ..Default::default()
    };
    let e = c.create_scene(r("n".repeat(257), "")).await.unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(e.message().starts_with("name: at most 256 bytes, got 257"), "{}", e.message());
    c.create_scene(r("n".repeat(256), "")).await.unwrap();
    // A 16 KB id or backend is quoted in a few dozen bytes, so every client can read the status.
    let huge = "x".repeat(16 * 1024);
    let e = c.get_scene(pb::GetSceneRequest { scene_id: huge.clone() }).await.unwrap_err();
    assert_eq!(e.code(), Code::NotFound);
    assert!(e.message().len() < 200 && e.message().contains("16384 bytes"), "{}", e.message());
    let e = c.create_scene(r(String::new(), &huge)).await.unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(e.message().len() < 200 && e.message().starts_with("backend:"), "{}", e.message());
    // A parser's message that quotes a whole value is cut too.
    let toml = POND.replace("[solver]\n", &format!("[solver]\nkernel = \"{huge}\"\n"));
    let e = c
        .create_scene(pb::CreateSceneRequest {
            source: Some(pb::create_scene_request::Source::Toml(toml)),
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(
        e.message().len() < 1100 && e.message().contains("bytes)"),
        "{} bytes: {:.200}",
        e.message().len(),
        e.message()
    );
    d.stop().await;
}

/// `GetSceneRequest` with its `string` field as `bytes`, so a test can send what is not UTF-8.
#[derive(Clone, PartialEq, prost::Message)]
struct RawGetScene {
    #[prost(bytes = "vec", tag = "1")]
    scene_id: Vec<u8>,
}

/// `MoveObjectRequest`'s `scene_id` (field 1) as `bytes`.
#[derive(Clone, PartialEq, prost::Message)]
struct RawMove {
    #[prost(bytes = "vec", tag = "1")]
    scene_id: Vec<u8>,
}

/// Sends `request` to `method` of the Simulation service as its wire bytes are, past the
/// generated client's types.
async fn raw_unary<M: prost::Message + Default + Send + 'static>(
    channel: &Channel,
    method: &'static str,
    request: M,
) -> tonic::Status {
    let mut grpc = tonic::client::Grpc::new(channel.clone());
    grpc.ready().await.unwrap();
    let path = tonic::codegen::http::uri::PathAndQuery::from_static(method);
    let codec = tonic_prost::ProstCodec::<M, pb::SceneInfo>::default();
    grpc.unary(Request::new(request), path, codec).await.expect_err("refused")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn undecodable_and_oversized_requests_are_the_clients_fault() {
    let mut d = Daemon::cpu().await;
    // A `string` field that is not UTF-8: INVALID_ARGUMENT naming the field, not INTERNAL.
    let bad = RawGetScene { scene_id: b"scene-\xff\xfe".to_vec() };
    let e = raw_unary(&d.channel, "/swp.v1.Simulation/GetScene", bad).await;
    assert_eq!(e.code(), Code::InvalidArgument, "{}", e.message());
    assert!(e.message().contains("GetSceneRequest.scene_id") && e.message().contains("UTF-8"), "{}", e.message());

    // The same in a client stream's second message: the stream ends with INVALID_ARGUMENT.
    let id = create(&mut d.client, POND, pb::RunMode::Paused).await;
    let messages = vec![RawMove { scene_id: id.into_bytes() }, RawMove { scene_id: b"\xc3(".to_vec() }];
    let mut grpc = tonic::client::Grpc::new(d.channel.clone());
    grpc.ready().await.unwrap();
    let path = tonic::codegen::http::uri::PathAndQuery::from_static("/swp.v1.Simulation/StreamObjectPoses");
    let codec = tonic_prost::ProstCodec::<RawMove, pb::StreamObjectPosesResponse>::default();
    let e = grpc.client_streaming(Request::new(tokio_stream::iter(messages)), path, codec).await.unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument, "{}", e.message());
    assert!(e.message().contains("MoveObjectRequest.scene_id"), "{}", e.message());

    // A request over the server's 4 MiB decoding limit: RESOURCE_EXHAUSTED, not OUT_OF_RANGE.
    // (The client's own encoding limit is unbounded, so the request is sent.)
    let huge = format!("{POND}\n# {}\n", "x".repeat(5 << 20));
    let r = pb::CreateSceneRequest { source: Some(pb::create_scene_request::Source::Toml(huge)), ..Default::default() };
    let e = d.client.create_scene(r).await.unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted, "{}", e.message());
    assert!(e.message().contains("too large"), "{}", e.message());

    // The daemon's own statuses keep their codes.
    let e = d.client.get_scene(pb::GetSceneRequest { scene_id: "scene-99".into() }).await.unwrap_err();
    assert_eq!(e.code(), Code::NotFound);
    d.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn absurd_physical_values_are_refused_when_the_scene_is_created() {
    let mut d = Daemon::cpu().await;
    let deep = POND.replace("depth = 0.2", "depth = 1e308");
    let r = pb::CreateSceneRequest { source: Some(pb::create_scene_request::Source::Toml(deep)), ..Default::default() };
    let e = d.client.create_scene(r).await.unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument, "{}", e.message());
    assert!(e.message().contains("water[0].depth"), "{}", e.message());
    let id = create(&mut d.client, POND, pb::RunMode::Paused).await;
    let fast = pb::SpawnWaterBodyRequest {
        scene_id: id.clone(),
        body: Some(pb::WaterBody {
            shape: rect_shape([0.1, 0.1], [0.3, 0.3]),
            depth: 0.1,
            velocity: v(1e308, 0.0),
            surface: None,
        }),
    };
    let e = d.client.spawn_water_body(fast).await.unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument, "{}", e.message());
    assert!(e.message().contains("body.velocity"), "{}", e.message());
    d.stop().await;
}

/// A lock-step dam break heavy enough that a million steps take minutes.
const LONG_DAM: &str = r#"
[domain]
min = [0.0, 0.0]
max = [4.0, 1.0]
boundary_y = "periodic"
[solver]
spacing = 0.02
[[water]]
rect = { min = [0.0, 0.0], max = [2.0, 1.0] }
depth = 0.3
[[water]]
rect = { min = [2.0, 0.0], max = [4.0, 1.0] }
depth = 0.1
"#;

fn million_steps(id: &str) -> pb::StepRequest {
    pb::StepRequest { scene_id: id.into(), amount: Some(pb::step_request::Amount::Steps(1_000_000)) }
}

async fn total_steps(c: &mut SimulationClient<Channel>, id: &str) -> u64 {
    c.get_stats(pb::GetStatsRequest { scene_id: id.into() }).await.unwrap().into_inner().steps
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_step_stops_at_limits_max_step_seconds_and_keeps_what_it_simulated() {
    let limits = Limits { max_step_seconds: 0.3, ..Limits::default() };
    let mut d = Daemon::start(Config { limits, ..cpu_config() }).await;
    let c = &mut d.client;
    let id = create(c, LONG_DAM, pb::RunMode::LockStep).await;
    let e = c.step(million_steps(&id)).await.unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted, "{e:?}");
    assert!(e.message().contains("limits.max_step_seconds = 0.3 s"), "{}", e.message());
    let taken = total_steps(c, &id).await;
    assert!(taken > 0 && taken < 1_000_000, "the scene keeps the {taken} steps it took");
    assert!(e.message().contains(&format!("after {taken} steps")), "{}", e.message());
    // The scene goes on from there.
    assert_eq!(step(c, &id, 3).await.total_steps, taken + 3);
    d.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_step_stops_when_its_caller_gives_up_and_a_delete_interrupts_it() {
    let limits = Limits { max_step_seconds: 600.0, ..Limits::default() };
    let mut d = Daemon::start(Config { limits, ..cpu_config() }).await;
    let c = &mut d.client;
    let id = create(c, LONG_DAM, pb::RunMode::LockStep).await;
    // A deadline the Step cannot meet: the client gives up and so does the scene.
    let mut r = Request::new(million_steps(&id));
    r.set_timeout(Duration::from_millis(200));
    let e = c.step(r).await.unwrap_err();
    assert!(matches!(e.code(), Code::DeadlineExceeded | Code::Cancelled), "{e:?}");
    let answered = tokio::time::timeout(Duration::from_secs(20), total_steps(c, &id)).await;
    let taken = answered.expect("the scene answers once its caller is gone, not after a million steps");
    tokio::time::sleep(Duration::from_millis(100)).await;
    assert_eq!(total_steps(c, &id).await, taken, "nobody waits for those steps: none are taken");
    // A Step in progress answers ABORTED when its scene is deleted, and the delete is prompt.
    let mut stepper = c.clone();
    let request = million_steps(&id);
    let stepping = tokio::spawn(async move { stepper.step(request).await });
    tokio::time::sleep(Duration::from_millis(100)).await;
    let deleted =
        tokio::time::timeout(Duration::from_secs(20), c.delete_scene(pb::DeleteSceneRequest { scene_id: id }));
    deleted.await.expect("a delete interrupts the Step").unwrap();
    let e = stepping.await.unwrap().unwrap_err();
    assert_eq!(e.code(), Code::Aborted, "{e:?}");
    assert!(e.message().contains("deleted"), "{}", e.message());
    d.stop().await;
}

/// A child process, killed and reaped when the test is done with it (also when it fails).
struct Reaped(std::process::Child);

impl Drop for Reaped {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A `swpd` process on a free loopback port with `[limits]` and the rest of `toml` (CPU, no
/// demo), and its address.
async fn swpd(toml: &str) -> (Reaped, String) {
    use std::io::{BufRead, BufReader};
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("swpd.toml");
    std::fs::write(&config, format!("listen = \"127.0.0.1:0\"\ndemo = \"\"\nbackend = \"cpu\"\n{toml}")).unwrap();
    let spawned = std::process::Command::new(env!("CARGO_BIN_EXE_swpd"))
        .arg("--config")
        .arg(&config)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn();
    let mut child = Reaped(spawned.unwrap());
    let mut lines = BufReader::new(child.0.stdout.take().unwrap()).lines();
    // The address is on the line that says it is serving (a line on restored scenes may come
    // first).
    let serving = lines.by_ref().map(|l| l.unwrap()).find(|l| l.contains("serving")).expect("swpd says it serves");
    // The rest of what it prints is read too: with the pipe closed, its next `println!` would
    // panic (broken pipe) and the daemon would be gone before the test talks to it.
    std::thread::spawn(move || lines.for_each(drop));
    let addr = serving.split_whitespace().find(|w| w.starts_with("127.0.0.1:")).expect(&serving).to_string();
    (child, addr)
}

/// A connection of its own to the daemon at `addr`.
async fn channel(addr: &str) -> Channel {
    Channel::from_shared(format!("http://{addr}")).unwrap().connect().await.unwrap()
}

/// A memory figure (`VmRSS`, `VmHWM`) of the process `pid` from `/proc/PID/status`, bytes.
fn vm_bytes(pid: u32, key: &str) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let line = status.lines().find(|l| l.strip_prefix(key).is_some_and(|r| r.starts_with(':'))).unwrap();
    line.split_whitespace().nth(1).unwrap().parse::<u64>().unwrap() * 1024
}

/// Resident memory of the process `pid`, bytes.
fn rss(pid: u32) -> u64 {
    vm_bytes(pid, "VmRSS")
}

/// The most resident memory the process `pid` has had, bytes.
fn peak_rss(pid: u32) -> u64 {
    vm_bytes(pid, "VmHWM")
}

/// Live scene threads of the process `pid`: threads named `scene-N`.
fn scene_threads(pid: u32) -> usize {
    let tasks = std::fs::read_dir(format!("/proc/{pid}/task")).unwrap();
    let names = tasks.filter_map(|t| std::fs::read_to_string(t.ok()?.path().join("comm")).ok());
    names
        .filter(|n| {
            n.trim().strip_prefix("scene-").is_some_and(|k| !k.is_empty() && k.bytes().all(|b| b.is_ascii_digit()))
        })
        .count()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_deleted_scene_keeps_its_slot_until_its_thread_is_gone_and_sigterm_interrupts_a_step() {
    let toml = "[limits]\nmax_scenes = 2\nmax_step_seconds = 600.0\n";
    let (mut child, addr) = swpd(toml).await;
    let pid = child.0.id();
    let mut c = SimulationClient::new(channel(&addr).await);
    // Each round starts a long Step and deletes its scene with a deadline too short to wait
    // for a Step to end: the scene's slot must stay taken for as long as its thread lives.
    for round in 0..5 {
        let r = pb::CreateSceneRequest {
            source: Some(pb::create_scene_request::Source::Toml(LONG_DAM.into())),
            start: pb::RunMode::LockStep as i32,
            ..Default::default()
        };
        match c.create_scene(r).await {
            Ok(created) => {
                let id = created.into_inner().scene_id;
                let mut stepper = c.clone();
                let request = million_steps(&id);
                tokio::spawn(async move { stepper.step(request).await });
                tokio::time::sleep(Duration::from_millis(100)).await;
                let mut r = Request::new(pb::DeleteSceneRequest { scene_id: id });
                r.set_timeout(Duration::from_millis(50));
                let _ = c.delete_scene(r).await;
            }
            Err(e) => assert_eq!(e.code(), Code::ResourceExhausted, "round {round}: {e:?}"),
        }
        let live = scene_threads(pid);
        assert!(live <= 2, "round {round}: {live} scene threads live with limits.max_scenes = 2");
    }
    // SIGTERM with a long Step in progress: the daemon stops it and exits.
    let r = pb::CreateSceneRequest {
        source: Some(pb::create_scene_request::Source::Toml(LONG_DAM.into())),
        start: pb::RunMode::LockStep as i32,
        ..Default::default()
    };
    let created = loop {
        match c.create_scene(r.clone()).await {
            Ok(created) => break created.into_inner().scene_id,
            Err(_) => tokio::time::sleep(Duration::from_millis(20)).await,
        }
    };
    let stepping = tokio::spawn(async move { c.step(million_steps(&created)).await });
    tokio::time::sleep(Duration::from_millis(200)).await;
    let kill = std::process::Command::new("kill").args(["-TERM", &pid.to_string()]).status().unwrap();
    assert!(kill.success());
    let exited = tokio::task::spawn_blocking(move || {
        let until = std::time::Instant::now() + Duration::from_secs(20);
        while std::time::Instant::now() < until {
            if let Some(status) = child.0.try_wait().unwrap() {
                return Some(status);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        None
    });
    let status = exited.await.unwrap().expect("SIGTERM stops a Step in progress and the daemon exits");
    assert!(status.success(), "{status}");
    let e = stepping.await.unwrap().unwrap_err();
    assert!(matches!(e.code(), Code::Aborted | Code::Unavailable), "{e:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn streams_nobody_reads_hold_no_more_than_limits_max_stream_bytes() {
    // 4 MiB RAW_F32 frames: each stream is charged HELD_FRAMES of them; eight fit.
    const SIDE: usize = 1024;
    let charge = 6 * (4 * SIDE * SIDE + 256) as u64;
    let toml = format!("[limits]\nmax_stream_bytes = {}\n", 8 * charge + charge / 2);
    let (child, addr) = swpd(&toml).await;
    let pid = child.0.id();
    let mut c = SimulationClient::new(channel(&addr).await);
    let lake = r#"
[domain]
min = [0.0, 0.0]
max = [10.0, 10.0]
[solver]
spacing = 0.1
[[water]]
rect = { min = [0.0, 0.0], max = [10.0, 10.0] }
depth = 0.3
[[water]]
rect = { min = [4.0, 4.0], max = [6.0, 6.0] }
depth = 0.3
"#;
    let id = create(&mut c, lake, pb::RunMode::LockStep).await;
    let frames = |c: &mut SimulationClient<Channel>, n: usize| {
        let (mut c, id) = (c.clone(), id.clone());
        async move {
            for _ in 0..n {
                let r = pb::StepRequest { scene_id: id.clone(), amount: Some(pb::step_request::Amount::Seconds(0.05)) };
                c.step(r).await.unwrap();
            }
        }
    };
    frames(&mut c, 5).await;
    let before = rss(pid);
    // Eight streams of distinct cells (so none shares another's raster or bytes), never read,
    // on a connection of their own: unread, they fill its HTTP/2 window, which would hold up
    // anything else sent on it.
    let mut hostile = SimulationClient::new(channel(&addr).await);
    let request = |k: usize| pb::StreamHeightFieldRequest {
        scene_id: id.clone(),
        cell: 10.0 / SIDE as f64 + k as f64 * 1e-9,
        codec: pb::Codec::RawF32 as i32,
        rate: 20.0,
        ..Default::default()
    };
    let mut unread = Vec::new();
    for k in 0..8 {
        unread.push(hostile.stream_height_field(request(k)).await.unwrap().into_inner());
    }
    let e = hostile.stream_height_field(request(8)).await.unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted, "{e:?}");
    assert!(e.message().contains("limits.max_stream_bytes"), "{}", e.message());
    frames(&mut c, 40).await;
    let grown = rss(pid).saturating_sub(before);
    println!(
        "8 unread streams of {SIDE}² RAW_F32: RSS grew {:.1} MiB, charged {:.1} MiB",
        grown as f64 / 1048576.0,
        8.0 * charge as f64 / 1048576.0
    );
    assert!(grown <= 8 * charge, "RSS grew {grown} bytes, more than the {} the streams are charged", 8 * charge);
    // A stream that ends gives its bytes back.
    drop(unread.pop());
    tokio::time::sleep(Duration::from_millis(50)).await;
    frames(&mut c, 1).await;
    hostile.stream_height_field(request(8)).await.expect("the place an ended stream left");
    drop(unread);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn polygons_and_bodies_past_their_limits_are_refused_naming_them() {
    let limits = Limits { max_shape_vertices: 8, max_bodies: 3, ..Limits::default() };
    let mut d = Daemon::start(Config { limits, ..cpu_config() }).await;
    let c = &mut d.client;
    // A nine-gon and an octagon inside the 2 × 1 m pond.
    let gon = |n: usize| -> Vec<[f64; 2]> {
        (0..n)
            .map(|k| {
                let a = std::f64::consts::TAU * k as f64 / n as f64;
                [1.0 + 0.3 * a.cos(), 0.5 + 0.3 * a.sin()]
            })
            .collect()
    };
    let toml = |bodies: &[Vec<[f64; 2]>]| {
        let mut t = POND.to_string();
        for b in bodies {
            t += &format!("[[water]]\npolygon = {b:?}\ndepth = 0.1\n");
        }
        t
    };
    let create_toml = |t: String| pb::CreateSceneRequest {
        source: Some(pb::create_scene_request::Source::Toml(t)),
        start: pb::RunMode::LockStep as i32,
        ..Default::default()
    };
    let e = c.create_scene(create_toml(toml(&[gon(9)]))).await.unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted, "{e:?}");
    assert_eq!(e.message(), "water[1].polygon: 9 vertices, more than limits.max_shape_vertices = 8");
    let e = c.create_scene(create_toml(toml(&[gon(8), gon(8), gon(8)]))).await.unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted, "{e:?}");
    assert!(
        e.message().contains("4 water bodies and objects") && e.message().contains("limits.max_bodies = 3"),
        "{}",
        e.message()
    );
    let id = c.create_scene(create_toml(toml(&[gon(8)]))).await.unwrap().into_inner().scene_id;
    let polygon = |n| {
        Some(pb::Shape {
            kind: Some(Kind::Polygon(pb::Polygon {
                vertices: gon(n).iter().map(|p| pb::Vec2 { x: p[0], y: p[1] }).collect(),
            })),
        })
    };
    let spawn = |shape| pb::SpawnWaterBodyRequest {
        scene_id: id.clone(),
        body: Some(pb::WaterBody { shape, depth: 0.1, velocity: None, surface: None }),
    };
    let e = c.spawn_water_body(spawn(polygon(9))).await.unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted, "{e:?}");
    assert!(e.message().starts_with("body.shape.polygon: 9 vertices"), "{}", e.message());
    let add = |shape| pb::AddObjectRequest {
        scene_id: id.clone(),
        spec: Some(pb::ObjectSpec { shape, ..Default::default() }),
    };
    let e = c.add_object(add(polygon(9))).await.unwrap_err();
    assert!(e.message().starts_with("spec.shape.polygon: 9 vertices"), "{}", e.message());
    // The third body fits; a fourth, water or object, does not.
    c.spawn_water_body(spawn(polygon(8))).await.unwrap();
    let e = c.add_object(add(polygon(8))).await.unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted, "{e:?}");
    assert!(e.message().contains("limits.max_bodies = 3"), "{}", e.message());
    let e = c.spawn_water_body(spawn(polygon(8))).await.unwrap_err();
    assert!(e.message().contains("limits.max_bodies = 3"), "{}", e.message());
    step(c, &id, 2).await;
    d.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn health_watches_are_capped_and_end_at_shutdown() {
    use tonic_health::pb::{health_client::HealthClient, HealthCheckRequest};
    let limits = Limits { max_health_watches: 2, ..Limits::default() };
    let d = Daemon::start(Config { limits, ..cpu_config() }).await;
    let mut health = HealthClient::new(d.channel.clone());
    let ask = || HealthCheckRequest { service: "swp.v1.Simulation".into() };
    let mut open = Vec::new();
    for _ in 0..2 {
        let mut w = health.watch(ask()).await.unwrap().into_inner();
        w.message().await.unwrap().expect("the status now");
        open.push(w);
    }
    let e = health.watch(ask()).await.unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted, "{e:?}");
    assert!(e.message().contains("limits.max_health_watches = 2"), "{}", e.message());
    // A watch that ends gives its place back.
    drop(open.pop());
    let again = async {
        loop {
            match health.watch(ask()).await {
                Ok(w) => return w.into_inner(),
                Err(_) => tokio::time::sleep(Duration::from_millis(10)).await,
            }
        }
    };
    open.push(tokio::time::timeout(Duration::from_secs(10), again).await.expect("a freed place"));
    // Open watches do not hold up a graceful shutdown (which waits for open streams).
    d.stop().await;
    for mut w in open {
        let ends = async { while let Ok(Some(_)) = w.message().await {} };
        tokio::time::timeout(Duration::from_secs(10), ends).await.expect("a watch ends with the daemon");
    }
}

/// A game server's pose stream bursts while the daemon is too busy to read it: thousands of
/// small messages queue unread. HTTP/2 must slow the sender, not drop the connection and with
/// it the frame stream beside the poses.
#[test]
fn a_pose_burst_while_the_daemon_is_stalled_slows_the_sender_and_drops_nothing() {
    const POSES: usize = 5000;
    let server = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    let client = tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build().unwrap();
    let background = server.block_on(swp::service::Background::start(cpu_config())).unwrap();
    let addr = background.addr;
    let (id, object_id, mut c, mut frames) = client.block_on(async move {
        let channel = Channel::from_shared(format!("http://{addr}")).unwrap().connect().await.unwrap();
        let mut c = SimulationClient::new(channel);
        let toml = format!("{POND}[[object]]\ncircle = {{ center = [1.0, 0.5], radius = 0.1 }}\n");
        let id = create(&mut c, &toml, pb::RunMode::LockStep).await;
        let info = c.get_scene(pb::GetSceneRequest { scene_id: id.clone() }).await.unwrap().into_inner();
        let frames =
            c.stream_height_field(stream_request(&id, pb::Codec::Swpz, 10.0, 1e-3)).await.unwrap().into_inner();
        (id, info.objects[0].object_id, c, frames)
    });
    let mut reader = c.clone();
    let first = client.block_on(frames.message()).unwrap().expect("the first frame");
    // Every thread of the server's runtime is busy for a second and a half: nothing is read.
    let stall = || std::thread::sleep(Duration::from_millis(1500));
    let stalls: Vec<_> = (0..2).map(|_| server.spawn(async move { stall() })).collect();
    std::thread::sleep(Duration::from_millis(50));
    let pose = |k: usize| pb::ObjectPose {
        position: v(1.0 + 1e-4 * k as f64, 0.5),
        angle: 0.0,
        velocity: v(0.0, 0.0),
        angular_velocity: 0.0,
    };
    let sent = client.block_on(async {
        let (tx, rx) = tokio::sync::mpsc::channel(1);
        let sender = tokio::spawn({
            let id = id.clone();
            async move {
                // One message at a time, as a game loop sends them: each its own DATA frame.
                for k in 0..POSES {
                    let m = pb::MoveObjectRequest { scene_id: id.clone(), object_id, pose: Some(pose(k)) };
                    if tx.send(m).await.is_err() {
                        break;
                    }
                    tokio::task::yield_now().await;
                }
            }
        });
        let summary = c.stream_object_poses(tokio_stream::wrappers::ReceiverStream::new(rx)).await;
        sender.await.unwrap();
        summary
    });
    for s in stalls {
        server.block_on(s).unwrap();
    }
    let summary = sent.expect("the pose stream's connection survives the burst").into_inner();
    assert_eq!(summary.applied + summary.rejected, POSES as u64, "{summary:?}");
    // The frame stream on the same connection goes on.
    client.block_on(async {
        let r = pb::StepRequest { scene_id: id.clone(), amount: Some(pb::step_request::Amount::Seconds(0.2)) };
        reader.step(r).await.unwrap();
        let next = frames.message().await.expect("the frame stream beside the poses survives").unwrap();
        assert!(next.sequence > first.sequence);
    });
    server.block_on(background.stop()).unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn requests_past_limits_max_requests_wait_and_health_still_answers() {
    use tonic_health::pb::{health_client::HealthClient, HealthCheckRequest};
    let limits = Limits { max_requests: 2, ..Limits::default() };
    let mut d = Daemon::start(Config { limits, ..cpu_config() }).await;
    // Two pose streams left open hold both places.
    let mut open = Vec::new();
    let mut streams = Vec::new();
    for _ in 0..2 {
        let (tx, rx) = tokio::sync::mpsc::channel::<pb::MoveObjectRequest>(1);
        let mut c = d.client.clone();
        streams.push(tokio::spawn(async move {
            c.stream_object_poses(tokio_stream::wrappers::ReceiverStream::new(rx)).await
        }));
        open.push(tx);
    }
    tokio::time::sleep(Duration::from_millis(200)).await;
    let listing =
        tokio::time::timeout(Duration::from_millis(300), d.client.list_scenes(pb::ListScenesRequest {})).await;
    assert!(listing.is_err(), "a third request waits for a place");
    let mut health = HealthClient::new(d.channel.clone());
    let h = health.check(HealthCheckRequest { service: "swp.v1.Simulation".into() }).await;
    assert!(h.is_ok(), "health answers whatever Simulation requests hold: {h:?}");
    // A stream that ends gives its place to the waiting request.
    drop(open.pop());
    let listing = tokio::time::timeout(Duration::from_secs(10), d.client.list_scenes(pb::ListScenesRequest {})).await;
    listing.expect("a freed place is taken").unwrap();
    drop(open);
    for s in streams {
        s.await.unwrap().unwrap();
    }
    d.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_daemon_at_every_limit_at_once_stays_within_its_memory_budget() {
    use tonic_health::pb::{health_client::HealthClient, HealthCheckRequest};
    let limits = "[limits]\nmax_scenes = 2\nmax_particles_per_scene = 250000\nmax_particles = 500000\n\
                  max_streams = 8\nmax_stream_bytes = 67108864\nmax_frame_cells = 1048576\nmax_connections = 8\n\
                  max_requests = 8\nmax_health_watches = 4\n[shm]\nenabled = false\n";
    let (child, addr) = swpd(limits).await;
    let pid = child.0.id();
    let budget = swp::service::MemoryBudget::of(&Config::from_toml(limits).unwrap());
    let mut c = SimulationClient::new(channel(&addr).await);
    // Scenes and particles: two scenes of 250,000 particles each (water and an object's).
    let square = "[domain]\nmin = [0.0, 0.0]\nmax = [10.0, 10.0]\n[solver]\nspacing = 0.02\n\
                  [[water]]\nrect = { min = [0.0, 0.0], max = [10.0, 9.9] }\ndepth = 0.3\n\
                  [[object]]\ncircle = { center = [5.0, 5.0], radius = 0.2 }\n";
    let ids =
        [create(&mut c, square, pb::RunMode::LockStep).await, create(&mut c, square, pb::RunMode::LockStep).await];
    // Streams: all eight places, 512² RAW_F32, never read, on a connection of their own.
    let mut hostile = SimulationClient::new(channel(&addr).await);
    let mut unread = Vec::new();
    for k in 0..8 {
        let r = pb::StreamHeightFieldRequest {
            scene_id: ids[k % 2].clone(),
            cell: 10.0 / 512.0 + k as f64 * 1e-9,
            codec: pb::Codec::RawF32 as i32,
            rate: 20.0,
            ..Default::default()
        };
        unread.push(hostile.stream_height_field(r).await.unwrap().into_inner());
    }
    // Health watches: all four, on a third connection.
    let mut health = HealthClient::new(channel(&addr).await);
    let mut watches = Vec::new();
    for _ in 0..4 {
        watches.push(health.watch(HealthCheckRequest { service: String::new() }).await.unwrap().into_inner());
    }
    // Requests: six pose streams held open; two places stay for the Steps below.
    let mut senders = Vec::new();
    for _ in 0..6 {
        let (tx, rx) = tokio::sync::mpsc::channel::<pb::MoveObjectRequest>(1);
        let mut poser = c.clone();
        tokio::spawn(async move { poser.stream_object_poses(tokio_stream::wrappers::ReceiverStream::new(rx)).await });
        senders.push(tx);
    }
    // Connections: the other five of the eight, idle.
    let mut idle = Vec::new();
    for _ in 0..5 {
        idle.push(tokio::net::TcpStream::connect(&addr).await.unwrap());
    }
    // Frames pile up in every unread stream.
    for _ in 0..20 {
        for id in &ids {
            let r = pb::StepRequest { scene_id: id.clone(), amount: Some(pb::step_request::Amount::Seconds(0.05)) };
            c.step(r).await.unwrap();
        }
    }
    let rss = rss(pid);
    println!("RSS {:.0} MiB at every limit; budget {budget}", rss as f64 / 1048576.0);
    assert!(rss <= budget.heap(), "RSS {rss} bytes passes the memory budget's {} for the daemon's heap", budget.heap());
    drop((senders, idle, watches, unread));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn concurrent_creates_over_the_particle_budget_are_refused_before_they_seed() {
    // Room for one 640,000-particle scene; eight ask at once.
    let limits = "[limits]\nmax_particles_per_scene = 700000\nmax_particles = 700000\n";
    let (child, addr) = swpd(limits).await;
    let pid = child.0.id();
    let c = SimulationClient::new(channel(&addr).await);
    let square = "[domain]\nmin = [0.0, 0.0]\nmax = [16.0, 16.0]\n[solver]\nspacing = 0.02\n\
                  [[water]]\nrect = { min = [0.0, 0.0], max = [16.0, 16.0] }\ndepth = 0.3\n";
    let before = peak_rss(pid);
    let creates = (0..8).map(|_| {
        let mut c = c.clone();
        let r = pb::CreateSceneRequest {
            source: Some(pb::create_scene_request::Source::Toml(square.into())),
            start: pb::RunMode::LockStep as i32,
            ..Default::default()
        };
        tokio::spawn(async move { c.create_scene(r).await })
    });
    let mut created = 0;
    for create in creates.collect::<Vec<_>>() {
        match create.await.unwrap() {
            Ok(_) => created += 1,
            Err(e) => {
                assert_eq!(e.code(), Code::ResourceExhausted, "{e:?}");
                assert!(e.message().contains("limits.max_particles"), "{}", e.message());
            }
        }
    }
    assert_eq!(created, 1, "one scene fits the budget");
    // One scene of 640,000 particles costs about 55 MB (88 B a particle measured); seven more
    // seeding beside it before the budget refused them would have cost seven times that.
    let grown = peak_rss(pid).saturating_sub(before);
    println!("peak RSS grew {:.0} MiB for eight concurrent creates, one of which fits", grown as f64 / 1048576.0);
    assert!(grown < 3 * 640_000 * 128, "peak RSS grew {grown} bytes: refused creates seeded first");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_create_whose_caller_gives_up_stops_seeding_and_frees_its_slot() {
    // One slot, and room for a scene of 8 million particles: its seeding alone would hold
    // 8e6 × 24 B of particles, and its solver several times that.
    let limits = "[limits]\nmax_scenes = 1\nmax_particles_per_scene = 8100000\nmax_particles = 8100000\n";
    let (child, addr) = swpd(limits).await;
    let pid = child.0.id();
    let mut c = SimulationClient::new(channel(&addr).await);
    let huge = "[domain]\nmin = [0.0, 0.0]\nmax = [113.0, 113.0]\n[solver]\nspacing = 0.04\nmax_particles = 8100000\n\
                [[water]]\nrect = { min = [0.0, 0.0], max = [113.0, 113.0] }\ndepth = 0.3\n";
    let before = peak_rss(pid);
    let mut r = tonic::Request::new(pb::CreateSceneRequest {
        source: Some(pb::create_scene_request::Source::Toml(huge.into())),
        start: pb::RunMode::LockStep as i32,
        ..Default::default()
    });
    r.set_timeout(Duration::from_millis(30));
    let gone = c.create_scene(r).await.expect_err("the caller gave up after 30 ms");
    // tonic's client reports its own timeout as CANCELLED "Timeout expired".
    assert!(matches!(gone.code(), Code::Cancelled | Code::DeadlineExceeded), "{gone:?}");
    // The slot comes back once the seeding has stopped: a small create gets it.
    let mut created = None;
    for _ in 0..100 {
        let small = pb::CreateSceneRequest {
            source: Some(pb::create_scene_request::Source::Toml(POND.into())),
            ..Default::default()
        };
        match c.create_scene(small).await {
            Ok(r) => {
                created = Some(r.into_inner());
                break;
            }
            Err(e) if e.code() == Code::ResourceExhausted => tokio::time::sleep(Duration::from_millis(100)).await,
            Err(e) => panic!("{e:?}"),
        }
    }
    assert!(created.is_some(), "the abandoned create still held limits.max_scenes' one slot after 10 s");
    let grown = peak_rss(pid).saturating_sub(before);
    println!("peak RSS grew {:.0} MiB for a create abandoned after 30 ms", grown as f64 / 1048576.0);
    assert!(grown < 8_000_000 * 24, "peak RSS grew {grown} bytes: the abandoned create seeded every particle");
}

/// A daemon whose real time is a clock the test moves by hand.
async fn on_manual_clock(config: Config) -> (Daemon, Arc<ManualClock>, Arc<Registry>) {
    let clock = Arc::new(ManualClock::default());
    let registry = Arc::new(Registry::on(config, Device::Cpu, clock.clone()));
    (Daemon::serve(registry.clone()).await, clock, registry)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_real_time_scene_follows_its_clock_at_its_factor_and_stands_still_when_paused() {
    let (mut d, clock, _) = on_manual_clock(cpu_config()).await;
    let c = &mut d.client;
    let id = create(c, POND, pb::RunMode::RealTime).await;
    let stats = |c: &mut SimulationClient<Channel>| {
        let id = id.clone();
        let mut c = c.clone();
        async move { c.get_stats(pb::GetStatsRequest { scene_id: id }).await.unwrap().into_inner() }
    };
    // Two round trips through the worker's queue: each is a turn of its loop.
    stats(c).await;
    assert_eq!(stats(c).await.time, 0.0, "the clock stood still, and so did the scene");
    clock.advance(Duration::from_millis(200));
    let s = until_time(c, &id, 0.2).await;
    // Real time steps whole steps up to the target: it ends at most one step past it.
    assert!(s.time - 0.2 <= s.dt_max + 1e-9, "reached {} s for 0.2 s of clock", s.time);
    let factor = pb::ControlRequest { scene_id: id.clone(), mode: 0, real_time_factor: Some(2.0) };
    let t = c.control(factor).await.unwrap().into_inner().time;
    clock.advance(Duration::from_millis(100));
    let s = until_time(c, &id, t + 0.2).await;
    assert!(s.time - (t + 0.2) <= s.dt_max + 1e-9, "twice the clock's 0.1 s from {t} s reached {} s", s.time);
    let pause = pb::ControlRequest { scene_id: id.clone(), mode: pb::RunMode::Paused as i32, real_time_factor: None };
    let paused = c.control(pause).await.unwrap().into_inner().time;
    clock.advance(Duration::from_secs(5));
    stats(c).await;
    let s = stats(c).await;
    assert_eq!(s.time, paused, "a paused scene stands still");
    assert_eq!(s.lag_dropped, 0.0, "a scene that kept up gave nothing up");
    d.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_demo_boat_circles_the_pond_and_keeps_the_water_moving() {
    // Not published to shared memory: service names must be unique to this test.
    let shm = swp::shm::ShmSettings { enabled: false, ..Default::default() };
    let (mut d, clock, registry) = on_manual_clock(Config { demo: "pond-boat".into(), shm, ..cpu_config() }).await;
    let created = swp::service::demo::start(&registry).await.unwrap().expect("a demo scene");
    let c = &mut d.client;
    // Eight seconds: a boat going on at its preset's 1 m/s would have left the 4 m pond at 3.2 s.
    // The demo steers every 33 ms of wall time: a pause after each stretch lets it steer
    // once per stretch however slowly the machine steps, so the boat's path does not depend
    // on the machine's load.
    for k in 1..=40 {
        clock.advance(Duration::from_millis(200));
        until_time(c, &created.id, 0.2 * k as f64).await;
        tokio::time::sleep(Duration::from_millis(40)).await;
    }
    let info = c.get_scene(pb::GetSceneRequest { scene_id: created.id.clone() }).await.unwrap().into_inner();
    let pose = info.objects[0].pose.unwrap();
    let (p, u) = (pose.position.unwrap(), pose.velocity.unwrap());
    let r = (p.x - 2.0).hypot(p.y - 2.0);
    assert!((r - 1.2).abs() < 0.1, "the boat is {r} m from the pond's centre, not on its 1.2 m circle");
    assert!((u.x.hypot(u.y) - 1.0).abs() < 1e-6, "at its preset's speed");
    // The water beside the boat moves with it.
    let beside = [[p.x + 0.3 * (p.x - 2.0) / r, p.y + 0.3 * (p.y - 2.0) / r]];
    let s = &sample(c, &created.id, &beside).await[0];
    let speed = s.velocity.as_ref().map_or(0.0, |v| v.x.hypot(v.y));
    assert!(speed > 0.02, "the water 0.3 m outside the boat moves at {speed} m/s");
    d.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_failed_gpu_read_back_is_an_error_and_pauses_the_scene() {
    if common::gpu_context().is_none() {
        return;
    }
    // A device of its own: failures injected on it reach no other test.
    let ctx = GpuContext::new(AdapterChoice::Any).unwrap();
    let registry = Arc::new(Registry::on(cpu_config(), Device::Gpu(ctx.clone()), Arc::new(SystemClock)));
    let mut d = Daemon::serve(registry).await;
    let c = &mut d.client;
    let r = pb::CreateSceneRequest {
        source: Some(pb::create_scene_request::Source::Toml(POND.into())),
        backend: "gpu".into(),
        start: pb::RunMode::LockStep as i32,
        ..Default::default()
    };
    let created = c.create_scene(r).await.unwrap().into_inner();
    let id = created.scene_id;
    let failed = |e: tonic::Status| {
        assert_eq!(e.code(), Code::Internal, "{e:?}");
        assert!(e.message().contains("injected"), "{e:?}");
    };
    // Counters read the device: a failed read is an error, not a scene of no water.
    ctx.fail_readbacks(1);
    failed(c.get_stats(pb::GetStatsRequest { scene_id: id.clone() }).await.unwrap_err());
    let s = c.get_stats(pb::GetStatsRequest { scene_id: id.clone() }).await.unwrap().into_inner();
    assert_eq!(s.mode, pb::RunMode::Paused as i32, "the scene is paused");
    assert!(s.error.contains("injected"), "with the reason: {:?}", s.error);
    assert_eq!(s.particles, created.particles, "and its water as it was");
    // Spawning reads the live particles first: with that read failed nothing is added or reserved.
    ctx.fail_readbacks(1);
    let body = pb::WaterBody { shape: rect_shape([0.0, 0.0], [0.5, 0.5]), depth: 0.1, velocity: None, surface: None };
    let spawn = pb::SpawnWaterBodyRequest { scene_id: id.clone(), body: Some(body) };
    failed(c.spawn_water_body(spawn).await.unwrap_err());
    let listed = c.list_scenes(pb::ListScenesRequest {}).await.unwrap().into_inner().scenes;
    assert_eq!(listed[0].particles, created.particles, "no particles were reserved for the failed spawn");
    // Steps, samples and frames read back too.
    ctx.fail_readbacks(1);
    let one = pb::StepRequest { scene_id: id.clone(), amount: Some(pb::step_request::Amount::Steps(1)) };
    failed(c.step(one.clone()).await.unwrap_err());
    ctx.fail_readbacks(1);
    let points = vec![pb::Vec2 { x: 1.0, y: 0.5 }];
    failed(c.sample_heights(pb::SampleHeightsRequest { scene_id: id.clone(), points }).await.unwrap_err());
    // A stream's first frame is rastered at once; its read-back fails on the encoder thread:
    // the frame is not sent, the stream ends with the error.
    ctx.fail_readbacks(1);
    let mut frames =
        c.stream_height_field(stream_request(&id, pb::Codec::RawF32, 1.0, 0.0)).await.unwrap().into_inner();
    failed(frames.message().await.unwrap_err());
    let s = c.get_stats(pb::GetStatsRequest { scene_id: id.clone() }).await.unwrap().into_inner();
    assert!(s.frames_dropped >= 1, "the frame that could not be read counts as dropped");
    // The next step reports it: the Step took place, its reply is the device's failure.
    failed(c.step(one.clone()).await.unwrap_err());
    // With the device answering again, the scene runs on.
    c.step(one).await.unwrap();
    // An edit reads the device first: its failure pauses the scene too.
    let resume =
        pb::ControlRequest { scene_id: id.clone(), mode: pb::RunMode::LockStep as i32, real_time_factor: None };
    c.control(resume).await.unwrap();
    ctx.fail_readbacks(1);
    let object = pb::ObjectSpec { shape: rect_shape([0.8, 0.4], [1.0, 0.6]), ..Default::default() };
    failed(c.add_object(pb::AddObjectRequest { scene_id: id.clone(), spec: Some(object) }).await.unwrap_err());
    let s = c.get_stats(pb::GetStatsRequest { scene_id: id.clone() }).await.unwrap().into_inner();
    assert_eq!(s.mode, pb::RunMode::Paused as i32, "a failed edit pauses the scene");
    d.stop().await;
}

/// A GPU scene serves what a CPU scene does; its passes have times only with the config's
/// `pass_times` (timestamps between them), and an edit's new solver keeps the setting.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_gpu_scene_serves_the_same_api() {
    if common::gpu_context().is_none() {
        return;
    }
    for pass_times in [false, true] {
        gpu_scene_serves_the_same_api(pass_times).await;
    }
}

async fn gpu_scene_serves_the_same_api(pass_times: bool) {
    let mut d = Daemon::start(Config { pass_times, ..cpu_config() }).await;
    let c = &mut d.client;
    let r = pb::CreateSceneRequest {
        source: Some(pb::create_scene_request::Source::Toml(DAM.into())),
        backend: "gpu".into(),
        start: pb::RunMode::LockStep as i32,
        ..Default::default()
    };
    let created = c.create_scene(r).await.unwrap().into_inner();
    assert_eq!(created.backend, "gpu");
    let id = created.scene_id;
    let mut s = c.stream_height_field(stream_request(&id, pb::Codec::RawF32, 1000.0, 0.0)).await.unwrap().into_inner();
    s.message().await.unwrap().unwrap();
    step(c, &id, 10).await;
    let f = s.message().await.unwrap().unwrap();
    // The GPU agrees with the CPU to float32 tolerance (tests/gpu.rs); here: a sane field.
    let cpu = local_field(DAM, f.time, 0.05);
    let worst = decode(&f).iter().zip(&cpu).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(worst < 1e-3, "GPU frame within 1 mm of the CPU's field, worst {worst}");
    let height = |s: &pb::SceneStats| s.passes.iter().find(|p| p.name == "height").cloned().expect("height ran");
    let before = c.get_stats(pb::GetStatsRequest { scene_id: id.clone() }).await.unwrap().into_inner();
    let body = pb::WaterBody { shape: rect_shape([1.5, 0.0], [2.0, 0.4]), depth: 0.2, velocity: None, surface: None };
    c.spawn_water_body(pb::SpawnWaterBodyRequest { scene_id: id.clone(), body: Some(body) }).await.unwrap();
    step(c, &id, 2).await;
    let stats = c.get_stats(pb::GetStatsRequest { scene_id: id }).await.unwrap().into_inner();
    assert_eq!(stats.backend, "gpu", "an edit keeps the scene on its device");
    let (first, then) = (height(&before), height(&stats));
    assert!(then.runs > first.runs, "{first:?} then {then:?}");
    match (pass_times, common::gpu_context().is_some_and(|ctx| ctx.timestamps)) {
        // The raster's time is the host's recording and submission of it, always measured.
        (false, _) => assert!(
            stats.passes.iter().all(|p| p.seconds == 0.0 || p.name == "raster"),
            "untimed GPU passes have no times: {:?}",
            stats.passes
        ),
        (true, true) => assert!(
            first.seconds > 0.0 && then.seconds > first.seconds,
            "timed, and the edit's solver too: {first:?} then {then:?}"
        ),
        (true, false) => println!("the adapter has no timestamps: pass times not checked"),
    }
    d.stop().await;
}

#[test]
fn swpd_starts_prints_how_to_connect_and_stops_on_sigterm() {
    use std::io::{BufRead, BufReader};
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_swpd"))
        .args(["--listen", "127.0.0.1:0", "--demo", "", "--backend", "cpu"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let first = lines.next().unwrap().unwrap();
    assert!(first.contains("serving swp.v1.Simulation on 127.0.0.1:"), "{first}");
    let kill = std::process::Command::new("kill").args(["-TERM", &child.id().to_string()]).status().unwrap();
    assert!(kill.success());
    let status = child.wait().unwrap();
    assert!(status.success(), "a graceful shutdown exits 0, got {status}");
    let refused =
        std::process::Command::new(env!("CARGO_BIN_EXE_swpd")).args(["--listen", "0.0.0.0:0"]).output().unwrap();
    assert_eq!(refused.status.code(), Some(2), "an open address without a token is refused");
    assert!(String::from_utf8_lossy(&refused.stderr).contains("token"));
}

/// Logs a fleet can ship: with stderr not a terminal, no ANSI colour codes; with
/// `--log-format json` (the config's `log_format`), one JSON object per line.
#[test]
fn swpd_logs_plain_text_off_a_terminal_and_json_when_asked() {
    use std::io::{BufRead, BufReader, Read};
    for format in ["text", "json"] {
        let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_swpd"))
            .args(["--listen", "127.0.0.1:0", "--demo", "", "--backend", "cpu", "--log-format", format])
            .env_remove("RUST_LOG")
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
        let first = lines.next().unwrap().unwrap();
        assert!(first.contains("serving swp.v1.Simulation"), "{first}");
        std::thread::spawn(move || lines.for_each(drop));
        let kill = std::process::Command::new("kill").args(["-TERM", &child.id().to_string()]).status().unwrap();
        assert!(kill.success());
        let mut err = String::new();
        child.stderr.take().unwrap().read_to_string(&mut err).unwrap();
        assert!(child.wait().unwrap().success());
        assert!(!err.contains('\x1b'), "{format}: escape codes written to a pipe: {err:?}");
        assert!(err.contains("memory budget") && err.contains("shutting down"), "{format}: {err}");
        if format == "json" {
            for line in err.lines().filter(|l| !l.trim().is_empty()) {
                let v: serde_json::Value =
                    serde_json::from_str(line).unwrap_or_else(|e| panic!("a log line that is not JSON ({e}): {line}"));
                assert!(v["timestamp"].is_string() && v["level"].is_string() && v["message"].is_string(), "{line}");
            }
        }
    }
}

/// A pond over a bump: what the terrain tests create.
const HILL_POND: &str = r#"
[domain]
min = [0.0, 0.0]
max = [2.0, 1.0]
[solver]
spacing = 0.04
[[terrain.layer]]
bump = { center = [1.0, 0.5], radius = 0.3, height = 0.05 }
[[water]]
rect = { min = [0.0, 0.0], max = [2.0, 1.0] }
surface = 0.2
"#;

fn circle(x: f64, y: f64, r: f64) -> Option<pb::Shape> {
    Some(pb::Shape { kind: Some(Kind::Circle(pb::Circle { center: v(x, y), radius: r })) })
}

async fn volume(c: &mut SimulationClient<Channel>, id: &str) -> f64 {
    c.get_stats(pb::GetStatsRequest { scene_id: id.into() }).await.unwrap().into_inner().volume
}

/// Terrain over gRPC: samples carry the bed and the surface; a stream of the surface is the
/// depth stream plus the bed; SetTerrain and EditTerrain change the bed between steps and keep
/// every particle's volume; a scene created from a message takes its terrain there.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn terrain_is_sampled_streamed_replaced_and_edited_without_losing_water() {
    let mut d = Daemon::cpu().await;
    let c = &mut d.client;
    let id = create(c, HILL_POND, pb::RunMode::LockStep).await;
    let s = sample(c, &id, &[[1.0, 0.5], [0.2, 0.2]]).await;
    assert!((s[0].bed - 0.05).abs() < 1e-6 && s[1].bed == 0.0, "the bump's top and the flat: {s:?}");
    for p in &s {
        assert!((p.surface - (p.height + p.bed)).abs() < 1e-6);
        assert!((p.surface - 0.2).abs() < 0.01, "filled to the surface: {p:?}");
    }

    // One stream of depths, one of the surface: they differ by the bed at each cell.
    let mut depth =
        c.stream_height_field(stream_request(&id, pb::Codec::RawF32, 10.0, 0.0)).await.unwrap().into_inner();
    let surface = pb::StreamHeightFieldRequest {
        height: pb::HeightKind::Surface as i32,
        ..stream_request(&id, pb::Codec::RawF32, 10.0, 0.0)
    };
    let mut surface = c.stream_height_field(surface).await.unwrap().into_inner();
    step(c, &id, 5).await;
    let (fd, fs) = (depth.message().await.unwrap().unwrap(), surface.message().await.unwrap().unwrap());
    assert_eq!((fd.time, fd.nx, fd.ny), (fs.time, fs.nx, fs.ny));
    let (hd, hs) = (decode(&fd), decode(&fs));
    let bed = swp::scene::Scene::from_toml(HILL_POND).unwrap().bed().unwrap();
    for (k, (h, s)) in hd.iter().zip(&hs).enumerate() {
        let (i, j) = (k % fd.nx as usize, k / fd.nx as usize);
        let p = glam::Vec2::new((i as f32 + 0.5) * fd.cell as f32, (j as f32 + 0.5) * fd.cell as f32);
        assert!((s - h - bed.elevation(p)).abs() < 1e-6, "cell {k}: surface {s}, depth {h}");
    }
    drop((depth, surface));

    // SetTerrain: a heightmap of 0.1 m cells tilted up along x, b = 0.05 x, no layers.
    let v0 = volume(c, &id).await;
    let elevations = (0..11).flat_map(|_| (0..21).map(|i| 0.005 * i as f32)).collect();
    let map = pb::Heightmap { nx: 21, ny: 11, elevations, ..Default::default() };
    let r = pb::SetTerrainRequest { scene_id: id.clone(), heightmap: Some(map), layers: vec![] };
    let set = c.set_terrain(r).await.unwrap().into_inner();
    assert_eq!(set.cells, 21 * 11);
    let s = sample(c, &id, &[[1.0, 0.5], [2.0, 0.5]]).await;
    assert!((s[0].bed - 0.05).abs() < 1e-6 && (s[1].bed - 0.1).abs() < 1e-6, "{s:?}");
    assert_eq!(volume(c, &id).await, v0, "no water lost to the new ground");
    step(c, &id, 10).await;
    assert!((volume(c, &id).await - v0).abs() < 1e-9 * v0);

    // EditTerrain: a dam raised across the pond (under water: the columns stand on it), a crater
    // dug, a level set; each keeps the water.
    let edit = |shape, edit: pb::TerrainEdit, amount| pb::EditTerrainRequest {
        scene_id: id.clone(),
        shape,
        edit: edit as i32,
        amount,
        cell: 0.0,
    };
    let dam = rect_shape([0.9, 0.0], [1.1, 1.0]);
    c.edit_terrain(edit(dam, pb::TerrainEdit::Raise, 0.3)).await.unwrap();
    let s = sample(c, &id, &[[1.0, 0.5]]).await[0];
    assert!((s.bed - 0.35).abs() < 1e-6, "raised by 0.3: {s:?}");
    assert_eq!(volume(c, &id).await, v0, "the water on the dam is kept");
    c.edit_terrain(edit(circle(0.5, 0.5, 0.2), pb::TerrainEdit::Lower, 0.1)).await.unwrap();
    c.edit_terrain(edit(circle(1.5, 0.5, 0.2), pb::TerrainEdit::Set, -0.2)).await.unwrap();
    let s = sample(c, &id, &[[0.5, 0.5], [1.5, 0.5]]).await;
    assert!((s[0].bed - (0.025 - 0.1)).abs() < 1e-6 && (s[1].bed + 0.2).abs() < 1e-6, "{s:?}");
    // A shape between the map's cell centres would change nothing: it is refused.
    let e = c.edit_terrain(edit(circle(0.55, 0.55, 0.01), pb::TerrainEdit::Raise, 0.1)).await.unwrap_err();
    assert!(e.code() == Code::InvalidArgument && e.message().contains("shape"), "{}", e.message());
    step(c, &id, 20).await;
    assert!((volume(c, &id).await - v0).abs() < 1e-9 * v0, "the water flows over the new ground, none lost");

    // A scene without a heightmap gets one over its domain at the cell asked for.
    let flat = create(c, POND, pb::RunMode::LockStep).await;
    let crater = pb::EditTerrainRequest {
        scene_id: flat.clone(),
        cell: 0.1,
        ..edit(circle(1.0, 0.5, 0.25), pb::TerrainEdit::Lower, 0.1)
    };
    let e = c.edit_terrain(crater).await.unwrap().into_inner();
    assert_eq!(e.cells, 21 * 11, "0.1 m cells over 2 × 1 m, a centre on each corner");
    assert!((sample(c, &flat, &[[1.0, 0.5]]).await[0].bed + 0.1).abs() < 1e-6);

    // CreateScene from a message with its terrain.
    let spec = pb::SceneSpec {
        domain: Some(pb::Domain { min: v(0.0, 0.0), max: v(2.0, 1.0), ..Default::default() }),
        water: vec![pb::WaterBody {
            shape: rect_shape([0.0, 0.0], [2.0, 1.0]),
            depth: 0.0,
            velocity: None,
            surface: Some(pb::SurfacePlane { elevation: 0.2, slope: None, origin: None }),
        }],
        terrain: vec![pb::TerrainLayer {
            kind: Some(pb::terrain_layer::Kind::Paraboloid(pb::ParaboloidLayer {
                center: v(1.0, 0.5),
                radius: 1.0,
                depth: 0.1,
            })),
        }],
        ..Default::default()
    };
    let r = pb::CreateSceneRequest { source: Some(pb::create_scene_request::Source::Spec(spec)), ..Default::default() };
    let bowl = c.create_scene(r).await.unwrap().into_inner().scene_id;
    let s = sample(c, &bowl, &[[1.0, 0.5]]).await[0];
    assert!((s.bed + 0.1).abs() < 1e-6 && (s.surface - 0.2).abs() < 0.01, "{s:?}");
}

/// Bad terrain requests get INVALID_ARGUMENT naming the field, maps over
/// `limits.max_terrain_cells` RESOURCE_EXHAUSTED (before they are decoded), and the scene
/// runs on as it was.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_terrain_requests_name_the_field_and_big_maps_are_refused_before_decoding() {
    let limits = Limits { max_terrain_cells: 100, ..Limits::default() };
    let mut d = Daemon::start(Config { limits, ..cpu_config() }).await;
    let c = &mut d.client;
    let id = create(c, HILL_POND, pb::RunMode::LockStep).await;
    let set = |heightmap, layers| pb::SetTerrainRequest { scene_id: id.clone(), heightmap, layers };
    let bump = |radius: f64| pb::TerrainLayer {
        kind: Some(pb::terrain_layer::Kind::Bump(pb::BumpLayer { center: v(1.0, 0.5), radius, height: 0.1 })),
    };
    let grid = |nx, ny, elevations: Vec<f32>| Some(pb::Heightmap { nx, ny, elevations, ..Default::default() });
    let check = |r: Result<tonic::Response<pb::SetTerrainResponse>, tonic::Status>, code: Code, names: &str| {
        let e = r.expect_err(names);
        assert_eq!(e.code(), code, "{}", e.message());
        assert!(e.message().contains(names), "the message names {names:?}: {}", e.message());
    };
    check(c.set_terrain(set(None, vec![bump(-1.0)])).await, Code::InvalidArgument, "layers[0].bump.radius");
    check(c.set_terrain(set(grid(2, 2, vec![0.0; 3]), vec![])).await, Code::InvalidArgument, "heightmap.elevations");
    check(
        c.set_terrain(set(grid(2, 2, vec![0.0, f32::NAN, 0.0, 0.0]), vec![])).await,
        Code::InvalidArgument,
        "heightmap.elevations",
    );
    check(c.set_terrain(set(grid(11, 10, vec![0.0; 110]), vec![])).await, Code::ResourceExhausted, "max_terrain_cells");
    // A PNG that declares 65536 × 65536 pixels in 33 bytes: refused from its header.
    let bomb = b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR\0\x01\0\0\0\x01\0\0\x10\0\0\0\0\0\0\0\0".to_vec();
    let file = Some(pb::Heightmap { file: bomb, ..Default::default() });
    check(c.set_terrain(set(file, vec![])).await, Code::ResourceExhausted, "heightmap.file");
    let junk = Some(pb::Heightmap { file: b"junk".to_vec(), ..Default::default() });
    check(c.set_terrain(set(junk, vec![])).await, Code::InvalidArgument, "heightmap.file");

    let edit = |edit: i32, amount: f64, cell: f64, shape| pb::EditTerrainRequest {
        scene_id: id.clone(),
        shape,
        edit,
        amount,
        cell,
    };
    let check = |r: Result<tonic::Response<pb::EditTerrainResponse>, tonic::Status>, code: Code, names: &str| {
        let e = r.expect_err(names);
        assert_eq!(e.code(), code, "{}", e.message());
        assert!(e.message().contains(names), "the message names {names:?}: {}", e.message());
    };
    let raise = pb::TerrainEdit::Raise as i32;
    check(c.edit_terrain(edit(0, 0.1, 0.0, circle(1.0, 0.5, 0.2))).await, Code::InvalidArgument, "edit");
    check(c.edit_terrain(edit(raise, f64::NAN, 0.0, circle(1.0, 0.5, 0.2))).await, Code::InvalidArgument, "amount");
    check(c.edit_terrain(edit(raise, 0.1, -1.0, circle(1.0, 0.5, 0.2))).await, Code::InvalidArgument, "cell");
    check(c.edit_terrain(edit(raise, 0.1, 0.0, None)).await, Code::InvalidArgument, "shape");
    // The scene has no heightmap: one at the spacing (0.04 m) would be 51 × 26 cells.
    check(c.edit_terrain(edit(raise, 0.1, 0.0, circle(1.0, 0.5, 0.2))).await, Code::ResourceExhausted, "cell");
    assert!(c.edit_terrain(edit(raise, 0.1, 0.25, circle(1.0, 0.5, 0.2))).await.is_ok(), "9 × 5 cells fit");
    // Nothing refused changed the scene: it steps on.
    step(c, &id, 3).await;
}

/// A dam break with a free box in it, and terrain raised under it by an edit: everything a
/// snapshot holds.
const SNAPSHOT_SCENE: &str = r#"
[domain]
min = [0.0, 0.0]
max = [2.0, 0.6]
boundary_x = "open"
[solver]
spacing = 0.04
[[water]]
rect = { min = [0.0, 0.0], max = [0.8, 0.6] }
depth = 0.3
[[object]]
box = { center = [1.2, 0.3], size = [0.2, 0.2] }
dynamic = true
mass = 4.0
"#;

async fn save(c: &mut SimulationClient<Channel>, id: &str) -> pb::SaveSceneResponse {
    c.save_scene(pb::SaveSceneRequest { scene_id: id.into() }).await.unwrap().into_inner()
}

async fn restore(c: &mut SimulationClient<Channel>, bytes: Vec<u8>) -> Result<String, tonic::Status> {
    let r = pb::CreateSceneRequest {
        source: Some(pb::create_scene_request::Source::Snapshot(bytes)),
        ..Default::default()
    };
    Ok(c.create_scene(r).await?.into_inner().scene_id)
}

/// What two scenes are compared by: heights and velocities at points across the domain, the
/// objects' poses, the time, the step count and the first frame of a height-field stream.
async fn fingerprint(c: &mut SimulationClient<Channel>, id: &str) -> (Vec<u64>, Vec<u64>, u64, Vec<u8>) {
    let points: Vec<[f64; 2]> = (0..40).map(|k| [0.05 * k as f64 + 0.01, 0.13 + 0.01 * (k % 30) as f64]).collect();
    let mut bits: Vec<u64> = Vec::new();
    for s in sample(c, id, &points).await {
        bits.push(s.height.to_bits());
        bits.extend(s.velocity.map(|v| [v.x.to_bits(), v.y.to_bits()]).into_iter().flatten());
    }
    let info = c.get_scene(pb::GetSceneRequest { scene_id: id.into() }).await.unwrap().into_inner();
    let mut poses: Vec<u64> = vec![info.summary.unwrap().time.to_bits()];
    for o in &info.objects {
        let p = o.pose.unwrap();
        poses.extend([p.position.unwrap().x, p.position.unwrap().y, p.angle, p.velocity.unwrap().x].map(f64::to_bits));
    }
    let stats = c.get_stats(pb::GetStatsRequest { scene_id: id.into() }).await.unwrap().into_inner();
    let mut s = c.stream_height_field(stream_request(id, pb::Codec::RawF32, 10.0, 0.0)).await.unwrap().into_inner();
    let frame = s.message().await.unwrap().unwrap().data.to_vec();
    (bits, poses, stats.steps, frame)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_saved_scene_created_again_takes_the_same_steps_bit_for_bit() {
    let mut d = Daemon::cpu().await;
    let c = &mut d.client;
    let r = pb::CreateSceneRequest {
        source: Some(pb::create_scene_request::Source::Toml(SNAPSHOT_SCENE.into())),
        start: pb::RunMode::LockStep as i32,
        name: "harbour".into(),
        ..Default::default()
    };
    let id = c.create_scene(r).await.unwrap().into_inner().scene_id;
    let raise = pb::EditTerrainRequest {
        scene_id: id.clone(),
        shape: circle(1.6, 0.3, 0.2),
        edit: pb::TerrainEdit::Raise as i32,
        amount: 0.05,
        cell: 0.1,
    };
    c.edit_terrain(raise).await.unwrap();
    let seconds = |s: f64| pb::step_request::Amount::Seconds(s);
    c.step(pb::StepRequest { scene_id: id.clone(), amount: Some(seconds(0.013)) }).await.unwrap();
    // Moved onto the water just before the save: the saved scene and its copy both go on from
    // the state after the move.
    let pose = pb::ObjectPose { position: v(1.15, 0.32), angle: 0.2, velocity: v(0.3, 0.0), angular_velocity: 0.5 };
    c.move_object(pb::MoveObjectRequest { scene_id: id.clone(), object_id: 2, pose: Some(pose) }).await.unwrap();
    let saved = save(c, &id).await;
    assert!(
        saved.particles > 100 && (saved.time - 0.013).abs() < 1e-6,
        "{} particles at {}",
        saved.particles,
        saved.time
    );
    let copy = restore(c, saved.snapshot.clone()).await.unwrap();
    assert_ne!(copy, id);
    let list = c.list_scenes(pb::ListScenesRequest {}).await.unwrap().into_inner().scenes;
    let summary = list.iter().find(|s| s.scene_id == copy).unwrap();
    assert_eq!((summary.name.as_str(), summary.mode), ("harbour", pb::RunMode::LockStep as i32), "name and mode kept");
    assert_eq!(summary.time, saved.time);
    // Both go on to the same Step targets (the copy keeps the saved Step grid) and stay equal.
    for k in 0..3 {
        for scene in [&id, &copy] {
            c.step(pb::StepRequest { scene_id: scene.clone(), amount: Some(seconds(0.02)) }).await.unwrap();
        }
        let (a, b) = (fingerprint(c, &id).await, fingerprint(c, &copy).await);
        assert!(a == b, "after {} more Steps the copy differs from the saved scene", k + 1);
    }
    // The copy saves what the original saves.
    assert_eq!(save(c, &id).await.snapshot, save(c, &copy).await.snapshot);

    // Damaged snapshots are refused with what is wrong, and the daemon serves on.
    let bytes = saved.snapshot;
    let mut flipped = bytes.clone();
    let middle = flipped.len() / 2;
    flipped[middle] ^= 1;
    let mut newer = bytes.clone();
    newer[8] = 9;
    for (bad, code, says) in [
        (bytes[..bytes.len() - 7].to_vec(), Code::InvalidArgument, "corrupt or truncated"),
        (flipped, Code::InvalidArgument, "corrupt or truncated"),
        (b"not a snapshot".to_vec(), Code::InvalidArgument, "not a swp snapshot"),
        (newer, Code::FailedPrecondition, "version 9 is newer"),
    ] {
        let e = restore(c, bad).await.unwrap_err();
        assert_eq!(e.code(), code, "{}", e.message());
        assert!(e.message().starts_with("snapshot: ") && e.message().contains(says), "{}", e.message());
    }
    let e = c.save_scene(pb::SaveSceneRequest { scene_id: "scene-99".into() }).await.unwrap_err();
    assert_eq!(e.code(), Code::NotFound);
    assert_eq!(c.list_scenes(pb::ListScenesRequest {}).await.unwrap().into_inner().scenes.len(), 2);
    d.stop().await;
}

/// A snapshot of more particles than this daemon lets a scene hold is refused, naming the limit.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_snapshot_past_the_particle_limit_is_refused() {
    let mut big = Daemon::cpu().await;
    let id = create(&mut big.client, SNAPSHOT_SCENE, pb::RunMode::Paused).await;
    let saved = save(&mut big.client, &id).await;
    big.stop().await;
    let limits = Limits { max_particles_per_scene: saved.particles - 1, ..Limits::default() };
    let mut small = Daemon::start(Config { limits, ..cpu_config() }).await;
    let e = restore(&mut small.client, saved.snapshot).await.unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted, "{}", e.message());
    assert!(e.message().contains("limits.max_particles_per_scene"), "{}", e.message());
    small.stop().await;
}

/// Sends SIGTERM to a `swpd` and waits for it to exit with success.
async fn terminate(child: Reaped) {
    let pid = child.0.id().to_string();
    assert!(std::process::Command::new("kill").args(["-TERM", &pid]).status().unwrap().success());
    let mut child = child;
    let status = tokio::task::spawn_blocking(move || child.0.wait().unwrap()).await.unwrap();
    assert!(status.success(), "{status}");
}

/// Autosave and restore across restarts of the real daemon: each scene is written to
/// `[snapshots] dir` every `every_seconds` and again at SIGTERM; a new daemon restores them
/// under their own ids and run modes with the water as it was, refuses a damaged file by
/// renaming it aside, gives new scenes ids past the restored ones, and DeleteScene removes a
/// scene's file.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn autosaved_scenes_come_back_after_a_restart_and_a_damaged_file_is_put_aside() {
    let dir = tempfile::tempdir().unwrap();
    let config = |every: f64| format!("[snapshots]\ndir = {:?}\nevery_seconds = {every}\nrestore = true\n", dir.path());
    let file = |name: &str| dir.path().join(name);
    // Saved while it runs, every 0.2 s.
    let (child, addr) = swpd(&config(0.2)).await;
    let mut c = SimulationClient::new(channel(&addr).await);
    let id = create(&mut c, SNAPSHOT_SCENE, pb::RunMode::LockStep).await;
    step(&mut c, &id, 20).await;
    let path = file(&format!("{id}.swpsnap"));
    let wait = async {
        while !path.exists() {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    };
    tokio::time::timeout(Duration::from_secs(20), wait).await.expect("the scene is autosaved while it runs");
    terminate(child).await;
    // Saved at SIGTERM: no periodic save in an hour, and the steps after the restore are there.
    let (child, addr) = swpd(&config(3600.0)).await;
    let mut c = SimulationClient::new(channel(&addr).await);
    assert_eq!(total_steps(&mut c, &id).await, 20, "the restored scene has its steps");
    step(&mut c, &id, 5).await;
    let before = fingerprint(&mut c, &id).await;
    terminate(child).await;
    std::fs::write(file("scene-7.swpsnap"), b"SWPSNAP\0 cut short").unwrap();
    let (_child, addr) = swpd(&config(3600.0)).await;
    let mut c = SimulationClient::new(channel(&addr).await);
    let scenes = c.list_scenes(pb::ListScenesRequest {}).await.unwrap().into_inner().scenes;
    assert_eq!(scenes.iter().map(|s| s.scene_id.as_str()).collect::<Vec<_>>(), vec![id.as_str()], "{scenes:?}");
    assert_eq!(scenes[0].mode, pb::RunMode::LockStep as i32);
    let after = fingerprint(&mut c, &id).await;
    assert!(before == after, "the restored scene is not the one that was stopped");
    assert!(
        file("scene-7.swpsnap.refused").exists() && !file("scene-7.swpsnap").exists(),
        "the damaged file is put aside"
    );
    let fresh = create(&mut c, POND, pb::RunMode::Paused).await;
    assert_ne!(fresh, id, "a new scene's id is past the restored ones");
    c.delete_scene(pb::DeleteSceneRequest { scene_id: id.clone() }).await.unwrap();
    assert!(!path.exists(), "a deleted scene's snapshot is removed");
}

/// `GET path` over HTTP/1.0 to `addr`: the status code and the body.
fn http_get(addr: std::net::SocketAddr, path: &str) -> (u16, String) {
    use std::io::{Read, Write};
    let mut s = std::net::TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    write!(s, "GET {path} HTTP/1.0\r\nHost: {addr}\r\n\r\n").unwrap();
    let mut reply = String::new();
    s.read_to_string(&mut reply).unwrap();
    let status = reply.split_whitespace().nth(1).and_then(|c| c.parse().ok()).unwrap_or(0);
    let body = reply.split_once("\r\n\r\n").map(|(_, b)| b.to_string()).unwrap_or_default();
    (status, body)
}

/// The value of `series` (a line's name and labels, as the text format writes them) in
/// metrics text.
fn metric(text: &str, series: &str) -> Option<f64> {
    text.lines().find_map(|l| l.strip_prefix(series)?.strip_prefix(' ')?.split_whitespace().next()?.parse().ok())
}

/// The metrics port: per-scene series for live scenes only (a deleted scene's are gone), and
/// each RPC's calls by status code with a duration histogram; any other path is 404.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn metrics_count_each_scene_and_each_rpc_and_forget_deleted_scenes() {
    let config = Config { metrics_listen: Some("127.0.0.1:0".parse().unwrap()), ..cpu_config() };
    let mut d = Daemon::start(config).await;
    let addr = d.server.metrics_addr.expect("a metrics port");
    let c = &mut d.client;
    let id = create(c, POND, pb::RunMode::LockStep).await;
    step(c, &id, 7).await;
    let _ = c.get_stats(pb::GetStatsRequest { scene_id: "scene-404".into() }).await.unwrap_err();
    let text = tokio::task::spawn_blocking(move || http_get(addr, "/metrics")).await.unwrap();
    assert_eq!(text.0, 200);
    let text = text.1;
    let scene = format!("{{scene=\"{id}\"}}");
    assert_eq!(metric(&text, &format!("swpd_scene_steps_total{scene}")), Some(7.0), "{text}");
    assert_eq!(metric(&text, &format!("swpd_scene_particles{scene}")), Some(1250.0), "{text}");
    assert_eq!(metric(&text, "swpd_scenes"), Some(1.0));
    assert!(metric(&text, &format!("swpd_scene_pass_seconds_total{{scene=\"{id}\",pass=\"height\"}}")).unwrap() > 0.0);
    assert_eq!(metric(&text, "swpd_rpc_responses_total{method=\"Step\",code=\"Ok\"}"), Some(1.0), "{text}");
    assert_eq!(metric(&text, "swpd_rpc_responses_total{method=\"GetStats\",code=\"NotFound\"}"), Some(1.0));
    assert_eq!(metric(&text, "swpd_rpc_duration_seconds_count{method=\"CreateScene\"}"), Some(1.0));
    c.delete_scene(pb::DeleteSceneRequest { scene_id: id.clone() }).await.unwrap();
    // A scrape within a second of the last gets the same text: past it, the scene is gone.
    let again = tokio::task::spawn_blocking(move || http_get(addr, "/metrics").1).await.unwrap();
    assert!(again.contains(&id), "a scrape within a second is served the last one's text");
    tokio::time::sleep(Duration::from_millis(1100)).await;
    let (after, missing) =
        tokio::task::spawn_blocking(move || (http_get(addr, "/metrics").1, http_get(addr, "/nope"))).await.unwrap();
    assert!(!after.contains(&id), "a deleted scene's series are gone:\n{after}");
    assert_eq!(metric(&after, "swpd_scenes"), Some(0.0));
    assert_eq!(missing.0, 404);
    d.stop().await;
}

/// A real Prometheus (Debian's `prometheus`) scrapes the daemon's metrics port, and its HTTP API
/// answers a query of one scene's step count with the daemon's. CI installs it and sets
/// SWP_REQUIRE_PROMETHEUS=1; elsewhere the test says it skipped when there is none.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_real_prometheus_scrapes_the_metrics_port() {
    let Ok(version) = std::process::Command::new("prometheus").arg("--version").output() else {
        assert!(
            !common::required("SWP_REQUIRE_PROMETHEUS"),
            "SWP_REQUIRE_PROMETHEUS=1 but `prometheus` is not installed"
        );
        eprintln!("skipping the Prometheus scrape: `prometheus` not found (apt-get install prometheus)");
        return;
    };
    assert!(version.status.success());
    let config = Config { metrics_listen: Some("127.0.0.1:0".parse().unwrap()), ..cpu_config() };
    let mut d = Daemon::start(config).await;
    let target = d.server.metrics_addr.unwrap();
    let id = create(&mut d.client, POND, pb::RunMode::LockStep).await;
    step(&mut d.client, &id, 11).await;
    let dir = tempfile::tempdir().unwrap();
    let yml = dir.path().join("prometheus.yml");
    std::fs::write(
        &yml,
        format!("global:\n  scrape_interval: 1s\nscrape_configs:\n  - job_name: swpd\n    static_configs:\n      - targets: ['{target}']\n"),
    )
    .unwrap();
    let web = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap();
    let child = std::process::Command::new("prometheus")
        .arg(format!("--config.file={}", yml.display()))
        .arg(format!("--storage.tsdb.path={}", dir.path().join("data").display()))
        .arg(format!("--web.listen-address={web}"))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let _prometheus = Reaped(child);
    let query = format!("/api/v1/query?query=swpd_scene_steps_total%7Bscene%3D%22{id}%22%7D");
    let answer = tokio::task::spawn_blocking(move || {
        let until = std::time::Instant::now() + Duration::from_secs(60);
        while std::time::Instant::now() < until {
            if let Ok(s) = std::net::TcpStream::connect(web) {
                drop(s);
                let (status, body) = http_get(web, &query);
                if status == 200 && body.contains("\"result\":[{") {
                    return Some(body);
                }
            }
            std::thread::sleep(Duration::from_millis(250));
        }
        None
    })
    .await
    .unwrap()
    .expect("Prometheus scraped the daemon within a minute");
    let reply: serde_json::Value = serde_json::from_str(&answer).unwrap();
    let sample = &reply["data"]["result"][0];
    assert_eq!(sample["metric"]["job"], "swpd", "{answer}");
    assert_eq!(sample["value"][1], "11", "the step count Prometheus stored: {answer}");
    d.stop().await;
}

/// Draining (what SIGTERM starts): new scenes are refused with UNAVAILABLE and a Step in
/// progress stops with ABORTED at its next step, keeping what it simulated.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_draining_daemon_refuses_new_scenes_and_stops_steps() {
    let config = Config { limits: Limits { max_step_seconds: 600.0, ..Limits::default() }, ..cpu_config() };
    let registry = Arc::new(Registry::new(config).unwrap());
    let mut d = Daemon::serve(registry.clone()).await;
    let id = create(&mut d.client, LONG_DAM, pb::RunMode::LockStep).await;
    let mut stepper = d.client.clone();
    let request = million_steps(&id);
    let stepping = tokio::spawn(async move { stepper.step(request).await });
    tokio::time::sleep(Duration::from_millis(200)).await;
    registry.drain();
    let e =
        tokio::time::timeout(Duration::from_secs(20), stepping).await.expect("the Step stops").unwrap().unwrap_err();
    assert_eq!(e.code(), Code::Aborted, "{e:?}");
    assert!(total_steps(&mut d.client, &id).await > 0, "the Step kept what it simulated");
    let r = pb::CreateSceneRequest {
        source: Some(pb::create_scene_request::Source::Toml(POND.into())),
        ..Default::default()
    };
    let e = d.client.create_scene(r).await.unwrap_err();
    assert_eq!(e.code(), Code::Unavailable, "{e:?}");
    assert!(e.message().contains("shutting down"), "{}", e.message());
    d.stop().await;
}

/// At shutdown a watcher of the daemon's health sees NOT_SERVING (an orchestrator watching it
/// stops routing), and a height-field stream ends with UNAVAILABLE saying why.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_turns_health_off_first_and_ends_streams_with_unavailable() {
    use tonic_health::pb::{health_client::HealthClient, HealthCheckRequest};
    use tonic_health::ServingStatus;
    let mut d = Daemon::cpu().await;
    let id = create(&mut d.client, POND, pb::RunMode::RealTime).await;
    let mut stream =
        d.client.stream_height_field(stream_request(&id, pb::Codec::Swpz, 10.0, 1e-3)).await.unwrap().into_inner();
    stream.message().await.unwrap().expect("the first frame");
    let mut health = HealthClient::new(d.channel.clone());
    let mut watch = health.watch(HealthCheckRequest { service: String::new() }).await.unwrap().into_inner();
    assert_eq!(watch.message().await.unwrap().unwrap().status, ServingStatus::Serving as i32);
    let stopping = tokio::spawn(d.stop());
    let next = tokio::time::timeout(Duration::from_secs(10), watch.message()).await.expect("a status at shutdown");
    assert_eq!(next.unwrap().unwrap().status, ServingStatus::NotServing as i32, "health turns NOT_SERVING");
    let ended = async {
        loop {
            match stream.message().await {
                Ok(Some(_)) => continue,
                other => return other,
            }
        }
    };
    let e = tokio::time::timeout(Duration::from_secs(20), ended).await.expect("the stream ends").unwrap_err();
    assert_eq!(e.code(), Code::Unavailable, "{e:?}");
    assert!(e.message().contains("shutting down"), "{}", e.message());
    stopping.await.unwrap();
}

/// Each scene has a health service named by its id: SERVING while it runs, NOT_SERVING once it
/// paused itself on a failure, NOT_FOUND once deleted.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn each_scene_has_its_own_health_service() {
    use tonic_health::pb::{health_client::HealthClient, HealthCheckRequest};
    use tonic_health::ServingStatus;
    let mut d = Daemon::cpu().await;
    let mut health = HealthClient::new(d.channel.clone());
    // A fixed step far too large for 1 m of water: real time refuses it and pauses the scene.
    let unstable = format!(
        "{}\n",
        POND.replace("spacing = 0.04", "spacing = 0.04\ndt = 0.5").replace("depth = 0.2", "depth = 1.0")
    );
    let (good, bad) = (
        create(&mut d.client, POND, pb::RunMode::Paused).await,
        create(&mut d.client, &unstable, pb::RunMode::RealTime).await,
    );
    let status_of = |id: String| {
        let mut health = health.clone();
        async move {
            let until = std::time::Instant::now() + Duration::from_secs(10);
            loop {
                let r = health.check(HealthCheckRequest { service: id.clone() }).await;
                let now = r.map(|r| r.into_inner().status).map_err(|e| e.code());
                if std::time::Instant::now() > until || now != Err(Code::NotFound) {
                    return now;
                }
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
        }
    };
    assert_eq!(status_of(good.clone()).await, Ok(ServingStatus::Serving as i32));
    let wait_failed = async {
        loop {
            let now = status_of(bad.clone()).await;
            if now == Ok(ServingStatus::NotServing as i32) {
                return;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    };
    tokio::time::timeout(Duration::from_secs(10), wait_failed).await.expect("the failed scene is NOT_SERVING");
    d.client.delete_scene(pb::DeleteSceneRequest { scene_id: good.clone() }).await.unwrap();
    let gone = async {
        loop {
            let r = health.check(HealthCheckRequest { service: good.clone() }).await;
            if r.as_ref().is_err_and(|e| e.code() == Code::NotFound) {
                return;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    };
    tokio::time::timeout(Duration::from_secs(10), gone).await.expect("a deleted scene's health is gone");
    d.stop().await;
}
