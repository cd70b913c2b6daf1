//! Each `swp.v1.Simulation` call's duration and status code, recorded in
//! [`RpcMetrics`](crate::service::metrics::RpcMetrics) when its status is known: at once for a
//! trailers-only response (a refusal before any message), at the trailers otherwise, so a
//! unary call's duration is the whole call and a stream's is the stream's life. A call whose
//! response is dropped before its status (the client went away) counts as `Cancelled`.

use std::convert::Infallible;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Instant;

use futures_util::future::{MapOk, TryFutureExt};
use http_body::{Body as HttpBody, Frame, SizeHint};
use tonic::body::Body;
use tonic::codegen::http;
use tonic::codegen::Service;
use tonic::server::NamedService;
use tonic::{Code, Status};

use crate::service::metrics::RpcMetrics;

/// The method names of the service (a label is one of these, or `other`).
const METHODS: &[&str] = &[
    "CreateScene",
    "DeleteScene",
    "SaveScene",
    "ListScenes",
    "GetScene",
    "SpawnWaterBody",
    "RemoveWaterBody",
    "AddObject",
    "RemoveObject",
    "MoveObject",
    "StreamObjectPoses",
    "ApplyImpulse",
    "Control",
    "Step",
    "StreamHeightField",
    "StreamObjectStates",
    "SampleHeights",
    "GetStats",
    "EnableSharedMemory",
    "DisableSharedMemory",
    "SetTerrain",
    "EditTerrain",
];

/// `S` with every call recorded.
#[derive(Debug, Clone)]
pub struct Recorded<S> {
    inner: S,
    metrics: Arc<RpcMetrics>,
}

impl<S> Recorded<S> {
    pub fn new(inner: S, metrics: Arc<RpcMetrics>) -> Self {
        Recorded { inner, metrics }
    }
}

impl<S: NamedService> NamedService for Recorded<S> {
    const NAME: &'static str = S::NAME;
}

/// The label of a request path: the method's name where the path names one of ours, so a
/// client cannot make labels of its own.
fn method_of(path: &str) -> &'static str {
    let name = path.rsplit('/').next().unwrap_or_default();
    METHODS.iter().find(|m| **m == name).copied().unwrap_or("other")
}

/// A call whose status is not known yet.
#[derive(Debug)]
struct Pending {
    metrics: Arc<RpcMetrics>,
    method: &'static str,
    started: Instant,
}

impl Pending {
    fn done(self, code: Code) {
        self.metrics.record(self.method, &format!("{code:?}"), self.started.elapsed().as_secs_f64());
    }
}

type Finish<B> = Box<dyn FnOnce(http::Response<B>) -> http::Response<Body> + Send>;

impl<S, B> Service<http::Request<Body>> for Recorded<S>
where
    S: Service<http::Request<Body>, Response = http::Response<B>, Error = Infallible>,
    B: HttpBody<Data = tonic::codegen::Bytes> + Send + 'static,
    B::Error: Into<tonic::codegen::StdError>,
{
    type Response = http::Response<Body>;
    type Error = Infallible;
    type Future = MapOk<S::Future, Finish<B>>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), Self::Error>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, request: http::Request<Body>) -> Self::Future {
        let pending =
            Pending { metrics: self.metrics.clone(), method: method_of(request.uri().path()), started: Instant::now() };
        let finish: Finish<B> = Box::new(move |response: http::Response<B>| {
            if let Some(status) = Status::from_header_map(response.headers()) {
                pending.done(status.code());
                return response.map(Body::new);
            }
            response.map(|body| Body::new(Watched { body: Box::pin(body), pending: Some(pending) }))
        });
        self.inner.call(request).map_ok(finish)
    }
}

/// A response body that records its call when the trailers pass.
struct Watched<B> {
    body: Pin<Box<B>>,
    pending: Option<Pending>,
}

impl<B: HttpBody> HttpBody for Watched<B> {
    type Data = B::Data;
    type Error = B::Error;

    fn poll_frame(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Option<Result<Frame<B::Data>, B::Error>>> {
        let polled = self.body.as_mut().poll_frame(cx);
        if let Poll::Ready(Some(Ok(frame))) = &polled {
            if let Some(trailers) = frame.trailers_ref() {
                let code = Status::from_header_map(trailers).map_or(Code::Ok, |s| s.code());
                if let Some(p) = self.pending.take() {
                    p.done(code);
                }
            }
        }
        polled
    }

    fn is_end_stream(&self) -> bool {
        self.body.is_end_stream()
    }

    fn size_hint(&self) -> SizeHint {
        self.body.size_hint()
    }
}

impl<B> Drop for Watched<B> {
    fn drop(&mut self) {
        if let Some(p) = self.pending.take() {
            p.done(Code::Cancelled);
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn labels_are_the_protos_methods() {
        assert_eq!(super::method_of("/swp.v1.Simulation/CreateScene"), "CreateScene");
        assert_eq!(super::method_of("/swp.v1.Simulation/Nope"), "other");
        assert_eq!(super::method_of(""), "other");
        let proto = include_str!("../../../proto/swp/v1/swp.proto");
        let declared: Vec<&str> = proto
            .lines()
            .filter_map(|l| l.trim().strip_prefix("rpc "))
            .map(|l| l.split('(').next().unwrap().trim())
            .collect();
        assert_eq!(declared, super::METHODS, "every RPC has its label");
    }
}
