//! The viewer binary against a real daemon: it subscribes to a scene's shared memory and
//! writes PNG frames that show the water and the boat where the scene has them.

use std::process::{Command, Stdio};

use swp::service::proto::simulation_client::SimulationClient;
use swp::service::proto::{self as pb};
use swp::service::{Background, Config};
use swp::shm::ShmSettings;
use swp::solver::BackendChoice;

const SCENE: &str = r#"
[domain]
min = [0.0, 0.0]
max = [2.0, 1.0]
[solver]
spacing = 0.04
[[water]]
rect = { min = [0.0, 0.0], max = [2.0, 1.0] }
depth = 0.2
[[object]]
box = { center = [1.0, 0.5], size = [0.4, 0.2], angle = 0.0 }
velocity = [0.3, 0.0]
"#;

fn read_png(path: &std::path::Path) -> (u32, u32, Vec<u8>) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_viewer_draws_png_frames_of_a_running_scene() {
    let shm = ShmSettings { prefix: format!("swp-viewer-test-{}", std::process::id()), ..ShmSettings::default() };
    let config = Config {
        listen: "127.0.0.1:0".parse().unwrap(),
        backend: BackendChoice::Cpu,
        demo: String::new(),
        shm,
        ..Config::default()
    };
    let server = Background::start(config).await.unwrap();
    let mut c = SimulationClient::connect(format!("http://{}", server.addr)).await.unwrap();
    let create = pb::CreateSceneRequest {
        source: Some(pb::create_scene_request::Source::Toml(SCENE.into())),
        start: pb::RunMode::LockStep as i32,
        ..Default::default()
    };
    let id = c.create_scene(create).await.unwrap().into_inner().scene_id;
    let on = pb::EnableSharedMemoryRequest { scene_id: id.clone(), cell: 0.02, rate: 30.0, ..Default::default() };
    let service = c.enable_shared_memory(on).await.unwrap().into_inner().service_name;

    let dir = tempfile::tempdir().unwrap();
    let mut viewer = Command::new(env!("CARGO_BIN_EXE_swp-viewer"))
        .args(["--service", &service, "--frames", "3", "--scale", "2", "--out"])
        .arg(dir.path())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Lock-step: a frame per 1/30 s Step, until the viewer has drawn its three (at most a
    // simulated second, in which the boat moves 0.3 m).
    let mut status = None;
    for _ in 0..30 {
        let step =
            pb::StepRequest { scene_id: id.clone(), amount: Some(pb::step_request::Amount::Seconds(1.0 / 30.0)) };
        c.step(step).await.unwrap();
        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
        status = viewer.try_wait().unwrap();
        if status.is_some() {
            break;
        }
    }
    if status.is_none() {
        viewer.kill().unwrap();
    }
    let out = viewer.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let written: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().path()).collect();
    assert_eq!(written.len(), 3, "three frames: {written:?}");
    let (w, h, rgb) = read_png(&written[0]);
    assert_eq!((w, h), (200, 100), "100 × 50 cells at 2 pixels each");
    let px = |x: u32, y: u32| -> [u8; 3] {
        let k = 3 * (y * w + x) as usize;
        [rgb[k], rgb[k + 1], rgb[k + 2]]
    };
    // The boat starts at (1.0, 0.5) m, pixel (100, 50), and moves at 0.3 m/s: within the
    // simulated second these frames span it stays over (1.15, 0.5) m, pixel (115, 50).
    assert_eq!(px(115, 50), swp_viewer::HULL, "the boat is drawn where it is");
    let water = px(20, 80);
    assert!(water[2] > water[0], "open water is blue: {water:?}");
    server.stop().await.unwrap();
}
