//! Daemon configuration: a TOML file, overridden by flags in the binary.

use std::net::SocketAddr;

use serde::Deserialize;

use super::autosave::SnapshotSettings;
use crate::logs::LogFormat;
use crate::shm::ShmSettings;
use crate::solver::BackendChoice;

/// Limits on what clients may ask for; requests over them get RESOURCE_EXHAUSTED.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Limits {
    /// Scenes at once.
    pub max_scenes: usize,
    /// Water particles in one scene (caps the scene's own `solver.max_particles`).
    pub max_particles_per_scene: u64,
    /// Water particles over all scenes.
    pub max_particles: u64,
    /// Height-field streams at once, over all scenes.
    pub max_streams: usize,
    /// Bytes all height-field streams together may hold, each charged for the frames it can
    /// hold when its reader never reads (`frames::HELD_FRAMES` of its largest frame).
    pub max_stream_bytes: u64,
    /// Cells in one height-field frame.
    pub max_frame_cells: usize,
    /// Cells of one scene's heightmap (`SetTerrain`, `EditTerrain`, a created scene's map).
    pub max_terrain_cells: usize,
    /// Points in one `SampleHeights` request.
    pub max_sample_points: usize,
    /// Vertices of one polygon (a water body's or an object's): seeding asks each lattice row
    /// about every vertex.
    pub max_shape_vertices: usize,
    /// Water bodies and objects in one scene, those it is created with and those added later.
    pub max_bodies: usize,
    /// Commands queued for one scene before further ones are refused.
    pub command_queue: usize,
    /// Client connections open at once; one past it is closed as it is accepted.
    pub max_connections: usize,
    /// Requests being decoded or answered at once over all connections (a stream's response
    /// counts until its first message; a pose stream for as long as it is open); one past it
    /// waits, unread, for a place. Each holds at most one decoded request message.
    pub max_requests: usize,
    /// Largest request message the daemon decodes, bytes; a larger one is RESOURCE_EXHAUSTED.
    /// A `CreateScene` snapshot is one message: a scene of `n` particles needs about
    /// `28 n` bytes before compression (docs/snapshots.md).
    pub max_message_bytes: usize,
    /// Health `Watch` streams open at once (health needs no token).
    pub max_health_watches: usize,
    /// Wall seconds one `Step` may run: a longer one stops between steps and is answered
    /// RESOURCE_EXHAUSTED with the time it reached, so one request cannot hold its scene (and
    /// the `DeleteScene` or shutdown behind it) for longer.
    pub max_step_seconds: f64,
}

impl Default for Limits {
    fn default() -> Limits {
        Limits {
            max_scenes: 16,
            max_particles_per_scene: 4_000_000,
            max_particles: 16_000_000,
            max_streams: 256,
            max_stream_bytes: 1 << 30,
            max_frame_cells: 4096 * 4096,
            max_terrain_cells: 2048 * 2048,
            max_sample_points: 65_536,
            max_shape_vertices: 1024,
            max_bodies: 4096,
            command_queue: 4096,
            max_connections: 256,
            max_requests: 256,
            max_message_bytes: 4 << 20,
            max_health_watches: 64,
            max_step_seconds: 10.0,
        }
    }
}

impl Limits {
    /// Refuses a limit no request could live under.
    pub fn check(&self) -> Result<(), ConfigError> {
        if self.max_message_bytes < 1024 {
            let reason = format!("must be at least 1024 bytes, got {}", self.max_message_bytes);
            return Err(ConfigError::Limit { key: "max_message_bytes", reason });
        }
        let s = self.max_step_seconds;
        if !(s.is_finite() && s > 0.0) {
            let reason = format!("must be a positive number of seconds, got {s}");
            return Err(ConfigError::Limit { key: "max_step_seconds", reason });
        }
        Ok(())
    }

    /// [`max_step_seconds`](Self::max_step_seconds) as a duration.
    pub fn max_step(&self) -> std::time::Duration {
        std::time::Duration::try_from_secs_f64(self.max_step_seconds).unwrap_or(std::time::Duration::MAX)
    }
}

