//! Renders one tile: for each pixel, its camera paths under the job's
//! sampler → a [`TileResult`] (radiance and sample counts). The seam between
//! rendering and everything around it: a tile in, pixels out.

use crate::allocate::{extra_samples, noise_score, pooled_score, PILOT_SAMPLES};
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

/// The per-pixel scramble of the progressive sequence, keyed by (seed, pixel).
#[inline]
fn pixel_scramble(job: &JobSettings, x: u32, y: u32) -> u64 {
    crate::rng::hash_words(&[job.seed, ((x as u64) << 32) | y as u64, 0x5c7a_3b1e])
}

/// Traces paths `from..to` of pixel (x, y)'s progressive sequence
/// (scrambled Sobol positions, keys (seed, pixel, 0, index)), in order.
fn for_each_progressive(
    world: &World,
    job: &JobSettings,
    (x, y): (u32, u32),
    (from, to): (u32, u32),
    stats: &mut PathStats,
    mut f: impl FnMut([f32; 3]),
) {
    let scramble = pixel_scramble(job, x, y);
    for s in from..to {
        let key = SampleKey { seed: job.seed, x, y, node: 0, stratum: s };
        let (fx, fy) = crate::sequence::sample_2d(s, scramble);
        f(trace_key(world, job, &key, fx as f64, fy as f64, stats).radiance);
    }
}

fn add(sum: &mut [f64; 3], c: [f32; 3]) {
    for (acc, v) in sum.iter_mut().zip(c) {
        *acc += v as f64;
    }
}

/// Sum of the radiance of paths `from..to` of pixel (x, y)'s sequence.
pub fn progressive_sum(
    world: &World,
    job: &JobSettings,
    x: u32,
    y: u32,
    from: u32,
    to: u32,
    stats: &mut PathStats,
) -> [f64; 3] {
    let mut sum = [0.0f64; 3];
    for_each_progressive(world, job, (x, y), (from, to), stats, |c| add(&mut sum, c));
    sum
}

/// The uniform sampler for one pixel: the first N paths of its progressive
/// sequence (stratified at every prefix of 4^j).
pub fn uniform_pixel(world: &World, job: &JobSettings, spp: u32, x: u32, y: u32, stats: &mut PathStats) -> [f64; 3] {
    progressive_sum(world, job, x, y, 0, spp, stats).map(|c| c / spp as f64)
}

