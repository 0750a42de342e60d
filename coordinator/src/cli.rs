//! Command-line definitions (clap derive) and their one conversion into a
//! [`RenderConfig`]: every default lives here (clap) or in `Default` impls,
//! so `render` and `sweep` cannot drift apart.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{bail, Context};
use clap::{Args, Parser, Subcommand};
use worker::refine::TreeParams;
use worker::{Budget, JobSettings, SamplerKind};

use crate::config::{EnvironmentSpec, Outputs, RenderConfig, ServeConfig, TlsFiles};
pub use crate::tool_args::{CompareArgs, MontageArgs, SweepArgs};
use worker::scene::camera::{parse_vec3, LookAt};
use worker::scene::CameraChoice;

/// Default average spp when neither --spp nor --threshold is given.
pub const DEFAULT_SPP: u32 = 64;

#[derive(Parser, Debug)]
#[command(
    name = "coordinator",
    version,
    about = "Entropy-based adaptive supersampling path tracer: render glTF scenes to OpenEXR"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Render a glTF scene to OpenEXR (R, G, B and a `samples` channel).
    Render(Box<RenderArgs>),
    /// Print error metrics of image A against reference B (relMSE, RMSE, MAE, mean ratios).
    Compare(CompareArgs),
    /// Render every sampler × budget against a reference (or a whole suite of
    /// scenes against uniform); write CSV (and a plot or a ratio table).
    Sweep(Box<SweepArgs>),
    /// Put same-size PNGs side by side in one PNG.
    Montage(MontageArgs),
}

