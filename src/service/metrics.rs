//! Prometheus metrics on a port of their own (`metrics_listen`, off by default), in the
//! OpenMetrics text format, from `prometheus-client`.
//!
//! Per scene, read from its worker at each scrape (the `GetStats` figures, one question per
//! scene): particles, steps, steps per second, simulated time, real-time lag and the lag given
//! up, frames sent and dropped, open streams, shared-memory renderers, wall time stepping and
//! per pass. A scene's series exist while the scene does: the registry is built afresh for
//! each scrape, so label cardinality is the live scenes, never every scene there ever was.
//! Per RPC of `swp.v1.Simulation` (the labels are the proto's method names and gRPC's codes,
//! both closed sets): a histogram of call durations and counts by status code, kept for the
//! daemon's life ([`RpcMetrics`], recorded at the gRPC edge).

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use http_body_util::Full;
use hyper::body::Bytes;
use prometheus_client::encoding::EncodeLabelSet;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::{exponential_buckets, Histogram};
use tokio::net::TcpListener;

use super::registry::Registry;
use super::worker::{Command, Mode};

/// How long a scrape waits for one scene's figures: a scene busy in a long `Step` answers
/// after it, and its series are left out of this scrape rather than holding up the others.
const SCENE_WAIT: Duration = Duration::from_secs(2);

/// Metrics connections served at once; one past it waits to be accepted.
const MAX_CONNECTIONS: usize = 16;

/// Longest one metrics connection is served, so a client that never finishes its request
/// holds no place for long.
const CONNECTION_TIME: Duration = Duration::from_secs(10);

/// The content type of the OpenMetrics text format Prometheus scrapes.
const CONTENT_TYPE: &str = "application/openmetrics-text; version=1.0.0; charset=utf-8";

/// An RPC's method label.
#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct MethodLabel {
    /// The proto's method name (`CreateScene`).
    pub method: String,
}

/// An RPC's method and status-code labels.
#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct CodeLabels {
    /// The proto's method name.
    pub method: String,
    /// gRPC's status code name (`Ok`, `NotFound`, …).
    pub code: String,
}

type DurationFamily = Family<MethodLabel, Histogram, fn() -> Histogram>;

/// The RPC metrics, kept for the daemon's life.
#[derive(Debug, Clone)]
pub struct RpcMetrics {
    durations: DurationFamily,
    responses: Family<CodeLabels, Counter>,
}

impl Default for RpcMetrics {
    fn default() -> RpcMetrics {
        // 100 µs to about 50 s: a sample is a few hundred µs, a long Step seconds.
        fn histogram() -> Histogram {
            Histogram::new(exponential_buckets(1e-4, 2.0, 20))
        }
        RpcMetrics { durations: Family::new_with_constructor(histogram), responses: Family::default() }
    }
}

impl RpcMetrics {
    /// One call of `method` that ended with `code` after `seconds`.
    pub fn record(&self, method: &str, code: &str, seconds: f64) {
        self.durations.get_or_create(&MethodLabel { method: method.into() }).observe(seconds);
        let labels = CodeLabels { method: method.into(), code: code.into() };
        self.responses.get_or_create(&labels).inc();
    }
}

/// A scene's label.
#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct SceneLabel {
    scene: String,
}

/// A scene's and a pass's labels.
#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct PassLabels {
    scene: String,
    pass: String,
}

/// Per-scene series of one scrape.
#[derive(Default)]
struct SceneSeries {
    particles: Family<SceneLabel, Gauge>,
    steps: Family<SceneLabel, Counter>,
    steps_per_second: Family<SceneLabel, Gauge<f64, std::sync::atomic::AtomicU64>>,
    time: Family<SceneLabel, Gauge<f64, std::sync::atomic::AtomicU64>>,
    lag: Family<SceneLabel, Gauge<f64, std::sync::atomic::AtomicU64>>,
    lag_dropped: Family<SceneLabel, Counter<f64>>,
    frames_sent: Family<SceneLabel, Counter>,
    frames_dropped: Family<SceneLabel, Counter>,
    streams: Family<SceneLabel, Gauge>,
    renderers: Family<SceneLabel, Gauge>,
    running: Family<SceneLabel, Gauge>,
    step_seconds: Family<SceneLabel, Counter<f64>>,
    pass_seconds: Family<PassLabels, Counter<f64>>,
}

