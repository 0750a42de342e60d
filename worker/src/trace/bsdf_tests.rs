//! The BSDF's tests: a χ² goodness-of-fit test of `sample` against `pdf`
//! for every lobe and a spread of (roughness, metallic, angle) settings (the
//! way pbrt-v4 and Mitsuba test theirs), reciprocity, and a white furnace
//! that documents the single-scattering energy loss.

use super::*;
use crate::rng::SampleRng;

fn params(roughness: f32, metallic: f32) -> PbrParams {
    PbrParams {
        base: Vec3A::new(0.8, 0.6, 0.4),
        metallic,
        alpha: alpha_from_roughness(roughness),
        f0: Vec3A::splat(f0_from_ior(1.5)),
        specular: 1.0,
        transmission: 0.0,
        ior: 1.5,
        thin: false,
    }
}

fn wo_at(theta_deg: f32) -> Vec3A {
    let t = theta_deg.to_radians();
    Vec3A::new(libm::sinf(t), 0.0, libm::cosf(t))
}

/// Direction of spherical bin coordinates (θ from +z, φ).
fn dir(theta: f64, phi: f64) -> Vec3A {
    Vec3A::new((theta.sin() * phi.cos()) as f32, (theta.sin() * phi.sin()) as f32, theta.cos() as f32)
}

/// P(χ²_k ≥ x) by the Wilson–Hilferty normal approximation.
fn chi2_p_value(x: f64, k: f64) -> f64 {
    let z = ((x / k).powf(1.0 / 3.0) - (1.0 - 2.0 / (9.0 * k))) / (2.0 / (9.0 * k)).sqrt();
    0.5 * libm::erfc(z / std::f64::consts::SQRT_2)
}

/// χ² test of the sampled directions against ∫pdf over a θ×φ grid of the
/// whole sphere; returns the p-value.
fn chi2(bsdf: &Bsdf, seed: u64) -> f64 {
    const NT: usize = 16;
    const NP: usize = 32;
    const N: usize = 200_000;
    let mut observed = vec![0f64; NT * NP];
    let mut rng = SampleRng::from_hash(seed);
    for _ in 0..N {
        let (a, b, c) = (rng.next_f32(), rng.next_f32(), rng.next_f32());
        if let Some(s) = bsdf.sample(a, b, c) {
            assert!(!s.delta, "a smooth configuration produced a delta sample");
            let w = s.wi.normalize();
            let theta = (w.z as f64).clamp(-1.0, 1.0).acos();
            let phi = (w.y as f64).atan2(w.x as f64).rem_euclid(2.0 * std::f64::consts::PI);
            let i = ((theta / std::f64::consts::PI * NT as f64) as usize).min(NT - 1);
            let j = ((phi / (2.0 * std::f64::consts::PI) * NP as f64) as usize).min(NP - 1);
            observed[i * NP + j] += 1.0;
        }
    }
    // expected counts: Simpson-free midpoint integration, 12×12 per bin
    // narrow lobes need a finer grid to integrate the pdf accurately
    let narrow = bsdf.p.alpha < 0.05
        || bsdf.coat.is_some_and(|c| c.alpha < 0.05)
        || bsdf.aniso.is_some_and(|a| a.alpha_x.min(a.alpha_y) < 0.05);
    let sub = if narrow { 160 } else { 12 };
    let (dt, dp) = (std::f64::consts::PI / NT as f64, 2.0 * std::f64::consts::PI / NP as f64);
    let mut expected = vec![0f64; NT * NP];
    for i in 0..NT {
        for j in 0..NP {
            let mut s = 0.0;
            for a in 0..sub {
                for b in 0..sub {
                    let theta = (i as f64 + (a as f64 + 0.5) / sub as f64) * dt;
                    let phi = (j as f64 + (b as f64 + 0.5) / sub as f64) * dp;
                    s += bsdf.eval(dir(theta, phi)).1 as f64 * theta.sin();
                }
            }
            expected[i * NP + j] = s * dt * dp / (sub * sub) as f64 * N as f64;
        }
    }
    if std::env::var("CHI2_DEBUG").is_ok() {
        let mut v: Vec<(f64, usize)> = observed
            .iter()
            .zip(&expected)
            .enumerate()
            .map(|(i, (o, e))| ((o - e).abs() / e.max(1.0).sqrt(), i))
            .collect();
        v.sort_by(|a, b| b.0.partial_cmp(&a.0).unwrap());
        for (d, i) in v.iter().take(6) {
            eprintln!("bin θ{} φ{}: observed {} expected {:.1} ({d:.1}σ)", i / NP, i % NP, observed[*i], expected[*i]);
        }
        eprintln!("total observed {} expected {:.1}", observed.iter().sum::<f64>(), expected.iter().sum::<f64>());
    }
    // pool bins with too few expected samples (the usual rule: ≥ 5)
    let (mut stat, mut dof) = (0.0, 0.0);
    let (mut pool_o, mut pool_e) = (0.0, 0.0);
    for (o, e) in observed.iter().zip(&expected) {
        if *e < 5.0 {
            pool_o += o;
            pool_e += e;
        } else {
            stat += (o - e) * (o - e) / e;
            dof += 1.0;
        }
    }
    if pool_e >= 5.0 {
        stat += (pool_o - pool_e) * (pool_o - pool_e) / pool_e;
        dof += 1.0;
    } else {
        assert!(pool_o < 5.0 + 10.0 * pool_e.max(1.0), "{pool_o} samples where the pdf expects {pool_e}");
    }
    chi2_p_value(stat, (dof - 1.0f64).max(1.0))
}

