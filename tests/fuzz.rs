//! Fuzzing of what the outside world hands the crate: scene TOML (as text and as a file's
//! bytes) and the request messages of every `swp.v1.Simulation` RPC, sent to a real daemon.
//!
//! proptest rather than cargo-fuzz: it runs on the stable toolchain under `cargo test`, so CI
//! fuzzes on every run without a nightly compiler or a separate job, and a failure shrinks to a
//! small input that the panic message prints. The inputs are mutations of real scenes and
//! well-formed requests carrying hostile values, since uniformly random bytes rarely get past
//! the TOML parser or the protobuf decoder (the raw-bytes target covers that layer alone).
//!
//! Each target runs a number of cases sized so the whole file takes about a minute on a
//! two-core CI machine; `SWP_FUZZ_CASES=N` gives every target N cases for a longer hunt, and
//! `SWP_FUZZ_SEED=S` repeats a run (a failure prints its seed). See docs/daemon.md, "Tests".

mod common;

use std::collections::BTreeMap;
use std::fmt::Debug;
use std::future::Future;
use std::path::Path;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use bytes::{Buf, BufMut, Bytes};
use proptest::prelude::*;
use proptest::sample::{select, Index};
use proptest::test_runner::{Config as Cases, RngSeed, TestCaseError, TestCaseResult, TestRunner};
use tonic::codec::{Codec, DecodeBuf, Decoder, EncodeBuf, Encoder};
use tonic::codegen::http::uri::PathAndQuery;
use tonic::transport::Channel;
use tonic::{Code, Request, Status};

use common::daemon::{cpu_config, Daemon, DAM, POND};
use swp::field::RasterSpec;
use swp::scene::{Scene, SceneError, PRESETS};
use swp::service::proto as pb;
use swp::service::proto::simulation_client::SimulationClient;
use swp::service::{Config, Limits, MAX_STEP_SECONDS, MAX_STEP_STEPS};
use swp::shm::ShmSettings;
use swp::simulate::{SimulateArgs, SimulateError};
use swp::solver::{BackendChoice, Device};
use swp::world::World;

// ---------------------------------------------------------------------------------------
// The runner.

/// Cases of one target: `SWP_FUZZ_CASES` when set, else the target's CI-sized default.
fn cases(default: u32) -> u32 {
    match std::env::var("SWP_FUZZ_CASES") {
        Ok(v) => v.trim().parse().unwrap_or_else(|_| panic!("SWP_FUZZ_CASES={v:?} is not a number of cases")),
        Err(_) => default,
    }
}

/// The run's seed: `SWP_FUZZ_SEED` when set, else a fresh one, so CI explores new inputs on
/// every run and a failure names the seed that repeats it.
fn seed() -> u64 {
    match std::env::var("SWP_FUZZ_SEED") {
        Ok(v) => v.trim().parse().unwrap_or_else(|_| panic!("SWP_FUZZ_SEED={v:?} is not a u64")),
        Err(_) => {
            let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap_or_default();
            (now.as_nanos() as u64) ^ ((std::process::id() as u64) << 32)
        }
    }
}

/// Runs `test` on `default_cases` inputs drawn from `strategy` (see [`cases`]); a failure
/// panics with the shrunk input and the seed.
fn fuzz<S>(name: &str, default_cases: u32, strategy: S, test: impl Fn(S::Value) -> TestCaseResult)
where
    S: Strategy,
    S::Value: Debug,
{
    let (seed, cases) = (seed(), cases(default_cases));
    let config = Cases {
        cases,
        // Nothing is written into the source tree; the seed in the message repeats a failure.
        failure_persistence: None,
        rng_seed: RngSeed::Fixed(seed),
        // A hang costs its call's timeout on every shrinking step: bound the shrinking.
        max_shrink_time: 120_000,
        ..Cases::default()
    };
    let started = Instant::now();
    match TestRunner::new(config).run(&strategy, test) {
        Ok(()) => eprintln!("{name}: {cases} cases in {:.1} s (seed {seed})", started.elapsed().as_secs_f64()),
        Err(e) => panic!("{name} failed; SWP_FUZZ_SEED={seed} repeats the run.\n{e}"),
    }
}

fn fail(why: impl Into<String>) -> TestCaseError {
    TestCaseError::fail(why.into())
}

/// How the cases of a target ended, printed after it: a target whose inputs all die in the
/// parser tests nothing beyond it, and this shows whether that happens.
#[derive(Debug, Default)]
struct Tally(Mutex<BTreeMap<String, usize>>);

impl Tally {
    fn add(&self, outcome: impl Into<String>) {
        *self.0.lock().unwrap().entry(outcome.into()).or_default() += 1;
    }

    fn show(&self, name: &str) {
        let t = self.0.lock().unwrap();
        eprintln!("{name}: {}", t.iter().map(|(k, n)| format!("{n} {k}")).collect::<Vec<_>>().join(", "));
    }
}

// ---------------------------------------------------------------------------------------
// Scene TOML.

/// Particles a fuzzed scene may seed: enough for every preset's shape, few enough that two
/// CPU steps cost milliseconds.
const MAX_PARTICLES: u64 = 20_000;

/// A scene with every key the format has, so that mutations reach each of them.
const EVERY_KEY: &str = r#"
[domain]
min = [-1.0, -0.5]
max = [1.0, 0.5]
boundary_x = "open"
boundary_y = "periodic"

[solver]
quality = "fast"
spacing = 0.05
smoothing_ratio = 2.5
gravity = 9.81
viscosity = 0.001
artificial_viscosity = 0.1
kernel = "paper"
lattice = "hex"
integrator = "leapfrog"
cfl = 0.3
max_dt = 0.01
max_cfl = 0.5
max_particles = 100000

[[water]]
polygon = [[-1.0, -0.5], [0.0, -0.5], [0.0, 0.5], [-1.0, 0.5]]
depth = 0.2
velocity = [0.5, 0.0]

[[water]]
box = { center = [0.5, 0.0], size = [0.4, 0.2], angle = 0.3 }
depth = 0.1

[[object]]
circle = { center = [0.5, 0.0], radius = 0.1 }
velocity = [-0.2, 0.1]
angular_velocity = 1.0
depth = 0.3

[[object]]
polygon = [[0.2, 0.2], [0.3, 0.2], [0.25, 0.3]]

[[object]]
rect = { min = [-0.9, -0.4], max = [-0.8, -0.3] }

[output]
cell = 0.05
min = [-1.0, -0.5]
max = [1.0, 0.5]
raster = "normalized"
shared_memory = true
shared_memory_rate = 30.0
"#;

/// The scenes mutations start from: every preset, the daemon suites' scenes and [`EVERY_KEY`].
fn scene_seeds() -> Vec<&'static str> {
    PRESETS.iter().map(|p| p.toml).chain([POND, DAM, EVERY_KEY]).collect()
}

/// Numbers that sit on an edge: signed zeros, subnormals, the ends of f64, TOML's `nan` and
/// `inf`, the bounds the scene format checks against, integers past i64 and malformed ones.
const NASTY_NUMBERS: &[&str] = &[
    "0",
    "-0",
    "0.0",
    "-0.0",
    "5e-324",
    "1e-300",
    "1e-9",
    "-1e-9",
    "-1",
    "-0.5",
    "1e308",
    "-1e308",
    "1.7976931348623157e308",
    "nan",
    "+nan",
    "-nan",
    "inf",
    "+inf",
    "-inf",
    "1e7",
    "1.0000001e7",
    "1e4",
    "10000.000001",
    "1e6",
    "8.000001",
    "1",
    "3",
    "18446744073709551615",
    "18446744073709551616",
    "-9223372036854775808",
    "9223372036854775807",
    "0x10",
    "1_000",
    "1e",
    ".5",
    "5.",
    "00.1",
];

/// Values of another type than the key wants, or of the right type with a bad content.
const NASTY_VALUES: &[&str] = &[
    "\"fast\"",
    "\"\"",
    "\"wall\"",
    "\"periodic\"",
    "\"open\"",
    "\"normalized\"",
    "\"leapfrog\"",
    "\"paper\"",
    "'x'",
    "\"\\u0000\"",
    "[]",
    "[0.0]",
    "[1.0, 2.0, 3.0]",
    "[[0.0, 0.0]]",
    "[\"a\", 1]",
    "[nan, inf]",
    "[1e308, -1e308]",
    "[[]]",
    "{}",
    "{ min = [0.0, 0.0] }",
    "{ center = [0.5, 0.5], radius = 1e308 }",
    "{ center = [0.5, 0.5], size = [0.1, 0.1], angle = nan }",
    "{ center = [0.5, 0.5], size = [1e-300, 1e300], angle = 1e300 }",
    "true",
    "false",
    "1979-05-27T07:32:00Z",
    "07:32:00",
    "\"\"\"\nmulti\n\"\"\"",
];