/// The metrics text of one scrape: every live scene's figures and the RPC metrics.
pub async fn render(registry: &Registry) -> String {
    let series = SceneSeries::default();
    let scenes = registry.list();
    let asked = scenes.iter().map(|summary| async move {
        let scene = registry.get(&summary.id).ok()?;
        tokio::time::timeout(SCENE_WAIT, scene.ask(Command::Stats)).await.ok()?.ok()
    });
    let stats = futures_util::future::join_all(asked).await;
    for s in stats.into_iter().flatten() {
        let l = SceneLabel { scene: s.scene_id.clone() };
        series.particles.get_or_create(&l).set(s.particles as i64);
        series.steps.get_or_create(&l).inc_by(s.steps);
        series.steps_per_second.get_or_create(&l).set(s.steps_per_second);
        series.time.get_or_create(&l).set(s.time);
        series.lag.get_or_create(&l).set(s.lag);
        series.lag_dropped.get_or_create(&l).inc_by(s.lag_dropped);
        series.frames_sent.get_or_create(&l).inc_by(s.frames_sent);
        series.frames_dropped.get_or_create(&l).inc_by(s.frames_dropped);
        series.streams.get_or_create(&l).set(s.streams as i64);
        series.renderers.get_or_create(&l).set(s.shm.as_ref().map_or(0, |m| m.subscribers as i64));
        series.running.get_or_create(&l).set((s.mode == Mode::RealTime) as i64);
        series.step_seconds.get_or_create(&l).inc_by(s.step_seconds);
        for p in &s.passes {
            let pass = PassLabels { scene: s.scene_id.clone(), pass: p.name.to_string() };
            series.pass_seconds.get_or_create(&pass).inc_by(p.seconds);
        }
    }
    let mut r = prometheus_client::registry::Registry::with_prefix("swpd");
    let scene_count = Gauge::<i64>::default();
    scene_count.set(scenes.len() as i64);
    r.register("scenes", "Scenes in the daemon", scene_count);
    let open = Gauge::<i64>::default();
    open.set(registry.open_streams() as i64);
    r.register("streams_open", "Height-field and object streams open over all scenes", open);
    let s = series;
    r.register("scene_particles", "Water particles of the scene", s.particles);
    r.register("scene_steps", "Steps the scene has taken", s.steps);
    r.register("scene_steps_per_second", "Steps per wall second over the last second of stepping", s.steps_per_second);
    r.register("scene_simulated_seconds", "Simulated time of the scene", s.time);
    r.register("scene_real_time_lag_seconds", "How far a real-time scene is behind its clock", s.lag);
    r.register("scene_lag_dropped_seconds", "Simulated seconds given up because stepping fell behind", s.lag_dropped);
    r.register("scene_frames_sent", "Stream frames sent", s.frames_sent);
    r.register("scene_frames_dropped", "Stream frames dropped for slow readers", s.frames_dropped);
    r.register("scene_streams", "Streams open on the scene", s.streams);
    r.register("scene_shm_renderers", "Shared-memory renderers connected", s.renderers);
    r.register("scene_real_time", "1 while the scene runs in real time", s.running);
    r.register("scene_step_wall_seconds", "Wall time spent stepping", s.step_seconds);
    r.register("scene_pass_seconds", "Wall time spent in each pass of the step", s.pass_seconds);
    let rpc = registry.rpc_metrics();
    r.register("rpc_duration_seconds", "Duration of swp.v1.Simulation calls, to their status", rpc.durations.clone());
    r.register("rpc_responses", "swp.v1.Simulation calls by status code", rpc.responses.clone());
    let mut text = String::new();
    prometheus_client::encoding::text::encode(&mut text, &r).expect("writing into a String cannot fail");
    text
}

