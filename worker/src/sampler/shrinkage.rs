//! The allocation's safety net (DESIGN §3 "Adaptive allocation", step 4):
//! the shrinkage β ∈ {0, 0.1, …, 1} toward uniform, chosen by 2-fold
//! cross-validation on the pilot's two halves. Scores from one half
//! predict the relMSE of the other; a score that carries no information
//! about the other half picks β = 0, i.e. uniform.
//!
//! Every sum here runs in pixel order, whatever the threads do, so β is
//! the same bits on any machine: the per-pixel terms are computed in
//! parallel and added one by one.

use rayon::prelude::*;

use super::allocation::{defect, noise, weights, Defects, PixelStats, Pooling, Request, BETA_STEPS, EPSILON};
use super::water_filling::{descending, extra, solve_sorted, Blend, Rounding};

/// Pixels per block of per-pixel terms: computed together (vectorised),
/// then added in order.
const BLOCK: usize = 4096;

/// How many standard errors the chosen β's predicted gain over uniform
/// must clear. Two would be a one-sided test at 2.3 % for one β, but the
/// best of the ten non-zero β is the one tested; Bonferroni keeps the
/// 2.3 % for that choice: z for 2.3 %/10 is 2.84. (With the spread score
/// a chance gain at z = 2.65 on even noise got past two standard errors;
/// every informative suite scene clears 4.6: BENCHMARKS.md §17.)
const SAFETY_Z: f64 = 2.84;

/// μ_p: the 3×3 mean of the pilot means around p (p included, the window
/// clipped at the borders), row by row in parallel, each pixel's terms
/// added row by row, left to right.
fn neighbourhood_means(means: &[[f64; 3]], w: usize, h: usize) -> Vec<[f64; 3]> {
    let mut mu = vec![[0.0f64; 3]; w * h];
    mu.par_chunks_mut(w.max(1)).enumerate().for_each(|(y, row)| {
        let (y0, y1) = (y.saturating_sub(1), (y + 1).min(h - 1));
        for (x, out) in row.iter_mut().enumerate() {
            let (x0, x1) = (x.saturating_sub(1), (x + 1).min(w - 1));
            let mut acc = [0.0; 3];
            for qy in y0..=y1 {
                for q in &means[qy * w + x0..=qy * w + x1] {
                    for c in 0..3 {
                        acc[c] += q[c];
                    }
                }
            }
            // the count is exact as a float: the quotient of a count kept
            // as a float sum, as it was
            let cnt = ((y1 - y0 + 1) * (x1 - x0 + 1)) as f64;
            *out = acc.map(|a| a / cnt);
        }
    });
    mu
}

/// One fold: scores from one half, the other half's relMSE terms.
struct Fold {
    /// w_p from this half's pilot paths.
    scores: Vec<f64>,
    /// The same, largest first.
    sorted: Vec<f64>,
    mean: f64,
    /// Σ_c var_c / (μ_c² + ε) of the other half, per pixel.
    terms: Vec<f64>,
}

/// β's blend and λ in each fold.
type Solved = [(Blend, f64); 2];

struct CrossValidation {
    folds: [Fold; 2],
    k: f64,
    cap: f64,
    /// Extra paths per pixel the budget leaves after the pilot.
    want: f64,
    /// How the counts will be rounded: the loss of a count is its E[1/n].
    rounding: Rounding,
}

impl CrossValidation {
    fn solve(&self, beta: f64) -> Solved {
        [0, 1].map(|f| {
            let fold = &self.folds[f];
            let blend = Blend::of(fold.mean, beta);
            (blend, if fold.mean > 0.0 { solve_sorted(&fold.sorted, blend, self.k, self.cap, self.want) } else { 0.0 })
        })
    }

    /// Pixels `from..from + out.len()`: each one's predicted relMSE over
    /// both folds, fold A's term first (the order the sum has always had).
    fn pixel_losses(&self, at: &Solved, from: usize, out: &mut [f64]) {
        out.fill(0.0);
        let (k, cap, want, rounding) = (self.k, self.cap, self.want, self.rounding);
        for (fold, &(blend, l)) in self.folds.iter().zip(at) {
            let range = from..from + out.len();
            let (s, t) = (&fold.scores[range.clone()], &fold.terms[range]);
            if fold.mean > 0.0 {
                for ((o, &sp), &tp) in out.iter_mut().zip(s).zip(t) {
                    *o += tp / rounding.harmonic_count(extra(l, blend.target(sp), k, cap), k, cap);
                }
            } else {
                for (o, &tp) in out.iter_mut().zip(t) {
                    *o += tp / rounding.harmonic_count(want, k, cap);
                }
            }
        }
    }

    /// The image's predicted relMSE at `at`: Σ_p in pixel order.
    fn loss(&self, at: &Solved) -> f64 {
        let pixels = self.folds[0].scores.len();
        let mut block = vec![0.0; BLOCK.min(pixels)];
        // −0.0 is where `Sum for f64` starts
        let mut total = -0.0;
        for from in (0..pixels).step_by(BLOCK) {
            let out = &mut block[..BLOCK.min(pixels - from)];
            self.pixel_losses(at, from, out);
            total = out.iter().fold(total, |acc, &x| acc + x);
        }
        total
    }

    /// The work both folds' counts would take, Σ_f Σ_p c_p·(K + e_p).
    fn work(&self, at: &Solved, costs: &[f64]) -> f64 {
        let mut traced = 0.0;
        for (f, &(blend, l)) in at.iter().enumerate() {
            let fold = &self.folds[f];
            for (p, c) in costs.iter().enumerate() {
                let e =
                    if fold.mean > 0.0 { extra(l, blend.target(fold.scores[p]), self.k, self.cap) } else { self.want };
                traced += c * (self.k + e);
            }
        }
        traced
    }
}

