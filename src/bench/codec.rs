//! `swp bench codec`: ratio and speed of the SWPZ height-field codec on frames of a simulated
//! pond, at a choice of frame sizes and error bounds. Real frames, not noise: the codec's
//! predictor is built for smooth water surfaces, and its ratio on them is the figure that
//! decides a stream's bandwidth.

use std::fmt;
use std::path::PathBuf;
use std::time::Instant;

use serde::Serialize;

use super::{median, BenchError};
use crate::field::{codec, HeightField, RasterSpec};
use crate::input::{self, ArgError};
use crate::scene::RasterMode;
use crate::solver::{CpuSolver, Solver};

/// The largest frame side the benchmark takes: a 8192² field is 256 MiB of floats.
const MAX_SIZE: usize = 8192;

/// Simulated seconds of the pond before its frames are taken, so that they hold the boat's
/// waves and not a still surface.
const POND_SECONDS: f64 = 2.0;

/// What to measure.
#[derive(Debug, Clone)]
pub struct CodecArgs {
    /// Frame sizes (square), cells.
    pub sizes: Vec<usize>,
    /// Error bounds, m.
    pub bounds: Vec<f64>,
    /// Timed repetitions (the median is reported).
    pub reps: usize,
    /// Where to also write each field as `field-N.f32` (little-endian, row-major), for
    /// `scripts/bench_zfp.py` to compress the same frames.
    pub dump: Option<PathBuf>,
}

impl CodecArgs {
    /// Refuses sizes outside `1..=8192` and bounds that are not positive.
    pub fn check(&self) -> Result<(), ArgError> {
        input::sizes("--sizes", &self.sizes, MAX_SIZE)?;
        input::all_positive("--bounds", &self.bounds)
    }
}

/// One row of `swp bench codec` (`--json` prints a list of these).
#[derive(Debug, Clone, Serialize)]
pub struct CodecBench {
    /// Frame width and height, cells.
    pub size: usize,
    /// Requested bound, m.
    pub max_error: f64,
    /// Raw float32 bytes.
    pub raw_bytes: usize,
    /// SWPZ bytes.
    pub encoded_bytes: usize,
    /// `raw_bytes / encoded_bytes`.
    pub ratio: f64,
    /// Median encode time, ms.
    pub encode_ms: f64,
    /// Median decode time, ms.
    pub decode_ms: f64,
    /// Largest decoding error measured, m.
    pub measured_max_error: f64,
}

/// Every size at every bound, in the order asked for.
#[derive(Debug, Clone, Serialize)]
#[serde(transparent)]
pub struct CodecReport(pub Vec<CodecBench>);

/// Checks `args`, simulates the pond, writes the dump if asked, and times every size at
/// every bound.
pub fn run(args: &CodecArgs) -> Result<CodecReport, BenchError> {
    args.check()?;
    let fields = codec_fields(POND_SECONDS, &args.sizes)?;
    if let Some(dir) = &args.dump {
        std::fs::create_dir_all(dir).map_err(BenchError::io("creating", dir))?;
        for f in &fields {
            let bytes: Vec<u8> = f.data.iter().flat_map(|v| v.to_le_bytes()).collect();
            let path = dir.join(format!("field-{}.f32", f.nx));
            std::fs::write(&path, bytes).map_err(BenchError::io("writing", &path))?;
        }
    }
    let rows = fields.iter().flat_map(|f| args.bounds.iter().map(move |&e| time_codec(f, e, args.reps))).collect();
    Ok(CodecReport(rows))
}

/// The height fields the benchmark compresses: the `pond-boat` preset simulated for
/// `seconds` on the CPU, rastered over its whole 4 m domain at each of `sizes`² cells.
fn codec_fields(seconds: f64, sizes: &[usize]) -> Result<Vec<HeightField>, BenchError> {
    let scene = crate::scene::preset("pond-boat").expect("built in").scene().expect("presets are valid");
    let mut solver = CpuSolver::new(&scene).expect("presets seed");
    solver.advance_to(seconds, &mut |_| {})?;
    let (lo, hi) = scene.output_region();
    sizes
        .iter()
        .map(|&n| {
            let cell = (hi[0] - lo[0]) / n as f64;
            let spec = RasterSpec {
                origin: lo.into(),
                cell,
                nx: n,
                ny: n,
                mode: RasterMode::Normalized,
                height: Default::default(),
            };
            Ok(solver.raster(&spec)?)
        })
        .collect()
}

/// Encodes and decodes `field` `reps` times at `max_error` (positive: checked by the
/// arguments); medians of the times.
fn time_codec(field: &HeightField, max_error: f64, reps: usize) -> CodecBench {
    let (mut enc, mut dec) = (Vec::new(), Vec::new());
    let mut frame = Vec::new();
    let mut decoded = Vec::new();
    for _ in 0..reps.max(1) {
        let t = Instant::now();
        frame = codec::encode(&field.data, field.nx, field.ny, max_error).expect("a valid field");
        enc.push(t.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        decoded = codec::decode(&frame).expect("our own frame").data;
        dec.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let worst = field.data.iter().zip(&decoded).map(|(a, b)| (*a as f64 - *b as f64).abs()).fold(0.0, f64::max);
    let raw = field.data.len() * 4;
    CodecBench {
        size: field.nx,
        max_error,
        raw_bytes: raw,
        encoded_bytes: frame.len(),
        ratio: raw as f64 / frame.len() as f64,
        encode_ms: median(enc),
        decode_ms: median(dec),
        measured_max_error: worst,
    }
}

/// A Markdown table, one row per size and bound, ready to paste into the docs.
impl fmt::Display for CodecReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "| frame | bound | raw | SWPZ | ratio | encode | decode | max error |")?;
        writeln!(f, "|---|---|---|---|---|---|---|---|")?;
        for r in &self.0 {
            writeln!(
                f,
                "| {0}² | {1} mm | {2} kB | {3:.1} kB | {4:.1}× | {5:.2} ms | {6:.2} ms | {7:.3} mm |",
                r.size,
                r.max_error * 1e3,
                r.raw_bytes / 1024,
                r.encoded_bytes as f64 / 1024.0,
                r.ratio,
                r.encode_ms,
                r.decode_ms,
                r.measured_max_error * 1e3
            )?;
        }
        Ok(())
    }
}
