//! `KHR_materials_clearcoat`: a GGX coat of IOR 1.5 over the whole
//! material, f = (1 − c·F_c(v·n_c))·f_below + c·F_c·spec_c, in the local
//! shading frame. The coat's share depends on the view alone, so it is a
//! lobe with a probability known from `wo`, and [`super::bsdf::Bsdf`]'s
//! `pdf` stays the exact density of its `sample`.

use glam::Vec3A;

use super::microfacet::{ggx_d, sample_visible_normal, schlick, smith_g2, visible_normal_pdf, ALPHA_DELTA};

/// `KHR_materials_clearcoat` at a surface point, textures applied; kept
/// apart from [`super::bsdf::PbrParams`] so that a material without a coat does not
/// carry (or copy) it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CoatParams {
    /// The coat's weight in [0, 1].
    pub weight: f32,
    /// The coat's roughness².
    pub alpha: f32,
    /// The coat's normal in the local frame (z: the shading normal; the
    /// coat keeps the unmapped normal when only the base is normal-mapped).
    pub normal: Vec3A,
}

/// F0 of the index of refraction (1.5) glTF gives every clear coat.
const COAT_F0: f32 = 0.04;

/// The clear coat at one point, for one `wo`.
#[derive(Clone, Copy, Debug)]
pub(super) struct CoatLobe {
    /// c·F_c(wo·n_c): the share of the base every direction loses to the coat.
    pub(super) blend: f32,
    pub(super) alpha: f32,
    /// The probability of sampling the coat.
    pub(super) p: f32,
    /// The coat's frame (t, b, n_c) in the local frame; None: the local frame.
    frame: Option<[Vec3A; 3]>,
    /// `wo` in the coat's frame.
    wo: Vec3A,
}

impl CoatLobe {
    pub(super) fn new(p: &CoatParams, wo: Vec3A, base_weight: f32) -> Option<Self> {
        let n = p.normal;
        let frame = (n != Vec3A::Z).then(|| {
            let n = n.normalize();
            let (t, b) = super::sampling::frame_from_normal(n);
            [t, b, n]
        });
        let mut lobe = Self { blend: 0.0, alpha: p.alpha, p: 0.0, frame, wo };
        lobe.wo = lobe.in_coat_frame(wo);
        if !(lobe.wo.z > 0.0) {
            // a coat normal facing away from the viewer shows no coat
            return None;
        }
        lobe.blend = p.weight * schlick(Vec3A::splat(COAT_F0), lobe.wo.z).x;
        let rest = (1.0 - lobe.blend) * base_weight;
        lobe.p = if rest > 0.0 && rest.is_finite() { lobe.blend / (lobe.blend + rest) } else { 1.0 };
        Some(lobe)
    }

    #[inline]
    fn in_coat_frame(&self, w: Vec3A) -> Vec3A {
        match &self.frame {
            None => w,
            Some([t, b, n]) => Vec3A::new(w.dot(*t), w.dot(*b), w.dot(*n)),
        }
    }

    #[inline]
    fn in_local_frame(&self, w: Vec3A) -> Vec3A {
        match &self.frame {
            None => w,
            Some([t, b, n]) => (*t * w.x + *b * w.y + *n * w.z).normalize(),
        }
    }

    pub(super) fn delta(&self) -> bool {
        self.alpha < ALPHA_DELTA
    }

    /// spec_c·(wi·n_c) and the density of sampling the coat's lobe.
    pub(super) fn eval(&self, wi: Vec3A) -> (f32, f32) {
        let (wo, wi) = (self.wo, self.in_coat_frame(wi));
        if self.delta() || !(wi.z > 0.0) {
            return (0.0, 0.0);
        }
        let h = (wo + wi).normalize_or_zero();
        let cos_oh = wo.dot(h);
        if h == Vec3A::ZERO || cos_oh <= 0.0 {
            return (0.0, 0.0);
        }
        let spec = ggx_d(self.alpha, h.z) * smith_g2(self.alpha, wo.z, wi.z) / (4.0 * wo.z);
        (spec, visible_normal_pdf(wo, h, self.alpha) / (4.0 * cos_oh))
    }

    /// A direction reflected by the coat (None below its normal).
    pub(super) fn sample(&self, u: f32, v: f32) -> Option<Vec3A> {
        let wo = self.wo;
        let wi = if self.delta() {
            Vec3A::new(-wo.x, -wo.y, wo.z)
        } else {
            let h = sample_visible_normal(wo, self.alpha, u, v);
            h * (2.0 * wo.dot(h)) - wo
        };
        (wi.z > 0.0).then(|| self.in_local_frame(wi))
    }
}
