//! SWPZ: the error-bounded height-field codec frames are streamed in.
//!
//! Every decoded value is within the requested bound `e` of the value encoded. Three stages:
//!
//! 1. **Quantise by the bound**: `q = round(v / 2e)`, so `v ≈ 2e·q` to within `e` in exact
//!    arithmetic. Float rounding can break that by an ulp, so the encoder decodes each value
//!    exactly as the decoder will (`(q as f64 · 2e) as f32`) and checks `|decoded − v| ≤ e`
//!    in f64; a value that fails, is not finite, or whose `q` does not fit an `i32` is
//!    *escaped*: stored as its raw f32 bits (and decodes bit-exactly). The bound therefore
//!    holds for every value, not just in exact arithmetic.
//! 2. **Predict** each `q` from its neighbours with the 2D Lorenzo predictor
//!    `q[j][i-1] + q[j-1][i] − q[j-1][i-1]` (zero outside the frame) and keep the residual
//!    `q − prediction`. An escaped cell takes its prediction as its `q` (residual 0), so the
//!    decoder recovers every `q` as the 2D prefix sum of the residuals — two `cumsum`s in
//!    numpy. Arithmetic is wrapping i64 on both sides, so the inverse is exact. On a smooth
//!    field the residuals are mostly 0 and ±1.
//! 3. **Entropy-code**: residuals are zig-zagged into one byte each (`0..=0xFD`); larger
//!    residuals are `0xFE` then an i64, escaped cells `0xFF` then the f32 bits; the byte stream
//!    is compressed with zstd.
//!
//! Each frame decodes on its own: no state is kept between frames, so late joiners and dropped
//! frames need no resync. `clients/python/swp_client/codec.py` is the reference decoder for
//! other languages.
//!
//! # Layout (little-endian)
//!
//! | bytes | field |
//! |---|---|
//! | 4 | magic `SWPZ` |
//! | 1 | version, 1 |
//! | 3 | reserved, 0 |
//! | 4 | `nx` (u32) |
//! | 4 | `ny` (u32) |
//! | 8 | bound `e` (f64): the quantisation step is `2e` |
//! | … | zstd frame of the residual byte stream, row-major `j * nx + i` |

use rayon::prelude::*;

/// Magic bytes that start every SWPZ frame.
pub const MAGIC: &[u8; 4] = b"SWPZ";
const VERSION: u8 = 1;
const HEADER: usize = 24;
/// Residual byte codes at and above this are markers.
const LONG: u8 = 0xFE;
const ESCAPE: u8 = 0xFF;
/// zstd level: the fastest levels already take most of the gain on quantised residuals.
const LEVEL: i32 = 1;
/// Cells per parallel chunk of the encoder (whole rows).
const CHUNK_CELLS: usize = 1 << 16;
/// Largest frame a decoder accepts, in cells: guards against hostile headers.
pub const MAX_CELLS: usize = 1 << 26;

/// Why a frame could not be encoded or decoded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CodecError {
    /// The bound must be a positive finite number.
    #[error("max_error must be positive and finite, got {0}")]
    BadBound(f64),
    /// `data.len()` is not `nx · ny`.
    #[error("{len} values do not fill a {nx} × {ny} frame")]
    Shape {
        /// Columns.
        nx: usize,
        /// Rows.
        ny: usize,
        /// Values given.
        len: usize,
    },
    /// The bytes are not an SWPZ frame of this version, or are cut short.
    #[error("not a valid SWPZ frame: {0}")]
    Corrupt(&'static str),
    /// zstd failed.
    #[error("zstd: {0}")]
    Zstd(String),
}

/// Encodes `data` (`ny` rows of `nx`) so that each value decodes within `max_error`.
pub fn encode(data: &[f32], nx: usize, ny: usize, max_error: f64) -> Result<Vec<u8>, CodecError> {
    if !(max_error.is_finite() && max_error > 0.0) {
        return Err(CodecError::BadBound(max_error));
    }
    if nx.checked_mul(ny) != Some(data.len()) || nx > u32::MAX as usize || ny > u32::MAX as usize {
        return Err(CodecError::Shape { nx, ny, len: data.len() });
    }
    let step = 2.0 * max_error;
    // Stages 1 and 2 run in parallel chunks of whole rows.
    let rows_per_chunk = (CHUNK_CELLS / nx.max(1)).max(1);
    let chunk = rows_per_chunk * nx.max(1);
    // The two-pass path keeps its quantised values in a buffer kept per thread: a fresh 8 MB
    // one per 1024² frame costs more in page faults than the quantisation itself.
    let job = Job { data, nx, ny, max_error, step, chunk };
    SCRATCH.with_borrow_mut(|q| job.encode(q))
}

