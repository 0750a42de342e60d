//! Importance and contrast of a node (DESIGN §3.4–3.5; the paper's eq. 15).
//!
//! The paper weighs a node's defects by its importance q_i = c̄_i / nrⁿ. We
//! divide by the image's mean m as well (m_g for geometry), so the contrast
//! C is dimensionless and scaling every emitter by a power of two leaves it
//! bit-identical:
//!
//!   C = α · Σ_i w_i h_i q_i / Σ_i w_i + (1 − α) · h_g q_g,
//!   q_i = c̄_i / (4ⁿ m),  q_g = ḡ / (4ⁿ m_g),  w = (0.299, 0.587, 0.114).
//!
//! Because C = A / m + B / m_g with A and B independent of the image means,
//! a node stores its [`ContrastParts`] and the means are applied later: the
//! pilot can refine before m is known.

/// Luminance weights the paper uses (Rec. 601).
pub const LUMINANCE: [f64; 3] = [0.299, 0.587, 0.114];

/// Y = 0.299 R + 0.587 G + 0.114 B.
#[inline]
pub fn luminance(c: [f64; 3]) -> f64 {
    LUMINANCE[0] * c[0] + LUMINANCE[1] * c[1] + LUMINANCE[2] * c[2]
}

/// Image-wide normalisers of the importance, known before the final pass.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct ImageMeans {
    /// m: mean luminance of the image.
    pub luminance: f64,
    /// m_g: mean geometric factor g of the image.
    pub g: f64,
}

/// The two halves of a node's contrast before the image means are applied:
/// C = colour / m + geometry / m_g.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct ContrastParts {
    /// α · Σ_i w_i h_i c̄_i / (4ⁿ Σ_i w_i)
    pub colour: f64,
    /// (1 − α) · h_g ḡ / 4ⁿ
    pub geometry: f64,
}

impl ContrastParts {
    /// From a node's defects h (per channel) and h_g, its means c̄ and ḡ, its
    /// level n and the weight α.
    pub fn new(h: [f64; 3], mean: [f64; 3], h_g: f64, mean_g: f64, level: u32, alpha: f64) -> Self {
        let area = 0.25f64.powi(level as i32); // 1 / nrⁿ with nr = 4
        let wsum = LUMINANCE.iter().sum::<f64>();
        let colour = (0..3).map(|i| LUMINANCE[i] * h[i] * mean[i]).sum::<f64>() * area / wsum;
        Self { colour: alpha * colour, geometry: (1.0 - alpha) * h_g * mean_g * area }
    }

    /// True if the node could split for some δ ≥ 0.
    pub fn is_positive(&self) -> bool {
        self.colour > 0.0 || self.geometry > 0.0
    }

    /// The contrast C. A black image (m = 0) refines nowhere; without
    /// geometry variation in the image (m_g = 0) q_g = 0.
    #[inline]
    pub fn contrast(&self, means: &ImageMeans) -> f64 {
        if !(means.luminance > 0.0) {
            return 0.0;
        }
        let c = self.colour / means.luminance;
        let g = if means.g > 0.0 { self.geometry / means.g } else { 0.0 };
        c + g
    }
}

/// q = c̄ / (4ⁿ m), 0 when m = 0 (the paper's eq. 15 with our normaliser).
pub fn importance(mean: f64, level: u32, image_mean: f64) -> f64 {
    if image_mean > 0.0 {
        mean * 0.25f64.powi(level as i32) / image_mean
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn worked_contrast_of_design() {
        // level 1, samples (1,1,1),(1,1,1),(0,0,0),(0,0,0), equal g, m = 0.25
        let parts = ContrastParts::new([0.5; 3], [0.5; 3], 0.0, 1.0, 1, 0.9);
        let c = parts.contrast(&ImageMeans { luminance: 0.25, g: 1.0 });
        assert!((c - 0.225).abs() < 1e-12, "{c}");
    }

    #[test]
    fn importance_levels_0_to_2() {
        assert_eq!(importance(0.5, 0, 0.25), 2.0);
        assert_eq!(importance(0.5, 1, 0.25), 0.5);
        assert_eq!(importance(0.5, 2, 0.25), 0.125);
        assert_eq!(importance(0.5, 2, 0.0), 0.0);
    }

    #[test]
    fn black_image_never_refines() {
        let parts = ContrastParts::new([1.0; 3], [1.0; 3], 1.0, 1.0, 0, 0.9);
        assert_eq!(parts.contrast(&ImageMeans { luminance: 0.0, g: 1.0 }), 0.0);
        // geometry alone still counts in a lit image
        let geo = ContrastParts::new([0.0; 3], [1.0; 3], 1.0, 2.0, 0, 0.9);
        assert!((geo.contrast(&ImageMeans { luminance: 1.0, g: 2.0 }) - 0.1).abs() < 1e-12);
        assert_eq!(geo.contrast(&ImageMeans { luminance: 1.0, g: 0.0 }), 0.0);
    }

    #[test]
    fn contrast_combines_channels_by_luminance_weights() {
        // only the green channel varies: C = α·w_g·h·q / Σw
        let parts = ContrastParts::new([0.0, 1.0, 0.0], [1.0; 3], 0.0, 0.0, 0, 1.0);
        let c = parts.contrast(&ImageMeans { luminance: 1.0, g: 0.0 });
        assert!((c - 0.587).abs() < 1e-12);
    }
}
