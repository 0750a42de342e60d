//! The pilot pass of the tree samplers (DESIGN §3.4, §3.7, §4).
//!
//! A sparse, fixed subset of pixels is refined fully (every node that could
//! split at some δ ≥ 0 does, down to level L). It yields the image means m
//! and m_g that normalise the importance, and the exact spp(δ) of those
//! pixels at every δ, from which the budget's δ is chosen. The pilot draws
//! exactly the samples the final pass would, so its trees seed the final
//! pass and only the nodes the final δ does not reach are waste.

use crate::refine::{ImageMeans, PixelValue, TreeParams};

/// Upper bound on the stride between pilot pixels (one per 16×16 block):
/// keeps the pilot's waste small at the paper's budgets.
pub const PILOT_MAX_STRIDE: u32 = 16;
/// The pilot aims for at least this many pixels, so small images still get
/// a usable estimate of m and of spp(δ).
pub const PILOT_MIN_PIXELS: u64 = 64;

/// The pilot pixels of a width × height image: the centre of every
/// s × s block, with s the largest stride ≤ 16 that keeps ≥ 64 pixels.
pub fn pilot_pixels(width: u32, height: u32) -> Vec<(u32, u32)> {
    let stride = pilot_stride(width, height);
    let axis = |n: u32| -> Vec<u32> { (0..n.div_ceil(stride)).map(|i| (i * stride + stride / 2).min(n - 1)).collect() };
    let (xs, ys) = (axis(width), axis(height));
    ys.iter().flat_map(|&y| xs.iter().map(move |&x| (x, y))).collect()
}

/// The stride s of [`pilot_pixels`].
pub fn pilot_stride(width: u32, height: u32) -> u32 {
    let total = width as u64 * height as u64;
    let mut stride = PILOT_MAX_STRIDE;
    while stride > 1 && (width.div_ceil(stride) as u64) * (height.div_ceil(stride) as u64) < PILOT_MIN_PIXELS.min(total)
    {
        stride -= 1;
    }
    stride
}

/// The pilot pixels inside `rect`, row-major: every pixel for entropy-pilot
/// (its pilot covers the image), else the sparse subset `pilot` that falls
/// inside. Workers render these; the coordinator expects exactly these.
pub fn tile_pilot_pixels(
    job: &crate::job::JobSettings,
    pilot: &[(u32, u32)],
    rect: crate::job::Rect,
) -> Vec<(u32, u32)> {
    if matches!(job.sampler, crate::job::SamplerKind::EntropyPilot | crate::job::SamplerKind::Adaptive) {
        return (rect.y0..rect.y0 + rect.height)
            .flat_map(|y| (rect.x0..rect.x0 + rect.width).map(move |x| (x, y)))
            .collect();
    }
    let inside =
        |&(x, y): &(u32, u32)| x >= rect.x0 && y >= rect.y0 && x < rect.x0 + rect.width && y < rect.y0 + rect.height;
    pilot.iter().copied().filter(inside).collect()
}

/// m and m_g from the pilot's pixel values, summed in pilot order.
pub fn image_means(values: &[PixelValue]) -> ImageMeans {
    let n = values.len().max(1) as f64;
    let lum: f64 = values.iter().map(|v| crate::refine::contrast::luminance(v.colour)).sum();
    let g: f64 = values.iter().map(|v| v.g).sum();
    ImageMeans { luminance: lum / n, g: g / n }
}

/// spp(δ) over the pilot pixels, exact for every δ ≥ 0: each pilot pixel
/// starts at `base` samples and takes a step of `increment` more samples for
/// every recorded threshold t > δ (a node split, or a round of the variance
/// sampler).
#[derive(Clone, Debug)]
pub struct DeltaCurve {
    /// (threshold, increment), descending by threshold.
    steps: Vec<(f64, u64)>,
    /// Running sums of the increments along `steps`.
    cumulative: Vec<u64>,
    pixels: u64,
    base: f64,
}

