//! SWPZ: the error-bounded height-field codec frames are streamed in.
//!
//! Every decoded value is within the requested bound `e` of the value encoded. Three stages:
//!
//! 1. **Quantise by the bound**: `q = round(v / s)` with a step `s` a little under `2e`, so
//!    `v ≈ s·q` to within `e` in exact arithmetic. Float rounding can break that by an ulp,
//!    so the encoder decodes each value exactly as the decoder will (`(q as f32) · s`, in f32)
//!    and checks the error against `e`; a value that fails, is not finite, or whose `q` does
//!    not fit an `i32` is *escaped*: stored as its raw f32 bits (and decodes bit-exactly). The
//!    bound therefore holds for every value, not just in exact arithmetic; how the check stays
//!    exact and why `s` is under `2e` is told at [`Quantiser`].
//! 2. **Predict** each `q` from its neighbours with the 2D Lorenzo predictor
//!    `q[j][i-1] + q[j-1][i] − q[j-1][i-1]` (zero outside the frame) and keep the residual
//!    `q − prediction`. An escaped cell takes its prediction as its `q` (residual 0), so the
//!    decoder recovers every `q` as the 2D prefix sum of the residuals — two `cumsum`s in
//!    numpy. Arithmetic is wrapping i32 on both sides: the prefix sum inverts the residuals
//!    exactly in that ring, and every `q` that is not escaped fits an i32.
//! 3. **Entropy-code**: on a smooth field nine residuals in ten are 0 and nearly all the rest
//!    ±1, so each cell gets a 2-bit *symbol*, four to a byte: 0, 1 and 2 are the zig-zag codes
//!    of the residuals 0, −1 and +1, and 3 says "see the codes section", which holds one byte
//!    per such cell: the zig-zag code (3..=0xFD) of a larger residual, `0xFE` for a residual
//!    whose 4 bytes are in the payload section, or `0xFF` for an escaped cell, whose f32 bits
//!    are. The three sections are compressed as one zstd frame. Packing first gives zstd a
//!    quarter of the bytes to match: against one byte per residual, zstd ran 2.3× faster and
//!    the frames came out a third smaller.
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
//! | 1 | version, 2 |
//! | 3 | reserved, 0 |
//! | 4 | `nx` (u32) |
//! | 4 | `ny` (u32) |
//! | 8 | bound `e` (f64) the encoder kept |
//! | 4 | quantisation step `s` (f32, positive, finite): a value decodes as `(q as f32) · s` |
//! | … | one zstd frame of the sections below |
//!
//! The sections, in cell order `k = j * nx + i` (row-major):
//!
//! | bytes | section |
//! |---|---|
//! | `ceil(nx·ny / 4)` | symbols: cell `k` in bits `2(k mod 4)` of byte `k / 4`; unused bits 0 |
//! | one per symbol 3 | codes: 3..=0xFD, `0xFE` (long residual) or `0xFF` (escaped) |
//! | 4 per code ≥ `0xFE` | payload: the residual (i32) or the value's f32 bits |

use rayon::prelude::*;

/// Magic bytes that start every SWPZ frame.
pub const MAGIC: &[u8; 4] = b"SWPZ";
const VERSION: u8 = 2;
const HEADER: usize = 28;
/// The symbol of a cell whose code is in the codes section; smaller symbols are codes.
const OTHER: u8 = 3;
/// Codes at and above this carry a payload.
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

/// The most bytes a frame of `cells` values can take, whatever the values: every cell escaped
/// (a quarter byte of symbol, a code byte and four payload bytes) and zstd's worst-case
/// expansion of that. What the daemon charges a stream against `limits.max_stream_bytes`.
pub fn max_encoded_len(cells: usize) -> usize {
    let sections = cells.div_ceil(4) + 5 * cells;
    HEADER + zstd::zstd_safe::compress_bound(sections)
}

