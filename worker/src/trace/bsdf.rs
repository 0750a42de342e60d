//! The glTF 2.0 metallic-roughness BSDF (specification Appendix B, with
//! `KHR_materials_ior`, `_specular`, `_transmission`, `_sheen` and
//! `_clearcoat`), in the local shading frame (z = the shading normal,
//! turned to the side `wo` is on).
//!
//!   f_base  = (1 − m)·[ (1 − s·F_d)·((1 − t)·diffuse + t·btdf·base) + s·F_d·spec ]
//!             + m·F_m·spec
//!   f_sheen = sheen(wo, wi) + f_base·scale_sheen(wo, wi)
//!   f       = (1 − c·F_c)·f_sheen + c·F_c·spec_c
//!
//! with m = metallic, t = transmission, s = KHR_materials_specular's weight,
//! spec = D·V (GGX, Smith height-correlated), F_m = Schlick(base colour) and
//! F_d = Schlick(F0 from the IOR) at v·h, diffuse = base/π; the sheen and
//! its albedo scaling are [`super::sheen`]'s, the clear coat (c, F_c,
//! spec_c) [`super::coat`]'s. Each layer is a lobe chosen with a
//! probability computed from `wo` alone, and the base's three lobes —
//! microfacet reflection (visible normals), cosine diffuse and transmission
//! (thin-walled: straight through; with a volume: refracted) — likewise, so
//! `pdf` is the exact density of `sample` and MIS works. Below α =
//! [`ALPHA_DELTA`] the microfacet lobes are their delta limits (mirror,
//! straight or refracted transmission), which `eval`/`pdf` leave out and
//! `sample` flags. A material without a layer builds none and pays one
//! branch per call for it.

use glam::Vec3A;

pub use super::anisotropy::Anisotropic;
use super::coat::CoatLobe;
pub use super::coat::CoatParams;
use super::iridescence::film_fresnel;
pub use super::iridescence::IridescenceParams;
use super::microfacet::{
    ggx_d, refract, sample_visible_normal, schlick, schlick_dielectric, smith_g2, visible_normal_pdf, ALPHA_DELTA,
};
use super::sampling::{cosine_hemisphere_pdf, sample_cosine_hemisphere};
use super::sheen::SheenLobe;
pub use super::sheen::SheenParams;

/// Luminance weights (the ones DESIGN §3 uses).
#[inline]
pub(super) fn luminance(c: Vec3A) -> f32 {
    0.299 * c.x + 0.587 * c.y + 0.114 * c.z
}

/// The BSDF's inputs at one surface point, textures already applied.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PbrParams {
    pub base: Vec3A,
    pub metallic: f32,
    /// roughness².
    pub alpha: f32,
    /// Dielectric F0 = ((ior − 1)/(ior + 1))² × specular colour, ≤ 1.
    pub f0: Vec3A,
    /// KHR_materials_specular's weight of the dielectric layer (1 without it).
    pub specular: f32,
    pub transmission: f32,
    pub ior: f32,
    /// Thin-walled transmission (no volume): light passes straight through.
    pub thin: bool,
}

/// What a material has beyond the base at a point: all optional.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Layers {
    /// `KHR_materials_anisotropy`: the base's GGX lobes stretched along the
    /// local x axis (the caller turns its frame to the anisotropy direction).
    pub anisotropy: Option<Anisotropic>,
    /// `KHR_materials_iridescence`: a thin film changing the base's Fresnel.
    pub iridescence: Option<IridescenceParams>,
    pub sheen: Option<SheenParams>,
    pub coat: Option<CoatParams>,
}

/// One scattering direction drawn from the BSDF.
#[derive(Clone, Copy, Debug)]
pub struct BsdfSample {
    pub wi: Vec3A,
    /// f·|cos θi| / pdf.
    pub weight: Vec3A,
    /// Solid-angle density (meaningless for a delta lobe).
    pub pdf: f32,
    pub delta: bool,
}

/// The BSDF at a point, for one outgoing direction `wo` (wo.z > 0).
#[derive(Clone, Copy, Debug)]
pub struct Bsdf {
    p: PbrParams,
    wo: Vec3A,
    /// Relative index across the surface seen from `wo` (n_other / n_wo's side).
    eta: f32,
    p_spec: f32,
    p_diff: f32,
    p_trans: f32,
    /// The sum of the base's lobe weights (what the coat's probability is
    /// measured against).
    base_weight: f32,
    /// The base's anisotropic GGX, if the material has one (None: the
    /// isotropic functions of `p.alpha`, as before anisotropy existed).
    aniso: Option<Anisotropic>,
    /// The base's iridescent film, if the material has one.
    film: Option<IridescenceParams>,
    /// Neither anisotropy nor a film: the base's copies without their branches.
    plain: bool,
    /// The sheen, if the material has one.
    sheen: Option<SheenLobe>,
    /// The clear coat, if the material has one.
    coat: Option<CoatLobe>,
}

