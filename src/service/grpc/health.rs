//! The health service, with its open `Watch` streams capped: health answers without a token
//! (orchestrators probe it), so nothing but this cap stops a stranger from opening watch after
//! watch, each holding memory for as long as it stays open.

use std::pin::Pin;
use std::sync::Arc;

use futures_util::{Stream, StreamExt};
use tokio::sync::{watch, Semaphore};
use tonic::{Request, Response, Status};
use tonic_health::pb::health_server::{Health, HealthServer};
use tonic_health::pb::{HealthCheckRequest, HealthCheckResponse};
use tonic_health::server::{HealthReporter, HealthService};

/// tonic-health's service, with at most a set number of `Watch` streams open at once; each
/// ends when the daemon shuts down, with NOT_SERVING (a watch never ends by itself, and
/// graceful shutdown waits for open streams).
pub struct Watches {
    inner: HealthService,
    open: Arc<Semaphore>,
    limit: usize,
    stopping: watch::Receiver<bool>,
}

impl Watches {
    /// The health service of `reporter`, with at most `limit` watches; they end when
    /// `stopping` turns true.
    pub fn server(reporter: HealthReporter, limit: usize, stopping: watch::Receiver<bool>) -> HealthServer<Watches> {
        let inner = HealthService::from_health_reporter(reporter);
        HealthServer::new(Watches { inner, open: Arc::new(Semaphore::new(limit)), limit, stopping })
    }
}

#[tonic::async_trait]
impl Health for Watches {
    async fn check(&self, request: Request<HealthCheckRequest>) -> Result<Response<HealthCheckResponse>, Status> {
        self.inner.check(request).await
    }

    type WatchStream = Pin<Box<dyn Stream<Item = Result<HealthCheckResponse, Status>> + Send>>;

    async fn watch(&self, request: Request<HealthCheckRequest>) -> Result<Response<Self::WatchStream>, Status> {
        let permit = self.open.clone().try_acquire_owned().map_err(|_| {
            Status::resource_exhausted(format!("limits.max_health_watches = {} watches are open already", self.limit))
        })?;
        let updates = self.inner.watch(request).await?.into_inner();
        let mut stopping = self.stopping.clone();
        let stopped = async move {
            let _ = stopping.wait_for(|&s| s).await;
        };
        // The permit lives as long as the stream does. A watch the shutdown ends says
        // NOT_SERVING last, whether or not the change reached it before the end.
        let last = HealthCheckResponse { status: tonic_health::ServingStatus::NotServing as i32 };
        let stream =
            updates.take_until(stopped).chain(futures_util::stream::once(async move { Ok(last) })).map(move |update| {
                let _held = &permit;
                update
            });
        Ok(Response::new(Box::pin(stream)))
    }
}

/// How often the scenes' health is brought up to date.
const SCENE_HEALTH_EVERY: std::time::Duration = std::time::Duration::from_millis(250);

/// Keeps one health service per scene, named by its id, until `stopping` turns true. The
/// registry sets a scene SERVING as it creates it and removes it as it deletes it (a check
/// then gives NOT_FOUND, and a watch of it ends); this turns it NOT_SERVING within a quarter
/// second once the scene paused itself on a failure, and every scene NOT_SERVING once the
/// daemon drains. A game server watches its own scene this way.
pub async fn scenes(
    mut reporter: HealthReporter,
    registry: Arc<crate::service::Registry>,
    mut stopping: watch::Receiver<bool>,
) {
    use tonic_health::ServingStatus;
    let mut known: std::collections::BTreeMap<String, ServingStatus> = Default::default();
    loop {
        let now: std::collections::BTreeMap<String, ServingStatus> = registry
            .list()
            .into_iter()
            .map(|s| match s.failed || registry.draining() {
                true => (s.id, ServingStatus::NotServing),
                false => (s.id, ServingStatus::Serving),
            })
            .collect();
        for (id, status) in &now {
            if known.get(id) != Some(status) {
                reporter.set_service_status(id, *status).await;
            }
        }
        for id in known.keys().filter(|id| !now.contains_key(*id)) {
            reporter.clear_service_status(id).await;
        }
        known = now;
        tokio::select! {
            _ = tokio::time::sleep(SCENE_HEALTH_EVERY) => {}
            _ = stopping.wait_for(|&s| s) => return,
        }
    }
}