/// entropy-pilot's pilot of one pixel: the sum of its first K paths and
/// its raw noise score.
pub fn pilot_pixel(world: &World, job: &JobSettings, x: u32, y: u32, stats: &mut PathStats) -> ([f64; 3], f64) {
    let mut values = Vec::with_capacity(PILOT_SAMPLES as usize);
    for_each_progressive(world, job, (x, y), (0, PILOT_SAMPLES), stats, |c| values.push(c));
    let mut sum = [0.0f64; 3];
    values.iter().for_each(|&c| add(&mut sum, c));
    (sum, noise_score(&values, job.score))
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
    let params = &job.tree_params();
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

/// Per-pixel state of one tile (trees, variance rounds or entropy-pilot
/// pilots), kept between
/// rounds of the threshold search so that lowering it only traces new paths.
#[derive(Clone, Debug, Default)]
pub struct TileCache {
    pub trees: Vec<Option<PixelTree>>,
    pub variance: Vec<Option<VariancePixel>>,
    /// entropy-pilot: each pixel's pilot sum and raw score.
    pub pilot: Vec<Option<([f64; 3], f64)>>,
    /// entropy-pilot: paths traced (pilot, halo around the tile, extra).
    pub ep_traced: u64,
}

impl TileCache {
    pub fn traced(&self) -> u64 {
        self.trees.iter().flatten().map(|t| t.traced()).sum::<u64>()
            + self.variance.iter().flatten().map(|v| v.traced()).sum::<u64>()
            + self.ep_traced
    }

    pub fn resize(&mut self, pixels: usize) {
        if self.trees.len() != pixels {
            self.trees = vec![None; pixels];
        }
        if self.variance.len() != pixels {
            self.variance = vec![None; pixels];
        }
        if self.pilot.len() != pixels {
            self.pilot = vec![None; pixels];
        }
    }
}

/// Renders a tile. Tree samplers need `rule` and use (and fill) `cache`.
pub fn render_tile(
    world: &World,
    job: &JobSettings,
    rect: Rect,
    rule: Option<SplitRule>,
    cache: &mut TileCache,
) -> TileResult {
    let n = rect.pixels();
    let mut radiance = Vec::with_capacity(n);
    let mut samples = Vec::with_capacity(n);
    let mut stats = PathStats::default();
    let traced_before = cache.traced();
    let mut traced = 0;
    cache.resize(n);
    // raw scores of pixels just outside the tile (entropy-pilot's halo)
    let mut halo: std::collections::HashMap<(u32, u32), f64> = std::collections::HashMap::new();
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
                (SamplerKind::EntropyPilot, crate::job::Budget::Spp(spp)) => {
                    let lambda = match rule {
                        Some(SplitRule::Threshold { delta, .. }) => delta,
                        _ => 0.0,
                    };
                    let (c, count) =
                        entropy_pilot_pixel(world, job, rect, cache, px, py, spp, lambda, &mut halo, &mut stats);
                    radiance.push(c.map(|v| v as f32));
                    samples.push(count);
                }
                (SamplerKind::EntropyPilot, crate::job::Budget::Threshold(_)) => {
                    unreachable!("JobSettings::validate refuses --threshold with entropy-pilot")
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

#[allow(clippy::too_many_arguments)]
/// The tile pixel (px, py)'s raw pilot score, from the cache (its own) or
/// the halo map (neighbours outside the tile, traced here: the keyed RNG
/// makes them identical to their own tile's pilot).
fn raw_score(
    world: &World,
    job: &JobSettings,
    rect: Rect,
    cache: &mut TileCache,
    x: u32,
    y: u32,
    halo: &mut std::collections::HashMap<(u32, u32), f64>,
    stats: &mut PathStats,
) -> f64 {
    let inside = x >= rect.x0 && y >= rect.y0 && x < rect.x0 + rect.width && y < rect.y0 + rect.height;
    if inside {
        let i = ((y - rect.y0) * rect.width + (x - rect.x0)) as usize;
        if let Some((_, s)) = cache.pilot[i] {
            return s;
        }
        let v = pilot_pixel(world, job, x, y, stats);
        cache.pilot[i] = Some(v);
        cache.ep_traced += PILOT_SAMPLES as u64;
        return v.1;
    }
    if let Some(&s) = halo.get(&(x, y)) {
        return s;
    }
    let (_, s) = pilot_pixel(world, job, x, y, stats);
    cache.ep_traced += PILOT_SAMPLES as u64;
    halo.insert((x, y), s);
    s
}

/// entropy-pilot's final estimate of tile pixel (px, py): its pilot plus
/// n_p more paths of its sequence, n_p from the neighbours' pooled score.
#[allow(clippy::too_many_arguments)]
fn entropy_pilot_pixel(
    world: &World,
    job: &JobSettings,
    rect: Rect,
    cache: &mut TileCache,
    px: u32,
    py: u32,
    spp: u32,
    lambda: f64,
    halo: &mut std::collections::HashMap<(u32, u32), f64>,
    stats: &mut PathStats,
) -> ([f64; 3], u32) {
    let (x, y) = (rect.x0 + px, rect.y0 + py);
    // own pilot (cached by the pilot phase when this worker ran it)
    raw_score(world, job, rect, cache, x, y, halo, stats);
    let Some((pilot_sum, _)) = cache.pilot[(py * rect.width + px) as usize] else {
        unreachable!("raw_score fills the tile's own pilot entry")
    };
    let mut scores = std::collections::HashMap::new();
    for dy in -1i64..=1 {
        for dx in -1i64..=1 {
            let (nx, ny) = (x as i64 + dx, y as i64 + dy);
            if (dx, dy) != (0, 0) && nx >= 0 && ny >= 0 && nx < job.width as i64 && ny < job.height as i64 {
                let s = raw_score(world, job, rect, cache, nx as u32, ny as u32, halo, stats);
                scores.insert((nx as u32, ny as u32), s);
            }
        }
    }
    let pooled = pooled_score(&|a, b| scores.get(&(a, b)).copied().unwrap_or(0.0), x, y, job.width, job.height);
    let n = extra_samples(lambda, pooled, crate::allocate::cap(spp), job.seed, x, y);
    let extra = progressive_sum(world, job, x, y, PILOT_SAMPLES, PILOT_SAMPLES + n, stats);
    cache.ep_traced += n as u64;
    let total = PILOT_SAMPLES + n;
    ([0, 1, 2].map(|c| (pilot_sum[c] + extra[c]) / total as f64), total)
}