/// Whole lines to insert: keys that interact (`dt` beside `cfl`, `quality`), extreme but
/// in-range settings, bodies and objects of degenerate shapes, headers, unknown keys.
const NASTY_LINES: &[&str] = &[
    "dt = 1e-9",
    "dt = 1.0",
    "cfl = 10.0",
    "cfl = 1e-300",
    "max_dt = 1e-300",
    "max_cfl = 1e300",
    "quality = \"accurate\"",
    "quality = \"balanced\"",
    "quality = \"fast\"",
    "quality = \"paper\"",
    "quality = \"best\"",
    "lattice = \"hex\"",
    "lattice = \"square\"",
    "lattice = \"hexagonal\"",
    "smoothing = \"adaptive\"",
    "smoothing = \"fixed\"",
    "smoothing = \"variable\"",
    "max_smoothing_growth = 2",
    "max_smoothing_growth = 0.5",
    "max_smoothing_growth = 1e300",
    "max_particles = 0",
    "max_particles = 1",
    "spacing = 1e-300",
    "spacing = 1e6",
    "spacing = 0.3",
    "smoothing_ratio = 8.0",
    "smoothing_ratio = 1.0000001",
    "gravity = 1e3",
    "viscosity = 1e6",
    "artificial_viscosity = 1e3",
    "boundary_x = \"periodic\"",
    "boundary_y = \"open\"",
    "velocity = [1e4, -1e4]",
    "angular_velocity = 1e4",
    "depth = 1e4",
    "depth = 1e-300",
    "[solver]",
    "[domain]",
    "[output]",
    "[[water]]",
    "[[object]]",
    "shared_memory = true",
    "shared_memory_rate = 1e-300",
    "cell = 1e-9",
    "cell = 1e9",
    "raster = \"normalized\"",
    "min = [1e7, 1e7]",
    "max = [-1e7, -1e7]",
    "max = [1e7, 1e7]",
    "unknown = 1",
    "a.b.c = 1",
    "[[water]]\ncircle = { center = [0.5, 0.5], radius = 1e-9 }\ndepth = 1.0",
    "[[water]]\ncircle = { center = [0.5, 0.5], radius = 0.2 }\ndepth = 1e4\nvelocity = [1e4, 1e4]",
    "[[water]]\npolygon = []\ndepth = 1.0",
    "[[water]]\npolygon = [[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]]\ndepth = 0.1",
    "[[water]]\nbox = { center = [0.5, 0.5], size = [1e-300, 1e300], angle = 1e300 }\ndepth = 1.0",
    "[[object]]\npolygon = [[0.1, 0.1], [0.3, 0.1], [0.1, 0.3], [0.3, 0.3]]",
    "[[object]]\nrect = { min = [0.1, 0.1], max = [0.2, 0.2] }\ndepth = 1e4",
    "[[object]]\ncircle = { center = [0.0, 0.0], radius = 1e-300 }",
    "[[object]]\nbox = { center = [0.3, 0.3], size = [0.2, 0.1], angle = 1e300 }\nangular_velocity = 1e4",
    "rect = { min = [0.0, 0.0], max = [0.0, 0.0] }",
    "# \u{feff} comment",
    "\u{feff}",
];

/// One edit of a scene file's bytes. Positions are proptest [`Index`]es, resolved against
/// what the earlier edits left, so an edit stays meaningful while the input shrinks.
#[derive(Debug, Clone)]
enum Edit {
    /// The n-th number becomes this literal.
    Number(Index, String),
    /// The value of the n-th `key = value` line becomes this literal.
    Value(Index, String),
    DeleteLine(Index),
    DuplicateLine(Index),
    InsertLine(Index, String),
    /// A cut at a byte: on a character boundary for text, anywhere for bytes.
    Truncate(Index),
    /// Bytes inserted: a string's for text (at a character boundary), anything for bytes.
    Insert(Index, Vec<u8>),
}

fn number() -> impl Strategy<Value = String> {
    prop_oneof![
        4 => select(NASTY_NUMBERS).prop_map(String::from),
        1 => any::<f64>().prop_map(|x| format!("{x:?}")),
        1 => any::<i64>().prop_map(|x| x.to_string()),
        2 => (-10.0..10.0f64).prop_map(|x| format!("{x:?}")),
    ]
}

fn value() -> impl Strategy<Value = String> {
    prop_oneof![3 => select(NASTY_VALUES).prop_map(String::from), 1 => number(), 1 => "[ -~]{0,16}"]
}

fn line() -> impl Strategy<Value = String> {
    prop_oneof![4 => select(NASTY_LINES).prop_map(String::from), 1 => "[ -~]{0,24}"]
}

/// Edits that keep the file UTF-8 (the text path, `Scene::from_toml(&str)`).
fn text_edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        5 => (any::<Index>(), number()).prop_map(|(i, n)| Edit::Number(i, n)),
        2 => (any::<Index>(), value()).prop_map(|(i, v)| Edit::Value(i, v)),
        1 => any::<Index>().prop_map(Edit::DeleteLine),
        1 => any::<Index>().prop_map(Edit::DuplicateLine),
        3 => (any::<Index>(), line()).prop_map(|(i, l)| Edit::InsertLine(i, l)),
        1 => any::<Index>().prop_map(Edit::Truncate),
        1 => (any::<Index>(), ".{1,8}").prop_map(|(i, s)| Edit::Insert(i, s.into_bytes())),
    ]
}

/// Text edits and raw bytes (invalid UTF-8, NULs, a cut inside a character).
fn byte_edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        3 => text_edit(),
        1 => any::<Index>().prop_map(Edit::Truncate),
        2 => (any::<Index>(), proptest::collection::vec(any::<u8>(), 1..8)).prop_map(|(i, b)| Edit::Insert(i, b)),
    ]
}

/// A seed scene and the edits made to it.
fn mutated(edit: impl Strategy<Value = Edit>) -> impl Strategy<Value = (&'static str, Vec<Edit>)> {
    (select(scene_seeds()), proptest::collection::vec(edit, 0..5))
}

/// Byte ranges of the numbers in `b`: a run of number characters that starts with a digit
/// (or a sign before one) and is not part of a word.
fn numbers(b: &[u8]) -> Vec<std::ops::Range<usize>> {
    let word = |c: u8| c.is_ascii_alphanumeric() || c == b'_' || c == b'.';
    let (mut out, mut i) = (Vec::new(), 0);
    while i < b.len() {
        let starts =
            b[i].is_ascii_digit() || (matches!(b[i], b'-' | b'+') && b.get(i + 1).is_some_and(u8::is_ascii_digit));
        if starts && (i == 0 || !word(b[i - 1])) {
            let mut j = i + 1;
            while j < b.len() && (word(b[j]) || matches!(b[j], b'-' | b'+')) {
                j += 1;
            }
            out.push(i..j);
            i = j;
        } else {
            i += 1;
        }
    }
    out
}

/// Byte ranges of the lines of `b`, each with its `\n`.
fn lines(b: &[u8]) -> Vec<std::ops::Range<usize>> {
    let mut out = Vec::new();
    let mut start = 0;
    for (i, &c) in b.iter().enumerate() {
        if c == b'\n' {
            out.push(start..i + 1);
            start = i + 1;
        }
    }
    if start < b.len() {
        out.push(start..b.len());
    }
    out
}

/// Byte ranges of the values of `key = value` lines (after the first `=`, before the `\n`).
fn values(b: &[u8]) -> Vec<std::ops::Range<usize>> {
    lines(b)
        .into_iter()
        .filter_map(|r| {
            let l = &b[r.clone()];
            let first = l.iter().position(|c| !c.is_ascii_whitespace())?;
            if matches!(l[first], b'[' | b'#') {
                return None;
            }
            let eq = l.iter().position(|&c| c == b'=')?;
            let end = if l.ends_with(b"\n") { l.len() - 1 } else { l.len() };
            Some(r.start + eq + 1..r.start + end.max(eq + 1))
        })
        .collect()
}

/// `at`, moved back to the start of the character it falls inside (UTF-8 continuation
/// bytes are `10xxxxxx`).
fn char_start(b: &[u8], mut at: usize) -> usize {
    while at > 0 && at < b.len() && b[at] & 0xC0 == 0x80 {
        at -= 1;
    }
    at
}

