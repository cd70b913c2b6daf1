//! `swp bench load`: one scene stepping flat out in a daemon on loopback, its step rate alone
//! and then under streams and MoveObject calls, with the latency of the frames.
//!
//! Both phases simulate the same thing, so that the difference is the load's: the boat is
//! parked in mid-pond before the first, and the MoveObject calls of the second park it there
//! again. (Driving it around would change the physics between the phases: left alone, the
//! preset's boat sails out of the pond within a few simulated seconds, a few hundred
//! milliseconds of flat-out stepping, and a boat in the water costs more per step than none.)
//!
//! The load generator stands in for a game server: a game loop at `tick_hz` sending its
//! share of the MoveObject calls each tick, all at once (a game server moves its objects
//! once per tick, and does not wait for one reply before sending the next call), and 32
//! readers of the streams. It runs on a runtime thread of its own (`swp-load`), as a game
//! server would be a process of its own, so that the report can say where the CPU went:
//! the solver's pool, the scene's thread, its encoder, the daemon's network thread and the
//! generator, each in cores. On this benchmark's machine the generator shares the daemon's
//! cores, so its CPU counts against the scene as well; a game server on another machine
//! would not.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context;
use serde::Serialize;
use swp::bench::median;
use swp::service::proto::simulation_client::SimulationClient;
use swp::service::proto::{self as pb};
use swp::service::{Background, Config, Limits};
use swp::shm::unix_micros;

use crate::cpu::{sample, Split};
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
    /// Rounds of a phase alone and a phase under load.
    pub rounds: usize,
    /// Ticks per second of the game loop that sends the MoveObject calls.
    pub tick_hz: f64,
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
    /// Rounds of a phase alone and a phase under load.
    pub rounds: usize,
    /// Steps per wall second without load (median over the rounds).
    pub idle_steps_per_s: f64,
    /// Steps per wall second under load (median over the rounds).
    pub loaded_steps_per_s: f64,
    /// Mean wall time of one step without load (the scene's own timing; median), ms.
    pub idle_step_ms: f64,
    /// Mean wall time of one step under load (median), ms.
    pub loaded_step_ms: f64,
    /// Median over the rounds of `1 − loaded / idle`.
    pub load_cost: f64,
    /// Each round's `1 − loaded / idle`.
    pub round_costs: Vec<f64>,
    /// Streams opened.
    pub streams: usize,
    /// Frames the streams asked for per wall second each.
    pub stream_rate: f64,
    /// Frames received over all streams, in the measured phases.
    pub frames_received: u64,
    /// Frames the daemon dropped for slow readers.
    pub frames_dropped: u64,
    /// Threads of the runtime serving gRPC.
    pub network_threads: usize,
    /// Ticks per second of the generator's game loop; each tick sends `moves / tick_hz`
    /// MoveObject calls at once.
    pub tick_hz: f64,
    /// Whether the generator kept the rates asked for: at least 90 % of the MoveObject calls
    /// and of the frames due (the cost of a load not offered would mean nothing).
    pub generator_kept_up: bool,
    /// Frames the streams were due over the measured phases (their rate is per simulated
    /// second, scaled to `stream_rate` per wall second alone: a slower scene owes fewer).
    pub frames_due: f64,
    /// CPU cores each thread group kept busy without load (mean over the rounds); absent
    /// where the platform does not account CPU time per thread.
    pub cpu_idle: Option<Split>,
    /// The same under load.
    pub cpu_loaded: Option<Split>,
    /// Publish-to-receive latency of the frames.
    pub latency_ms: Latency,
    /// MoveObject calls that succeeded in the measured phases.
    pub moves: u64,
    /// MoveObject calls per wall second achieved.
    pub moves_per_s: f64,
}

async fn stats(c: &mut SimulationClient<Channel>, id: &str) -> anyhow::Result<pb::SceneStats> {
    Ok(c.get_stats(pb::GetStatsRequest { scene_id: id.into() }).await?.into_inner())
}

/// What one phase measured.
struct Phase {
    /// Steps per wall second.
    steps_per_s: f64,
    /// Simulated seconds per wall second.
    sim_speed: f64,
    /// Mean wall time of a step, ms.
    step_ms: f64,
    /// Wall seconds.
    wall: f64,
    /// Where the CPU went, where that is known.
    cpu: Option<Split>,
}

