//! What a render job is: image size, sampler and its parameters, path
//! settings. One plain struct with defaults, built from the CLI by the
//! binaries, passed by reference and recorded in the EXR header.

use glam::Vec3A;

pub use crate::dimensions::Sequence;
use crate::refine::TreeParams;
use crate::sampler::adaptive::{ScoreKind, PILOT_SAMPLES};
use crate::sampler::variance::VarianceParams;
pub use crate::sampler::SamplerKind;
use crate::trace::integrator::TraceSettings;

/// How an adaptive sampler's threshold δ is set.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Budget {
    /// Choose δ so the image averages this many paths per pixel.
    Spp(u32),
    /// Use this δ.
    Threshold(f64),
}

#[derive(Clone, Debug, PartialEq)]
pub struct JobSettings {
    pub width: u32,
    pub height: u32,
    pub seed: u64,
    /// Mitsuba's max_depth: 1 = emitters only, 2 = direct light, −1 = unbounded.
    pub max_depth: i32,
    pub background: [f32; 3],
    pub sampler: SamplerKind,
    pub budget: Budget,
    pub tree: TreeParams,
    pub variance: VarianceParams,
    /// entropy-pilot: the pilot's noise measure.
    pub score: ScoreKind,
    /// Where path dimensions come from (QMC or keyed random numbers).
    pub sequence: Sequence,
    /// adaptive: what the allocation takes a path to cost.
    pub path_cost: crate::sampler::allocation::PathCost,
    /// adaptive: how a pixel's count becomes whole paths.
    pub rounding: crate::sampler::allocation::Rounding,
    /// Which instanced meshes stay instanced (a load option: the image is
    /// the same up to rounding whichever is chosen).
    pub instances: crate::scene::Instancing,
}

impl Default for JobSettings {
    fn default() -> Self {
        Self {
            width: 256,
            height: 256,
            seed: 0,
            max_depth: -1,
            background: [0.0; 3],
            sampler: SamplerKind::Uniform,
            budget: Budget::Spp(64),
            tree: TreeParams::default(),
            variance: VarianceParams::default(),
            score: ScoreKind::Entropy,
            sequence: Sequence::Qmc,
            path_cost: crate::sampler::allocation::PathCost::Equal,
            rounding: crate::sampler::allocation::Rounding::Paths,
            instances: crate::scene::Instancing::Auto,
        }
    }
}

/// Largest accepted image side; keeps pixel counts and buffers sane.
pub const MAX_IMAGE_SIDE: u32 = 65_536;
/// Largest accepted uniform spp.
pub const MAX_UNIFORM_SPP: u32 = 1 << 20;

impl JobSettings {
    /// The most paths one pixel can get under this job; `validate` keeps it
    /// below 2^24, so counts are exact in the f32 `samples` channel.
    pub fn max_pixel_count(&self) -> u64 {
        match (self.sampler, self.budget) {
            (SamplerKind::Uniform, Budget::Spp(n)) => n as u64,
            (SamplerKind::Adaptive, Budget::Spp(n)) => {
                crate::sampler::allocation::pilot_samples(n) as u64 + crate::sampler::allocation::cap(n) as u64
            }
            (SamplerKind::EntropyPilot, Budget::Spp(n)) => {
                PILOT_SAMPLES as u64 + crate::sampler::adaptive::cap(n).ceil() as u64 + 1
            }
            (SamplerKind::Variance, _) => self.variance.max_spp as u64,
            _ => self.tree.max_count(),
        }
    }