fn apply(seed: &str, edits: &[Edit], text: bool) -> Vec<u8> {
    let mut b = seed.as_bytes().to_vec();
    for e in edits {
        let pick = |ranges: Vec<std::ops::Range<usize>>, i: &Index| {
            (!ranges.is_empty()).then(|| ranges[i.index(ranges.len())].clone())
        };
        let at = |b: &[u8], i: &Index| {
            let at = i.index(b.len() + 1);
            if text {
                char_start(b, at)
            } else {
                at
            }
        };
        match e {
            Edit::Number(i, to) => {
                if let Some(r) = pick(numbers(&b), i) {
                    b.splice(r, to.bytes());
                }
            }
            Edit::Value(i, to) => {
                if let Some(r) = pick(values(&b), i) {
                    b.splice(r, format!(" {to}").into_bytes());
                }
            }
            Edit::DeleteLine(i) => {
                if let Some(r) = pick(lines(&b), i) {
                    b.drain(r);
                }
            }
            Edit::DuplicateLine(i) => {
                if let Some(r) = pick(lines(&b), i) {
                    let mut copy = b[r.clone()].to_vec();
                    if !copy.ends_with(b"\n") {
                        copy.push(b'\n');
                    }
                    b.splice(r.start..r.start, copy);
                }
            }
            Edit::InsertLine(i, l) => {
                let mut starts: Vec<usize> = lines(&b).into_iter().map(|r| r.start).collect();
                starts.push(b.len());
                let at = starts[i.index(starts.len())];
                let mut l = l.clone().into_bytes();
                l.push(b'\n');
                if at == b.len() && !b.is_empty() && !b.ends_with(b"\n") {
                    l.insert(0, b'\n');
                }
                b.splice(at..at, l);
            }
            Edit::Truncate(i) => {
                let at = at(&b, i);
                b.truncate(at);
            }
            Edit::Insert(i, bytes) => {
                let at = at(&b, i);
                b.splice(at..at, bytes.iter().copied());
            }
        }
    }
    b
}

/// What a refused scene must say: something, and for a bad value the key it is about.
fn check_scene_error(e: &SceneError) -> TestCaseResult {
    let shown = e.to_string();
    prop_assert!(!shown.trim().is_empty(), "empty message for {e:?}");
    match e {
        SceneError::Invalid { key, reason } => {
            prop_assert!(!key.trim().is_empty(), "no key named: {e:?}");
            prop_assert!(!reason.trim().is_empty(), "no reason given: {e:?}");
            prop_assert!(shown.contains(key.as_str()), "the message does not name the key: {shown}");
        }
        SceneError::Parse { message, .. } => prop_assert!(!message.trim().is_empty(), "empty parse message: {e:?}"),
        _ => {}
    }
    Ok(())
}

fn scene_error_kind(e: &SceneError) -> &'static str {
    match e {
        SceneError::Parse { .. } => "not parsed",
        SceneError::Invalid { .. } => "invalid",
        _ => "refused otherwise",
    }
}

/// A scene that parsed: it reads back from its own TOML, seeds (capped) or says why not,
/// and takes two CPU steps, or says why not.
fn exercise(scene: Scene) -> Result<&'static str, TestCaseError> {
    let toml = scene.to_toml();
    let back = Scene::from_toml(&toml);
    prop_assert!(back.as_ref() == Ok(&scene), "to_toml does not read back: {back:?}\n{toml}");
    let mut capped = scene;
    capped.solver.max_particles = capped.solver.max_particles.min(MAX_PARTICLES);
    let mut world = match World::new(capped, Device::Cpu, false) {
        Ok(w) => w,
        Err(e) => {
            prop_assert!(!e.to_string().trim().is_empty(), "empty message for {e:?}");
            if let swp::world::WorldError::Scene(s) = &e {
                check_scene_error(s)?;
            }
            return Ok("refused at seeding");
        }
    };
    let mut outcome = "stepped";
    for _ in 0..2 {
        match world.solver_mut().step(f64::INFINITY) {
            Ok(dt) => prop_assert!(dt.is_finite() && dt >= 0.0, "step of {dt} s"),
            Err(e) => {
                outcome = "step refused";
                prop_assert!(!e.to_string().trim().is_empty(), "empty message for {e:?}");
                prop_assert!(
                    !matches!(e, swp::solver::StepError::NonFinite { .. }),
                    "a scene that validated diverged within two steps: {e}"
                );
                break;
            }
        }
    }
    world.solver().diagnostics().map_err(|e| fail(format!("diagnostics: {e}")))?;
    let spec = RasterSpec::of_scene(world.scene());
    // `validate` allows 10^8 cells; a few thousand say as much about the raster's edges.
    if spec.nx * spec.ny <= 1 << 16 {
        world.solver_mut().raster(&spec).map_err(|e| fail(format!("raster: {e}")))?;
    }
    let d = &world.scene().domain;
    let centre = glam::DVec2::new(0.5 * (d.min[0] + d.max[0]), 0.5 * (d.min[1] + d.max[1]));
    world.solver_mut().sample(&[centre]).map_err(|e| fail(format!("sample: {e}")))?;
    Ok(outcome)
}

/// Every seed parses: the mutations start from valid scenes, so that few edits reach deep.
#[test]
fn scene_seeds_are_valid() {
    for s in scene_seeds() {
        Scene::from_toml(s).unwrap_or_else(|e| panic!("{e}\n{s}"));
    }
}

/// `Scene::from_toml` on mutated scenes: no panic; every refusal says what is wrong, a bad
/// value names its key; every scene it accepts reads back from `to_toml`, seeds and steps.
#[test]
fn mutated_scene_text_is_parsed_or_refused_by_key() {
    let tally = Tally::default();
    fuzz("scene text", 16_000, mutated(text_edit()), |(seed, edits)| {
        let text =
            String::from_utf8(apply(seed, &edits, true)).map_err(|e| fail(format!("an edit broke UTF-8: {e}")))?;
        match Scene::from_toml(&text) {
            Ok(scene) => tally.add(exercise(scene)?),
            Err(e) => {
                check_scene_error(&e)?;
                tally.add(scene_error_kind(&e));
            }
        }
        Ok(())
    });
    tally.show("scene text");
}

/// The scene file `swp simulate` reads, as bytes: a file that is not UTF-8 is refused as such
/// (with a line in the file), one that is gets exactly `Scene::from_toml`'s verdict.
#[test]
fn mutated_scene_files_are_read_or_refused() {
    let (dir, tally) = (tempfile::tempdir().unwrap(), Tally::default());
    fuzz("scene file", 16_000, mutated(byte_edit()), |(seed, edits)| {
        tally.add(read_scene_file(&apply(seed, &edits, false), dir.path())?);
        Ok(())
    });
    tally.show("scene file");
}

fn read_scene_file(bytes: &[u8], dir: &Path) -> Result<&'static str, TestCaseError> {
    let path = dir.join("scene.toml");
    std::fs::write(&path, bytes).map_err(|e| fail(format!("writing the scene file: {e}")))?;
    let args = SimulateArgs {
        scene: Some(path),
        preset: None,
        until: Some(0.0),
        out: dir.join("out"),
        backend: BackendChoice::Cpu,
        max_particles: Some(MAX_PARTICLES),
        ..SimulateArgs::default()
    };
    let loaded = args.load();
    match (std::str::from_utf8(bytes), loaded) {
        (Err(_), Err(SimulateError::NotUtf8 { line, .. })) => {
            let lines = bytes.iter().filter(|&&b| b == b'\n').count() + 1;
            prop_assert!((1..=lines).contains(&line), "line {line} of a {lines}-line file");
            Ok("not UTF-8")
        }
        (Err(_), other) => Err(fail(format!("a file that is not UTF-8 gave {other:?}"))),
        (Ok(text), Ok(_)) => {
            prop_assert!(Scene::from_toml(text).is_ok(), "the file loads but the text does not parse");
            Ok("loaded")
        }
        (Ok(text), Err(SimulateError::InFile { source, .. })) => {
            prop_assert_eq!(Scene::from_toml(text).err(), Some(source.clone()));
            check_scene_error(&source)?;
            Ok(scene_error_kind(&source))
        }
        (Ok(_), Err(e)) => Err(fail(format!("a UTF-8 scene file gave {e:?}"))),
    }
}

// ---------------------------------------------------------------------------------------
// The daemon.

/// Longest wait for one call: a `Step` stops after `max_step_seconds`, everything else answers
/// in milliseconds, so a call past this is a hang.
const CALL: Duration = Duration::from_secs(20);
/// How long a stream is read for a frame before it is dropped.
const FRAME_WAIT: Duration = Duration::from_millis(100);

// ---------------------------------------------------------------------------------------
// Snapshots.

/// A snapshot of the fixture after some steps and a terrain edit (a heightmap in it), with a
/// dynamic object: its bytes, and its payload split into the JSON description and the arrays.
struct SnapshotSeed {
    bytes: Vec<u8>,
    json: String,
    arrays: Vec<u8>,
}