impl Bsdf {
    /// `entering`: `wo` is on the outside (front face) of a volume.
    pub fn new(p: PbrParams, wo: Vec3A, entering: bool) -> Self {
        let eta = if p.thin || entering { p.ior } else { 1.0 / p.ior };
        let f_d = Self::dielectric_fresnel_of(&p, wo.z, eta);
        let layer = 1.0 - p.specular * f_d.max_element();
        let dielectric = 1.0 - p.metallic;
        let spec = p.metallic * luminance(schlick(p.base, wo.z)) + dielectric * p.specular * luminance(f_d);
        let lum = luminance(p.base).max(0.0);
        let diff = dielectric * layer * (1.0 - p.transmission) * lum;
        let trans = dielectric * layer * p.transmission * lum;
        let total = spec + diff + trans;
        let (p_spec, p_diff, p_trans) = if total > 0.0 && total.is_finite() {
            (spec / total, diff / total, trans / total)
        } else {
            (1.0, 0.0, 0.0)
        };
        Self {
            p,
            wo,
            eta,
            p_spec,
            p_diff,
            p_trans,
            base_weight: total,
            aniso: None,
            film: None,
            plain: true,
            sheen: None,
            coat: None,
        }
    }

    /// The BSDF with its layers (none: the one [`Self::new`] makes; a
    /// black sheen or a coat of weight 0 are none too).
    #[inline(always)]
    pub fn layered(p: PbrParams, layers: &Layers, wo: Vec3A, entering: bool) -> Self {
        let mut b = Self::new(p, wo, entering);
        if let Some(a) = layers.anisotropy {
            b.aniso = Some(a);
            // only the helpers below read α now; this keeps `delta` false
            b.p.alpha = a.alpha_x.max(a.alpha_y);
        }
        b.film = layers.iridescence.filter(|f| f.factor > 0.0);
        b.plain = b.aniso.is_none() && b.film.is_none();
        let mut below_coat = b.base_weight;
        if let Some(s) = layers.sheen {
            b.sheen = SheenLobe::new(&s, wo, b.base_weight);
            if let Some(l) = &b.sheen {
                below_coat = l.weight + l.base_scale(wo) * b.base_weight;
            }
        }
        if let Some(c) = layers.coat.filter(|c| c.weight > 0.0) {
            b.coat = CoatLobe::new(&c, wo, below_coat);
        }
        b
    }

    /// D(h)·G2(wo, wi) of the base's GGX.
    #[inline(always)]
    fn ggx_dg<const PLAIN: bool>(&self, h: Vec3A, wo: Vec3A, wi: Vec3A) -> f32 {
        match if PLAIN { &None } else { &self.aniso } {
            None => ggx_d(self.p.alpha, h.z) * smith_g2(self.p.alpha, wo.z, wi.z),
            Some(a) => a.d(h) * a.g2(wo, wi),
        }
    }

    #[inline(always)]
    fn ggx_visible_normal_pdf<const PLAIN: bool>(&self, wo: Vec3A, h: Vec3A) -> f32 {
        match if PLAIN { &None } else { &self.aniso } {
            None => visible_normal_pdf(wo, h, self.p.alpha),
            Some(a) => a.visible_normal_pdf(wo, h),
        }
    }

    #[inline(always)]
    fn ggx_sample_visible_normal<const PLAIN: bool>(&self, wo: Vec3A, u: f32, v: f32) -> Vec3A {
        match if PLAIN { &None } else { &self.aniso } {
            None => sample_visible_normal(wo, self.p.alpha, u, v),
            Some(a) => a.sample_visible_normal(wo, u, v),
        }
    }

    /// The dielectric layer's Fresnel at cos θ = `cos` (to the microfacet),
    /// through any iridescent film.
    #[inline(always)]
    fn dielectric_fresnel<const PLAIN: bool>(&self, cos: f32) -> Vec3A {
        let f = Self::dielectric_fresnel_of(&self.p, cos, self.eta);
        match if PLAIN { &None } else { &self.film } {
            None => f,
            Some(film) => self.through_film(f, film, cos, self.p.f0),
        }
    }

    /// The conductor's Fresnel (Schlick of the base colour), through any film.
    #[inline(always)]
    fn metal_fresnel<const PLAIN: bool>(&self, cos: f32) -> Vec3A {
        let f = schlick(self.p.base, cos);
        match if PLAIN { &None } else { &self.film } {
            None => f,
            Some(film) => self.through_film(f, film, cos, self.p.base),
        }
    }

