//! The layers and modifiers a glTF material may add to its base, read
//! from the extensions' JSON (which the `gltf` crate does not type):
//! `KHR_materials_clearcoat`, `_sheen`, `_anisotropy`, `_iridescence`, and
//! the textures of `_specular` and `_transmission`; with what a hit looks
//! up for them ([`LayerTexels`]) and how each turns into the BSDF's inputs.

use glam::{Vec2, Vec3A};

use super::material::transform_of;
use super::texture::TexRef;
use crate::trace::bsdf::{alpha_from_roughness, Anisotropic, CoatParams, IridescenceParams, SheenParams};
use crate::trace::microfacet::ALPHA_DELTA;

/// Textures of the layers' weights, each × its factor.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LayerTextures {
    /// KHR_materials_specular's specularTexture (its A channel).
    pub specular: Option<TexRef>,
    /// specularColorTexture (RGB, sRGB).
    pub specular_color: Option<TexRef>,
    /// KHR_materials_transmission's transmissionTexture (its R channel).
    pub transmission: Option<TexRef>,
}

impl LayerTextures {
    pub(super) fn refs(&self) -> impl Iterator<Item = &TexRef> {
        [&self.specular, &self.specular_color, &self.transmission].into_iter().flatten()
    }
}

/// What [`crate::trace::surface::layer_inputs`] looked up at a hit; 1
/// where a material has no texture.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LayerTexels {
    pub specular: f32,
    pub specular_color: Vec3A,
    pub transmission: f32,
    /// The clear coat's weight (R) and roughness (G) texels.
    pub coat: Vec2,
    /// The sheen's colour texel (RGB, linear) and roughness texel (A).
    pub sheen: glam::Vec4,
    /// The anisotropy texel (RG: direction, B: strength; (1, ½, 1) without one).
    pub anisotropy: Vec3A,
    /// The iridescence factor texel (R) and thickness texel (G).
    pub iridescence: Vec2,
    /// The clear coat's unit normal where it is not the shading normal.
    pub coat_normal: Option<Vec3A>,
}

impl Default for LayerTexels {
    fn default() -> Self {
        Self {
            specular: 1.0,
            specular_color: Vec3A::ONE,
            transmission: 1.0,
            coat: Vec2::ONE,
            sheen: glam::Vec4::ONE,
            anisotropy: Vec3A::new(1.0, 0.5, 1.0),
            iridescence: Vec2::ONE,
            coat_normal: None,
        }
    }
}

/// `KHR_materials_clearcoat`: a GGX coat (IOR 1.5) over the whole material.
#[derive(Clone, Debug, PartialEq)]
pub struct Clearcoat {
    pub factor: f32,
    pub roughness: f32,
    /// × factor (its R channel).
    pub texture: Option<TexRef>,
    /// × roughness (its G channel).
    pub roughness_texture: Option<TexRef>,
    /// The coat's own normal map; without it the coat keeps the surface's
    /// unmapped normal even where the base has a normal map.
    pub normal_texture: Option<TexRef>,
    /// A hit needs [`crate::trace::surface::layer_inputs`] for the coat: it
    /// has a texture, or the base a normal map the coat does not share.
    pub looks_up: bool,
}

impl Clearcoat {
    /// The extension's object; None when its factor is 0 (the layer is off).
    pub(super) fn from_json(c: &serde_json::Value) -> Result<Option<Self>, String> {
        let number = |k: &str, default: f32| {
            c.get(k).and_then(|v| v.as_f64()).map(|v| v as f32).filter(|v| v.is_finite()).unwrap_or(default)
        };
        let factor = number("clearcoatFactor", 0.0).clamp(0.0, 1.0);
        if factor == 0.0 {
            return Ok(None);
        }
        let texture = |k: &str| json_texture_ref(c, "KHR_materials_clearcoat", k);
        Ok(Some(Self {
            factor,
            roughness: number("clearcoatRoughnessFactor", 0.0).clamp(0.0, 1.0),
            texture: texture("clearcoatTexture")?,
            roughness_texture: texture("clearcoatRoughnessTexture")?,
            normal_texture: texture("clearcoatNormalTexture")?,
            looks_up: false,
        }))
    }

    pub(super) fn texture_refs(&self) -> impl Iterator<Item = &TexRef> {
        [&self.texture, &self.roughness_texture, &self.normal_texture].into_iter().flatten()
    }
}

/// A number inside an extension's JSON object (`default` where the key is
/// absent); anything but a finite number is the error's text.
fn json_number(object: &serde_json::Value, ext: &str, key: &str, default: f32) -> Result<f32, String> {
    match object.get(key) {
        None => Ok(default),
        Some(x) => x
            .as_f64()
            .filter(|x| x.is_finite())
            .map(|x| x as f32)
            .ok_or_else(|| format!("{ext}'s {key} is not a finite number")),
    }
}

