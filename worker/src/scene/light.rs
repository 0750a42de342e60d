//! Area lights: every triangle whose material emits is an emitter that
//! radiates from its front (counter-clockwise) face. Emitters are chosen in
//! proportion to their power (area × mean emitted radiance), then a point is
//! chosen uniformly on the triangle.

use glam::Vec3A;

use crate::scene::Scene;
use crate::trace::sampling::sample_uniform_triangle;

#[derive(Clone, Copy, Debug)]
struct Emitter {
    triangle: u32,
    v0: Vec3A,
    e1: Vec3A,
    e2: Vec3A,
    /// Unit front-face normal.
    normal: Vec3A,
    area: f32,
    radiance: Vec3A,
}

/// A point sampled on an emitter, seen from a shading point.
#[derive(Clone, Copy, Debug)]
pub struct LightSample {
    pub point: Vec3A,
    /// Unit direction from the shading point to `point`.
    pub wi: Vec3A,
    pub distance: f32,
    /// Emitted radiance towards the shading point (0 if it sees the back).
    pub radiance: Vec3A,
    /// Solid-angle density of this sample at the shading point.
    pub pdf: f32,
}

pub struct Lights {
    emitters: Vec<Emitter>,
    /// Cumulative selection probabilities (last = 1).
    cdf: Vec<f32>,
    /// Scene triangle → selection probability / area (0 for non-emitters).
    pdf_area_of_triangle: Vec<f32>,
}

impl Lights {
    pub fn new(scene: &Scene) -> Self {
        let mut emitters = Vec::new();
        for (i, t) in scene.triangles.iter().enumerate() {
            let m = &scene.materials[t.material as usize];
            if m.is_emissive() {
                let cross = t.cross();
                emitters.push(Emitter {
                    triangle: i as u32,
                    v0: t.v0,
                    e1: t.v1 - t.v0,
                    e2: t.v2 - t.v0,
                    normal: cross.normalize(),
                    area: 0.5 * cross.length(),
                    radiance: m.emission,
                });
            }
        }
        let weights: Vec<f64> =
            emitters.iter().map(|e| e.area as f64 * (e.radiance.x + e.radiance.y + e.radiance.z) as f64).collect();
        let total: f64 = weights.iter().sum();
        let mut cdf = Vec::with_capacity(emitters.len());
        let mut acc = 0.0f64;
        let mut pdf_area_of_triangle = vec![0.0f32; scene.triangles.len()];
        for (e, w) in emitters.iter().zip(&weights) {
            acc += w;
            cdf.push((acc / total) as f32);
            pdf_area_of_triangle[e.triangle as usize] = ((w / total) / e.area as f64) as f32;
        }
        if let Some(last) = cdf.last_mut() {
            *last = 1.0;
        }
        Self { emitters, cdf, pdf_area_of_triangle }
    }

    pub fn is_empty(&self) -> bool {
        self.emitters.is_empty()
    }

    /// Samples an emitter point as seen from `p`; None if there are no
    /// emitters or the sample is unusable (back face, grazing, coincident).
    #[inline]
    pub fn sample(&self, p: Vec3A, u: f32, v: f32, w: f32) -> Option<LightSample> {
        if self.emitters.is_empty() {
            return None;
        }
        let i = self.cdf.partition_point(|&c| c <= u).min(self.emitters.len() - 1);
        let e = &self.emitters[i];
        let (b1, b2) = sample_uniform_triangle(v, w);
        let point = e.v0 + e.e1 * b1 + e.e2 * b2;
        let d = point - p;
        let dist2 = d.length_squared();
        if !(dist2 > 0.0) {
            return None;
        }
        let distance = dist2.sqrt();
        let wi = d / distance;
        let cos_light = -wi.dot(e.normal);
        if cos_light <= 0.0 {
            return None;
        }
        let pdf = self.pdf_area_of_triangle[e.triangle as usize] * dist2 / cos_light;
        if !(pdf.is_finite() && pdf > 0.0) {
            return None;
        }
        Some(LightSample { point, wi, distance, radiance: e.radiance, pdf })
    }

    /// Solid-angle density with which `sample` would produce the point at
    /// distance `t` on `triangle`, where the ray meets it with |cos| = `cos_light`.
    #[inline]
    pub fn pdf(&self, triangle: u32, t: f32, cos_light: f32) -> f32 {
        let pa = self.pdf_area_of_triangle[triangle as usize];
        if pa == 0.0 || cos_light <= 0.0 {
            return 0.0;
        }
        pa * t * t / cos_light
    }
}