thread_local! {
    static SCRATCH: std::cell::RefCell<Vec<i64>> = const { std::cell::RefCell::new(Vec::new()) };
    static ZSTD: std::cell::RefCell<Zstd> = std::cell::RefCell::new(Zstd::default());
}

/// Residual streams at least this long are compressed in jobs of this size on zstd's worker
/// threads (its smallest job; a 1024² frame's stream is two): the output is one ordinary
/// zstd frame, the same whatever the number of workers, so any zstd decoder reads it.
const JOB: usize = 512 << 10;

/// The zstd contexts of one encoding thread, made on first use and kept: a context with
/// workers starts its threads once, not per frame.
#[derive(Default)]
struct Zstd {
    one: Option<zstd::bulk::Compressor<'static>>,
    jobs: Option<zstd::bulk::Compressor<'static>>,
}

impl Zstd {
    fn compress(&mut self, stream: &[u8]) -> std::io::Result<Vec<u8>> {
        use zstd::zstd_safe::CParameter;
        let (slot, workers) = if stream.len() < 2 * JOB {
            (&mut self.one, 0)
        } else {
            (&mut self.jobs, std::thread::available_parallelism().map_or(1, |n| n.get()).min(4) as u32)
        };
        let c = match slot {
            Some(c) => c,
            None => {
                let mut c = zstd::bulk::Compressor::new(LEVEL)?;
                if workers > 0 {
                    c.set_parameter(CParameter::NbWorkers(workers))?;
                    c.set_parameter(CParameter::JobSize(JOB as u32))?;
                }
                slot.insert(c)
            }
        };
        c.compress(stream)
    }
}

/// One frame to encode: the field, its shape, the bound and quantisation step, and the
/// cells per parallel chunk (whole rows).
#[derive(Clone, Copy)]
struct Job<'a> {
    data: &'a [f32],
    nx: usize,
    ny: usize,
    max_error: f64,
    step: f64,
    chunk: usize,
}

