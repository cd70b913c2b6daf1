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

use std::fmt;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde::Serialize;
use tonic::transport::Channel;

use super::cpu::{sample, Split};
use super::daemon::{connect, Pond};
use super::{median, BenchError, Latency};
use crate::input::{self, ArgError};
use crate::service::proto::simulation_client::SimulationClient;
use crate::service::proto::{self as pb};
use crate::service::{Config, Limits};
use crate::shm::unix_micros;

/// What the load benchmark asks of the daemon.
#[derive(Debug, Clone, Copy)]
pub struct LoadArgs {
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
    /// Threads serving gRPC, as swpd's `network_threads` (0: its default).
    pub network_threads: usize,
    /// Ticks per second of the game loop that sends the MoveObject calls.
    pub tick_hz: f64,
}

impl LoadArgs {
    /// Refuses rates the generator cannot keep: every rate and duration positive and finite,
    /// at least one round, at least one tick in a phase and at least one call a tick (a
    /// fraction of a call per tick would make the game loop's rate a lie).
    pub fn check(&self) -> Result<(), ArgError> {
        input::positive("--stream-rate", self.stream_rate)?;
        input::positive("--moves", self.moves)?;
        input::positive("--seconds", self.seconds)?;
        input::positive("--tick-hz", self.tick_hz)?;
        input::at_least_one("--rounds", self.rounds)?;
        if !(self.tick_hz * self.seconds >= 1.0 && self.tick_hz <= self.moves) {
            let reason = format!(
                "{} must be at least 1 / --seconds ({}) and at most --moves ({})",
                self.tick_hz,
                1.0 / self.seconds,
                self.moves
            );
            return Err(ArgError::new("--tick-hz", reason));
        }
        Ok(())
    }
}

