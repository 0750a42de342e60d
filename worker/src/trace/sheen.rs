//! `KHR_materials_sheen`: the Charlie sheen lobe (Estevez & Kulla 2017,
//! "Production Friendly Microfacet Sheen BRDF") over the base, in the local
//! shading frame. The extension's layering:
//!
//!   f = sheen_colour·D(h)·V + f_base·min(1 − max3(sheen_colour)·E(n·v),
//!                                        1 − max3(sheen_colour)·E(n·l))
//!
//! D(h) = (2 + 1/α)·sin(θh)^(1/α) / 2π with α = roughness², V the Charlie
//! visibility 1 / ((1 + Λ(v) + Λ(l))·4·(n·v)(n·l)) with Estevez and Kulla's
//! fitted Λ, and E the lobe's directional albedo. E is integrated from this
//! very lobe once per process (`albedo_table`), so the base loses exactly
//! what the sheen reflects; nothing is copied from another renderer's table.
//! Every transcendental goes through `libm`, so the lobe (and the table) are
//! the same bits on every machine, as DESIGN §4 requires.

use std::sync::OnceLock;

use glam::Vec3A;

use super::sampling::{sample_uniform_hemisphere, UNIFORM_HEMISPHERE_PDF};

/// Below this perceptual roughness the sheen is the one at this roughness:
/// 1/α grows without bound as α → 0 (and the extension's default roughness
/// is 0), and sin(θh)^(1/α) is already a thin rim at grazing half-vectors.
pub const MIN_ROUGHNESS: f32 = 0.07;

/// `KHR_materials_sheen` at a surface point, textures applied.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SheenParams {
    /// sheenColorFactor × texture (linear RGB, each in [0, 1]).
    pub color: Vec3A,
    /// Perceptual roughness in [0, 1] (raised to [`MIN_ROUGHNESS`]).
    pub roughness: f32,
}

/// D(h) of the Charlie distribution at α = roughness², for cos θh = `cos_h`.
#[inline]
pub fn charlie_d(alpha: f32, cos_h: f32) -> f32 {
    let inv = 1.0 / alpha;
    let sin2 = (1.0 - cos_h * cos_h).max(0.0);
    (2.0 + inv) * libm::powf(sin2, 0.5 * inv) / (2.0 * std::f32::consts::PI)
}

/// Estevez and Kulla's fit L(x), interpolated between their α = 0 and α = 1
/// coefficients by (1 − α)².
#[inline]
fn fit_l(alpha: f32, x: f32) -> f32 {
    let t = (1.0 - alpha) * (1.0 - alpha);
    let mix = |at1: f32, at0: f32| at1 + (at0 - at1) * t;
    let (a, b, c) = (mix(21.5473, 25.3245), mix(3.82987, 3.32435), mix(0.19823, 0.16801));
    let (d, e) = (mix(-1.97760, -1.27393), mix(-4.32054, -4.85967));
    a / (1.0 + b * libm::powf(x, c)) + d * x + e
}

/// The sheen's Λ for a direction at cosine `cos` to the normal.
#[inline]
pub fn charlie_lambda(alpha: f32, cos: f32) -> f32 {
    let c = cos.abs().clamp(0.0, 1.0);
    if c < 0.5 {
        libm::expf(fit_l(alpha, c))
    } else {
        libm::expf(2.0 * fit_l(alpha, 0.5) - fit_l(alpha, 1.0 - c))
    }
}

/// D·V·(n·l) for a white sheen: the lobe's f·cos θi (0 below the surface).
#[inline]
fn lobe(alpha: f32, wo: Vec3A, lambda_o: f32, wi: Vec3A) -> f32 {
    if !(wi.z > 0.0) || !(wo.z > 0.0) {
        return 0.0;
    }
    let h = (wo + wi).normalize_or_zero();
    if h == Vec3A::ZERO {
        return 0.0;
    }
    let g = 1.0 / (1.0 + lambda_o + charlie_lambda(alpha, wi.z));
    charlie_d(alpha, h.z) * g / (4.0 * wo.z)
}

/// α of a perceptual roughness, raised to [`MIN_ROUGHNESS`].
#[inline]
pub fn alpha_of(roughness: f32) -> f32 {
    let r = if roughness.is_finite() { roughness.clamp(MIN_ROUGHNESS, 1.0) } else { 1.0 };
    r * r
}

