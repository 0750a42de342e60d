//! Every light a path can sample by next-event estimation, chosen in
//! proportion to its power: emissive triangles (front face only, a point
//! uniform on the triangle; an `emissiveTexture` scales the radiance at that
//! point), `KHR_lights_punctual` point, spot and directional lights (delta
//! lights: no MIS), and the environment map (importance-sampled, MIS).

use glam::{Vec2, Vec3A};

use super::mesh::flags;
use super::texture::TexRef;
use super::Scene;
use crate::trace::sampling::sample_uniform_triangle;

/// A `KHR_lights_punctual` light in world space. Units are the
/// specification's, read as ours with no extra factor (candela → W/sr,
/// lux → W/m²); `range` is ignored (inverse-square falloff everywhere).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PunctualLight {
    pub kind: PunctualKind,
    pub position: Vec3A,
    /// The direction the light shines (the node's −Z), unit.
    pub direction: Vec3A,
    /// colour × intensity.
    pub intensity: Vec3A,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PunctualKind {
    Point,
    /// The specification's cone: t = clamp((cos θ − cos outer)·scale), I·t²
    /// with scale = 1/max(0.001, cos inner − cos outer).
    Spot {
        cos_outer: f32,
        scale: f32,
    },
    Directional,
}

impl PunctualLight {
    /// The spot's angular falloff toward unit direction `towards` (light → point).
    #[inline]
    fn falloff(&self, towards: Vec3A) -> f32 {
        match self.kind {
            PunctualKind::Spot { cos_outer, scale } => {
                let t = ((towards.dot(self.direction) - cos_outer) * scale).clamp(0.0, 1.0);
                t * t
            }
            _ => 1.0,
        }
    }
}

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
    texture: Option<TexRef>,
    /// Selection probability / area.
    pdf_area: f32,
    /// The clear coat's factor over the emission (0: none).
    coat: f32,
}

/// A point sampled on a light, seen from a shading point.
#[derive(Clone, Copy, Debug)]
pub struct LightSample {
    /// Unit direction from the shading point to the light.
    pub wi: Vec3A,
    /// Distance to the light (∞ for directional lights and the environment).
    pub distance: f32,
    /// Radiance (area, environment) or irradiance-like value (delta lights)
    /// arriving at the shading point, before the BSDF and cosine.
    pub radiance: Vec3A,
    /// Solid-angle density of this sample, or the selection probability of
    /// a delta light.
    pub pdf: f32,
    /// A point or directional light: no MIS.
    pub delta: bool,
}

pub struct Lights {
    emitters: Vec<Emitter>,
    punctual: Vec<PunctualLight>,
    /// Cumulative selection probabilities over emitters, punctual lights
    /// and the environment, in that order (last = 1).
    cdf: Vec<f32>,
    /// Probability of choosing the environment.
    env_prob: f32,
}

