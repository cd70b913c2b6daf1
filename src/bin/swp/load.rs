//! `swp bench load`: one scene stepping flat out in a daemon on loopback, its step rate alone
//! and then under streams and MoveObject calls, with the latency of the frames.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context;
use serde::Serialize;
use swp::service::proto::simulation_client::SimulationClient;
use swp::service::proto::{self as pb};
use swp::service::{BackendSetting, Background, Config, Limits};
use swp::shm::unix_micros;
use tonic::transport::Channel;

/// What the load benchmark asks of the daemon.
#[derive(Debug, Clone, Copy)]
pub struct Load {
    /// Height-field streams.
    pub streams: usize,
    /// Frames per wall second each stream asks for.
    pub stream_rate: f64,
    /// MoveObject calls per second.
    pub moves: f64,
    /// Seconds of each phase.
    pub seconds: f64,
}

/// Latency percentiles, ms.
#[derive(Debug, Clone, Serialize)]
pub struct Latency {
    /// Median.
    pub p50: f64,
    /// 90th percentile.
    pub p90: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
}

impl Latency {
    /// The percentiles of `samples`, ms (NaN for none).
    pub fn of(mut samples: Vec<f64>) -> Latency {
        samples.sort_by(f64::total_cmp);
        let pick = |q: f64| match samples.len() {
            0 => f64::NAN,
            n => samples[((n - 1) as f64 * q).round() as usize],
        };
        Latency { p50: pick(0.5), p90: pick(0.9), p99: pick(0.99), max: pick(1.0) }
    }
}

/// What `swp bench load --json` prints.
#[derive(Debug, Clone, Serialize)]
pub struct LoadReport {
    /// Water particles of the scene (the `pond-boat` preset).
    pub particles: u64,
    /// Seconds per phase.
    pub seconds: f64,
    /// Steps per wall second without load.
    pub idle_steps_per_s: f64,
    /// Steps per wall second under load.
    pub loaded_steps_per_s: f64,
    /// `1 − loaded / idle`.
    pub load_cost: f64,
    /// Streams opened.
    pub streams: usize,
    /// Frames the streams asked for per wall second each.
    pub stream_rate: f64,
    /// Frames received over all streams.
    pub frames_received: u64,
    /// Frames the daemon dropped for slow readers.
    pub frames_dropped: u64,
    /// Publish-to-receive latency of the frames.
    pub latency_ms: Latency,
    /// MoveObject calls that succeeded.
    pub moves: u64,
    /// MoveObject calls per wall second achieved.
    pub moves_per_s: f64,
}

async fn stats(c: &mut SimulationClient<Channel>, id: &str) -> anyhow::Result<pb::SceneStats> {
    Ok(c.get_stats(pb::GetStatsRequest { scene_id: id.into() }).await?.into_inner())
}

/// Steps and simulated seconds per wall second over `seconds`.
async fn rate(c: &mut SimulationClient<Channel>, id: &str, seconds: f64) -> anyhow::Result<(f64, f64)> {
    let (a, t0) = (stats(c, id).await?, Instant::now());
    tokio::time::sleep(Duration::from_secs_f64(seconds)).await;
    let b = stats(c, id).await?;
    let wall = t0.elapsed().as_secs_f64();
    Ok(((b.steps - a.steps) as f64 / wall, (b.time - a.time) / wall))
}