/// A texture reference inside an extension's JSON object (`ext` names it
/// in the error); None where the key is absent.
fn json_texture_ref(object: &serde_json::Value, ext: &str, key: &str) -> Result<Option<TexRef>, String> {
    let Some(t) = object.get(key) else { return Ok(None) };
    let index = t
        .get("index")
        .and_then(|i| i.as_u64())
        .filter(|&i| i <= u32::MAX as u64)
        .ok_or_else(|| format!("{ext}'s {key} has no valid \"index\" (a texture's number is required)"))?;
    let (transform, tc) = transform_of(t.get("extensions").and_then(|e| e.get("KHR_texture_transform")));
    let own = t.get("texCoord").and_then(|v| v.as_u64()).unwrap_or(0);
    let scale = t.get("scale").and_then(|v| v.as_f64()).map(|v| v as f32).filter(|v| v.is_finite());
    Ok(Some(TexRef {
        texture: index as u32,
        tex_coord: tc.map_or(own, u64::from).min(255) as u8,
        transform,
        scale: scale.unwrap_or(1.0),
    }))
}

/// `KHR_materials_sheen`: a Charlie sheen over the base, under any coat.
#[derive(Clone, Debug, PartialEq)]
pub struct Sheen {
    /// sheenColorFactor (linear RGB).
    pub color: Vec3A,
    pub roughness: f32,
    /// × color (sRGB, its RGB channels).
    pub color_texture: Option<TexRef>,
    /// × roughness (its A channel).
    pub roughness_texture: Option<TexRef>,
}

impl Sheen {
    /// The extension's object; None when its colour is black (no sheen).
    pub(super) fn from_json(v: &serde_json::Value) -> Result<Option<Self>, String> {
        let ext = "KHR_materials_sheen";
        let color = match v.get("sheenColorFactor") {
            None => Vec3A::ZERO,
            Some(c) => {
                let a = c.as_array().filter(|a| a.len() == 3).ok_or_else(|| {
                    format!("{ext}'s sheenColorFactor is not three numbers (write [r, g, b], each in 0..1)")
                })?;
                let mut rgb = [0.0f32; 3];
                for (o, x) in rgb.iter_mut().zip(a) {
                    let x = x
                        .as_f64()
                        .filter(|x| x.is_finite())
                        .ok_or_else(|| format!("{ext}'s sheenColorFactor has a value that is not a finite number"))?;
                    *o = (x as f32).clamp(0.0, 1.0);
                }
                Vec3A::from(rgb)
            }
        };
        let color_texture = json_texture_ref(v, ext, "sheenColorTexture")?;
        let roughness_texture = json_texture_ref(v, ext, "sheenRoughnessTexture")?;
        if color.max_element() == 0.0 {
            return Ok(None);
        }
        let roughness = v.get("sheenRoughnessFactor").and_then(|r| r.as_f64()).filter(|r| r.is_finite());
        Ok(Some(Self {
            color,
            roughness: roughness.unwrap_or(0.0).clamp(0.0, 1.0) as f32,
            color_texture,
            roughness_texture,
        }))
    }

    pub(super) fn texture_refs(&self) -> impl Iterator<Item = &TexRef> {
        [&self.color_texture, &self.roughness_texture].into_iter().flatten()
    }

    /// The sheen's BSDF parameters from its factors and texel (RGB: the
    /// colour texture's, A: the roughness texture's; 1 where it has none).
    pub fn params(&self, texel: glam::Vec4) -> SheenParams {
        SheenParams {
            color: (self.color * Vec3A::from(texel.truncate())).clamp(Vec3A::ZERO, Vec3A::ONE),
            roughness: (self.roughness * texel.w).clamp(0.0, 1.0),
        }
    }
}

/// `KHR_materials_anisotropy`: the base's GGX stretched along a direction
/// in tangent space.
#[derive(Clone, Debug, PartialEq)]
pub struct Anisotropy {
    /// anisotropyStrength in [0, 1].
    pub strength: f32,
    /// anisotropyRotation (radians, counter-clockwise from the tangent) as
    /// its cosine and sine.
    pub rotation: Vec2,
    /// RG: direction (2x − 1), B: × strength.
    pub texture: Option<TexRef>,
}

