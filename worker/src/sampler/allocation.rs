//! The `adaptive` sampler's whole-image allocation (DESIGN §3 "Adaptive
//! allocation"): from every pixel's pilot statistics to every pixel's
//! number of extra paths. Pure functions, run by the coordinator between
//! the pilot and the pass.
//!
//! 1. Noise of a pixel: v = Σ_c var_c / (mean_c² + ε) (or the entropy form).
//! 2. Pooled score s_p = √(Σ_{q≠p} g(q−p)·v_q / Σ_{q≠p} g(q−p)), a Gaussian
//!    of σ = 4 px over |dx|, |dy| ≤ 10, the pixel itself excluded: its count
//!    never depends on its own samples, so the plain mean stays unbiased.
//! 3. Shrinkage β ∈ {0, 0.1, …, 1} by 2-fold cross-validation on the pilot's
//!    halves (`shrinkage.rs`): scores from one half predict the other
//!    half's relMSE; a score that carries no information picks β = 0, i.e.
//!    uniform.
//! 4. Water filling (`water_filling.rs`):
//!    e_p = clip(λ·((1 − β)·mean(w) + β·w_p) − K, 0, cap), λ for the
//!    budget, then stochastic rounding keyed by the pixel alone.
//!
//! Beyond DESIGN §3, an option (`--rounding nets`; the default is whole
//! paths, DESIGN's rule, because five held-out rooms measured it worse:
//! BENCHMARKS.md §21) rounds to complete nets ([`Rounding::Nets`]: the
//! pixel's total to K or a power of two above it, still stochastic, still
//! keyed by the pixel alone), because between two powers of two QMC's
//! error can hardly fall; λ is solved on those counts and the last step's
//! difference is made up path by path, so the budget stays exact.
//!
//! Beyond DESIGN §3, an option (`--path-cost work`; the default is
//! `equal`, DESIGN's rule, because the suite measured no net gain at equal
//! time: BENCHMARKS.md §15), for equal *time* rather than equal paths: w_p =
//! s_p / √c_p, c_p the pooled cost of a path around p (same window, p
//! excluded). Minimising Σ v_p / n_p for a fixed Σ c_p·n_p gives n_p ∝
//! √(v_p / c_p), so a path goes where it buys the most error per unit of
//! work, not per path; the cross-validation scores each β by its
//! predicted relMSE × predicted work, so β = 0 (uniform) wins unless the
//! score pays for its paths' cost. A path's cost is its BVH tests (wide
//! nodes and triangle groups, over its closest-hit and shadow rays: what
//! the walks did, counted, so the same on every machine) plus
//! [`PATH_SETUP_COST`]. Session 15 measured that on ten scenes against the
//! shaded vertices it replaced (BENCHMARKS.md §22): adaptive's time over
//! uniform's predicted within 4 % on average (worst 11 %) against 6 %
//! (worst 16 %), the vertices missing most where rays cross many boxes.
//! `PathCost::Equal` is DESIGN's rule exactly (every path costs the same). `PathCost::Gate` keeps `Equal`'s weights
//! (w = s) and takes only the judgement: β by predicted relMSE × predicted
//! work, so where the noisy pixels are the expensive ones the score keeps
//! only the β whose gain pays for its paths' time.

use rayon::prelude::*;

use super::adaptive::spread_variance;
use super::shrinkage::{choose_beta, Choice};
pub use super::water_filling::Rounding;
use super::water_filling::{count, extra, settle, solve_continuous, solve_integer, Blend};
use crate::rng::{hash_words, SampleRng};

/// ε of the relative error (the relMSE ε).
pub const EPSILON: f64 = 0.01;
/// σ of the pooling Gaussian, in pixels.
pub const SIGMA: f64 = 4.0;
/// The pooling window's half-width, in pixels.
pub const RADIUS: usize = 10;
/// A pixel gets at most this many times the average budget as extra paths.
pub const CAP_FACTOR: u32 = 16;
/// The shrinkage grid: β = i / BETA_STEPS.
pub const BETA_STEPS: u32 = 10;

/// K, the pilot's paths per pixel for a target average of `spp`: half the
/// budget (at least 16), even so that it splits into two equal halves.
pub fn pilot_samples(spp: u32) -> u32 {
    ((spp / 2) & !1).max(16)
}

/// The most extra paths one pixel may get.
pub fn cap(spp: u32) -> u32 {
    CAP_FACTOR.saturating_mul(spp)
}

