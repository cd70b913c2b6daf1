//! The `swp` command line as other tools script it: outputs, exit statuses, JSON fields.

mod common;

use std::path::Path;
use std::process::{Command, Output};

fn swp(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_swp")).args(args).output().expect("swp runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// numpy must read the outputs as they are. CI sets SWP_REQUIRE_NUMPY=1; elsewhere the check
/// is skipped, with a line saying so, when python3 has no numpy.
fn check_with_numpy(dir: &Path, nx: u64, ny: u64, particles: u64) {
    let have = Command::new("python3").args(["-c", "import numpy"]).status().map(|s| s.success()).unwrap_or(false);
    if !have {
        assert!(!common::required("SWP_REQUIRE_NUMPY"), "SWP_REQUIRE_NUMPY=1 but python3 cannot import numpy");
        eprintln!("skipping the numpy check: python3 with numpy not found");
        return;
    }
    let script = format!(
        "import numpy as np, sys\n\
         h = np.load(sys.argv[1] + '/heights.npy'); p = np.load(sys.argv[1] + '/particles.npy')\n\
         assert h.dtype == np.float32 and h.shape == ({ny}, {nx}), (h.dtype, h.shape)\n\
         assert p.dtype == np.float32 and p.shape == ({particles}, 5), (p.dtype, p.shape)\n\
         assert np.isfinite(h).all() and np.isfinite(p).all()\n\
         assert abs(h[:, :5].mean() - 1.0) < 0.05, h[:, :5].mean()\n"
    );
    let out = Command::new("python3").args(["-c", &script, dir.to_str().unwrap()]).output().unwrap();
    assert!(out.status.success(), "numpy could not read the outputs: {}", stderr(&out));
}

#[test]
fn simulate_a_preset_writes_numpy_arrays_and_meta() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let o = swp(&["simulate", "--preset", "dam-break-dry", "--until", "0.1", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("meta.json")).unwrap()).unwrap();
    for key in [
        "origin",
        "cell",
        "nx",
        "ny",
        "time",
        "steps",
        "particles",
        "total_volume",
        "outflow_volume",
        "wall_seconds",
        "passes",
        "backend",
        "adapter",
        "adapter_type",
        "pass_times",
    ] {
        assert!(meta.get(key).is_some(), "meta.json lacks {key}");
    }
    assert_eq!(meta["pass_times"], true, "the CPU times its passes");
    assert!((meta["time"].as_f64().unwrap() - 0.1).abs() < 1e-9);
    assert_eq!(meta["nx"], 500);
    assert_eq!(meta["ny"], 16);
    assert!(meta["passes"].as_array().unwrap().iter().any(|p| p["name"] == "height"));
    assert!(!meta["passes"].as_array().unwrap().iter().any(|p| p["name"] == "viscosity"));
    let n = meta["particles"].as_u64().unwrap();
    check_with_numpy(&out, 500, 16, n);
    let objects: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("objects.json")).unwrap()).unwrap();
    assert_eq!(objects, serde_json::json!([]), "a scene without objects lists none");
    // A second run into the same folder replaces the files.
    let o = swp(&["simulate", "--preset", "dam-break-dry", "--until", "0.05", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let leftovers: Vec<_> = std::fs::read_dir(tmp.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(leftovers.len(), 1, "staging folders left behind: {leftovers:?}");
}

/// `objects.json`: per object its id, pose, velocity and the water's force and torque on it at
/// the final time; a boat crossing a pond at 1 m/s is held back by the water.
#[test]
fn simulate_writes_each_objects_state_and_load() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let o = swp(&["simulate", "--preset", "pond-boat", "--until", "0.5", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let objects: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("objects.json")).unwrap()).unwrap();
    let list = objects.as_array().unwrap();
    assert_eq!(list.len(), 1);
    let boat = &list[0];
    for key in ["id", "position", "angle", "velocity", "angular_velocity", "force", "torque"] {
        assert!(boat.get(key).is_some(), "objects.json lacks {key}: {boat}");
    }
    assert_eq!(boat["id"], 0);
    let x = |key: &str| boat[key][0].as_f64().unwrap();
    // The boat starts at x = 0.8 m and moves at 1 m/s.
    assert!((x("position") - 1.3).abs() < 1e-9 && x("velocity") == 1.0, "{boat}");
    assert!(x("force") < -10.0, "the water holds the boat back: {boat}");
}

#[test]
fn presets_are_listed() {
    let o = swp(&["presets"]);
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    for name in ["dam-break-dry", "dam-break-wet", "pond-boat"] {
        assert!(text.contains(name), "{text}");
    }
}

/// A thread count beyond what the machine can use is refused before any thread starts.
#[test]
fn an_absurd_thread_count_is_refused() {
    for n in ["0", "100000"] {
        let o = swp(&["--threads", n, "presets"]);
        assert_eq!(o.status.code(), Some(2), "--threads {n}: {}", stderr(&o));
        assert!(stderr(&o).contains("--threads"), "{}", stderr(&o));
    }
    assert!(swp(&["--threads", "2", "presets"]).status.success());
}

const DOMAIN: &str = "[domain]\nmin = [0.0, 0.0]\nmax = [1.0, 1.0]\n[solver]\nspacing = 0.05\n";

#[test]
fn bad_input_exits_2_names_the_key_and_writes_nothing() {
    let cases: &[(&str, &[&str], &str)] = &[
        ("[solver]\nspacing = 0.05\nspacin = 0.1\n", &[], "spacin"),
        ("[[water]]\nrect = { min = [0.0, 0.0], max = [0.5, 0.5] }\ndepth = -1.0\n", &[], "water[0].depth"),
        ("[[water]]\nrect = { min = [0.0, 0.0], max = [0.5, 0.5] }\ndepth = nan\n", &[], "water[0].depth"),
        ("[[water]]\ncircle = { center = [0.9, 0.5], radius = 0.3 }\ndepth = 1.0\n", &[], "water[0]"),
        ("[[object]]\ncircle = { center = [1.2, 0.5], radius = 0.1 }\n", &[], "object[0]"),
        ("[solver]\nsmoothing_ratio = 1.0\n", &[], "solver.smoothing_ratio"),
        // Finite but absurd: refused up front, not a run that diverges (exit 1).
        ("[[water]]\nrect = { min = [0.0, 0.0], max = [0.5, 0.5] }\ndepth = 1e308\n", &[], "water[0].depth"),
        ("[solver]\ngravity = 1e308\n", &[], "solver.gravity"),
        (
            "[[water]]\nrect = { min = [0.0, 0.0], max = [1.0, 1.0] }\ndepth = 1.0\n",
            &["--max-particles", "10"],
            "max_particles",
        ),
        (
            "[solver]\ndt = 0.05\n[[water]]\nrect = { min = [0.0, 0.0], max = [1.0, 1.0] }\ndepth = 1.0\n",
            &[],
            "solver.dt",
        ),
        // Terrain: a map that is not there, a surface below the bed everywhere, both fills.
        ("[terrain]\nheightmap = \"none.npy\"\n[[water]]\ncircle = { center = [0.5, 0.5], radius = 0.3 }\ndepth = 0.1\n", &[], "terrain.heightmap"),
        (
            "[[terrain.layer]]\nplane = { origin = [0.0, 0.0], elevation = 0.5, slope = [0.1, 0.0] }\n\
             [[water]]\nrect = { min = [0.0, 0.0], max = [1.0, 1.0] }\nsurface = 0.2\n",
            &[],
            "water[0].surface",
        ),
        ("[[water]]\nrect = { min = [0.0, 0.0], max = [1.0, 1.0] }\ndepth = 0.1\nsurface = 0.2\n", &[], "water[0].surface"),
    ];
    for (i, (tail, extra, key)) in cases.iter().enumerate() {
        let tmp = tempfile::tempdir().unwrap();
        let file = tmp.path().join("scene.toml");
        // The first case repeats `[solver]`; give it the domain alone.
        let text = if tail.starts_with("[solver]") {
            format!("[domain]\nmin = [0.0, 0.0]\nmax = [1.0, 1.0]\n{tail}")
        } else {
            format!("{DOMAIN}{tail}")
        };
        std::fs::write(&file, text).unwrap();
        let out = tmp.path().join("out");
        let mut args = vec!["simulate", file.to_str().unwrap(), "--until", "0.1", "--out", out.to_str().unwrap()];
        args.extend_from_slice(extra);
        let o = swp(&args);
        assert_eq!(o.status.code(), Some(2), "case {i}: {}", stderr(&o));
        assert!(stderr(&o).contains(key), "case {i}: error does not name `{key}`: {}", stderr(&o));
        assert!(!out.exists(), "case {i}: output written despite the error");
        assert!(!stderr(&o).contains("panicked"), "case {i}: {}", stderr(&o));
    }
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("scene.toml");
    std::fs::write(&file, format!("{DOMAIN}[solver]\n")).unwrap();
    let o =
        swp(&["simulate", file.to_str().unwrap(), "--until", "0.1", "--out", tmp.path().join("o").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("line 6"), "a parse error gives its line: {}", stderr(&o));
}

/// A scene over a heightmap file (relative to the scene) writes `terrain.npy`, the bed at the
/// height field's cells, and says so in `meta.json`; a map with a NaN is bad input naming the
/// key and its cell; a flat scene run into the same folder leaves no stale `terrain.npy`.
#[test]
fn simulate_writes_the_bed_beside_the_heights() {
    let tmp = tempfile::tempdir().unwrap();
    let write_map = |values: &[f32]| {
        let mut npy = Vec::new();
        swp::field::write_npy_f32(&mut npy, &[2, 2], values).unwrap();
        std::fs::write(tmp.path().join("bed.npy"), npy).unwrap();
    };
    let file = tmp.path().join("scene.toml");
    let body = "[[water]]\nrect = { min = [0.0, 0.0], max = [1.0, 1.0] }\nsurface = 0.3\n";
    std::fs::write(&file, format!("{DOMAIN}[terrain]\nheightmap = \"bed.npy\"\n{body}")).unwrap();
    let out = tmp.path().join("out");
    let run = || swp(&["simulate", file.to_str().unwrap(), "--until", "0.05", "--out", out.to_str().unwrap()]);
    write_map(&[0.0, 0.1, f32::NAN, 0.2]);
    let o = run();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("terrain.heightmap") && stderr(&o).contains("row 1, column 0"), "{}", stderr(&o));
    assert!(!out.exists());

    write_map(&[0.0, 0.1, 0.1, 0.2]);
    let o = run();
    assert!(o.status.success(), "{}", stderr(&o));
    let read = |name: &str| swp::field::read_npy_f32(&std::fs::read(out.join(name)).unwrap()).unwrap();
    let (heights, bed) = (read("heights.npy"), read("terrain.npy"));
    assert_eq!(heights.shape, bed.shape, "the bed at the height field's cells");
    let nx = bed.shape[1];
    // b = 0.1 x + 0.1 y over the unit square (centres at its corners): at cell (i, j)'s centre.
    let cell = 1.0 / nx as f32;
    for (k, &b) in bed.data.iter().enumerate() {
        let (x, y) = (((k % nx) as f32 + 0.5) * cell, ((k / nx) as f32 + 0.5) * cell);
        assert!((b - 0.1 * (x + y)).abs() < 1e-6, "cell {k}: {b}");
    }
    let meta: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("meta.json")).unwrap()).unwrap();
    assert_eq!(meta["terrain"], true);
    assert!(meta["passes"].as_array().unwrap().iter().any(|p| p["name"] == "terrain"), "{meta}");

    std::fs::write(&file, format!("{DOMAIN}{}", body.replace("surface = 0.3", "depth = 0.3"))).unwrap();
    let o = run();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!out.join("terrain.npy").exists(), "a flat scene leaves no bed of another run");
    let meta: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("meta.json")).unwrap()).unwrap();
    assert_eq!(meta["terrain"], false);
}

