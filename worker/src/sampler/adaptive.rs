//! `entropy-pilot`: entropy as the noise measure, allocated per pixel from a
//! pilot and pooled over neighbours, so that it is unbiased (beyond the
//! paper; see DESIGN §3 "Known behaviour").
//!
//! 1. Pilot: K = 16 samples per pixel (the first 16 of its sequence).
//! 2. Noise score from the pilot: s = √( Σ_i c̄_i² h_i / (c̄_i² + ε) ),
//!    ε = 0.01, c̄_i the pilot mean of channel i and h_i its entropy defect
//!    1 − H/log₂K. For small deviations h ≈ CV²/(2 ln K), so this is the
//!    relMSE-optimal n ∝ σ/√(r² + ε) with σ estimated from entropy.
//!    (`--score variance` uses s = √( Σ_i σ_i² / (c̄_i² + ε) ) instead.)
//! 3. Pooling: a pixel's score is the mean of s over its 8 neighbours (those
//!    inside the image). Its extra count then depends only on other pixels'
//!    samples, so the plain mean of all its samples is unbiased.
//! 4. Allocation: n_p = clip(λ·score_p, 0, cap) extra samples, rounded
//!    stochastically with a number keyed by the pixel (never by its own
//!    samples). λ is solved by the coordinator over every pixel's pooled
//!    score so that the image averages the requested spp exactly; being a
//!    sum over the whole image it depends on any one pixel by O(1/pixels).
//! 5. Estimate: the plain mean of all K + n_p samples of the sequence.

use super::cache::TileCache;
use super::uniform::{add, for_each_progressive, progressive_sum};
use crate::job::{JobSettings, Rect};
use crate::refine::criteria::entropy_defect;
use crate::rng::{hash_words, SampleRng};
use crate::trace::{PathStats, World};

/// K, the pilot's samples per pixel.
pub const PILOT_SAMPLES: u32 = 16;
/// ε in the score's denominator (the relMSE ε).
pub const SCORE_EPSILON: f64 = 0.01;
/// A pixel gets at most this many times the average extra budget.
pub const CAP_FACTOR: f64 = 16.0;

/// Which noise measure the score uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ScoreKind {
    Entropy,
    Variance,
    /// The spread between the means of the pilot's halves: the error the
    /// pixel's estimator itself makes, which under QMC is less than the
    /// sample variance says (stratification removes part of it).
    Spread,
}

impl ScoreKind {
    pub fn name(self) -> &'static str {
        match self {
            ScoreKind::Entropy => "entropy",
            ScoreKind::Variance => "variance",
            ScoreKind::Spread => "spread",
        }
    }
    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "entropy" => Ok(ScoreKind::Entropy),
            "variance" => Ok(ScoreKind::Variance),
            "spread" => Ok(ScoreKind::Spread),
            o => Err(format!("unknown --score {o:?}; choose variance, spread or entropy")),
        }
    }
}

