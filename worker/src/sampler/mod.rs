//! The samplers: how a job's camera paths are spread over a tile's pixels.
//!
//! One enum, [`SamplerKind`], names them; every per-sampler decision is a
//! `match` on it in this file, and each sampler's pixel code lives in its own
//! module:
//!
//! | sampler | module | phases |
//! | --- | --- | --- |
//! | `uniform` | [`uniform`] | one pass |
//! | `entropy`, `binary-entropy`, `classic` (the paper) | [`tree`] over [`crate::refine`] | pilot, then passes at δ |
//! | `variance` | [`variance`] | pilot, then passes at τ |
//! | `adaptive` (the default) | [`pooled`], [`allocation`] | pilot, whole-image allocation, one pass |
//! | `entropy-pilot` | [`adaptive`] | pilot, then one pass at λ |
//!
//! The pilot pixels of the tree and variance samplers are in [`pilot`];
//! [`cache`] keeps a tile's per-pixel state between phases.

pub mod adaptive;
pub mod allocation;
pub mod cache;
pub mod pilot;
pub mod pooled;
mod shrinkage;
pub mod tree;
pub mod uniform;
pub mod variance;
mod water_filling;

pub use cache::TileCache;

use crate::dimensions::PathDims;
use crate::job::{JobSettings, Rect};
use crate::refine::{Criterion, ImageMeans, SplitRule};
use crate::rng::{SampleKey, SampleRng};
use crate::trace::{simd, trace_path, PathSample, PathStats, World};
use crate::work::PilotPixel;

/// Which sampler distributes the camera paths over the image.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SamplerKind {
    /// N paths per pixel from the pixel's progressive sequence.
    Uniform,
    /// The paper's quadtree with the given homogeneity measure.
    Tree(Criterion),
    /// Rounds of paths per pixel until |I − A|₁/√I is below a threshold.
    Variance,
    /// Entropy-scored pilot, neighbour-pooled allocation (unbiased).
    EntropyPilot,
    /// The default: a K-path pilot, a whole-image allocation from pooled
    /// neighbour noise with a cross-validated fallback to uniform.
    Adaptive,
}

/// Every sampler name, in the order the CLI lists them.
pub const SAMPLER_NAMES: [&str; 7] =
    ["adaptive", "uniform", "entropy", "binary-entropy", "classic", "variance", "entropy-pilot"];

impl SamplerKind {
    pub fn name(self) -> &'static str {
        match self {
            SamplerKind::Uniform => "uniform",
            SamplerKind::Tree(c) => c.name(),
            SamplerKind::Variance => "variance",
            SamplerKind::EntropyPilot => "entropy-pilot",
            SamplerKind::Adaptive => "adaptive",
        }
    }

    pub fn parse(s: &str) -> Result<Self, String> {
        Ok(match s {
            "uniform" => SamplerKind::Uniform,
            "entropy" => SamplerKind::Tree(Criterion::Entropy),
            "binary-entropy" => SamplerKind::Tree(Criterion::BinaryEntropy),
            "classic" => SamplerKind::Tree(Criterion::Classic),
            "variance" => SamplerKind::Variance,
            "entropy-pilot" => SamplerKind::EntropyPilot,
            "adaptive" => SamplerKind::Adaptive,
            other => return Err(format!("unknown sampler {other:?}; choose one of {}", SAMPLER_NAMES.join(", "))),
        })
    }

    /// Adaptive samplers need a pilot phase before their passes.
    pub fn is_adaptive(self) -> bool {
        !matches!(self, SamplerKind::Uniform)
    }

    /// The symbol of the value a budget chooses for this sampler.
    pub fn budget_symbol(self) -> &'static str {
        match self {
            SamplerKind::EntropyPilot | SamplerKind::Adaptive => "λ",
            SamplerKind::Variance => "τ",
            _ => "δ",
        }
    }

    /// The parameters of a pass of this sampler at the budget's chosen value
    /// `value` (δ, τ or λ); None for uniform, which has no passes to tune,
    /// and for adaptive, whose passes carry a whole-image allocation.
    pub fn pass(self, value: f64, means: ImageMeans) -> Option<PassParams> {
        match self {
            SamplerKind::Uniform | SamplerKind::Adaptive => None,
            SamplerKind::Tree(_) => Some(PassParams::Tree { delta: value, means }),
            SamplerKind::Variance => Some(PassParams::Variance { tau: value }),
            SamplerKind::EntropyPilot => Some(PassParams::Adaptive { lambda: value }),
        }
    }
}