/// The cross-validation's choice and what it expects of it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Choice {
    pub beta: f64,
    /// The predicted relMSE at β over uniform's (1 at β = 0).
    pub relmse: f64,
    /// The predicted work at β over uniform's (1 without costs).
    pub work: f64,
}

impl Choice {
    pub const UNIFORM: Choice = Choice { beta: 0.0, relmse: 1.0, work: 1.0 };
}

/// Cross-validated β: scores from half X predict the relMSE of half Y;
/// with costs, each β is judged by predicted relMSE × predicted work.
pub(super) fn choose_beta(
    stats: &[PixelStats],
    defects: &[Defects],
    pool: &Pooling,
    costs: &[f64],
    req: &Request,
    k: f64,
    cap: f64,
) -> Choice {
    let (w, h) = pool.size();
    let means: Vec<[f64; 3]> = stats.par_iter().map(PixelStats::whole_mean).collect();
    let mu = neighbourhood_means(&means, w, h);
    // scores from half i, relMSE terms of half i
    let half = |i: usize| -> (Vec<f64>, Vec<f64>) {
        let v: Vec<f64> = stats
            .par_iter()
            .enumerate()
            .map(|(p, s)| {
                let m = s.mean[i].map(|x| x as f64);
                noise(m, s.var[i].map(|x| x as f64), defect(defects, p, i), req.score)
            })
            .collect();
        let t: Vec<f64> = stats
            .par_iter()
            .zip(&mu)
            .map(|(s, m)| (0..3).map(|c| (s.var[i][c] as f64).max(0.0) / (m[c] * m[c] + EPSILON)).sum())
            .collect();
        (weights(pool, &v, req.cost, costs), t)
    };
    let ((s_a, t_a), (s_b, t_b)) = rayon::join(|| half(0), || half(1));
    let fold = |scores: Vec<f64>, terms: Vec<f64>| {
        // sorted once: every β's targets keep the scores' order
        let sorted = descending(&scores).into_owned();
        let mean = scores.iter().sum::<f64>() / scores.len() as f64;
        Fold { scores, sorted, mean, terms }
    };
    let (fold_a, fold_b) = rayon::join(|| fold(s_a, t_b), || fold(s_b, t_a));
    let cv = CrossValidation { folds: [fold_a, fold_b], k, cap, want: req.spp as f64 - k, rounding: req.rounding };
    let costed = req.cost.judges();
    // per β: its solution, predicted relMSE and (with costs) work; nothing
    // per pixel is kept
    let evals: Vec<(Solved, f64, f64)> = (0..=BETA_STEPS)
        .into_par_iter()
        .map(|i| {
            let at = cv.solve(i as f64 / BETA_STEPS as f64);
            let traced = if costed { cv.work(&at, costs) } else { 0.0 };
            (at, cv.loss(&at), traced)
        })
        .collect();
    // β's work relative to uniform's (1 without costs: the budget is paths)
    let relative_cost = |i: usize| if costed && evals[0].2 > 0.0 { evals[i].2 / evals[0].2 } else { 1.0 };
    let mut best = (evals[0].1, 0usize);
    for (i, e) in evals.iter().enumerate().skip(1) {
        let total = e.1 * relative_cost(i);
        // ties go to the larger β
        if total <= best.0 {
            best = (total, i);
        }
    }
    let beta = best.1 as f64 / BETA_STEPS as f64;
    let r = relative_cost(best.1);
    // The safety net: trust the score only if its gain over uniform is
    // larger than the noise of the estimate ([`SAFETY_Z`] standard errors
    // of the paired per-pixel difference, at equal work); a flat loss
    // curve means "no information".
    let mut d = vec![0.0; w * h];
    d.par_chunks_mut(BLOCK).enumerate().for_each(|(b, d)| {
        let mut at_uniform = vec![0.0; d.len()];
        cv.pixel_losses(&evals[best.1].0, b * BLOCK, d);
        cv.pixel_losses(&evals[0].0, b * BLOCK, &mut at_uniform);
        // the paired differences, in place of the best β's losses
        d.iter_mut().zip(&at_uniform).for_each(|(b, u)| *b = r * *b - u);
    });
    if gain_is_significant(&d) {
        Choice { beta, relmse: evals[best.1].1 / evals[0].1, work: r }
    } else {
        Choice::UNIFORM
    }
}

/// Whether paired per-pixel loss differences (the chosen β's minus
/// uniform's) show a gain: their mean below zero by more than
/// [`SAFETY_Z`] standard errors.
fn gain_is_significant(d: &[f64]) -> bool {
    let n = d.len() as f64;
    let mean = d.iter().sum::<f64>() / n;
    let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    mean < -SAFETY_Z * (var / n).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Differences ±1 around a mean of −m·SE (SE = 1/√n for unit spread):
    /// 2.5 standard errors, which two would have trusted, is refused; 3 is
    /// trusted; no difference at all is no gain.
    #[test]
    fn the_safety_net_asks_for_the_corrected_number_of_standard_errors() {
        let n = 10_000usize;
        let at = |z: f64| -> Vec<f64> {
            let shift = -z / (n as f64).sqrt();
            (0..n).map(|i| if i % 2 == 0 { 1.0 } else { -1.0 } + shift).collect()
        };
        assert!(!gain_is_significant(&at(2.5)));
        assert!(gain_is_significant(&at(3.0)));
        assert!(!gain_is_significant(&at(-3.0)), "a loss is not a gain");
        assert!(!gain_is_significant(&[0.0; 64]), "a flat curve carries no information");
    }
}
