//! Warps from the unit square and the MIS heuristic. Pure functions.
//!
//! Trigonometry comes from `libm` (pure Rust), not the platform's C library,
//! so that every machine computes the same bits (DESIGN §6).

use glam::Vec3A;

/// Cosine-weighted direction on the hemisphere around +Z (Malley's method on
/// the concentric disk). pdf = cos θ / π.
#[inline]
pub fn sample_cosine_hemisphere(u: f32, v: f32) -> Vec3A {
    let (dx, dy) = sample_concentric_disk(u, v);
    let z = (1.0 - dx * dx - dy * dy).max(0.0).sqrt();
    Vec3A::new(dx, dy, z)
}

#[inline]
pub fn cosine_hemisphere_pdf(cos_theta: f32) -> f32 {
    cos_theta.max(0.0) * std::f32::consts::FRAC_1_PI
}

/// Uniform direction on the hemisphere around +Z: the concentric disk
/// lifted by the area-preserving map z = 1 − r² (so strata stay strata).
/// pdf = 1 / 2π.
#[inline]
pub fn sample_uniform_hemisphere(u: f32, v: f32) -> Vec3A {
    let (dx, dy) = sample_concentric_disk(u, v);
    let r2 = dx * dx + dy * dy;
    let s = (2.0 - r2).max(0.0).sqrt();
    Vec3A::new(dx * s, dy * s, (1.0 - r2).max(0.0))
}

pub const UNIFORM_HEMISPHERE_PDF: f32 = 0.5 * std::f32::consts::FRAC_1_PI;

/// Shirley–Chiu concentric map of [0,1)² onto the unit disk.
#[inline]
pub fn sample_concentric_disk(u: f32, v: f32) -> (f32, f32) {
    let a = 2.0 * u - 1.0;
    let b = 2.0 * v - 1.0;
    if a == 0.0 && b == 0.0 {
        return (0.0, 0.0);
    }
    let (r, theta) = if a.abs() > b.abs() {
        (a, std::f32::consts::FRAC_PI_4 * (b / a))
    } else {
        (b, std::f32::consts::FRAC_PI_2 - std::f32::consts::FRAC_PI_4 * (a / b))
    };
    (r * libm::cosf(theta), r * libm::sinf(theta))
}

/// Uniform point on a triangle, as barycentrics (b1, b2) of v1 and v2
/// (Heitz's low-distortion square-to-triangle map).
#[inline]
pub fn sample_uniform_triangle(u: f32, v: f32) -> (f32, f32) {
    if v > u {
        let b1 = u * 0.5;
        (b1, v - b1)
    } else {
        let b2 = v * 0.5;
        (u - b2, b2)
    }
}

/// Veach's power heuristic with β = 2: w = f² / (f² + g²). Both pdfs are
/// finite and non-negative; returns 0 when both are 0.
#[inline]
pub fn power_heuristic(f: f32, g: f32) -> f32 {
    let f2 = f * f;
    let g2 = g * g;
    if f2 + g2 > 0.0 {
        f2 / (f2 + g2)
    } else {
        0.0
    }
}

/// An orthonormal frame around a unit normal (Duff et al. 2017, branchless).
#[inline]
pub fn frame_from_normal(n: Vec3A) -> (Vec3A, Vec3A) {
    let sign = 1.0f32.copysign(n.z);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    let t = Vec3A::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x);
    let bt = Vec3A::new(b, sign + n.y * n.y * a, -n.y);
    (t, bt)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SampleRng;

    #[test]
    fn cosine_samples_are_unit_and_upper() {
        let mut r = SampleRng::from_hash(1);
        for _ in 0..10_000 {
            let (u, v) = r.next_2d();
            let d = sample_cosine_hemisphere(u, v);
            assert!((d.length() - 1.0).abs() < 1e-5);
            assert!(d.z >= 0.0);
        }
    }

    #[test]
    fn cosine_pdf_integrates_to_one() {
        // E[1/pdf] over cosine samples of the hemisphere = its solid angle 2π
        let mut r = SampleRng::from_hash(2);
        let n = 200_000;
        let mut acc = 0.0f64;
        for _ in 0..n {
            let (u, v) = r.next_2d();
            let d = sample_cosine_hemisphere(u, v);
            let pdf = cosine_hemisphere_pdf(d.z);
            if pdf > 0.0 {
                acc += 1.0 / pdf as f64;
            }
        }
        let est = acc / n as f64;
        let two_pi = 2.0 * std::f64::consts::PI;
        assert!((est - two_pi).abs() / two_pi < 0.02, "estimate {est}");
    }

    #[test]
    fn uniform_hemisphere_samples_are_unit_upper_and_uniform() {
        // uniform: the mean of z is 1/2 and a quarter of the samples lie above z = 3/4
        let mut r = SampleRng::from_hash(4);
        let n = 200_000;
        let (mut z_sum, mut high) = (0.0f64, 0usize);
        for _ in 0..n {
            let (u, v) = r.next_2d();
            let d = sample_uniform_hemisphere(u, v);
            assert!((d.length() - 1.0).abs() < 1e-5 && d.z >= 0.0, "{d}");
            z_sum += d.z as f64;
            high += (d.z > 0.75) as usize;
        }
        assert!((z_sum / n as f64 - 0.5).abs() < 0.005);
        assert!((high as f64 / n as f64 - 0.25).abs() < 0.005);
    }

    #[test]
    fn triangle_samples_inside_and_uniform() {
        let mut r = SampleRng::from_hash(3);
        let n = 100_000;
        let mut mean = (0.0f64, 0.0f64);
        for _ in 0..n {
            let (u, v) = r.next_2d();
            let (b1, b2) = sample_uniform_triangle(u, v);
            assert!(b1 >= 0.0 && b2 >= 0.0 && b1 + b2 <= 1.0 + 1e-6);
            mean.0 += b1 as f64;
            mean.1 += b2 as f64;
        }
        // the centroid has barycentrics (1/3, 1/3)
        assert!((mean.0 / n as f64 - 1.0 / 3.0).abs() < 0.005);
        assert!((mean.1 / n as f64 - 1.0 / 3.0).abs() < 0.005);
    }

    #[test]
    fn power_heuristic_values() {
        assert_eq!(power_heuristic(1.0, 1.0), 0.5);
        assert_eq!(power_heuristic(0.0, 0.0), 0.0);
        assert!((power_heuristic(3.0, 1.0) - 0.9).abs() < 1e-6);
    }

    #[test]
    fn frame_is_orthonormal() {
        for n in [Vec3A::Z, -Vec3A::Z, Vec3A::X, Vec3A::new(0.3, -0.5, 0.8).normalize()] {
            let (t, b) = frame_from_normal(n);
            assert!(t.dot(n).abs() < 1e-5 && b.dot(n).abs() < 1e-5 && t.dot(b).abs() < 1e-5);
            assert!((t.length() - 1.0).abs() < 1e-5 && (b.length() - 1.0).abs() < 1e-5);
        }
    }
}
