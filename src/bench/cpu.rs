//! Where a benchmark's CPU time goes: this process's threads, grouped by what they do, from
//! the scheduler's own accounting in `/proc/self/task/*/schedstat` (Linux; elsewhere there
//! is no split to report).

use std::collections::HashMap;
use std::time::Instant;

use serde::Serialize;

use crate::threads;

/// Nanoseconds on a CPU so far of each thread, by thread id, with its name.
#[derive(Debug, Clone)]
pub struct Sample {
    at: Instant,
    threads: HashMap<u64, (String, u64)>,
}

/// Reads every thread's CPU time, or `None` where `/proc` does not give it.
pub fn sample() -> Option<Sample> {
    let at = Instant::now();
    let mut threads = HashMap::new();
    for entry in std::fs::read_dir("/proc/self/task").ok()? {
        let Ok(entry) = entry else { continue };
        let dir = entry.path();
        let Some(tid) = dir.file_name().and_then(|n| n.to_str()).and_then(|n| n.parse().ok()) else { continue };
        // A thread that ended between the listing and the reads is simply not counted.
        let (Ok(comm), Ok(stat)) =
            (std::fs::read_to_string(dir.join("comm")), std::fs::read_to_string(dir.join("schedstat")))
        else {
            continue;
        };
        let Some(ns) = stat.split_whitespace().next().and_then(|v| v.parse().ok()) else { continue };
        threads.insert(tid, (comm.trim_end().to_string(), ns));
    }
    Some(Sample { at, threads })
}

/// CPU cores kept busy (CPU seconds per wall second), by what the threads do.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Split {
    /// The solver's pool (`swp-solver-N`).
    pub solver: f64,
    /// The scene's worker thread: commands, frame rasters, the stepping loop.
    pub scene: f64,
    /// The scene's frame encoder.
    pub encoder: f64,
    /// The daemon's gRPC runtime (`swpd-net`).
    pub network: f64,
    /// The load generator's runtime (`swp-load`).
    pub generator: f64,
    /// Everything else in the process.
    pub other: f64,
}

impl Split {
    /// What each group used between `a` and `b`, for the scene `scene_id`.
    pub fn between(a: &Sample, b: &Sample, scene_id: &str) -> Split {
        let wall = b.at.duration_since(a.at).as_secs_f64().max(1e-9);
        let (scene, encoder) = (threads::comm(&threads::scene(scene_id)), threads::comm(&threads::encoder(scene_id)));
        let mut s = Split::default();
        for (tid, (name, ns)) in &b.threads {
            let before = a.threads.get(tid).map_or(0, |t| t.1);
            let cores = ns.saturating_sub(before) as f64 / 1e9 / wall;
            let group = match name.as_str() {
                n if n.starts_with(threads::POOL_PREFIX) => &mut s.solver,
                n if n == scene => &mut s.scene,
                n if n == encoder => &mut s.encoder,
                n if n == threads::NETWORK => &mut s.network,
                n if n == threads::LOAD_GENERATOR => &mut s.generator,
                _ => &mut s.other,
            };
            *group += cores;
        }
        s
    }

    /// The mean of `splits`, weighted equally.
    pub fn mean(splits: &[Split]) -> Split {
        let n = splits.len().max(1) as f64;
        let sum = |f: fn(&Split) -> f64| splits.iter().map(f).sum::<f64>() / n;
        Split {
            solver: sum(|s| s.solver),
            scene: sum(|s| s.scene),
            encoder: sum(|s| s.encoder),
            network: sum(|s| s.network),
            generator: sum(|s| s.generator),
            other: sum(|s| s.other),
        }
    }
}