fn assert_fits(p: PbrParams, theta: f32, entering: bool, what: &str) {
    let bsdf = Bsdf::new(p, wo_at(theta), entering);
    let pv = chi2(&bsdf, (theta as u64) * 7919 + (p.alpha * 1e4) as u64);
    // many tests run: reject only at a Bonferroni-style 1e-4
    assert!(pv > 1e-4, "{what} (roughness² {}, metallic {}, θ {theta}°): χ² p-value {pv:e}", p.alpha, p.metallic);
}

#[test]
fn chi2_reflection_lobes() {
    for &roughness in &[0.1f32, 0.3, 0.6, 1.0] {
        for &theta in &[5.0f32, 45.0, 80.0] {
            assert_fits(params(roughness, 1.0), theta, true, "conductor");
            assert_fits(params(roughness, 0.0), theta, true, "dielectric layer + diffuse");
            assert_fits(params(roughness, 0.5), theta, true, "metallic mix");
        }
    }
    // the diffuse lobe alone (specular weight 0: pure Lambert)
    let lambert = PbrParams { specular: 0.0, ..params(1.0, 0.0) };
    assert_fits(lambert, 30.0, true, "Lambert");
}

#[test]
fn chi2_transmission_lobes() {
    for &roughness in &[0.2f32, 0.5] {
        for &theta in &[10.0f32, 50.0] {
            let thin = PbrParams { transmission: 1.0, thin: true, ..params(roughness, 0.0) };
            assert_fits(thin, theta, true, "thin-walled transmission");
            let solid = PbrParams { transmission: 1.0, thin: false, ..params(roughness, 0.0) };
            assert_fits(solid, theta, true, "refraction entering");
            assert_fits(solid, theta, false, "refraction leaving");
        }
    }
}

#[test]
fn reciprocity() {
    let mut rng = SampleRng::from_hash(3);
    for &(roughness, metallic) in &[(0.3f32, 0.0f32), (0.7, 1.0), (0.5, 0.4)] {
        for _ in 0..200 {
            let a = crate::trace::sampling::sample_cosine_hemisphere(rng.next_f32(), rng.next_f32());
            let b = crate::trace::sampling::sample_cosine_hemisphere(rng.next_f32(), rng.next_f32());
            if a.z < 1e-3 || b.z < 1e-3 {
                continue;
            }
            let p = params(roughness, metallic);
            let fab = Bsdf::new(p, a, true).eval(b).0 / b.z;
            let fba = Bsdf::new(p, b, true).eval(a).0 / a.z;
            assert!((fab - fba).abs().max_element() <= 1e-4 * fab.max_element().max(1e-3), "{fab} vs {fba}");
        }
    }
}

/// Albedo ∫ f cos dωi by sampling, for a white surface.
fn albedo(p: PbrParams, theta: f32) -> f32 {
    albedo_of(&Bsdf::new(p, wo_at(theta), true))
}

fn albedo_of(bsdf: &Bsdf) -> f32 {
    let mut rng = SampleRng::from_hash(11);
    let n = 100_000;
    let mut sum = 0.0f64;
    for _ in 0..n {
        if let Some(s) = bsdf.sample(rng.next_f32(), rng.next_f32(), rng.next_f32()) {
            sum += s.weight.x as f64;
        }
    }
    (sum / n as f64) as f32
}

