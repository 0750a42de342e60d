//! The `render` command end to end: settings from the CLI, scene, engine,
//! outputs (EXR, PNG preview, heat map, JSON report) and the summary line.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{bail, Context};
use worker::refine::TreeParams;
use worker::scene::CameraChoice;
use worker::{Budget, JobSettings, Renderer, SamplerKind, World};

use crate::cli::{parse_rgb, RenderArgs};
use crate::engine::{render_job, PassRecord, RenderOutcome};
use crate::local::LocalExecutor;
use crate::output::{write_exr, Attr};
use crate::preview::{write_heatmap, write_preview};
use crate::progress::Progress;
use crate::tiling::tiles;

/// Default average spp when neither --spp nor --threshold is given.
pub const DEFAULT_SPP: u32 = 64;

/// Turns CLI arguments into validated job settings.
pub fn job_from_args(args: &RenderArgs) -> anyhow::Result<JobSettings> {
    let sampler = SamplerKind::parse(&args.sampler).map_err(anyhow::Error::msg)?;
    let budget = match (args.spp, args.threshold) {
        (Some(_), Some(_)) => bail!("--spp and --threshold are mutually exclusive"),
        (_, Some(d)) => Budget::Threshold(d),
        (Some(n), None) => Budget::Spp(n),
        (None, None) => Budget::Spp(DEFAULT_SPP),
    };
    let criterion = match sampler {
        SamplerKind::Tree(c) => c,
        _ => worker::refine::Criterion::Entropy,
    };
    if args.unbiased && !matches!(sampler, SamplerKind::Tree(_)) {
        bail!("--unbiased applies to the tree samplers (entropy, binary-entropy, classic), not {}", sampler.name());
    }
    let job = JobSettings {
        width: args.width,
        height: args.height,
        seed: args.seed,
        max_depth: args.max_depth,
        background: parse_rgb(&args.background).map_err(anyhow::Error::msg)?,
        sampler,
        budget,
        tree: TreeParams {
            node_samples: args.node_samples,
            max_level: args.max_level,
            alpha: args.alpha,
            criterion,
            unbiased: args.unbiased,
        },
        variance: worker::variance::VarianceParams { min_spp: args.min_spp, max_spp: args.max_spp },
        score: worker::allocate::ScoreKind::parse(&args.score).map_err(anyhow::Error::msg)?,
    };
    job.validate().map_err(anyhow::Error::msg)?;
    if args.tile_size == 0 {
        bail!("--tile-size must be at least 1 pixel");
    }
    Ok(job)
}

/// Where the EXR goes: -o, else `<scene stem>.exr` in the working directory.
pub fn output_path(args: &RenderArgs) -> PathBuf {
    args.output.clone().unwrap_or_else(|| {
        let stem = args.scene.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| "render".into());
        PathBuf::from(format!("{stem}.exr"))
    })
}

/// The loaded (validated) scene, its file's bytes and their digest. The
/// BVH is built only by whoever renders: `World::new(loaded.scene)`.
pub struct LoadedScene {
    pub scene: worker::Scene,
    pub digest: String,
    pub bytes: Vec<u8>,
}

pub fn load_scene(args: &RenderArgs, job: &JobSettings) -> anyhow::Result<LoadedScene> {
    let bytes = std::fs::read(&args.scene).with_context(|| format!("cannot read scene {}", args.scene.display()))?;
    let digest = worker::session::digest(&bytes);
    let choice: CameraChoice = args.camera.as_deref().map(|c| c.parse().unwrap_or_default()).unwrap_or_default();
    let scene = worker::scene::load_bytes(&bytes, args.scene.parent(), &args.scene, &choice)?;
    for w in &scene.warnings {
        tracing::warn!("{}: {w}", args.scene.display());
    }
    if let Some(a) = scene.camera.aspect_ratio {
        let want = job.width as f32 / job.height as f32;
        if (a - want).abs() > 1e-3 * want {
            tracing::warn!(
                "camera aspectRatio {a:.4} differs from --width/--height {want:.4}; yfov is kept and the horizontal field of view follows the image"
            );
        }
    }
    Ok(LoadedScene { scene, digest, bytes })
}

