//! Units of work a worker executes, and the renderer that executes them.
//!
//! A job is rendered as tiles. The uniform sampler needs one pass. The tree
//! samplers need a pilot (the pilot pixels inside each tile, refined fully)
//! and then one or more passes at a threshold δ chosen by the coordinator.
//! The renderer keeps each tile's trees between those steps, so a later pass
//! only traces the nodes the earlier ones did not build; a tile rendered on a
//! machine without that cache gives the same bits, at more cost.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use crate::job::{JobSettings, Rect};
use crate::refine::NodeSummary;
use crate::sampler::pilot::pilot_pixels;
use crate::sampler::{pilot_tile, render_tile, PassParams, TileCache, TileResult};
use crate::trace::{PathStats, World};

/// What to do with a tile.
#[derive(Clone, Debug, PartialEq)]
pub enum Work {
    /// Render the tile with the job's non-adaptive sampler.
    Uniform,
    /// Refine the tile's pilot pixels fully and summarise their trees.
    Pilot,
    /// Render every pixel of the tile with the pass's δ, τ or λ.
    Pass(PassParams),
}

#[derive(Clone, Debug, PartialEq)]
pub struct WorkItem {
    pub tile: u32,
    pub rect: Rect,
    pub work: Work,
}

/// One pilot pixel: its fully refined value and its tree's summary.
#[derive(Clone, Debug, PartialEq)]
pub struct PilotPixel {
    pub x: u32,
    pub y: u32,
    pub colour: [f64; 3],
    pub g: f64,
    pub count: u32,
    /// Tree samplers: the tree's nodes (empty for variance).
    pub nodes: Vec<NodeSummary>,
    /// Variance sampler: (threshold, paths) steps (empty for trees).
    pub steps: Vec<(f64, u64)>,
    /// entropy-pilot: the raw noise score.
    pub score: f64,
    /// adaptive: the pilot's statistics (see `sampler::pooled::pack`).
    pub stats: Vec<f32>,
}

impl PilotPixel {
    /// A pilot pixel with nothing measured yet.
    pub fn empty(x: u32, y: u32) -> Self {
        Self {
            x,
            y,
            colour: [0.0; 3],
            g: 0.0,
            count: 0,
            nodes: Vec::new(),
            steps: Vec::new(),
            score: 0.0,
            stats: Vec::new(),
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct PilotResult {
    pub tile: u32,
    pub pixels: Vec<PilotPixel>,
    pub traced: u64,
    pub stats: PathStats,
}

#[derive(Clone, Debug, PartialEq)]
pub enum WorkOutput {
    Tile(TileResult),
    Pilot(PilotResult),
}

/// Renders work items of one job; safe to share between threads.
pub struct Renderer {
    pub world: Arc<World>,
    pub job: JobSettings,
    pilot: Vec<(u32, u32)>,
    caches: Mutex<HashMap<u32, TileCache>>,
}

impl Renderer {
    pub fn new(world: Arc<World>, job: JobSettings) -> Self {
        let pilot = pilot_pixels(job.width, job.height);
        Self { world, job, pilot, caches: Mutex::new(HashMap::new()) }
    }

    /// The pilot pixels of the job (a fixed function of the image size).
    pub fn pilot_pixels(&self) -> &[(u32, u32)] {
        &self.pilot
    }

    fn take_cache(&self, tile: u32) -> TileCache {
        self.caches.lock().map(|mut c| c.remove(&tile).unwrap_or_default()).unwrap_or_default()
    }

    fn put_cache(&self, tile: u32, trees: TileCache) {
        if let Ok(mut c) = self.caches.lock() {
            c.insert(tile, trees);
        }
    }

    /// Drops every cached tree (e.g. once the job is done).
    pub fn clear_caches(&self) {
        if let Ok(mut c) = self.caches.lock() {
            c.clear();
        }
    }

    pub fn run(&self, item: &WorkItem) -> WorkOutput {
        let rect = item.rect;
        match &item.work {
            Work::Uniform => {
                WorkOutput::Tile(render_tile(&self.world, &self.job, rect, None, &mut TileCache::default()))
            }
            Work::Pass(pass) => {
                let mut cache = self.take_cache(item.tile);
                let r = render_tile(&self.world, &self.job, rect, Some(pass), &mut cache);
                self.put_cache(item.tile, cache);
                WorkOutput::Tile(r)
            }
            Work::Pilot => {
                let mut cache = self.take_cache(item.tile);
                let before = cache.traced();
                let mut stats = PathStats::default();
                let pixels = pilot_tile(&self.world, &self.job, &self.pilot, rect, &mut cache, &mut stats);
                let traced = cache.traced() - before;
                self.put_cache(item.tile, cache);
                WorkOutput::Pilot(PilotResult { tile: item.tile, pixels, traced, stats })
            }
        }
    }
}