#[test]
fn white_furnace_documents_single_scattering_loss() {
    let white = |roughness, metallic| PbrParams { base: Vec3A::ONE, ..params(roughness, metallic) };
    // the smooth mirror keeps everything; rough metal loses what multiple
    // scattering between microfacets would return (up to ~40 % at α = 1)
    assert!((albedo(white(0.0, 1.0), 30.0) - 1.0).abs() < 1e-6);
    let rough_metal = albedo(white(1.0, 1.0), 30.0);
    // (Kulla & Conty 2017: GGX loses up to ~60 % at α = 1)
    assert!(rough_metal < 0.6 && rough_metal > 0.25, "rough metal albedo {rough_metal}");
    let mid_metal = albedo(white(0.5, 1.0), 30.0);
    assert!(mid_metal < 1.0 && mid_metal > rough_metal, "roughness 0.5 metal albedo {mid_metal}");
    // metals never create energy; the glTF dielectric layer weighs its
    // diffuse base by 1 − F(v·h) per light direction rather than by the
    // layer's albedo, so a white plastic can reflect a few percent more than
    // it receives at grazing view: a property of Appendix B's model
    for r in [0.1f32, 0.3, 0.6, 1.0] {
        for t in [0.0f32, 60.0, 85.0] {
            let metal = albedo(white(r, 1.0), t);
            assert!(metal <= 1.005, "roughness {r} metal θ {t}: albedo {metal}");
            // up to +8 % to 60°, and far more at 85° (F(n·v) ≈ 0.65 there while
            // the diffuse base keeps ≈ 1 − F(v·h) ≈ 0.96): Appendix B as written
            let plastic = albedo(white(r, 0.0), t);
            let bound = if t <= 60.0 { 1.08 } else { 1.7 };
            assert!(plastic <= bound, "roughness {r} plastic θ {t}: albedo {plastic}");
        }
    }
}

#[test]
fn extremes_stay_finite() {
    // roughness 0, 1e-6 and 1 at normal and grazing incidence
    for r in [0.0f32, 1e-6, 1.0] {
        for cos in [1.0f32, 1e-6] {
            let wo = Vec3A::new((1.0 - cos * cos).sqrt(), 0.0, cos);
            for m in [0.0f32, 1.0] {
                let b = Bsdf::new(params(r, m), wo, true);
                let mut rng = SampleRng::from_hash(5);
                for _ in 0..1000 {
                    if let Some(s) = b.sample(rng.next_f32(), rng.next_f32(), rng.next_f32()) {
                        assert!(s.weight.is_finite() && s.weight.min_element() >= 0.0, "{s:?}");
                        let (f, pdf) = b.eval(s.wi);
                        assert!(f.is_finite() && pdf.is_finite());
                    }
                }
            }
        }
    }
}

#[test]
fn lambert_special_case_is_exact() {
    // specular 0, metallic 0: f = base/π, sampled with weight = base
    let p = PbrParams { specular: 0.0, ..params(1.0, 0.0) };
    let b = Bsdf::new(p, wo_at(40.0), true);
    assert_eq!(b.lobe_probabilities(), [0.0, 1.0, 0.0]);
    let s = b.sample(0.5, 0.3, 0.6).unwrap();
    assert!((s.weight - p.base).abs().max_element() < 1e-5);
}

/// The BSDF under a clear coat alone.
fn coated(p: PbrParams, coat: CoatParams, wo: Vec3A, entering: bool) -> Bsdf {
    layered(p, None, Some(coat), wo, entering)
}

/// A coat of `weight` and roughness `roughness` about the shading normal.
fn coat(weight: f32, roughness: f32) -> CoatParams {
    CoatParams { weight, alpha: alpha_from_roughness(roughness), normal: Vec3A::Z }
}

fn assert_coated_fits(p: PbrParams, c: CoatParams, theta: f32, what: &str) {
    let bsdf = coated(p, c, wo_at(theta), true);
    let pv = chi2(&bsdf, (theta as u64) * 104_729 + (c.alpha * 1e4) as u64);
    assert!(pv > 1e-4, "{what} (coat roughness² {}, θ {theta}°): χ² p-value {pv:e}", c.alpha);
}

