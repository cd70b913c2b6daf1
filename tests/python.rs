//! The Python client (`clients/python`) against the real thing: its SWPZ decoder against the
//! Rust one, `game_server.py` against a daemon on 127.0.0.1:0, and its shared-memory reader
//! against the daemon's frames.
//!
//! Needs `pip install ./clients/python`; skipped with a line saying so when it is missing,
//! unless SWP_REQUIRE_PYTHON=1 (CI), where a missing client fails.

mod common;

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};

use common::daemon::{cpu_config, create, stepped_fields, Daemon, DAM};
use swp::service::proto as pb;
use swp::shm::ShmSettings;

use swp::field::codec;
use swp::service::{Background, Config};
use swp::solver::BackendChoice;

fn python_client() -> bool {
    let ok = Command::new("python3").args(["-c", "import swp_client"]).output().is_ok_and(|o| o.status.success());
    if !ok {
        if common::required("SWP_REQUIRE_PYTHON") {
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
    // Both decoders refuse bytes after the zstd frame (python-zstandard alone would ignore them).
    let mut junk = codec::encode(&smooth, nx, ny, 1e-3).unwrap();
    junk.extend_from_slice(&[0x28, 0xb5, 0x2f, 0xfd]);
    assert!(codec::decode(&junk).is_err());
    let (fp, out) = (dir.path().join("junk.swpz"), dir.path().join("junk.f32"));
    std::fs::write(&fp, &junk).unwrap();
    let run = Command::new("python3").args(["-m", "swp_client.decode_file"]).arg(&fp).arg(&out).output().unwrap();
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success() && err.contains("CodecError"), "the Python decoder refuses it too: {err}");
}

#[test]
fn the_python_game_server_drives_a_boat_on_a_real_daemon() {
    if !python_client() {
        return;
    }
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let config = Config {
        listen: "127.0.0.1:0".parse().unwrap(),
        backend: BackendChoice::Cpu,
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

#[test]
fn the_python_shared_memory_reader_maps_the_daemons_frames() {
    if !python_client() {
        return;
    }
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let shm = ShmSettings { prefix: format!("swp-test-{}-python", std::process::id()), ..ShmSettings::default() };
    let mut d = runtime.block_on(Daemon::start(Config { shm, ..cpu_config() }));
    let toml = format!("{DAM}\n[[object]]\ncircle = {{ center = [0.5, 0.2], radius = 0.08 }}\n");
    let id = runtime.block_on(create(&mut d.client, &toml, pb::RunMode::LockStep));
    let on = pb::EnableSharedMemoryRequest { scene_id: id.clone(), cell: 0.05, rate: 50.0, ..Default::default() };
    let on = runtime.block_on(d.client.enable_shared_memory(on)).unwrap().into_inner();
    let dir = tempfile::tempdir().unwrap();
    let mut reader = Command::new("python3")
        .args(["-m", "swp_client.shm", &on.service_name, "--objects", &on.objects_service_name, "--frames", "4"])
        .arg("--out")
        .arg(dir.path())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(reader.stdout.take().unwrap()).lines();
    assert!(lines.next().unwrap().unwrap().contains("subscribed"));
    // Lock-step, one frame per Step: the reader confirms each before the next is made.
    let mut frames = vec![];
    for k in 0..4 {
        if k > 0 {
            let r = pb::StepRequest { scene_id: id.clone(), amount: Some(pb::step_request::Amount::Seconds(0.02)) };
            runtime.block_on(d.client.step(r)).unwrap();
        }
        let line = lines.next().expect("a line per frame").unwrap();
        let v: serde_json::Value = serde_json::from_str(&line).unwrap();
        assert_eq!(v["sequence"], k, "{line}");
        assert_eq!((v["nx"].as_u64(), v["ny"].as_u64()), (Some(40), Some(12)));
        assert_eq!(v["scene_id"], id.as_str());
        assert_eq!(v["zero_copy"], true, "the numpy array is the shared-memory sample itself");
        let boat = &v["objects"][0];
        let info = runtime.block_on(d.client.get_scene(pb::GetSceneRequest { scene_id: id.clone() }));
        let o = &info.unwrap().into_inner().objects[0];
        assert_eq!((boat["id"].as_u64(), boat["vertices"].as_u64()), (Some(o.object_id), Some(32)), "{line}");
        assert_eq!(boat["position"], serde_json::json!([0.5, 0.2]), "{line}");
        // The first frame was made before the reader subscribed to the objects: no load in it.
        if k == 0 {
            assert!(boat["torque"].is_null() && boat["force"][0].is_null(), "{line}");
        } else {
            let f = o.force.unwrap();
            // To the last bits JSON text round-trips through serde_json without float_roundtrip.
            let same = |a: &serde_json::Value, b: f64| a.as_f64().is_some_and(|a| (a - b).abs() <= 1e-12 * b.abs());
            let load = [(&boat["force"][0], f.x), (&boat["force"][1], f.y), (&boat["torque"], o.torque)];
            assert!(load.iter().all(|(a, b)| same(a, *b)), "frame {k}: GetScene's load {f:?} {}: {line}", o.torque);
            assert!(boat["surface"].as_f64().is_some_and(|s| s > 0.0), "{line}");
        }
        frames.push(v["time"].as_f64().unwrap());
    }
    assert!(reader.wait().unwrap().success());
    for (k, (time, want)) in stepped_fields(&toml, 0.02, 4, 0.05).into_iter().enumerate() {
        assert_eq!(frames[k], time, "frame {k} is of the time the Step reached");
        let got: Vec<f32> = std::fs::read(dir.path().join(format!("{k}.f32")))
            .unwrap()
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
            .collect();
        assert!(got == want, "frame {k} as numpy read it is the solver's field exactly");
    }
    runtime.block_on(d.stop());
}