impl DeltaCurve {
    /// A tree sampler's curve: every threshold is one split of 3·ns new
    /// paths (times two for the unbiased variant), from a root of ns (×2).
    pub fn new(thresholds: Vec<f64>, pixels: u64, params: &TreeParams) -> Self {
        let per = params.paths_per_sample() as u64;
        let inc = 3 * params.node_samples as u64 * per;
        Self::from_steps(
            thresholds.into_iter().map(|t| (t, inc)).collect(),
            pixels,
            (params.node_samples as u64 * per) as f64,
        )
    }

    pub fn from_steps(mut steps: Vec<(f64, u64)>, pixels: u64, base: f64) -> Self {
        steps.sort_by(|a, b| b.0.total_cmp(&a.0));
        let mut acc = 0;
        let cumulative = steps
            .iter()
            .map(|s| {
                acc += s.1;
                acc
            })
            .collect();
        Self { steps, cumulative, pixels: pixels.max(1), base }
    }

    /// Samples per pixel with no step taken.
    pub fn base(&self) -> f64 {
        self.base
    }

    /// Mean paths per pilot pixel at threshold δ.
    pub fn spp(&self, delta: f64) -> f64 {
        let n = self.steps.partition_point(|s| s.0 > delta);
        let extra = if n == 0 { 0 } else { self.cumulative[n - 1] };
        self.base + extra as f64 / self.pixels as f64
    }

    /// A δ at which the pilot pixels average (as nearly as the curve's steps
    /// allow) `target` paths: between the two thresholds that bracket the
    /// required steps, so that it is stable under rounding.
    pub fn delta_for_spp(&self, target: f64) -> f64 {
        if self.steps.is_empty() {
            return 0.0;
        }
        let need = ((target - self.base) * self.pixels as f64).max(0.0);
        // the number of steps whose cumulative increment comes closest to need
        let k = self.cumulative.partition_point(|&c| (c as f64) < need);
        let k = if k < self.cumulative.len() && k > 0 {
            let (below, above) = (self.cumulative[k - 1] as f64, self.cumulative[k] as f64);
            if need - below < above - need {
                k
            } else {
                k + 1
            }
        } else if k == 0 {
            if need < self.cumulative[0] as f64 / 2.0 {
                0
            } else {
                1
            }
        } else {
            k
        };
        if k == 0 {
            return self.steps[0].0 * 2.0;
        }
        if k >= self.steps.len() {
            return 0.0;
        }
        let (hi, lo) = (self.steps[k - 1].0, self.steps[k].0);
        if lo > 0.0 {
            (hi * lo).sqrt().max(lo)
        } else {
            hi * 0.5
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pilot_pixel_subsets() {
        assert_eq!(pilot_pixels(1, 1), vec![(0, 0)]);
        let p = pilot_pixels(256, 256);
        assert_eq!(p.len(), 256);
        assert_eq!(p[0], (8, 8));
        assert!(pilot_pixels(64, 64).len() >= 64);
        let thin = pilot_pixels(1, 300);
        assert!(thin.iter().all(|&(x, y)| x == 0 && y < 300));
        assert!(thin.len() >= 64);
    }

    #[test]
    fn curve_counts_and_inverts() {
        let params = TreeParams::default();
        // two pixels; thresholds of their split nodes
        let c = DeltaCurve::new(vec![0.5, 0.1, 0.3, 0.2], 2, &params);
        assert_eq!(c.spp(1.0), 4.0);
        assert_eq!(c.spp(0.25), 4.0 + 12.0 * 2.0 / 2.0);
        assert_eq!(c.spp(0.0), 4.0 + 12.0 * 4.0 / 2.0);
        let d = c.delta_for_spp(16.0);
        assert_eq!(c.spp(d), 16.0);
        assert!(c.spp(c.delta_for_spp(4.0)) == 4.0);
        // uneven steps (the variance sampler's doubling rounds)
        let v = DeltaCurve::from_steps(vec![(0.9, 16), (0.5, 32), (0.2, 64)], 1, 16.0);
        assert_eq!(v.spp(1.0), 16.0);
        assert_eq!(v.spp(0.3), 64.0);
        assert_eq!(v.spp(v.delta_for_spp(64.0)), 64.0);
        assert_eq!(v.spp(v.delta_for_spp(128.0)), 128.0);
    }
}
