//! How every benchmark summarises repeated timings, so that their reports agree on what a
//! "median" or a "p99" is.

use serde::Serialize;

use crate::solver::PassStat;

/// The median of timings (the upper one of an even count), as every benchmark reports them.
/// `v` must not be empty.
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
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

/// The passes that ran between two readings of a solver's statistics, with their runs and
/// seconds in between: what a timed block cost, without its warm-up.
pub fn passes_since(before: &[PassStat], after: Vec<PassStat>) -> Vec<PassStat> {
    after
        .into_iter()
        .map(|p| {
            let old = before.iter().find(|b| b.name == p.name);
            PassStat {
                name: p.name,
                runs: p.runs - old.map_or(0, |b| b.runs),
                seconds: p.seconds - old.map_or(0.0, |b| b.seconds),
                dispatches: p.dispatches - old.map_or(0, |b| b.dispatches),
                commands: p.commands - old.map_or(0, |b| b.commands),
            }
        })
        .filter(|p| p.runs > 0)
        .collect()
}
