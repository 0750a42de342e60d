//! `KHR_materials_iridescence`: the Fresnel of a thin dielectric film over
//! the base (Belcour & Barla 2017, "A Practical Extension to Microfacet
//! Theory for the Modeling of Varying Iridescence", as the extension
//! specifies it): the reflectances of the film's two interfaces (Schlick
//! at each), their phase shifts, the optical path difference 2·n·d·cos θ₂,
//! and the first two orders of the interference series, each integrated
//! against the CIE sensitivity in closed form (the paper's Gaussian fit of
//! the XYZ matching functions) and taken to linear Rec.709. The result
//! replaces the Fresnel of the base's conductor and dielectric layer by
//! mix(F, F_film, factor). `libm` throughout (DESIGN §4: the same bits on
//! every machine).

use glam::Vec3A;

/// `KHR_materials_iridescence` at a surface point, textures applied.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IridescenceParams {
    /// iridescenceFactor × texture (R), in [0, 1].
    pub factor: f32,
    /// The film's index of refraction.
    pub ior: f32,
    /// The film's thickness in nanometres.
    pub thickness: f32,
}

#[inline]
fn sq(x: f32) -> f32 {
    x * x
}

/// F0 of an interface between indices `a` and `b`.
#[inline]
fn ior_to_f0(a: Vec3A, b: f32) -> Vec3A {
    let r = (a - Vec3A::splat(b)) / (a + Vec3A::splat(b));
    r * r
}

/// The index whose F0 against air is `f0` (f0 < 1).
#[inline]
fn f0_to_ior(f0: Vec3A) -> Vec3A {
    let s = f0.clamp(Vec3A::ZERO, Vec3A::splat(0.9999)).powf(0.5);
    (Vec3A::ONE + s) / (Vec3A::ONE - s)
}

#[inline]
fn schlick(f0: Vec3A, cos: f32) -> Vec3A {
    let m = (1.0 - cos).clamp(0.0, 1.0);
    f0 + (Vec3A::ONE - f0) * (sq(m) * sq(m) * m)
}

/// One interference order: the XYZ sensitivity of optical path
/// difference `opd` (nm) with phase shift `shift` per channel, in Rec.709.
fn sensitivity(opd: f32, shift: Vec3A) -> Vec3A {
    let phase = 2.0 * std::f32::consts::PI * opd * 1.0e-9;
    let val = [5.4856e-13f32, 4.4201e-13, 5.2481e-13];
    let pos = [1.6810e6f32, 1.7953e6, 2.2084e6];
    let var = [4.3278e9f32, 9.3046e9, 6.6121e9];
    let two_pi = 2.0 * std::f32::consts::PI;
    let shift = shift.to_array();
    let mut xyz = [0.0f32; 3];
    for c in 0..3 {
        xyz[c] = val[c]
            * libm::sqrtf(two_pi * var[c])
            * libm::cosf(pos[c] * phase + shift[c])
            * libm::expf(-sq(phase) * var[c]);
    }
    xyz[0] += 9.7470e-14
        * libm::sqrtf(two_pi * 4.5282e9)
        * libm::cosf(2.2399e6 * phase + shift[0])
        * libm::expf(-4.5282e9 * sq(phase));
    let [x, y, z] = xyz.map(|v| v / 1.0685e-7);
    Vec3A::new(
        3.240_454_2 * x - 1.537_138_5 * y - 0.498_531_4 * z,
        -0.969_266 * x + 1.876_010_8 * y + 0.041_556 * z,
        0.055_643_4 * x - 0.204_025_9 * y + 1.057_225_2 * z,
    )
}