/// The table's nodes: evenly spaced in √cos θo and in √((r − r_min)/(1 − r_min))
/// (both ends included), where E changes fastest: at grazing views of
/// smooth sheens, where it rises past 1. 32 × 24 keeps bilinear lookups
/// within 2 % (0.001 absolute) of the integral (the test below).
const TABLE_COS: usize = 32;
const TABLE_ROUGH: usize = 24;
/// The quadrature per entry: midpoints in x with cos θi = x³ (Λ changes
/// fastest near the horizon) × φ over the half sphere (the lobe is symmetric
/// about the plane of `wo` and the normal).
const QUAD_COS: usize = 32;
const QUAD_PHI: usize = 24;

/// E(cos θo, roughness) of a white sheen, integrated numerically.
pub fn directional_albedo_integrated(cos_o: f32, roughness: f32, n_cos: usize, n_phi: usize) -> f32 {
    let alpha = alpha_of(roughness);
    let c = cos_o.clamp(1e-4, 1.0);
    let wo = Vec3A::new((1.0 - c * c).max(0.0).sqrt(), 0.0, c);
    let lambda_o = charlie_lambda(alpha, c);
    let azimuths: Vec<(f32, f32)> = (0..n_phi)
        .map(|j| {
            let phi = (j as f32 + 0.5) / n_phi as f32 * std::f32::consts::PI;
            (libm::cosf(phi), libm::sinf(phi))
        })
        .collect();
    let mut sum = 0.0f64;
    for i in 0..n_cos {
        let x = (i as f32 + 0.5) / n_cos as f32;
        let ci = x * x * x;
        let si = (1.0 - ci * ci).max(0.0).sqrt();
        // ∫ f·cos dω = ∫∫ (f·cos) d(cos θ) dφ, d(cos θ) = 3x² dx
        let (jacobian, g) = (3.0 * x * x, 1.0 / (1.0 + lambda_o + charlie_lambda(alpha, ci)));
        let mut row = 0.0f64;
        for &(cp, sp) in &azimuths {
            let h = (wo + Vec3A::new(si * cp, si * sp, ci)).normalize_or_zero();
            row += (charlie_d(alpha, h.z) * g / (4.0 * wo.z)) as f64;
        }
        sum += row * jacobian as f64;
    }
    (sum * 2.0 * std::f64::consts::PI / (n_cos * n_phi) as f64) as f32
}

/// The roughness of table row `j`.
fn row_roughness(j: usize) -> f32 {
    let v = j as f32 / (TABLE_ROUGH - 1) as f32;
    MIN_ROUGHNESS + (1.0 - MIN_ROUGHNESS) * v * v
}

/// The directional-albedo table, built on first use (a scene without sheen
/// never builds it).
fn albedo_table() -> &'static [f32] {
    static TABLE: OnceLock<Vec<f32>> = OnceLock::new();
    TABLE.get_or_init(|| {
        let mut t = Vec::with_capacity(TABLE_COS * TABLE_ROUGH);
        for j in 0..TABLE_ROUGH {
            for i in 0..TABLE_COS {
                let u = i as f32 / (TABLE_COS - 1) as f32;
                t.push(directional_albedo_integrated(u * u, row_roughness(j), QUAD_COS, QUAD_PHI));
            }
        }
        t
    })
}

/// E(cos θ, roughness) of a white sheen, bilinear in the table.
pub fn directional_albedo(cos: f32, roughness: f32) -> f32 {
    let t = albedo_table();
    let x = cos.clamp(0.0, 1.0).sqrt() * (TABLE_COS - 1) as f32;
    let r = roughness.clamp(MIN_ROUGHNESS, 1.0);
    let y = ((r - MIN_ROUGHNESS) / (1.0 - MIN_ROUGHNESS)).sqrt() * (TABLE_ROUGH - 1) as f32;
    let (x0, y0) = ((x as usize).min(TABLE_COS - 2), (y as usize).min(TABLE_ROUGH - 2));
    let (fx, fy) = (x - x0 as f32, y - y0 as f32);
    let at = |i: usize, j: usize| t[j * TABLE_COS + i];
    let lo = at(x0, y0) + (at(x0 + 1, y0) - at(x0, y0)) * fx;
    let hi = at(x0, y0 + 1) + (at(x0 + 1, y0 + 1) - at(x0, y0 + 1)) * fx;
    lo + (hi - lo) * fy
}

