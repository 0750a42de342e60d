//! Renders one tile: for each pixel, its camera paths under the job's
//! sampler → a [`TileResult`] (radiance and sample counts). The seam between
//! rendering and everything around it: a tile in, pixels out.

use crate::integrator::{trace_path, PathSample, PathStats, World};
use crate::job::{JobSettings, Rect, SamplerKind};
use crate::refine::{PixelTree, PixelValue, SplitRule};
use crate::rng::{SampleKey, SampleRng};
use crate::variance::VariancePixel;

/// Pixels of one tile, row-major within the rectangle.
#[derive(Clone, Debug, PartialEq)]
pub struct TileResult {
    pub rect: Rect,
    /// Linear RGB per pixel.
    pub radiance: Vec<[f32; 3]>,
    /// Distinct camera paths that contribute to each pixel.
    pub samples: Vec<u32>,
    /// Paths traced for this result (≥ Σ samples when caches were rebuilt).
    pub traced: u64,
    pub stats: PathStats,
}

/// Traces the path named by `key` through pixel point (x + fx, y + fy).
#[inline]
fn trace_key(world: &World, job: &JobSettings, key: &SampleKey, fx: f64, fy: f64, stats: &mut PathStats) -> PathSample {
    let mut rng = SampleRng::new(key);
    rng.set_dimension(2);
    let ray = world.scene.camera.generate_ray(job.width, job.height, key.x as f64 + fx, key.y as f64 + fy);
    trace_path(world, &job.trace_settings(), ray, &mut rng, stats)
}

/// The jitter of sample `key` inside its cell: its dimensions 0 and 1.
#[inline]
fn jitter(key: &SampleKey) -> (f32, f32) {
    let mut rng = SampleRng::new(key);
    rng.next_2d()
}

/// The uniform sampler for one pixel: N paths, stratified k×k if N = k².
pub fn uniform_pixel(world: &World, job: &JobSettings, spp: u32, x: u32, y: u32, stats: &mut PathStats) -> [f64; 3] {
    let k = (spp as f64).sqrt().round() as u32;
    let stratified = k * k == spp;
    let mut sum = [0.0f64; 3];
    for s in 0..spp {
        let key = SampleKey { seed: job.seed, x, y, node: 0, stratum: s };
        let (u, v) = jitter(&key);
        let (fx, fy) = if stratified {
            (((s % k) as f64 + u as f64) / k as f64, ((s / k) as f64 + v as f64) / k as f64)
        } else {
            (u as f64, v as f64)
        };
        let p = trace_key(world, job, &key, fx, fy, stats);
        for (acc, c) in sum.iter_mut().zip(p.radiance) {
            *acc += c as f64;
        }
    }
    sum.map(|c| c / spp as f64)
}

/// Builds (or extends) one pixel's tree under `rule` and evaluates it.
pub fn tree_pixel(
    world: &World,
    job: &JobSettings,
    tree: &mut Option<PixelTree>,
    x: u32,
    y: u32,
    rule: SplitRule,
    stats: &mut PathStats,
) -> PixelValue {
    let key = |node, cell| SampleKey { seed: job.seed, x, y, node, stratum: cell };
    let mut jit = |node, cell| jitter(&key(node, cell));
    let mut trace = |r: &crate::refine::SampleRequest| trace_key(world, job, &key(r.node, r.cell), r.x, r.y, stats);
    let params = &job.tree;
    let t = tree.get_or_insert_with(|| PixelTree::new(params, &mut jit, &mut trace));
    t.evaluate(params, rule, &mut jit, &mut trace)
}

/// The variance sampler for one pixel at threshold τ (None: to max).
pub fn variance_pixel(
    world: &World,
    job: &JobSettings,
    cache: &mut Option<VariancePixel>,
    x: u32,
    y: u32,
    tau: Option<f64>,
    stats: &mut PathStats,
) -> ([f64; 3], u32) {
    let mut trace = |k: u32| {
        let key = SampleKey { seed: job.seed, x, y, node: 0, stratum: k };
        let (u, v) = jitter(&key);
        trace_key(world, job, &key, u as f64, v as f64, stats).radiance
    };
    cache.get_or_insert_with(VariancePixel::default).evaluate(&job.variance, tau, &mut trace)
}

/// Per-pixel state of one tile (trees, or variance rounds), kept between
/// rounds of the threshold search so that lowering it only traces new paths.
#[derive(Clone, Debug, Default)]
pub struct TileTrees {
    pub trees: Vec<Option<PixelTree>>,
    pub variance: Vec<Option<VariancePixel>>,
}

impl TileTrees {
    pub fn traced(&self) -> u64 {
        self.trees.iter().flatten().map(|t| t.traced()).sum::<u64>()
            + self.variance.iter().flatten().map(|v| v.traced()).sum::<u64>()
    }

    pub fn resize(&mut self, pixels: usize) {
        if self.trees.len() != pixels {
            self.trees = vec![None; pixels];
        }
        if self.variance.len() != pixels {
            self.variance = vec![None; pixels];
        }
    }
}

/// Renders a tile. Tree samplers need `rule` and use (and fill) `cache`.
pub fn render_tile(
    world: &World,
    job: &JobSettings,
    rect: Rect,
    rule: Option<SplitRule>,
    cache: &mut TileTrees,
) -> TileResult {
    let n = rect.pixels();
    let mut radiance = Vec::with_capacity(n);
    let mut samples = Vec::with_capacity(n);
    let mut stats = PathStats::default();
    let traced_before = cache.traced();
    let mut traced = 0;
    cache.resize(n);
    for py in 0..rect.height {
        for px in 0..rect.width {
            let (x, y) = (rect.x0 + px, rect.y0 + py);
            match (job.sampler, job.budget) {
                (SamplerKind::Uniform, crate::job::Budget::Spp(spp)) => {
                    let c = uniform_pixel(world, job, spp, x, y, &mut stats);
                    radiance.push(c.map(|v| v as f32));
                    samples.push(spp);
                    traced += spp as u64;
                }
                (SamplerKind::Uniform, crate::job::Budget::Threshold(_)) => {
                    unreachable!("JobSettings::validate refuses --threshold with uniform")
                }
                (SamplerKind::Variance, _) => {
                    let tau = match rule {
                        Some(SplitRule::Threshold { delta, .. }) => Some(delta),
                        _ => None,
                    };
                    let slot = &mut cache.variance[(py * rect.width + px) as usize];
                    let (c, count) = variance_pixel(world, job, slot, x, y, tau, &mut stats);
                    radiance.push(c.map(|v| v as f32));
                    samples.push(count);
                }
                (SamplerKind::Tree(_), _) => {
                    let rule = rule.unwrap_or(SplitRule::Full);
                    let slot = &mut cache.trees[(py * rect.width + px) as usize];
                    let v = tree_pixel(world, job, slot, x, y, rule, &mut stats);
                    radiance.push(v.colour.map(|c| c as f32));
                    samples.push(v.count);
                }
            }
        }
    }
    if job.sampler.is_adaptive() {
        traced = cache.traced() - traced_before;
    }
    TileResult { rect, radiance, samples, traced, stats }
}
