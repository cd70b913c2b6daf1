//! `swpd`: the water daemon game servers drive over gRPC. Thin: parse the configuration, set
//! up logging, restore the autosaved scenes, create the demo scene, call
//! `swp::service::serve` until SIGINT or SIGTERM.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::Context;
use clap::Parser;
use swp::logs::LogFormat;
use swp::service::{Config, Registry};
use swp::solver::BackendChoice;

/// Shallow Water Particles daemon: serves `swp.v1.Simulation` over gRPC.
#[derive(Debug, Parser)]
#[command(version)]
struct Args {
    /// Configuration file (TOML: listen, token, backend, demo, [limits], [snapshots]).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Address to listen on (overrides the file); port 0 picks a free one.
    #[arg(long)]
    listen: Option<SocketAddr>,
    /// Access token clients must send as `authorization: Bearer TOKEN`.
    #[arg(long, env = "SWPD_TOKEN", hide_env_values = true)]
    token: Option<String>,
    /// Backend of new scenes: auto, cpu or gpu.
    #[arg(long)]
    backend: Option<BackendChoice>,
    /// Preset to create at start and run in real time; "" for none.
    #[arg(long)]
    demo: Option<String>,
    /// Threads serving gRPC (0: a quarter of the cores, at least one).
    #[arg(long)]
    network_threads: Option<usize>,
    /// Log lines on stderr: text or json (one object per line).
    #[arg(long)]
    log_format: Option<LogFormat>,
    /// Serve Prometheus metrics (`GET /metrics`) on this address.
    #[arg(long)]
    metrics_listen: Option<SocketAddr>,
}

fn config(args: Args) -> anyhow::Result<Config> {
    let mut c = match &args.config {
        Some(path) => {
            let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
            Config::from_toml(&text).with_context(|| format!("in {}", path.display()))?
        }
        None => Config::default(),
    };
    if let Some(l) = args.listen {
        c.listen = l;
    }
    if args.token.is_some() {
        c.token = args.token;
    }
    if let Some(b) = args.backend {
        c.backend = b;
    }
    if let Some(d) = args.demo {
        c.demo = d;
    }
    if let Some(n) = args.network_threads {
        c.network_threads = n;
    }
    if let Some(f) = args.log_format {
        c.log_format = f;
    }
    if args.metrics_listen.is_some() {
        c.metrics_listen = args.metrics_listen;
    }
    c.check()?;
    Ok(c)
}

/// Resolves on SIGINT or SIGTERM. The handlers are installed here, before the daemon says
/// it is serving, so a signal sent right after that line is never missed.
#[cfg(unix)]
fn shutdown_signal() -> anyhow::Result<impl std::future::Future<Output = ()>> {
    use tokio::signal::unix::{signal, SignalKind};
    let mut int = signal(SignalKind::interrupt()).context("installing the SIGINT handler")?;
    let mut term = signal(SignalKind::terminate()).context("installing the SIGTERM handler")?;
    Ok(async move {
        tokio::select! {
            _ = int.recv() => {},
            _ = term.recv() => {},
        }
        tracing::info!("shutting down");
    })
}

#[cfg(not(unix))]
fn shutdown_signal() -> anyhow::Result<impl std::future::Future<Output = ()>> {
    Ok(async {
        let _ = tokio::signal::ctrl_c().await;
        tracing::info!("shutting down");
    })
}

async fn run(config: Config) -> anyhow::Result<()> {
    let listener =
        tokio::net::TcpListener::bind(config.listen).await.with_context(|| format!("binding {}", config.listen))?;
    let addr = listener.local_addr()?;
    let registry = Arc::new(Registry::new(config)?);
    let restored = swp::service::autosave::restore_at_start(&registry).await;
    if let (true, Some(dir)) = (restored > 0, &registry.config().snapshots.dir) {
        println!("swpd: restored {restored} scenes from {}", dir.display());
    }
    let metrics = swp::service::metrics::bind(&registry).await.context("binding metrics_listen")?;
    let metrics_addr = metrics.as_ref().map(|l| l.local_addr()).transpose()?;
    let service = tokio::spawn(swp::service::serve(listener, metrics, registry.clone(), shutdown_signal()?));
    // A daemon that restored its scenes has its demo among them.
    let demo = match restored {
        0 => swp::service::demo::start(&registry).await.context("creating the demo scene")?,
        _ => None,
    };
    if let Some(c) = demo {
        println!(
            "swpd: demo scene {} ({}, {} particles, {}) running in real time",
            c.id,
            registry.config().demo,
            c.particles,
            c.backend
        );
        if !c.shm_service.is_empty() {
            println!(
                "  shared memory:  {} (cargo run --release -p swp-viewer -- --service {})",
                c.shm_service, c.shm_service
            );
        }
    }
    println!("swpd: serving swp.v1.Simulation on {addr} (backend auto → {})", registry.auto_backend());
    if let Some(m) = metrics_addr {
        println!("  metrics:        {}", swp::service::metrics::describe(m));
    }
    println!("  list the API:   grpcurl -plaintext {addr} list swp.v1.Simulation");
    println!("  list scenes:    grpcurl -plaintext {addr} swp.v1.Simulation/ListScenes");
    println!("  Python client:  python clients/python/game_server.py --address {addr}");
    println!("  stop with Ctrl-C");
    service.await.context("the server task failed")??;
    Ok(())
}

fn main() -> ExitCode {
    swp::solver::gpu::quiet_vulkan_loader();
    let config = match config(Args::parse()) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e:#}");
            return ExitCode::from(2);
        }
    };
    swp::logs::init(config.log_format, "info");
    if let Err(e) = swp::par::pool().build_global() {
        tracing::warn!(%e, "the solver's thread pool was already started");
    }
    let runtime = match config.runtime() {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: starting the runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    let served = runtime.block_on(run(config));
    // The grace period has passed or everything is done: blocking work still running (a
    // snapshot's write, a scene's thread being joined) is not waited for past a moment.
    runtime.shutdown_timeout(std::time::Duration::from_secs(1));
    match served {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