#[derive(Args, Debug, Clone)]
pub struct RenderArgs {
    /// Scene file: .gltf (data: URIs or .bin beside it) or .glb.
    pub scene: PathBuf,
    /// Output EXR [default: <scene stem>.exr in the working directory].
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    #[arg(long, default_value_t = 256)]
    pub width: u32,
    #[arg(long, default_value_t = 256)]
    pub height: u32,
    /// adaptive | uniform | entropy (the paper) | binary-entropy | classic | variance | entropy-pilot.
    #[arg(long, default_value = "adaptive")]
    pub sampler: String,
    /// Average camera paths per pixel [default: 64]. For the tree samplers δ is chosen to meet it.
    #[arg(long, conflicts_with = "threshold")]
    pub spp: Option<u32>,
    /// The tree samplers' split threshold δ, set directly instead of --spp.
    #[arg(long, allow_negative_numbers = true)]
    pub threshold: Option<f64>,
    /// Longest path in segments (Mitsuba's max_depth): 1 = emitters only, 2 = direct light; -1 = unbounded with roulette.
    #[arg(long, default_value_t = -1, allow_negative_numbers = true)]
    pub max_depth: i32,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Render threads (0 = every core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Leave the render threads idle while adaptive's allocation runs
    /// instead of tracing its likely pass ahead at idle priority (the image
    /// is the same either way; for measuring what tracing ahead saves).
    #[arg(long)]
    pub no_trace_ahead: bool,
    /// Camera to render: node or camera name, or index in depth-first order [default: the first; without one, a default framing].
    #[arg(long, conflicts_with = "look_from")]
    pub camera: Option<String>,
    /// A camera from the command line: its position X,Y,Z (with --look-at).
    #[arg(long, requires = "look_at", allow_hyphen_values = true)]
    pub look_from: Option<String>,
    /// The point the command-line camera looks at, X,Y,Z.
    #[arg(long, requires = "look_from", allow_hyphen_values = true)]
    pub look_at: Option<String>,
    /// The command-line camera's up direction, X,Y,Z.
    #[arg(long, default_value = "0,1,0", allow_hyphen_values = true)]
    pub up: String,
    /// The command-line camera's vertical field of view in degrees.
    #[arg(long, default_value_t = worker::scene::camera::DEFAULT_FOV_DEG)]
    pub fov: f64,
    /// Equirectangular environment map lighting the scene (.exr or .hdr; +X faces the image's centre column).
    #[arg(long)]
    pub environment: Option<PathBuf>,
    /// Multiplies the environment map's radiance.
    #[arg(long, default_value_t = 1.0)]
    pub environment_strength: f32,
    /// Turns the environment map about +Y, in degrees (90: what faced +X faces −Z).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub environment_rotation: f32,
    /// Radiance of rays that leave the scene, as R,G,B.
    #[arg(long, default_value = "0,0,0")]
    pub background: String,
    /// Also write an sRGB PNG preview beside the EXR.
    #[arg(long)]
    pub png: bool,
    /// Write the sample-density heat map (blue = fewest, red = most) to this PNG.
    #[arg(long)]
    pub heatmap: Option<PathBuf>,
    /// L, the deepest quadtree level (tree samplers; at most 8).
    #[arg(long, default_value_t = 4)]
    pub max_level: u32,
    /// ns, samples per node: the square of an even number (4, 16, 36, …).
    #[arg(long, default_value_t = 4)]
    pub node_samples: u32,
    /// α, the weight of colour against geometry in a node's contrast.
    #[arg(long, default_value_t = 0.9, allow_negative_numbers = true)]
    pub alpha: f64,
    /// Tree samplers: decide splits with one set of samples and estimate
    /// colours with an independent one (no selection bias; twice the paths per node).
    #[arg(long)]
    pub unbiased: bool,
    /// Variance sampler: paths in the first round (the least a pixel gets).
    #[arg(long, default_value_t = 16)]
    pub min_spp: u32,
    /// Variance sampler: the most paths a pixel gets.
    #[arg(long, default_value_t = 1024)]
    pub max_spp: u32,
    /// adaptive and entropy-pilot: the pilot's noise score: variance (of its paths), spread (between the means of its halves: the estimator's own error, which QMC makes smaller than the paths' variance) or entropy [default: spread for adaptive (variance with --sequence random, where it measures the same error with more degrees of freedom), entropy for entropy-pilot].
    #[arg(long)]
    pub score: Option<String>,
    /// Where each path's numbers come from after its pixel position: qmc
    /// (padded Owen-scrambled Sobol in every dimension) or random (keyed
    /// independent numbers, the renderer's sequence before QMC).
    #[arg(long, default_value = "qmc")]
    pub sequence: String,
    /// adaptive: what a path costs when the pass's paths are shared out:
    /// equal (the least error for the paths, DESIGN §3's rule); work (the
    /// BVH tests its neighbours' pilot paths made, plus one for its setup,
    /// both in where paths go and in how β is chosen: aims at the least
    /// error for the time; priced by shaded vertices, as sessions 6–14 did,
    /// it won on four suite scenes and lost on four, BENCHMARKS.md §15, §22);
    /// or gate (paths go where equal
    /// sends them, β is chosen by predicted error × predicted time, so the
    /// score keeps only as much β as its gain pays for; BENCHMARKS.md §16).
    #[arg(long, default_value = "equal")]
    pub path_cost: String,
    /// adaptive: how a pixel's share of the pass becomes whole paths: paths
    /// (to whole paths, up with probability the fraction) or nets (its
    /// total to K or a power of two above it, where QMC's points form
    /// complete nets: better on an open scene under a sky, 0.82 → 0.72×
    /// uniform's error, but worse by 3–7 % on five held-out rooms, so not
    /// the default; BENCHMARKS.md §21).
    #[arg(long, default_value = "paths")]
    pub rounding: String,
    /// How meshes used many times load: auto (kept instanced, one copy and
    /// a transform per instance traced through a two-level BVH, when
    /// flattening would add 2^24 triangles (~2 GiB) or more; flattened otherwise:
    /// one BVH walk is faster), flatten (a world-space copy per instance)
    /// or keep (every non-emissive mesh used twice or more stays instanced).
    #[arg(long, default_value = "auto")]
    pub instances: String,
    /// Tile side in pixels.
    #[arg(long, default_value_t = 32)]
    pub tile_size: u32,
    /// Write the run's figures as JSON.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// No progress bar or progress lines.
    #[arg(long, short)]
    pub quiet: bool,

    /// Address to serve workers on. HOST:0 picks a free port; the bound
    /// address is printed as `listening on http://HOST:PORT`.
    #[arg(long, default_value = "127.0.0.1:0")]
    pub listen: String,
    /// In-process workers (0 = wait for remote ones).
    #[arg(long, default_value_t = 1)]
    pub local_workers: usize,
    /// Shared token workers must present [default: $ENTROPY_TREE_TOKEN]. Required on a non-loopback --listen.
    #[arg(long, conflicts_with = "token_file")]
    pub token: Option<String>,
    /// File whose first line is the shared token.
    #[arg(long)]
    pub token_file: Option<PathBuf>,
    /// Serve a live status page, /status.json and Prometheus /metrics on
    /// HOST:PORT (off by default; off loopback it needs the token too).
    #[arg(long, value_name = "HOST:PORT")]
    pub status: Option<String>,
    /// Keep the status page up this many seconds after the render.
    #[arg(long, default_value_t = 0.0, requires = "status")]
    pub status_linger: f64,
    /// Allow a non-loopback --listen without a token.
    #[arg(long)]
    pub insecure: bool,
    /// PEM certificate chain for TLS (with --tls-key); workers then use https://.
    #[arg(long, requires = "tls_key")]
    pub tls_cert: Option<PathBuf>,
    /// PEM private key for TLS.
    #[arg(long, requires = "tls_cert")]
    pub tls_key: Option<PathBuf>,
    /// PEM of the CA that signed --tls-cert, which the in-process workers
    /// trust [default: --tls-cert itself, right for a self-signed
    /// certificate]. They verify it for the name `localhost`.
    #[arg(long, requires = "tls_cert")]
    pub tls_ca: Option<PathBuf>,
    /// Seconds a lease lives without a heartbeat before its tile is re-queued.
    #[arg(long, default_value_t = 30.0)]
    pub lease_timeout: f64,
    /// Discard a journal left by an earlier run instead of resuming from it.
    #[arg(long)]
    pub fresh: bool,
    /// Render on this process's threads directly, without the gRPC layer
    /// (no remote workers, no journal; for measuring the layer's overhead).
    #[arg(long, conflicts_with_all = ["listen", "local_workers", "token", "token_file", "tls_cert", "status"])]
    pub direct: bool,
}

/// Parses "R,G,B" into three finite non-negative numbers.
pub fn parse_rgb(s: &str) -> Result<[f32; 3], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let bad = || format!("--background {s:?} must be three comma-separated non-negative numbers, e.g. 0.1,0.1,0.1");
    if parts.len() != 3 {
        return Err(bad());
    }
    let mut out = [0.0f32; 3];
    for (o, p) in out.iter_mut().zip(parts) {
        let v: f32 = p.parse().map_err(|_| bad())?;
        if !(v.is_finite() && v >= 0.0) {
            return Err(bad());
        }
        *o = v;
    }
    Ok(out)
}