fn snapshot_seed() -> &'static SnapshotSeed {
    static SEED: std::sync::OnceLock<SnapshotSeed> = std::sync::OnceLock::new();
    SEED.get_or_init(|| {
        let text = format!("{}dynamic = true\nmass = 2.0\n", fixture());
        let scene = Scene::from_toml(&text).unwrap();
        let mut w = World::new(scene, Device::Cpu, false).unwrap();
        w.solver_mut().run_steps(5).unwrap();
        let hill = swp::scene::Shape::Circle { center: glam::DVec2::new(1.5, 0.5), radius: 0.2 };
        w.edit_terrain(&hill, swp::world::TerrainEdit::Raise, 0.05, 0.1, 10_000).unwrap();
        let bytes = w.save().unwrap().encode().unwrap();
        let payload = zstd::decode_all(&bytes[24..]).unwrap();
        let n = u32::from_le_bytes(payload[..4].try_into().unwrap()) as usize;
        let json = String::from_utf8(payload[4..4 + n].to_vec()).unwrap();
        SnapshotSeed { bytes, json, arrays: payload[4 + n..].to_vec() }
    })
}

/// Bytes with a valid header and checksum around `payload`: what reaches the description's
/// parser and the checks past zstd's checksum.
fn framed(payload: &[u8]) -> Vec<u8> {
    let mut c = zstd::bulk::Compressor::new(1).unwrap();
    c.set_parameter(zstd::zstd_safe::CParameter::ChecksumFlag(true)).unwrap();
    let mut out = swp::snapshot::MAGIC.to_vec();
    out.extend(swp::snapshot::FORMAT_VERSION.to_le_bytes());
    out.extend(0u32.to_le_bytes());
    out.extend((payload.len() as u64).to_le_bytes());
    out.extend(c.compress(payload).unwrap());
    out
}

/// A snapshot damaged three ways: its bytes edited (cut, bytes inserted; the checksum
/// refuses nearly all), or its description edited as text (numbers, values, lines) or its
/// arrays' bytes changed, then framed again so the checks behind the checksum see them.
fn mutated_snapshot() -> impl Strategy<Value = Vec<u8>> {
    let whole = proptest::collection::vec(byte_edit(), 1..3).prop_map(|edits| {
        let seed = snapshot_seed();
        let mut b = seed.bytes.clone();
        for e in &edits {
            match e {
                Edit::Truncate(i) => b.truncate(i.index(b.len() + 1)),
                Edit::Insert(i, bytes) => {
                    let at = i.index(b.len() + 1);
                    b.splice(at..at, bytes.iter().copied());
                }
                _ => {
                    let at = b.len() / 2;
                    b[at] ^= 0x10;
                }
            }
        }
        b
    });
    let description = proptest::collection::vec(text_edit(), 1..4).prop_map(|edits| {
        let seed = snapshot_seed();
        let json = apply(&seed.json, &edits, true);
        let mut payload = (json.len() as u32).to_le_bytes().to_vec();
        payload.extend(json);
        payload.extend(&seed.arrays);
        framed(&payload)
    });
    let arrays = proptest::collection::vec((any::<Index>(), any::<u8>()), 1..6).prop_map(|flips| {
        let seed = snapshot_seed();
        let mut arrays = seed.arrays.clone();
        for (i, byte) in flips {
            let at = i.index(arrays.len());
            arrays[at] = byte;
        }
        let mut payload = (seed.json.len() as u32).to_le_bytes().to_vec();
        payload.extend(seed.json.as_bytes());
        payload.extend(arrays);
        framed(&payload)
    });
    prop_oneof![1 => Just(snapshot_seed().bytes.clone()), 2 => whole, 4 => description, 3 => arrays]
}

/// Damaged snapshots are refused with what is wrong, or restored to a world that steps (or
/// refuses the step) without a panic; the undamaged one is restored.
#[test]
fn mutated_snapshots_are_restored_or_refused() {
    let tally = Tally::default();
    let limits = swp::snapshot::Limits::for_counts(MAX_PARTICLES, 1 << 20);
    fuzz("snapshot", 2000, mutated_snapshot(), |bytes| {
        let outcome = match swp::snapshot::Snapshot::decode(&bytes, &limits) {
            Err(e) => {
                prop_assert!(!e.to_string().trim().is_empty());
                format!("decode refused: {}", e.to_string().split(':').next().unwrap_or_default())
            }
            Ok(s) => match World::restore(s, Device::Cpu, false) {
                Err(e) => {
                    prop_assert!(!e.to_string().trim().is_empty());
                    "restore refused".to_string()
                }
                Ok(mut w) => match w.solver_mut().run_steps(3) {
                    Ok(()) => "restored and stepped".to_string(),
                    Err(_) => "restored, step refused".to_string(),
                },
            },
        };
        prop_assert!(bytes != snapshot_seed().bytes || outcome == "restored and stepped", "{outcome}");
        tally.add(outcome);
        Ok(())
    });
    tally.show("snapshot");
}

/// Small limits, so that a request at a limit is cheap to serve.
fn fuzz_config(test: &str) -> Config {
    Config {
        limits: Limits {
            max_particles_per_scene: MAX_PARTICLES,
            max_particles: 50_000,
            max_frame_cells: 100_000,
            max_sample_points: 1000,
            max_scenes: 4,
            max_step_seconds: 0.5,
            ..Limits::default()
        },
        shm: ShmSettings { prefix: format!("swp-fuzz-{}-{test}", std::process::id()), ..ShmSettings::default() },
        ..cpu_config()
    }
}

/// The scene each case starts from: water (body 1) and an object (id 2), paused.
fn fixture() -> String {
    format!(
        "{POND}\n[[object]]\nbox = {{ center = [1.0, 0.5], size = [0.2, 0.1], angle = 0.3 }}\nvelocity = [0.5, 0.0]\n"
    )
}

/// One daemon for a whole target, on a runtime of its own (the cases are synchronous).
struct Rig {
    rt: tokio::runtime::Runtime,
    daemon: Option<Daemon>,
}

impl Rig {
    fn start(test: &str) -> Rig {
        let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
        let daemon = rt.block_on(Daemon::start(fuzz_config(test)));
        Rig { rt, daemon: Some(daemon) }
    }

    /// One case: the daemon's scenes replaced by a fresh fixture, `body` run against it with
    /// the fixture's id, then `ListScenes` on the same channel, which must still answer.
    fn case<F, Fut>(&self, body: F) -> TestCaseResult
    where
        F: FnOnce(SimulationClient<Channel>, String) -> Fut,
        Fut: Future<Output = TestCaseResult>,
    {
        let client = self.daemon.as_ref().expect("running").client.clone();
        self.rt.block_on(async move {
            let mut c = client;
            let fixture = reset(&mut c).await?;
            body(c.clone(), fixture).await?;
            match tokio::time::timeout(CALL, c.list_scenes(pb::ListScenesRequest {})).await {
                Err(_) => Err(fail("ListScenes did not answer after the case")),
                Ok(Err(s)) => Err(fail(format!("ListScenes after the case: {:?} {}", s.code(), s.message()))),
                Ok(Ok(_)) => Ok(()),
            }
        })
    }
}

impl Drop for Rig {
    /// Stops the daemon gracefully, which fails the test if it cannot; not while a failed
    /// case unwinds, where a second panic would abort the whole test binary.
    fn drop(&mut self) {
        if let Some(d) = self.daemon.take() {
            if !std::thread::panicking() {
                self.rt.block_on(d.stop());
            }
        }
    }
}

/// Deletes every scene and creates the fixture; returns its id.
async fn reset(c: &mut SimulationClient<Channel>) -> Result<String, TestCaseError> {
    let setup = |what: &str, s: Status| fail(format!("setup, {what}: {:?} {}", s.code(), s.message()));
    let listed = c.list_scenes(pb::ListScenesRequest {}).await.map_err(|s| setup("ListScenes", s))?;
    for s in listed.into_inner().scenes {
        match c.delete_scene(pb::DeleteSceneRequest { scene_id: s.scene_id }).await {
            Ok(_) => {}
            Err(s) if s.code() == Code::NotFound => {}
            Err(s) => return Err(setup("DeleteScene", s)),
        }
    }
    let r = pb::CreateSceneRequest {
        source: Some(pb::create_scene_request::Source::Toml(fixture())),
        start: pb::RunMode::Paused as i32,
        ..Default::default()
    };
    Ok(c.create_scene(r).await.map_err(|s| setup("CreateScene", s))?.into_inner().scene_id)
}