/// Which noise measure scores a pixel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Score {
    /// Σ_c var_c / (mean_c² + ε): the relMSE-optimal measure.
    Variance,
    /// Σ_c mean_c²·h_c / (mean_c² + ε), h the entropy defect of the samples.
    Entropy,
    /// [`Score::Variance`] with the variance the spread between the means
    /// of two halves implies (`adaptive::spread_variance`): the estimator's
    /// own error, which QMC makes smaller than the samples' variance.
    Spread,
}

/// A path's work apart from its BVH walks (its camera ray, its numbers,
/// its shading), in BVH tests: one, so that a path that tests nothing (an
/// empty scene) still costs something. Not a fitted weight: 0, 1 and 2
/// predict the ten scenes of BENCHMARKS.md §22 equally well (mean error
/// 4.1–4.6 %); the shading a vertex costs comes with the two walks every
/// vertex starts (its shadow ray, the next segment).
pub const PATH_SETUP_COST: f64 = 1.0;

/// What the allocation takes a path's cost to be.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum PathCost {
    /// Its BVH tests plus [`PATH_SETUP_COST`], as the pilot counted them
    /// around the pixel, both in where paths go (n ∝ √(v/c)) and in how β
    /// is judged: the best error for the time, if the costs are right.
    Work,
    /// The same for every path: the best error for the paths (DESIGN §3).
    Equal,
    /// Paths go where `Equal` sends them, but β is judged as `Work`
    /// judges it, by predicted relMSE × predicted work: the score keeps
    /// its β only as far as its gain pays for the time its paths take.
    Gate,
}

impl PathCost {
    pub fn name(self) -> &'static str {
        match self {
            PathCost::Work => "work",
            PathCost::Equal => "equal",
            PathCost::Gate => "gate",
        }
    }
    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "work" => Ok(PathCost::Work),
            "vertices" => {
                Err("--path-cost vertices is now `work`: a path is priced by its BVH tests, not its shaded vertices"
                    .into())
            }
            "equal" => Ok(PathCost::Equal),
            "gate" => Ok(PathCost::Gate),
            o => Err(format!("unknown --path-cost {o:?}; choose equal, gate or work")),
        }
    }
    /// Whether the costs weight where paths go.
    pub(super) fn shapes(self) -> bool {
        self == PathCost::Work
    }
    /// Whether the cross-validation judges β by error × work.
    pub(super) fn judges(self) -> bool {
        self != PathCost::Equal
    }
}

/// The entropy defects of one pixel's pilot halves A, B and of the whole
/// (per channel), kept beside its [`PixelStats`] for the entropy score
/// alone: the other scores need 52 bytes a pixel, not 88.
pub type Defects = [[f32; 3]; 3];

/// A pixel's defects for half `i` (2: the whole pilot); none (zeros)
/// where the score keeps none.
#[inline]
pub(super) fn defect(defects: &[Defects], p: usize, i: usize) -> [f32; 3] {
    defects.get(p).map_or([0.0; 3], |d| d[i])
}

/// One pixel's pilot, by halves A (paths 0…K/2) and B (K/2…K).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PixelStats {
    pub mean: [[f32; 3]; 2],
    /// Per-path variances of each half as the score measures them: the
    /// sample variance (n − 1), or for [`Score::Spread`] the variance the
    /// spread between the means of the half's two quarters implies.
    pub var: [[f32; 3]; 2],
    /// BVH tests (wide nodes and triangle groups, all rays) per pilot path.
    pub work: f32,
}

impl PixelStats {
    /// Mean of the whole pilot: the first half of [`Self::whole`].
    pub(super) fn whole_mean(&self) -> [f64; 3] {
        [0, 1, 2].map(|c| 0.5 * (self.mean[0][c] as f64 + self.mean[1][c] as f64))
    }

    /// Mean and per-path variance of the whole pilot of K paths as `score`
    /// measures the variance.
    pub(super) fn whole_for(&self, score: Score, k: f64) -> ([f64; 3], [f64; 3]) {
        match score {
            Score::Spread => {
                let spread = |c: usize| spread_variance(self.mean[0][c] as f64, self.mean[1][c] as f64, k);
                (self.whole_mean(), [0, 1, 2].map(spread))
            }
            Score::Variance | Score::Entropy => self.whole(k / 2.0),
        }
    }