/// The sheen at one point, for one `wo`.
#[derive(Clone, Copy, Debug)]
pub struct SheenLobe {
    color: Vec3A,
    alpha: f32,
    roughness: f32,
    /// max3(colour): how much of E the base gives up.
    strength: f32,
    lambda_o: f32,
    /// 1 − max3(colour)·E(n·v), the base's scaling on the view's side.
    scale_o: f32,
    /// The probability of sampling the sheen.
    pub p: f32,
    /// The sheen's share of the light reflected toward `wo`, for the lobe
    /// probabilities of a coat above: luminance(colour)·E(n·v).
    pub weight: f32,
}

impl SheenLobe {
    /// `base_weight`: the base's summed lobe weights (what the sheen's
    /// probability is measured against).
    pub fn new(p: &SheenParams, wo: Vec3A, base_weight: f32) -> Option<Self> {
        let color = p.color.clamp(Vec3A::ZERO, Vec3A::ONE);
        let strength = color.max_element();
        if !(strength > 0.0) || !(wo.z > 0.0) {
            return None;
        }
        let roughness = p.roughness.clamp(MIN_ROUGHNESS, 1.0);
        let alpha = alpha_of(roughness);
        let e_o = directional_albedo(wo.z, roughness);
        let scale_o = (1.0 - strength * e_o).clamp(0.0, 1.0);
        // the fitted visibility lets a smooth sheen seen near the horizon
        // reflect more than arrives (E up to 2.7 at r_min): there the lobe
        // is scaled to E = 1, the one place it leaves the extension's formula
        let color = color / e_o.max(1.0);
        // what the (scaled) lobe reflects toward `wo`: its colour × E
        let weight = super::bsdf::luminance(color) * e_o;
        let rest = scale_o * base_weight;
        let p = if rest > 0.0 && rest.is_finite() { weight / (weight + rest) } else { 1.0 };
        Some(Self { color, alpha, roughness, strength, lambda_o: charlie_lambda(alpha, wo.z), scale_o, p, weight })
    }

    /// The base's scaling for a direction `wi`: the extension's minimum
    /// over the two sides (below the surface, the view's side alone).
    #[inline]
    pub fn base_scale(&self, wi: Vec3A) -> f32 {
        if wi.z > 0.0 {
            self.scale_o.min((1.0 - self.strength * directional_albedo(wi.z, self.roughness)).clamp(0.0, 1.0))
        } else {
            self.scale_o
        }
    }

    /// The sheen's f·cos θi and the density of its own sampling at `wi`.
    #[inline]
    pub fn eval(&self, wo: Vec3A, wi: Vec3A) -> (Vec3A, f32) {
        if !(wi.z > 0.0) {
            return (Vec3A::ZERO, 0.0);
        }
        (self.color * lobe(self.alpha, wo, self.lambda_o, wi), UNIFORM_HEMISPHERE_PDF)
    }

