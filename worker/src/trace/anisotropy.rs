//! `KHR_materials_anisotropy`: the GGX distribution stretched along the
//! anisotropy direction, in a local frame whose x axis is that direction
//! (the integrator turns the shading frame so). With α = roughness² and
//! strength s, α_x = mix(α, 1, s²) and α_y = α, the extension's rule;
//!
//!   D(h) = 1 / (π α_x α_y (h_x²/α_x² + h_y²/α_y² + h_z²)²)
//!   Λ(w) = (√(1 + (α_x² w_x² + α_y² w_y²) / w_z²) − 1) / 2
//!
//! and visible normals are sampled by stretching each axis by its own α
//! ([`super::microfacet::sample_visible_normal_xy`]). Pure functions; the
//! isotropic ones in [`super::microfacet`] stay as they were, so a material
//! without anisotropy computes the same bits.

use glam::Vec3A;

use super::microfacet::ALPHA_DELTA;

/// The two roughnesses of an anisotropic GGX lobe: α along the local x
/// axis (the anisotropy direction) and along y.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Anisotropic {
    pub alpha_x: f32,
    pub alpha_y: f32,
}

impl Anisotropic {
    /// The extension's α_x = mix(α, 1, s²), α_y = α for roughness² `alpha`
    /// and strength `strength`; both raised to [`ALPHA_DELTA`], since a
    /// lobe smooth along one axis and rough along the other is no mirror.
    pub fn from_strength(alpha: f32, strength: f32) -> Self {
        let s2 = strength.clamp(0.0, 1.0).powi(2);
        let a = alpha.clamp(0.0, 1.0);
        Self { alpha_x: (a + (1.0 - a) * s2).max(ALPHA_DELTA), alpha_y: a.max(ALPHA_DELTA) }
    }

    #[inline]
    pub fn d(&self, h: Vec3A) -> f32 {
        if h.z <= 0.0 {
            return 0.0;
        }
        let (x, y) = (h.x / self.alpha_x, h.y / self.alpha_y);
        let t = x * x + y * y + h.z * h.z;
        1.0 / (std::f32::consts::PI * self.alpha_x * self.alpha_y * t * t)
    }

    #[inline]
    pub fn lambda(&self, w: Vec3A) -> f32 {
        let z2 = w.z * w.z;
        if z2 <= 0.0 {
            return f32::INFINITY;
        }
        let (x, y) = (self.alpha_x * w.x, self.alpha_y * w.y);
        0.5 * ((1.0 + (x * x + y * y) / z2).sqrt() - 1.0)
    }

    /// Height-correlated G2(wo, wi) = 1 / (1 + Λ(wo) + Λ(wi)).
    #[inline]
    pub fn g2(&self, wo: Vec3A, wi: Vec3A) -> f32 {
        1.0 / (1.0 + self.lambda(wo) + self.lambda(wi))
    }

    /// Density of a visible normal h for `wo`: G1(wo)·max(0, wo·h)·D(h) / wo.z.
    #[inline]
    pub fn visible_normal_pdf(&self, wo: Vec3A, h: Vec3A) -> f32 {
        let cos_oh = wo.dot(h);
        if cos_oh <= 0.0 || wo.z <= 0.0 {
            return 0.0;
        }
        cos_oh * self.d(h) / ((1.0 + self.lambda(wo)) * wo.z)
    }

    #[inline]
    pub fn sample_visible_normal(&self, wo: Vec3A, u: f32, v: f32) -> Vec3A {
        super::microfacet::sample_visible_normal_xy(wo, self.alpha_x, self.alpha_y, u, v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trace::microfacet::{ggx_d, sample_visible_normal, smith_lambda, visible_normal_pdf};

    #[test]
    fn equal_alphas_are_the_isotropic_lobe() {
        let a = Anisotropic { alpha_x: 0.3, alpha_y: 0.3 };
        let h = Vec3A::new(0.3, -0.2, 0.9).normalize();
        let w = Vec3A::new(-0.5, 0.4, 0.6).normalize();
        assert!((a.d(h) - ggx_d(0.3, h.z)).abs() < 1e-5 * ggx_d(0.3, h.z));
        assert!((a.lambda(w) - smith_lambda(0.3, w.z)).abs() < 1e-5);
        let pdf = visible_normal_pdf(w, h, 0.3);
        assert!((a.visible_normal_pdf(w, h) - pdf).abs() < 1e-5 * pdf);
        assert_eq!(a.sample_visible_normal(w, 0.3, 0.7), sample_visible_normal(w, 0.3, 0.3, 0.7));
    }

    #[test]
    fn hand_computed_values() {
        // at h = n, D = 1/(π α_x α_y)
        let a = Anisotropic { alpha_x: 0.5, alpha_y: 0.2 };
        assert!((a.d(Vec3A::Z) - 1.0 / (std::f32::consts::PI * 0.1)).abs() < 1e-4);
        // Λ along x sees α_x alone: w at 45° in the xz plane, tan² = 1
        let w = Vec3A::new(1.0, 0.0, 1.0).normalize();
        assert!((a.lambda(w) - 0.5 * ((1.0f32 + 0.25).sqrt() - 1.0)).abs() < 1e-6);
        // the extension's rule: strength 0 is isotropic, strength 1 makes α_x 1
        assert_eq!(Anisotropic::from_strength(0.25, 0.0), Anisotropic { alpha_x: 0.25, alpha_y: 0.25 });
        assert_eq!(Anisotropic::from_strength(0.25, 1.0).alpha_x, 1.0);
        assert_eq!(Anisotropic::from_strength(0.0, 0.5).alpha_y, ALPHA_DELTA);
    }

    #[test]
    fn d_integrates_to_one_over_projected_area() {
        for (ax, ay) in [(0.6f32, 0.05f32), (0.3, 0.2), (1.0, 0.1)] {
            let a = Anisotropic { alpha_x: ax, alpha_y: ay };
            let (nt, np) = (2000, 400);
            let mut s = 0.0f64;
            for i in 0..nt {
                let theta = (i as f64 + 0.5) / nt as f64 * std::f64::consts::FRAC_PI_2;
                for j in 0..np {
                    let phi = (j as f64 + 0.5) / np as f64 * 2.0 * std::f64::consts::PI;
                    let h = Vec3A::new(
                        (theta.sin() * phi.cos()) as f32,
                        (theta.sin() * phi.sin()) as f32,
                        theta.cos() as f32,
                    );
                    s += a.d(h) as f64 * theta.cos() * theta.sin();
                }
            }
            s *= std::f64::consts::FRAC_PI_2 / nt as f64 * 2.0 * std::f64::consts::PI / np as f64;
            assert!((s - 1.0).abs() < 5e-3, "α ({ax}, {ay}): {s}");
        }
    }
}
