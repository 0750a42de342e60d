//! The gRPC server as a library: health plus the render service behind the
//! token check, served on a listener the caller bound, until the caller's
//! shutdown future completes (mini-redis's shape). Tests and the load test
//! can run it in-process; `distributed` runs it for the `render` command.

use std::future::Future;
use std::sync::Arc;

use anyhow::Context;
use proto::render_server::RenderServer;
use proto::MAX_MESSAGE_BYTES;
use tokio::net::TcpListener;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::server::TcpIncoming;
use tonic::transport::{Identity, Server, ServerTlsConfig};

use crate::config::TlsFiles;
use crate::service::{JobState, RenderService, TokenCheck};

/// The server's TLS identity from PEM files.
pub fn tls_config(files: &TlsFiles) -> anyhow::Result<ServerTlsConfig> {
    let cert =
        std::fs::read(&files.cert).with_context(|| format!("cannot read --tls-cert {}", files.cert.display()))?;
    let key = std::fs::read(&files.key).with_context(|| format!("cannot read --tls-key {}", files.key.display()))?;
    Ok(ServerTlsConfig::new().identity(Identity::from_pem(cert, key)))
}

/// Serves `state`'s job on `listener` until `shutdown` completes.
pub async fn run(
    listener: TcpListener,
    state: Arc<JobState>,
    token: Option<String>,
    tls: Option<ServerTlsConfig>,
    shutdown: impl Future<Output = ()>,
) -> anyhow::Result<()> {
    let render = RenderServer::new(RenderService { state })
        .max_decoding_message_size(MAX_MESSAGE_BYTES)
        .max_encoding_message_size(MAX_MESSAGE_BYTES);
    let render = InterceptedService::new(render, TokenCheck(token.map(Arc::new)));
    let mut builder = Server::builder();
    if let Some(tls) = tls {
        builder = builder.tls_config(tls).context("TLS setup failed")?;
    }
    let (reporter, health) = tonic_health::server::health_reporter();
    reporter.set_serving::<RenderServer<RenderService>>().await;
    builder
        .add_service(health)
        .add_service(render)
        // TCP_NODELAY: a lease or result of a few KiB otherwise waits on
        // Nagle's algorithm for the peer's delayed ACK (~40 ms per call on
        // Linux); a pass lease carries its tile's counts, so every pass
        // lease took 43 ms and the embedded worker rendered one tile at a time
        .serve_with_incoming_shutdown(TcpIncoming::from(listener).with_nodelay(Some(true)), shutdown)
        .await
        .context("the gRPC server failed")
}

/// Resolves on SIGINT or SIGTERM.
pub async fn signal() {
    worker::net::shutdown_signal().await
}