    /// Every check a user can fail, with the flag to fix in the message.
    pub fn validate(&self) -> Result<(), String> {
        if self.width == 0 || self.height == 0 {
            return Err(format!(
                "image size {}x{} is empty: --width and --height must be at least 1",
                self.width, self.height
            ));
        }
        if self.width > MAX_IMAGE_SIDE || self.height > MAX_IMAGE_SIDE {
            return Err(format!("image size {}x{} exceeds the maximum side {MAX_IMAGE_SIDE}", self.width, self.height));
        }
        if self.max_depth == 0 || self.max_depth < -1 {
            return Err(format!("--max-depth {} must be -1 (unbounded) or at least 1", self.max_depth));
        }
        if !self.background.iter().all(|c| c.is_finite() && *c >= 0.0) {
            return Err(format!("--background {:?} must be three finite non-negative numbers", self.background));
        }
        match (self.sampler, self.budget) {
            (SamplerKind::Uniform, Budget::Spp(n)) => {
                if n == 0 || n > MAX_UNIFORM_SPP {
                    return Err(format!("--spp {n} must lie in [1, {MAX_UNIFORM_SPP}]"));
                }
            }
            (SamplerKind::Uniform, Budget::Threshold(_)) => {
                return Err("--threshold only applies to the adaptive samplers; use --spp with uniform".into())
            }
            (SamplerKind::EntropyPilot, Budget::Spp(n)) => {
                // the cap keeps every count below 2^24 (exact in the f32 `samples` channel)
                let most = ((1u32 << 24) - PILOT_SAMPLES - 1) / (1 + crate::sampler::adaptive::CAP_FACTOR as u32);
                if !(PILOT_SAMPLES..=most).contains(&n) {
                    return Err(format!(
                        "--spp {n}: entropy-pilot needs at least its {PILOT_SAMPLES}-sample pilot and at most {most}"
                    ));
                }
            }
            (SamplerKind::EntropyPilot, Budget::Threshold(_)) => {
                return Err("entropy-pilot allocates a budget: use --spp, not --threshold".into())
            }
            (SamplerKind::Adaptive, Budget::Spp(n)) => {
                // the cap keeps every count below 2^24 (exact in the f32 `samples` channel)
                let most = (1u32 << 24) / (1 + crate::sampler::allocation::CAP_FACTOR);
                if !(16..=most).contains(&n) {
                    return Err(format!("--spp {n}: adaptive needs at least its 16-path pilot and at most {most}"));
                }
            }
            (SamplerKind::Adaptive, Budget::Threshold(_)) => {
                return Err("adaptive allocates a budget: use --spp, not --threshold".into())
            }
            (SamplerKind::Tree(_) | SamplerKind::Variance, budget) => self.validate_refinement(budget)?,
        }
        Ok(())
    }

    /// The trees' and variance's budget: within what their parameters reach.
    fn validate_refinement(&self, budget: Budget) -> Result<(), String> {
        let (lo, hi, flags) = match self.sampler {
            SamplerKind::Variance => {
                self.variance.validate()?;
                (self.variance.min_spp as u64, self.variance.max_spp as u64, "--min-spp and --max-spp".to_string())
            }
            _ => {
                self.tree.validate()?;
                (
                    self.tree.min_count(),
                    self.tree.max_count(),
                    format!(
                        "--node-samples {} and --max-level {}{}",
                        self.tree.node_samples,
                        self.tree.max_level,
                        if self.tree.unbiased { " (unbiased)" } else { "" }
                    ),
                )
            }
        };
        match budget {
            Budget::Spp(n) => {
                if (n as u64) < lo || n as u64 > hi {
                    return Err(format!("--spp {n} is outside what the sampler can reach with {flags}: [{lo}, {hi}]"));
                }
            }
            Budget::Threshold(d) => {
                if !(d.is_finite() && d >= 0.0) {
                    return Err(format!("--threshold {d} must be a finite number ≥ 0"));
                }
            }
        }
        Ok(())
    }

    /// The tree parameters with the criterion the sampler names (the
    /// sampler is the source of truth; `tree.criterion` may be stale).
    pub fn tree_params(&self) -> TreeParams {
        let mut p = self.tree;
        if let SamplerKind::Tree(c) = self.sampler {
            p.criterion = c;
        }
        p
    }

    /// The target average spp (0 for a threshold budget).
    pub fn spp(&self) -> u32 {
        match self.budget {
            Budget::Spp(n) => n,
            Budget::Threshold(_) => 0,
        }
    }

    pub fn trace_settings(&self) -> TraceSettings {
        TraceSettings { max_depth: self.max_depth, background: Vec3A::from_array(self.background) }
    }

    pub fn pixel_count(&self) -> u64 {
        self.width as u64 * self.height as u64
    }
}