    /// mix(F, F_film, factor); the film lies on the outside, so a ray
    /// inside a volume meets the bare interface.
    #[inline(never)]
    fn through_film(&self, f: Vec3A, film: &IridescenceParams, cos: f32, base_f0: Vec3A) -> Vec3A {
        if !self.p.thin && self.p.transmission > 0.0 && self.eta < 1.0 {
            return f;
        }
        f + (film_fresnel(film, cos, base_f0) - f) * film.factor
    }

    fn dielectric_fresnel_of(p: &PbrParams, cos: f32, eta: f32) -> Vec3A {
        if p.transmission > 0.0 && !p.thin {
            // through a volume's boundary: total internal reflection inside
            let scale = schlick_dielectric(p.f0.max_element(), cos, eta);
            let m = p.f0.max_element();
            if m > 0.0 {
                return (p.f0 / m) * scale;
            }
            return Vec3A::splat(scale);
        }
        schlick(p.f0, cos)
    }

    fn delta(&self) -> bool {
        self.p.alpha < ALPHA_DELTA
    }

    /// True if some lobe is not a delta (light sampling can reach it).
    pub fn has_smooth_lobe(&self) -> bool {
        self.p_diff > 0.0 || !self.delta() || self.sheen.is_some() || self.coat.is_some_and(|c| !c.delta())
    }

    /// f·|cos θi| and the solid-angle pdf of `sample` for direction `wi`,
    /// without delta lobes.
    #[inline]
    pub fn eval(&self, wi: Vec3A) -> (Vec3A, f32) {
        match &self.coat {
            None => self.eval_below_coat(wi),
            Some(c) => self.eval_coated(c, wi),
        }
    }

    fn eval_coated(&self, c: &CoatLobe, wi: Vec3A) -> (Vec3A, f32) {
        let (f, pdf) = self.eval_below_coat(wi);
        let (f_c, pdf_c) = c.eval(wi);
        (f * (1.0 - c.blend) + Vec3A::splat(f_c * c.blend), pdf * (1.0 - c.p) + pdf_c * c.p)
    }

    /// [`Self::eval`] of what lies under the coat, as if it had none.
    #[inline(always)]
    fn eval_below_coat(&self, wi: Vec3A) -> (Vec3A, f32) {
        match &self.sheen {
            None => self.eval_base(wi),
            Some(s) => self.eval_sheened(s, wi),
        }
    }

    // out of line: a material without a sheen pays one branch for it
    #[inline(never)]
    fn eval_sheened(&self, s: &SheenLobe, wi: Vec3A) -> (Vec3A, f32) {
        let (f, pdf) = self.eval_base(wi);
        let (f_s, pdf_s) = s.eval(self.wo, wi);
        (f * s.base_scale(wi) + f_s, pdf * (1.0 - s.p) + pdf_s * s.p)
    }

    /// [`Self::eval_base_of`], the copy without anisotropy and film
    /// branches when the material has neither (so it pays one branch here).
    #[inline(always)]
    fn eval_base(&self, wi: Vec3A) -> (Vec3A, f32) {
        if self.plain {
            self.eval_base_of::<true>(wi)
        } else {
            self.eval_base_of::<false>(wi)
        }
    }

    /// [`Self::eval`] of the base alone, without its layers; `PLAIN`: no
    /// anisotropy and no film.
    fn eval_base_of<const PLAIN: bool>(&self, wi: Vec3A) -> (Vec3A, f32) {
        let (p, wo) = (&self.p, self.wo);
        let dielectric = 1.0 - p.metallic;
        if wi.z > 0.0 {
            let h = (wo + wi).normalize_or_zero();
            let cos_oh = wo.dot(h);
            if h == Vec3A::ZERO || cos_oh <= 0.0 {
                return (Vec3A::ZERO, 0.0);
            }
            let f_d = self.dielectric_fresnel::<PLAIN>(cos_oh);
            let layer = 1.0 - p.specular * f_d.max_element();
            let mut f = p.base * (dielectric * layer * (1.0 - p.transmission) * std::f32::consts::FRAC_1_PI);
            let mut pdf = self.p_diff * cosine_hemisphere_pdf(wi.z);
            if !self.delta() {
                let spec = self.ggx_dg::<PLAIN>(h, wo, wi) / (4.0 * wo.z * wi.z);
                let fresnel = self.metal_fresnel::<PLAIN>(cos_oh) * p.metallic + f_d * (dielectric * p.specular);
                f += fresnel * spec;
                pdf += self.p_spec * self.ggx_visible_normal_pdf::<PLAIN>(wo, h) / (4.0 * cos_oh);
            }
            return (f * wi.z, pdf);
        }
        if wi.z < 0.0 && self.p_trans > 0.0 && !self.delta() {
            return if p.thin { self.eval_thin::<PLAIN>(wi) } else { self.eval_refraction::<PLAIN>(wi) };
        }
        (Vec3A::ZERO, 0.0)
    }

