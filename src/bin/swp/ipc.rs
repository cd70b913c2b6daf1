//! `swp bench shm`: the same height-field frames to a reader on this machine through shared
//! memory (iceoryx2) and through `StreamHeightField` on loopback (RAW_F32 and SWPZ), with
//! their publish-to-receive latency and throughput.
//!
//! Each path gets a daemon of its own running the `pond-boat` scene flat out, a frame due
//! every step, and one reader. Latency runs from the frame's stamp (the field rastered, before
//! any encoding) to the reader holding the heights: received for shared memory and RAW_F32,
//! received and decoded for SWPZ. Throughput is the frames the reader got per second; the
//! raster is the same for every path and its time is reported beside it.

use std::time::{Duration, Instant};

use anyhow::Context;
use serde::Serialize;
use swp::field::codec;
use swp::service::proto::simulation_client::SimulationClient;
use swp::service::proto::{self as pb};
use swp::service::{Background, Config};
use swp::shm::{unix_micros, HeightSubscriber, ShmSettings};
use tonic::transport::Channel;

use crate::load::Latency;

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

/// Runs every path at every size for `seconds` each.
pub async fn run(sizes: &[usize], seconds: f64) -> anyhow::Result<Vec<IpcRow>> {
    let mut rows = Vec::new();
    for &size in sizes {
        for path in [Path::Shm, Path::GrpcRaw, Path::GrpcSwpz] {
            rows.push(one(size, path, seconds).await.with_context(|| format!("{path:?} at {size}²"))?);
        }
    }
    Ok(rows)
}

async fn one(size: usize, path: Path, seconds: f64) -> anyhow::Result<IpcRow> {
    let shm = ShmSettings { prefix: format!("swp-bench-{}", std::process::id()), ..ShmSettings::default() };
    let listen = "127.0.0.1:0".parse().expect("an address");
    let config =
        Config { listen, backend: swp::solver::BackendChoice::Cpu, demo: String::new(), shm, ..Config::default() };
    let server = Background::start(config).await?;
    let channel = Channel::from_shared(format!("http://{}", server.addr))?.connect().await?;
    let mut c = SimulationClient::new(channel.clone());
    let scene = swp::scene::preset("pond-boat").context("preset")?.scene()?;
    let cell = (scene.domain.max[0] - scene.domain.min[0]) / size as f64;
    let id = c
        .create_scene(pb::CreateSceneRequest {
            source: Some(pb::create_scene_request::Source::Toml(scene.to_toml())),
            start: pb::RunMode::RealTime as i32,
            ..Default::default()
        })
        .await?
        .into_inner()
        .scene_id;
    // Flat out, and a frame due at every step.
    c.control(pb::ControlRequest { scene_id: id.clone(), mode: 0, real_time_factor: Some(1e6) }).await?;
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
            let on = c.enable_shared_memory(on).await?.into_inner();
            dev_shm_bytes = dev_shm().saturating_sub(shm_before);
            shared_memory_bytes = on.shared_memory_bytes;
            let service = on.service_name.clone();
            before = raster_stats(&mut c, &id).await?;
            let (l, w) = tokio::task::spawn_blocking(move || -> anyhow::Result<(Vec<f64>, Duration)> {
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
            before = raster_stats(&mut c, &id).await?;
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
    let after = raster_stats(&mut c, &id).await?;
    server.stop().await?;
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
async fn raster_stats(c: &mut SimulationClient<Channel>, id: &str) -> anyhow::Result<(u64, f64)> {
    let s = c.get_stats(pb::GetStatsRequest { scene_id: id.into() }).await?.into_inner();
    Ok(s.passes.iter().find(|p| p.name == "raster").map_or((0, 0.0), |p| (p.runs, p.seconds)))
}