/// The noise score s of one pixel's pilot samples (RGB).
pub fn noise_score(pilot: &[[f32; 3]], kind: ScoreKind) -> f64 {
    let n = pilot.len().max(1) as f64;
    let mut acc = 0.0;
    let (a, b) = pilot.split_at(pilot.len() / 2);
    let mean_of = |xs: &[[f32; 3]], c: usize| xs.iter().map(|p| p[c] as f64).sum::<f64>() / xs.len().max(1) as f64;
    for c in 0..3 {
        let xs: Vec<f32> = pilot.iter().map(|p| p[c]).collect();
        let mean = xs.iter().map(|&x| x as f64).sum::<f64>() / n;
        let m2 = mean * mean;
        acc += match kind {
            ScoreKind::Entropy => m2 * entropy_defect(&xs) / (m2 + SCORE_EPSILON),
            ScoreKind::Variance => {
                let var = xs.iter().map(|&x| (x as f64 - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
                var / (m2 + SCORE_EPSILON)
            }
            ScoreKind::Spread => spread_variance(mean_of(a, c), mean_of(b, c), n) / (m2 + SCORE_EPSILON),
        };
    }
    acc.max(0.0).sqrt()
}

/// The per-path variance that two sub-estimates of `n` paths in all (each
/// the mean of half of them) imply: their difference has variance 4σ²/n
/// when each path has variance σ², so σ² ≈ n·(a − b)²/4. Under QMC it is
/// the estimator's own error per path, which the sample variance
/// overstates wherever stratification works.
pub fn spread_variance(a: f64, b: f64, n: f64) -> f64 {
    n * (a - b).powi(2) / 4.0
}

/// Mean of the raw scores of (x, y)'s 8 neighbours inside a w × h image
/// (`raw` is row-major). 0 for a 1×1 image.
pub fn pooled_score(raw: &dyn Fn(u32, u32) -> f64, x: u32, y: u32, w: u32, h: u32) -> f64 {
    let mut sum = 0.0;
    let mut n = 0u32;
    for dy in -1i64..=1 {
        for dx in -1i64..=1 {
            let (nx, ny) = (x as i64 + dx, y as i64 + dy);
            if (dx, dy) == (0, 0) || nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                continue;
            }
            sum += raw(nx as u32, ny as u32);
            n += 1;
        }
    }
    if n == 0 {
        0.0
    } else {
        sum / n as f64
    }
}

/// The largest extra count a pixel may get for a target average of `spp`.
pub fn cap(spp: u32) -> f64 {
    CAP_FACTOR * spp as f64
}

/// n_p: λ·score clipped to [0, cap], rounded up with probability equal to
/// its fraction, by a number keyed by (seed, pixel) alone.
pub fn extra_samples(lambda: f64, score: f64, cap: f64, seed: u64, x: u32, y: u32) -> u32 {
    let e = (lambda * score).clamp(0.0, cap);
    if !e.is_finite() {
        return 0;
    }
    let base = e.floor();
    let u = SampleRng::from_hash(hash_words(&[seed, ((x as u64) << 32) | y as u64, 0xa110c])).next_f32() as f64;
    base as u32 + (u < e - base) as u32
}

/// λ such that Σ_p (K + n_p) over all pixels equals `target_spp`·P as
/// nearly as the integer counts allow (bisection on the exact total).
pub fn solve_lambda(scores: &[(f64, u32, u32)], target_spp: u32, seed: u64) -> f64 {
    let pixels = scores.len().max(1) as f64;
    let c = cap(target_spp);
    let want = (target_spp as f64 - PILOT_SAMPLES as f64).max(0.0) * pixels;
    let total = |l: f64| scores.iter().map(|&(s, x, y)| extra_samples(l, s, c, seed, x, y) as f64).sum::<f64>();
    if want <= 0.0 {
        return 0.0;
    }
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    let mut guard = 0;
    while total(hi) < want && guard < 200 {
        hi *= 2.0;
        guard += 1;
    }
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if total(mid) < want {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    // the closer of the two ends
    if (total(hi) - want).abs() <= (want - total(lo)).abs() {
        hi
    } else {
        lo
    }
}

/// Raw pilot scores of pixels just outside a tile (its halo), traced by the
/// tile's worker: the keyed RNG makes them identical to their own tile's.
pub type Halo = std::collections::HashMap<(u32, u32), f64>;

/// entropy-pilot's pilot of one pixel: the sum of its first K paths and
/// its raw noise score.
pub fn pilot_pixel(world: &World, job: &JobSettings, x: u32, y: u32, stats: &mut PathStats) -> ([f64; 3], f64) {
    let mut values = Vec::with_capacity(PILOT_SAMPLES as usize);
    for_each_progressive(world, job, (x, y), (0, PILOT_SAMPLES), stats, |c| values.push(c));
    let mut sum = [0.0f64; 3];
    values.iter().for_each(|&c| add(&mut sum, c));
    (sum, noise_score(&values, job.score))
}

/// Pixel (x, y)'s raw pilot score, from the cache (inside the tile) or the
/// halo (outside), tracing its pilot when neither has it.
fn raw_score(
    tile: &mut TileContext<'_>,
    cache: &mut TileCache,
    x: u32,
    y: u32,
    halo: &mut Halo,
    stats: &mut PathStats,
) -> f64 {
    let rect = tile.rect;
    let inside = x >= rect.x0 && y >= rect.y0 && x < rect.x0 + rect.width && y < rect.y0 + rect.height;
    if inside {
        let i = ((y - rect.y0) * rect.width + (x - rect.x0)) as usize;
        if let Some((_, s)) = cache.pilot[i] {
            return s;
        }
        let v = pilot_pixel(tile.world, tile.job, x, y, stats);
        cache.pilot[i] = Some(v);
        cache.ep_traced += PILOT_SAMPLES as u64;
        return v.1;
    }
    if let Some(&s) = halo.get(&(x, y)) {
        return s;
    }
    let (_, s) = pilot_pixel(tile.world, tile.job, x, y, stats);
    cache.ep_traced += PILOT_SAMPLES as u64;
    halo.insert((x, y), s);
    s
}

/// What every pixel of a tile shares.
pub struct TileContext<'a> {
    pub world: &'a World,
    pub job: &'a JobSettings,
    pub rect: Rect,
}

/// entropy-pilot's final estimate of tile pixel (px, py): its pilot plus
/// n_p more paths of its sequence, n_p from the neighbours' pooled score.
pub fn entropy_pilot_pixel(
    tile: &mut TileContext<'_>,
    cache: &mut TileCache,
    (px, py): (u32, u32),
    (spp, lambda): (u32, f64),
    halo: &mut Halo,
    stats: &mut PathStats,
) -> ([f64; 3], u32) {
    let (world, job, rect) = (tile.world, tile.job, tile.rect);
    let (x, y) = (rect.x0 + px, rect.y0 + py);
    // own pilot (cached by the pilot phase when this worker ran it)
    raw_score(tile, cache, x, y, halo, stats);
    let Some((pilot_sum, _)) = cache.pilot[(py * rect.width + px) as usize] else {
        unreachable!("raw_score fills the tile's own pilot entry")
    };
    let mut scores = std::collections::HashMap::new();
    for dy in -1i64..=1 {
        for dx in -1i64..=1 {
            let (nx, ny) = (x as i64 + dx, y as i64 + dy);
            if (dx, dy) != (0, 0) && nx >= 0 && ny >= 0 && nx < job.width as i64 && ny < job.height as i64 {
                let s = raw_score(tile, cache, nx as u32, ny as u32, halo, stats);
                scores.insert((nx as u32, ny as u32), s);
            }
        }
    }
    let pooled = pooled_score(&|a, b| scores.get(&(a, b)).copied().unwrap_or(0.0), x, y, job.width, job.height);
    let n = extra_samples(lambda, pooled, cap(spp), job.seed, x, y);
    let extra = progressive_sum(world, job, x, y, PILOT_SAMPLES, PILOT_SAMPLES + n, stats);
    cache.ep_traced += n as u64;
    let total = PILOT_SAMPLES + n;
    ([0, 1, 2].map(|c| (pilot_sum[c] + extra[c]) / total as f64), total)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn score_on_hand_computed_pilots() {
        // all zero: no noise
        assert_eq!(noise_score(&[[0.0; 3]; 16], ScoreKind::Entropy), 0.0);
        // constant: h = 0
        assert_eq!(noise_score(&[[0.7; 3]; 16], ScoreKind::Entropy), 0.0);
        // one hot sample of 16 in every channel: h = 1, c̄ = 1/16
        let mut p = [[0.0f32; 3]; 16];
        p[3] = [1.0; 3];
        let m2 = (1.0f64 / 16.0).powi(2);
        let want = (3.0 * m2 / (m2 + 0.01)).sqrt();
        assert!((noise_score(&p, ScoreKind::Entropy) - want).abs() < 1e-12);
        // variance control on the same pilot: σ² = (1/16)(15/16)·16/15 = 1/16
        let want_v = (3.0 * (1.0 / 16.0) / (m2 + 0.01)).sqrt();
        assert!((noise_score(&p, ScoreKind::Variance) - want_v).abs() < 1e-12);
        // spread: halves of means 1/8 and 0 (the hot sample is in the first):
        // σ² = 16·(1/8)²/4 = 1/16, the same as the variance here
        assert!((noise_score(&p, ScoreKind::Spread) - want_v).abs() < 1e-12);
        // a pilot whose halves agree has no spread, however its paths vary
        let mut alternating = [[0.0f32; 3]; 16];
        (0..16).step_by(2).for_each(|i| alternating[i] = [1.0; 3]);
        assert_eq!(noise_score(&alternating, ScoreKind::Spread), 0.0);
        assert!(noise_score(&alternating, ScoreKind::Variance) > 1.0);
    }

    #[test]
    fn pooling_uses_only_neighbours() {
        let raw = |x: u32, y: u32| if (x, y) == (1, 1) { 100.0 } else { 1.0 };
        // the centre's own score does not count
        assert_eq!(pooled_score(&raw, 1, 1, 3, 3), 1.0);
        // a corner sees 3 neighbours, one of them the hot centre
        assert!((pooled_score(&raw, 0, 0, 3, 3) - 34.0).abs() < 1e-12);
        assert_eq!(pooled_score(&raw, 0, 0, 1, 1), 0.0);
    }

    #[test]
    fn rounding_is_keyed_by_the_pixel_and_unbiased() {
        assert_eq!(extra_samples(2.0, 3.0, 100.0, 0, 1, 2), 6);
        assert_eq!(extra_samples(1.0, 1e9, 50.0, 0, 1, 2), 50);
        let mut sum = 0.0;
        for x in 0..10_000 {
            sum += extra_samples(0.25, 1.0, 100.0, 7, x, 3) as f64;
        }
        assert!((sum / 10_000.0 - 0.25).abs() < 0.02);
    }

    #[test]
    fn a_pixels_count_does_not_depend_on_its_own_samples() {
        // λ fixed; perturb pixel (2, 2)'s own pilot score wildly
        let (w, h, lambda) = (5u32, 5u32, 3.7);
        let base = |x: u32, y: u32| ((x * 31 + y * 17) % 11) as f64 / 7.0;
        let count = |raw: &dyn Fn(u32, u32) -> f64| extra_samples(lambda, pooled_score(raw, 2, 2, w, h), 1e6, 9, 2, 2);
        let before = count(&base);
        for hot in [0.0, 1e-9, 1e3, 1e12] {
            let perturbed = |x: u32, y: u32| if (x, y) == (2, 2) { hot } else { base(x, y) };
            assert_eq!(count(&perturbed), before);
        }
        // a neighbour's samples do move it
        let neighbour = |x: u32, y: u32| if (x, y) == (1, 2) { 1e3 } else { base(x, y) };
        assert_ne!(count(&neighbour), before);
    }

    #[test]
    fn lambda_hits_the_budget_exactly_on_average() {
        let scores: Vec<(f64, u32, u32)> =
            (0..4096u32).map(|i| (((i * 7919) % 97) as f64 / 10.0, i % 64, i / 64)).collect();
        for target in [16u32, 17, 60, 256] {
            let l = solve_lambda(&scores, target, 1);
            let total: f64 =
                scores.iter().map(|&(s, x, y)| 16.0 + extra_samples(l, s, cap(target), 1, x, y) as f64).sum();
            let mean = total / scores.len() as f64;
            assert!((mean - target as f64).abs() < 0.01, "target {target}: {mean}");
        }
    }
}
