//! A daemon on 127.0.0.1:0 in-process with a real tonic client, and the requests the daemon
//! suites share.

use std::time::Duration;

use std::sync::Arc;
use swp::field::RasterSpec;
use swp::scene::{RasterMode, Scene};
use swp::service::proto as pb;
use swp::service::proto::simulation_client::SimulationClient;

use swp::service::{Background, Config, Registry};
use swp::solver::BackendChoice;
use swp::solver::{CpuSolver, Solver};
use tonic::transport::Channel;

/// A daemon serving in the background and a client connected to it.
pub struct Daemon {
    pub client: SimulationClient<Channel>,
    pub channel: Channel,
    pub server: Background,
}

impl Daemon {
    pub async fn start(config: Config) -> Daemon {
        Daemon::connect(Background::start(config).await.unwrap()).await
    }

    /// A daemon serving `registry` (one built on a device or a clock the test holds).
    pub async fn serve(registry: Arc<Registry>) -> Daemon {
        Daemon::connect(Background::serve(registry).await.unwrap()).await
    }

    async fn connect(server: Background) -> Daemon {
        let channel = Channel::from_shared(format!("http://{}", server.addr)).unwrap().connect().await.unwrap();
        Daemon { client: SimulationClient::new(channel.clone()), channel, server }
    }

    pub async fn cpu() -> Daemon {
        Daemon::start(cpu_config()).await
    }

    pub async fn stop(self) {
        tokio::time::timeout(Duration::from_secs(30), self.server.stop()).await.expect("graceful shutdown").unwrap();
    }
}

/// A CPU daemon on an ephemeral loopback port, without a demo scene.
pub fn cpu_config() -> Config {
    Config {
        listen: "127.0.0.1:0".parse().unwrap(),
        backend: BackendChoice::Cpu,
        demo: String::new(),
        ..Config::default()
    }
}

/// A still pond.
pub const POND: &str = r#"
[domain]
min = [0.0, 0.0]
max = [2.0, 1.0]
[solver]
spacing = 0.04
[[water]]
rect = { min = [0.0, 0.0], max = [2.0, 1.0] }
depth = 0.2
"#;

/// A wet-bed dam break across a periodic channel.
pub const DAM: &str = r#"
[domain]
min = [0.0, 0.0]
max = [2.0, 0.6]
boundary_y = "periodic"
[solver]
spacing = 0.04
[[water]]
rect = { min = [0.0, 0.0], max = [1.0, 0.6] }
depth = 0.3
[[water]]
rect = { min = [1.0, 0.0], max = [2.0, 0.6] }
depth = 0.1
"#;

/// Creates a scene from TOML; returns its id.
pub async fn create(client: &mut SimulationClient<Channel>, toml: &str, start: pb::RunMode) -> String {
    let r = pb::CreateSceneRequest {
        source: Some(pb::create_scene_request::Source::Toml(toml.into())),
        start: start as i32,
        ..Default::default()
    };
    client.create_scene(r).await.unwrap().into_inner().scene_id
}

/// Waits until the scene's simulated time reaches `time` (a real-time scene catching up with
/// a clock the test moved on) and returns its stats then. Fails after a minute.
pub async fn until_time(client: &mut SimulationClient<Channel>, id: &str, time: f64) -> pb::SceneStats {
    let wait = async {
        loop {
            let s = client.get_stats(pb::GetStatsRequest { scene_id: id.into() }).await.unwrap().into_inner();
            if s.time >= time {
                return s;
            }
            tokio::time::sleep(Duration::from_millis(2)).await;
        }
    };
    tokio::time::timeout(Duration::from_secs(60), wait).await.expect("the scene reaches the clock's time")
}

/// Steps a scene `steps` times.
pub async fn step(client: &mut SimulationClient<Channel>, id: &str, steps: u64) -> pb::StepResponse {
    let r = pb::StepRequest { scene_id: id.into(), amount: Some(pb::step_request::Amount::Steps(steps)) };
    client.step(r).await.unwrap().into_inner()
}

/// A local CPU solver of the same scene, stepped to `time`, rastered as the daemon does.
pub fn local_field(toml: &str, time: f64, cell: f64) -> Vec<f32> {
    let scene = Scene::from_toml(toml).unwrap();
    let mut s = CpuSolver::new(&scene).unwrap();
    while s.time() < time {
        s.step(f64::INFINITY).unwrap();
    }
    assert_eq!(s.time(), time, "the frame's time is a step boundary of the same deterministic run");
    let (lo, hi) = (scene.domain.min.into(), scene.domain.max.into());
    s.raster(&RasterSpec::covering(lo, hi, cell, RasterMode::Sum)).unwrap().data
}

/// The fields a lock-step scene shows after `Step { seconds: dt }` requests: the first at
/// time 0, then one per request (a local CPU solver stepping towards the same targets the
/// daemon does), with their times.
pub fn stepped_fields(toml: &str, dt: f64, count: usize, cell: f64) -> Vec<(f64, Vec<f32>)> {
    let scene = Scene::from_toml(toml).unwrap();
    let spec = RasterSpec::covering(scene.domain.min.into(), scene.domain.max.into(), cell, RasterMode::Sum);
    let (mut s, mut target) = (CpuSolver::new(&scene).unwrap(), 0.0);
    (0..count)
        .map(|k| {
            if k > 0 {
                target += dt;
                s.advance_to(target, &mut |_| {}).unwrap();
            }
            (s.time(), s.raster(&spec).unwrap().data)
        })
        .collect()
}