impl Lights {
    pub fn new(scene: &Scene) -> Self {
        let mut emitters = Vec::new();
        let mut weights: Vec<f64> = Vec::new();
        // each emissive texture's mean, once (not once per triangle)
        let mut texture_mean: Vec<Option<f64>> = vec![None; scene.textures.len()];
        for (i, t) in scene.triangles().enumerate() {
            let m = &scene.materials[t.material as usize];
            if m.is_emissive() {
                let cross = t.cross();
                let e = Emitter {
                    triangle: i as u32,
                    v0: t.v0,
                    e1: t.v1 - t.v0,
                    e2: t.v2 - t.v0,
                    normal: cross.normalize(),
                    area: 0.5 * cross.length(),
                    radiance: m.emission,
                    texture: m.emissive_texture,
                    pdf_area: 0.0,
                    coat: m.clearcoat.as_ref().map_or(0.0, |c| c.factor),
                };
                let mut w = e.area as f64 * (e.radiance.x + e.radiance.y + e.radiance.z) as f64;
                if let Some(r) = e.texture.filter(|r| (r.texture as usize) < scene.textures.len()) {
                    // the texture's mean: any positive weight keeps the
                    // estimate unbiased, the mean keeps its variance low
                    let i = r.texture as usize;
                    w *= *texture_mean[i].get_or_insert_with(|| {
                        let mean = scene.textures[i].mean(true);
                        ((mean.x + mean.y + mean.z) / 3.0) as f64
                    });
                }
                emitters.push(e);
                weights.push(w);
            }
        }
        let radius = 0.5 * scene.diagonal().max(1e-6) as f64;
        for l in &scene.punctual {
            let i = (l.intensity.x + l.intensity.y + l.intensity.z) as f64;
            // power / π, the emitters' unit: 4I for points and spots, E·r² for the sun
            weights.push(match l.kind {
                PunctualKind::Directional => i * radius * radius,
                _ => 4.0 * i,
            });
        }
        let env_weight = scene
            .environment
            .as_ref()
            .filter(|e| !e.is_black())
            .map(|e| std::f64::consts::PI * radius * radius * 3.0 * e.mean_radiance() as f64);
        weights.extend(env_weight);
        let total: f64 = weights.iter().sum();
        let mut cdf = Vec::with_capacity(weights.len());
        let mut acc = 0.0f64;
        for (k, w) in weights.iter().enumerate() {
            acc += w;
            cdf.push((acc / total) as f32);
            if let Some(e) = emitters.get_mut(k) {
                e.pdf_area = ((w / total) / e.area as f64) as f32;
            }
        }
        if let Some(last) = cdf.last_mut() {
            *last = 1.0;
        }
        let env_prob = env_weight.map(|w| (w / total) as f32).unwrap_or(0.0);
        if !(total > 0.0 && total.is_finite()) {
            // no light with power: nothing to sample
            cdf.clear();
        }
        Self { emitters, punctual: scene.punctual.clone(), cdf, env_prob }
    }

    pub fn is_empty(&self) -> bool {
        self.cdf.is_empty()
    }

    /// Samples a light as seen from `p`; None if there are none or the
    /// sample is unusable (back face, grazing, coincident, outside a cone).
    #[inline(always)]
    pub fn sample(&self, scene: &Scene, p: Vec3A, u: f32, v: f32, w: f32) -> Option<LightSample> {
        if self.cdf.is_empty() {
            return None;
        }
        let i = self.cdf.partition_point(|&c| c <= u).min(self.cdf.len() - 1);
        if i < self.emitters.len() {
            return self.sample_emitter(scene, &self.emitters[i], p, v, w);
        }
        self.sample_other(scene, i, p, v, w)
    }

    /// A punctual light or the environment (index `i` past the emitters).
    #[inline(never)]
    fn sample_other(&self, scene: &Scene, i: usize, p: Vec3A, v: f32, w: f32) -> Option<LightSample> {
        let prob = self.cdf[i] - if i == 0 { 0.0 } else { self.cdf[i - 1] };
        match self.punctual.get(i - self.emitters.len()) {
            Some(l) => Self::sample_punctual(l, p, prob),
            None => {
                let env = scene.environment.as_ref()?;
                let (wi, radiance, pdf) = env.sample(v, w)?;
                Some(LightSample { wi, distance: f32::INFINITY, radiance, pdf: pdf * self.env_prob, delta: false })
            }
        }
    }

    #[inline(always)]
    fn sample_emitter(&self, scene: &Scene, e: &Emitter, p: Vec3A, v: f32, w: f32) -> Option<LightSample> {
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
        let pdf = e.pdf_area * dist2 / cos_light;
        if !(pdf.is_finite() && pdf > 0.0) {
            return None;
        }
        let mut radiance = match e.texture {
            None => e.radiance,
            Some(t) => e.radiance * emission_texel(scene, e.triangle, t, b1, b2),
        };
        if e.coat > 0.0 {
            radiance *= crate::scene::material::coat_transmittance(e.coat, cos_light);
        }
        Some(LightSample { wi, distance, radiance, pdf, delta: false })
    }