/// What a pass of an adaptive sampler needs besides the job.
#[derive(Clone, Debug, PartialEq)]
pub enum PassParams {
    /// The paper's trees: split while C > δ under the image means.
    Tree { delta: f64, means: ImageMeans },
    /// The variance sampler: stop a pixel once its error ≤ τ.
    Variance { tau: f64 },
    /// entropy-pilot: a pixel's extra paths are λ × its pooled score.
    Adaptive { lambda: f64 },
    /// adaptive: every pixel's extra paths, row-major over the tile, from
    /// the coordinator's whole-image allocation (λ and β for the record).
    Allocated { lambda: f64, beta: f64, extra: std::sync::Arc<Vec<u32>> },
}

impl PassParams {
    /// The value the budget chose (δ, τ or λ), for reports and the wire.
    pub fn value(&self) -> f64 {
        match self {
            PassParams::Tree { delta, .. } => *delta,
            PassParams::Variance { tau } => *tau,
            PassParams::Adaptive { lambda } => *lambda,
            PassParams::Allocated { lambda, .. } => *lambda,
        }
    }

    pub fn means(&self) -> ImageMeans {
        match self {
            PassParams::Tree { means, .. } => *means,
            _ => ImageMeans::default(),
        }
    }
}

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

/// Traces the path named by `key` through pixel point (x + fx, y + fy),
/// with the copy of the path loop this CPU runs best ([`simd`]: the same
/// bits either way).
#[inline]
pub(crate) fn trace_key(
    world: &World,
    job: &JobSettings,
    key: &SampleKey,
    fx: f64,
    fy: f64,
    stats: &mut PathStats,
) -> PathSample {
    #[cfg(target_arch = "x86_64")]
    if simd::avx2() {
        // SAFETY: the CPU has AVX2 (`simd::avx2` detected it)
        return unsafe { trace_key_avx2(world, job, key, fx, fy, stats) };
    }
    trace_key_portable(world, job, key, fx, fy, stats)
}

/// The path loop compiled for the x86-64 baseline (or the target's own).
#[inline(never)]
fn trace_key_portable(
    world: &World,
    job: &JobSettings,
    key: &SampleKey,
    fx: f64,
    fy: f64,
    stats: &mut PathStats,
) -> PathSample {
    trace_key_body(world, job, key, fx, fy, stats)
}

/// The path loop compiled with AVX2 (no FMA: the same bits as portable).
///
/// # Safety
/// The CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,bmi1,bmi2,lzcnt,popcnt")]
#[inline(never)]
unsafe fn trace_key_avx2(
    world: &World,
    job: &JobSettings,
    key: &SampleKey,
    fx: f64,
    fy: f64,
    stats: &mut PathStats,
) -> PathSample {
    trace_key_body(world, job, key, fx, fy, stats)
}

#[inline(always)]
fn trace_key_body(
    world: &World,
    job: &JobSettings,
    key: &SampleKey,
    fx: f64,
    fy: f64,
    stats: &mut PathStats,
) -> PathSample {
    let mut dims = PathDims::new(key, job.sequence);
    let ray = world.camera.generate_ray(job.width, job.height, key.x as f64 + fx, key.y as f64 + fy);
    trace_path(world, &job.trace_settings(), ray, &mut dims, stats)
}

/// The jitter of sample `key` inside its cell: its dimensions 0 and 1.
#[inline]
pub(crate) fn jitter(key: &SampleKey) -> (f32, f32) {
    let mut rng = SampleRng::new(key);
    rng.next_2d()
}

