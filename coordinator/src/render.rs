//! The `render` command, in-process: scene, engine, outputs (EXR, PNG
//! preview, heat map, JSON report). `distributed` is the same over gRPC.

use std::sync::Arc;

use anyhow::Context;
use worker::scene::LoadOptions;
use worker::{Renderer, World};

use crate::config::RenderConfig;
use crate::engine::{render_job, RenderOutcome};
use crate::local::LocalExecutor;
use crate::output::{exr_attributes, write_exr};
use crate::preview::{heat_scale, write_heatmap, write_preview};
use crate::progress::Progress;
use crate::report::{report, write_report, Report};
use crate::tiling::tiles;

/// The loaded (validated) scene and its file's bytes. The BVH is built
/// only by whoever renders: `World::new(loaded.scene)`.
pub struct LoadedScene {
    pub scene: worker::Scene,
    pub bytes: Vec<u8>,
    /// The bytes are already the self-contained package workers fetch
    /// (`scene_package::package`): the environment map went inside.
    pub packaged: bool,
}

pub fn load_scene(cfg: &RenderConfig) -> anyhow::Result<LoadedScene> {
    let (path, job) = (&cfg.scene, &cfg.job);
    let mut bytes = std::fs::read(path).with_context(|| format!("cannot read scene {}", path.display()))?;
    let mut base = path.parent();
    if let Some(env) = &cfg.environment {
        // the map travels inside the scene package, so workers and the
        // digest see it; the package is self-contained
        let map = crate::environment_file::read(env)?;
        bytes = crate::scene_package::package(path, bytes, Some(&map)).map_err(anyhow::Error::msg)?;
        base = None;
    }
    let opts = LoadOptions { camera: cfg.camera.clone(), aspect: (job.width, job.height), instances: job.instances };
    let scene = worker::scene::load_with(&bytes, base, path, &opts)?;
    for w in &scene.warnings {
        tracing::warn!("{}: {w}", path.display());
    }
    if let Some(a) = scene.camera.aspect_ratio {
        let want = job.width as f32 / job.height as f32;
        if (a - want).abs() > 1e-3 * want {
            tracing::warn!(
                "camera aspectRatio {a:.4} differs from --width/--height {want:.4}; yfov is kept and the horizontal field of view follows the image"
            );
        }
    }
    Ok(LoadedScene { scene, bytes, packaged: cfg.environment.is_some() })
}

/// Writes the EXR and the pictures that were asked for; returns the report
/// (the caller writes it with `--report`, with whatever it adds).
pub fn write_outputs(cfg: &RenderConfig, digest: &str, outcome: &RenderOutcome) -> anyhow::Result<Report> {
    let out = &cfg.output;
    write_exr(out, &outcome.image, &exr_attributes(&cfg.job, &cfg.scene, digest, outcome))?;
    if cfg.outputs.png {
        write_preview(&out.with_extension("png"), &outcome.image).map_err(anyhow::Error::msg)?;
    }
    if let Some(h) = &cfg.outputs.heatmap {
        let (lo, hi) = heat_scale(&cfg.job, &outcome.image);
        write_heatmap(h, &outcome.image, lo, hi).map_err(anyhow::Error::msg)?;
    }
    Ok(report(cfg, digest, outcome))
}

/// `render`, in-process: every tile on this machine's cores.
pub fn run_local(cfg: &RenderConfig) -> anyhow::Result<Report> {
    let job = &cfg.job;
    let t0 = std::time::Instant::now();
    let loaded = load_scene(cfg)?;
    let t1 = std::time::Instant::now();
    let (triangles, stored_triangles, instances) =
        (loaded.scene.drawn_triangles(), loaded.scene.faces.len() as u64, loaded.scene.instances.len() as u64);
    // the file's bytes are not needed once parsed (a big scene's are tens of MB)
    let LoadedScene { scene, bytes, .. } = loaded;
    let digest = worker::digest::digest(&bytes);
    drop(bytes);
    let world = World::new(scene);
    let preparation = crate::report::Preparation {
        triangles,
        stored_triangles,
        instances,
        parse_seconds: (t1 - t0).as_secs_f64(),
        build_seconds: t1.elapsed().as_secs_f64(),
    };
    tracing::info!(
        triangles,
        stored_triangles,
        instances,
        parse_seconds = preparation.parse_seconds,
        build_seconds = preparation.build_seconds,
        path_loop = worker::trace::simd::name(),
        "scene ready"
    );
    let renderer = Arc::new(Renderer::new(Arc::new(world), job.clone()));
    let mut exec = LocalExecutor::new(renderer, cfg.threads, Progress::new(cfg.quiet))?;
    if !cfg.trace_ahead {
        exec = exec.without_tracing_ahead();
    }
    let outcome = render_job(job, &tiles(job.width, job.height, cfg.tile_size), &mut exec)?;
    let mut report = write_outputs(cfg, &digest, &outcome)?;
    report.preparation = Some(preparation);
    if let Some(p) = &cfg.outputs.report {
        write_report(p, &report)?;
    }
    Ok(report)
}