impl RenderArgs {
    /// Validated settings, or an error naming the flag to fix.
    pub fn config(&self) -> anyhow::Result<RenderConfig> {
        let job = self.job()?;
        if self.tile_size == 0 {
            bail!("--tile-size must be at least 1 pixel");
        }
        let limit = proto::MAX_MESSAGE_BYTES as u64;
        if worker::net::wire::largest_message(&job, self.tile_size) > limit {
            let fits = (1..self.tile_size.min(job.width.max(job.height)))
                .rev()
                .find(|&t| worker::net::wire::largest_message(&job, t) <= limit);
            bail!(
                "--tile-size {}: a tile's result could reach {:.0} MiB with these settings, over the {} MiB message limit; use --tile-size {}",
                self.tile_size,
                worker::net::wire::largest_message(&job, self.tile_size) as f64 / (1 << 20) as f64,
                limit >> 20,
                fits.map_or("1 (and fewer tree levels)".to_string(), |t| format!("{t} or less"))
            );
        }
        let serve = if self.direct { self.serve_default()? } else { self.serve()? };
        Ok(RenderConfig {
            job,
            scene: self.scene.clone(),
            camera: self.camera_choice()?,
            environment: self.environment_spec()?,
            output: self.output.clone().unwrap_or_else(|| {
                let stem = self.scene.file_stem().map(|s| s.to_string_lossy().to_string());
                PathBuf::from(format!("{}.exr", stem.unwrap_or_else(|| "render".into())))
            }),
            tile_size: self.tile_size,
            threads: self.threads,
            trace_ahead: !self.no_trace_ahead,
            outputs: Outputs { png: self.png, heatmap: self.heatmap.clone(), report: self.report.clone() },
            quiet: self.quiet,
            direct: self.direct,
            serve,
        })
    }

    fn camera_choice(&self) -> anyhow::Result<CameraChoice> {
        if let (Some(from), Some(at)) = (&self.look_from, &self.look_at) {
            let look = LookAt {
                from: parse_vec3(from, "--look-from").map_err(anyhow::Error::msg)?,
                at: parse_vec3(at, "--look-at").map_err(anyhow::Error::msg)?,
                up: parse_vec3(&self.up, "--up").map_err(anyhow::Error::msg)?,
                fov_deg: self.fov,
            };
            look.camera().map_err(anyhow::Error::msg)?;
            return Ok(CameraChoice::LookAt(look));
        }
        Ok(match &self.camera {
            None => CameraChoice::First,
            Some(c) => c.parse().map_err(anyhow::Error::msg)?,
        })
    }