    /// Mean and variance of the whole pilot (halves of n = K/2 paths each).
    pub(super) fn whole(&self, n: f64) -> ([f64; 3], [f64; 3]) {
        let mean = self.whole_mean();
        let mut var = [0.0; 3];
        for c in 0..3 {
            let (ma, mb, m) = (self.mean[0][c] as f64, self.mean[1][c] as f64, mean[c]);
            let ss =
                (n - 1.0) * (self.var[0][c] as f64 + self.var[1][c] as f64) + n * ((ma - m).powi(2) + (mb - m).powi(2));
            var[c] = ss / (2.0 * n - 1.0);
        }
        (mean, var)
    }
}

/// The noise of a pixel from its mean, variance and entropy defect.
pub fn noise(mean: [f64; 3], var: [f64; 3], entropy: [f32; 3], score: Score) -> f64 {
    (0..3)
        .map(|c| {
            let m2 = mean[c] * mean[c];
            match score {
                Score::Variance | Score::Spread => var[c].max(0.0) / (m2 + EPSILON),
                Score::Entropy => m2 * (entropy[c] as f64).clamp(0.0, 1.0) / (m2 + EPSILON),
            }
        })
        .sum()
}

/// Separable Gaussian sums over the window, the centre itself left out:
/// Σ_{q≠p} g(q − p)·x_q for a row-major w×h field. The centre is never
/// added, so a huge x_p cannot leak into its own sum through rounding.
fn gaussian_sum_excluding_centre(x: &[f64], w: usize, h: usize) -> Vec<f64> {
    let g: Vec<f64> = (0..=RADIUS).map(|d| (-((d * d) as f64) / (2.0 * SIGMA * SIGMA)).exp()).collect();
    // rows in parallel: every output is the same sum in the same order
    // whichever thread computes it, so the bits do not depend on threads.
    // Both passes accumulate a pixel's terms in the order of q (its window
    // from the left or top, the centre skipped), starting from −0.0 as
    // `Sum for f64` does; looping over the window's offsets outside and
    // the pixels inside keeps that order and lets the inner loops vectorise.
    let mut without = vec![-0.0; w * h];
    without.par_chunks_mut(w.max(1)).enumerate().for_each(|(y, acc)| {
        let line = &x[y * w..(y + 1) * w];
        for d in (1..=RADIUS.min(w.saturating_sub(1))).rev() {
            for (a, v) in acc[d..].iter_mut().zip(&line[..w - d]) {
                *a += g[d] * v;
            }
        }
        for d in 1..=RADIUS.min(w.saturating_sub(1)) {
            for (a, v) in acc[..w - d].iter_mut().zip(&line[d..]) {
                *a += g[d] * v;
            }
        }
    });
    let mut out = vec![-0.0; w * h];
    out.par_chunks_mut(w.max(1)).enumerate().for_each(|(y, row)| {
        let (lo, hi) = (y.saturating_sub(RADIUS), (y + RADIUS).min(h - 1));
        for q in (lo..y).chain(y + 1..=hi) {
            let gq = g[q.abs_diff(y)];
            let (wq, xq) = (&without[q * w..(q + 1) * w], &x[q * w..(q + 1) * w]);
            for ((o, a), b) in row.iter_mut().zip(wq).zip(xq) {
                *o += gq * (a + b);
            }
        }
        for (o, a) in row.iter_mut().zip(&without[y * w..(y + 1) * w]) {
            *o += a; // IEEE addition commutes: the same bits as without + others
        }
    });
    out
}

/// Σ_{q≠p} g(q − p), each pixel's total neighbour weight: the pooling of a
/// field of ones. Its terms and their order at p depend only on how far p
/// is from each border, up to [`RADIUS`], so a (2R + 1)² field has every
/// value there is; the image's are copied from it, the same bits as
/// pooling the image's own field of ones (tested), at 441 pixels' cost.
fn window_weights(w: usize, h: usize) -> Vec<f64> {
    let n = 2 * RADIUS + 1;
    if w < n || h < n {
        return gaussian_sum_excluding_centre(&vec![1.0; w * h], w, h);
    }
    let small = gaussian_sum_excluding_centre(&vec![1.0; n * n], n, n);
    // the small field's pixel as far from its borders as p is from the
    // image's (the middle one for p far from both)
    let class = |p: usize, size: usize| {
        if p < RADIUS {
            p
        } else if p + RADIUS >= size {
            n - (size - p)
        } else {
            RADIUS
        }
    };
    let columns: Vec<usize> = (0..w).map(|x| class(x, w)).collect();
    let mut den = Vec::with_capacity(w * h);
    for y in 0..h {
        let row = &small[class(y, h) * n..][..n];
        den.extend(columns.iter().map(|&c| row[c]));
    }
    den
}

