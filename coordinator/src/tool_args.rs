//! The flags of the subcommands around `render`: `sweep` (and `--suite`),
//! `compare` and `montage`. `render`'s own flags are in `cli.rs`.

use std::path::PathBuf;

use clap::Args;

#[derive(Args, Debug, Clone)]
pub struct SweepArgs {
    /// The scene to sweep (or --suite DIR for every scene of a suite).
    #[arg(required_unless_present = "suite", conflicts_with = "suite")]
    pub scene: Option<PathBuf>,
    /// Reference EXR of the same size (ours at high spp, or Mitsuba's).
    #[arg(long, required_unless_present = "suite")]
    pub reference: Option<PathBuf>,
    /// Sweep every scene listed in DIR/suite.txt (one `scene.gltf [render
    /// flags]` per line), each against DIR's reference: the samplers'
    /// ratios to uniform at equal spp and at equal time, over --seeds.
    #[arg(long, value_name = "DIR")]
    pub suite: Option<PathBuf>,
    /// With --suite: where the references are (<scene>.exr); a missing one
    /// is rendered with uniform at --reference-spp and kept there.
    #[arg(long, value_name = "DIR")]
    pub references: Option<PathBuf>,
    /// With --suite: spp of the references it renders.
    #[arg(long, default_value_t = 2048)]
    pub reference_spp: u32,
    /// Comma-separated samplers, each with its defaults or as
    /// SAMPLER/VARIANT (e.g. adaptive/path-cost-gate) [default: every
    /// sampler; with --suite: uniform,adaptive].
    #[arg(long)]
    pub samplers: Option<String>,
    /// Comma-separated budgets [default: 4,8,16,32,60,128,256; with
    /// --suite: 64,256].
    #[arg(long)]
    pub spp: Option<String>,
    /// Also sweep the tree samplers with --unbiased and with --node-samples 16,
    /// entropy-pilot with --score variance and adaptive with --path-cost gate
    /// and work and with the score it does not take by default (variance
    /// under QMC, spread with --sequence random), alone and with the gate. (One variant alone: `--samplers adaptive/path-cost-gate`.)
    #[arg(long)]
    pub variants: bool,
    #[arg(long, default_value_t = 256)]
    pub width: u32,
    #[arg(long, default_value_t = 256)]
    pub height: u32,
    #[arg(long, default_value_t = 8, allow_negative_numbers = true)]
    pub max_depth: i32,
    /// Comma-separated seeds; each render is repeated per seed [default: 0;
    /// with --suite: 1,2,3,4].
    #[arg(long)]
    pub seeds: Option<String>,
    /// Path dimensions from qmc or random numbers (as `render --sequence`).
    #[arg(long, default_value = "qmc")]
    pub sequence: String,
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// The CSV to write (with --suite also a Markdown summary beside it, .md).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Also plot relMSE against time and spp (SVG).
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Write each render's PNG preview and heat map into this folder.
    #[arg(long)]
    pub images: Option<PathBuf>,
    #[arg(long, short)]
    pub quiet: bool,
}

#[derive(Args, Debug, Clone)]
pub struct MontageArgs {
    /// Output PNG.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Images per row.
    #[arg(long, default_value_t = 4)]
    pub per_row: usize,
    pub inputs: Vec<PathBuf>,
}

#[derive(Args, Debug, Clone)]
pub struct CompareArgs {
    /// Image under test.
    pub a: PathBuf,
    /// Reference image (same size).
    pub b: PathBuf,
    /// Exit with status 1 if relMSE exceeds this.
    #[arg(long)]
    pub max_relmse: Option<f64>,
}