#[test]
fn chi2_clearcoat_lobes() {
    for &cr in &[0.1f32, 0.4] {
        for &theta in &[5.0f32, 60.0] {
            assert_coated_fits(params(0.6, 0.0), coat(1.0, cr), theta, "coat over plastic");
            assert_coated_fits(params(0.3, 1.0), coat(0.5, cr), theta, "half a coat over metal");
            // the coat about its own normal, tilted 20° from the shading normal
            let t = 20f32.to_radians();
            let tilted = CoatParams { normal: Vec3A::new(libm::sinf(t), 0.0, libm::cosf(t)), ..coat(1.0, cr) };
            assert_coated_fits(params(0.8, 0.0), tilted, theta, "coat with its own normal");
        }
    }
}

#[test]
fn a_smooth_coat_reflects_its_fresnel_share() {
    // over a black Lambert base the only light is the coat's mirror: its
    // weight is exactly c·F_c(cos θo) = c·(0.04 + 0.96·(1 − cos θo)⁵)
    let black = PbrParams { base: Vec3A::ZERO, specular: 0.0, ..params(1.0, 0.0) };
    for (theta, weight) in [(0.0f32, 1.0f32), (60.0, 1.0), (60.0, 0.5)] {
        let b = coated(black, coat(weight, 0.0), wo_at(theta), true);
        assert_eq!(b.coat_probability(), 1.0);
        let s = b.sample(0.3, 0.5, 0.5).unwrap();
        let cos = libm::cosf(theta.to_radians());
        let want = weight * (0.04 + 0.96 * (1.0 - cos).powi(5));
        assert!(s.delta && (s.weight.x - want).abs() < 1e-6, "θ {theta}, coat {weight}: {s:?} against {want}");
        assert!((s.wi - Vec3A::new(-wo_at(theta).x, 0.0, wo_at(theta).z)).length() < 1e-6);
    }
}

#[test]
fn a_coat_takes_from_the_base_what_it_reflects() {
    // white Lambert under a smooth coat: (1 − c·F_c) of the diffuse plus
    // c·F_c of the mirror sums to 1 at every angle (albedo by sampling)
    let white = PbrParams { base: Vec3A::ONE, specular: 0.0, ..params(1.0, 0.0) };
    for theta in [0.0f32, 45.0, 80.0] {
        let a = albedo_of(&coated(white, coat(1.0, 0.0), wo_at(theta), true));
        assert!((a - 1.0).abs() < 2e-3, "θ {theta}: albedo {a}");
    }
    // a rough coat loses what single scattering loses, never more than it has
    for cr in [0.3f32, 1.0] {
        for theta in [0.0f32, 60.0, 85.0] {
            let metal = PbrParams { base: Vec3A::ONE, ..params(0.5, 1.0) };
            let a = albedo_of(&coated(metal, coat(1.0, cr), wo_at(theta), true));
            assert!(a <= 1.005 && a > 0.3, "coat roughness {cr} over metal, θ {theta}: albedo {a}");
        }
    }
    // weight 0 is the material without a coat, bit for bit
    let p = params(0.4, 0.3);
    let (a, b) = (Bsdf::new(p, wo_at(30.0), true), coated(p, coat(0.0, 0.2), wo_at(30.0), true));
    let wi = Vec3A::new(-0.5, 0.3, 0.81).normalize();
    assert_eq!(a.eval(wi), b.eval(wi));
    assert_eq!(a.sample(0.7, 0.2, 0.9).map(|s| s.weight), b.sample(0.7, 0.2, 0.9).map(|s| s.weight));
}

#[test]
fn a_coat_normal_facing_away_shows_no_coat() {
    let away = CoatParams { normal: Vec3A::new(-0.8, 0.0, -0.6), ..coat(1.0, 0.2) };
    let b = coated(params(0.5, 0.0), away, wo_at(30.0), true);
    assert_eq!(b.coat_probability(), 0.0);
    let plain = Bsdf::new(params(0.5, 0.0), wo_at(30.0), true);
    assert_eq!(b.eval(wo_at(10.0)), plain.eval(wo_at(10.0)));
}

/// The BSDF with a sheen and a coat, both optional, seen from `wo`.
fn layered(p: PbrParams, sheen: Option<SheenParams>, coat: Option<CoatParams>, wo: Vec3A, entering: bool) -> Bsdf {
    Bsdf::layered(p, &Layers { sheen, coat, ..Layers::default() }, wo, entering)
}

fn sheen(color: f32, roughness: f32) -> Option<SheenParams> {
    Some(SheenParams { color: Vec3A::new(color, color * 0.8, color * 0.6), roughness })
}