    /// Thin-walled transmission: the reflection lobe mirrored through the surface.
    fn eval_thin<const PLAIN: bool>(&self, wi: Vec3A) -> (Vec3A, f32) {
        let (p, wo) = (&self.p, self.wo);
        let wr = Vec3A::new(wi.x, wi.y, -wi.z);
        let h = (wo + wr).normalize_or_zero();
        let cos_oh = wo.dot(h);
        if h == Vec3A::ZERO || cos_oh <= 0.0 {
            return (Vec3A::ZERO, 0.0);
        }
        let layer = 1.0 - p.specular * self.dielectric_fresnel::<PLAIN>(cos_oh).max_element();
        let spec = self.ggx_dg::<PLAIN>(h, wo, wr) / (4.0 * wo.z * wr.z);
        let f = p.base * ((1.0 - p.metallic) * layer * p.transmission * spec * wr.z);
        (f, self.p_trans * self.ggx_visible_normal_pdf::<PLAIN>(wo, h) / (4.0 * cos_oh))
    }

    /// Rough refraction into a volume (Walter et al. 2007), radiance transport.
    fn eval_refraction<const PLAIN: bool>(&self, wi: Vec3A) -> (Vec3A, f32) {
        let (p, wo, eta) = (&self.p, self.wo, self.eta);
        let mut h = (wo + wi * eta).normalize_or_zero();
        if h.z < 0.0 {
            h = -h;
        }
        let (cos_oh, cos_ih) = (wo.dot(h), wi.dot(h));
        if h == Vec3A::ZERO || cos_oh <= 0.0 || cos_ih >= 0.0 {
            return (Vec3A::ZERO, 0.0);
        }
        let layer = 1.0 - p.specular * self.dielectric_fresnel::<PLAIN>(cos_oh).max_element();
        let denom = cos_ih + cos_oh / eta;
        let dg = self.ggx_dg::<PLAIN>(h, wo, Vec3A::new(wi.x, wi.y, wi.z.abs()));
        let ft = dg * (cos_ih * cos_oh).abs() / (denom * denom * wo.z) / (eta * eta);
        let f = p.base * ((1.0 - p.metallic) * layer * p.transmission * ft);
        let dh_dwi = cos_ih.abs() / (denom * denom);
        (f, self.p_trans * self.ggx_visible_normal_pdf::<PLAIN>(wo, h) * dh_dwi)
    }

    /// Draws a direction: `u_lobe` picks the lobe, (u, v) the direction.
    #[inline]
    pub fn sample(&self, u_lobe: f32, u: f32, v: f32) -> Option<BsdfSample> {
        match &self.coat {
            None => self.sample_below_coat(u_lobe, u, v),
            Some(c) => self.sample_coated(c, u_lobe, u, v),
        }
    }

    fn sample_coated(&self, c: &CoatLobe, u_lobe: f32, u: f32, v: f32) -> Option<BsdfSample> {
        if u_lobe < c.p {
            let wi = c.sample(u, v)?;
            if c.delta() {
                let weight = Vec3A::splat(c.blend / c.p);
                return Some(BsdfSample { wi, weight, pdf: c.p, delta: true });
            }
            return self.smooth(wi);
        }
        // the same number, stretched over the base's lobes
        let u_base = ((u_lobe - c.p) / (1.0 - c.p)).min(1.0 - f32::EPSILON / 2.0);
        let mut s = self.sample_below_coat(u_base, u, v)?;
        if s.delta {
            // a smooth sample was weighed by the whole mixture already
            s.weight *= (1.0 - c.blend) / (1.0 - c.p);
            s.pdf *= 1.0 - c.p;
        }
        Some(s)
    }

    /// [`Self::sample`] among the sheen and the base's lobes.
    #[inline(always)]
    fn sample_below_coat(&self, u_lobe: f32, u: f32, v: f32) -> Option<BsdfSample> {
        match &self.sheen {
            None => self.sample_base(u_lobe, u, v),
            Some(sh) => self.sample_sheened(sh, u_lobe, u, v),
        }
    }

