//! Shared helpers: render a scene in-process through the engine.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::sync::Arc;

use coordinator::engine::{render_job, RenderOutcome};
use coordinator::local::LocalExecutor;
use coordinator::progress::Progress;
use coordinator::tiling::tiles;
use worker::scene::{load_bytes, CameraChoice};
use worker::{JobSettings, Renderer, World};

pub fn scene_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes").join(name)
}

pub fn scene_json(name: &str) -> String {
    std::fs::read_to_string(scene_path(name)).expect("shipped scene is readable")
}

pub fn world_from_json(json: &str) -> Arc<World> {
    let scene = load_bytes(json.as_bytes(), None, Path::new("test.gltf"), &CameraChoice::First).expect("scene loads");
    Arc::new(World::new(scene))
}

pub fn render(world: &Arc<World>, job: &JobSettings, tile_size: u32, threads: usize) -> RenderOutcome {
    render_with(world, job, tile_size, threads, true)
}

/// [`render`], with the render threads tracing ahead between phases or not.
pub fn render_with(
    world: &Arc<World>,
    job: &JobSettings,
    tile_size: u32,
    threads: usize,
    trace_ahead: bool,
) -> RenderOutcome {
    job.validate().expect("valid job");
    let renderer = Arc::new(Renderer::new(world.clone(), job.clone()));
    let mut exec = LocalExecutor::new(renderer, threads, Progress::hidden()).expect("thread pool");
    if !trace_ahead {
        exec = exec.without_tracing_ahead();
    }
    render_job(job, &tiles(job.width, job.height, tile_size), &mut exec).expect("render")
}

pub fn bits(o: &RenderOutcome) -> (Vec<u32>, Vec<u32>) {
    (o.image.rgb.iter().flatten().map(|c| c.to_bits()).collect(), o.image.samples.clone())
}