/// `swpd.toml`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Address to listen on. Default `127.0.0.1:50051`.
    pub listen: SocketAddr,
    /// Access token clients send as `authorization: Bearer TOKEN`. Required to listen on
    /// anything but loopback; when set, every Simulation request without it is refused.
    pub token: Option<String>,
    /// Backend of new scenes unless a request names one.
    pub backend: BackendChoice,
    /// Preset to create at start, running in real time (empty for none). Default `pond-boat`.
    pub demo: String,
    /// Request limits.
    pub limits: Limits,
    /// The shared-memory path for local renderers.
    pub shm: ShmSettings,
    /// Threads of the async runtime that serves gRPC; 0 (the default) picks
    /// [`Config::network_thread_count`]'s automatic count.
    pub network_threads: usize,
    /// How log lines are written on stderr: `text` (the default) or `json`.
    pub log_format: LogFormat,
    /// `[snapshots]`: autosave and restore at start.
    pub snapshots: SnapshotSettings,
    /// Where Prometheus scrapes `GET /metrics`; unset (the default): no metrics port.
    pub metrics_listen: Option<SocketAddr>,
    /// Seconds from SIGTERM (or SIGINT) to exit at the latest: the drain (health NOT_SERVING,
    /// the last autosave, the scenes stopped, open requests answered) gets this long. Default
    /// 25, inside Kubernetes' default 30 s termination grace period.
    pub shutdown_grace_seconds: f64,
    /// Per-pass GPU times in `GetStats` and `swpd_scene_pass_seconds_total`: timestamps
    /// written between the passes of every step of a GPU scene, which split the step's one
    /// compute pass. Default off (a GPU scene's passes then count runs with no time; a CPU
    /// scene's are always timed).
    pub pass_times: bool,
}

impl Default for Config {
    fn default() -> Config {
        Config {
            listen: SocketAddr::from(([127, 0, 0, 1], 50051)),
            token: None,
            backend: BackendChoice::Auto,
            demo: "pond-boat".into(),
            limits: Limits::default(),
            shm: ShmSettings::default(),
            network_threads: 0,
            log_format: LogFormat::Text,
            snapshots: SnapshotSettings::default(),
            metrics_listen: None,
            shutdown_grace_seconds: 25.0,
            pass_times: false,
        }
    }
}

/// Why a configuration is refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// The TOML did not parse or has an unknown key.
    #[error("config: {0}")]
    Parse(String),
    /// Listening beyond loopback without a token would let anyone drive the daemon.
    #[error(
        "config `listen` = {0} is not a loopback address: set `token` (or --token) so that clients must authenticate"
    )]
    OpenWithoutToken(SocketAddr),
    /// An empty or blank token authenticates nobody (and is easily guessed).
    #[error("config `token` must not be empty or only whitespace")]
    EmptyToken,
    /// A `[limits]` value is out of range.
    #[error("config `limits.{key}` {reason}")]
    Limit {
        /// The key under `[limits]`.
        key: &'static str,
        /// What is wrong with its value.
        reason: String,
    },
    /// A `[shm]` value is out of range.
    #[error("config {0}")]
    Shm(String),
    /// `shutdown_grace_seconds` is out of range.
    #[error("config `shutdown_grace_seconds` must be a positive number of seconds up to 1e6, got {0}")]
    Grace(f64),
    /// A `[snapshots]` value is out of range.
    #[error("config `{0}`")]
    Snapshots(String),
    /// No such preset for the demo scene.
    #[error("config `demo`: no preset named {0:?} (see `swp presets`)")]
    UnknownDemo(String),
}

impl Config {
    /// The gRPC runtime's threads: `network_threads`, or for 0 a quarter of the cores (at
    /// least one). Serving is light, async I/O; the heavy work runs on the scenes' threads
    /// and the solver's pool, which use every core. Each runtime thread beyond what the
    /// network needs is one more thread waking up on a core a solver thread was using: on two
    /// cores, two runtime threads made `swp bench load` cost the scene 7.5 % of its step rate
    /// against 6.3 % with one (medians of three alternating runs, README "Threads").
    pub fn network_thread_count(&self) -> usize {
        match self.network_threads {
            0 => std::thread::available_parallelism().map_or(1, |n| n.get() / 4).max(1),
            n => n,
        }
    }

    /// The multi-threaded runtime with [`network_thread_count`](Self::network_thread_count)
    /// threads that serves this configuration.
    pub fn runtime(&self) -> std::io::Result<tokio::runtime::Runtime> {
        tokio::runtime::Builder::new_multi_thread()
            .worker_threads(self.network_thread_count())
            .thread_name(crate::threads::NETWORK)
            .enable_all()
            .build()
    }