    fn sample_punctual(l: &PunctualLight, p: Vec3A, prob: f32) -> Option<LightSample> {
        if !(prob > 0.0) {
            return None;
        }
        if l.kind == PunctualKind::Directional {
            return Some(LightSample {
                wi: -l.direction,
                distance: f32::INFINITY,
                radiance: l.intensity,
                pdf: prob,
                delta: true,
            });
        }
        let d = l.position - p;
        let dist2 = d.length_squared();
        if !(dist2 > 0.0 && dist2.is_finite()) {
            return None;
        }
        let distance = dist2.sqrt();
        let wi = d / distance;
        let falloff = l.falloff(-wi);
        if !(falloff > 0.0) {
            return None;
        }
        Some(LightSample { wi, distance, radiance: l.intensity * (falloff / dist2), pdf: prob, delta: true })
    }

    /// Solid-angle density with which `sample` would produce the point at
    /// distance `t` on `triangle`, where the ray meets it with |cos| = `cos_light`.
    #[inline]
    pub fn pdf(&self, triangle: u32, t: f32, cos_light: f32) -> f32 {
        // emitters are in triangle order; a non-emitter has probability 0
        let pa = match self.emitters.binary_search_by_key(&triangle, |e| e.triangle) {
            Ok(k) => self.emitters[k].pdf_area,
            Err(_) => 0.0,
        };
        if pa == 0.0 || cos_light <= 0.0 {
            return 0.0;
        }
        pa * t * t / cos_light
    }

    /// Solid-angle density of sampling the environment in a direction
    /// where the map's own density is `map_pdf`
    /// ([`crate::scene::environment::Environment::pdf`]).
    #[inline]
    pub fn env_pdf_of(&self, map_pdf: f32) -> f32 {
        if self.env_prob > 0.0 {
            self.env_prob * map_pdf
        } else {
            0.0
        }
    }
}

/// The emissive texture's linear RGB at barycentrics (b1, b2) of a
/// triangle (out of line: only textured emitters take this path).
#[inline(never)]
pub fn emission_texel(scene: &Scene, triangle: u32, t: TexRef, b1: f32, b2: f32) -> Vec3A {
    let Some(tex) = scene.textures.get(t.texture as usize) else { return Vec3A::ONE };
    let uv = scene.uv_at(triangle, t.tex_coord, b1, b2).unwrap_or(Vec2::ZERO);
    Vec3A::from(tex.sample(t.uv(uv), true).truncate())
}

impl Scene {
    /// Texture coordinates of set `set` at barycentrics (b1, b2), if the
    /// triangle has them.
    #[inline]
    pub fn uv_at(&self, triangle: u32, set: u8, b1: f32, b2: f32) -> Option<Vec2> {
        let s = self.shading.get(triangle as usize)?;
        let (bit, uvs) = if set == 0 { (flags::UV0, &self.vertices.uv0) } else { (flags::UV1, &self.vertices.uv1) };
        if s.flags & bit == 0 {
            return None;
        }
        let [a, b, c] = s.v.map(|i| uvs[i as usize]);
        Some(a * (1.0 - b1 - b2) + b * b1 + c * b2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spot_falloff_follows_the_specification() {
        let (inner, outer) = (15f32.to_radians(), 30f32.to_radians());
        let scale = 1.0 / (inner.cos() - outer.cos()).max(0.001);
        let l = PunctualLight {
            kind: PunctualKind::Spot { cos_outer: outer.cos(), scale },
            position: Vec3A::ZERO,
            direction: Vec3A::NEG_Y,
            intensity: Vec3A::ONE,
        };
        let at = |deg: f32| l.falloff(Vec3A::new(deg.to_radians().sin(), -deg.to_radians().cos(), 0.0));
        assert_eq!(at(0.0), 1.0);
        assert_eq!(at(14.0), 1.0);
        assert_eq!(at(31.0), 0.0);
        let mid = 22.5f32.to_radians();
        let t = (mid.cos() - outer.cos()) * scale;
        assert!((at(22.5) - t * t).abs() < 1e-5);
        // inner = outer: a hard edge, still finite
        let hard = PunctualLight { kind: PunctualKind::Spot { cos_outer: outer.cos(), scale: 1000.0 }, ..l };
        assert!(hard.falloff(Vec3A::NEG_Y) == 1.0);
    }
}