/// A rectangle of pixels: the unit of work.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Rect {
    pub x0: u32,
    pub y0: u32,
    pub width: u32,
    pub height: u32,
}

impl Rect {
    pub fn pixels(&self) -> usize {
        self.width as usize * self.height as usize
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::refine::Criterion;

    #[test]
    fn validation_names_the_flag() {
        let mut j = JobSettings { width: 0, ..Default::default() };
        assert!(j.validate().unwrap_err().contains("--width"));
        j.width = 4;
        j.budget = Budget::Spp(0);
        assert!(j.validate().unwrap_err().contains("--spp"));
        j.sampler = SamplerKind::Tree(Criterion::Entropy);
        j.budget = Budget::Spp(2);
        assert!(j.validate().unwrap_err().contains("[4, 1024]"));
        j.budget = Budget::Threshold(f64::NAN);
        assert!(j.validate().unwrap_err().contains("--threshold"));
        j.budget = Budget::Threshold(0.0);
        j.tree.node_samples = 9;
        assert!(j.validate().unwrap_err().contains("--node-samples"));
        j.tree.node_samples = 16;
        j.tree.alpha = 1.5;
        assert!(j.validate().unwrap_err().contains("--alpha"));
        j.tree.alpha = 0.9;
        j.tree.max_level = 9;
        assert!(j.validate().unwrap_err().contains("--max-level"));
        j.tree.max_level = 0;
        assert!(j.validate().is_ok());
        assert!(SamplerKind::parse("bogus").unwrap_err().contains("uniform"));
    }

    /// The largest `--spp` the job accepts (validate is monotone in it).
    fn largest_accepted_spp(job: &JobSettings) -> Option<u32> {
        let ok = |n: u32| JobSettings { budget: Budget::Spp(n), ..job.clone() }.validate().is_ok();
        let mut lo = (1u32..=4096).filter(|&n| ok(n)).max()?;
        let mut hi = u32::MAX;
        while hi - lo > 1 {
            let mid = lo + (hi - lo) / 2;
            if ok(mid) {
                lo = mid
            } else {
                hi = mid
            }
        }
        Some(lo)
    }

    /// Issue 11, item 11: at the largest image and budget every sampler
    /// accepts, counts stay exact in the f32 `samples` channel (< 2^24) and
    /// the pixel count needs 64 bits.
    #[test]
    fn index_arithmetic_counts_stay_exact_in_f32_at_every_accepted_budget() {
        let side = JobSettings { width: MAX_IMAGE_SIDE, height: MAX_IMAGE_SIDE, ..Default::default() };
        assert!(side.validate().is_ok());
        assert_eq!(side.pixel_count(), 1 << 32, "w·h overflows u32 at the largest image");
        let exact = |n: u64| n < 1 << 24 && (n as f32) as u64 == n;
        for name in crate::sampler::SAMPLER_NAMES {
            let sampler = SamplerKind::parse(name).unwrap();
            let mut configs = vec![JobSettings { sampler, ..side.clone() }];
            if let SamplerKind::Tree(_) = sampler {
                configs.clear();
                for (node_samples, max_level, unbiased) in [4u32, 16, 36, 64]
                    .into_iter()
                    .flat_map(|k| (0..=8).flat_map(move |l| [(k, l, false), (k, l, true)]))
                {
                    let mut j = JobSettings { sampler, ..side.clone() };
                    j.tree.node_samples = node_samples;
                    j.tree.max_level = max_level;
                    j.tree.unbiased = unbiased;
                    if j.tree.validate().is_ok() {
                        configs.push(j);
                    }
                }
                assert!(!configs.is_empty());
            }
            if sampler == SamplerKind::Variance {
                let mut j = configs[0].clone();
                j.variance.max_spp = 1 << 20;
                configs.push(j);
            }
            for job in configs {
                let Some(n) = largest_accepted_spp(&job) else { continue };
                let j = JobSettings { budget: Budget::Spp(n), ..job.clone() };
                let most = j.max_pixel_count();
                assert!(exact(most), "{name}: --spp {n} allows {most} paths in a pixel");
            }
        }
    }
}
