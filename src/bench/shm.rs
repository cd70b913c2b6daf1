//! `swp bench shm`: the same height-field frames to a reader on this machine through shared
//! memory (iceoryx2) and through `StreamHeightField` on loopback (RAW_F32 and SWPZ), with
//! their publish-to-receive latency and throughput.
//!
//! Each path gets a daemon of its own running the `pond-boat` scene flat out, a frame due
//! every step, and one reader. Latency runs from the frame's stamp (the field rastered, before
//! any encoding) to the reader holding the heights: received for shared memory and RAW_F32,
//! received and decoded for SWPZ. Throughput is the frames the reader got per second; the
//! raster is the same for every path and its time is reported beside it.

use std::fmt;
use std::time::{Duration, Instant};

use serde::Serialize;

use super::daemon::Pond;
use super::{wire_name, BenchError, Latency};
use crate::field::codec;
use crate::input::{self, ArgError};
use crate::service::proto::simulation_client::SimulationClient;
use crate::service::proto::{self as pb};
use crate::service::Config;
use crate::shm::{unix_micros, HeightSubscriber, ShmSettings};

/// The largest frame side measured (a raw 4096² frame is 64 MiB).
const MAX_SIZE: usize = 4096;

/// What to measure.
#[derive(Debug, Clone)]
pub struct ShmArgs {
    /// Frame sizes (square), cells.
    pub sizes: Vec<usize>,
    /// Seconds each path is measured for.
    pub seconds: f64,
}

impl ShmArgs {
    /// Refuses a duration that is not positive and sizes outside `1..=4096`.
    pub fn check(&self) -> Result<(), ArgError> {
        input::positive("--seconds", self.seconds)?;
        input::sizes("--sizes", &self.sizes, MAX_SIZE)
    }
}

/// A transport under test.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Path {
    /// iceoryx2 shared memory.
    Shm,
    /// `StreamHeightField` with `CODEC_RAW_F32`.
    GrpcRaw,
    /// `StreamHeightField` with `CODEC_SWPZ` at 1 mm.
    GrpcSwpz,
}

/// One path at one frame size.
#[derive(Debug, Clone, Serialize)]
pub struct IpcRow {
    /// Cells along each side.
    pub size: usize,
    /// Which transport.
    pub path: Path,
    /// Frames the reader received.
    pub frames: u64,
    /// Frames received per wall second.
    pub frames_per_s: f64,
    /// Stamp to heights-in-hand.
    pub latency_ms: Latency,
    /// Bytes a frame takes on its way (payload only).
    pub bytes_per_frame: f64,
    /// Daemon's raster time per frame, ms (the same work for every path).
    pub raster_ms: f64,
    /// Shared memory the path's frames take as the daemon counts it, bytes (0 for gRPC).
    pub shared_memory_bytes: u64,
    /// What `/dev/shm` grew by when the path was turned on, bytes (0 for gRPC, and where
    /// there is no `/dev/shm`).
    pub dev_shm_bytes: u64,
}

/// Bytes of the files in `/dev/shm` (0 where it does not exist).
fn dev_shm() -> u64 {
    std::fs::read_dir("/dev/shm").map(|d| d.filter_map(|e| e.ok()?.metadata().ok()).map(|m| m.len()).sum()).unwrap_or(0)
}

/// How the reader polls shared memory: no notification is sent with a frame, so the reader
/// looks this often (it adds up to this much to the latency).
const POLL: Duration = Duration::from_micros(100);

/// Every path at every size, in the order asked for.
#[derive(Debug, Clone, Serialize)]
#[serde(transparent)]
pub struct ShmReport(pub Vec<IpcRow>);

/// Checks `args` and measures every path at every size for `seconds` each.
pub fn run(args: &ShmArgs) -> Result<ShmReport, BenchError> {
    args.check()?;
    let runtime = tokio::runtime::Runtime::new().map_err(BenchError::Runtime)?;
    runtime.block_on(async {
        let mut rows = Vec::new();
        for &size in &args.sizes {
            for path in [Path::Shm, Path::GrpcRaw, Path::GrpcSwpz] {
                let row = one(size, path, args.seconds).await;
                rows.push(row.map_err(|e| BenchError::OnPath { path, size, source: Box::new(e) })?);
            }
        }
        Ok(ShmReport(rows))
    })
}