/// Renders a tile: the one pass of uniform, or a pass of an adaptive
/// sampler (`pass` None refines the trees fully and runs variance to max).
pub fn render_tile(
    world: &World,
    job: &JobSettings,
    rect: Rect,
    pass: Option<&PassParams>,
    cache: &mut TileCache,
) -> TileResult {
    let n = rect.pixels();
    let mut radiance = Vec::with_capacity(n);
    let mut samples = Vec::with_capacity(n);
    let mut stats = PathStats::default();
    let traced_before = cache.traced();
    cache.resize(n, job.sampler);
    let mut tile = adaptive::TileContext { world, job, rect };
    let mut halo = adaptive::Halo::new();
    let spp = job.spp();
    for py in 0..rect.height {
        for px in 0..rect.width {
            let (x, y) = (rect.x0 + px, rect.y0 + py);
            let local = (py * rect.width + px) as usize;
            let (c, count) = match (job.sampler, pass) {
                (SamplerKind::Uniform, _) => (uniform::uniform_pixel(world, job, spp, x, y, &mut stats), spp),
                (SamplerKind::Adaptive, p) => {
                    let extra = match p {
                        Some(PassParams::Allocated { extra, .. }) => extra.get(local).copied().unwrap_or(0),
                        _ => 0,
                    };
                    pooled::pixel(world, job, cache, (x, y), local, extra, &mut stats)
                }
                (SamplerKind::EntropyPilot, p) => {
                    let lambda = match p {
                        Some(PassParams::Adaptive { lambda }) => *lambda,
                        _ => 0.0,
                    };
                    adaptive::entropy_pilot_pixel(&mut tile, cache, (px, py), (spp, lambda), &mut halo, &mut stats)
                }
                (SamplerKind::Variance, p) => {
                    let tau = match p {
                        Some(PassParams::Variance { tau }) => Some(*tau),
                        _ => None,
                    };
                    variance::variance_pixel(world, job, &mut cache.variance[local], x, y, tau, &mut stats)
                }
                (SamplerKind::Tree(_), p) => {
                    let rule = match p {
                        Some(PassParams::Tree { delta, means }) => {
                            SplitRule::Threshold { delta: *delta, means: *means }
                        }
                        _ => SplitRule::Full,
                    };
                    let v = tree::tree_pixel(world, job, &mut cache.trees[local], x, y, rule, &mut stats);
                    (v.colour, v.count)
                }
            };
            radiance.push(c.map(|v| v as f32));
            samples.push(count);
        }
    }
    let mut traced = if job.sampler.is_adaptive() { cache.traced() - traced_before } else { spp as u64 * n as u64 };
    if pass.is_some() {
        // the paths traced ahead are this pass's work, used or not
        cache.ahead_open = false;
        traced += std::mem::take(&mut cache.ahead_traced);
        stats.add(&std::mem::take(&mut cache.ahead_stats));
    }
    TileResult { rect, radiance, samples, traced, stats }
}

