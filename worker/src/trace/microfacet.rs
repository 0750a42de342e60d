//! The GGX (Trowbridge–Reitz) microfacet distribution, isotropic, in the
//! local shading frame (z = normal): D, Smith's height-correlated masking,
//! visible-normal sampling (Heitz 2018) and its pdf, and Fresnel terms.
//! Pure functions; the glTF BSDF in [`super::bsdf`] is built from them.

use glam::Vec3A;

/// Below this α (roughness below ≈ 0.03) a lobe is treated as its delta
/// limit, as pbrt-v4 does: a GGX that narrow cannot be sampled or
/// evaluated usefully in f32, and the mirror is what it converges to.
pub const ALPHA_DELTA: f32 = 1e-3;

/// D(h) = α² / (π ((n·h)²(α² − 1) + 1)²).
#[inline]
pub fn ggx_d(alpha: f32, cos_h: f32) -> f32 {
    if cos_h <= 0.0 {
        return 0.0;
    }
    let a2 = alpha * alpha;
    let t = cos_h * cos_h * (a2 - 1.0) + 1.0;
    a2 / (std::f32::consts::PI * t * t)
}

/// Smith's Λ for direction cosine `cos` (to the normal).
#[inline]
pub fn smith_lambda(alpha: f32, cos: f32) -> f32 {
    let c2 = cos * cos;
    if c2 <= 0.0 {
        return f32::INFINITY;
    }
    let tan2 = (1.0 - c2).max(0.0) / c2;
    0.5 * ((1.0 + alpha * alpha * tan2).sqrt() - 1.0)
}

/// G1(w) = 1 / (1 + Λ(w)).
#[inline]
pub fn smith_g1(alpha: f32, cos: f32) -> f32 {
    1.0 / (1.0 + smith_lambda(alpha, cos))
}

/// Height-correlated G2(wo, wi) = 1 / (1 + Λ(wo) + Λ(wi)).
#[inline]
pub fn smith_g2(alpha: f32, cos_o: f32, cos_i: f32) -> f32 {
    1.0 / (1.0 + smith_lambda(alpha, cos_o) + smith_lambda(alpha, cos_i))
}

/// A visible normal for `wo` (wo.z > 0): h with density
/// G1(wo)·max(0, wo·h)·D(h) / wo.z.
#[inline]
pub fn sample_visible_normal(wo: Vec3A, alpha: f32, u: f32, v: f32) -> Vec3A {
    sample_visible_normal_xy(wo, alpha, alpha, u, v)
}

/// [`sample_visible_normal`] with its own α along x and along y
/// (anisotropic GGX, [`super::anisotropy`]).
#[inline(always)]
pub fn sample_visible_normal_xy(wo: Vec3A, alpha_x: f32, alpha_y: f32, u: f32, v: f32) -> Vec3A {
    // stretch the view direction to the unit-roughness configuration
    let vh = Vec3A::new(alpha_x * wo.x, alpha_y * wo.y, wo.z).normalize();
    let lensq = vh.x * vh.x + vh.y * vh.y;
    let t1 = if lensq > 0.0 { Vec3A::new(-vh.y, vh.x, 0.0) / lensq.sqrt() } else { Vec3A::X };
    let t2 = vh.cross(t1);
    // a point on the projected disk, warped to the visible half
    let r = u.sqrt();
    let phi = 2.0 * std::f32::consts::PI * v;
    let p1 = r * libm::cosf(phi);
    let s = 0.5 * (1.0 + vh.z);
    let p2 = (1.0 - s) * (1.0 - p1 * p1).max(0.0).sqrt() + s * r * libm::sinf(phi);
    let nh = t1 * p1 + t2 * p2 + vh * (1.0 - p1 * p1 - p2 * p2).max(0.0).sqrt();
    // unstretch
    Vec3A::new(alpha_x * nh.x, alpha_y * nh.y, nh.z.max(1e-7)).normalize()
}

/// Density of [`sample_visible_normal`] at h.
#[inline]
pub fn visible_normal_pdf(wo: Vec3A, h: Vec3A, alpha: f32) -> f32 {
    let cos_oh = wo.dot(h);
    if cos_oh <= 0.0 || wo.z <= 0.0 {
        return 0.0;
    }
    smith_g1(alpha, wo.z) * cos_oh * ggx_d(alpha, h.z) / wo.z
}