/// Measures one phase of `seconds`.
async fn phase(c: &mut SimulationClient<Channel>, id: &str, seconds: f64) -> anyhow::Result<Phase> {
    let (a, cpu0, t0) = (stats(c, id).await?, sample(), Instant::now());
    tokio::time::sleep(Duration::from_secs_f64(seconds)).await;
    let (b, cpu1) = (stats(c, id).await?, sample());
    let wall = t0.elapsed().as_secs_f64();
    let steps = (b.steps - a.steps) as f64;
    Ok(Phase {
        steps_per_s: steps / wall,
        sim_speed: (b.time - a.time) / wall,
        step_ms: 1e3 * (b.step_seconds - a.step_seconds) / steps.max(1.0),
        wall,
        cpu: cpu0.zip(cpu1).map(|(x, y)| Split::between(&x, &y, id)),
    })
}

/// Where both phases keep the boat: mid-pond, at rest.
fn parked() -> pb::ObjectPose {
    pb::ObjectPose {
        position: Some(pb::Vec2 { x: 2.0, y: 2.0 }),
        angle: 0.0,
        velocity: Some(pb::Vec2 { x: 0.0, y: 0.0 }),
        angular_velocity: 0.0,
    }
}

/// The preset's boat: the scene's one water body is id 1, its object id 2.
const BOAT: u64 = 2;

/// The load, running: stream readers and the MoveObject sender, with what they counted.
struct Generator {
    tasks: Vec<tokio::task::JoinHandle<()>>,
}

/// The generator's runtime. It is created and ended inside the benchmark's own async code,
/// where dropping a runtime would panic (it blocks on its threads), so it ends in the
/// background when dropped: on an early error as well as at the end.
struct GeneratorRuntime(Option<tokio::runtime::Runtime>);

impl GeneratorRuntime {
    /// One thread, `swp-load`, with a connection of its own to the daemon at `addr`.
    async fn start(addr: &str) -> anyhow::Result<(GeneratorRuntime, Channel)> {
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name(swp::threads::LOAD_GENERATOR)
            .enable_all()
            .build()
            .context("starting the load generator's runtime")?;
        let runtime = GeneratorRuntime(Some(runtime));
        let endpoint = Channel::from_shared(addr.to_string())?;
        let channel = runtime.handle().spawn(async move { endpoint.connect().await }).await??;
        Ok((runtime, channel))
    }

    fn handle(&self) -> &tokio::runtime::Handle {
        self.0.as_ref().expect("running until dropped").handle()
    }
}

impl Drop for GeneratorRuntime {
    fn drop(&mut self) {
        if let Some(r) = self.0.take() {
            r.shutdown_background();
        }
    }
}

/// What the load's tasks count, across rounds.
#[derive(Default)]
struct Counts {
    received: AtomicU64,
    moved: AtomicU64,
    latencies: Mutex<Vec<f64>>,
}

impl Generator {
    /// Opens the streams and starts the MoveObject calls.
    async fn start(
        load: &Load,
        channel: &Channel,
        stream: &pb::StreamHeightFieldRequest,
        park: &pb::MoveObjectRequest,
        counts: &Arc<Counts>,
    ) -> anyhow::Result<Generator> {
        let mut tasks = Vec::new();
        for _ in 0..load.streams {
            let mut s = SimulationClient::new(channel.clone()).stream_height_field(stream.clone()).await?.into_inner();
            let counts = counts.clone();
            tasks.push(tokio::spawn(async move {
                while let Ok(Some(f)) = s.message().await {
                    let ms = unix_micros().saturating_sub(f.published_unix_micros) as f64 / 1e3;
                    counts.received.fetch_add(1, Ordering::Relaxed);
                    counts.latencies.lock().expect("latency lock").push(ms);
                }
            }));
        }
        let (c, counts, park) = (SimulationClient::new(channel.clone()), counts.clone(), park.clone());
        let period = Duration::from_secs_f64(1.0 / load.tick_hz);
        let per_tick = load.moves / load.tick_hz;
        tasks.push(tokio::spawn(async move {
            let mut tick = tokio::time::interval(period);
            tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
            // Calls owed, carried over so that the rate is exact when it is not a multiple of
            // the tick rate.
            let mut owed = 0.0;
            loop {
                tick.tick().await;
                owed += per_tick;
                while owed >= 1.0 {
                    owed -= 1.0;
                    let (mut c, counts, r) = (c.clone(), counts.clone(), park.clone());
                    tokio::spawn(async move {
                        if c.move_object(r).await.is_ok() {
                            counts.moved.fetch_add(1, Ordering::Relaxed);
                        }
                    });
                }
            }
        }));
        Ok(Generator { tasks })
    }

    /// Stops it: the readers hang up, which ends their streams in the daemon.
    fn stop(self) {
        self.tasks.iter().for_each(|t| t.abort());
    }
}