#[test]
fn a_scene_file_that_is_not_utf8_is_bad_input_naming_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("latin1.toml");
    // `# café` in Latin-1 on the sixth line.
    let mut text = DOMAIN.as_bytes().to_vec();
    text.extend_from_slice(b"# caf\xe9\n");
    std::fs::write(&file, text).unwrap();
    let out = tmp.path().join("out");
    let o = swp(&["simulate", file.to_str().unwrap(), "--until", "0.1", "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("latin1.toml") && e.contains("not UTF-8") && e.contains("line 6"), "{e}");
    assert!(!out.exists());
}

/// `swp adapters --json`: one object per adapter the machine has, the one `--backend gpu`
/// takes marked; `--require-hardware` fails exactly where none of them is a hardware adapter
/// swp can run on (a machine with lavapipe alone, as CI is).
#[test]
fn adapters_are_listed_and_a_missing_card_fails_the_hardware_check() {
    let o = swp(&["adapters", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let list: Vec<serde_json::Value> = serde_json::from_slice(&o.stdout).unwrap();
    if list.is_empty() && std::env::var("SWP_REQUIRE_GPU").is_ok_and(|v| v == "1") {
        panic!("SWP_REQUIRE_GPU=1 but swp adapters lists none");
    }
    let kinds = ["discrete-gpu", "integrated-gpu", "virtual-gpu", "software", "other"];
    for a in &list {
        assert!(kinds.contains(&a["adapter_type"].as_str().unwrap()), "{a}");
        assert!(a["max_storage_buffers_per_shader_stage"].as_u64().is_some(), "{a}");
    }
    assert_eq!(list.iter().filter(|a| a["chosen"] == true).count(), list.len().min(1), "one adapter is chosen");
    let hardware = list.iter().any(|a| a["adapter_type"] != "software" && a["unusable"].is_null());
    let checked = swp(&["adapters", "--require-hardware"]);
    assert_eq!(checked.status.success(), hardware, "{}", stderr(&checked));
    if !hardware {
        assert!(stderr(&checked).contains("no hardware GPU adapter"), "{}", stderr(&checked));
    }
}

#[test]
fn bench_step_json_has_the_contract_fields() {
    let o = swp(&["bench", "step", "--particles", "2000", "--steps", "5", "--backend", "cpu", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["backend"], "cpu");
    assert_eq!((v["adapter_type"].as_str(), v["commands_per_step"].as_f64()), (Some("cpu"), Some(0.0)));
    assert_eq!((v["compute_passes_per_step"].as_f64(), v["pass_times"].as_bool()), (Some(0.0), Some(true)));
    assert!(
        v["passes"].as_array().unwrap().iter().all(|p| p["seconds"].as_f64().unwrap() > 0.0),
        "the CPU times its passes"
    );
    assert_eq!(v["steps"], 5);
    assert!(v["particles"].as_u64().unwrap() >= 2000);
    assert!(v["seconds"].as_f64().unwrap() > 0.0);
    let rate = v["particle_steps_per_s"].as_f64().unwrap();
    let expect = v["particles"].as_f64().unwrap() * 5.0 / v["seconds"].as_f64().unwrap();
    assert!((rate - expect).abs() < 1e-6 * expect);
}

/// On the GPU a step is one compute pass and its passes are not timed, unless `--pass-times`
/// asks: then timestamps split it into a compute pass per pass that dispatches, and the passes
/// have times. Where the adapter has no timestamps `pass_times` says they are not measured.
#[test]
fn bench_step_times_gpu_passes_only_when_asked() {
    let run = |extra: &[&str]| {
        let args = ["bench", "step", "--particles", "2000", "--steps", "5", "--backend", "gpu", "--json"];
        let o = swp(&[&args[..], extra].concat());
        o.status.success().then(|| serde_json::from_slice::<serde_json::Value>(&o.stdout).unwrap()).ok_or(o)
    };
    let plain = match run(&[]) {
        Ok(v) => v,
        Err(o) if !common::required("SWP_REQUIRE_GPU") => return println!("no GPU: {}", stderr(&o)),
        Err(o) => panic!("{}", stderr(&o)),
    };
    let seconds = |v: &serde_json::Value| {
        v["passes"].as_array().unwrap().iter().map(|p| p["seconds"].as_f64().unwrap()).sum::<f64>()
    };
    assert_eq!((plain["compute_passes_per_step"].as_f64(), plain["pass_times"].as_bool()), (Some(1.0), Some(false)));
    assert_eq!(seconds(&plain), 0.0, "untimed passes have no times: {plain}");
    let timed = run(&["--pass-times"]).unwrap_or_else(|o| panic!("{}", stderr(&o)));
    assert_eq!(timed["commands_per_step"], plain["commands_per_step"], "timing records no command more");
    if timed["pass_times"].as_bool() == Some(true) {
        let dispatching =
            timed["passes"].as_array().unwrap().iter().filter(|p| p["dispatches"].as_u64() > Some(0)).count();
        assert_eq!(timed["compute_passes_per_step"].as_f64(), Some(dispatching as f64), "{timed}");
        assert!(seconds(&timed) > 0.0, "{timed}");
    }
}

#[test]
fn bench_load_json_has_the_contract_fields_and_the_cpu_split() {
    let args = ["--rounds", "1", "--seconds", "0.4", "--streams", "2", "--moves", "40", "--tick-hz", "20", "--json"];
    let o = swp(&[&["bench", "load"][..], &args].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let contract = [
        "backend",
        "adapter",
        "adapter_type",
        "particles",
        "seconds",
        "rounds",
        "idle_steps_per_s",
        "loaded_steps_per_s",
        "idle_step_ms",
        "loaded_step_ms",
        "load_cost",
        "round_costs",
        "streams",
        "stream_rate",
        "frames_received",
        "frames_dropped",
        "network_threads",
        "latency_ms",
        "moves",
        "moves_per_s",
        "tick_hz",
        "generator_kept_up",
        "frames_due",
    ];
    for key in contract {
        assert!(!v[key].is_null(), "`{key}` missing: {v}");
    }
    assert_eq!(v["tick_hz"], 20.0);
    assert!(v["moves"].as_u64().unwrap() > 0 && v["frames_received"].as_u64().unwrap() > 0, "{v}");
    if cfg!(target_os = "linux") {
        // The split sees the threads it names: the pool steps in both phases, and only the
        // loaded phase has a generator and a network to speak of.
        let (idle, loaded) = (&v["cpu_idle"], &v["cpu_loaded"]);
        assert!(idle["solver"].as_f64().unwrap() > 0.1 && loaded["solver"].as_f64().unwrap() > 0.1, "{v}");
        assert!(loaded["generator"].as_f64().unwrap() > 0.0 && loaded["network"].as_f64().unwrap() > 0.0, "{v}");
        assert!(idle["generator"].as_f64().unwrap() < 0.005, "{v}");
    }
}

#[test]
fn bench_load_refuses_rates_it_cannot_keep() {
    let cases: &[(&[&str], &str)] = &[
        (&["--tick-hz", "1000"], "--tick-hz"),
        (&["--moves", "inf"], "--moves"),
        (&["--stream-rate", "nan"], "--stream-rate"),
        (&["--tick-hz", "0.1", "--seconds", "1.5"], "--tick-hz"),
        (&["--rounds", "0"], "--rounds"),
    ];
    for (args, flag) in cases {
        let o = swp(&[&["bench", "load"][..], args].concat());
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(flag), "{args:?}: the error does not name {flag}: {}", stderr(&o));
        assert!(!stderr(&o).contains("panicked"), "{args:?}: {}", stderr(&o));
    }
}

#[test]
fn bench_accuracy_smoke_writes_its_files_and_error_falls_with_spacing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("acc");
    // Another solver's runs go on the same plot (scripts/anuga_dambreak.py writes this CSV).
    let reference = dir.path().join("ref.csv");
    std::fs::write(&reference, "case,solver,dx,wall_per_sim_second,l1\nritter,other 1.0,0.02,2.5,0.002\n").unwrap();
    let bad = swp(&["bench", "accuracy", "--smoke", "--reference", "/nonexistent.csv", "--out", out.to_str().unwrap()]);
    assert_eq!(bad.status.code(), Some(2), "a missing reference is bad input");
    assert!(stderr(&bad).contains("--reference"), "{}", stderr(&bad));
    assert!(!out.exists(), "nothing is written for bad input");
    let o = swp(&[
        "bench",
        "accuracy",
        "--smoke",
        "--reference",
        reference.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(out.join("runs.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    for key in [
        "case",
        "spacing",
        "smoothing_ratio",
        "kernel",
        "integrator",
        "cfl",
        "wall_per_sim_second",
        "l1",
        "l2",
        "linf",
        "particle_l1",
        "front_error",
        "lattice",
        "profile_asymmetry",
        "angular_spread",
        "bed_slope",
        "speed_rms",
        "pareto",
        "backend",
        "adapter_type",
    ] {
        assert!(header.contains(&key), "runs.csv has a {key} column: {header:?}");
    }
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let rows: Vec<Vec<String>> = lines.map(|l| l.split(',').map(String::from).collect()).collect();
    assert_eq!(rows.len(), 12, "six cases at two spacings");
    assert!(rows.iter().all(|r| r[col("backend")] == "cpu" && r[col("adapter_type")] == "cpu"), "the CPU ran it");
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(summary.contains("Run on cpu on "), "summary.md names the device: {summary}");
    let value = |case: &str, spacing: &str, name: &str| -> f64 {
        let r = rows.iter().find(|r| r[col("case")] == case && r[col("spacing")] == spacing).unwrap();
        r[col(name)].parse().unwrap_or_else(|_| panic!("{case} {spacing}: {name} = {:?}", r[col(name)]))
    };
    // Halving the spacing buys accuracy on the dam breaks (height), the circular release
    // (front radius) and Thacker's bowl (depth), and costs time.
    for (case, metric) in [
        ("ritter", "l1"),
        ("stoker", "l1"),
        ("ritter", "front_error"),
        ("circular-dam-break", "front_error"),
        ("thacker", "l1"),
    ] {
        let (coarse, fine) = (value(case, "0.04", metric), value(case, "0.02", metric));
        assert!(fine.abs() < coarse.abs(), "{case}: {metric} {coarse} at 0.04 m, {fine} at 0.02 m");
        assert!(value(case, "0.02", "wall_per_sim_second") > value(case, "0.04", "wall_per_sim_second"));
    }
    // The standing wave keeps its amplitude and its period to a few percent.
    assert!(value("standing-wave", "0.02", "amplitude_kept") > 0.95);
    assert!(value("standing-wave", "0.02", "period_error").abs() < 0.03);
    // Thacker's water circles its bowl at the exact period and radius: the bed term moves the
    // centroid alone, and exactly, in a paraboloid (tests/validation.rs).
    assert!(value("thacker", "0.02", "period_error").abs() < 1e-4);
    assert!((value("thacker", "0.02", "amplitude_kept") - 1.0).abs() < 1e-4);
    // The lake stays still to a fraction of its wave speed (1.7 m/s; measured 4e-3 m/s at the
    // smoke's H/s = 2, whose lattice is not quite at rest: docs/terrain.md).
    for spacing in ["0.04", "0.02"] {
        assert!(value("lake-at-rest", spacing, "speed_rms") < 1e-2, "lake at rest at {spacing} m");
    }
    let md = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(md.contains("## circular-dam-break") && md.contains("**"), "tables with the Pareto front marked");
    let svg = std::fs::read_to_string(out.join("pareto.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>") && svg.matches("<circle").count() == 12);
    assert!(svg.contains("<title>other 1.0 dx=0.02</title>"), "the reference run is drawn");
    assert!(!std::fs::read_dir(&out).unwrap().any(|e| e.unwrap().file_name().to_string_lossy().ends_with(".tmp")));
}

#[test]
fn bench_effects_runs_exactly_the_passes_each_effect_asks_for() {
    let o = swp(&["bench", "effects", "--particles", "2000", "--steps", "2", "--reps", "1", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let rows: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let passes = |variant: &str| -> Vec<String> {
        let row = rows.as_array().unwrap().iter().find(|r| r["variant"] == variant).expect(variant);
        assert!(row["ms_per_step"].as_f64().unwrap() > 0.0);
        assert_eq!((row["backend"].as_str(), row["adapter_type"].as_str()), (Some("cpu"), Some("cpu")), "{row}");
        assert!(row["adapter"].is_string(), "{row}");
        row["passes"].as_array().unwrap().iter().map(|p| p["name"].as_str().unwrap().to_string()).collect()
    };
    let core = ["integrate", "grid-count", "grid-scan", "grid-scatter", "height", "pressure", "time-step"];
    assert_eq!(passes("bare"), core, "the bare step is the SWP step and nothing else");
    let extra = |variant: &str| -> Vec<String> {
        passes(variant).into_iter().filter(|p| !core.contains(&p.as_str())).collect()
    };
    assert_eq!(extra("walls"), ["wall-height", "wall-pressure"]);
    assert_eq!(extra("viscosity"), ["viscosity"]);
    assert_eq!(extra("objects"), ["object-move", "object-grid", "object-force"]);
    for bodies in ["bodies-1", "bodies-10", "bodies-100"] {
        // Dynamic objects move, meet and take their loads within the objects' passes.
        assert_eq!(extra(bodies), ["object-move", "object-grid", "object-force"], "{bodies}");
    }
    assert_eq!(extra("terrain"), ["terrain"]);
    assert_eq!(extra("terrain-kernel"), ["terrain"]);
    for output in ["height-field", "shared-memory", "streaming"] {
        assert_eq!(extra(output), ["raster"], "{output}");
    }
    let all = extra("all");
    for p in ["wall-height", "viscosity", "object-force", "terrain", "raster"] {
        assert!(all.iter().any(|q| q == p), "all has {p}: {all:?}");
    }
}

/// A run that succeeds says nothing an operator would read as an error, also where no display
/// session exists (no XDG_RUNTIME_DIR, as under a service manager or in a container), whose
/// absence libwayland reports from inside the Vulkan loader unless swp keeps it quiet.
#[test]
fn a_successful_run_without_a_display_session_prints_no_error() {
    let out = tempfile::tempdir().unwrap();
    let dir = out.path().join("run");
    let run = Command::new(env!("CARGO_BIN_EXE_swp"))
        .args(["simulate", "--preset", "dam-break-wet", "--until", "0.01", "--backend", "auto", "--out"])
        .arg(&dir)
        .env_remove("XDG_RUNTIME_DIR")
        .env_remove("NODEVICE_SELECT")
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", stderr(&run));
    assert!(!stderr(&run).to_lowercase().contains("error"), "stderr: {}", stderr(&run));
}

/// Seeding is near-linear in the bodies: 200,000 one-site bodies (a site taken by a body is
/// found in a set, not by asking every earlier body) run in about 1.5 s, reading their 12 MB
/// scene file included, where asking each earlier body took 44 s on a 2-core VM. The run is
/// given 30 s, far above either machine noise or the linear cost, and far below the quadratic
/// one.
#[test]
fn two_hundred_thousand_bodies_seed_in_linear_time() {
    let dir = tempfile::tempdir().unwrap();
    let mut toml = String::from(
        "[domain]\nmin = [0.0, 0.0]\nmax = [20.0, 20.0]\n[solver]\nspacing = 0.04\n[output]\ncell = 1.0\n",
    );
    for k in 0..200_000 {
        let (x, y) = ((k % 500) as f64 * 0.04 + 0.01, (k / 500) as f64 * 0.04 + 0.01);
        toml.push_str(&format!(
            "[[water]]\nrect = {{ min = [{x}, {y}], max = [{}, {}] }}\ndepth = 0.1\n",
            x + 0.02,
            y + 0.02
        ));
    }
    let scene = dir.path().join("bodies.toml");
    std::fs::write(&scene, toml).unwrap();
    let out = dir.path().join("out");
    let mut child = Command::new(env!("CARGO_BIN_EXE_swp"))
        .args(["simulate", scene.to_str().unwrap(), "--until", "0", "--backend", "cpu", "--out", out.to_str().unwrap()])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let started = std::time::Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if started.elapsed() > std::time::Duration::from_secs(30) {
            child.kill().unwrap();
            panic!("seeding 200,000 bodies took more than 30 s");
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    println!("200,000 bodies seeded and written in {:.2} s", started.elapsed().as_secs_f64());
    assert!(status.success(), "{status}");
    let meta = std::fs::read_to_string(out.join("meta.json")).unwrap();
    assert!(meta.contains("\"particles\": 200000") || meta.contains("\"particles\":200000"), "{meta}");
}

/// `--save-every` writes a snapshot without changing the run; `--resume` goes on from it and
/// ends where one run stopped at the snapshot's time and then continued ends, to the bit; a
/// damaged snapshot is bad input naming the file.
#[test]
fn simulate_saves_snapshots_and_resumes_from_them_to_the_bit() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = |name: &str| tmp.path().join(name);
    let run = |args: &[&str]| {
        let o = swp(args);
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
    };
    let (first, plain, resumed) = (dir("first"), dir("plain"), dir("resumed"));
    let s = |p: &Path| p.to_str().unwrap().to_string();
    run(&[
        "simulate",
        "--preset",
        "barrels",
        "--until",
        "0.1",
        "--save-every",
        "0.03",
        "--backend",
        "cpu",
        "--out",
        &s(&first),
    ]);
    run(&["simulate", "--preset", "barrels", "--until", "0.1", "--backend", "cpu", "--out", &s(&plain)]);
    for name in ["particles.npy", "heights.npy", "objects.json"] {
        assert!(
            std::fs::read(first.join(name)).unwrap() == std::fs::read(plain.join(name)).unwrap(),
            "--save-every changed {name}"
        );
    }
    let snapshot = first.join("snapshot.swpsnap");
    run(&["simulate", "--resume", &s(&snapshot), "--until", "0.2", "--backend", "cpu", "--out", &s(&resumed)]);
    // The same run in the library: to 0.1 s, then on to 0.2 s.
    let scene = swp::scene::preset("barrels").unwrap().scene().unwrap();
    let mut world = swp::world::World::new(scene, swp::solver::Device::Cpu, false).unwrap();
    world.solver_mut().advance_to(0.1, &mut |_| {}).unwrap();
    world.solver_mut().advance_to(0.2, &mut |_| {}).unwrap();
    let expected: Vec<f32> = world.solver().particles().unwrap().into_iter().flatten().collect();
    let got = swp::field::read_npy_f32(&std::fs::read(resumed.join("particles.npy")).unwrap()).unwrap();
    assert!(got.data == expected, "the resumed run ends elsewhere than the run it continues");
    let meta: serde_json::Value = serde_json::from_slice(&std::fs::read(resumed.join("meta.json")).unwrap()).unwrap();
    assert_eq!(meta["steps"].as_u64().unwrap(), world.stats().steps, "steps count from the scene's start");
    assert_eq!(meta["time"].as_f64().unwrap(), world.solver().time());

    let mut damaged = std::fs::read(&snapshot).unwrap();
    damaged.truncate(damaged.len() - 10);
    let bad = dir("bad.swpsnap");
    std::fs::write(&bad, damaged).unwrap();
    for (args, names) in [
        (vec!["simulate", "--resume", &s(&bad), "--until", "0.2"], "bad.swpsnap"),
        (vec!["simulate", "--resume", &s(&snapshot), "--until", "0.05"], "--until"),
        (vec!["simulate", "--preset", "barrels", "--save-every", "0", "--until", "0.1"], "--save-every"),
    ] {
        let out = dir("never");
        let o = swp(&[&args[..], &["--out", &s(&out)]].concat());
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(names), "{args:?} does not name {names}: {}", stderr(&o));
        assert!(!out.exists(), "{args:?} wrote outputs");
    }
}
