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
    let total = width as u64 * height as u64;
    let mut stride = PILOT_MAX_STRIDE;
    while stride > 1 && (width.div_ceil(stride) as u64) * (height.div_ceil(stride) as u64) < PILOT_MIN_PIXELS.min(total)
    {
        stride -= 1;
    }
    let axis = |n: u32| -> Vec<u32> { (0..n.div_ceil(stride)).map(|i| (i * stride + stride / 2).min(n - 1)).collect() };
    let (xs, ys) = (axis(width), axis(height));
    ys.iter().flat_map(|&y| xs.iter().map(move |&x| (x, y))).collect()
}

/// m and m_g from the pilot's pixel values, summed in pilot order.
pub fn image_means(values: &[PixelValue]) -> ImageMeans {
    let n = values.len().max(1) as f64;
    let lum: f64 = values.iter().map(|v| crate::refine::contrast::luminance(v.colour)).sum();
    let g: f64 = values.iter().map(|v| v.g).sum();
    ImageMeans { luminance: lum / n, g: g / n }
}

/// spp(δ) over the pilot pixels, exact for every δ ≥ 0.
#[derive(Clone, Debug)]
pub struct DeltaCurve {
    /// Every node's split threshold (see `PixelTree::split_thresholds`), descending.
    thresholds: Vec<f64>,
    pixels: u64,
    node_samples: u32,
}

impl DeltaCurve {
    pub fn new(mut thresholds: Vec<f64>, pixels: u64, params: &TreeParams) -> Self {
        thresholds.sort_by(|a, b| b.total_cmp(a));
        Self { thresholds, pixels: pixels.max(1), node_samples: params.node_samples }
    }

    /// Mean paths per pilot pixel at threshold δ.
    pub fn spp(&self, delta: f64) -> f64 {
        let splits = self.thresholds.partition_point(|&t| t > delta) as f64;
        let ns = self.node_samples as f64;
        ns + 3.0 * ns * splits / self.pixels as f64
    }

    /// A δ at which the pilot pixels average (as nearly as the curve's steps
    /// allow) `target` paths: between the two thresholds that bracket the
    /// required number of splits, so that it is stable under rounding.
    pub fn delta_for_spp(&self, target: f64) -> f64 {
        let ns = self.node_samples as f64;
        let splits = ((target - ns) / (3.0 * ns) * self.pixels as f64).round().max(0.0) as usize;
        if self.thresholds.is_empty() {
            return 0.0;
        }
        if splits == 0 {
            return self.thresholds[0] * 2.0;
        }
        if splits >= self.thresholds.len() {
            return 0.0;
        }
        let (hi, lo) = (self.thresholds[splits - 1], self.thresholds[splits]);
        if lo > 0.0 {
            (hi * lo).sqrt().max(lo)
        } else {
            hi * 0.5
        }
    }

    /// The largest count the pilot could reach (its trees refined fully).
    pub fn max_spp(&self) -> f64 {
        self.spp(0.0)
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
    }
}