/// Encodes `data` (`ny` rows of `nx`) so that each value decodes within `max_error`.
pub fn encode(data: &[f32], nx: usize, ny: usize, max_error: f64) -> Result<Vec<u8>, CodecError> {
    if !(max_error.is_finite() && max_error > 0.0) {
        return Err(CodecError::BadBound(max_error));
    }
    if nx.checked_mul(ny) != Some(data.len()) || nx > u32::MAX as usize || ny > u32::MAX as usize {
        return Err(CodecError::Shape { nx, ny, len: data.len() });
    }
    // Stages 1 and 2 run in parallel chunks of whole rows; a multiple of four rows, so that
    // every chunk but the last packs whole symbol bytes.
    let rows = (CHUNK_CELLS / nx.max(1)).max(1).next_multiple_of(4);
    let quantiser = Quantiser::new(max_error);
    let job = Job { data, nx, ny, quantiser, rows };
    // The two-pass path keeps its quantised values in a buffer kept per thread: a fresh 4 MB
    // one per 1024² frame costs more in page faults than the quantisation itself.
    let chunks = job.chunks_without_escapes().unwrap_or_else(|| SCRATCH.with_borrow_mut(|q| job.chunks(q)));
    let sections = Coded::join(&chunks);
    let packed = ZSTD.with_borrow_mut(|z| z.compress(&sections)).map_err(|e| CodecError::Zstd(e.to_string()))?;
    let mut frame = Vec::with_capacity(HEADER + packed.len());
    frame.extend_from_slice(MAGIC);
    frame.extend_from_slice(&[VERSION, 0, 0, 0]);
    frame.extend_from_slice(&(nx as u32).to_le_bytes());
    frame.extend_from_slice(&(ny as u32).to_le_bytes());
    frame.extend_from_slice(&max_error.to_le_bytes());
    frame.extend_from_slice(&quantiser.step.to_le_bytes());
    frame.extend_from_slice(&packed);
    Ok(frame)
}

thread_local! {
    static SCRATCH: std::cell::RefCell<Vec<i32>> = const { std::cell::RefCell::new(Vec::new()) };
    static ZSTD: std::cell::RefCell<Zstd> = std::cell::RefCell::new(Zstd::default());
}

/// Section bytes at least this long are compressed in jobs of this size on zstd's worker
/// threads (its smallest job; a 2048² frame's sections are two): the output is one ordinary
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

/// One frame to encode: the field, its shape, its quantiser and the rows per parallel chunk.
#[derive(Clone, Copy)]
struct Job<'a> {
    data: &'a [f32],
    nx: usize,
    ny: usize,
    quantiser: Quantiser,
    rows: usize,
}