    /// Parses `swpd.toml` text and checks it.
    pub fn from_toml(text: &str) -> Result<Config, ConfigError> {
        let c: Config = toml::from_str(text).map_err(|e| ConfigError::Parse(e.message().trim().to_string()))?;
        c.check()?;
        Ok(c)
    }

    /// Refuses an open address without a token, an empty token and an unknown demo preset.
    pub fn check(&self) -> Result<(), ConfigError> {
        if self.token.as_deref().is_some_and(|t| t.trim().is_empty()) {
            return Err(ConfigError::EmptyToken);
        }
        if !self.listen.ip().is_loopback() && self.token.is_none() {
            return Err(ConfigError::OpenWithoutToken(self.listen));
        }
        self.shm.check().map_err(|e| ConfigError::Shm(e.to_string()))?;
        self.limits.check()?;
        self.snapshots.check().map_err(ConfigError::Snapshots)?;
        let g = self.shutdown_grace_seconds;
        if !(g.is_finite() && g > 0.0 && g <= 1e6) {
            return Err(ConfigError::Grace(g));
        }
        if !self.demo.is_empty() && crate::scene::preset(&self.demo).is_none() {
            return Err(ConfigError::UnknownDemo(self.demo.clone()));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_and_refusals() {
        let c = Config::from_toml("").unwrap();
        assert_eq!(c, Config::default());
        assert!(matches!(Config::from_toml("listen = \"0.0.0.0:50051\""), Err(ConfigError::OpenWithoutToken(_))));
        assert!(Config::from_toml("listen = \"0.0.0.0:50051\"\ntoken = \"s3cret\"").is_ok());
        assert_eq!(Config::from_toml("token = \"\""), Err(ConfigError::EmptyToken));
        assert_eq!(
            Config::from_toml("listen = \"0.0.0.0:50051\"\ntoken = \" \\t \""),
            Err(ConfigError::EmptyToken),
            "a blank token protects an open address no better than none"
        );
        assert!(matches!(Config::from_toml("demo = \"nope\""), Err(ConfigError::UnknownDemo(_))));
        assert!(matches!(Config::from_toml("[shm]\nmax_subscribers = 0"), Err(ConfigError::Shm(_))));
        for bad in ["0.0", "-1.0", "nan", "inf"] {
            let e = Config::from_toml(&format!("[limits]\nmax_step_seconds = {bad}")).unwrap_err();
            assert!(e.to_string().starts_with("config `limits.max_step_seconds` must be a positive"), "{e}");
        }
        assert_eq!(
            Config::from_toml("[shm]\nprefix = \"p\"").unwrap().shm.height_service("scene-2"),
            "p/scene-2/height"
        );
        assert_eq!(Config::from_toml("network_threads = 3").unwrap().network_thread_count(), 3);
        assert_eq!(Config::from_toml("log_format = \"json\"").unwrap().log_format, crate::logs::LogFormat::Json);
        assert_eq!(Config::default().log_format, crate::logs::LogFormat::Text);
        let e = Config::from_toml("log_format = \"xml\"").unwrap_err().to_string();
        assert!(e.contains("log_format") || e.contains("xml"), "{e}");
        assert!(c.network_thread_count() >= 1, "0 picks a count, never zero threads");
        let s = Config::from_toml("[snapshots]\ndir = \"/var/lib/swpd\"\nevery_seconds = 5\nrestore = true").unwrap();
        assert_eq!(s.snapshots.path_of("scene-3").unwrap(), std::path::Path::new("/var/lib/swpd/scene-3.swpsnap"));
        assert!((s.snapshots.every_seconds, s.snapshots.restore) == (5.0, true));
        let e = Config::from_toml("[snapshots]\nrestore = true").unwrap_err().to_string();
        assert!(e.contains("snapshots.restore needs snapshots.dir"), "{e}");
        let e = Config::from_toml("[snapshots]\ndir = \"x\"\nevery_seconds = 0").unwrap_err().to_string();
        assert!(e.contains("snapshots.every_seconds"), "{e}");
        match Config::from_toml("[limits]\nmax_scene = 3") {
            Err(ConfigError::Parse(m)) => assert!(m.contains("max_scene"), "{m}"),
            other => panic!("{other:?}"),
        }
    }
}
