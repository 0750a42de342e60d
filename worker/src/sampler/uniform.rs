//! `uniform`: the first N paths of each pixel's scrambled progressive
//! (0,2)-sequence, stratified at every prefix of 4^j. The other samplers
//! that draw whole-pixel paths (variance's rounds excepted) share this
//! sequence, so a pixel's k-th path is the same whichever of them asks.

use super::trace_key;
use crate::job::JobSettings;
use crate::rng::SampleKey;
use crate::trace::{PathStats, World};

/// The per-pixel scramble of the progressive sequence, keyed by (seed, pixel).
#[inline]
fn pixel_scramble(job: &JobSettings, x: u32, y: u32) -> u64 {
    crate::rng::hash_words(&[job.seed, ((x as u64) << 32) | y as u64, 0x5c7a_3b1e])
}

/// Traces paths `from..to` of pixel (x, y)'s progressive sequence
/// (scrambled Sobol positions, keys (seed, pixel, 0, index)), in order.
pub fn for_each_progressive(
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

pub fn add(sum: &mut [f64; 3], c: [f32; 3]) {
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
    continued_sum([0.0; 3], world, job, (x, y), (from, to), stats)
}

/// `sum` (of the paths before `from`) plus paths `from..to`, added one by
/// one: a sum split anywhere and continued has the bits of one sum.
pub fn continued_sum(
    mut sum: [f64; 3],
    world: &World,
    job: &JobSettings,
    (x, y): (u32, u32),
    (from, to): (u32, u32),
    stats: &mut PathStats,
) -> [f64; 3] {
    for_each_progressive(world, job, (x, y), (from, to), stats, |c| add(&mut sum, c));
    sum
}

/// The uniform sampler for one pixel: the mean of its first `spp` paths.
pub fn uniform_pixel(world: &World, job: &JobSettings, spp: u32, x: u32, y: u32, stats: &mut PathStats) -> [f64; 3] {
    progressive_sum(world, job, x, y, 0, spp, stats).map(|c| c / spp as f64)
}