/// Header attributes of the EXR (DESIGN §7).
pub fn exr_attributes(
    job: &JobSettings,
    scene: &Path,
    digest: &str,
    outcome: &RenderOutcome,
) -> BTreeMap<String, Attr> {
    let mut a = BTreeMap::new();
    let t = |s: &str| Attr::Text(s.to_string());
    a.insert("renderer".into(), t(&format!("entropy-tree coordinator {}", worker::VERSION)));
    a.insert("sampler".into(), t(job.sampler.name()));
    a.insert("seed".into(), t(&job.seed.to_string()));
    a.insert("maxDepth".into(), Attr::I32(job.max_depth));
    a.insert("sceneFile".into(), t(&scene.display().to_string()));
    a.insert("sceneDigest".into(), t(digest));
    a.insert("averageSpp".into(), Attr::F64(outcome.image.mean_spp()));
    a.insert("renderTime".into(), Attr::F64(outcome.elapsed.as_secs_f64()));
    a.insert("background".into(), t(&format!("{:?}", job.background)));
    match job.budget {
        Budget::Spp(n) => a.insert("targetSpp".into(), Attr::I32(n as i32)),
        Budget::Threshold(d) => a.insert("threshold".into(), Attr::F64(d)),
    };
    if job.sampler == SamplerKind::EntropyPilot {
        a.insert("lambda".into(), Attr::F64(outcome.delta.unwrap_or(f64::NAN)));
        a.insert("score".into(), t(job.score.name()));
    } else if job.sampler == SamplerKind::Variance {
        a.insert("varianceThreshold".into(), Attr::F64(outcome.delta.unwrap_or(f64::NAN)));
        a.insert("minSpp".into(), Attr::I32(job.variance.min_spp as i32));
        a.insert("maxSpp".into(), Attr::I32(job.variance.max_spp as i32));
    } else if job.sampler.is_adaptive() {
        a.insert("unbiased".into(), Attr::I32(job.tree.unbiased as i32));
        a.insert("delta".into(), Attr::F64(outcome.delta.unwrap_or(f64::NAN)));
        a.insert("alpha".into(), Attr::F64(job.tree.alpha));
        a.insert("maxLevel".into(), Attr::I32(job.tree.max_level as i32));
        a.insert("nodeSamples".into(), Attr::I32(job.tree.node_samples as i32));
        if let Some(m) = outcome.means {
            a.insert("imageMeanLuminance".into(), Attr::F64(m.luminance));
            a.insert("imageMeanG".into(), Attr::F64(m.g));
        }
    }
    a
}

/// The machine-readable report (`--report`).
#[derive(serde::Serialize)]
pub struct Report {
    pub version: String,
    pub scene: String,
    pub scene_digest: String,
    pub output: String,
    pub width: u32,
    pub height: u32,
    pub sampler: String,
    pub target_spp: Option<u32>,
    pub threshold: Option<f64>,
    pub delta: Option<f64>,
    pub average_spp: f64,
    /// SHA-256 of the image's RGB bits and sample counts.
    pub image_digest: String,
    pub total_samples: u64,
    pub traced_paths: u64,
    pub pilot_paths: u64,
    pub pilot_pixels: usize,
    /// Paths traced that the image does not use, as a share of all traced.
    pub waste_share: f64,
    pub discarded_paths: u64,
    pub closest_rays: u64,
    pub shadow_rays: u64,
    pub work_items: u64,
    pub passes: Vec<PassRecord>,
    pub seconds: f64,
    pub paths_per_second: f64,
}