/// The pooling window over a w×h image: each pixel's total neighbour
/// weight depends only on the image size, so it is computed once per
/// allocation however many fields are pooled.
pub struct Pooling {
    w: usize,
    h: usize,
    den: Vec<f64>,
}

impl Pooling {
    pub fn new(w: usize, h: usize) -> Self {
        Self { w, h, den: window_weights(w, h) }
    }

    pub fn size(&self) -> (usize, usize) {
        (self.w, self.h)
    }

    /// s_p: the Gaussian-weighted mean of v over p's neighbours (p
    /// excluded), square-rooted; 0 where a pixel has no neighbours (1×1).
    pub fn scores(&self, v: &[f64]) -> Vec<f64> {
        self.means(v, 0.0).into_iter().map(|m| m.max(0.0).sqrt()).collect()
    }

    /// The Gaussian-weighted mean of x over each pixel's neighbours (the
    /// pixel excluded); `lonely` where a pixel has none (1×1).
    pub fn means(&self, x: &[f64], lonely: f64) -> Vec<f64> {
        let mut num = gaussian_sum_excluding_centre(x, self.w, self.h);
        // in place: a new pixel-sized vector is new pages to fault in
        num.iter_mut().zip(&self.den).for_each(|(n, &d)| *n = if d > 1e-12 { *n / d } else { lonely });
        num
    }
}

/// c_p: a path's cost around each pixel, the mean BVH tests per
/// path of its neighbours (p excluded, so that its count still does not
/// depend on its own samples) plus [`PATH_SETUP_COST`]; all 1 for
/// `PathCost::Equal`.
pub fn path_costs(stats: &[PixelStats], pool: &Pooling, cost: PathCost) -> Vec<f64> {
    match cost {
        PathCost::Equal => vec![1.0; stats.len()],
        PathCost::Work | PathCost::Gate => {
            let work: Vec<f64> = stats.iter().map(|s| s.work as f64).collect();
            pool.means(&work, 1.0).into_iter().map(|c| c.max(0.0) + PATH_SETUP_COST).collect()
        }
    }
}

/// [`Pooling::scores`] for one field.
pub fn pooled(v: &[f64], w: usize, h: usize) -> Vec<f64> {
    Pooling::new(w, h).scores(v)
}

/// w_p = s_p / √c_p: the pooled scores of `v`, each divided by the root of
/// its path cost where the costs shape the allocation, else s itself.
pub(super) fn weights(pool: &Pooling, v: &[f64], cost: PathCost, costs: &[f64]) -> Vec<f64> {
    let s = pool.scores(v);
    if cost.shapes() {
        s.iter().zip(costs).map(|(s, c)| s / c.sqrt()).collect()
    } else {
        s
    }
}

/// The per-pixel rounding number u(seed, p), keyed by the pixel only.
#[inline]
fn rounding(seed: u64, p: usize, w: usize) -> f64 {
    let (x, y) = ((p % w) as u64, (p / w) as u64);
    SampleRng::from_hash(hash_words(&[seed, (x << 32) | y, 0xada9_7105])).next_f32() as f64
}

/// The allocation of a whole image.
#[derive(Clone, Debug, PartialEq)]
pub struct Allocation {
    /// Extra paths per pixel (after the K pilot paths), row-major.
    pub extra: Vec<u32>,
    pub lambda: f64,
    pub beta: f64,
    /// mean(w) over the image (w = s / √c for `PathCost::Work`, s itself otherwise).
    pub mean_score: f64,
    /// Paths per pixel the cap kept the image from spending (0 when met).
    pub shortfall: f64,
    /// What the cross-validation expects at β, over uniform at the same
    /// budget: relMSE and (with `--path-cost gate` or `work`) work;
    /// 1 at β = 0. For comparing with what the image gives.
    pub predicted_relmse: f64,
    pub predicted_work: f64,
}

/// Everything allocation needs besides the statistics.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Request {
    pub width: u32,
    pub height: u32,
    /// The target average paths per pixel, N.
    pub spp: u32,
    pub score: Score,
    pub cost: PathCost,
    /// How a pixel's real count becomes whole paths (`--rounding`).
    pub rounding: Rounding,
    pub seed: u64,
}