/// What `swp bench load --json` prints.
#[derive(Debug, Clone, Serialize)]
pub struct LoadReport {
    /// The scene's backend (`cpu` or `gpu`: the daemon's default, `auto`).
    pub backend: String,
    /// Its device.
    pub adapter: String,
    /// The device's kind ([`crate::solver::BackendInfo::adapter_type`]).
    pub adapter_type: String,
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
    /// MoveObject calls per second asked for (in the summary's warning, not in the JSON
    /// object).
    #[serde(skip)]
    pub moves_asked: f64,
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
async fn phase(pond: &mut Pond, seconds: f64) -> Result<Phase, BenchError> {
    let (a, cpu0, t0) = (pond.stats().await?, sample(), Instant::now());
    tokio::time::sleep(Duration::from_secs_f64(seconds)).await;
    let (b, cpu1) = (pond.stats().await?, sample());
    let wall = t0.elapsed().as_secs_f64();
    let steps = (b.steps - a.steps) as f64;
    Ok(Phase {
        steps_per_s: steps / wall,
        sim_speed: (b.time - a.time) / wall,
        step_ms: 1e3 * (b.step_seconds - a.step_seconds) / steps.max(1.0),
        wall,
        cpu: cpu0.zip(cpu1).map(|(x, y)| Split::between(&x, &y, &pond.id)),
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
    async fn start(addr: &str) -> Result<(GeneratorRuntime, Channel), BenchError> {
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name(crate::threads::LOAD_GENERATOR)
            .enable_all()
            .build()
            .map_err(BenchError::Runtime)?;
        let runtime = GeneratorRuntime(Some(runtime));
        let addr = addr.to_string();
        let channel = runtime.handle().spawn(async move { connect(&addr).await }).await??;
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
        load: &LoadArgs,
        channel: &Channel,
        stream: &pb::StreamHeightFieldRequest,
        park: &pb::MoveObjectRequest,
        counts: &Arc<Counts>,
    ) -> Result<Generator, BenchError> {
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

/// Checks `args` and runs the benchmark on a daemon on loopback, on a runtime made as swpd
/// makes its own (the load generator has another).
pub fn run(args: &LoadArgs) -> Result<LoadReport, BenchError> {
    args.check()?;
    let config = Config { network_threads: args.network_threads, ..Default::default() };
    config.runtime().map_err(BenchError::Runtime)?.block_on(measure(*args, config))
}

/// `load.rounds` rounds of a phase alone and a phase under load, so that the machine's drift
/// over the run touches both alike; each round's cost compares its two adjacent phases.
async fn measure(load: LoadArgs, base: Config) -> Result<LoadReport, BenchError> {
    let limits = Limits { max_streams: load.streams.max(1), ..Limits::default() };
    let network_threads = base.network_thread_count();
    let mut pond = Pond::start(Config { limits, ..base }).await?;
    let (generator_rt, channel) = GeneratorRuntime::start(&pond.addr).await?;
    let id = pond.id.clone();
    let park = pb::MoveObjectRequest { scene_id: id.clone(), object_id: BOAT, pose: Some(parked()) };
    pond.client.move_object(park.clone()).await?;
    pond.flat_out().await?;
    let settle = Duration::from_millis(300);
    tokio::time::sleep(settle).await;

    let counts = Arc::new(Counts::default());
    let (mut alone, mut under) = (Vec::new(), Vec::new());
    let (mut frames_received, mut frames_due, mut moves, mut wall, mut latencies) = (0, 0.0, 0, 0.0, Vec::new());
    for _ in 0..load.rounds.max(1) {
        let quiet = phase(&mut pond, load.seconds).await?;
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
        let busy = phase(&mut pond, load.seconds).await?;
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
    let last = pond.stats().await?;
    let dropped = last.frames_dropped;
    drop(generator_rt);
    let particles = pond.particles;
    pond.stop().await?;

    let column = |phases: &[Phase], f: fn(&Phase) -> f64| median(phases.iter().map(f).collect());
    let costs: Vec<f64> = alone.iter().zip(&under).map(|(a, u)| 1.0 - u.steps_per_s / a.steps_per_s).collect();
    let cpu = |phases: &[Phase]| phases.iter().map(|p| p.cpu).collect::<Option<Vec<_>>>().map(|s| Split::mean(&s));
    let moves_per_s = moves as f64 / wall;
    Ok(LoadReport {
        backend: last.backend,
        adapter: last.adapter,
        adapter_type: last.adapter_type,
        particles,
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
        moves_asked: load.moves,
    })
}

/// The step rates and their cost, the frames and their latency, where the CPU went, and a
/// warning when the generator fell behind.
impl fmt::Display for LoadReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{} particles: {:.0} steps/s alone, {:.0} steps/s under {} streams at {} Hz and {:.0} MoveObject/s in {} ticks/s: {:.1} % slower (median of {} rounds)",
            self.particles,
            self.idle_steps_per_s,
            self.loaded_steps_per_s,
            self.streams,
            self.stream_rate,
            self.moves_per_s,
            self.tick_hz,
            100.0 * self.load_cost,
            self.rounds
        )?;
        let l = &self.latency_ms;
        writeln!(
            f,
            "frames: {} received, {} dropped; latency p50 {:.2} ms, p90 {:.2} ms, p99 {:.2} ms, max {:.2} ms",
            self.frames_received, self.frames_dropped, l.p50, l.p90, l.p99, l.max
        )?;
        if let Some(cpu) = self.cpu_loaded {
            writeln!(
                f,
                "CPU cores under load: solver {:.2}, scene {:.3}, encoder {:.3}, network {:.3}, generator {:.3}",
                cpu.solver, cpu.scene, cpu.encoder, cpu.network, cpu.generator
            )?;
        }
        if !self.generator_kept_up {
            writeln!(
                f,
                "warning: the load generator fell behind ({:.0} of {} MoveObject/s, {} of {:.0} frames): the cost is of a lighter load",
                self.moves_per_s, self.moves_asked, self.frames_received, self.frames_due
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::IsInput;

    fn args() -> LoadArgs {
        LoadArgs {
            streams: 2,
            stream_rate: 30.0,
            moves: 40.0,
            seconds: 0.5,
            rounds: 1,
            network_threads: 0,
            tick_hz: 20.0,
        }
    }

    #[test]
    fn rates_it_cannot_keep_are_refused_by_flag() {
        assert_eq!(args().check(), Ok(()));
        let refused = |a: LoadArgs| a.check().expect_err("refused").flag;
        assert_eq!(refused(LoadArgs { tick_hz: 41.0, ..args() }), "--tick-hz");
        assert_eq!(refused(LoadArgs { tick_hz: 1.0, ..args() }), "--tick-hz", "less than a tick a phase");
        assert_eq!(refused(LoadArgs { moves: f64::INFINITY, ..args() }), "--moves");
        assert_eq!(refused(LoadArgs { stream_rate: f64::NAN, ..args() }), "--stream-rate");
        assert_eq!(refused(LoadArgs { rounds: 0, ..args() }), "--rounds");
        assert!(BenchError::from(LoadArgs { rounds: 0, ..args() }.check().unwrap_err()).is_input());
    }
}