#[test]
fn chi2_sheen_lobes() {
    for &sr in &[0.0f32, 0.3, 0.8] {
        for &theta in &[5.0f32, 60.0, 85.0] {
            let seed = (theta as u64) * 15_485_863 + (sr * 1e3) as u64;
            let over_plastic = layered(params(0.6, 0.0), sheen(1.0, sr), None, wo_at(theta), true);
            assert!(chi2(&over_plastic, seed) > 1e-4, "sheen {sr} over plastic, θ {theta}°");
            if theta < 80.0 {
                // (the grid that integrates the pdf is too coarse for a
                // metal's and a coat's grazing mirror peaks, as in the coat's test)
                let coated = layered(params(0.4, 1.0), sheen(0.7, sr), Some(coat(0.8, 0.3)), wo_at(theta), true);
                assert!(chi2(&coated, seed + 1) > 1e-4, "sheen {sr} over metal under a coat, θ {theta}°");
            }
        }
    }
}

#[test]
fn sheen_is_reciprocal() {
    // away from the horizon, where the lobe keeps the extension's formula
    // (near it a smooth sheen is scaled to albedo 1, which is not reciprocal)
    let mut rng = SampleRng::from_hash(5);
    for &(sr, roughness, metallic) in &[(0.2f32, 0.5f32, 0.0f32), (0.7, 0.3, 1.0)] {
        for _ in 0..200 {
            let a = crate::trace::sampling::sample_cosine_hemisphere(rng.next_f32(), rng.next_f32());
            let b = crate::trace::sampling::sample_cosine_hemisphere(rng.next_f32(), rng.next_f32());
            if a.z < 0.2 || b.z < 0.2 {
                continue;
            }
            let p = params(roughness, metallic);
            let fab = layered(p, sheen(1.0, sr), None, a, true).eval(b).0 / b.z;
            let fba = layered(p, sheen(1.0, sr), None, b, true).eval(a).0 / a.z;
            assert!((fab - fba).abs().max_element() <= 1e-4 * fab.max_element().max(1e-3), "{fab} vs {fba}");
        }
    }
}

#[test]
fn a_sheen_over_black_reflects_its_directional_albedo() {
    let black = PbrParams { base: Vec3A::ZERO, specular: 0.0, ..params(1.0, 0.0) };
    let white = Some(SheenParams { color: Vec3A::ONE, roughness: 0.4 });
    for theta in [10.0f32, 50.0, 80.0] {
        let a = albedo_of(&layered(black, white, None, wo_at(theta), true));
        let want = crate::trace::sheen::directional_albedo(libm::cosf(theta.to_radians()), 0.4);
        assert!((a - want).abs() < 0.02 * want.max(0.05), "θ {theta}: albedo {a}, E {want}");
    }
}

#[test]
fn a_sheen_takes_from_the_base_what_it_reflects() {
    // a white sheen over a white Lambert or a white mirror never reflects
    // more than arrives, and over the mirror (where the minimum of the two
    // sides' scalings is the view's) exactly all of it
    let lambert = PbrParams { base: Vec3A::ONE, specular: 0.0, ..params(1.0, 0.0) };
    let mirror = PbrParams { base: Vec3A::ONE, ..params(0.0, 1.0) };
    for sr in [0.1f32, 0.5, 1.0] {
        let white = Some(SheenParams { color: Vec3A::ONE, roughness: sr });
        for theta in [0.0f32, 45.0, 80.0] {
            let a = albedo_of(&layered(lambert, white, None, wo_at(theta), true));
            assert!(a <= 1.005 && a > 0.8, "sheen {sr} over Lambert, θ {theta}: albedo {a}");
            let m = albedo_of(&layered(mirror, white, None, wo_at(theta), true));
            assert!((m - 1.0).abs() < 0.01, "sheen {sr} over a mirror, θ {theta}: albedo {m}");
        }
    }
}

#[test]
fn a_black_sheen_is_the_material_without_one_bit_for_bit() {
    let p = params(0.4, 0.3);
    let black = Some(SheenParams { color: Vec3A::ZERO, roughness: 0.5 });
    let (a, b) = (Bsdf::new(p, wo_at(30.0), true), layered(p, black, None, wo_at(30.0), true));
    assert_eq!(b.sheen_probability(), 0.0);
    let wi = Vec3A::new(-0.5, 0.3, 0.81).normalize();
    assert_eq!(a.eval(wi), b.eval(wi));
    assert_eq!(a.sample(0.7, 0.2, 0.9).map(|s| s.weight), b.sample(0.7, 0.2, 0.9).map(|s| s.weight));
}