impl Job<'_> {
    fn encode(&self, q: &mut Vec<i64>) -> Result<Vec<u8>, CodecError> {
        let Job { nx, ny, max_error, .. } = *self;
        let pieces = self.residuals_without_escapes().unwrap_or_else(|| self.residuals(q));
        let stream: Vec<u8> = pieces.concat();
        let packed = ZSTD.with_borrow_mut(|z| z.compress(&stream)).map_err(|e| CodecError::Zstd(e.to_string()))?;
        let mut frame = Vec::with_capacity(HEADER + packed.len());
        frame.extend_from_slice(MAGIC);
        frame.extend_from_slice(&[VERSION, 0, 0, 0]);
        frame.extend_from_slice(&(nx as u32).to_le_bytes());
        frame.extend_from_slice(&(ny as u32).to_le_bytes());
        frame.extend_from_slice(&max_error.to_le_bytes());
        frame.extend_from_slice(&packed);
        Ok(frame)
    }

    /// Stages 1 and 2 fused, for the common frame in which no value is escaped: each parallel
    /// chunk of rows quantises its rows and the one above them into two rolling row buffers and
    /// writes their residual bytes at once, so nothing frame-sized but the byte stream is
    /// written or read. `None` as soon as a chunk meets a value to escape: an escaped cell's `q`
    /// is its prediction, which chains through the rows above, so that frame takes the two-pass
    /// [`residuals`](Self::residuals).
    fn residuals_without_escapes(&self) -> Option<Vec<Vec<u8>>> {
        let Job { data, nx, ny, max_error, step, chunk } = *self;
        let rows_per_chunk = chunk / nx.max(1);
        let inv = 1.0 / step;
        // `move`: the constants are copied into the closure, so the loop keeps them in registers
        // instead of reloading them after every store.
        let quantise_row = move |j: usize, q: &mut [i64]| {
            let mut ok = true;
            for (q, &v) in q.iter_mut().zip(&data[j * nx..(j + 1) * nx]) {
                let (x, fits) = quantise_fast(v, step, inv, max_error);
                *q = x as i64;
                ok &= fits;
            }
            ok
        };
        (0..data.len().div_ceil(chunk.max(1)))
            .into_par_iter()
            .map(|c| {
                let rows = c * rows_per_chunk..((c + 1) * rows_per_chunk).min(ny);
                let (mut above, mut row) = (vec![0i64; nx], vec![0i64; nx]);
                if rows.start > 0 && !quantise_row(rows.start - 1, &mut above) {
                    return None;
                }
                let mut out = Vec::with_capacity(rows.len() * nx + 64);
                for j in rows {
                    if !quantise_row(j, &mut row) {
                        return None;
                    }
                    row_residuals(&mut out, &row, (j > 0).then_some(&above[..]));
                    std::mem::swap(&mut above, &mut row);
                }
                Some(out)
            })
            .collect()
    }

    /// Stages 1 and 2 for any frame, in two passes over the frame's `q` (kept in `q`): escaped
    /// cells are listed in the first and take their predictions in row-major order between the
    /// passes.
    fn residuals(&self, q: &mut Vec<i64>) -> Vec<Vec<u8>> {
        let Job { data, nx, ny, max_error, step, chunk } = *self;
        let cells = data.len();
        // No zeroing: stage 1 writes every cell but the escaped ones, and the escape pass then
        // writes those before anything reads them.
        q.resize(cells, 0);
        let inv = 1.0 / step;
        let escapes: Vec<usize> = q
            .par_chunks_mut(chunk)
            .zip(data.par_chunks(chunk))
            .enumerate()
            .flat_map_iter(|(c, (q, d))| {
                let mut escaped = Vec::new();
                for (k, (q, &v)) in q.iter_mut().zip(d).enumerate() {
                    match quantise(v, step, inv, max_error) {
                        Some(x) => *q = x as i64,
                        None => escaped.push(c * chunk + k),
                    }
                }
                escaped
            })
            .collect();
        // Escaped cells take their prediction, in row-major order (each may depend on earlier ones).
        for &k in &escapes {
            q[k] = predict(q, nx, k / nx, k % nx);
        }
        // Stage 2 in the same chunks: a row's residuals need only its own and the previous row's q.
        let rows_per_chunk = chunk / nx.max(1);
        (0..cells.div_ceil(chunk.max(1)))
            .into_par_iter()
            .map(|c| {
                let rows = c * rows_per_chunk..((c + 1) * rows_per_chunk).min(ny);
                let mut out = Vec::with_capacity(rows.len() * nx + 64);
                let mut esc = escapes[escapes.partition_point(|&k| k < rows.start * nx)..].iter().peekable();
                for j in rows {
                    let row = &q[j * nx..(j + 1) * nx];
                    let above = (j > 0).then(|| &q[(j - 1) * nx..j * nx]);
                    if esc.peek().is_none_or(|&&k| k >= (j + 1) * nx) {
                        row_residuals(&mut out, row, above);
                        continue;
                    }
                    for i in 0..nx {
                        if esc.next_if_eq(&&(j * nx + i)).is_some() {
                            out.push(ESCAPE);
                            out.extend_from_slice(&data[j * nx + i].to_bits().to_le_bytes());
                        } else {
                            push_residual(&mut out, row[i].wrapping_sub(lorenzo(row, above, i)));
                        }
                    }
                }
                out
            })
            .collect()
    }
}

/// The residual bytes of a row without escaped cells.
fn row_residuals(out: &mut Vec<u8>, row: &[i64], above: Option<&[i64]>) {
    if !short_residuals(out, row, above) {
        for i in 0..row.len() {
            push_residual(out, row[i].wrapping_sub(lorenzo(row, above, i)));
        }
    }
}

/// A decoded frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Decoded {
    /// Columns.
    pub nx: usize,
    /// Rows.
    pub ny: usize,
    /// The bound the values keep.
    pub max_error: f64,
    /// Values, row-major.
    pub data: Vec<f32>,
}