/// A call's outcome judged: an answer, or a status that blames the request or a limit. INTERNAL
/// and UNKNOWN are the daemon's own failures (there is no GPU in these scenes to fail), and a
/// call that does not answer in [`CALL`] is a hang.
/// Returns the code, for the tally.
fn judge<T>(
    what: &str,
    outcome: Result<Result<T, Status>, tokio::time::error::Elapsed>,
) -> Result<Code, TestCaseError> {
    match outcome {
        Err(_) => Err(fail(format!("no answer in {CALL:?} to {what}"))),
        Ok(Err(s)) if matches!(s.code(), Code::Internal | Code::Unknown) => {
            Err(fail(format!("{:?} \"{}\" for {what}", s.code(), s.message())))
        }
        Ok(Err(s)) if s.message().trim().is_empty() => {
            Err(fail(format!("{:?} without a message for {what}", s.code())))
        }
        Ok(Err(s)) => Ok(s.code()),
        Ok(Ok(_)) => Ok(Code::Ok),
    }
}

/// Every RPC of the service, as the proto declares them.
const RPCS: [(&str, Shape); 22] = [
    ("CreateScene", Shape::Unary),
    ("DeleteScene", Shape::Unary),
    ("SaveScene", Shape::Unary),
    ("ListScenes", Shape::Unary),
    ("GetScene", Shape::Unary),
    ("SpawnWaterBody", Shape::Unary),
    ("RemoveWaterBody", Shape::Unary),
    ("AddObject", Shape::Unary),
    ("RemoveObject", Shape::Unary),
    ("MoveObject", Shape::Unary),
    ("StreamObjectPoses", Shape::ClientStream),
    ("ApplyImpulse", Shape::Unary),
    ("Control", Shape::Unary),
    ("Step", Shape::Unary),
    ("StreamHeightField", Shape::ServerStream),
    ("StreamObjectStates", Shape::ServerStream),
    ("SampleHeights", Shape::Unary),
    ("GetStats", Shape::Unary),
    ("EnableSharedMemory", Shape::Unary),
    ("DisableSharedMemory", Shape::Unary),
    ("SetTerrain", Shape::Unary),
    ("EditTerrain", Shape::Unary),
];

#[derive(Debug, Clone, Copy, PartialEq)]
enum Shape {
    Unary,
    ClientStream,
    ServerStream,
}

/// The list above is the proto's: a new RPC fails here until the fuzz targets send it.
#[test]
fn every_rpc_is_fuzzed() {
    let proto = include_str!("../proto/swp/v1/swp.proto");
    let declared: Vec<&str> = proto
        .lines()
        .filter_map(|l| l.trim().strip_prefix("rpc "))
        .map(|l| l.split('(').next().unwrap().trim())
        .collect();
    let fuzzed: Vec<&str> = RPCS.iter().map(|(name, _)| *name).collect();
    assert_eq!(declared, fuzzed);
}

// ---------------------------------------------------------------------------------------
// Raw bytes as request bodies.

/// Sends request bodies as they are and hands response bodies back undecoded, so the bytes
/// reach the daemon's decoder past the generated client's types.
#[derive(Debug, Clone, Copy, Default)]
struct RawCodec;

impl Codec for RawCodec {
    type Encode = Bytes;
    type Decode = Bytes;
    type Encoder = RawCodec;
    type Decoder = RawCodec;

    fn encoder(&mut self) -> RawCodec {
        RawCodec
    }

    fn decoder(&mut self) -> RawCodec {
        RawCodec
    }
}

impl Encoder for RawCodec {
    type Item = Bytes;
    type Error = Status;

    fn encode(&mut self, item: Bytes, buf: &mut EncodeBuf<'_>) -> Result<(), Status> {
        buf.put(item);
        Ok(())
    }
}

impl Decoder for RawCodec {
    type Item = Bytes;
    type Error = Status;

    fn decode(&mut self, buf: &mut DecodeBuf<'_>) -> Result<Option<Bytes>, Status> {
        Ok(Some(buf.copy_to_bytes(buf.remaining())))
    }
}

/// One protobuf field of any number and wire type, valid or not (3 and 4 are the deprecated
/// groups, 6 and 7 do not exist).
#[derive(Debug, Clone)]
struct Field {
    number: u32,
    wire: u8,
    payload: Vec<u8>,
    varint: u64,
}

impl Field {
    fn encode(&self, out: &mut Vec<u8>) {
        varint(out, (u64::from(self.number) << 3) | u64::from(self.wire));
        match self.wire {
            0 => varint(out, self.varint),
            1 => out.extend_from_slice(&self.varint.to_le_bytes()),
            2 => {
                varint(out, self.payload.len() as u64);
                out.extend_from_slice(&self.payload);
            }
            5 => out.extend_from_slice(&(self.varint as u32).to_le_bytes()),
            _ => out.extend_from_slice(&self.payload),
        }
    }
}

fn varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn field() -> impl Strategy<Value = Field> {
    let payload = prop_oneof![
        3 => proptest::collection::vec(any::<u8>(), 0..24),
        // A nested message of varints and doubles: shapes, poses and vectors decode from it.
        2 => proptest::collection::vec((1u32..6, any::<u64>(), any::<bool>()), 0..4).prop_map(|fs| {
            let mut out = Vec::new();
            for (n, v, double) in fs {
                varint(&mut out, (u64::from(n) << 3) | if double { 1 } else { 0 });
                if double {
                    out.extend_from_slice(&v.to_le_bytes());
                } else {
                    varint(&mut out, v);
                }
            }
            out
        }),
    ];
    let varint = prop_oneof![select(vec![0u64, 1, 2, 3, u64::MAX, 1 << 63]), any::<u64>()];
    let wire = prop_oneof![6 => select(vec![0u8, 1, 2, 5]), 1 => 0u8..8];
    (1u32..16, wire, payload, varint).prop_map(|(number, wire, payload, varint)| Field {
        number,
        wire,
        payload,
        varint,
    })
}

/// A raw request body: random bytes, or random fields, either after the fixture's id as
/// field 1 (where every scene request keeps its `scene_id`) so that the rest reaches the scene.
#[derive(Debug, Clone)]
struct RawBody {
    fixture_id: bool,
    fields: Vec<Field>,
    bytes: Option<Vec<u8>>,
}

impl RawBody {
    fn encode(&self, fixture: &str) -> Bytes {
        let mut out = Vec::new();
        if self.fixture_id {
            Field { number: 1, wire: 2, payload: fixture.as_bytes().to_vec(), varint: 0 }.encode(&mut out);
        }
        match &self.bytes {
            Some(b) => out.extend_from_slice(b),
            None => self.fields.iter().for_each(|f| f.encode(&mut out)),
        }
        Bytes::from(out)
    }
}

fn raw_body() -> impl Strategy<Value = RawBody> {
    let bytes = prop_oneof![1 => proptest::collection::vec(any::<u8>(), 0..64).prop_map(Some), 3 => Just(None)];
    (prop::bool::weighted(0.7), proptest::collection::vec(field(), 0..5), bytes)
        .prop_map(|(fixture_id, fields, bytes)| RawBody { fixture_id, fields, bytes })
}

/// One raw call: an RPC and the bodies it sends (a client stream sends each, the others the first).
fn raw_call() -> impl Strategy<Value = (usize, Vec<RawBody>)> {
    (0..RPCS.len(), proptest::collection::vec(raw_body(), 1..4))
}

async fn send_raw(channel: Channel, rpc: usize, bodies: Vec<Bytes>) -> Result<(), Status> {
    let (name, shape) = RPCS[rpc];
    let mut grpc = tonic::client::Grpc::new(channel);
    grpc.ready().await.map_err(|e| Status::unavailable(e.to_string()))?;
    let path = PathAndQuery::try_from(format!("/swp.v1.Simulation/{name}")).expect("a valid path");
    let first = bodies[0].clone();
    match shape {
        Shape::Unary => grpc.unary(Request::new(first), path, RawCodec).await.map(drop),
        Shape::ClientStream => {
            grpc.client_streaming(Request::new(tokio_stream::iter(bodies)), path, RawCodec).await.map(drop)
        }
        Shape::ServerStream => {
            let mut frames = grpc.server_streaming(Request::new(first), path, RawCodec).await?.into_inner();
            read_some(&mut frames).await
        }
    }
}

/// Reads up to two messages of a server stream, each waited for [`FRAME_WAIT`] at most.
async fn read_some<T>(s: &mut tonic::Streaming<T>) -> Result<(), Status> {
    for _ in 0..2 {
        match tokio::time::timeout(FRAME_WAIT, s.message()).await {
            Err(_) | Ok(Ok(None)) => break,
            Ok(Ok(Some(_))) => {}
            Ok(Err(e)) => return Err(e),
        }
    }
    Ok(())
}

