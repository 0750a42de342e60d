//! The run's figures: the JSON report (`--report`) and the one-line summary.

use std::path::Path;

use anyhow::Context;
use worker::{Budget, SamplerKind};

use crate::config::RenderConfig;
use crate::engine::{PassRecord, RenderOutcome};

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
    /// adaptive and entropy-pilot: the pilot's noise score (`--score`, or
    /// the default it took: `cli::default_score`).
    pub score: Option<String>,
    /// Where the paths' numbers came from (`--sequence`).
    pub sequence: String,
    /// adaptive: how its counts were rounded (`--rounding`).
    pub rounding: Option<String>,
    /// How meshes used many times were loaded (`--instances`).
    #[serde(default)]
    pub instances: String,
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
    /// Closest-hit rays that found a surface (path vertices shaded).
    pub surface_hits: u64,
    /// The BVH walks' work over all rays: wide nodes tested and groups of
    /// up to four triangles tested (a scene's cost per ray, deterministic).
    pub bvh_node_tests: u64,
    pub bvh_group_tests: u64,
    pub work_items: u64,
    pub passes: Vec<PassRecord>,
    /// Render time, from the first lease to the end.
    pub seconds: f64,
    /// Before the first lease: waiting for workers to join (0 with in-process
    /// workers that join at once, and with --direct).
    pub waiting_seconds: f64,
    pub paths_per_second: f64,
    /// adaptive: β, λ, mean score and any shortfall of the allocation.
    pub allocation: Option<crate::engine::AllocationRecord>,
    /// From the first lease to the first result folded into the image.
    pub first_result_seconds: Option<f64>,
    /// In-process renders: what it took to get the scene ready.
    pub preparation: Option<Preparation>,
}

/// Scene parsing and the acceleration structure, for big-scene benchmarks.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Preparation {
    /// Triangles drawn (each instance's copy counted).
    pub triangles: u64,
    /// Triangles held: the world-space ones and one copy of each mesh kept
    /// instanced (`--instances`); equal to `triangles` when flattened.
    #[serde(default)]
    pub stored_triangles: u64,
    /// Instances of meshes kept instanced (0 when flattened).
    #[serde(default)]
    pub instances: u64,
    /// Reading and parsing the file (glTF, textures, vertex data).
    pub parse_seconds: f64,
    /// The BVH, the light table and the per-triangle normals.
    pub build_seconds: f64,
}

pub fn report(cfg: &RenderConfig, digest: &str, o: &RenderOutcome) -> Report {
    let job = &cfg.job;
    let secs = o.render_time().as_secs_f64();
    Report {
        version: worker::VERSION.to_string(),
        scene: cfg.scene.display().to_string(),
        scene_digest: digest.to_string(),
        output: cfg.output.display().to_string(),
        width: job.width,
        height: job.height,
        sampler: job.sampler.name().to_string(),
        score: matches!(job.sampler, SamplerKind::Adaptive | SamplerKind::EntropyPilot)
            .then(|| job.score.name().to_string()),
        sequence: job.sequence.name().to_string(),
        rounding: (job.sampler == SamplerKind::Adaptive).then(|| job.rounding.name().to_string()),
        instances: job.instances.name().to_string(),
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
        surface_hits: o.stats.hits,
        bvh_node_tests: o.stats.bvh.node_tests,
        bvh_group_tests: o.stats.bvh.group_tests,
        work_items: o.work_items,
        passes: o.passes.clone(),
        seconds: secs,
        waiting_seconds: o.waited.as_secs_f64(),
        paths_per_second: o.traced as f64 / secs.max(1e-9),
        allocation: o.allocation,
        first_result_seconds: o.first_result.map(|d| d.saturating_sub(o.waited).as_secs_f64()),
        preparation: None,
    }
}

pub fn summary_line(r: &Report) -> String {
    // the sampler's own name for the value its budget chose
    let symbol = SamplerKind::parse(&r.sampler).map(|s| s.budget_symbol()).unwrap_or("δ");
    let delta = r.delta.map(|d| format!(" {symbol}={d:.6e}")).unwrap_or_default();
    let mut target = r.target_spp.map(|n| format!(" (target {n})")).unwrap_or_default();
    if let Some(a) = &r.allocation {
        target.push_str(&format!(" β={:.1}", a.beta));
        if a.shortfall > 0.0 {
            target.push_str(&format!(" (the per-pixel cap left {:.2} spp unspent)", a.shortfall));
        }
    }
    let waiting = if r.waiting_seconds >= 0.05 {
        format!(" after {:.2} s waiting for workers", r.waiting_seconds)
    } else {
        String::new()
    };
    format!(
        "rendered {} {}x{} sampler={}{delta} spp={:.2}{target} paths={} waste={:.1}% discarded={} in {:.2} s ({:.2} M paths/s){waiting} -> {}",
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