impl Job<'_> {
    /// The rows of chunk `c`.
    fn rows_of(&self, c: usize) -> std::ops::Range<usize> {
        c * self.rows..((c + 1) * self.rows).min(self.ny)
    }

    fn chunk_count(&self) -> usize {
        self.ny.div_ceil(self.rows)
    }

    /// Stages 1 and 2 fused, for the common frame in which no value is escaped: each parallel
    /// chunk of rows quantises its rows and the one above them into two rolling row buffers and
    /// codes them at once, so nothing frame-sized is written. `None` as soon as a chunk meets a
    /// value to escape: an escaped cell's `q` is its prediction, which chains through the rows
    /// above, so that frame takes the two-pass [`chunks`](Self::chunks).
    fn chunks_without_escapes(&self) -> Option<Vec<Coded>> {
        let Job { data, nx, quantiser, .. } = *self;
        // `move`: the quantiser is copied into the closure, so the loop keeps it in registers
        // instead of reloading it after every store.
        let quantise_row = move |j: usize, q: &mut [i32]| {
            let mut ok = true;
            for (q, &v) in q.iter_mut().zip(&data[j * nx..(j + 1) * nx]) {
                let (x, fits) = quantiser.quantise_fast(v);
                *q = x;
                ok &= fits;
            }
            ok
        };
        (0..self.chunk_count())
            .into_par_iter()
            .map(|c| {
                let rows = self.rows_of(c);
                let (mut above, mut row) = (vec![0i32; nx], vec![0i32; nx]);
                if rows.start > 0 && !quantise_row(rows.start - 1, &mut above) {
                    return None;
                }
                let mut coded = Coded::new(rows.len() * nx);
                for (r, j) in rows.enumerate() {
                    if !quantise_row(j, &mut row) {
                        return None;
                    }
                    coded.row(r * nx, &row, (j > 0).then_some(&above[..]), &[], &data[j * nx..(j + 1) * nx]);
                    std::mem::swap(&mut above, &mut row);
                }
                Some(coded.pack())
            })
            .collect()
    }

    /// Stages 1 and 2 for any frame, in two passes over the frame's `q` (kept in `q`): escaped
    /// cells are listed in the first and take their predictions in row-major order between the
    /// passes.
    fn chunks(&self, q: &mut Vec<i32>) -> Vec<Coded> {
        let Job { data, nx, quantiser, .. } = *self;
        let cells = data.len();
        let chunk = self.rows * nx.max(1);
        // No zeroing: stage 1 writes every cell but the escaped ones, and the escape pass then
        // writes those before anything reads them.
        q.resize(cells, 0);
        let escapes: Vec<usize> = q
            .par_chunks_mut(chunk)
            .zip(data.par_chunks(chunk))
            .enumerate()
            .flat_map_iter(|(c, (q, d))| {
                let mut escaped = Vec::new();
                for (k, (q, &v)) in q.iter_mut().zip(d).enumerate() {
                    match quantiser.quantise(v) {
                        Some(x) => *q = x,
                        None => escaped.push(c * chunk + k),
                    }
                }
                escaped
            })
            .collect();
        // Escaped cells take their prediction, in row-major order (each may depend on earlier ones).
        for &k in &escapes {
            let (j, i) = (k / nx, k % nx);
            let above = (j > 0).then(|| &q[(j - 1) * nx..j * nx]);
            q[k] = lorenzo(&q[j * nx..(j + 1) * nx], above, i);
        }
        // Stage 2 in the same chunks: a row's residuals need only its own and the previous row's q.
        (0..self.chunk_count())
            .into_par_iter()
            .map(|c| {
                let rows = self.rows_of(c);
                let mut coded = Coded::new(rows.len() * nx);
                let first = escapes.partition_point(|&k| k < rows.start * nx);
                let mut esc = &escapes[first..];
                for (r, j) in rows.enumerate() {
                    let here = esc.partition_point(|&k| k < (j + 1) * nx);
                    let row = &q[j * nx..(j + 1) * nx];
                    let above = (j > 0).then(|| &q[(j - 1) * nx..j * nx]);
                    coded.row(r * nx, row, above, &esc[..here], &data[j * nx..(j + 1) * nx]);
                    esc = &esc[here..];
                }
                coded.pack()
            })
            .collect()
    }
}

/// The coded cells of a chunk of rows. While its rows are coded, `codes` holds one code per
/// cell (its zig-zag residual, at most [`LONG`], or [`ESCAPE`]) and `payload` the payloads in
/// cell order; [`pack`](Self::pack) turns the codes into the symbols and the codes section.
struct Coded {
    symbols: Vec<u8>,
    codes: Vec<u8>,
    payload: Vec<u8>,
}

impl Coded {
    fn new(cells: usize) -> Self {
        Coded { symbols: Vec::new(), codes: vec![0; cells], payload: Vec::new() }
    }

    /// Codes the row that starts at cell `start` of the chunk: its `q` (`row`), the row above
    /// (none on row 0), the frame indices of its escaped cells and its values.
    fn row(&mut self, start: usize, row: &[i32], above: Option<&[i32]>, escaped: &[usize], values: &[f32]) {
        let nx = row.len();
        let codes = &mut self.codes[start..start + nx];
        row_codes(codes, row, above);
        for &k in escaped {
            codes[k % nx] = ESCAPE;
        }
        if codes.iter().fold(0, |m, &c| m.max(c)) >= LONG {
            for (i, &c) in codes.iter().enumerate() {
                match c {
                    LONG => self.payload.extend_from_slice(&row[i].wrapping_sub(lorenzo(row, above, i)).to_le_bytes()),
                    ESCAPE => self.payload.extend_from_slice(&values[i].to_bits().to_le_bytes()),
                    _ => {}
                }
            }
        }
    }

