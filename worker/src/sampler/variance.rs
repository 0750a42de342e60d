//! The variance-driven per-pixel sampler: the baseline a user would pick
//! instead of the entropy tree, of the kind production renderers ship.
//!
//! A pixel is sampled in rounds (min, 2·min, 4·min, … up to max paths).
//! After each round its error is
//!
//!   e = |I − A|₁ / √(I_r + I_g + I_b + ε),  ε = 10⁻⁴,
//!
//! with I the mean of all its samples and A the mean of every second one
//! (indices 0, 2, 4, …). It stops once e ≤ τ, or at max. `--spp N`
//! calibrates τ like the tree samplers' δ: the pilot pixels run to max and
//! record the error of every round, which gives the pilot's exact spp(τ).
//! Samples are keyed (seed, pixel, node 0, index), so a pixel's k-th path
//! is the same whatever τ is, and lowering τ only adds paths.

use super::{jitter, trace_key};
use crate::job::JobSettings;
use crate::rng::SampleKey;
use crate::trace::{PathStats, World};

/// ε in the error's denominator: keeps e finite for black pixels.
pub const ERROR_EPSILON: f64 = 1e-4;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct VarianceParams {
    /// Paths in the first round (and the least a pixel gets).
    pub min_spp: u32,
    /// The most a pixel gets.
    pub max_spp: u32,
}

impl Default for VarianceParams {
    fn default() -> Self {
        Self { min_spp: 16, max_spp: 1024 }
    }
}

impl VarianceParams {
    pub fn validate(&self) -> Result<(), String> {
        if self.min_spp < 2 || self.max_spp < self.min_spp || self.max_spp > 1 << 20 {
            return Err(format!(
                "--min-spp {} and --max-spp {} must satisfy 2 <= min <= max <= 2^20",
                self.min_spp, self.max_spp
            ));
        }
        Ok(())
    }

    /// The counts a pixel can end with: min, 2·min, …, capped at max.
    pub fn round_counts(&self) -> Vec<u32> {
        let mut v = vec![self.min_spp];
        while *v.last().unwrap_or(&self.max_spp) < self.max_spp {
            let next = (v[v.len() - 1] as u64 * 2).min(self.max_spp as u64) as u32;
            v.push(next);
        }
        v
    }
}

/// e = |I − A|₁ / √(ΣI + ε) for means I (all samples) and A (every second).
pub fn pixel_error(all: [f64; 3], half: [f64; 3]) -> f64 {
    let num: f64 = (0..3).map(|c| (all[c] - half[c]).abs()).sum();
    let den = (all.iter().map(|c| c.max(0.0)).sum::<f64>() + ERROR_EPSILON).sqrt();
    num / den
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Round {
    n: u32,
    sum_all: [f64; 3],
    sum_even: [f64; 3],
    error: f64,
}

/// One pixel's rounds so far: a cache that extends to a lower τ.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct VariancePixel {
    rounds: Vec<Round>,
}

impl VariancePixel {
    /// Paths traced so far.
    pub fn traced(&self) -> u64 {
        self.rounds.last().map_or(0, |r| r.n as u64)
    }

    fn extend(&mut self, target: u32, trace: &mut dyn FnMut(u32) -> [f32; 3]) {
        let (mut n, mut all, mut even) = match self.rounds.last() {
            Some(r) => (r.n, r.sum_all, r.sum_even),
            None => (0, [0.0; 3], [0.0; 3]),
        };
        while n < target {
            let c = trace(n);
            for k in 0..3 {
                all[k] += c[k] as f64;
                if n % 2 == 0 {
                    even[k] += c[k] as f64;
                }
            }
            n += 1;
        }
        let i = all.map(|s| s / n as f64);
        let a = even.map(|s| s / n.div_ceil(2) as f64);
        self.rounds.push(Round { n, sum_all: all, sum_even: even, error: pixel_error(i, a) });
    }

    /// The pixel's mean colour and count at threshold τ (None: run to max,
    /// the pilot). `trace(k)` gives the pixel's k-th path.
    pub fn evaluate(
        &mut self,
        params: &VarianceParams,
        tau: Option<f64>,
        trace: &mut dyn FnMut(u32) -> [f32; 3],
    ) -> ([f64; 3], u32) {
        let counts = params.round_counts();
        let mut k = 0;
        loop {
            if self.rounds.len() <= k {
                self.extend(counts[k], trace);
            }
            let r = self.rounds[k];
            let more = k + 1 < counts.len() && tau.is_none_or(|t| r.error > t);
            if !more {
                return (r.sum_all.map(|s| s / r.n as f64), r.n);
            }
            k += 1;
        }
    }

    /// The pilot's steps: round k → k+1 is taken iff min(e₀…e_k) > τ, and
    /// adds n_{k+1} − n_k paths. Call after `evaluate(…, None, …)`.
    pub fn steps(&self) -> Vec<(f64, u64)> {
        let mut out = Vec::new();
        let mut m = f64::INFINITY;
        for w in self.rounds.windows(2) {
            m = m.min(w[0].error);
            out.push((m, (w[1].n - w[0].n) as u64));
        }
        out
    }
}

/// The variance sampler for one pixel at threshold τ (None: to max).
/// Round k's paths are keyed (seed, pixel, node 0, k) and jittered
/// independently, so a pixel's paths do not depend on τ.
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_on_hand_values() {
        assert_eq!(pixel_error([1.0; 3], [1.0; 3]), 0.0);
        // |Δ|₁ = 0.3, ΣI = 3 → 0.3 / √(3 + 1e-4)
        let e = pixel_error([1.0; 3], [1.1, 1.1, 1.1]);
        assert!((e - 0.3 / (3.0f64 + 1e-4).sqrt()).abs() < 1e-12);
        // black: finite
        assert_eq!(pixel_error([0.0; 3], [0.0; 3]), 0.0);
    }

    #[test]
    fn rounds_double_and_cap() {
        assert_eq!(VarianceParams { min_spp: 16, max_spp: 100 }.round_counts(), vec![16, 32, 64, 100]);
        assert_eq!(VarianceParams::default().round_counts().len(), 7);
        assert!(VarianceParams { min_spp: 8, max_spp: 4 }.validate().is_err());
    }

    #[test]
    fn constant_pixel_stops_at_min_noisy_runs_to_max_and_steps_predict() {
        let p = VarianceParams { min_spp: 4, max_spp: 64 };
        let mut flat = VariancePixel::default();
        assert_eq!(flat.evaluate(&p, Some(0.0), &mut |_| [0.5; 3]).1, 4);
        let noise = |k: u32| {
            let h = crate::rng::mix64(k as u64 + 7);
            [((h >> 40) as f32) / (1u64 << 24) as f32; 3]
        };
        let mut full = VariancePixel::default();
        let (_, n) = full.evaluate(&p, None, &mut |k| noise(k));
        assert_eq!(n, 64);
        let curve = crate::sampler::pilot::DeltaCurve::from_steps(full.steps(), 1, 4.0);
        for tau in [0.0, 0.01, 0.05, 0.1, 0.3, 1.0] {
            let mut px = VariancePixel::default();
            let (_, n) = px.evaluate(&p, Some(tau), &mut |k| noise(k));
            assert_eq!(curve.spp(tau), n as f64, "τ = {tau}");
            // the cached full pixel gives the same answer without tracing
            let mut cached = full.clone();
            let mut traced = 0;
            assert_eq!(
                cached
                    .evaluate(&p, Some(tau), &mut |k| {
                        traced += 1;
                        noise(k)
                    })
                    .1,
                n
            );
            assert_eq!(traced, 0);
        }
    }
}
