//! Units of work a worker executes, and the renderer that executes them.
//!
//! A job is rendered as tiles. The uniform sampler needs one pass. The tree
//! samplers need a pilot (the pilot pixels inside each tile, refined fully)
//! and then one or more passes at a threshold δ chosen by the coordinator.
//! The renderer keeps each tile's trees between those steps, so a later pass
//! only traces the nodes the earlier ones did not build; a tile rendered on a
//! machine without that cache gives the same bits, at more cost.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use crate::job::{JobSettings, Rect};
use crate::refine::NodeSummary;
use crate::sampler::pilot::pilot_pixels;
use crate::sampler::{pilot_tile, pooled, render_tile, PassParams, TileCache, TileResult};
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
    /// adaptive: piloted tiles whose pixels may be traced ahead of the pass.
    ahead: Mutex<std::collections::VecDeque<(u32, Rect)>>,
    /// Whether a pass has started here: from then on, the tiles still
    /// waiting are mostly another machine's, and nothing is traced ahead.
    passing: AtomicBool,
}

impl Renderer {
    pub fn new(world: Arc<World>, job: JobSettings) -> Self {
        let pilot = pilot_pixels(job.width, job.height);
        Self {
            world,
            job,
            pilot,
            caches: Mutex::new(HashMap::new()),
            ahead: Mutex::new(std::collections::VecDeque::new()),
            passing: AtomicBool::new(false),
        }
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
        if let Ok(mut a) = self.ahead.lock() {
            a.clear();
        }
    }

    /// For an idle render thread while the coordinator allocates: traces
    /// `adaptive`'s likely pass ahead of it ([`pooled::trace_ahead`]) on
    /// the pilot tiles this renderer holds, until `stop` is set or nothing
    /// is left. Tiles take turns, each pixel a step at a time, so that a
    /// short wait spreads its paths over many pixels: a pixel's paths are
    /// used only where its pass wants at least as many, and then its sum
    /// is continued, so images do not change. A tile whose pass runs on
    /// another machine keeps its paths here unused and uncounted. Returns
    /// the paths it traced.
    pub fn trace_ahead(&self, stop: &AtomicBool) -> u64 {
        let most = pooled::ahead_paths(&self.job);
        let mut traced = 0u64;
        let stopped = || stop.load(Ordering::Relaxed) || self.passing.load(Ordering::Relaxed);
        while !stopped() {
            let Some((tile, rect)) = self.ahead.lock().ok().and_then(|mut a| a.pop_front()) else { break };
            let mut more = false;
            for local in 0..rect.pixels() {
                if stopped() {
                    if let Ok(mut a) = self.ahead.lock() {
                        a.push_front((tile, rect));
                    }
                    return traced;
                }
                let wanted = self.caches.lock().ok().and_then(|c| {
                    c.get(&tile).map(|c| {
                        let ahead = c.ahead.get(local).copied().flatten();
                        let open = c.ahead_open && c.pilot.get(local).is_some_and(Option::is_some);
                        (open && ahead.map_or(0, |a| a.1) < most).then_some(ahead)
                    })
                });
                let before = match wanted {
                    // the tile's pass has its cache (or had it): leave the tile
                    None => break,
                    Some(None) => continue,
                    Some(Some(before)) => before,
                };
                let (x, y) = (rect.x0 + local as u32 % rect.width, rect.y0 + local as u32 / rect.width);
                let mut stats = PathStats::default();
                let after = pooled::trace_ahead(&self.world, &self.job, (x, y), before, &mut stats);
                let paths = (after.1 - before.map_or(0, |a| a.1)) as u64;
                traced += paths;
                more |= after.1 < most;
                // kept only if the tile still waits for its pass and no one
                // else moved this pixel on meanwhile
                if let Some(cache) =
                    self.caches.lock().ok().as_mut().and_then(|c| c.get_mut(&tile)).filter(|c| c.ahead_open)
                {
                    if let Some(slot) = cache.ahead_slot(local).filter(|s| s.map(|a| a.1) == before.map(|a| a.1)) {
                        *slot = Some(after);
                        cache.ahead_traced += paths;
                        cache.ahead_stats.add(&stats);
                    }
                }
            }
            if more {
                if let Ok(mut a) = self.ahead.lock() {
                    a.push_back((tile, rect));
                }
            }
        }
        traced
    }

    pub fn run(&self, item: &WorkItem) -> WorkOutput {
        let rect = item.rect;
        match &item.work {
            Work::Uniform => {
                WorkOutput::Tile(render_tile(&self.world, &self.job, rect, None, &mut TileCache::default()))
            }
            Work::Pass(pass) => {
                self.passing.store(true, Ordering::Relaxed);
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
                let open = cache.ahead_open;
                self.put_cache(item.tile, cache);
                if open {
                    if let Ok(mut a) = self.ahead.lock() {
                        a.push_back((item.tile, rect));
                    }
                }
                WorkOutput::Pilot(PilotResult { tile: item.tile, pixels, traced, stats })
            }
        }
    }
}

/// Threads tracing ahead ([`Renderer::trace_ahead`]) at the lowest
/// priority the system has (Linux's `SCHED_IDLE`), so that they take only
/// cycles nothing else wants. Where that priority is not to be had they
/// trace at normal priority only if `anywhere` (a machine of its own);
/// beside the coordinator's allocation they would slow it (three times
/// over, measured) by more than their paths give back. Dropping it stops
/// them and waits for each to finish its pixel.
pub struct TracingAhead {
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

impl TracingAhead {
    pub fn start(renderer: &Arc<Renderer>, threads: usize, anywhere: bool) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let threads = (0..threads.max(1))
            .filter_map(|i| {
                let (r, stop) = (renderer.clone(), stop.clone());
                std::thread::Builder::new()
                    .name(format!("ahead-{i}"))
                    .spawn(move || {
                        if !idle_priority() && !anywhere {
                            tracing::debug!("no idle priority here: not tracing ahead beside the coordinator");
                            return;
                        }
                        let started = std::time::Instant::now();
                        let paths = r.trace_ahead(&stop);
                        if paths > 0 {
                            tracing::debug!(paths, seconds = started.elapsed().as_secs_f64(), "traced ahead");
                        }
                    })
                    .map_err(|e| tracing::warn!("cannot start a thread to trace ahead: {e}"))
                    .ok()
            })
            .collect();
        Self { stop, threads }
    }

    /// Stops the threads without waiting for them: each leaves at the end
    /// of its pixel (for an async caller that must not block).
    pub fn stop_soon(mut self) {
        self.stop.store(true, Ordering::Relaxed);
        self.threads.clear();
    }
}

impl Drop for TracingAhead {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            if t.join().is_err() {
                tracing::warn!("a thread tracing ahead panicked");
            }
        }
    }
}

/// This thread runs only when a core would otherwise idle.
fn idle_priority() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        let param = libc::sched_param { sched_priority: 0 };
        // SAFETY: pid 0 is the calling thread; `param` outlives the call
        unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) == 0 }
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        false
    }
}