/// Decodes one SWPZ frame.
pub fn decode(frame: &[u8]) -> Result<Decoded, CodecError> {
    if frame.len() < HEADER || &frame[..4] != MAGIC {
        return Err(CodecError::Corrupt("missing SWPZ header"));
    }
    if frame[4] != VERSION {
        return Err(CodecError::Corrupt("unknown version"));
    }
    let u32_at = |k: usize| u32::from_le_bytes(frame[k..k + 4].try_into().expect("4 bytes")) as usize;
    let (nx, ny) = (u32_at(8), u32_at(12));
    let max_error = f64::from_le_bytes(frame[16..24].try_into().expect("8 bytes"));
    let cells = nx.checked_mul(ny).filter(|&c| c <= MAX_CELLS).ok_or(CodecError::Corrupt("frame too large"))?;
    if !(max_error.is_finite() && max_error > 0.0) {
        return Err(CodecError::Corrupt("bad bound"));
    }
    let stream = zstd::bulk::decompress(&frame[HEADER..], cells * 9).map_err(|e| CodecError::Zstd(e.to_string()))?;
    let step = 2.0 * max_error;
    let mut q = vec![0i64; cells];
    let mut data = vec![0f32; cells];
    let mut bytes = stream.iter().copied();
    for j in 0..ny {
        let (done, rest) = q.split_at_mut(j * nx);
        let above = (j > 0).then(|| &done[(j - 1) * nx..]);
        let row = &mut rest[..nx];
        for i in 0..nx {
            let k = j * nx + i;
            let prediction = lorenzo(row, above, i);
            let code = bytes.next().ok_or(CodecError::Corrupt("stream cut short"))?;
            match code {
                ESCAPE => {
                    data[k] = f32::from_bits(u32::from_le_bytes(take(&mut bytes)?));
                    row[i] = prediction;
                    continue;
                }
                LONG => row[i] = prediction.wrapping_add(i64::from_le_bytes(take(&mut bytes)?)),
                z => row[i] = prediction.wrapping_add(unzigzag(z)),
            }
            let value = i32::try_from(row[i]).map_err(|_| CodecError::Corrupt("quantised value out of range"))?;
            data[k] = dequantise(value, step);
        }
    }
    if bytes.next().is_some() {
        return Err(CodecError::Corrupt("trailing bytes"));
    }
    Ok(Decoded { nx, ny, max_error, data })
}

/// The next `N` bytes of the residual stream.
fn take<const N: usize>(bytes: &mut impl Iterator<Item = u8>) -> Result<[u8; N], CodecError> {
    let mut b = [0u8; N];
    for x in &mut b {
        *x = bytes.next().ok_or(CodecError::Corrupt("stream cut short"))?;
    }
    Ok(b)
}

/// Appends the residual bytes of a row without escapes when each fits one byte, as the
/// general loop would (same Lorenzo prediction, wrapping arithmetic); otherwise leaves `out`
/// as it was and returns false.
fn short_residuals(out: &mut Vec<u8>, row: &[i64], above: Option<&[i64]>) -> bool {
    let Some(&first) = row.first() else { return true };
    let base = out.len();
    out.resize(base + row.len(), 0);
    let bytes = &mut out[base..];
    let mut wide = 0u64;
    let mut put = |b: &mut u8, r: i64| {
        let z = zigzag(r);
        wide |= (z >= LONG as u64) as u64;
        *b = z as u8;
    };
    match above {
        None => {
            put(&mut bytes[0], first);
            for (b, w) in bytes[1..].iter_mut().zip(row.windows(2)) {
                put(b, w[1].wrapping_sub(w[0]));
            }
        }
        Some(a) => {
            put(&mut bytes[0], first.wrapping_sub(a[0]));
            for ((b, w), v) in bytes[1..].iter_mut().zip(row.windows(2)).zip(a.windows(2)) {
                put(b, w[1].wrapping_sub(w[0].wrapping_add(v[1]).wrapping_sub(v[0])));
            }
        }
    }
    if wide != 0 {
        out.truncate(base);
    }
    wide == 0
}