/// The pilot phase of one tile: each of its pilot pixels (see
/// [`pilot::tile_pilot_pixels`]) rendered the way the sampler's budget
/// search needs, with its state kept in `cache` for the passes.
pub fn pilot_tile(
    world: &World,
    job: &JobSettings,
    pilot_set: &[(u32, u32)],
    rect: Rect,
    cache: &mut TileCache,
    stats: &mut PathStats,
) -> Vec<PilotPixel> {
    cache.resize(rect.pixels(), job.sampler);
    let wanted = pilot::tile_pilot_pixels(job, pilot_set, rect);
    // sized once: grown by doubling, a tile's records were copied and
    // their pages faulted in again at every step
    let mut pixels = Vec::with_capacity(wanted.len());
    for (x, y) in wanted {
        let local = ((y - rect.y0) * rect.width + (x - rect.x0)) as usize;
        let none = PilotPixel::empty(x, y);
        let px = match job.sampler {
            SamplerKind::Adaptive => {
                let (sum, st) = pooled::pilot(world, job, x, y, stats);
                cache.pilot[local] = Some((sum, 0.0));
                cache.ahead_open = pooled::ahead_paths(job) > 0;
                let k = allocation::pilot_samples(job.spp());
                cache.ep_traced += k as u64;
                // the colour stays zero: the estimate is the mean of all
                // the pixel's paths, summed here, and the pilot sends only
                // its statistics (packed on the wire)
                PilotPixel { count: k, stats: st, ..none }
            }
            SamplerKind::EntropyPilot => {
                let (sum, score) = adaptive::pilot_pixel(world, job, x, y, stats);
                cache.pilot[local] = Some((sum, score));
                cache.ep_traced += adaptive::PILOT_SAMPLES as u64;
                let colour = sum.map(|c| c / adaptive::PILOT_SAMPLES as f64);
                PilotPixel { colour, count: adaptive::PILOT_SAMPLES, score, ..none }
            }
            SamplerKind::Variance => {
                let slot = &mut cache.variance[local];
                let (colour, count) = variance::variance_pixel(world, job, slot, x, y, None, stats);
                let steps = slot.as_ref().map(|v| v.steps()).unwrap_or_default();
                PilotPixel { colour, count, steps, ..none }
            }
            SamplerKind::Tree(_) | SamplerKind::Uniform => {
                let slot = &mut cache.trees[local];
                let v = tree::tree_pixel(world, job, slot, x, y, SplitRule::Full, stats);
                let nodes = slot.as_ref().map(|t| t.summary()).unwrap_or_default();
                PilotPixel { colour: v.colour, g: v.g, count: v.count, nodes, ..none }
            }
        };
        pixels.push(px);
    }
    pixels
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{load_with, CameraChoice, LoadOptions};
    use std::path::Path;

    /// The AVX2 copy of the path loop gives the portable copy's bits, path
    /// by path, on the shipped scenes (every material, textures, glass,
    /// punctual lights): the determinism rule holds on any x86-64 CPU. On a
    /// CPU without AVX2 there is only one copy to run, and nothing to check.
    /// The functions the loop calls out of line pick their own copy by the
    /// CPU, so here both loops run their AVX2 copies; `tests/tests/simd.rs`
    /// compares whole processes with the portable copy forced.
    #[test]
    fn the_avx2_path_loop_gives_the_portable_bits() {
        if !simd::detected() {
            eprintln!("no AVX2 on this CPU: only the portable path loop exists here");
            return;
        }
        for name in ["cornell-box", "cornell-mirror", "glass", "materials", "textured", "features"] {
            let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../scenes/{name}.gltf"));
            let bytes = std::fs::read(&path).unwrap();
            let opts = LoadOptions { camera: CameraChoice::First, aspect: (16, 16), ..LoadOptions::default() };
            let world = World::new(load_with(&bytes, path.parent(), &path, &opts).unwrap());
            for sequence in [crate::dimensions::Sequence::Qmc, crate::dimensions::Sequence::Random] {
                let job = JobSettings { width: 16, height: 16, max_depth: -1, sequence, ..Default::default() };
                let (mut a, mut b) = (PathStats::default(), PathStats::default());
                for p in 0..256u32 {
                    for stratum in 0..4 {
                        let key = SampleKey { seed: 11, x: p % 16, y: p / 16, node: 0, stratum };
                        let (fx, fy) = jitter(&key);
                        let portable = trace_key_portable(&world, &job, &key, fx as f64, fy as f64, &mut a);
                        // SAFETY: the CPU has AVX2 (checked above)
                        let wide = unsafe { trace_key_avx2(&world, &job, &key, fx as f64, fy as f64, &mut b) };
                        let bits = |s: &PathSample| (s.radiance.map(f32::to_bits), s.g.to_bits(), s.depth.to_bits());
                        assert_eq!(bits(&portable), bits(&wide), "{name} {sequence:?} pixel {p} stratum {stratum}");
                    }
                }
                assert_eq!(a, b, "{name}: the two copies traced different rays");
                assert!(a.closest_rays > 1024, "{name}: {a:?}");
            }
        }
    }
}
