//! The connections the server accepts: Nagle's algorithm off, and at most
//! `limits.max_connections` open at once. A connection costs memory before it sends a single
//! request (HTTP/2 state, buffers up to its flow-control windows) and needs no token to open,
//! so the count is what bounds what strangers can hold; one past it is closed at once.

use std::io;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};

use futures_util::{Stream, StreamExt};
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{OwnedSemaphorePermit, Semaphore};
use tonic::transport::server::{Connected, TcpConnectInfo, TcpIncoming};

/// An accepted connection holding its place among the open ones until it is dropped.
#[derive(Debug)]
pub struct Connection {
    io: TcpStream,
    _place: OwnedSemaphorePermit,
}

/// The connections `listener` accepts, with Nagle's algorithm off, at most `limit` at once.
/// Frames and replies are small writes: with Nagle on, each waits for the client to
/// acknowledge the one before, and a client that sends nothing meanwhile acknowledges late (a
/// delayed ACK, or its next request). Measured with `swp bench load`: frames waited for the
/// next MoveObject call, a frame's latency p50 1.4 ms at 500 calls per second and 8.5 ms at 60
/// ticks per second. (tonic sets this only on listeners it binds itself.)
pub fn incoming(listener: TcpListener, limit: usize) -> impl Stream<Item = io::Result<Connection>> + Send {
    let places = Arc::new(Semaphore::new(limit));
    TcpIncoming::from(listener).with_nodelay(Some(true)).filter_map(move |accepted| {
        let place = places.clone().try_acquire_owned();
        async move {
            match (accepted, place) {
                (Ok(io), Ok(place)) => Some(Ok(Connection { io, _place: place })),
                (Ok(io), Err(_)) => {
                    tracing::warn!(peer = ?io.peer_addr().ok(), limit, "connection refused: limits.max_connections");
                    None
                }
                (Err(e), _) => Some(Err(e)),
            }
        }
    })
}

impl Connected for Connection {
    type ConnectInfo = TcpConnectInfo;

    fn connect_info(&self) -> TcpConnectInfo {
        self.io.connect_info()
    }
}

impl AsyncRead for Connection {
    fn poll_read(mut self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &mut ReadBuf<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.io).poll_read(cx, buf)
    }
}

impl AsyncWrite for Connection {
    fn poll_write(mut self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &[u8]) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.io).poll_write(cx, buf)
    }

    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.io).poll_write_vectored(cx, bufs)
    }

    fn is_write_vectored(&self) -> bool {
        self.io.is_write_vectored()
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.io).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.io).poll_shutdown(cx)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tokio::io::AsyncReadExt;

    #[tokio::test]
    async fn connections_have_nagle_off_and_one_past_the_limit_is_closed() {
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let mut incoming = Box::pin(incoming(listener, 2));
        let mut clients = Vec::new();
        let mut accepted = Vec::new();
        for _ in 0..2 {
            clients.push(TcpStream::connect(addr).await.unwrap());
            accepted.push(incoming.next().await.unwrap().unwrap());
        }
        assert!(accepted[0].io.nodelay().unwrap(), "an accepted connection still waits for acknowledgements");
        // A third is accepted by the kernel and closed by the server: its reads end.
        let mut third = TcpStream::connect(addr).await.unwrap();
        let next = tokio::time::timeout(std::time::Duration::from_millis(300), incoming.next()).await;
        assert!(next.is_err(), "the third connection is not handed to the server");
        let mut buf = [0u8; 1];
        assert_eq!(third.read(&mut buf).await.unwrap(), 0, "the third connection is closed");
        // A place freed lets the next one in.
        drop(accepted.pop());
        let _fourth = TcpStream::connect(addr).await.unwrap();
        let fourth = tokio::time::timeout(std::time::Duration::from_secs(5), incoming.next()).await;
        assert!(fourth.expect("a freed place is taken").unwrap().is_ok());
    }
}
