//! `adaptive`, the worker's side: the pilot (the first K paths of each
//! pixel's progressive sequence, summarised by halves) and the pass (the
//! next n_p paths, n_p from the coordinator's whole-image allocation in
//! [`super::allocation`]). The estimate is the plain mean of all K + n_p.

use super::allocation::{pilot_samples, Defects, PixelStats, Score};
use super::cache::TileCache;
use super::uniform::{add, continued_sum, for_each_progressive, progressive_sum};
use crate::job::JobSettings;
use crate::refine::criteria::entropy_defect;
use crate::sampler::adaptive::{spread_variance, ScoreKind};
use crate::trace::{PathStats, World};

/// Floats per pixel in a pilot result: means and variances of both halves,
/// the BVH tests per path, then (entropy score only) the entropy
/// defects of A, B and the whole, or (spread score only) the means of the
/// four quarters.
pub const STATS_VARIANCE: usize = 13;
pub const STATS_ENTROPY: usize = 22;
pub const STATS_SPREAD: usize = 25;
/// Where the BVH tests per path sit in a pilot result.
const WORK_AT: usize = 12;

/// The allocation's score for the job's `--score`.
pub fn score_of(job: &JobSettings) -> Score {
    match job.score {
        ScoreKind::Variance => Score::Variance,
        ScoreKind::Entropy => Score::Entropy,
        ScoreKind::Spread => Score::Spread,
    }
}

fn mean(xs: &[[f32; 3]]) -> [f64; 3] {
    let n = xs.len().max(1) as f64;
    // x / n for a power of two n (the halves of the usual budgets: 16, 64)
    // is exactly x · (1/n): the same bits for a multiplication instead of
    // a division per sample and channel
    let per = |x: f64| if xs.len().is_power_of_two() { x * (1.0 / n) } else { x / n };
    let mut m = [0.0f64; 3];
    for x in xs {
        for c in 0..3 {
            m[c] += per(x[c] as f64);
        }
    }
    m
}

fn mean_var(xs: &[[f32; 3]]) -> ([f32; 3], [f32; 3]) {
    let n = xs.len().max(1) as f64;
    let m = mean(xs);
    // the squared deviations summed, then divided once: a division per
    // sample and channel was most of the pilot's own cost (the f64 sum
    // differs from the sum of quotients in its last bits at most, which
    // rounding to f32 keeps from the result all but never)
    let mut ss = [0.0f64; 3];
    for x in xs {
        for c in 0..3 {
            ss[c] += (x[c] as f64 - m[c]).powi(2);
        }
    }
    (m.map(|c| c as f32), ss.map(|c| (c / (n - 1.0).max(1.0)) as f32))
}

fn defects(xs: &[[f32; 3]]) -> [f32; 3] {
    [0, 1, 2].map(|c| entropy_defect(&xs.iter().map(|x| x[c]).collect::<Vec<_>>()) as f32)
}

/// The pilot of pixel (x, y): the sum of its first K paths and their
/// statistics, packed for the wire.
pub fn pilot(world: &World, job: &JobSettings, x: u32, y: u32, stats: &mut PathStats) -> ([f64; 3], Vec<f32>) {
    let k = pilot_samples(job.spp());
    let mut values = Vec::with_capacity(k as usize);
    let before = stats.bvh.tests();
    for_each_progressive(world, job, (x, y), (0, k), stats, |c| values.push(c));
    let work = stats.bvh.tests().saturating_sub(before);
    let mut sum = [0.0f64; 3];
    values.iter().for_each(|&c| add(&mut sum, c));
    let (a, b) = values.split_at(values.len() / 2);
    let ((ma, va), (mb, vb)) = (mean_var(a), mean_var(b));
    let mut packed: Vec<f32> = [ma, va, mb, vb].iter().flatten().copied().collect();
    debug_assert_eq!(packed.len(), WORK_AT);
    packed.push((work as f64 / k.max(1) as f64) as f32);
    match score_of(job) {
        Score::Entropy => {
            packed.extend(defects(a));
            packed.extend(defects(b));
            packed.extend(defects(&values));
        }
        Score::Spread => {
            for half in [a, b] {
                let (q0, q1) = half.split_at(half.len() / 2);
                packed.extend(mean(q0).map(|c| c as f32));
                packed.extend(mean(q1).map(|c| c as f32));
            }
        }
        Score::Variance => {}
    }
    (sum, packed)
}

/// Reads packed pilot statistics of a K-path pilot back, with the entropy
/// defects (zeros for the scores other than entropy); None if malformed
/// (wrong length, non-finite, negative; the BVH tests per path are the
/// worker's own count, like its radiance: how many a ray may make depends
/// on a BVH the coordinator never builds). For the spread score the
/// halves' variances are the ones their quarters' means imply (the
/// samples' own are not kept).
pub fn unpack(v: &[f32], score: Score, k: u32) -> Option<(PixelStats, Defects)> {
    let want = match score {
        Score::Variance => STATS_VARIANCE,
        Score::Entropy => STATS_ENTROPY,
        Score::Spread => STATS_SPREAD,
    };
    if v.len() != want || !v.iter().all(|x| x.is_finite() && *x >= 0.0) {
        return None;
    }
    let t = |i: usize| [v[i], v[i + 1], v[i + 2]];
    let mut s = PixelStats { mean: [t(0), t(6)], var: [t(3), t(9)], work: v[WORK_AT] };
    let mut defects = [[0.0; 3]; 3];
    let extra = WORK_AT + 1;
    match score {
        Score::Entropy => defects = [t(extra), t(extra + 3), t(extra + 6)],
        Score::Spread => {
            let half = |i: usize| {
                let (q0, q1) = (t(extra + 6 * i), t(extra + 6 * i + 3));
                [0, 1, 2].map(|c| spread_variance(q0[c] as f64, q1[c] as f64, k as f64 / 2.0) as f32)
            };
            s.var = [half(0), half(1)];
        }
        Score::Variance => {}
    }
    Some((s, defects))
}