    /// Packs the codes into four symbols a byte, keeping those of [`OTHER`] cells, in order.
    fn pack(mut self) -> Self {
        let symbol = |c: &[u8]| c.iter().rev().fold(0, |b, &x| b << 2 | x.min(OTHER));
        let whole = self.codes.chunks_exact(4);
        let rest = whole.remainder();
        self.symbols = whole.map(symbol).collect();
        if !rest.is_empty() {
            self.symbols.push(symbol(rest));
        }
        // The codes of other cells, found a block at a time: most blocks hold none.
        let mut kept = 0;
        for block in (0..self.codes.len()).step_by(32) {
            let end = (block + 32).min(self.codes.len());
            if self.codes[block..end].iter().fold(0, |m, &c| m.max(c)) >= OTHER {
                for k in block..end {
                    let c = self.codes[k];
                    self.codes[kept] = c;
                    kept += (c >= OTHER) as usize;
                }
            }
        }
        self.codes.truncate(kept);
        self
    }

    /// The sections of a frame from its chunks, in order.
    fn join(chunks: &[Coded]) -> Vec<u8> {
        let len = chunks.iter().map(|c| c.symbols.len() + c.codes.len() + c.payload.len()).sum();
        let mut out = Vec::with_capacity(len);
        let sections: [fn(&Coded) -> &[u8]; 3] = [|c| &c.symbols, |c| &c.codes, |c| &c.payload];
        for section in sections {
            for c in chunks {
                out.extend_from_slice(section(c));
            }
        }
        out
    }
}

