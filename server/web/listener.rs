//! Accepting connections: TCP_NODELAY, optional TLS, a deadline for request headers, and a
//! bounded number of open connections that always leaves room for a newcomer (the operator,
//! `/healthz`).
//!
//! Lifecycle of a connection: accepted (refused at once when the console holds
//! [`Limits::max_connections`] and none of them can be evicted); TLS handshake and the request
//! headers within [`HEADER_TIMEOUT`]; then either HTTP requests on a keep-alive connection or a
//! WebSocket session (its own limits are in [`super::session`]). A connection between requests
//! is *idle*: it is closed after [`IDLE_TIMEOUT`], and when the console is full the oldest idle
//! connection is closed to make room for a new one, so connections that sit half-open (a
//! slowloris) cannot lock anyone out. The count includes upgraded WebSockets for as long as
//! their socket is open.

use axum::Router;
use axum::extract::ConnectInfo;
use hyper::body::Incoming;
use hyper_util::rt::{TokioIo, TokioTimer};
use std::collections::VecDeque;
use std::net::SocketAddr;
use std::pin::Pin;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::task::{Context, Poll};
use std::time::{Duration, Instant};
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{Notify, oneshot};
use tokio_rustls::TlsAcceptor;
use tower::ServiceExt;

/// The TLS handshake and each request's headers must arrive within this.
pub(crate) const HEADER_TIMEOUT: Duration = Duration::from_secs(5);
/// A keep-alive connection with no request for this long is closed.
pub(crate) const IDLE_TIMEOUT: Duration = Duration::from_secs(30);
/// File descriptors kept free for everything that is not a client connection (robots, motion
/// capture, logs).
pub(crate) const FD_RESERVE: u64 = 64;

/// How many connections the console holds.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Limits {
    /// Open client connections at most (HTTP and WebSocket together).
    pub max_connections: usize,
}

/// The open connections, and the idle ones in the order they became idle.
#[derive(Debug, Default)]
pub(crate) struct Registry {
    open: AtomicUsize,
    next_id: AtomicU64,
    refused: AtomicU64,
    idle: Mutex<VecDeque<Idle>>,
}

#[derive(Debug)]
struct Idle {
    id: u64,
    since: Instant,
    close: Arc<Notify>,
}

impl Registry {
    /// Connections open now.
    pub(crate) fn open(&self) -> usize {
        self.open.load(Ordering::Relaxed)
    }

    /// Connections refused so far because the console was full.
    pub(crate) fn refused(&self) -> u64 {
        self.refused.load(Ordering::Relaxed)
    }

    fn idle(&self) -> std::sync::MutexGuard<'_, VecDeque<Idle>> {
        self.idle.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Makes room for one more connection under `cap`: true when there is room (closing the
    /// oldest idle connection if needed).
    fn make_room(&self, cap: usize) -> bool {
        if self.open() < cap {
            return true;
        }
        match self.idle().pop_front() {
            Some(oldest) => {
                oldest.close.notify_one();
                true
            }
            None => false,
        }
    }

    fn set_idle(&self, id: u64, close: &Arc<Notify>) {
        self.idle().push_back(Idle {
            id,
            since: Instant::now(),
            close: Arc::clone(close),
        });
    }

    fn set_busy(&self, id: u64) {
        self.idle().retain(|i| i.id != id);
    }

    fn idle_for(&self, id: u64) -> Option<Duration> {
        self.idle()
            .iter()
            .find(|i| i.id == id)
            .map(|i| i.since.elapsed())
    }
}

/// A socket that counts itself open in the [`Registry`] until it is dropped (after an upgrade
/// the WebSocket session owns it).
struct Counted<S> {
    inner: S,
    registry: Arc<Registry>,
}

impl<S> Counted<S> {
    fn new(inner: S, registry: &Arc<Registry>) -> Self {
        registry.open.fetch_add(1, Ordering::Relaxed);
        Counted {
            inner,
            registry: Arc::clone(registry),
        }
    }
}

impl<S> Drop for Counted<S> {
    fn drop(&mut self) {
        self.registry.open.fetch_sub(1, Ordering::Relaxed);
    }
}

impl<S: AsyncRead + Unpin> AsyncRead for Counted<S> {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_read(cx, buf)
    }
}

impl<S: AsyncWrite + Unpin> AsyncWrite for Counted<S> {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        Pin::new(&mut self.inner).poll_write(cx, buf)
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }

    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[std::io::IoSlice<'_>],
    ) -> Poll<std::io::Result<usize>> {
        Pin::new(&mut self.inner).poll_write_vectored(cx, bufs)
    }

    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }
}

