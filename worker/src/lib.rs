//! # worker: the entropy-tree path tracer
//!
//! Implements Rigau, Feixas and Sbert, "Entropy-based adaptive supersampling"
//! on top of a path tracer with next-event estimation. A render is a set of
//! tiles; each pixel of a tile is sampled by the job's sampler (uniform, or
//! the paper's quadtree refined while the Shannon entropy of a node's samples
//! says it is not homogeneous), and every sample is a camera path traced
//! through the glTF scene.
//!
//! # Layout (the data path, in one direction)
//!
//! - [`scene`]: glTF → triangles, materials, emitters, camera; warnings for
//!   what is not modelled, errors naming what is malformed;
//!   [`scene::camera`]: (pixel, point in pixel) → ray;
//!   [`scene::instancing`]: which meshes stay instanced.
//! - [`trace`]: one camera path: [`trace::bvh`] (closest-hit and occlusion
//!   queries over an obvhs CWBVH, with a second level for kept instances),
//!   [`trace::bsdf`], [`scene::light`] and [`trace::sampling`] (BSDFs,
//!   emitters by power, warps), [`trace::integrator`] (one path → radiance
//!   and first-hit geometry).
//! - [`rng`]: counter-based random numbers keyed by a sample's name;
//!   [`qmc`] and [`dimensions`]: the padded Owen-scrambled Sobol sequence
//!   every path dimension is drawn from by default.
//! - [`refine`]: the quadtree, the homogeneity criteria and the contrast.
//! - [`job`]: the settings of a render; [`sampler`]: one tile →
//!   [`TileResult`] for every sampler, with [`sampler::pilot`] (the trees'
//!   sparse pilot and the choice of δ for a budget),
//!   [`sampler::variance`] (the variance-driven per-pixel baseline) and
//!   [`sampler::allocation`] (adaptive's whole-image allocation).
//! - [`testing`]: small glTF scenes built in code, for tests and benchmarks.
//! - [`work`]: the work items a worker executes (pilot, pass) and the
//!   [`Renderer`] that keeps each tile's cache between them.

pub mod console;
pub mod digest;
pub mod dimensions;
pub mod job;
pub mod net;
pub mod qmc;
pub mod refine;
pub mod rng;
pub mod sampler;
pub mod scene;
pub mod sequence;
pub mod testing;
pub mod trace;
pub mod work;

pub use job::{Budget, JobSettings, Rect, SamplerKind};
pub use sampler::{render_tile, TileCache, TileResult};
pub use scene::{Scene, SceneError};
pub use trace::{PathSample, PathStats, World};
pub use work::{PilotPixel, PilotResult, Renderer, TracingAhead, Work, WorkItem, WorkOutput};

/// The version recorded in outputs and checked between coordinator and workers.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// The version plus a digest of the renderer's sources (worker/build.rs):
/// workers must match the coordinator's exactly, since bit-identical images
/// need the same code.
pub const BUILD: &str = concat!(env!("CARGO_PKG_VERSION"), "+", env!("WORKER_BUILD_ID"));

/// Logging for the binaries: `tracing` lines on stderr, level from
/// `RUST_LOG` (default `info`, or `warn` with `quiet`). Colour only on a terminal, and never with
/// `NO_COLOR` set (log files and `slurm-*.out` stay plain text).
pub fn init_logging(quiet: bool) {
    use std::io::IsTerminal;
    let colour = std::io::stderr().is_terminal() && std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty());
    tracing_subscriber::fmt()
        .with_ansi(colour)
        // a failed write (closed pipe) is dropped; the default reports it
        // with eprintln!, which panics on the same closed pipe
        .log_internal_errors(false)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(if quiet { "warn" } else { "info" })),
        )
        .with_writer(std::io::stderr)
        .init();
}
