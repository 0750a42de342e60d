//! Materials: the glTF metallic-roughness material with the extensions we
//! model (`KHR_materials_emissive_strength`, `_ior`, `_specular`,
//! `_transmission`, `_volume`, `_unlit`, `_clearcoat`, `_sheen`, `_anisotropy`, `_iridescence`,
//! `KHR_texture_transform`), read into
//! plain values. [`BsdfKind`] names the fast paths, so a Lambert-only or a
//! mirror scene runs the same few instructions as before textures existed.

use glam::{Vec2, Vec3A};

pub use super::layers::{coat_transmittance, Anisotropy, Clearcoat, Iridescence, LayerTexels, LayerTextures, Sheen};
use super::texture::{transform_matrix, TexRef};
use super::warnings::Warnings;
use crate::trace::bsdf::{alpha_from_roughness, f0_from_ior, PbrParams};
use crate::trace::microfacet::ALPHA_DELTA;

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BsdfKind {
    /// BRDF = albedo / π on both sides (metallic 0 and no specular layer:
    /// `KHR_materials_specular` with specularFactor 0).
    Diffuse,
    /// The ideal mirror: metallic 1, roughness 0; reflectance Schlick(base).
    Mirror,
    /// The full glTF BSDF ([`crate::trace::bsdf::Bsdf`]).
    Pbr,
    /// `KHR_materials_unlit`: camera rays see its colour; light ignores it.
    Unlit,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum AlphaMode {
    Opaque,
    /// Cut out where alpha < cutoff (shadow rays too).
    Mask(f32),
    /// Passed through with probability 1 − alpha.
    Blend,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    pub name: String,
    pub kind: BsdfKind,
    /// baseColorFactor RGB.
    pub albedo: Vec3A,
    /// baseColorFactor alpha.
    pub alpha: f32,
    pub metallic: f32,
    pub roughness: f32,
    pub ior: f32,
    /// KHR_materials_specular: the dielectric layer's weight and F0 tint.
    pub specular: f32,
    pub specular_color: Vec3A,
    pub transmission: f32,
    /// No KHR_materials_volume (or thickness 0): thin-walled.
    pub thin: bool,
    /// Beer–Lambert σ per unit length inside a volume (0 = clear).
    pub absorption: Vec3A,
    /// Emitted radiance factor, emissiveFactor × emissiveStrength (front face only).
    pub emission: Vec3A,
    pub alpha_mode: AlphaMode,
    pub base_texture: Option<TexRef>,
    pub metallic_roughness_texture: Option<TexRef>,
    pub normal_texture: Option<TexRef>,
    pub emissive_texture: Option<TexRef>,
    /// KHR_materials_clearcoat, when its factor is above 0 (boxed: the
    /// materials without one stay as small as they were).
    pub clearcoat: Option<Box<Clearcoat>>,
    /// KHR_materials_sheen, when its colour is not black (boxed likewise).
    pub sheen: Option<Box<Sheen>>,
    /// KHR_materials_anisotropy, when its strength or texture can make any.
    pub anisotropy: Option<Box<Anisotropy>>,
    /// KHR_materials_iridescence, when its factor is above 0.
    pub iridescence: Option<Box<Iridescence>>,
    /// KHR_materials_dispersion's 20/V (V the Abbe number); 0: none. Only
    /// a volume (transmission with KHR_materials_volume) disperses.
    pub dispersion: f32,
    /// KHR_materials_specular's and _transmission's textures, if any.
    pub layer_textures: Option<Box<LayerTextures>>,
    /// A hit needs [`crate::trace::surface::layer_inputs`]: some texture
    /// above, or a clear coat that looks textures or its normal up.
    pub looks_up_layers: bool,
}

impl Material {
    /// glTF's default material (no `material` on the primitive): white,
    /// metallic 1, roughness 1, as the specification says.
    pub fn default_gltf() -> Self {
        Self {
            name: "(default)".into(),
            kind: BsdfKind::Pbr,
            albedo: Vec3A::ONE,
            alpha: 1.0,
            metallic: 1.0,
            roughness: 1.0,
            ior: 1.5,
            specular: 1.0,
            specular_color: Vec3A::ONE,
            transmission: 0.0,
            thin: true,
            absorption: Vec3A::ZERO,
            emission: Vec3A::ZERO,
            alpha_mode: AlphaMode::Opaque,
            base_texture: None,
            metallic_roughness_texture: None,
            normal_texture: None,
            emissive_texture: None,
            clearcoat: None,
            sheen: None,
            anisotropy: None,
            iridescence: None,
            dispersion: 0.0,
            layer_textures: None,
            looks_up_layers: false,
        }
    }

    /// A Lambertian material (tests, generated scenes).
    pub fn lambert(name: &str, albedo: Vec3A) -> Self {
        Self {
            name: name.into(),
            kind: BsdfKind::Diffuse,
            albedo,
            metallic: 0.0,
            specular: 0.0,
            ..Self::default_gltf()
        }
    }

    /// Maps a glTF material; what it cannot model goes to `warn`; an
    /// extension's object it cannot read is the error's text.
    pub fn from_gltf(m: &gltf::Material<'_>, warn: &mut Warnings) -> Result<Self, String> {
        let name = m.name().map(str::to_string).unwrap_or_else(|| format!("material {}", m.index().unwrap_or(0)));
        let pbr = m.pbr_metallic_roughness();
        let finite = |c: f32, default: f32| if c.is_finite() { c } else { default };
        let unit = |c: f32| finite(c, 0.0).clamp(0.0, 1.0);
        let base = pbr.base_color_factor();
        let mut mat = Self {
            name: name.clone(),
            kind: BsdfKind::Pbr,
            albedo: Vec3A::new(unit(base[0]), unit(base[1]), unit(base[2])),
            alpha: unit(base[3]),
            metallic: unit(pbr.metallic_factor()),
            roughness: unit(pbr.roughness_factor()),
            ior: finite(m.ior().unwrap_or(1.5), 1.5).clamp(1.0, 5.0),
            base_texture: pbr.base_color_texture().map(|t| info_ref(&t)),
            metallic_roughness_texture: pbr.metallic_roughness_texture().map(|t| info_ref(&t)),
            normal_texture: m.normal_texture().map(|t| normal_ref(&t)),
            emissive_texture: m.emissive_texture().map(|t| info_ref(&t)),
            ..Self::default_gltf()
        };
        let strength = finite(m.emissive_strength().unwrap_or(1.0), 0.0).max(0.0);
        let e = m.emissive_factor();
        let non_negative = |c: f32| finite(c, 0.0).max(0.0);
        mat.emission = Vec3A::new(non_negative(e[0]), non_negative(e[1]), non_negative(e[2])) * strength;
        mat.alpha_mode = match m.alpha_mode() {
            gltf::material::AlphaMode::Opaque => AlphaMode::Opaque,
            gltf::material::AlphaMode::Mask => AlphaMode::Mask(finite(m.alpha_cutoff().unwrap_or(0.5), 0.5)),
            gltf::material::AlphaMode::Blend => AlphaMode::Blend,
        };
        let mut layers = LayerTextures::default();
        if let Some(s) = m.specular() {
            mat.specular = unit(s.specular_factor());
            let c = s.specular_color_factor();
            mat.specular_color = Vec3A::new(non_negative(c[0]), non_negative(c[1]), non_negative(c[2]));
            layers.specular = s.specular_texture().map(|t| info_ref(&t));
            layers.specular_color = s.specular_color_texture().map(|t| info_ref(&t));
        }
        if let Some(t) = m.transmission() {
            mat.transmission = unit(t.transmission_factor());
            layers.transmission = t.transmission_texture().map(|t| info_ref(&t));
        }
        if layers.refs().next().is_some() {
            mat.layer_textures = Some(Box::new(layers));
        }
        if let Some(v) = m.volume() {
            if v.thickness_factor() > 0.0 {
                mat.thin = false;
                let d = v.attenuation_distance();
                if d.is_finite() && d > 0.0 {
                    // Beer–Lambert: colour c remains after distance d
                    let c = v.attenuation_color().map(|c| unit(c).max(1e-6));
                    mat.absorption = Vec3A::new(-c[0].ln(), -c[1].ln(), -c[2].ln()) / d;
                }
            }
            if v.thickness_texture().is_some() {
                warn.add("volume thickness textures (the volume is used without them)", "material", &name);
            }
        }
        if let Some(c) = m.extension_value("KHR_materials_clearcoat") {
            mat.clearcoat = Clearcoat::from_json(c)?.map(|mut k| {
                k.looks_up = k.texture_refs().next().is_some() || mat.normal_texture.is_some();
                Box::new(k)
            });
            if mat.clearcoat.as_ref().is_some_and(|c| c.texture.is_some()) && mat.is_emissive() {
                warn.add("a clear coat's texture over emission (its factor darkens the emission)", "material", &name);
            }
            if c.get("extensions").and_then(|e| e.get("KHR_materials_clearcoat_ior")).is_some() {
                warn.add("KHR_materials_clearcoat_ior (the coat's IOR is 1.5)", "material", &name);
            }
        }
        if let Some(v) = m.extension_value("KHR_materials_sheen") {
            mat.sheen = Sheen::from_json(v)?.map(Box::new);
        }
        if let Some(v) = m.extension_value("KHR_materials_iridescence") {
            mat.iridescence = Iridescence::from_json(v)?.map(Box::new);
        }
        if let Some(v) = m.extension_value("KHR_materials_dispersion") {
            let d = v.get("dispersion").map(|d| d.as_f64().filter(|d| d.is_finite() && *d >= 0.0));
            match d {
                None => {}
                Some(None) => {
                    return Err(
                        "KHR_materials_dispersion's dispersion is not a number ≥ 0 (it is 20 / the Abbe number)"
                            .to_string(),
                    )
                }
                Some(Some(d)) => mat.dispersion = (d as f32).min(1000.0),
            }
            if mat.dispersion > 0.0 && mat.thin {
                warn.add(
                    "dispersion without KHR_materials_volume (a thin surface does not disperse)",
                    "material",
                    &name,
                );
            }
        }
        if let Some(v) = m.extension_value("KHR_materials_anisotropy") {
            mat.anisotropy = Anisotropy::from_json(v)?.map(Box::new);
        }
        // occlusionTexture is ignored on purpose: a path tracer computes occlusion
        for (ext, what) in
            [("KHR_materials_pbrSpecularGlossiness", "specular-glossiness (the metallic-roughness values are used)")]
        {
            if m.extension_value(ext).is_some() {
                warn.add(format!("{what} is not modelled"), "material", &name);
            }
        }
        mat.kind = mat.classify(m.unlit());
        mat.looks_up_layers = mat.layer_textures.is_some()
            || mat.clearcoat.as_ref().is_some_and(|c| c.looks_up)
            || mat.sheen.as_ref().is_some_and(|s| s.texture_refs().next().is_some())
            || mat.anisotropy.as_ref().is_some_and(|a| a.texture.is_some())
            || mat.iridescence.as_ref().is_some_and(|i| i.texture_refs().next().is_some());
        Ok(mat)
    }

    /// The fast path this material can take.
    fn classify(&self, unlit: bool) -> BsdfKind {
        if unlit {
            return BsdfKind::Unlit;
        }
        let plain = self.transmission == 0.0
            && self.metallic_roughness_texture.is_none()
            && self.clearcoat.is_none()
            && self.sheen.is_none()
            && self.anisotropy.is_none()
            && self.iridescence.is_none();
        if plain && self.metallic == 0.0 && self.specular == 0.0 {
            BsdfKind::Diffuse
        } else if plain && self.metallic == 1.0 && self.roughness == 0.0 {
            BsdfKind::Mirror
        } else {
            BsdfKind::Pbr
        }
    }

    /// Has a layer or a modifier beyond the base BSDF (a coat, a sheen,
    /// anisotropy, a film): the path takes [`crate::trace::bsdf::Bsdf::layered`].
    #[inline]
    pub fn has_layers(&self) -> bool {
        self.clearcoat.is_some() || self.sheen.is_some() || self.anisotropy.is_some() || self.iridescence.is_some()
    }

    /// The texture-coordinate set whose tangents the material needs
    /// (normal maps and anisotropy read the tangent frame), if any.
    pub fn tangent_uv_set(&self) -> Option<u8> {
        if let Some(n) = &self.normal_texture {
            return Some(n.tex_coord);
        }
        self.anisotropy.as_ref().map(|a| a.texture.as_ref().map_or(0, |t| t.tex_coord))
    }

    pub fn is_emissive(&self) -> bool {
        self.emission.max_element() > 0.0
    }

    /// Needs texture coordinates at a hit.
    pub fn is_textured(&self) -> bool {
        self.base_texture.is_some()
            || self.metallic_roughness_texture.is_some()
            || self.normal_texture.is_some()
            || self.emissive_texture.is_some()
            || self.clearcoat.as_ref().is_some_and(|c| c.texture_refs().next().is_some())
            || self.sheen.as_ref().is_some_and(|s| s.texture_refs().next().is_some())
            || self.anisotropy.as_ref().is_some_and(|a| a.texture.is_some())
            || self.iridescence.as_ref().is_some_and(|i| i.texture_refs().next().is_some())
            || self.layer_textures.is_some()
    }

    /// Every texture the material names.
    pub fn texture_refs(&self) -> impl Iterator<Item = &TexRef> {
        [&self.base_texture, &self.metallic_roughness_texture, &self.normal_texture, &self.emissive_texture]
            .into_iter()
            .flatten()
            .chain(self.clearcoat.iter().flat_map(|c| c.texture_refs()))
            .chain(self.sheen.iter().flat_map(|s| s.texture_refs()))
            .chain(self.anisotropy.iter().flat_map(|a| a.texture.iter()))
            .chain(self.iridescence.iter().flat_map(|i| i.texture_refs()))
            .chain(self.layer_textures.iter().flat_map(|l| l.refs()))
    }

    /// `p` (from [`Self::pbr_params`]) with the layers' texels applied.
    pub fn with_layer_texels(&self, mut p: PbrParams, t: &LayerTexels) -> PbrParams {
        if self.layer_textures.is_some() {
            p.specular = (self.specular * t.specular).clamp(0.0, 1.0);
            p.f0 = (self.specular_color * t.specular_color * f0_from_ior(self.ior)).min(Vec3A::ONE);
            p.transmission = (self.transmission * t.transmission).clamp(0.0, 1.0);
        }
        p
    }

    /// `p` with the IOR of colour channel `channel` (0 R, 1 G, 2 B) of a
    /// dispersive material: the extension's spread of (ior − 1)·0.025·
    /// dispersion either side of the green channel's `ior`, F0 to match.
    pub fn dispersed(&self, mut p: PbrParams, channel: u8) -> PbrParams {
        let half_spread = (self.ior - 1.0) * 0.025 * self.dispersion;
        let ior = (self.ior + half_spread * (channel as f32 - 1.0)).max(1.0);
        let f0 = f0_from_ior(self.ior);
        if f0 > 0.0 {
            p.f0 = (p.f0 * (f0_from_ior(ior) / f0)).min(Vec3A::ONE);
        }
        p.ior = ior;
        p
    }

    /// Some rays may pass through this material (alpha, unlit).
    pub fn may_pass_through(&self) -> bool {
        self.kind == BsdfKind::Unlit || self.alpha_mode != AlphaMode::Opaque
    }

    /// BSDF parameters from the factors and the looked-up texture values
    /// (`base`: linear RGB, `mr`: the metallic-roughness texel).
    pub fn pbr_params(&self, base: Vec3A, mr: Option<glam::Vec4>) -> PbrParams {
        let (metallic, roughness) = match mr {
            Some(t) => (self.metallic * t.z, self.roughness * t.y),
            None => (self.metallic, self.roughness),
        };
        let mut alpha = alpha_from_roughness(roughness);
        if alpha < ALPHA_DELTA {
            alpha = 0.0;
        }
        PbrParams {
            base,
            metallic: metallic.clamp(0.0, 1.0),
            alpha,
            f0: (self.specular_color * f0_from_ior(self.ior)).min(Vec3A::ONE),
            specular: self.specular,
            transmission: self.transmission,
            ior: self.ior,
            thin: self.thin,
        }
    }
}

/// The KHR_texture_transform of a texture reference, as raw JSON.
pub(super) fn transform_of(ext: Option<&serde_json::Value>) -> (Option<[Vec2; 3]>, Option<u32>) {
    let Some(t) = ext else { return (None, None) };
    let pair = |k: &str, d: [f32; 2]| -> [f32; 2] {
        t.get(k)
            .and_then(|v| v.as_array())
            .and_then(|a| Some([a.first()?.as_f64()? as f32, a.get(1)?.as_f64()? as f32]))
            .filter(|p| p.iter().all(|c| c.is_finite()))
            .unwrap_or(d)
    };
    let rotation = t.get("rotation").and_then(|v| v.as_f64()).map(|r| r as f32).filter(|r| r.is_finite());
    let m = transform_matrix(pair("offset", [0.0; 2]), rotation.unwrap_or(0.0), pair("scale", [1.0; 2]));
    let tex_coord = t.get("texCoord").and_then(|v| v.as_u64()).map(|c| c as u32);
    (Some(m), tex_coord)
}

fn info_ref(t: &gltf::texture::Info<'_>) -> TexRef {
    let (transform, tc) = transform_of(t.extension_value("KHR_texture_transform"));
    TexRef {
        texture: t.texture().index() as u32,
        tex_coord: tc.unwrap_or(t.tex_coord()).min(255) as u8,
        transform,
        scale: 1.0,
    }
}

fn normal_ref(t: &gltf::material::NormalTexture<'_>) -> TexRef {
    let (transform, tc) = transform_of(t.extension_value("KHR_texture_transform"));
    let scale = if t.scale().is_finite() { t.scale() } else { 1.0 };
    TexRef {
        texture: t.texture().index() as u32,
        tex_coord: tc.unwrap_or(t.tex_coord()).min(255) as u8,
        transform,
        scale,
    }
}

/// Mirror direction of incident direction `d` about normal `n`.
#[inline]
pub fn reflect(d: Vec3A, n: Vec3A) -> Vec3A {
    d - n * (2.0 * d.dot(n))
}