/// Allocates the image's extra paths from its pixels' pilot statistics
/// (row-major, `width × height` of them) and, for the entropy score, their
/// entropy defects (one per pixel; empty for the other scores).
pub fn allocate(stats: &[PixelStats], defects: &[Defects], req: &Request) -> Allocation {
    let (w, h) = (req.width as usize, req.height as usize);
    assert_eq!(stats.len(), w * h, "one PixelStats per pixel");
    assert!(defects.len() == stats.len() || (defects.is_empty() && req.score != Score::Entropy), "defects per pixel");
    let k = pilot_samples(req.spp) as f64;
    let cap = cap(req.spp) as f64;
    let pixels = (w * h).max(1) as f64;
    let v: Vec<f64> = stats
        .par_iter()
        .enumerate()
        .map(|(p, s)| {
            let (m, var) = s.whole_for(req.score, k);
            noise(m, var, defect(defects, p, 2), req.score)
        })
        .collect();
    let pool = Pooling::new(w, h);
    // DESIGN's rule reads no costs (weights and β's judgement ignore them)
    let costs = if req.cost == PathCost::Equal { Vec::new() } else { path_costs(stats, &pool, req.cost) };
    let s = weights(&pool, &v, req.cost, &costs);
    let mean_s = s.iter().sum::<f64>() / pixels;
    let want = (req.spp as f64 - k).max(0.0);
    // no noise anywhere (a black image): spend the budget uniformly
    let choice = if mean_s > 0.0 { choose_beta(stats, defects, &pool, &costs, req, k, cap) } else { Choice::UNIFORM };
    let beta = choice.beta;
    let targets: Vec<f64> =
        if mean_s > 0.0 { s.iter().map(|&sp| Blend::of(mean_s, beta).target(sp)).collect() } else { vec![1.0; w * h] };
    // λ on the exact integer total: continuous first, then bisection on Σ n_p
    let (l0, u) = rayon::join(
        || solve_continuous(&targets, k, cap, want),
        || (0..w * h).into_par_iter().map(|p| rounding(req.seed, p, w)).collect::<Vec<f64>>(),
    );
    let goal = (want * pixels).round() as u64;
    let lambda = solve_integer(&targets, &u, (k, cap, req.rounding), goal, l0);
    let mut extra: Vec<u32> =
        (0..w * h).into_par_iter().map(|p| count(lambda, targets[p], u[p], k, cap, req.rounding)).collect();
    let spent = settle(&mut extra, &targets, goal, cap as u32, (k + cap) as u64);
    let shortfall = goal.saturating_sub(spent) as f64 / pixels;
    Allocation {
        extra,
        lambda,
        beta,
        mean_score: mean_s,
        shortfall,
        predicted_relmse: choice.relmse,
        predicted_work: choice.work,
    }
}

/// The equal-spp relMSE ratio to uniform this allocation's form reaches
/// when it knows the pixels' errors: the headroom of any score a pilot
/// could estimate. `errors` are per-pixel relMSE terms of uniform renders
/// at `spp` (row-major, `w × h`); the counts follow `guide`, the same
/// field (in-sample: knowing every error exactly, noise included, which
/// flatters) or one measured from other renders (cross-validated: noisy
/// counts, which understates). A pixel's error is modelled as
/// e·(N/n)^`rate` (rate 1 for independent samples; QMC converges a little
/// faster), so the best counts are n ∝ g^(1/(1 + rate)) (√g at rate 1,
/// the allocation's own rule), with g pooled over the allocation's window
/// (the pixel excluded) when `pooled`, else each pixel's own; the counts
/// are water-filled with the pilot's floor K and the cap, and not rounded.
/// Returns Σ e_p·(N/n_p)^rate / Σ e_p (1 for an error-free image).
pub fn headroom(guide: &[f64], errors: &[f64], (w, h): (usize, usize), spp: u32, pooled: bool, rate: f64) -> f64 {
    assert!(errors.len() == w * h && guide.len() == w * h, "one error per pixel");
    let total: f64 = errors.iter().sum();
    if total <= 0.0 || spp == 0 {
        return 1.0;
    }
    let (k, cap) = (pilot_samples(spp) as f64, cap(spp) as f64);
    let exponent = 1.0 / (1.0 + rate);
    let field = if pooled { Pooling::new(w, h).means(guide, 0.0) } else { guide.to_vec() };
    let targets: Vec<f64> = field.iter().map(|e| e.max(0.0).powf(exponent)).collect();
    let want = (spp as f64 - k).max(0.0);
    let lambda = solve_continuous(&targets, k, cap, want);
    let error: f64 =
        errors.iter().zip(&targets).map(|(&e, &t)| e * (spp as f64 / (k + extra(lambda, t, k, cap))).powf(rate)).sum();
    error / total
}

#[cfg(test)]
#[path = "allocation_tests.rs"]
mod tests;