/// Random bytes and random protobuf fields as the body of every RPC: each is decoded or
/// refused as the client's fault, never INTERNAL, and the daemon goes on answering.
#[test]
fn raw_bytes_to_every_rpc() {
    let (rig, tally) = (Rig::start("raw"), Tally::default());
    fuzz("raw bytes", 5_000, raw_call(), |(rpc, bodies)| {
        let channel = rig.daemon.as_ref().expect("running").channel.clone();
        let tally = &tally;
        rig.case(|_, fixture| async move {
            let bodies: Vec<Bytes> = bodies.iter().map(|b| b.encode(&fixture)).collect();
            let what = format!("{} {bodies:?}", RPCS[rpc].0);
            tally.add(format!("{:?}", judge(&what, tokio::time::timeout(CALL, send_raw(channel, rpc, bodies)).await)?));
            Ok(())
        })
    });
    tally.show("raw bytes");
}

// ---------------------------------------------------------------------------------------
// Well-formed requests with hostile values.

/// A scene id: the fixture's (most cases, so the request reaches a scene) or another.
#[derive(Debug, Clone)]
enum Id {
    Fixture,
    Other(String),
}

impl Id {
    fn of(&self, fixture: &str) -> String {
        match self {
            Id::Fixture => fixture.to_string(),
            Id::Other(s) => s.clone(),
        }
    }
}

fn id() -> impl Strategy<Value = Id> {
    let other = prop_oneof![
        select(vec!["", "scene-0", "scene-2", "scene-18446744073709551616", "scène", "\0", " scene-1"])
            .prop_map(String::from),
        "x{300}",
        ".{0,12}",
    ];
    prop_oneof![8 => Just(Id::Fixture), 1 => other.prop_map(Id::Other)]
}

const NASTY_F64: &[f64] = &[
    0.0,
    -0.0,
    5e-324,
    f64::MIN_POSITIVE,
    1e-300,
    -1e-300,
    1e308,
    -1e308,
    f64::MAX,
    f64::MIN,
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    -1.0,
    1e4,
    1e6,
    1e7,
    1e7 + 1.0,
];

/// A float on the scale `lo..hi` most of the time, otherwise an edge case or any f64. Most
/// messages carry several floats, and one hostile float is enough to have a request refused
/// at its first check: the odds keep a fair share of requests whole, so that they reach the
/// scene and what it does with them.
fn float(lo: f64, hi: f64) -> impl Strategy<Value = f64> {
    prop_oneof![24 => lo..hi, 2 => select(NASTY_F64), 1 => any::<f64>()]
}

/// A point in or near the fixture's domain, `[0, 2] × [0, 1]`.
fn vec2() -> impl Strategy<Value = pb::Vec2> {
    (float(-0.1, 2.1), float(-0.1, 1.1)).prop_map(|(x, y)| pb::Vec2 { x, y })
}

/// A point well inside the fixture's domain: where a shape or region starts, so that with an
/// [`extent`] it mostly fits (one that does not is refused before the scene sees it).
fn inner() -> impl Strategy<Value = pb::Vec2> {
    (float(0.1, 1.4), float(0.1, 0.6)).prop_map(|(x, y)| pb::Vec2 { x, y })
}

/// A size on the scale of the fixture's shapes.
fn extent() -> impl Strategy<Value = pb::Vec2> {
    (float(0.0, 0.5), float(0.0, 0.3)).prop_map(|(x, y)| pb::Vec2 { x, y })
}

fn some<T: Debug>(s: impl Strategy<Value = T>) -> impl Strategy<Value = Option<T>> {
    prop::option::weighted(0.95, s)
}

fn velocity() -> impl Strategy<Value = pb::Vec2> {
    (float(-2.0, 2.0), float(-2.0, 2.0)).prop_map(|(x, y)| pb::Vec2 { x, y })
}

/// A rectangle as a corner and an extent (so mostly `min < max`), or two unrelated corners.
fn rect() -> impl Strategy<Value = pb::Rect> {
    let sized = (inner(), extent())
        .prop_map(|(min, e)| pb::Rect { max: Some(pb::Vec2 { x: min.x + e.x, y: min.y + e.y }), min: Some(min) });
    prop_oneof![4 => sized, 1 => (some(vec2()), some(vec2())).prop_map(|(min, max)| pb::Rect { min, max })]
}

/// A polygon: convex (vertices round a centre at increasing angles, what an object needs),
/// or any vertices.
fn polygon() -> impl Strategy<Value = pb::Polygon> {
    let convex = (inner(), float(0.01, 0.1), proptest::collection::vec(0.0..std::f64::consts::TAU, 3..9)).prop_map(
        |(c, r, mut angles)| {
            angles.sort_by(f64::total_cmp);
            let vertices = angles.iter().map(|a| pb::Vec2 { x: c.x + r * a.cos(), y: c.y + r * a.sin() }).collect();
            pb::Polygon { vertices }
        },
    );
    prop_oneof![
        3 => convex,
        2 => proptest::collection::vec(vec2(), 0..10).prop_map(|vertices| pb::Polygon { vertices }),
        // Around `limits.max_shape_vertices` (1024).
        1 => proptest::collection::vec(vec2(), 1020..1030).prop_map(|vertices| pb::Polygon { vertices }),
    ]
}

fn shape() -> impl Strategy<Value = Option<pb::Shape>> {
    use pb::shape::Kind;
    let kind = prop_oneof![
        3 => rect().prop_map(Kind::Rect),
        2 => (some(inner()), some(extent()), float(-4.0, 4.0))
            .prop_map(|(center, size, angle)| Kind::Box(pb::RotatedBox { center, size, angle })),
        2 => (some(inner()), float(0.0, 0.1)).prop_map(|(center, radius)| Kind::Circle(pb::Circle { center, radius })),
        2 => polygon().prop_map(Kind::Polygon),
    ];
    some(some(kind).prop_map(|kind| pb::Shape { kind }))
}

fn water_body() -> impl Strategy<Value = pb::WaterBody> {
    let surface = prop::option::of((float(-1.0, 1.0), some(velocity()), some(velocity())))
        .prop_map(|s| s.map(|(elevation, slope, origin)| pb::SurfacePlane { elevation, slope, origin }));
    (shape(), float(0.0, 0.5), some(velocity()), surface).prop_map(|(shape, depth, velocity, surface)| pb::WaterBody {
        shape,
        depth,
        velocity,
        surface,
    })
}

fn object_spec() -> impl Strategy<Value = pb::ObjectSpec> {
    let opt = |lo, hi| prop::option::weighted(0.3, float(lo, hi));
    let body = (any::<bool>(), opt(0.0, 20.0), opt(0.0, 2000.0), opt(0.0, 0.5), opt(0.0, 1.0), opt(0.0, 5.0));
    (shape(), some(velocity()), float(-3.0, 3.0), prop::option::of(float(0.0, 1.0)), body).prop_map(
        |(shape, velocity, angular_velocity, depth, (dynamic, mass, density, draft, inertia, damping))| {
            pb::ObjectSpec {
                shape,
                velocity,
                angular_velocity,
                depth,
                dynamic,
                mass,
                density,
                draft,
                inertia,
                linear_damping: damping,
                angular_damping: damping,
            }
        },
    )
}

fn pose() -> impl Strategy<Value = pb::ObjectPose> {
    (some(vec2()), float(-4.0, 4.0), some(velocity()), float(-3.0, 3.0)).prop_map(
        |(position, angle, velocity, angular_velocity)| pb::ObjectPose { position, angle, velocity, angular_velocity },
    )
}

/// An enum field of `n` values: one of them, the one past them, or any i32.
fn enum_value(n: i32) -> impl Strategy<Value = i32> {
    prop_oneof![12 => 0..n, 1 => Just(n), 1 => any::<i32>()]
}

/// The fixture's body (1) or object (2), one added in the case (from 3), 0, or any id.
fn body_or_object(fixture_id: u64) -> impl Strategy<Value = u64> {
    prop_oneof![4 => Just(fixture_id), 3 => 0u64..6, 1 => any::<u64>()]
}

fn object_id() -> impl Strategy<Value = u64> {
    body_or_object(2)
}

fn text(choices: &'static [&'static str]) -> impl Strategy<Value = String> {
    prop_oneof![4 => select(choices).prop_map(String::from), 1 => "[a-z\\-]{0,10}", 1 => ".{0,4}"]
}

