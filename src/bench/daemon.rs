//! The daemon the network benchmarks measure: `swpd`'s service on loopback in this process,
//! on the CPU backend, running the `pond-boat` preset, and a client of it. In-process so the
//! benchmark can read every thread's CPU time and needs no daemon installed; on loopback so
//! the frames still cross gRPC exactly as a game server's would.

use tonic::transport::Channel;

use super::BenchError;
use crate::scene::Scene;
use crate::service::proto::simulation_client::SimulationClient;
use crate::service::proto::{self as pb};
use crate::service::{Background, Config};
use crate::solver::BackendChoice;

/// The daemon, its scene, and a client.
pub(super) struct Pond {
    /// The daemon; stop it with [`Pond::stop`].
    server: Background,
    /// `http://` and the daemon's address.
    pub addr: String,
    /// A connection of the benchmark's own.
    pub channel: Channel,
    /// A client on that connection.
    pub client: SimulationClient<Channel>,
    /// The scene's id.
    pub id: String,
    /// The scene.
    pub scene: Scene,
    /// Water particles the scene was created with.
    pub particles: u64,
}

impl Pond {
    /// Starts a daemon configured as `base` (its limits, shared memory, runtime threads) on
    /// `127.0.0.1:0`, with no demo scene, and creates the pond in it, running in real time.
    pub async fn start(base: Config) -> Result<Pond, BenchError> {
        let listen = "127.0.0.1:0".parse().expect("an address");
        let server =
            Background::start(Config { listen, backend: BackendChoice::Cpu, demo: String::new(), ..base }).await?;
        let addr = format!("http://{}", server.addr);
        let channel = connect(&addr).await?;
        let mut client = SimulationClient::new(channel.clone());
        let scene = crate::scene::preset("pond-boat").expect("built in").scene()?;
        let created = client
            .create_scene(pb::CreateSceneRequest {
                source: Some(pb::create_scene_request::Source::Toml(scene.to_toml())),
                start: pb::RunMode::RealTime as i32,
                ..Default::default()
            })
            .await?
            .into_inner();
        Ok(Pond { server, addr, channel, client, id: created.scene_id, scene, particles: created.particles })
    }

    /// Lets the scene step flat out: a real-time factor no machine keeps up with, so its step
    /// rate is the daemon's capacity for it.
    pub async fn flat_out(&mut self) -> Result<(), BenchError> {
        let request = pb::ControlRequest { scene_id: self.id.clone(), mode: 0, real_time_factor: Some(1e6) };
        self.client.control(request).await?;
        Ok(())
    }

    /// The scene's statistics now.
    pub async fn stats(&mut self) -> Result<pb::SceneStats, BenchError> {
        Ok(self.client.get_stats(pb::GetStatsRequest { scene_id: self.id.clone() }).await?.into_inner())
    }

    /// Stops the daemon.
    pub async fn stop(self) -> Result<(), BenchError> {
        Ok(self.server.stop().await?)
    }
}

/// A connection to the daemon at `addr` (`http://…`).
pub(super) async fn connect(addr: &str) -> Result<Channel, BenchError> {
    let endpoint = Channel::from_shared(addr.to_string()).expect("a socket address makes a URI");
    Ok(endpoint.connect().await?)
}