/// Runs the benchmark.
pub async fn run(load: Load) -> anyhow::Result<LoadReport> {
    let limits = Limits { max_streams: load.streams.max(1), ..Limits::default() };
    let listen = "127.0.0.1:0".parse().expect("an address");
    let config = Config { listen, backend: BackendSetting::Cpu, demo: String::new(), limits, ..Config::default() };
    let server = Background::start(config).await?;
    let channel = Channel::from_shared(format!("http://{}", server.addr))?.connect().await?;
    let mut c = SimulationClient::new(channel.clone());

    let scene = swp::scene::preset("pond-boat").context("preset")?.scene()?;
    let created = c
        .create_scene(pb::CreateSceneRequest {
            source: Some(pb::create_scene_request::Source::Toml(scene.to_toml())),
            start: pb::RunMode::RealTime as i32,
            ..Default::default()
        })
        .await?
        .into_inner();
    let id = created.scene_id;
    // A factor no machine keeps up with: the scene steps flat out and its step rate is the
    // daemon's capacity for it.
    c.control(pb::ControlRequest { scene_id: id.clone(), mode: 0, real_time_factor: Some(1e6) }).await?;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let (idle, sim_speed) = rate(&mut c, &id, load.seconds).await?;

    // Streams at `stream_rate` wall Hz: the rate is per simulated second, so scale by the
    // simulated seconds the scene covers per wall second.
    let received = Arc::new(AtomicU64::new(0));
    let latencies = Arc::new(Mutex::new(Vec::<f64>::new()));
    let mut readers = Vec::new();
    for _ in 0..load.streams {
        let request = pb::StreamHeightFieldRequest {
            scene_id: id.clone(),
            rate: load.stream_rate / sim_speed.max(1e-9),
            max_error: 1e-3,
            codec: pb::Codec::Swpz as i32,
            ..Default::default()
        };
        let mut s = SimulationClient::new(channel.clone()).stream_height_field(request).await?.into_inner();
        let (received, latencies) = (received.clone(), latencies.clone());
        readers.push(tokio::spawn(async move {
            while let Ok(Some(f)) = s.message().await {
                let ms = unix_micros().saturating_sub(f.published_unix_micros) as f64 / 1e3;
                received.fetch_add(1, Ordering::Relaxed);
                latencies.lock().expect("latency lock").push(ms);
            }
        }));
    }
    let moved = Arc::new(AtomicU64::new(0));
    let mover = {
        let (c, id, moved) = (SimulationClient::new(channel.clone()), id.clone(), moved.clone());
        let period = Duration::from_secs_f64(1.0 / load.moves.max(1e-3));
        tokio::spawn(async move {
            let mut tick = tokio::time::interval(period);
            tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
            let t0 = Instant::now();
            loop {
                tick.tick().await;
                let a = t0.elapsed().as_secs_f64();
                let pose = pb::ObjectPose {
                    position: Some(pb::Vec2 { x: 2.0 + a.cos(), y: 2.0 + a.sin() }),
                    angle: a,
                    velocity: Some(pb::Vec2 { x: -a.sin(), y: a.cos() }),
                    angular_velocity: 1.0,
                };
                // A game loop does not wait for one pose before sending the next.
                let r = pb::MoveObjectRequest { scene_id: id.clone(), object_id: 2, pose: Some(pose) };
                let (mut c, moved) = (c.clone(), moved.clone());
                tokio::spawn(async move {
                    if c.move_object(r).await.is_ok() {
                        moved.fetch_add(1, Ordering::Relaxed);
                    }
                });
            }
        })
    };
    tokio::time::sleep(Duration::from_millis(300)).await;
    latencies.lock().expect("latency lock").clear();
    let (received0, moved0, t0) = (received.load(Ordering::Relaxed), moved.load(Ordering::Relaxed), Instant::now());
    let (loaded, _) = rate(&mut c, &id, load.seconds).await?;
    let wall = t0.elapsed().as_secs_f64();
    let frames_received = received.load(Ordering::Relaxed) - received0;
    let moves = moved.load(Ordering::Relaxed) - moved0;
    let dropped = stats(&mut c, &id).await?.frames_dropped;
    mover.abort();
    for r in &readers {
        r.abort();
    }
    server.stop().await?;

    let latency_ms = Latency::of(std::mem::take(&mut *latencies.lock().expect("latency lock")));
    Ok(LoadReport {
        particles: created.particles,
        seconds: load.seconds,
        idle_steps_per_s: idle,
        loaded_steps_per_s: loaded,
        load_cost: 1.0 - loaded / idle,
        streams: load.streams,
        stream_rate: load.stream_rate,
        frames_received,
        frames_dropped: dropped,
        latency_ms,
        moves,
        moves_per_s: moves as f64 / wall,
    })
}