fn scene_spec() -> impl Strategy<Value = pb::SceneSpec> {
    let opt = |s: BoxedStrategy<f64>| prop::option::weighted(0.3, s);
    // The fixture's domain or one like it, so that the bodies and objects (drawn for the
    // fixture) often fit.
    let corner = (float(-0.5, 0.1), float(-0.5, 0.1)).prop_map(|(x, y)| pb::Vec2 { x, y });
    let size = (float(0.3, 3.0), float(0.3, 2.0)).prop_map(|(x, y)| pb::Vec2 { x, y });
    let domain =
        (some(corner), some(size), enum_value(4), enum_value(4)).prop_map(|(min, size, boundary_x, boundary_y)| {
            let max = match (&min, size) {
                (Some(m), Some(s)) => Some(pb::Vec2 { x: m.x + s.x, y: m.y + s.y }),
                (_, s) => s,
            };
            pb::Domain { min, max, boundary_x, boundary_y }
        });
    let physics = (
        opt(float(0.03, 0.2).boxed()),
        opt(float(1.0, 5.0).boxed()),
        opt(float(0.0, 20.0).boxed()),
        opt(float(0.0, 0.01).boxed()),
        opt(float(0.0, 1.0).boxed()),
        opt(float(0.0, 1.0).boxed()),
        opt(float(0.0, 0.01).boxed()),
    );
    let rest = (
        prop::option::weighted(0.3, text(&["paper", "consistent"])),
        prop::option::weighted(0.3, text(&["symplectic-euler", "leapfrog"])),
        opt(float(0.0, 0.05).boxed()),
        opt(float(0.0, 1.0).boxed()),
        prop::option::weighted(0.3, prop_oneof![select(vec![0u64, 1, 100, 20_000, 20_001]), any::<u64>()]),
        prop::option::weighted(0.3, text(&["paper", "fast", "balanced", "accurate"])),
        prop::option::weighted(0.3, text(&["hex", "square"])),
        prop::option::weighted(0.3, text(&["fixed", "adaptive"])),
        opt(float(1.0, 4.5).boxed()),
    );
    let bed_slope = prop::option::weighted(0.3, text(&["point", "kernel"]));
    let solver = (physics, rest, bed_slope).prop_map(
        |(
            (spacing, smoothing_ratio, gravity, viscosity, artificial_viscosity, cfl, dt),
            (kernel, integrator, max_dt, max_cfl, max_particles, quality, lattice, smoothing, max_smoothing_growth),
            bed_slope,
        )| pb::SolverSettings {
            spacing,
            smoothing_ratio,
            gravity,
            viscosity,
            artificial_viscosity,
            kernel,
            integrator,
            cfl,
            dt,
            max_dt,
            max_cfl,
            max_particles,
            quality,
            lattice,
            smoothing,
            max_smoothing_growth,
            bed_slope,
        },
    );
    (
        some(domain),
        some(solver),
        proptest::collection::vec(water_body(), 0..3),
        proptest::collection::vec(object_spec(), 0..2),
        prop::option::weighted(0.2, float(0.01, 0.5)),
        (prop::option::weighted(0.1, heightmap()), proptest::collection::vec(terrain_layer(), 0..2)),
    )
        .prop_map(|(domain, solver, water, objects, output_cell, (heightmap, terrain))| pb::SceneSpec {
            domain,
            solver,
            water,
            objects,
            output_cell,
            heightmap,
            terrain,
        })
}

/// An analytic layer with hostile values.
fn terrain_layer() -> impl Strategy<Value = pb::TerrainLayer> {
    use pb::terrain_layer::Kind;
    let kind = prop_oneof![
        (some(vec2()), float(-1.0, 1.0), some(velocity()))
            .prop_map(|(origin, elevation, slope)| Kind::Plane(pb::PlaneLayer { origin, elevation, slope })),
        (some(vec2()), float(0.0, 1.0), float(-0.5, 0.5))
            .prop_map(|(center, radius, height)| Kind::Bump(pb::BumpLayer { center, radius, height })),
        (some(vec2()), float(0.0, 2.0), float(-0.5, 0.5))
            .prop_map(|(center, radius, depth)| Kind::Paraboloid(pb::ParaboloidLayer { center, radius, depth })),
    ];
    some(kind).prop_map(|kind| pb::TerrainLayer { kind })
}

/// A small heightmap, its size sometimes not its data's, its values sometimes NaN; or a file's
/// bytes that are junk, or a PNG header that declares a huge image.
fn heightmap() -> impl Strategy<Value = pb::Heightmap> {
    let grid = (0u32..6, 0u32..6, proptest::collection::vec(float(-0.5, 0.5), 0..40), prop::option::of(rect()))
        .prop_map(|(nx, ny, values, span)| pb::Heightmap {
            nx,
            ny,
            elevations: values.iter().map(|&v| v as f32).collect(),
            span,
            ..Default::default()
        });
    let bomb = b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR\0\x01\0\0\0\x01\0\0\x10\0\0\0\0\0\0\0\0".to_vec();
    let file = prop_oneof![Just(bomb), proptest::collection::vec(any::<u8>(), 0..64)]
        .prop_map(|file| pb::Heightmap { file, ..Default::default() });
    prop_oneof![4 => grid, 1 => file]
}

fn create_request() -> impl Strategy<Value = pb::CreateSceneRequest> {
    use pb::create_scene_request::Source;
    let source = prop_oneof![
        2 => scene_spec().prop_map(Source::Spec),
        2 => mutated(text_edit()).prop_map(|(seed, edits)| {
            Source::Toml(String::from_utf8(apply(seed, &edits, true)).expect("text edits keep UTF-8"))
        }),
        1 => mutated_snapshot().prop_map(Source::Snapshot),
    ];
    // No "gpu": CI's lavapipe would make each such case a software-GPU scene, the GPU suites'
    // work, at a cost of seconds; "auto" takes a hardware GPU only.
    let backend = prop_oneof![4 => select(vec!["", "auto", "cpu"]).prop_map(String::from), 1 => "[a-z]{0,6}"]
        .prop_filter("no software-GPU scenes", |b| b != "gpu");
    (some(source), backend, enum_value(4), prop_oneof![4 => Just(String::new()), 1 => ".{0,300}"])
        .prop_map(|(source, backend, start, name)| pb::CreateSceneRequest { source, backend, start, name })
}

fn step_request() -> impl Strategy<Value = pb::StepRequest> {
    use pb::step_request::Amount;
    let steps = prop_oneof![
        6 => 0u64..20,
        1 => select(vec![MAX_STEP_STEPS, MAX_STEP_STEPS + 1, u64::MAX]),
        1 => any::<u64>(),
    ];
    let seconds = prop_oneof![6 => 0.0..0.05f64, 1 => select(vec![MAX_STEP_SECONDS, MAX_STEP_SECONDS * 2.0]), 2 => select(NASTY_F64)];
    let amount = prop_oneof![steps.prop_map(Amount::Steps), seconds.prop_map(Amount::Seconds)];
    some(amount).prop_map(|amount| pb::StepRequest { scene_id: String::new(), amount })
}

/// Cell sizes: 0 (the scene's), on the scale of the fixture's spacing, or hostile.
fn cell() -> impl Strategy<Value = f64> {
    prop_oneof![1 => Just(0.0), 4 => 0.005..0.5f64, 2 => select(NASTY_F64)]
}

fn rate() -> impl Strategy<Value = f64> {
    prop_oneof![4 => 0.1..1000.0f64, 2 => select(NASTY_F64)]
}

fn stream_request() -> impl Strategy<Value = pb::StreamHeightFieldRequest> {
    (
        prop::option::weighted(0.5, rect()),
        cell(),
        rate(),
        prop_oneof![4 => 1e-5..0.1f64, 2 => select(NASTY_F64)],
        enum_value(3),
        enum_value(3),
    )
        .prop_map(|(region, cell, rate, max_error, codec, raster)| pb::StreamHeightFieldRequest {
            height: 0,
            scene_id: String::new(),
            region,
            cell,
            rate,
            max_error,
            codec,
            raster,
        })
}

fn shm_request() -> impl Strategy<Value = pb::EnableSharedMemoryRequest> {
    (prop::option::weighted(0.5, rect()), cell(), rate(), enum_value(3)).prop_map(|(region, cell, rate, raster)| {
        pb::EnableSharedMemoryRequest { height: 0, scene_id: String::new(), region, cell, rate, raster }
    })
}

fn move_request() -> impl Strategy<Value = (Id, pb::MoveObjectRequest)> {
    (id(), object_id(), some(pose()))
        .prop_map(|(id, object_id, pose)| (id, pb::MoveObjectRequest { scene_id: String::new(), object_id, pose }))
}