/// The codes of a row's residuals: their zig-zag codes, [`LONG`] where that does not fit
/// below it. Branch-free, so it runs in vector lanes.
fn row_codes(out: &mut [u8], row: &[i32], above: Option<&[i32]>) {
    let Some(&first) = row.first() else { return };
    let code = |r: i32| zigzag(r).min(LONG as u32) as u8;
    match above {
        None => {
            out[0] = code(first);
            for (b, w) in out[1..].iter_mut().zip(row.windows(2)) {
                *b = code(w[1].wrapping_sub(w[0]));
            }
        }
        Some(a) => {
            out[0] = code(first.wrapping_sub(a[0]));
            for ((b, w), v) in out[1..].iter_mut().zip(row.windows(2)).zip(a.windows(2)) {
                *b = code(w[1].wrapping_sub(w[0].wrapping_add(v[1]).wrapping_sub(v[0])));
            }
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
    let n_symbols = cells.div_ceil(4);
    let step = f32::from_le_bytes(frame[24..28].try_into().expect("4 bytes"));
    if !(step.is_finite() && step > 0.0) {
        return Err(CodecError::Corrupt("bad step"));
    }
    // One zstd frame and nothing after it, as every decoder reads it (python-zstandard reads
    // only the first frame).
    let packed = &frame[HEADER..];
    if zstd::zstd_safe::find_frame_compressed_size(packed) != Ok(packed.len()) {
        return Err(CodecError::Corrupt("not exactly one zstd frame after the header"));
    }
    let stream = zstd::bulk::decompress(packed, max_sections(cells)).map_err(|e| CodecError::Zstd(e.to_string()))?;
    let symbols = stream.get(..n_symbols).ok_or(CodecError::Corrupt("stream cut short"))?;
    if cells % 4 != 0 && symbols[n_symbols - 1] >> (2 * (cells % 4)) != 0 {
        return Err(CodecError::Corrupt("unused symbol bits set"));
    }
    // Residuals from the symbols, four cells a byte.
    const RESIDUALS: [[i32; 4]; 256] = {
        let mut t = [[0; 4]; 256];
        let mut b = 0;
        while b < 256 {
            let mut k = 0;
            while k < 4 {
                t[b][k] = unzigzag(((b >> (2 * k)) & 3) as u32);
                k += 1;
            }
            b += 1;
        }
        t
    };
    let mut q = vec![0i32; n_symbols * 4];
    for (r, &b) in q.chunks_exact_mut(4).zip(symbols) {
        r.copy_from_slice(&RESIDUALS[b as usize]);
    }
    q.truncate(cells);
    // The other cells take their codes and payloads in order. Each has a byte in the codes
    // section, so the payload section starts after as many bytes as there are such cells.
    let other_cells = |word: &[u8]| {
        let mut bytes = [0u8; 8];
        bytes[..word.len()].copy_from_slice(word);
        let x = u64::from_le_bytes(bytes);
        x & (x >> 1) & 0x5555_5555_5555_5555
    };
    let count: usize = symbols.chunks(8).map(|w| other_cells(w).count_ones() as usize).sum();
    let mut codes = stream[n_symbols..].iter();
    let mut payload_at = n_symbols + count;
    let mut payload = || -> Result<[u8; 4], CodecError> {
        let p = stream.get(payload_at..payload_at + 4).ok_or(CodecError::Corrupt("stream cut short"))?;
        payload_at += 4;
        Ok(p.try_into().expect("4 bytes"))
    };
    let mut escaped = Vec::new();
    for (w, word) in symbols.chunks(8).enumerate() {
        let mut other = other_cells(word);
        while other != 0 {
            // Below `cells`: the unused bits were checked to be 0.
            let k = w * 32 + other.trailing_zeros() as usize / 2;
            other &= other - 1;
            let code = *codes.next().ok_or(CodecError::Corrupt("stream cut short"))?;
            q[k] = match code {
                ESCAPE => {
                    escaped.push((k, f32::from_bits(u32::from_le_bytes(payload()?))));
                    0
                }
                LONG => i32::from_le_bytes(payload()?),
                c if c >= OTHER => unzigzag(c as u32),
                _ => return Err(CodecError::Corrupt("a code below 3 in the codes section")),
            };
        }
    }
    if payload_at != stream.len() {
        return Err(CodecError::Corrupt("trailing bytes"));
    }
    // Undo the prediction in place: each row's prefix sum, plus the row above. (A frame
    // without cells has nothing to undo, however many empty rows it claims.)
    for j in 0..if cells == 0 { 0 } else { ny } {
        let (done, rest) = q.split_at_mut(j * nx);
        let row = &mut rest[..nx];
        let mut sum = 0i32;
        for r in row.iter_mut() {
            sum = sum.wrapping_add(*r);
            *r = sum;
        }
        if j > 0 {
            for (r, &a) in row.iter_mut().zip(&done[(j - 1) * nx..]) {
                *r = r.wrapping_add(a);
            }
        }
    }
    let mut data: Vec<f32> = q.iter().map(|&x| dequantise(x, step)).collect();
    for (k, v) in escaped {
        data[k] = v;
    }
    Ok(Decoded { nx, ny, max_error, data })
}

/// The most section bytes a frame of `cells` can hold: every cell a long residual.
pub fn max_sections(cells: usize) -> usize {
    cells.div_ceil(4) + 5 * cells
}

/// Stage 1: quantisation by the bound, in f32 (eight vector lanes a register).
///
/// The step is `2e(1 − MARGIN)` rounded to f32, a little under `2e`: rounding to the nearest
/// step then errs by at most `e(1 − MARGIN)`, which leaves `e·MARGIN` for the f32 roundings
/// (of `1 / step`, of `v · inv`, of the decoded `q · step` and of `e` to f32): together at most
/// `3·|v|·2⁻²⁴`. So no value below `MARGIN · 2²⁴/3 · e = 2¹⁸/3 · e ≈ 87,000·e` (87 m at 1 mm,
/// 8.7 m at 0.1 mm) is escaped for rounding, at a cost in size of about `MARGIN` bits per
/// cell. Beyond that the check below escapes the few values that need it, and the bound
/// still holds.
#[derive(Debug, Clone, Copy)]
struct Quantiser {
    /// The step, `> 0` and finite, written in the header.
    step: f32,
    inv: f32,
    /// The largest f32 at or below `e`: a decoded value is kept if it errs by less than this.
    below: f32,
}

/// See [`Quantiser`]: 2⁻⁶.
const MARGIN: f64 = 1.0 / 64.0;

impl Quantiser {
    fn new(max_error: f64) -> Self {
        let step = (2.0 * max_error * (1.0 - MARGIN)).clamp(f32::MIN_POSITIVE as f64, f32::MAX as f64) as f32;
        let e = max_error.min(f32::MAX as f64) as f32;
        // `as` rounds to nearest: step down one ulp where that went above the bound.
        let below = if e as f64 > max_error { f32::from_bits(e.to_bits() - 1) } else { e };
        Quantiser { step, inv: 1.0 / step, below }
    }

    /// `q` where `dequantise(q)` is within the bound of `v`, else `None` (the value is
    /// escaped). Any `q` that passes the check is correct, since the decoder only
    /// dequantises, so a multiply and a rounding (no division) do, the check catching the rare
    /// value they round the wrong way.
    #[inline]
    fn quantise(self, v: f32) -> Option<i32> {
        let (q, fits) = self.quantise_fast(v);
        fits.then_some(q)
    }

    /// [`quantise`](Self::quantise) without branches: `(q, true)` for `Some(q)`, `(_, false)`
    /// for `None` (not finite, too large for an i32, or off by the bound or more).
    ///
    /// The check is exact: `fl(|d − v|) < below` implies `|d − v| < below ≤ e`, since rounding
    /// never takes a difference of `below` or more below `below` (it is a float).
    #[inline(always)]
    fn quantise_fast(self, v: f32) -> (i32, bool) {
        let x = v * self.inv;
        let in_range = x.abs() < 2_147_483_648.0; // 2³¹; false for NaN
        let x = if in_range { x.round_ties_even() } else { 0.0 };
        // SAFETY: `x` is a whole number below 2³¹ in magnitude (the largest f32 below 2³¹ is
        // 2³¹ − 128), so it is an i32. Unchecked, the cast is one vector instruction; `as`
        // would saturate lane by lane.
        let q: i32 = unsafe { x.to_int_unchecked() };
        (q, in_range && (dequantise(q, self.step) - v).abs() < self.below)
    }
}

/// A cell's decoded value: `q` as f32 times the step, in f32 (IEEE, so every decoder gets the
/// same bits).
#[inline]
fn dequantise(q: i32, step: f32) -> f32 {
    q as f32 * step
}

/// 2D Lorenzo prediction of column `i` from its row and the row above (none on row 0), in
/// wrapping i32.
#[inline]
fn lorenzo(row: &[i32], above: Option<&[i32]>, i: usize) -> i32 {
    let left = if i > 0 { row[i - 1] } else { 0 };
    match above {
        Some(a) => left.wrapping_add(a[i]).wrapping_sub(if i > 0 { a[i - 1] } else { 0 }),
        None => left,
    }
}

/// Zig-zag code of a residual: 0, −1, 1, −2, … → 0, 1, 2, 3, ….
#[inline(always)]
fn zigzag(r: i32) -> u32 {
    (r as u32).wrapping_shl(1) ^ ((r >> 31) as u32)
}

#[inline]
const fn unzigzag(z: u32) -> i32 {
    ((z >> 1) as i32) ^ -((z & 1) as i32)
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
        // 2048² cells: sections of more than a megabyte, compressed in zstd jobs.
        let (nx, ny) = (2048, 2048);
        let data = wave(nx, ny, 0.013, 0.007, |k| if (k * 7919) % 1013 == 0 { 0.3 } else { 0.0 });
        round_trip(&data, nx, ny, 1e-4);
        let frames: Vec<Vec<u8>> = (0..3).map(|_| encode(&data, nx, ny, 1e-4).unwrap()).collect();
        assert!(frames.iter().all(|f| *f == frames[0]), "encoding the same frame twice gave different bytes");
        let other = std::thread::spawn(move || encode(&data, nx, ny, 1e-4).unwrap()).join().unwrap();
        assert!(other == frames[0], "another thread's contexts encode the same frame differently");
    }

    fn job(data: &[f32], nx: usize, max_error: f64) -> Job<'_> {
        Job { data, nx, ny: data.len() / nx, quantiser: Quantiser::new(max_error), rows: 4 }
    }

    #[test]
    fn the_fused_and_two_pass_encoders_agree() {
        // 37 columns: rows do not start on a symbol byte (chunks of four rows do), and the
        // last chunk is short.
        let (nx, ny) = (37, 23);
        let data = wave(nx, ny, 0.4, 0.3, |k| if k % 97 == 0 { 0.05 } else { 0.0 });
        let job = job(&data, nx, 1e-4);
        let fused = job.chunks_without_escapes().expect("nothing here needs escaping");
        let two_pass = job.chunks(&mut Vec::new());
        assert!(Coded::join(&fused).iter().any(|&b| b >= LONG), "the frame has long residuals to carry");
        assert_eq!(Coded::join(&fused), Coded::join(&two_pass));
    }

    #[test]
    fn deep_water_at_a_fine_bound_is_not_escaped() {
        // 8 m of water with waves at 0.1 mm: 8·10⁴·e, inside the margin's guarantee (87,000·e),
        // where f32 rounding alone would push values past the bound without the margin.
        let (nx, ny) = (256, 256);
        let data = wave(nx, ny, 0.05, 0.03, |_| 7.5);
        assert!(job(&data, nx, 1e-4).chunks_without_escapes().is_some(), "a value was escaped");
        round_trip(&data, nx, ny, 1e-4);
    }

    /// A frame of `cells` 1 × `cells` with these section bytes and step.
    fn frame_of(cells: usize, step: f32, sections: &[u8]) -> Vec<u8> {
        let mut f = encode(&vec![0.0; cells], cells, 1, 1e-3).unwrap();
        f.truncate(HEADER);
        f[24..28].copy_from_slice(&step.to_le_bytes());
        f.extend_from_slice(&zstd::bulk::compress(sections, 1).unwrap());
        f
    }

    #[test]
    fn malformed_sections_are_named() {
        let ok = frame_of(5, 2e-3, &[0b0000_0011, 0, 7]);
        assert_eq!(decode(&ok).unwrap().data[0], -4.0 * 2e-3, "code 7 is the residual −4");
        let cases: [(Vec<u8>, &str); 6] = [
            (frame_of(5, 0.0, &[0, 0]), "bad step"),
            (frame_of(5, f32::NAN, &[0, 0]), "bad step"),
            (frame_of(5, 2e-3, &[0, 0b0000_0100]), "unused symbol bits set"),
            (frame_of(5, 2e-3, &[0b0000_0011, 0, 2]), "a code below 3 in the codes section"),
            (frame_of(5, 2e-3, &[0b0000_0011, 0, LONG, 1, 0]), "stream cut short"),
            (frame_of(5, 2e-3, &[0, 0, 9]), "trailing bytes"),
        ];
        for (frame, why) in cases {
            assert_eq!(decode(&frame), Err(CodecError::Corrupt(why)));
        }
        let one_frame = "not exactly one zstd frame after the header";
        let mut junk = ok.clone();
        junk.push(0);
        assert_eq!(decode(&junk), Err(CodecError::Corrupt(one_frame)));
        let mut two = frame_of(5, 2e-3, &[0b0000_0011]);
        two.extend_from_slice(&zstd::bulk::compress(&[0, 7], 1).unwrap());
        assert_eq!(decode(&two), Err(CodecError::Corrupt(one_frame)), "sections split over two zstd frames");
        // No cells in u32::MAX rows: nothing to decode, and no loop over the rows.
        let mut empty = frame_of(0, 2e-3, &[]);
        empty[8..16].copy_from_slice(&[0, 0, 0, 0, 0xff, 0xff, 0xff, 0xff]);
        assert_eq!(decode(&empty).unwrap().data, Vec::<f32>::new());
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
            let frame = encode(&data, nx, ny, e).unwrap();
            prop_assert!(frame.len() <= max_encoded_len(nx * ny));
        }

        #[test]
        fn a_frame_of_noise_or_escapes_stays_within_max_encoded_len(n in 1usize..5000, seed in any::<u32>(), nan in any::<bool>()) {
            // Values that predict badly (white noise) or must all be escaped (NaN, and
            // magnitudes whose q passes an i32) are the largest frames there are.
            let mut x = seed | 1;
            let data: Vec<f32> = (0..n).map(|_| {
                x ^= x << 13; x ^= x >> 17; x ^= x << 5;
                if nan { f32::from_bits(0x7fc0_0000 | (x & 0x3f_ffff)) } else { f32::from_bits(x & 0x7f7f_ffff) }
            }).collect();
            let frame = encode(&data, n, 1, 1e-7).unwrap();
            prop_assert!(frame.len() <= max_encoded_len(n), "{} bytes for {n} cells, bound {}", frame.len(), max_encoded_len(n));
        }

        #[test]
        fn steps_and_spikes_round_trip(nx in 1usize..40, ny in 1usize..40, level in -100.0f32..100.0, spike in -1e7f32..1e7) {
            let mut data: Vec<f32> = (0..nx * ny).map(|k| if k % nx < nx / 2 { level } else { -level }).collect();
            data[(nx * ny) / 2] = spike;
            round_trip(&data, nx, ny, 1e-3);
        }
    }
}