    fn environment_spec(&self) -> anyhow::Result<Option<EnvironmentSpec>> {
        let Some(path) = &self.environment else { return Ok(None) };
        if !(self.environment_strength.is_finite() && self.environment_strength >= 0.0) {
            bail!("--environment-strength {} must be a finite number ≥ 0", self.environment_strength);
        }
        if !self.environment_rotation.is_finite() {
            bail!("--environment-rotation {} must be a finite number of degrees", self.environment_rotation);
        }
        Ok(Some(EnvironmentSpec {
            path: path.clone(),
            strength: self.environment_strength,
            rotation_deg: self.environment_rotation,
        }))
    }

    fn job(&self) -> anyhow::Result<JobSettings> {
        let sampler = SamplerKind::parse(&self.sampler).map_err(anyhow::Error::msg)?;
        let budget = match (self.spp, self.threshold) {
            (Some(_), Some(_)) => bail!("--spp and --threshold are mutually exclusive"),
            (_, Some(d)) => Budget::Threshold(d),
            (Some(n), None) => Budget::Spp(n),
            (None, None) => Budget::Spp(DEFAULT_SPP),
        };
        let criterion = match sampler {
            SamplerKind::Tree(c) => c,
            _ => worker::refine::Criterion::Entropy,
        };
        if self.unbiased && !matches!(sampler, SamplerKind::Tree(_)) {
            bail!("--unbiased applies to the tree samplers (entropy, binary-entropy, classic), not {}", sampler.name());
        }
        let sequence = worker::job::Sequence::parse(&self.sequence).map_err(|e| anyhow::anyhow!("--sequence: {e}"))?;
        let job = JobSettings {
            width: self.width,
            height: self.height,
            seed: self.seed,
            max_depth: self.max_depth,
            background: parse_rgb(&self.background).map_err(anyhow::Error::msg)?,
            sampler,
            budget,
            tree: TreeParams {
                node_samples: self.node_samples,
                max_level: self.max_level,
                alpha: self.alpha,
                criterion,
                unbiased: self.unbiased,
            },
            variance: worker::sampler::variance::VarianceParams { min_spp: self.min_spp, max_spp: self.max_spp },
            score: {
                worker::sampler::adaptive::ScoreKind::parse(
                    self.score.as_deref().unwrap_or(default_score(sampler, sequence)),
                )
                .map_err(anyhow::Error::msg)?
            },
            sequence,
            path_cost: worker::sampler::allocation::PathCost::parse(&self.path_cost).map_err(anyhow::Error::msg)?,
            rounding: worker::sampler::allocation::Rounding::parse(&self.rounding).map_err(anyhow::Error::msg)?,
            instances: worker::scene::Instancing::parse(&self.instances).map_err(anyhow::Error::msg)?,
        };
        job.validate().map_err(anyhow::Error::msg)?;
        Ok(job)
    }

    fn serve_default(&self) -> anyhow::Result<ServeConfig> {
        Ok(ServeConfig {
            listen: SocketAddr::from(([127, 0, 0, 1], 0)),
            local_workers: 0,
            token: None,
            tls: None,
            lease_timeout: Duration::from_secs(30),
            fresh: self.fresh,
            status: None,
            status_linger: Duration::ZERO,
        })
    }

