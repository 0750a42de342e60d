//! Choosing δ for a budget (DESIGN §3.7): the pilot's exact spp(δ) gives a
//! first δ; each pass then reports the image's achieved average, and the
//! next δ rescales the pilot curve to the image (bracketed, so it converges).
//! Lowering δ extends the cached trees without discarding a sample.

use worker::sampler::pilot::DeltaCurve;

/// Accept a pass whose average is within this fraction of the target
/// (half the promised ±5 %).
pub const TOLERANCE: f64 = 0.02;
/// Passes after the pilot before giving up on the tolerance (the last
/// pass's image is kept and the miss is reported).
pub const MAX_PASSES: usize = 8;

/// The search state for one job.
#[derive(Clone, Debug)]
pub struct DeltaSearch {
    curve: DeltaCurve,
    target: f64,
    /// Paths per pixel before any step (ns for the trees).
    base: f64,
    /// Largest δ known to give too many samples, smallest known too few.
    over: Option<f64>,
    under: Option<f64>,
    pub history: Vec<(f64, f64)>,
}

impl DeltaSearch {
    pub fn new(curve: DeltaCurve, target: f64) -> Self {
        Self { base: curve.base(), curve, target, over: None, under: None, history: Vec::new() }
    }

    /// The first δ, from the pilot alone.
    pub fn first(&self) -> f64 {
        self.curve.delta_for_spp(self.target)
    }

    /// Records that δ gave `achieved` spp; returns the next δ to try, or
    /// None when `achieved` is within tolerance (or nothing can improve it).
    pub fn next(&mut self, delta: f64, achieved: f64) -> Option<f64> {
        self.history.push((delta, achieved));
        let err = (achieved - self.target) / self.target;
        if err.abs() <= TOLERANCE || self.history.len() >= MAX_PASSES {
            return None;
        }
        if err > 0.0 {
            self.over = Some(self.over.map_or(delta, |o: f64| o.max(delta)));
        } else {
            self.under = Some(self.under.map_or(delta, |u: f64| u.min(delta)));
        }
        // rescale the pilot curve's extra samples to what the image did
        let ns = self.base;
        let pilot_extra = self.curve.spp(delta) - ns;
        let image_extra = achieved - ns;
        let mut proposal = if pilot_extra > 0.0 && image_extra > 0.0 {
            let ratio = image_extra / pilot_extra;
            self.curve.delta_for_spp(ns + (self.target - ns) / ratio)
        } else if err > 0.0 {
            delta * 4.0
        } else {
            delta * 0.25
        };
        // stay strictly inside the bracket; bisect geometrically otherwise
        let inside = |d: f64| self.over.is_none_or(|o| d > o) && self.under.is_none_or(|u| d < u);
        if !inside(proposal) || proposal == delta {
            proposal = match (self.over, self.under) {
                (Some(o), Some(u)) if o > 0.0 => (o * u).sqrt(),
                (Some(o), Some(u)) => 0.5 * (o + u),
                (Some(o), None) => {
                    if o > 0.0 {
                        o * 4.0
                    } else {
                        f64::MIN_POSITIVE
                    }
                }
                (None, Some(u)) => u * 0.25,
                (None, None) => return None,
            };
        }
        if proposal == delta || !proposal.is_finite() {
            return None;
        }
        Some(proposal)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use worker::refine::TreeParams;

    #[test]
    fn converges_on_a_mismatched_curve() {
        // the pilot says spp(δ) = 4 + 12·#{t > δ}/100; the image does 1.5× the extra
        let th: Vec<f64> = (1..=1000).map(|i| i as f64 / 1000.0).collect();
        let curve = DeltaCurve::new(th.clone(), 100, &TreeParams::default());
        let image = |d: f64| 4.0 + 1.5 * (curve.spp(d) - 4.0);
        let mut s = DeltaSearch::new(curve.clone(), 60.0);
        let mut d = s.first();
        let mut passes = 0;
        while let Some(n) = s.next(d, image(d)) {
            d = n;
            passes += 1;
            assert!(passes < MAX_PASSES);
        }
        assert!((image(d) - 60.0).abs() / 60.0 <= TOLERANCE, "{}", image(d));
    }
}
