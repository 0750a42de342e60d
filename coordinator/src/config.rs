//! A render's settings, built once from the command line (`cli.rs`) and
//! passed by reference to `render`, `distributed` and `sweep`. The
//! worker-side part, [`JobSettings`], is what every worker must agree on
//! (image, sampler and its parameters, depth, seed); the rest is this
//! machine's business (files, tiles, threads, the server).

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use worker::JobSettings;

#[derive(Clone, Debug)]
pub struct RenderConfig {
    /// What every worker renders by (the render spec).
    pub job: JobSettings,
    pub scene: PathBuf,
    /// `--camera` or `--look-from/--look-at`.
    pub camera: worker::scene::CameraChoice,
    /// `--environment` and its strength and rotation.
    pub environment: Option<EnvironmentSpec>,
    /// The EXR to write.
    pub output: PathBuf,
    pub tile_size: u32,
    /// Render threads of this process (0 = every core).
    pub threads: usize,
    /// Idle render threads trace adaptive's likely pass ahead (in-process
    /// executor and workers).
    pub trace_ahead: bool,
    pub outputs: Outputs,
    pub quiet: bool,
    /// Render on this process's threads without the gRPC layer.
    pub direct: bool,
    pub serve: ServeConfig,
}

#[derive(Clone, Debug)]
pub struct EnvironmentSpec {
    pub path: PathBuf,
    pub strength: f32,
    pub rotation_deg: f32,
}

/// What is written beside the EXR.
#[derive(Clone, Debug, Default)]
pub struct Outputs {
    pub png: bool,
    pub heatmap: Option<PathBuf>,
    pub report: Option<PathBuf>,
}

/// How the coordinator serves workers (unused with `--direct`).
#[derive(Clone, Debug)]
pub struct ServeConfig {
    pub listen: SocketAddr,
    pub local_workers: usize,
    /// The shared token, resolved from the flag, the file or the environment.
    pub token: Option<String>,
    pub tls: Option<TlsFiles>,
    pub lease_timeout: Duration,
    /// Discard a journal of an earlier run instead of resuming.
    pub fresh: bool,
    /// Where the status page listens (None: no page).
    pub status: Option<SocketAddr>,
    pub status_linger: Duration,
}

#[derive(Clone, Debug)]
pub struct TlsFiles {
    pub cert: PathBuf,
    pub key: PathBuf,
    /// What the in-process workers trust (the CA, or the self-signed cert).
    pub ca: PathBuf,
}

impl RenderConfig {
    /// The URL scheme workers use.
    pub fn scheme(&self) -> &'static str {
        if self.serve.tls.is_some() {
            "https"
        } else {
            "http"
        }
    }
}
