//! The Python client (`clients/python`) against the real thing: its SWPZ decoder against the
//! Rust one, and `game_server.py` against a daemon on 127.0.0.1:0.
//!
//! Needs `pip install ./clients/python`; skipped with a line saying so when it is missing,
//! unless SWP_REQUIRE_PYTHON=1 (CI), where a missing client fails.

use std::process::Command;

use swp::field::codec;
use swp::service::{BackendSetting, Background, Config};

fn python_client() -> bool {
    let ok = Command::new("python3").args(["-c", "import swp_client"]).output().is_ok_and(|o| o.status.success());
    if !ok {
        if std::env::var("SWP_REQUIRE_PYTHON").is_ok_and(|v| v == "1") {
            panic!("SWP_REQUIRE_PYTHON=1 but `import swp_client` fails: pip install ./clients/python");
        }
        eprintln!("skipped: the Python client is not installed (pip install ./clients/python)");
    }
    ok
}

#[test]
fn the_python_decoder_matches_the_rust_one_bit_for_bit() {
    if !python_client() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (nx, ny) = (37, 23);
    let smooth: Vec<f32> =
        (0..nx * ny).map(|k| 0.3 + 0.05 * ((k % nx) as f32 * 0.2).sin() * ((k / nx) as f32 * 0.1).cos()).collect();
    let mut nasty = smooth.clone();
    // Escapes (NaN, ∞, values beyond i32 quanta), long residuals and escape runs.
    for (k, v) in
        [(0, f32::NAN), (5, 1e30), (40, -2.0e5), (41, 2.0e5), (100, f32::INFINITY), (101, f32::NAN), (102, 7.0)]
    {
        nasty[k] = v;
    }
    for (name, data, bound) in [("smooth", &smooth, 1e-3), ("fine", &smooth, 1e-6), ("nasty", &nasty, 1e-4)] {
        let frame = codec::encode(data, nx, ny, bound).unwrap();
        let want = codec::decode(&frame).unwrap().data;
        let (fp, out) = (dir.path().join(format!("{name}.swpz")), dir.path().join(format!("{name}.f32")));
        std::fs::write(&fp, &frame).unwrap();
        let run = Command::new("python3").args(["-m", "swp_client.decode_file"]).arg(&fp).arg(&out).output().unwrap();
        assert!(run.status.success(), "{name}: {}", String::from_utf8_lossy(&run.stderr));
        let got: Vec<u32> =
            std::fs::read(&out).unwrap().chunks_exact(4).map(|b| u32::from_le_bytes(b.try_into().unwrap())).collect();
        let want: Vec<u32> = want.iter().map(|v| v.to_bits()).collect();
        assert_eq!(got, want, "{name}: the Python decoder gives the Rust decoder's values");
    }
}

#[test]
fn the_python_game_server_drives_a_boat_on_a_real_daemon() {
    if !python_client() {
        return;
    }
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let config = Config {
        listen: "127.0.0.1:0".parse().unwrap(),
        backend: BackendSetting::Cpu,
        demo: String::new(),
        ..Config::default()
    };
    let server = runtime.block_on(Background::start(config)).unwrap();
    let addr = server.addr;
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/clients/python/game_server.py");
    let run =
        Command::new("python3").arg(script).args(["--address", &addr.to_string(), "--seconds", "3"]).output().unwrap();
    let out = String::from_utf8_lossy(&run.stdout);
    assert!(run.status.success(), "game_server.py failed:\n{out}\n{}", String::from_utf8_lossy(&run.stderr));
    assert!(out.contains("wave ahead of the bow"), "it printed wave heights:\n{out}");
    let summary = out.lines().last().unwrap();
    let applied: u64 = summary.split_whitespace().nth(2).unwrap().trim_end_matches(',').parse().unwrap();
    assert!(applied > 60, "about 60 poses a second were applied: {summary}");
    runtime.block_on(server.stop()).unwrap();
}