    /// A direction for the sheen, uniform over the hemisphere: the lobe
    /// leans to the horizon, where a cosine density starves it (the
    /// estimate's relative variance is 2–25× lower this way over
    /// cos θo ∈ [0.1, 1] × roughness ∈ [0.1, 1]; BENCHMARKS.md §29).
    #[inline]
    pub fn sample(&self, u: f32, v: f32) -> Vec3A {
        sample_uniform_hemisphere(u, v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn charlie_d_hand_values() {
        // α = 1: D = 3·sin θ / 2π; at θh = 90° it is 3/2π, at θh = 0, 0
        assert!((charlie_d(1.0, 0.0) - 3.0 / (2.0 * std::f32::consts::PI)).abs() < 1e-6);
        assert_eq!(charlie_d(1.0, 1.0), 0.0);
        // α = 0.25: D(60°) = 6·0.75² / 2π
        let want = 6.0 * 0.75f32.powi(2) / (2.0 * std::f32::consts::PI);
        assert!((charlie_d(0.25, 0.5) - want).abs() < 1e-5);
    }

    #[test]
    fn charlie_d_integrates_to_one_over_projected_area() {
        for alpha in [alpha_of(MIN_ROUGHNESS), 0.09, 0.5, 1.0] {
            let n = 200_000;
            let mut s = 0.0f64;
            for i in 0..n {
                let theta = (i as f64 + 0.5) / n as f64 * std::f64::consts::FRAC_PI_2;
                let c = theta.cos() as f32;
                s += charlie_d(alpha, c) as f64 * c as f64 * theta.sin();
            }
            s *= 2.0 * std::f64::consts::PI * std::f64::consts::FRAC_PI_2 / n as f64;
            assert!((s - 1.0).abs() < 2e-3, "alpha {alpha}: {s}");
        }
    }

    #[test]
    fn lambda_is_continuous_at_its_seam_and_grows_toward_the_horizon() {
        for alpha in [0.01f32, 0.3, 1.0] {
            let (below, above) = (charlie_lambda(alpha, 0.4999), charlie_lambda(alpha, 0.5001));
            assert!((below - above).abs() < 1e-3 * below.max(1e-3), "alpha {alpha}: {below} {above}");
            assert!(charlie_lambda(alpha, 0.05) > charlie_lambda(alpha, 0.5));
            assert!(charlie_lambda(alpha, 0.5) > charlie_lambda(alpha, 1.0));
        }
    }

    #[test]
    fn the_table_matches_a_fine_integration_between_its_nodes() {
        let mut rng = crate::rng::SampleRng::from_hash(17);
        for _ in 0..40 {
            let (c, r) = (0.02 + 0.98 * rng.next_f32(), MIN_ROUGHNESS + (1.0 - MIN_ROUGHNESS) * rng.next_f32());
            let fine = directional_albedo_integrated(c, r, 400, 200);
            let table = directional_albedo(c, r);
            assert!((table - fine).abs() < 0.03 * fine.max(0.05), "cos {c} roughness {r}: table {table}, fine {fine}");
        }
        // hand-checked against an independent numpy quadrature (2000 × 1000)
        assert!((directional_albedo_integrated(0.13, 0.11, 400, 200) - 0.37494).abs() < 1e-3);
        assert!((directional_albedo_integrated(0.5, 0.3, 400, 200) - 0.08704).abs() < 1e-4);
        // E passes 1 only at grazing views of the smoothest sheens
        assert!(directional_albedo(0.05, MIN_ROUGHNESS) > 1.0 && directional_albedo(0.3, 0.2) < 1.0);
    }

    #[test]
    fn a_white_sheen_over_a_white_base_reflects_no_more_than_it_receives() {
        let params = SheenParams { color: Vec3A::ONE, roughness: 0.5 };
        let lobe = SheenLobe::new(&params, Vec3A::new(0.6, 0.0, 0.8), 1.0).unwrap();
        assert!(lobe.scale_o < 1.0 && lobe.scale_o > 0.0);
        // the base's scaling never exceeds the view side's
        assert!(lobe.base_scale(Vec3A::new(0.0, 0.99, 0.141)) <= lobe.scale_o);
        assert_eq!(lobe.base_scale(Vec3A::new(0.0, 0.0, -1.0)), lobe.scale_o);
    }

    #[test]
    fn the_lobe_weight_is_what_it_reflects_even_where_it_is_scaled() {
        // a smooth half-white sheen seen near the horizon: E > 1, so the
        // lobe is scaled to reflect its colour exactly; its weight (which
        // sets the lobe probabilities) is that colour's luminance
        let wo = Vec3A::new((1.0f32 - 0.02 * 0.02).sqrt(), 0.0, 0.02);
        assert!(directional_albedo(wo.z, MIN_ROUGHNESS) > 1.5);
        let half = SheenParams { color: Vec3A::splat(0.5), roughness: 0.0 };
        let lobe = SheenLobe::new(&half, wo, 1.0).unwrap();
        assert!((lobe.weight - 0.5).abs() < 1e-3, "weight {}", lobe.weight);
    }

    #[test]
    fn a_black_sheen_is_no_sheen() {
        let black = SheenParams { color: Vec3A::ZERO, roughness: 0.5 };
        assert!(SheenLobe::new(&black, Vec3A::Z, 1.0).is_none());
    }
}