/// Binds `metrics_listen`, where it is set.
pub async fn bind(registry: &Registry) -> std::io::Result<Option<TcpListener>> {
    match registry.config().metrics_listen {
        Some(addr) => Ok(Some(TcpListener::bind(addr).await?)),
        None => Ok(None),
    }
}

/// Serves `GET /metrics` (anything else is 404) on `listener` until `stopping` turns true.
pub async fn serve(listener: TcpListener, registry: Arc<Registry>, mut stopping: tokio::sync::watch::Receiver<bool>) {
    let places = Arc::new(tokio::sync::Semaphore::new(MAX_CONNECTIONS));
    let cache: Arc<Cached> = Arc::default();
    if let Ok(addr) = listener.local_addr() {
        tracing::info!(%addr, "serving metrics");
    }
    loop {
        let permit = tokio::select! {
            p = places.clone().acquire_owned() => p.expect("the semaphore is never closed"),
            _ = stopping.wait_for(|s| *s) => return,
        };
        let accepted = tokio::select! {
            a = listener.accept() => a,
            _ = stopping.wait_for(|s| *s) => return,
        };
        let (stream, peer) = match accepted {
            Ok(a) => a,
            Err(e) => {
                // Out of file descriptors, say: wait a moment rather than spin.
                tracing::warn!(%e, "accepting a metrics connection");
                tokio::time::sleep(Duration::from_millis(100)).await;
                continue;
            }
        };
        let (registry, cache) = (registry.clone(), cache.clone());
        tokio::spawn(async move {
            let _permit = permit;
            let service = hyper::service::service_fn(move |request| {
                let (registry, cache) = (registry.clone(), cache.clone());
                async move { Ok::<_, std::convert::Infallible>(respond(&registry, &cache, request).await) }
            });
            let connection = hyper::server::conn::http1::Builder::new()
                .serve_connection(hyper_util::rt::TokioIo::new(stream), service);
            match tokio::time::timeout(CONNECTION_TIME, connection).await {
                Ok(Ok(())) => {}
                Ok(Err(e)) => tracing::debug!(%peer, %e, "metrics connection"),
                Err(_) => tracing::debug!(%peer, "metrics connection timed out"),
            }
        });
    }
}

/// The last scrape's text and when it was rendered: scrapes closer together than
/// [`FRESH_FOR`] get it again, and one renders at a time, so however often the port is asked
/// each scene answers for it at most once per [`FRESH_FOR`].
type Cached = tokio::sync::Mutex<Option<(std::time::Instant, Bytes)>>;

/// How long a scrape's text is served again.
const FRESH_FOR: Duration = Duration::from_secs(1);

async fn scraped(registry: &Registry, cache: &Cached) -> Bytes {
    let mut last = cache.lock().await;
    if let Some((_, text)) = last.as_ref().filter(|(at, _)| at.elapsed() < FRESH_FOR) {
        return text.clone();
    }
    let text = Bytes::from(render(registry).await);
    *last = Some((std::time::Instant::now(), text.clone()));
    text
}

async fn respond<B>(registry: &Registry, cache: &Cached, request: hyper::Request<B>) -> hyper::Response<Full<Bytes>> {
    let builder = hyper::Response::builder();
    let response = match (request.method(), request.uri().path()) {
        (&hyper::Method::GET, "/metrics") => {
            builder.header(hyper::header::CONTENT_TYPE, CONTENT_TYPE).body(Full::new(scraped(registry, cache).await))
        }
        _ => builder
            .status(hyper::StatusCode::NOT_FOUND)
            .body(Full::new(Bytes::from_static(b"metrics are at /metrics\n"))),
    };
    response.expect("a response of a static status and header")
}

/// Where the metrics are served, for a log line.
pub fn describe(addr: SocketAddr) -> String {
    format!("http://{addr}/metrics")
}