/// One request of a case.
#[derive(Debug, Clone)]
enum Op {
    Create(Box<pb::CreateSceneRequest>),
    Delete(Id),
    Save(Id),
    List,
    Get(Id),
    Spawn(Id, pb::WaterBody),
    RemoveBody(Id, u64),
    AddObject(Id, pb::ObjectSpec),
    RemoveObject(Id, u64),
    Move(Id, pb::MoveObjectRequest),
    Impulse(Id, pb::ApplyImpulseRequest),
    Poses(Vec<(Id, pb::MoveObjectRequest)>),
    Control(Id, i32, Option<f64>),
    Step(Id, pb::StepRequest),
    Stream(Id, pb::StreamHeightFieldRequest),
    StreamObjects(Id, f64),
    Sample(Id, Vec<pb::Vec2>),
    Stats(Id),
    EnableShm(Id, pb::EnableSharedMemoryRequest),
    DisableShm(Id),
    SetTerrain(Id, Option<pb::Heightmap>, Vec<pb::TerrainLayer>),
    EditTerrain(Id, pb::EditTerrainRequest),
}

fn op() -> impl Strategy<Value = Op> {
    let factor = prop::option::weighted(0.7, prop_oneof![4 => 0.01..10.0f64, 1 => Just(1e6), 2 => select(NASTY_F64)]);
    let inside = || (float(0.0, 2.0), float(0.0, 1.0)).prop_map(|(x, y)| pb::Vec2 { x, y });
    let points = prop_oneof![
        6 => proptest::collection::vec(inside(), 0..8),
        2 => proptest::collection::vec(vec2(), 0..8),
        // Around `limits.max_sample_points` (1000).
        1 => proptest::collection::vec(inside(), 999..1002),
    ];
    prop_oneof![
        3 => create_request().prop_map(|r| Op::Create(Box::new(r))),
        1 => id().prop_map(Op::Delete),
        1 => Just(Op::List),
        1 => id().prop_map(Op::Get),
        3 => (id(), water_body()).prop_map(|(i, b)| Op::Spawn(i, b)),
        1 => (id(), body_or_object(1)).prop_map(|(i, b)| Op::RemoveBody(i, b)),
        3 => (id(), object_spec()).prop_map(|(i, o)| Op::AddObject(i, o)),
        1 => (id(), object_id()).prop_map(|(i, o)| Op::RemoveObject(i, o)),
        2 => move_request().prop_map(|(i, m)| Op::Move(i, m)),
        2 => (id(), object_id(), prop::option::of((float(-50.0, 50.0), float(-50.0, 50.0))), prop::option::of(vec2()))
            .prop_map(|(i, object_id, impulse, point)| {
                let impulse = impulse.map(|(x, y)| pb::Vec2 { x, y });
                Op::Impulse(i, pb::ApplyImpulseRequest { scene_id: String::new(), object_id, impulse, point })
            }),
        2 => proptest::collection::vec(move_request(), 0..6).prop_map(Op::Poses),
        2 => (id(), enum_value(4), factor).prop_map(|(i, m, f)| Op::Control(i, m, f)),
        3 => (id(), step_request()).prop_map(|(i, s)| Op::Step(i, s)),
        2 => (id(), stream_request()).prop_map(|(i, s)| Op::Stream(i, s)),
        1 => (id(), rate()).prop_map(|(i, rate)| Op::StreamObjects(i, rate)),
        2 => (id(), points).prop_map(|(i, p)| Op::Sample(i, p)),
        1 => id().prop_map(Op::Stats),
        1 => id().prop_map(Op::Save),
        2 => (id(), shm_request()).prop_map(|(i, s)| Op::EnableShm(i, s)),
        1 => id().prop_map(Op::DisableShm),
        2 => (id(), prop::option::of(heightmap()), proptest::collection::vec(terrain_layer(), 0..3))
            .prop_map(|(i, h, l)| Op::SetTerrain(i, h, l)),
        2 => (id(), shape(), enum_value(4), float(-0.5, 0.5), prop_oneof![3 => Just(0.0), 1 => float(0.0, 0.5)])
            .prop_map(|(i, shape, edit, amount, cell)| {
                Op::EditTerrain(i, pb::EditTerrainRequest { scene_id: String::new(), shape, edit, amount, cell })
            }),
    ]
}

impl Op {
    async fn send(self, c: &mut SimulationClient<Channel>, fixture: &str) -> Result<(), Status> {
        match self {
            Op::Create(r) => c.create_scene(*r).await.map(drop),
            Op::Delete(i) => c.delete_scene(pb::DeleteSceneRequest { scene_id: i.of(fixture) }).await.map(drop),
            Op::Save(i) => c.save_scene(pb::SaveSceneRequest { scene_id: i.of(fixture) }).await.map(drop),
            Op::List => c.list_scenes(pb::ListScenesRequest {}).await.map(drop),
            Op::Get(i) => c.get_scene(pb::GetSceneRequest { scene_id: i.of(fixture) }).await.map(drop),
            Op::Spawn(i, body) => c
                .spawn_water_body(pb::SpawnWaterBodyRequest { scene_id: i.of(fixture), body: Some(body) })
                .await
                .map(drop),
            Op::RemoveBody(i, body_id) => {
                c.remove_water_body(pb::RemoveWaterBodyRequest { scene_id: i.of(fixture), body_id }).await.map(drop)
            }
            Op::AddObject(i, spec) => {
                c.add_object(pb::AddObjectRequest { scene_id: i.of(fixture), spec: Some(spec) }).await.map(drop)
            }
            Op::RemoveObject(i, object_id) => {
                c.remove_object(pb::RemoveObjectRequest { scene_id: i.of(fixture), object_id }).await.map(drop)
            }
            Op::Move(i, r) => c.move_object(pb::MoveObjectRequest { scene_id: i.of(fixture), ..r }).await.map(drop),
            Op::Impulse(i, r) => {
                c.apply_impulse(pb::ApplyImpulseRequest { scene_id: i.of(fixture), ..r }).await.map(drop)
            }
            Op::Poses(moves) => {
                let moves: Vec<_> =
                    moves.into_iter().map(|(i, r)| pb::MoveObjectRequest { scene_id: i.of(fixture), ..r }).collect();
                c.stream_object_poses(tokio_stream::iter(moves)).await.map(drop)
            }
            Op::Control(i, mode, real_time_factor) => {
                c.control(pb::ControlRequest { scene_id: i.of(fixture), mode, real_time_factor }).await.map(drop)
            }
            Op::Step(i, r) => c.step(pb::StepRequest { scene_id: i.of(fixture), ..r }).await.map(drop),
            Op::Stream(i, r) => {
                let r = pb::StreamHeightFieldRequest { scene_id: i.of(fixture), ..r };
                read_some(&mut c.stream_height_field(r).await?.into_inner()).await
            }
            Op::StreamObjects(i, rate) => {
                let r = pb::StreamObjectStatesRequest { scene_id: i.of(fixture), rate };
                read_some(&mut c.stream_object_states(r).await?.into_inner()).await
            }
            Op::Sample(i, points) => {
                c.sample_heights(pb::SampleHeightsRequest { scene_id: i.of(fixture), points }).await.map(drop)
            }
            Op::Stats(i) => c.get_stats(pb::GetStatsRequest { scene_id: i.of(fixture) }).await.map(drop),
            Op::EnableShm(i, r) => {
                c.enable_shared_memory(pb::EnableSharedMemoryRequest { scene_id: i.of(fixture), ..r }).await.map(drop)
            }
            Op::DisableShm(i) => {
                c.disable_shared_memory(pb::DisableSharedMemoryRequest { scene_id: i.of(fixture) }).await.map(drop)
            }
            Op::SetTerrain(i, heightmap, layers) => {
                c.set_terrain(pb::SetTerrainRequest { scene_id: i.of(fixture), heightmap, layers }).await.map(drop)
            }
            Op::EditTerrain(i, r) => {
                c.edit_terrain(pb::EditTerrainRequest { scene_id: i.of(fixture), ..r }).await.map(drop)
            }
        }
    }
}

/// Sequences of well-formed requests with hostile values against a scene with water and an
/// object: every answer is a response or a status that blames the request or a limit, no call
/// hangs, and the daemon goes on answering.
#[test]
fn hostile_requests_to_every_rpc() {
    let (rig, tally) = (Rig::start("requests"), Tally::default());
    fuzz("requests", 2_500, proptest::collection::vec(op(), 1..8), |ops| {
        let tally = &tally;
        rig.case(|mut c, fixture| async move {
            for op in ops {
                let what = format!("{op:?}");
                let name = what.split(['(', ' ']).next().unwrap_or_default().to_string();
                let code = judge(&what, tokio::time::timeout(CALL, op.send(&mut c, &fixture)).await)?;
                tally.add(format!("{name} {}", if code == Code::Ok { "answered" } else { "refused" }));
            }
            Ok(())
        })
    });
    tally.show("requests");
}
