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
/// ends when the daemon shuts down (a watch never ends by itself, and graceful shutdown waits
/// for open streams).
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
        // The permit lives as long as the stream does.
        let stream = updates.take_until(stopped).map(move |update| {
            let _held = &permit;
            update
        });
        Ok(Response::new(Box::pin(stream)))
    }
}