impl Anisotropy {
    /// The extension's object; None when it cannot stretch anything
    /// (strength 0, the default, with or without a texture).
    pub(super) fn from_json(v: &serde_json::Value) -> Result<Option<Self>, String> {
        let ext = "KHR_materials_anisotropy";
        let number = |k: &str| json_number(v, ext, k, 0.0);
        let (strength, angle) = (number("anisotropyStrength")?.clamp(0.0, 1.0), number("anisotropyRotation")?);
        let texture = json_texture_ref(v, ext, "anisotropyTexture")?;
        if strength == 0.0 {
            return Ok(None);
        }
        Ok(Some(Self { strength, rotation: Vec2::new(libm::cosf(angle), libm::sinf(angle)), texture }))
    }

    /// The direction (unit, tangent space) and the stretched lobe for
    /// roughness² `alpha`, from the texel in `t` (the default texel where
    /// there is no texture: direction (1, 0), strength × 1).
    pub fn params(&self, alpha: f32, t: &LayerTexels) -> (Vec2, Anisotropic) {
        let d = Vec2::new(2.0 * t.anisotropy.x - 1.0, 2.0 * t.anisotropy.y - 1.0);
        let (c, s) = (self.rotation.x, self.rotation.y);
        let turned = Vec2::new(c * d.x - s * d.y, s * d.x + c * d.y).normalize_or_zero();
        let dir = if turned == Vec2::ZERO { Vec2::X } else { turned };
        (dir, Anisotropic::from_strength(alpha, self.strength * t.anisotropy.z))
    }
}

/// `KHR_materials_iridescence`: a thin film over the base.
#[derive(Clone, Debug, PartialEq)]
pub struct Iridescence {
    pub factor: f32,
    /// × factor (its R channel).
    pub texture: Option<TexRef>,
    pub ior: f32,
    /// The thickness range in nanometres: mix(min, max, the thickness
    /// texture's G); without that texture, the maximum.
    pub thickness: Vec2,
    pub thickness_texture: Option<TexRef>,
}

impl Iridescence {
    /// The extension's object; None when its factor is 0 (the default).
    pub(super) fn from_json(v: &serde_json::Value) -> Result<Option<Self>, String> {
        let ext = "KHR_materials_iridescence";
        let number = |k: &str, default: f32| json_number(v, ext, k, default);
        let factor = number("iridescenceFactor", 0.0)?.clamp(0.0, 1.0);
        let ior = number("iridescenceIor", 1.3)?;
        let (min, max) = (number("iridescenceThicknessMinimum", 100.0)?, number("iridescenceThicknessMaximum", 400.0)?);
        if !(ior >= 1.0) {
            return Err(format!("{ext}'s iridescenceIor is {ior}: an index of refraction is at least 1"));
        }
        if !(min >= 0.0 && max >= 0.0) {
            return Err(format!("{ext}'s thickness range {min}..{max} nm is negative (thicknesses are ≥ 0)"));
        }
        let texture = json_texture_ref(v, ext, "iridescenceTexture")?;
        let thickness_texture = json_texture_ref(v, ext, "iridescenceThicknessTexture")?;
        if factor == 0.0 {
            return Ok(None);
        }
        Ok(Some(Self { factor, texture, ior: ior.min(5.0), thickness: Vec2::new(min, max), thickness_texture }))
    }

    pub(super) fn texture_refs(&self) -> impl Iterator<Item = &TexRef> {
        [&self.texture, &self.thickness_texture].into_iter().flatten()
    }

    /// The film at a point from the texels in `t` (1 where there is none).
    pub fn params(&self, t: &LayerTexels) -> IridescenceParams {
        let g = if self.thickness_texture.is_some() { t.iridescence.y } else { 1.0 };
        IridescenceParams {
            factor: (self.factor * t.iridescence.x).clamp(0.0, 1.0),
            ior: self.ior,
            thickness: self.thickness.x + (self.thickness.y - self.thickness.x) * g,
        }
    }
}

impl Clearcoat {
    /// The coat's BSDF parameters from its factors and texels (`texel`: the
    /// weight texture's R and the roughness texture's G, 1 where it has
    /// none); its normal is the shading normal until the caller says otherwise.
    pub fn params(&self, texel: Vec2) -> CoatParams {
        let alpha = alpha_from_roughness(self.roughness * texel.y);
        CoatParams {
            weight: (self.factor * texel.x).clamp(0.0, 1.0),
            alpha: if alpha < ALPHA_DELTA { 0.0 } else { alpha },
            normal: Vec3A::Z,
        }
    }
}

/// What of an emission leaves through a clear coat of weight `coat` seen
/// at `cos` from the (geometric) normal: 1 − coat·F_c(cos), the
/// extension's `coated_emission`. The same on both sides of MIS: the hit
/// that sees the emitter and the light sample that picks it.
#[inline]
pub fn coat_transmittance(coat: f32, cos: f32) -> f32 {
    let m = (1.0 - cos).clamp(0.0, 1.0);
    1.0 - coat * (0.04 + 0.96 * (m * m) * (m * m) * m)
}
