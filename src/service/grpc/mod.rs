//! The gRPC edge: the server, its interceptor, and the translation between wire messages
//! and the domain ([`convert`], [`status`], and [`codes`] for the statuses tonic gives itself). Nothing outside this module sees a
//! `tonic::Status` or a generated type.

mod api;
mod codes;
mod connections;
mod convert;
mod health;
pub mod proto;
mod recorded;
mod status;

use std::future::Future;
use std::sync::Arc;

use tokio::net::TcpListener;
use tonic::{Request, Status};

pub use api::SimulationService;

use super::config::{Config, ConfigError};
use super::registry::Registry;

/// Why the daemon could not serve.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// The configuration is refused.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// No device for the configured backend.
    #[error(transparent)]
    Backend(#[from] crate::solver::BackendError),
    /// The reflection service could not be built from the descriptor set.
    #[error("reflection: {0}")]
    Reflection(String),
    /// The transport failed.
    #[error(transparent)]
    Transport(#[from] tonic::transport::Error),
    /// The address could not be bound.
    #[error("binding {addr}: {source}")]
    Bind {
        /// The address asked for.
        addr: std::net::SocketAddr,
        /// Why it failed.
        source: std::io::Error,
    },
    /// The server task ended abnormally.
    #[error("the server task failed: {0}")]
    Task(String),
}

/// A daemon serving on the current tokio runtime in the background: what the integration
/// tests and `swp bench load` start (on `127.0.0.1:0`).
#[derive(Debug)]
pub struct Background {
    /// Where it listens.
    pub addr: std::net::SocketAddr,
    /// Where it serves its metrics, when `metrics_listen` is set.
    pub metrics_addr: Option<std::net::SocketAddr>,
    stop: tokio::sync::oneshot::Sender<()>,
    task: tokio::task::JoinHandle<Result<(), ServeError>>,
}

impl Background {
    /// Binds `config.listen` and serves a new registry until [`Background::stop`].
    pub async fn start(config: Config) -> Result<Background, ServeError> {
        Background::serve(Arc::new(Registry::new(config)?)).await
    }

    /// Binds the registry's `listen` address, restores the autosaved scenes where the config
    /// says so, and serves until [`Background::stop`].
    pub async fn serve(registry: Arc<Registry>) -> Result<Background, ServeError> {
        super::autosave::restore_at_start(&registry).await;
        let listen = registry.config().listen;
        let listener = TcpListener::bind(listen).await.map_err(|source| ServeError::Bind { addr: listen, source })?;
        let addr = listener.local_addr().map_err(|source| ServeError::Bind { addr: listen, source })?;
        let bind_metrics =
            |source| ServeError::Bind { addr: registry.config().metrics_listen.unwrap_or(listen), source };
        let metrics = super::metrics::bind(&registry).await.map_err(bind_metrics)?;
        let metrics_addr = metrics.as_ref().map(|l| l.local_addr()).transpose().map_err(bind_metrics)?;
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let task = tokio::spawn(serve(listener, metrics, registry, async {
            let _ = stopped.await;
        }));
        Ok(Background { addr, metrics_addr, stop, task })
    }

    /// Shuts down gracefully (scenes stop, streams end) and waits for it.
    pub async fn stop(self) -> Result<(), ServeError> {
        let _ = self.stop.send(());
        self.task.await.map_err(|e| ServeError::Task(e.to_string()))?
    }
}

/// Checks `authorization: Bearer TOKEN` when a token is configured.
#[derive(Debug, Clone)]
pub struct Auth(Option<Arc<str>>);

impl tonic::service::Interceptor for Auth {
    fn call(&mut self, request: Request<()>) -> Result<Request<()>, Status> {
        let Some(token) = &self.0 else { return Ok(request) };
        let given = request.metadata().get("authorization").and_then(|v| v.to_str().ok());
        match given.and_then(|v| v.strip_prefix("Bearer ")) {
            Some(t) if same_secret(t.as_bytes(), token.as_bytes()) => Ok(request),
            Some(_) => Err(Status::unauthenticated("authorization: wrong token")),
            None => Err(Status::unauthenticated("authorization: send `authorization: Bearer TOKEN` metadata")),
        }
    }
}

/// Whether `given` equals `secret`, in time that depends on their lengths only: comparing
/// byte by byte and stopping at the first difference would tell a client, by how long a refusal
/// takes, how much of a guess was right.
fn same_secret(given: &[u8], secret: &[u8]) -> bool {
    given.len() == secret.len() && given.iter().zip(secret).fold(0u8, |d, (a, b)| d | (a ^ b)) == 0
}

/// A service routed under the name of `N`: tonic routes by a service's name, which a tower
/// layer around it does not carry.
struct Named<S, N>(S, std::marker::PhantomData<fn() -> N>);

impl<S, N> Named<S, N> {
    fn new(inner: S) -> Self {
        Named(inner, std::marker::PhantomData)
    }
}

impl<S: Clone, N> Clone for Named<S, N> {
    fn clone(&self) -> Self {
        Named::new(self.0.clone())
    }
}

impl<S, N: tonic::server::NamedService> tonic::server::NamedService for Named<S, N> {
    const NAME: &'static str = N::NAME;
}

impl<S: tower::Service<R>, R, N> tower::Service<R> for Named<S, N> {
    type Response = S::Response;
    type Error = S::Error;
    type Future = S::Future;

    fn poll_ready(&mut self, cx: &mut std::task::Context<'_>) -> std::task::Poll<Result<(), S::Error>> {
        self.0.poll_ready(cx)
    }

    fn call(&mut self, request: R) -> S::Future {
        self.0.call(request)
    }
}

/// HTTP/2 flow-control window of one request stream, bytes (see [`serve`]).
pub const STREAM_WINDOW: u32 = 64 * 1024;
/// HTTP/2 flow-control window of one connection, bytes.
pub const CONNECTION_WINDOW: u32 = 8 * 1024 * 1024;

/// Serves `registry` on `listener` (and its metrics on `metrics`, where given) until
/// `shutdown` resolves, then stops every scene and finishes the requests in flight.
pub async fn serve(
    listener: TcpListener,
    metrics: Option<TcpListener>,
    registry: Arc<Registry>,
    shutdown: impl Future<Output = ()> + Send,
) -> Result<(), ServeError> {
    use proto::simulation_server::SimulationServer;
    let config = registry.config().clone();
    config.check()?;
    tracing::info!("memory budget at the configured limits: {}", super::MemoryBudget::of(&config));
    let health = tonic_health::server::HealthReporter::new();
    health.set_serving::<SimulationServer<SimulationService>>().await;
    registry.report_health_to(health.clone());
    for s in registry.list() {
        health.set_service_status(&s.id, tonic_health::ServingStatus::Serving).await;
    }
    let (stopping, watching) = tokio::sync::watch::channel(false);
    let health_service = health::Watches::server(health.clone(), config.limits.max_health_watches, watching);
    let reflection = || {
        tonic_reflection::server::Builder::configure().register_encoded_file_descriptor_set(proto::FILE_DESCRIPTOR_SET)
    };
    let v1 = reflection().build_v1().map_err(|e| ServeError::Reflection(e.to_string()))?;
    let v1alpha = reflection().build_v1alpha().map_err(|e| ServeError::Reflection(e.to_string()))?;
    let auth = Auth(config.token.as_deref().map(Arc::from));
    // Requests may come compressed; responses go plain, since frames carry their own codec.
    let simulation = SimulationServer::new(SimulationService::new(registry.clone()))
        .accept_compressed(tonic::codec::CompressionEncoding::Zstd)
        .accept_compressed(tonic::codec::CompressionEncoding::Gzip)
        .max_decoding_message_size(config.limits.max_message_bytes);
    let simulation = tonic::service::interceptor::InterceptedService::new(simulation, auth);
    // Every Simulation request being decoded or answered holds a place: what requests hold at
    // once is bounded by the config, not by how many a client sends. Health stays outside, so a
    // saturated daemon still answers its orchestrator's probes.
    let limited =
        tower::Layer::layer(&tower::limit::GlobalConcurrencyLimitLayer::new(config.limits.max_requests), simulation);
    let simulation = codes::Codes(Named::<_, SimulationServer<SimulationService>>::new(limited));
    // Recorded outside the rewrite, so the metrics count the codes clients see.
    let simulation = recorded::Recorded::new(simulation, registry.rpc_metrics().clone());
    let (autosave_stop, autosave_stopping) = tokio::sync::watch::channel(false);
    let autosave = tokio::spawn(super::autosave::run(registry.clone(), autosave_stopping));
    if let Some(listener) = metrics {
        tokio::spawn(super::metrics::serve(listener, registry.clone(), stopping.subscribe()));
    }
    tokio::spawn(health::scenes(health.clone(), registry.clone(), stopping.subscribe()));
    // Draining, in order: health turns NOT_SERVING (orchestrators stop routing here), new
    // scenes are refused and Steps in progress stop, every scene is saved once more, then the
    // scenes stop, which ends their streams (UNAVAILABLE, saying why), so that the server's
    // graceful shutdown (which waits for open requests) does not wait for streams that would
    // never end. All of it within `shutdown_grace_seconds` of the signal.
    let (signalled, mut signal_seen) = tokio::sync::watch::channel(false);
    let stop_scenes = async {
        shutdown.await;
        let _ = signalled.send(true);
        tracing::info!("draining");
        health.set_service_status("", tonic_health::ServingStatus::NotServing).await;
        health.set_not_serving::<SimulationServer<SimulationService>>().await;
        registry.drain();
        for s in registry.list() {
            health.set_service_status(&s.id, tonic_health::ServingStatus::NotServing).await;
        }
        let _ = autosave_stop.send(true);
        let _ = autosave.await;
        if config.snapshots.dir.is_some() {
            let saved = super::autosave::save_all(&registry).await;
            tracing::info!(saved, "scenes saved at shutdown");
        }
        let _ = stopping.send(true);
        registry.shutdown().await;
    };
    let server = tonic::transport::Server::builder()
        // Flow-control windows sized against h2's budget for small DATA frames, which is half
        // the connection window: a client's burst of small messages (a pose stream while the
        // daemon is busy) counts against it until read, and past it h2 drops the whole
        // connection (GOAWAY ENHANCE_YOUR_CALM), streams of other calls included. A 64 KiB
        // stream window holds at most about 1,200 unread 55-byte poses, charged about 240 KB;
        // an 8 MiB connection window makes the budget 4 MiB, room for 17 such streams stalled
        // at once. The windows bound what the peer may send ahead: the daemon buffers at most
        // 8 MiB of unread requests per connection.
        .initial_stream_window_size(STREAM_WINDOW)
        .initial_connection_window_size(CONNECTION_WINDOW)
        .http2_keepalive_interval(Some(std::time::Duration::from_secs(20)))
        .http2_keepalive_timeout(Some(std::time::Duration::from_secs(10)))
        .add_service(health_service)
        .add_service(v1)
        .add_service(v1alpha)
        .add_service(simulation)
        .serve_with_incoming_shutdown(connections::incoming(listener, config.limits.max_connections), stop_scenes);
    let grace = std::time::Duration::from_secs_f64(config.shutdown_grace_seconds);
    let deadline = async {
        let _ = signal_seen.wait_for(|&s| s).await;
        tokio::time::sleep(grace).await;
    };
    tokio::select! {
        served = server => served?,
        _ = deadline => tracing::warn!(grace = config.shutdown_grace_seconds, "the shutdown grace period passed: exiting with work still open"),
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn secrets_compare_whole() {
        assert!(super::same_secret(b"s3cret", b"s3cret"));
        for wrong in [&b"s3creT"[..], b"s3cre", b"s3cret!", b"", b"x3cret"] {
            assert!(!super::same_secret(wrong, b"s3cret"), "{wrong:?}");
        }
    }
}