/// The film's reflectance seen from air at cos θ = `cos1` (to the
/// microfacet normal) over a base of F0 `base_f0`.
pub fn film_fresnel(p: &IridescenceParams, cos1: f32, base_f0: Vec3A) -> Vec3A {
    let outside = 1.0f32;
    // a vanishing film has the outside's index (the extension's smoothstep)
    let t = (p.thickness / 0.03).clamp(0.0, 1.0);
    let film = outside + (p.ior - outside) * (t * t * (3.0 - 2.0 * t));
    let cos1 = cos1.clamp(0.0, 1.0);
    let cos2_sq = 1.0 - sq(outside / film) * (1.0 - sq(cos1));
    if cos2_sq < 0.0 {
        return Vec3A::ONE;
    }
    let cos2 = libm::sqrtf(cos2_sq);
    // the first interface, air → film
    let r12 = schlick(ior_to_f0(Vec3A::splat(film), outside), cos1).x;
    let t121 = 1.0 - r12;
    let phi12 = if film < outside { std::f32::consts::PI } else { 0.0 };
    let phi21 = std::f32::consts::PI - phi12;
    // the second, film → base
    let base_ior = f0_to_ior(base_f0);
    let r23 = schlick(ior_to_f0(base_ior, film), cos2);
    let phi23 = Vec3A::select(base_ior.cmplt(Vec3A::splat(film)), Vec3A::splat(std::f32::consts::PI), Vec3A::ZERO);
    let opd = 2.0 * film * p.thickness * cos2;
    let phi = Vec3A::splat(phi21) + phi23;
    let r123 = (r23 * r12).clamp(Vec3A::splat(1e-5), Vec3A::splat(0.9999));
    let rs = r23 * sq(t121) / (Vec3A::ONE - r123);
    let mut i = Vec3A::splat(r12) + rs;
    let mut cm = rs - Vec3A::splat(t121);
    let amplitude = r123.powf(0.5);
    for m in 1..=2 {
        cm *= amplitude;
        i += cm * sensitivity(m as f32 * opd, phi * m as f32) * 2.0;
    }
    // the fit can leave the gamut: negative colours are clamped
    i.clamp(Vec3A::ZERO, Vec3A::ONE)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn film(thickness: f32) -> IridescenceParams {
        IridescenceParams { factor: 1.0, ior: 1.3, thickness }
    }

    #[test]
    fn a_vanishing_film_is_the_bare_interface() {
        // at normal incidence over a dielectric of F0 0.04 the bare Fresnel
        // is 0.04; the film of thickness 0 adds only the interference
        // terms' residue (r123 is clamped to 1e-5, not 0)
        let f = film_fresnel(&film(0.0), 1.0, Vec3A::splat(0.04));
        assert!((f - Vec3A::splat(0.04)).abs().max_element() < 0.01, "{f}");
        // and over a metal of F0 0.9 it stays the metal's
        let m = film_fresnel(&film(0.0), 1.0, Vec3A::splat(0.9));
        assert!((m - Vec3A::splat(0.9)).abs().max_element() < 0.02, "{m}");
    }

    #[test]
    fn a_film_colours_the_reflection_and_stays_in_range() {
        let mut spread = 0.0f32;
        for d in [100.0f32, 250.0, 400.0, 800.0] {
            for cos in [0.05f32, 0.5, 1.0] {
                for f0 in [0.04f32, 0.5, 0.95] {
                    let f = film_fresnel(&film(d), cos, Vec3A::splat(f0));
                    assert!(
                        f.is_finite() && f.min_element() >= 0.0 && f.max_element() <= 1.0,
                        "{d} nm {cos} {f0}: {f}"
                    );
                    if f0 == 0.04 && cos == 1.0 {
                        spread = spread.max(f.max_element() - f.min_element());
                    }
                }
            }
        }
        // a soap-bubble film over glass is coloured: its channels differ
        assert!(spread > 0.02, "channels spread only {spread}");
        // it changes with thickness (the colour cycles)
        let (a, b) =
            (film_fresnel(&film(300.0), 1.0, Vec3A::splat(0.04)), film_fresnel(&film(450.0), 1.0, Vec3A::splat(0.04)));
        assert!((a - b).abs().max_element() > 0.01, "{a} {b}");
    }

    #[test]
    fn the_fit_agrees_with_an_exact_spectral_thin_film() {
        // a 1.3 film over glass (1.5) at normal incidence: the Airy
        // reflectance |r|² of the two interfaces summed over 380–780 nm
        // against the CIE matching functions (Wyman et al.'s analytic fit),
        // to linear Rec.709, white-balanced (numpy, independent of this code)
        let exact = [
            (150.0f32, [0.0075f32, 0.0183, 0.0359]),
            (250.0, [0.0422, 0.0280, 0.0031]),
            (350.0, [-0.0004, 0.0147, 0.0405]),
            (450.0, [0.0412, 0.0301, 0.0076]),
            (600.0, [-0.0012, 0.0339, 0.0100]),
        ];
        for (d, want) in exact {
            let f = film_fresnel(&film(d), 1.0, Vec3A::splat(0.04));
            let err = (f - Vec3A::from(want)).abs().max_element();
            assert!(err < 0.008, "{d} nm: {f} against {want:?}");
        }
    }

    #[test]
    fn a_film_denser_than_a_metal_base_is_handled() {
        // a film of index 2 over glass: the phase shifts flip; still in range
        let p = IridescenceParams { factor: 1.0, ior: 2.0, thickness: 300.0 };
        for cos in [0.1f32, 0.7, 1.0] {
            let f = film_fresnel(&p, cos, Vec3A::splat(0.04));
            assert!(f.is_finite() && f.min_element() >= 0.0 && f.max_element() <= 1.0, "{f}");
        }
    }
}
