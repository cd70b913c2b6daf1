//! The two statuses tonic gives a client's bad request with codes of its own, rewritten to
//! the ones gRPC documents for them:
//!
//! - a message that does not decode (invalid UTF-8 in a `string` field, a truncated varint):
//!   tonic-prost answers INTERNAL, "failed to decode Protobuf message: …", which tells a client
//!   the daemon failed; it is the request that is wrong, so INVALID_ARGUMENT;
//! - a message over the server's decoding limit: tonic answers OUT_OF_RANGE, "Error, decoded
//!   message length too large: …"; gRPC's status-code table gives RESOURCE_EXHAUSTED for a
//!   message larger than the peer is willing to receive.
//!
//! Both are found by code *and* message prefix, so an INTERNAL of the daemon's own (a GPU
//! read-back) is left alone. They come before any response message, in a trailers-only
//! response whose status is in the headers: for a unary or server-streaming RPC tonic decodes
//! the request before calling the handler, and `StreamObjectPoses` (a client stream)
//! returns the status its stream yields with `?` before it has replied. A status in the
//! trailers of a response that already sent messages is not rewritten: no RPC here reads the
//! request after it starts replying.

use std::convert::Infallible;
use std::task::{Context, Poll};

use futures_util::future::{MapOk, TryFutureExt};
use tonic::body::Body;
use tonic::codegen::http;
use tonic::codegen::Service;
use tonic::server::NamedService;
use tonic::{Code, Status};

/// The message tonic-prost starts a decoding failure with (`prost::DecodeError`'s display).
const UNDECODABLE: &str = "failed to decode Protobuf message";
/// The message tonic starts a too-large request message with.
const TOO_LARGE: &str = "Error, decoded message length too large";

/// `S` with the statuses above rewritten in its responses' headers.
#[derive(Debug, Clone)]
pub struct Codes<S>(pub S);

impl<S: NamedService> NamedService for Codes<S> {
    const NAME: &'static str = S::NAME;
}

impl<S, B> Service<http::Request<Body>> for Codes<S>
where
    S: Service<http::Request<Body>, Response = http::Response<B>, Error = Infallible>,
{
    type Response = http::Response<B>;
    type Error = Infallible;
    type Future = MapOk<S::Future, fn(http::Response<B>) -> http::Response<B>>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), Self::Error>> {
        self.0.poll_ready(cx)
    }

    fn call(&mut self, request: http::Request<Body>) -> Self::Future {
        self.0.call(request).map_ok(rewrite as fn(_) -> _)
    }
}

/// `response` with a decoding failure or an oversized message given its documented code.
fn rewrite<B>(mut response: http::Response<B>) -> http::Response<B> {
    let Some(status) = Status::from_header_map(response.headers()) else { return response };
    let Some(code) = documented(&status) else { return response };
    let fixed = Status::new(code, status.message());
    // Only the code changes, and the message was a valid header value already.
    if fixed.add_header(response.headers_mut()).is_ok() {
        response.extensions_mut().insert(fixed);
    }
    response
}

/// The code gRPC documents for `status`, if tonic gave it one of its own.
fn documented(status: &Status) -> Option<Code> {
    match status.code() {
        Code::Internal if status.message().starts_with(UNDECODABLE) => Some(Code::InvalidArgument),
        Code::OutOfRange if status.message().starts_with(TOO_LARGE) => Some(Code::ResourceExhausted),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn response(status: Status) -> http::Response<Body> {
        status.into_http()
    }

    fn code_of(r: &http::Response<Body>) -> (Code, String) {
        let s = Status::from_header_map(r.headers()).expect("a status");
        (s.code(), s.message().to_string())
    }

    #[test]
    fn only_tonics_own_statuses_are_rewritten() {
        let undecodable = "failed to decode Protobuf message: GetSceneRequest.scene_id: invalid string value";
        let too_large = "Error, decoded message length too large: found 5000000 bytes, the limit is: 4194304 bytes";
        let cases = [
            (Status::internal(undecodable), Code::InvalidArgument, undecodable),
            (Status::out_of_range(too_large), Code::ResourceExhausted, too_large),
            (Status::internal("GPU read-back failed"), Code::Internal, "GPU read-back failed"),
            (Status::out_of_range("something else"), Code::OutOfRange, "something else"),
            (Status::not_found(undecodable), Code::NotFound, undecodable),
        ];
        for (status, want, message) in cases {
            let r = rewrite(response(status));
            assert_eq!(code_of(&r), (want, message.to_string()));
            if let Some(s) = r.extensions().get::<Status>() {
                assert_eq!(s.code(), want, "the status in the extensions agrees");
            }
        }
        let ok = http::Response::new(Body::default());
        assert!(Status::from_header_map(rewrite(ok).headers()).is_none(), "a response without a status keeps none");
    }
}