fn anisotropic(p: PbrParams, strength: f32, wo: Vec3A, entering: bool) -> Bsdf {
    let anisotropy = Some(Anisotropic::from_strength(p.alpha, strength));
    Bsdf::layered(p, &Layers { anisotropy, ..Layers::default() }, wo, entering)
}

#[test]
fn chi2_anisotropic_lobes() {
    // the azimuth matters now: views along the stretched axis, across it and between
    for &(roughness, strength) in &[(0.3f32, 0.8f32), (0.5, 0.5), (0.1, 1.0)] {
        for &(theta, phi) in &[(10.0f32, 0.0f32), (50.0, 90.0), (70.0, 30.0)] {
            let (t, f) = (theta.to_radians(), phi.to_radians());
            let wo = Vec3A::new(libm::sinf(t) * libm::cosf(f), libm::sinf(t) * libm::sinf(f), libm::cosf(t));
            let seed = (theta as u64) * 7_368_787 + (phi as u64) * 31 + (roughness * 1e3) as u64;
            for (what, p) in [("metal", params(roughness, 1.0)), ("plastic", params(roughness, 0.0))] {
                let b = anisotropic(p, strength, wo, true);
                let pv = chi2(&b, seed);
                assert!(pv > 1e-4, "anisotropic {what} (r {roughness}, s {strength}, θ {theta}, φ {phi}): p {pv:e}");
            }
            let glass = PbrParams { transmission: 1.0, thin: false, ..params(roughness.max(0.3), 0.0) };
            let b = anisotropic(glass, strength, wo, true);
            assert!(chi2(&b, seed + 5) > 1e-4, "anisotropic refraction (s {strength}, θ {theta}, φ {phi})");
        }
    }
}

#[test]
fn anisotropy_is_reciprocal_and_keeps_energy() {
    let mut rng = SampleRng::from_hash(9);
    let p = params(0.4, 1.0);
    for _ in 0..200 {
        let a = crate::trace::sampling::sample_cosine_hemisphere(rng.next_f32(), rng.next_f32());
        let b = crate::trace::sampling::sample_cosine_hemisphere(rng.next_f32(), rng.next_f32());
        if a.z < 1e-3 || b.z < 1e-3 {
            continue;
        }
        let fab = anisotropic(p, 0.9, a, true).eval(b).0 / b.z;
        let fba = anisotropic(p, 0.9, b, true).eval(a).0 / a.z;
        assert!((fab - fba).abs().max_element() <= 1e-4 * fab.max_element().max(1e-3), "{fab} vs {fba}");
    }
    // a white conductor loses what single scattering loses, most where
    // the lobe is widest (α_x = 1 at strength 1), never more than it has;
    // the isotropic lobe of the larger α bounds the loss from below
    for theta in [0.0f32, 45.0, 80.0] {
        let white_metal = PbrParams { base: Vec3A::ONE, ..params(0.3, 1.0) };
        let a = albedo_of(&anisotropic(white_metal, 1.0, wo_at(theta), true));
        let widest = albedo_of(&Bsdf::new(PbrParams { base: Vec3A::ONE, ..params(1.0, 1.0) }, wo_at(theta), true));
        assert!(a <= 1.005 && a >= widest - 0.01, "θ {theta}: albedo {a}, isotropic α = 1: {widest}");
    }
}

#[test]
fn strength_zero_is_the_isotropic_lobe() {
    // the same lobe through the anisotropic functions (not the same bits:
    // the loader never builds a lobe of strength 0)
    let p = params(0.4, 0.5);
    let (iso, aniso) = (Bsdf::new(p, wo_at(35.0), true), anisotropic(p, 0.0, wo_at(35.0), true));
    for wi in [Vec3A::new(-0.5, 0.3, 0.81), Vec3A::new(0.2, -0.6, 0.4), Vec3A::new(0.1, 0.1, -0.9)] {
        let wi = wi.normalize();
        let ((fa, pa), (fb, pb)) = (iso.eval(wi), aniso.eval(wi));
        assert!(
            (fa - fb).abs().max_element() <= 1e-5 * fa.max_element().max(1e-3)
                && (pa - pb).abs() <= 1e-5 * pa.max(1e-3)
        );
    }
}