/// `q ≈ v / step` (`inv = 1 / step`) where `dequantise(q)` is within `bound` of `v`, else
/// `None`. Any `q` that passes the check is correct, since the decoder only dequantises: so a
/// multiply and a truncating cast (no division, no libm `round`) do, with the check catching
/// the rare value they round the wrong way.
#[inline]
fn quantise(v: f32, step: f64, inv: f64, bound: f64) -> Option<i32> {
    let (q, ok) = quantise_fast(v, step, inv, bound);
    ok.then_some(q)
}

/// [`quantise`] without branches: `(q, true)` where it gives `Some(q)`, `(_, false)` where it
/// gives `None` (not finite, or too large for the residual arithmetic, or off by more than the
/// bound).
#[inline(always)]
fn quantise_fast(v: f32, step: f64, inv: f64, bound: f64) -> (i32, bool) {
    let x = v as f64 * inv;
    let in_range = x.abs() < i32::MAX as f64; // false for NaN
    let x = if in_range { x } else { 0.0 };
    let q = (x + 0.5f64.copysign(x)) as i32;
    (q, in_range && (dequantise(q, step) as f64 - v as f64).abs() <= bound)
}

#[inline]
fn dequantise(q: i32, step: f64) -> f32 {
    (q as f64 * step) as f32
}

/// 2D Lorenzo prediction of cell `(i, j)` from the cells before it in row-major order.
#[inline]
fn predict(q: &[i64], nx: usize, j: usize, i: usize) -> i64 {
    let above = (j > 0).then(|| &q[(j - 1) * nx..j * nx]);
    lorenzo(&q[j * nx..(j + 1) * nx], above, i)
}

/// The same prediction of column `i` from its row and the row above (none on row 0).
#[inline]
fn lorenzo(row: &[i64], above: Option<&[i64]>, i: usize) -> i64 {
    let left = if i > 0 { row[i - 1] } else { 0 };
    match above {
        Some(a) => left.wrapping_add(a[i]).wrapping_sub(if i > 0 { a[i - 1] } else { 0 }),
        None => left,
    }
}

#[inline]
fn push_residual(out: &mut Vec<u8>, r: i64) {
    let z = zigzag(r);
    if z < LONG as u64 {
        out.push(z as u8);
    } else {
        out.push(LONG);
        out.extend_from_slice(&r.to_le_bytes());
    }
}

/// Zig-zag code of a residual: 0, −1, 1, −2, … → 0, 1, 2, 3, ….
#[inline(always)]
fn zigzag(r: i64) -> u64 {
    (r as u64).wrapping_shl(1) ^ ((r >> 63) as u64)
}

