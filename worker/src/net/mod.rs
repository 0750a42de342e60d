//! The worker's side of the network: the gRPC session loop, the
//! conversions to and from `proto` (validating what arrives), and the
//! shared-token resolution both binaries use.

mod connect;
mod scene_fetch;
pub mod session;
pub mod token;
pub mod validate;
pub mod wire;

pub use scene_fetch::HandedScene;

/// Resolves on SIGINT or SIGTERM (what Ctrl-C, `kill`, `scancel` and
/// Kubernetes send), so both binaries shut down cleanly on either.
pub async fn shutdown_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => {}
                    _ = term.recv() => {}
                }
            }
            Err(_) => {
                let _ = tokio::signal::ctrl_c().await;
            }
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}