    fn serve(&self) -> anyhow::Result<ServeConfig> {
        use worker::net::token::{resolve_token, TOKEN_ENV};
        let listen: SocketAddr = self.listen.parse().with_context(|| {
            format!("--listen {:?} is not HOST:PORT with a numeric IP (e.g. 127.0.0.1:0 or 0.0.0.0:7000)", self.listen)
        })?;
        let token = resolve_token(self.token.as_deref(), self.token_file.as_deref()).map_err(anyhow::Error::msg)?;
        if !listen.ip().is_loopback() && token.is_none() && !self.insecure {
            bail!(
                "--listen {listen} admits other machines, so workers must authenticate: give --token, --token-file or ${TOKEN_ENV} \
                 (or --insecure to run without one on a trusted network)"
            );
        }
        let status = match &self.status {
            None => None,
            Some(s) => {
                let addr: SocketAddr = s.parse().with_context(|| {
                    format!("--status {s:?} is not HOST:PORT with a numeric IP (e.g. 127.0.0.1:8080)")
                })?;
                if !addr.ip().is_loopback() && token.is_none() && !self.insecure {
                    bail!(
                        "--status {addr} admits other machines, so the page needs a token: give --token, --token-file or ${TOKEN_ENV} \
                         (or --insecure on a trusted network)"
                    );
                }
                Some(addr)
            }
        };
        if !(self.status_linger.is_finite() && (0.0..=86_400.0).contains(&self.status_linger)) {
            bail!("--status-linger {} must be between 0 and 86400 seconds", self.status_linger);
        }
        if !(self.lease_timeout.is_finite() && self.lease_timeout >= 0.05) {
            bail!("--lease-timeout {} must be at least 0.05 seconds", self.lease_timeout);
        }
        let tls = match (&self.tls_cert, &self.tls_key) {
            (Some(cert), Some(key)) => Some(TlsFiles {
                cert: cert.clone(),
                key: key.clone(),
                ca: self.tls_ca.clone().unwrap_or_else(|| cert.clone()),
            }),
            _ => None,
        };
        Ok(ServeConfig {
            listen,
            local_workers: self.local_workers,
            token,
            tls,
            lease_timeout: Duration::from_secs_f64(self.lease_timeout),
            fresh: self.fresh,
            status,
            status_linger: Duration::from_secs_f64(self.status_linger),
        })
    }
}

/// The pilot's score when `--score` is not given. entropy-pilot scores by
/// the paper's entropy. adaptive scores each pixel by the error of its
/// estimate per path: under QMC that is the spread of the pilot's half
/// means (the paths' variance overstates it by a share that differs by
/// pixel, so the allocation would misjudge what moving paths buys:
/// BENCHMARKS.md §20); with independent numbers the paths' variance
/// measures the same thing with more degrees of freedom.
pub fn default_score(sampler: SamplerKind, sequence: worker::job::Sequence) -> &'static str {
    match (sampler, sequence) {
        (SamplerKind::EntropyPilot, _) => "entropy",
        (_, worker::job::Sequence::Qmc) => "spread",
        (_, worker::job::Sequence::Random) => "variance",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use worker::sampler::adaptive::ScoreKind;

    fn job(args: &[&str]) -> anyhow::Result<JobSettings> {
        let argv = ["coordinator", "render", "s.gltf"].iter().chain(args);
        let Command::Render(r) = Cli::try_parse_from(argv).unwrap().command else {
            unreachable!("the argument list starts with `render`")
        };
        r.job()
    }

    fn score(args: &[&str]) -> ScoreKind {
        job(args).unwrap().score
    }

    #[test]
    fn the_rounding_is_to_whole_paths_unless_given() {
        use worker::sampler::allocation::Rounding;
        let rounding = |args: &[&str]| job(args).unwrap().rounding;
        assert_eq!(rounding(&[]), Rounding::Paths);
        assert_eq!(rounding(&["--rounding", "nets"]), Rounding::Nets);
        assert_eq!(rounding(&["--sequence", "random", "--rounding", "nets"]), Rounding::Nets);
        let e = job(&["--rounding", "pow2"]).unwrap_err().to_string();
        assert!(e.contains("\"pow2\"") && e.contains("nets or paths"), "{e}");
    }

    #[test]
    fn instances_are_kept_only_above_the_threshold_unless_asked() {
        use worker::scene::Instancing;
        let instances = |args: &[&str]| job(args).unwrap().instances;
        assert_eq!(instances(&[]), Instancing::Auto);
        assert_eq!(instances(&["--instances", "keep"]), Instancing::Keep);
        assert_eq!(instances(&["--instances", "flatten"]), Instancing::Flatten);
        let e = job(&["--instances", "tlas"]).unwrap_err().to_string();
        assert!(e.contains("\"tlas\"") && e.contains("auto, flatten or keep"), "{e}");
    }

    #[test]
    fn the_score_follows_the_sampler_and_the_sequence_unless_given() {
        assert_eq!(score(&[]), ScoreKind::Spread, "adaptive under QMC: the estimator's own error");
        assert_eq!(score(&["--sequence", "random"]), ScoreKind::Variance);
        assert_eq!(score(&["--sampler", "entropy-pilot"]), ScoreKind::Entropy);
        assert_eq!(score(&["--score", "variance"]), ScoreKind::Variance);
        assert_eq!(score(&["--sequence", "random", "--score", "spread"]), ScoreKind::Spread);
    }
}