pub fn report(job: &JobSettings, args: &RenderArgs, out: &Path, digest: &str, o: &RenderOutcome) -> Report {
    let secs = o.elapsed.as_secs_f64();
    Report {
        version: worker::VERSION.to_string(),
        scene: args.scene.display().to_string(),
        scene_digest: digest.to_string(),
        output: out.display().to_string(),
        width: job.width,
        height: job.height,
        sampler: job.sampler.name().to_string(),
        target_spp: match job.budget {
            Budget::Spp(n) => Some(n),
            _ => None,
        },
        threshold: match job.budget {
            Budget::Threshold(d) => Some(d),
            _ => None,
        },
        delta: o.delta,
        average_spp: o.image.mean_spp(),
        image_digest: o.image.digest(),
        total_samples: o.image.total_samples(),
        traced_paths: o.traced,
        pilot_paths: o.pilot_traced,
        pilot_pixels: o.pilot_pixels,
        waste_share: if o.traced > 0 { o.wasted() as f64 / o.traced as f64 } else { 0.0 },
        discarded_paths: o.stats.discarded,
        closest_rays: o.stats.closest_rays,
        shadow_rays: o.stats.shadow_rays,
        work_items: o.work_items,
        passes: o.passes.clone(),
        seconds: secs,
        paths_per_second: o.traced as f64 / secs.max(1e-9),
    }
}

pub fn summary_line(r: &Report) -> String {
    // the sampler's own name for the value its budget chose
    let symbol = match r.sampler.as_str() {
        "entropy-pilot" => "λ",
        "variance" => "τ",
        _ => "δ",
    };
    let delta = r.delta.map(|d| format!(" {symbol}={d:.6e}")).unwrap_or_default();
    let target = r.target_spp.map(|n| format!(" (target {n})")).unwrap_or_default();
    format!(
        "rendered {} {}x{} sampler={}{delta} spp={:.2}{target} paths={} waste={:.1}% discarded={} in {:.2} s ({:.2} M paths/s) -> {}",
        r.scene,
        r.width,
        r.height,
        r.sampler,
        r.average_spp,
        r.traced_paths,
        100.0 * r.waste_share,
        r.discarded_paths,
        r.seconds,
        r.paths_per_second / 1e6,
        r.output
    )
}

/// Writes a report as pretty JSON.
pub fn write_report(path: &Path, report: &impl serde::Serialize) -> anyhow::Result<()> {
    let json = serde_json::to_string_pretty(report)?;
    std::fs::write(path, json + "\n").with_context(|| format!("cannot write report {}", path.display()))
}

/// Writes the EXR and the pictures that were asked for; returns the report
/// (the caller writes it with `--report`, with whatever it adds).
pub fn write_outputs(
    args: &RenderArgs,
    job: &JobSettings,
    digest: &str,
    outcome: &RenderOutcome,
) -> anyhow::Result<Report> {
    let out = output_path(args);
    write_exr(&out, &outcome.image, &exr_attributes(job, &args.scene, digest, outcome))?;
    if args.png {
        let png = out.with_extension("png");
        write_preview(&png, &outcome.image).map_err(anyhow::Error::msg)?;
    }
    if let Some(h) = &args.heatmap {
        let (lo, hi) = heat_scale(job, &outcome.image);
        write_heatmap(h, &outcome.image, lo, hi).map_err(anyhow::Error::msg)?;
    }
    Ok(report(job, args, &out, digest, outcome))
}

/// The heat map's fixed scale: ns … 4^L·ns for the trees (so maps of
/// different renders compare), the image's own range otherwise.
pub fn heat_scale(job: &JobSettings, image: &crate::assemble::Image) -> (u32, u32) {
    if job.sampler == SamplerKind::Variance {
        (job.variance.min_spp, job.variance.max_spp)
    } else if job.sampler.is_adaptive() {
        (job.tree.min_count() as u32, job.tree.max_count() as u32)
    } else {
        let lo = image.samples.iter().copied().min().unwrap_or(1).max(1);
        let hi = image.samples.iter().copied().max().unwrap_or(1).max(lo);
        (lo, hi)
    }
}

/// `render`, in-process: every tile on this machine's cores.
pub fn run_local(args: &RenderArgs) -> anyhow::Result<Report> {
    let job = job_from_args(args)?;
    let loaded = load_scene(args, &job)?;
    let renderer = Arc::new(Renderer::new(Arc::new(World::new(loaded.scene)), job.clone()));
    let mut exec = LocalExecutor::new(renderer, args.threads, Progress::new(args.quiet))?;
    let outcome = render_job(&job, &tiles(job.width, job.height, args.tile_size), &mut exec)?;
    let report = write_outputs(args, &job, &loaded.digest, &outcome)?;
    if let Some(p) = &args.report {
        write_report(p, &report)?;
    }
    Ok(report)
}