async fn one(size: usize, path: Path, seconds: f64) -> Result<IpcRow, BenchError> {
    let shm = ShmSettings { prefix: format!("swp-bench-{}", std::process::id()), ..ShmSettings::default() };
    let mut pond = Pond::start(Config { shm, ..Config::default() }).await?;
    // Flat out, and a frame due at every step.
    pond.flat_out().await?;
    let (id, channel) = (pond.id.clone(), pond.channel.clone());
    let domain = &pond.scene.domain;
    let cell = (domain.max[0] - domain.min[0]) / size as f64;
    let rate = 1e6;
    let warmup = Duration::from_millis(500);
    let window = Duration::from_secs_f64(seconds);
    let (mut latencies, mut bytes, mut shared_memory_bytes, mut dev_shm_bytes) = (Vec::new(), 0u64, 0u64, 0u64);
    let before;
    let wall;
    match path {
        Path::Shm => {
            let on = pb::EnableSharedMemoryRequest { scene_id: id.clone(), cell, rate, ..Default::default() };
            let shm_before = dev_shm();
            let on = pond.client.enable_shared_memory(on).await?.into_inner();
            dev_shm_bytes = dev_shm().saturating_sub(shm_before);
            shared_memory_bytes = on.shared_memory_bytes;
            let service = on.service_name.clone();
            before = raster_stats(&mut pond).await?;
            let (l, w) = tokio::task::spawn_blocking(move || -> Result<(Vec<f64>, Duration), BenchError> {
                let sub = HeightSubscriber::open(&service, None)?;
                let (mut l, t0) = (Vec::new(), Instant::now());
                let mut measuring = None;
                while measuring.is_none_or(|m: Instant| m.elapsed() < window) {
                    if measuring.is_none() && t0.elapsed() >= warmup {
                        measuring = Some(Instant::now());
                        l.clear();
                    }
                    match sub.receive()? {
                        Some(f) => {
                            l.push(unix_micros().saturating_sub(f.header().published_unix_micros) as f64 / 1e3);
                            std::hint::black_box(f.heights()[0]);
                        }
                        None => std::thread::sleep(POLL),
                    }
                }
                Ok((l, measuring.map_or(Duration::ZERO, |m| m.elapsed())))
            })
            .await??;
            latencies = l;
            wall = w;
            bytes = (on.nx as u64 * on.ny as u64 * 4) * latencies.len() as u64;
        }
        Path::GrpcRaw | Path::GrpcSwpz => {
            let (codec, max_error) =
                if path == Path::GrpcRaw { (pb::Codec::RawF32, 0.0) } else { (pb::Codec::Swpz, 1e-3) };
            let request = pb::StreamHeightFieldRequest {
                scene_id: id.clone(),
                cell,
                rate,
                max_error,
                codec: codec as i32,
                ..Default::default()
            };
            let mut s = SimulationClient::new(channel.clone())
                .max_decoding_message_size(64 << 20)
                .stream_height_field(request)
                .await?
                .into_inner();
            let t_warm = Instant::now();
            while t_warm.elapsed() < warmup {
                s.message().await?;
            }
            before = raster_stats(&mut pond).await?;
            let t0 = Instant::now();
            while t0.elapsed() < window {
                let Some(f) = s.message().await? else { break };
                if path == Path::GrpcSwpz {
                    std::hint::black_box(codec::decode(&f.data)?);
                }
                latencies.push(unix_micros().saturating_sub(f.published_unix_micros) as f64 / 1e3);
                bytes += f.data.len() as u64;
            }
            wall = t0.elapsed();
        }
    }
    let after = raster_stats(&mut pond).await?;
    pond.stop().await?;
    let frames = latencies.len() as u64;
    let rasters = (after.0 - before.0).max(1) as f64;
    Ok(IpcRow {
        size,
        path,
        frames,
        frames_per_s: frames as f64 / wall.as_secs_f64(),
        latency_ms: Latency::of(latencies),
        bytes_per_frame: bytes as f64 / frames.max(1) as f64,
        raster_ms: 1e3 * (after.1 - before.1) / rasters,
        shared_memory_bytes,
        dev_shm_bytes,
    })
}

/// The daemon's raster pass so far: (runs, seconds).
async fn raster_stats(pond: &mut Pond) -> Result<(u64, f64), BenchError> {
    let s = pond.stats().await?;
    Ok(s.passes.iter().find(|p| p.name == "raster").map_or((0, 0.0), |p| (p.runs, p.seconds)))
}

/// A table, one row per size and path, with the shared memory a path holds.
impl fmt::Display for ShmReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "frame  path        frames/s  latency p50 / p99 ms  bytes/frame  raster ms  shared memory")?;
        let mib = |b: u64| b as f64 / 1048576.0;
        for r in &self.0 {
            let held = if r.shared_memory_bytes > 0 {
                format!("{:.2} MiB ({:.2} MiB in /dev/shm)", mib(r.shared_memory_bytes), mib(r.dev_shm_bytes))
            } else {
                "-".into()
            };
            writeln!(
                f,
                "{:>5}² {:<10} {:>9.1}  {:>8.3} / {:>8.3}     {:>11.0}  {:>9.2}  {}",
                r.size,
                wire_name(r.path),
                r.frames_per_s,
                r.latency_ms.p50,
                r.latency_ms.p99,
                r.bytes_per_frame,
                r.raster_ms,
                held
            )?;
        }
        Ok(())
    }
}