/// Serves `router` on `listener` until `stop` fires.
pub(crate) async fn serve(
    listener: TcpListener,
    router: Router,
    limits: Limits,
    registry: Arc<Registry>,
    tls: Option<TlsAcceptor>,
    mut stop: oneshot::Receiver<()>,
) {
    let mut last_refusal_log: Option<Instant> = None;
    loop {
        let (tcp, peer) = tokio::select! {
            _ = &mut stop => return,
            accepted = listener.accept() => match accepted {
                Ok(a) => a,
                Err(e) => {
                    // Out of file descriptors, or a connection reset before it was accepted:
                    // wait a moment instead of spinning.
                    tracing::warn!("cannot accept a connection: {e}");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    continue;
                }
            },
        };
        if !registry.make_room(limits.max_connections) {
            registry.refused.fetch_add(1, Ordering::Relaxed);
            if last_refusal_log.is_none_or(|t| t.elapsed() > Duration::from_secs(5)) {
                last_refusal_log = Some(Instant::now());
                tracing::warn!(
                    open = registry.open(),
                    refused = registry.refused(),
                    "connection from {peer} refused: {} connections open and none idle \
                     ([server] max_connections)",
                    limits.max_connections
                );
            }
            drop(tcp);
            continue;
        }
        // Every state and reply is a small frame that must go out at once: no Nagle delay.
        if let Err(e) = tcp.set_nodelay(true) {
            tracing::warn!("cannot set TCP_NODELAY on a connection: {e}");
        }
        let tcp = Counted::new(tcp, &registry);
        tokio::spawn(connection(
            tcp,
            peer,
            router.clone(),
            Arc::clone(&registry),
            tls.clone(),
        ));
    }
}

/// One connection: TLS, then HTTP/1.1 with upgrades, closed when idle too long or when the
/// console needs its slot.
async fn connection(
    tcp: Counted<TcpStream>,
    peer: SocketAddr,
    router: Router,
    registry: Arc<Registry>,
    tls: Option<TlsAcceptor>,
) {
    let id = registry.next_id.fetch_add(1, Ordering::Relaxed);
    let close = Arc::new(Notify::new());
    registry.set_idle(id, &close);
    match tls {
        Some(acceptor) => {
            let handshake = tokio::select! {
                r = tokio::time::timeout(HEADER_TIMEOUT, acceptor.accept(tcp)) => r,
                _ = close.notified() => {
                    registry.set_busy(id);
                    return;
                }
            };
            match handshake {
                Ok(Ok(stream)) => http(stream, peer, router, &registry, id, &close).await,
                Ok(Err(e)) => tracing::debug!("TLS handshake with {peer} failed: {e}"),
                Err(_) => tracing::debug!("TLS handshake with {peer} timed out"),
            }
        }
        None => http(tcp, peer, router, &registry, id, &close).await,
    }
    registry.set_busy(id);
}

async fn http<S>(
    io: S,
    peer: SocketAddr,
    router: Router,
    registry: &Arc<Registry>,
    id: u64,
    close: &Arc<Notify>,
) where
    S: AsyncRead + AsyncWrite + Unpin + Send + 'static,
{
    let service_registry = Arc::clone(registry);
    let service_close = Arc::clone(close);
    let service = hyper::service::service_fn(move |mut request: hyper::Request<Incoming>| {
        service_registry.set_busy(id);
        request.extensions_mut().insert(ConnectInfo(peer));
        let registry = Arc::clone(&service_registry);
        let close = Arc::clone(&service_close);
        let response = router.clone().oneshot(request);
        async move {
            let r = response.await;
            registry.set_idle(id, &close);
            r
        }
    });
    let conn = hyper::server::conn::http1::Builder::new()
        .timer(TokioTimer::new())
        .header_read_timeout(HEADER_TIMEOUT)
        .serve_connection(TokioIo::new(io), service)
        .with_upgrades();
    tokio::pin!(conn);
    let mut check = tokio::time::interval(Duration::from_secs(1));
    loop {
        tokio::select! {
            r = conn.as_mut() => {
                if let Err(e) = r {
                    tracing::debug!("connection from {peer}: {e}");
                }
                return;
            }
            _ = close.notified() => {
                tracing::debug!("connection from {peer} closed to make room");
                return;
            }
            _ = check.tick() => {
                if registry.idle_for(id).is_some_and(|d| d > IDLE_TIMEOUT) {
                    return;
                }
            }
        }
    }
}

/// Raises this process's soft limit of open files as far as the hard limit allows, and
/// returns the connection cap that leaves [`FD_RESERVE`] descriptors free, at most `wanted`.
pub(crate) fn connection_cap(wanted: usize) -> usize {
    let limit = match rlimit::increase_nofile_limit(u64::MAX) {
        Ok(limit) => limit,
        Err(e) => {
            tracing::warn!("cannot read or raise the open-file limit: {e}");
            return wanted;
        }
    };
    let room = usize::try_from(limit.saturating_sub(FD_RESERVE)).unwrap_or(usize::MAX);
    if room < wanted {
        tracing::warn!(
            "the open-file limit is {limit}: at most {room} connections instead of \
             [server] max_connections = {wanted} (raise it with `ulimit -n` or LimitNOFILE)"
        );
    } else {
        tracing::info!("open-file limit {limit}: up to {wanted} connections");
    }
    room.clamp(1, wanted.max(1))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_console_makes_room_by_closing_the_oldest_idle_connection() {
        let registry = Arc::new(Registry::default());
        let (a, b) = (Arc::new(Notify::new()), Arc::new(Notify::new()));
        registry.open.store(2, Ordering::Relaxed);
        registry.set_idle(1, &a);
        registry.set_idle(2, &b);
        registry.set_busy(2);
        assert!(registry.make_room(3), "room below the cap");
        assert!(registry.make_room(2), "connection 1 is idle: it makes room");
        assert!(registry.idle_for(1).is_none(), "and is no longer listed");
        assert!(!registry.make_room(2), "nothing idle left to close");
    }
}