    #[inline(never)]
    fn sample_sheened(&self, sh: &SheenLobe, u_lobe: f32, u: f32, v: f32) -> Option<BsdfSample> {
        if u_lobe < sh.p {
            return self.smooth(sh.sample(u, v));
        }
        let u_base = ((u_lobe - sh.p) / (1.0 - sh.p)).min(1.0 - f32::EPSILON / 2.0);
        let mut s = self.sample_base(u_base, u, v)?;
        if s.delta {
            s.weight *= sh.base_scale(s.wi) / (1.0 - sh.p);
            s.pdf *= 1.0 - sh.p;
        }
        Some(s)
    }

    #[inline(always)]
    fn sample_base(&self, u_lobe: f32, u: f32, v: f32) -> Option<BsdfSample> {
        if self.plain {
            self.sample_base_of::<true>(u_lobe, u, v)
        } else {
            self.sample_base_of::<false>(u_lobe, u, v)
        }
    }

    /// [`Self::sample`] among the base's lobes; `PLAIN` as for [`Self::eval_base_of`].
    fn sample_base_of<const PLAIN: bool>(&self, u_lobe: f32, u: f32, v: f32) -> Option<BsdfSample> {
        let (p, wo) = (&self.p, self.wo);
        if u_lobe < self.p_spec {
            if self.delta() {
                let wi = Vec3A::new(-wo.x, -wo.y, wo.z);
                let f = self.metal_fresnel::<PLAIN>(wo.z) * p.metallic
                    + self.dielectric_fresnel::<PLAIN>(wo.z) * ((1.0 - p.metallic) * p.specular);
                return Some(BsdfSample { wi, weight: f / self.p_spec, pdf: self.p_spec, delta: true });
            }
            let h = self.ggx_sample_visible_normal::<PLAIN>(wo, u, v);
            let wi = h * (2.0 * wo.dot(h)) - wo;
            // a reflection below the surface is lost (single scattering)
            return if wi.z > 0.0 { self.smooth(wi) } else { None };
        }
        if u_lobe < self.p_spec + self.p_diff || self.p_trans <= 0.0 {
            return self.smooth(sample_cosine_hemisphere(u, v));
        }
        if self.delta() {
            let f_d = self.dielectric_fresnel::<PLAIN>(wo.z);
            let layer = 1.0 - p.specular * f_d.max_element();
            let (wi, scale) =
                if p.thin { (-wo, 1.0) } else { (refract(wo, Vec3A::Z, self.eta)?, 1.0 / (self.eta * self.eta)) };
            let f = p.base * ((1.0 - p.metallic) * layer * p.transmission * scale);
            return Some(BsdfSample { wi, weight: f / self.p_trans, pdf: self.p_trans, delta: true });
        }
        let h = self.ggx_sample_visible_normal::<PLAIN>(wo, u, v);
        let wi = if p.thin {
            let wr = h * (2.0 * wo.dot(h)) - wo;
            Vec3A::new(wr.x, wr.y, -wr.z)
        } else {
            refract(wo, h, self.eta)?
        };
        if wi.z < 0.0 {
            self.smooth(wi)
        } else {
            None
        }
    }

    fn smooth(&self, wi: Vec3A) -> Option<BsdfSample> {
        let (f, pdf) = self.eval(wi);
        if !(pdf > 0.0) || !f.is_finite() {
            return None;
        }
        Some(BsdfSample { wi, weight: f / pdf, pdf, delta: false })
    }

    /// The lobe probabilities (specular, diffuse, transmission), for tests;
    /// under a coat they are the base's, chosen after the coat's.
    pub fn lobe_probabilities(&self) -> [f32; 3] {
        [self.p_spec, self.p_diff, self.p_trans]
    }

    /// The sheen's probability of being sampled (0 without a sheen), for tests.
    pub fn sheen_probability(&self) -> f32 {
        self.sheen.map_or(0.0, |s| s.p)
    }

    /// The coat's probability of being sampled (0 without a coat), for tests.
    pub fn coat_probability(&self) -> f32 {
        self.coat.map_or(0.0, |c| c.p)
    }
}

/// Sanity of the parameters: finite, in range (the loader clamps them).
pub fn alpha_from_roughness(roughness: f32) -> f32 {
    let r = if roughness.is_finite() { roughness.clamp(0.0, 1.0) } else { 1.0 };
    r * r
}

/// The dielectric F0 of an IOR (glTF: ((ior − 1)/(ior + 1))²).
pub fn f0_from_ior(ior: f32) -> f32 {
    let r = (ior - 1.0) / (ior + 1.0);
    r * r
}

#[cfg(test)]
#[path = "bsdf_tests.rs"]
mod tests;