#[inline]
fn unzigzag(z: u8) -> i64 {
    let z = z as i64;
    (z >> 1) ^ -(z & 1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn round_trip(data: &[f32], nx: usize, ny: usize, e: f64) -> Vec<f32> {
        let frame = encode(data, nx, ny, e).unwrap();
        let d = decode(&frame).unwrap();
        assert_eq!((d.nx, d.ny), (nx, ny));
        for (k, (&a, &b)) in data.iter().zip(&d.data).enumerate() {
            if a.is_finite() {
                assert!((a as f64 - b as f64).abs() <= e, "cell {k}: {a} decoded as {b}, bound {e}");
            } else {
                assert_eq!(a.to_bits(), b.to_bits(), "cell {k}: non-finite values are kept exactly");
            }
        }
        d.data
    }

    /// A smooth wave over `nx × ny` cells with wave numbers `kx`, `ky` per cell, plus `extra(k)`.
    fn wave(nx: usize, ny: usize, kx: f32, ky: f32, extra: impl Fn(usize) -> f32) -> Vec<f32> {
        (0..nx * ny)
            .map(|k| {
                let (i, j) = ((k % nx) as f32, (k / nx) as f32);
                0.5 + 0.1 * (i * kx).sin() * (j * ky).cos() + extra(k)
            })
            .collect()
    }

    #[test]
    fn smooth_field_compresses_and_keeps_the_bound() {
        let (nx, ny) = (256, 256);
        let data = wave(nx, ny, 0.05, 0.03, |_| 0.0);
        round_trip(&data, nx, ny, 1e-3);
        let frame = encode(&data, nx, ny, 1e-3).unwrap();
        let ratio = (data.len() * 4) as f64 / frame.len() as f64;
        assert!(ratio > 10.0, "a smooth field compresses more than 10×, got {ratio:.1}×");
    }

    #[test]
    fn large_frames_compress_in_jobs_the_same_every_time() {
        // 1024² cells: a residual stream of at least a megabyte, compressed in zstd jobs.
        let (nx, ny) = (1024, 1024);
        let data = wave(nx, ny, 0.013, 0.007, |k| if (k * 7919) % 1013 == 0 { 0.3 } else { 0.0 });
        round_trip(&data, nx, ny, 1e-4);
        let frames: Vec<Vec<u8>> = (0..3).map(|_| encode(&data, nx, ny, 1e-4).unwrap()).collect();
        assert!(frames.iter().all(|f| *f == frames[0]), "encoding the same frame twice gave different bytes");
        let other = std::thread::spawn(move || encode(&data, nx, ny, 1e-4).unwrap()).join().unwrap();
        assert!(other == frames[0], "another thread's contexts encode the same frame differently");
    }

    #[test]
    fn adversarial_values_round_trip() {
        let e = 1e-4;
        let data = [0.0, -0.0, f32::MAX, f32::MIN, f32::MIN_POSITIVE, 1e30, -1e30, f32::NAN, f32::INFINITY, 1e-30];
        round_trip(&data, data.len(), 1, e);
        // A tiny bound near large values: the quantum 2e is below the f32 ulp of 1000.
        round_trip(&[1000.0, 1000.0001, 999.9999, 1000.5], 2, 2, 1e-7);
        // Residuals that overflow i32 between neighbours.
        round_trip(&[2.0e5, -2.0e5, 2.0e5, -2.0e5], 4, 1, 1e-4);
    }

    #[test]
    fn empty_and_single_frames() {
        round_trip(&[], 0, 0, 1e-3);
        round_trip(&[], 7, 0, 1e-3);
        round_trip(&[], 0, 7, 1e-3);
        round_trip(&[0.25], 1, 1, 1e-3);
    }

    #[test]
    fn bad_input_is_named() {
        assert_eq!(encode(&[0.0], 1, 1, 0.0), Err(CodecError::BadBound(0.0)));
        assert!(matches!(encode(&[0.0], 1, 1, f64::NAN), Err(CodecError::BadBound(_))));
        assert_eq!(encode(&[0.0; 3], 2, 2, 1e-3), Err(CodecError::Shape { nx: 2, ny: 2, len: 3 }));
        assert!(matches!(decode(b"nope"), Err(CodecError::Corrupt(_))));
        let mut frame = encode(&[1.0; 16], 4, 4, 1e-3).unwrap();
        frame.truncate(frame.len() - 2);
        assert!(decode(&frame).is_err(), "a truncated frame is an error, not garbage");
        let mut huge = encode(&[1.0], 1, 1, 1e-3).unwrap();
        huge[8..16].copy_from_slice(&[0xff; 8]);
        assert_eq!(decode(&huge), Err(CodecError::Corrupt("frame too large")));
    }

    fn field() -> impl Strategy<Value = (usize, usize, Vec<f32>)> {
        (1usize..24, 1usize..24).prop_flat_map(|(nx, ny)| {
            let value = prop_oneof![
                4 => -10.0f32..10.0,
                1 => any::<f32>(),
                1 => Just(0.0f32),
                1 => prop::sample::select(vec![1e6f32, -1e6, 3.0e9, f32::NAN, f32::INFINITY]),
            ];
            (Just(nx), Just(ny), prop::collection::vec(value, nx * ny))
        })
    }

    proptest! {
        #[test]
        fn random_fields_round_trip_within_the_bound((nx, ny, data) in field(), e in prop::sample::select(vec![1e-7, 1e-4, 1e-3, 0.5])) {
            round_trip(&data, nx, ny, e);
        }

        #[test]
        fn steps_and_spikes_round_trip(nx in 1usize..40, ny in 1usize..40, level in -100.0f32..100.0, spike in -1e7f32..1e7) {
            let mut data: Vec<f32> = (0..nx * ny).map(|k| if k % nx < nx / 2 { level } else { -level }).collect();
            data[(nx * ny) / 2] = spike;
            round_trip(&data, nx, ny, 1e-3);
        }
    }
}