/// How many paths past the pilot a pixel is traced ahead of its pass at
/// most: N − K, the count every pixel gets when the allocation falls back
/// to uniform, and the mean count for any β.
pub fn ahead_paths(job: &JobSettings) -> u32 {
    job.spp().saturating_sub(pilot_samples(job.spp()))
}

/// [`ahead_paths`] in four steps: a step wasted (a pass that wants fewer)
/// is a quarter of a pixel's paths ahead, and a short wait still reaches
/// many pixels.
fn ahead_step(job: &JobSettings) -> u32 {
    ahead_paths(job).div_ceil(4)
}

/// Pixel (x, y)'s paths traced ahead of its pass, `ahead` (their sum and
/// how many after the pilot's K), one step further: the new sum and count.
pub fn trace_ahead(
    world: &World,
    job: &JobSettings,
    (x, y): (u32, u32),
    ahead: Option<([f64; 3], u32)>,
    stats: &mut PathStats,
) -> ([f64; 3], u32) {
    let k = pilot_samples(job.spp());
    let (sum, c) = ahead.unwrap_or(([0.0; 3], 0));
    let to = (c + ahead_step(job)).min(ahead_paths(job));
    (continued_sum(sum, world, job, (x, y), (k + c, k + to), stats), to)
}

/// The final estimate of pixel (x, y) (tile-local index `local`): its
/// pilot plus `extra` more paths of its sequence.
pub fn pixel(
    world: &World,
    job: &JobSettings,
    cache: &mut TileCache,
    (x, y): (u32, u32),
    local: usize,
    extra: u32,
    stats: &mut PathStats,
) -> ([f64; 3], u32) {
    let k = pilot_samples(job.spp());
    let pilot_sum = match cache.pilot[local] {
        Some((sum, _)) => sum,
        None => {
            // rendered elsewhere (another worker, after a fault): the keyed
            // sequence gives the same paths again
            let sum = progressive_sum(world, job, x, y, 0, k, stats);
            cache.pilot[local] = Some((sum, 0.0));
            cache.ep_traced += k as u64;
            sum
        }
    };
    let more = match cache.ahead.get_mut(local).and_then(Option::take) {
        // traced ahead and all wanted: only the rest is traced now
        Some((ahead, c)) if c <= extra => {
            cache.ep_traced += (extra - c) as u64;
            continued_sum(ahead, world, job, (x, y), (k + c, k + extra), stats)
        }
        // none traced ahead, or more than the pass wants (their sum cannot
        // be undone): from the pilot's end
        _ => {
            cache.ep_traced += extra as u64;
            progressive_sum(world, job, x, y, k, k + extra, stats)
        }
    };
    let total = k + extra;
    ([0, 1, 2].map(|c| (pilot_sum[c] + more[c]) / total as f64), total)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn halves_of_a_power_of_two_give_the_bits_of_dividing() {
        let mut r = crate::rng::SampleRng::from_hash(5);
        for len in [1usize, 2, 16, 17, 64] {
            let xs: Vec<[f32; 3]> = (0..len)
                .map(|_| [0, 1, 2].map(|c| r.next_f32() * [1e-30f32, 1.0, 3e30][c] * if c == 1 { 50.0 } else { 1.0 }))
                .collect();
            let n = len as f64;
            let mut m = [0.0f64; 3];
            xs.iter().for_each(|x| (0..3).for_each(|c| m[c] += x[c] as f64 / n));
            assert_eq!(mean_var(&xs).0, m.map(|c| c as f32), "{len} samples");
        }
    }

    #[test]
    fn packed_statistics_round_trip_and_bad_ones_are_refused() {
        let mut v: Vec<f32> = (0..STATS_VARIANCE).map(|i| i as f32 * 0.5).collect();
        v[12] = 2.5;
        let (s, _) = unpack(&v, Score::Variance, 16).expect("well formed");
        assert_eq!((s.mean[1], s.var[1], s.work), ([3.0, 3.5, 4.0], [4.5, 5.0, 5.5], 2.5));
        assert!(unpack(&v, Score::Entropy, 16).is_none(), "wrong length for the entropy score");
        for bad in [f32::NAN, -1.0, f32::INFINITY] {
            let mut w = v.clone();
            w[12] = bad;
            assert!(unpack(&w, Score::Variance, 16).is_none(), "{bad}");
        }
        let mut q: Vec<f32> = vec![0.5; STATS_SPREAD];
        q[24] = 2.0;
        // half B's quarters: means 0.5 and (0.5, 0.5, 2.0); K = 16, so 8
        // paths a half and σ² = 8·(a − b)²/4: 0, 0 and 4.5
        let (s, _) = unpack(&q, Score::Spread, 16).expect("well formed");
        assert_eq!((s.var[0], s.var[1], s.mean[1]), ([0.0; 3], [0.0, 0.0, 4.5], [0.5; 3]));
        assert!(unpack(&q, Score::Variance, 16).is_none() && unpack(&v, Score::Spread, 16).is_none(), "wrong lengths");
        let mut e: Vec<f32> = vec![0.25; STATS_ENTROPY];
        e[19] = 0.75;
        assert_eq!(unpack(&e, Score::Entropy, 16).map(|(_, d)| d[2]), Some([0.75, 0.25, 0.25]));
    }
}