/// Runs the benchmark on a daemon configured as `base` (its runtime's threads), on loopback:
/// `load.rounds` rounds of a phase alone and a phase under load, so that the machine's drift
/// over the run touches both alike; each round's cost compares its two adjacent phases.
pub async fn run(load: Load, base: Config) -> anyhow::Result<LoadReport> {
    let limits = Limits { max_streams: load.streams.max(1), ..Limits::default() };
    let listen = "127.0.0.1:0".parse().expect("an address");
    let config = Config { listen, backend: swp::solver::BackendChoice::Cpu, demo: String::new(), limits, ..base };
    let network_threads = config.network_thread_count();
    let server = Background::start(config).await?;
    let addr = format!("http://{}", server.addr);
    let mut c = SimulationClient::new(Channel::from_shared(addr.clone())?.connect().await?);
    let (generator_rt, channel) = GeneratorRuntime::start(&addr).await?;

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
    let park = pb::MoveObjectRequest { scene_id: id.clone(), object_id: BOAT, pose: Some(parked()) };
    c.move_object(park.clone()).await?;
    // A factor no machine keeps up with: the scene steps flat out and its step rate is the
    // daemon's capacity for it.
    c.control(pb::ControlRequest { scene_id: id.clone(), mode: 0, real_time_factor: Some(1e6) }).await?;
    let settle = Duration::from_millis(300);
    tokio::time::sleep(settle).await;

    let counts = Arc::new(Counts::default());
    let (mut alone, mut under) = (Vec::new(), Vec::new());
    let (mut frames_received, mut frames_due, mut moves, mut wall, mut latencies) = (0, 0.0, 0, 0.0, Vec::new());
    for _ in 0..load.rounds.max(1) {
        let quiet = phase(&mut c, &id, load.seconds).await?;
        // Streams at `stream_rate` wall Hz: the rate is per simulated second, so scale by the
        // simulated seconds the scene covers per wall second.
        let stream = pb::StreamHeightFieldRequest {
            scene_id: id.clone(),
            rate: load.stream_rate / quiet.sim_speed.max(1e-9),
            max_error: 1e-3,
            codec: pb::Codec::Swpz as i32,
            ..Default::default()
        };
        let (ch, s, p, n) = (channel.clone(), stream.clone(), park.clone(), counts.clone());
        let generator =
            generator_rt.handle().spawn(async move { Generator::start(&load, &ch, &s, &p, &n).await }).await??;
        tokio::time::sleep(settle).await;
        counts.latencies.lock().expect("latency lock").clear();
        let (received0, moved0) = (counts.received.load(Ordering::Relaxed), counts.moved.load(Ordering::Relaxed));
        let busy = phase(&mut c, &id, load.seconds).await?;
        wall += busy.wall;
        frames_received += counts.received.load(Ordering::Relaxed) - received0;
        frames_due += load.streams as f64 * stream.rate * busy.sim_speed * busy.wall;
        moves += counts.moved.load(Ordering::Relaxed) - moved0;
        latencies.append(&mut counts.latencies.lock().expect("latency lock"));
        generator.stop();
        tokio::time::sleep(settle).await;
        alone.push(quiet);
        under.push(busy);
    }
    let dropped = stats(&mut c, &id).await?.frames_dropped;
    drop(generator_rt);
    server.stop().await?;

    let column = |phases: &[Phase], f: fn(&Phase) -> f64| median(phases.iter().map(f).collect());
    let costs: Vec<f64> = alone.iter().zip(&under).map(|(a, u)| 1.0 - u.steps_per_s / a.steps_per_s).collect();
    let cpu = |phases: &[Phase]| phases.iter().map(|p| p.cpu).collect::<Option<Vec<_>>>().map(|s| Split::mean(&s));
    let moves_per_s = moves as f64 / wall;
    Ok(LoadReport {
        particles: created.particles,
        seconds: load.seconds,
        rounds: alone.len(),
        idle_steps_per_s: column(&alone, |p| p.steps_per_s),
        loaded_steps_per_s: column(&under, |p| p.steps_per_s),
        idle_step_ms: column(&alone, |p| p.step_ms),
        loaded_step_ms: column(&under, |p| p.step_ms),
        load_cost: median(costs.clone()),
        round_costs: costs,
        streams: load.streams,
        stream_rate: load.stream_rate,
        frames_received,
        frames_dropped: dropped,
        network_threads,
        tick_hz: load.tick_hz,
        generator_kept_up: moves_per_s >= 0.9 * load.moves && frames_received as f64 >= 0.9 * frames_due,
        frames_due,
        cpu_idle: cpu(&alone),
        cpu_loaded: cpu(&under),
        latency_ms: Latency::of(latencies),
        moves,
        moves_per_s,
    })
}