/// Schlick's Fresnel, F0 + (1 − F0)(1 − cos)⁵, per channel.
#[inline]
pub fn schlick(f0: Vec3A, cos: f32) -> Vec3A {
    let m = (1.0 - cos).clamp(0.0, 1.0);
    let m5 = (m * m) * (m * m) * m;
    f0 + (Vec3A::ONE - f0) * m5
}

/// Schlick's Fresnel for a dielectric seen from a medium of relative index
/// `eta` (= n_transmitted / n_incident): past the critical angle it is 1
/// (total internal reflection), and from the denser side it uses the
/// transmitted cosine, where Schlick's form is accurate.
#[inline]
pub fn schlick_dielectric(f0: f32, cos: f32, eta: f32) -> f32 {
    let mut c = cos.clamp(0.0, 1.0);
    if eta < 1.0 {
        let sin2_t = (1.0 - c * c) / (eta * eta);
        if sin2_t >= 1.0 {
            return 1.0;
        }
        c = (1.0 - sin2_t).sqrt();
    }
    let m = 1.0 - c;
    let m5 = (m * m) * (m * m) * m;
    f0 + (1.0 - f0) * m5
}

/// The direction refracted from `wo` through the microfacet `h` (wo·h > 0)
/// into a medium of relative index `eta`; None under total internal reflection.
#[inline]
pub fn refract(wo: Vec3A, h: Vec3A, eta: f32) -> Option<Vec3A> {
    let cos_i = wo.dot(h);
    let sin2_t = (1.0 - cos_i * cos_i).max(0.0) / (eta * eta);
    if sin2_t >= 1.0 {
        return None;
    }
    let cos_t = (1.0 - sin2_t).sqrt();
    Some((-wo / eta + h * (cos_i / eta - cos_t)).normalize())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn d_integrates_to_one_over_projected_area() {
        // ∫ D(h) cos θh dω = 1, numerically over θ
        for alpha in [0.05f32, 0.3, 1.0] {
            let n = 20000;
            let mut s = 0.0f64;
            for i in 0..n {
                let theta = (i as f64 + 0.5) / n as f64 * std::f64::consts::FRAC_PI_2;
                let c = theta.cos() as f32;
                s += ggx_d(alpha, c) as f64 * c as f64 * theta.sin() * 2.0 * std::f64::consts::PI;
            }
            s *= std::f64::consts::FRAC_PI_2 / n as f64;
            assert!((s - 1.0).abs() < 2e-3, "alpha {alpha}: {s}");
        }
    }

    #[test]
    fn hand_computed_values() {
        // α = 1: D = 1/π everywhere on the hemisphere
        assert!((ggx_d(1.0, 0.3) - std::f32::consts::FRAC_1_PI).abs() < 1e-6);
        // Λ = 0 at normal incidence
        assert_eq!(smith_lambda(0.5, 1.0), 0.0);
        // α = 1, θ = 60°: tan² = 3, Λ = (√4 − 1)/2 = 0.5
        assert!((smith_lambda(1.0, 0.5) - 0.5).abs() < 1e-6);
        assert_eq!(schlick(Vec3A::ONE, 0.2), Vec3A::ONE);
        assert!((schlick(Vec3A::splat(0.04), 1.0).x - 0.04).abs() < 1e-7);
        // TIR from glass (eta = 1/1.5) beyond 41.8°
        assert_eq!(schlick_dielectric(0.04, 0.5, 1.0 / 1.5), 1.0);
        assert!(schlick_dielectric(0.04, 1.0, 1.0 / 1.5) < 0.05);
    }

    #[test]
    fn refraction_obeys_snell() {
        let wo = Vec3A::new(0.6, 0.0, 0.8);
        let t = refract(wo, Vec3A::Z, 1.5).unwrap();
        // sin θt = sin θi / 1.5
        assert!((t.x.abs() - 0.6 / 1.5).abs() < 1e-6 && t.z < 0.0);
        assert!(refract(Vec3A::new(0.8, 0.0, 0.6), Vec3A::Z, 1.0 / 1.5).is_none());
    }
}
