//! Materials: two-sided Lambertian diffuse and the ideal mirror (DESIGN §5),
//! as eval / sample / pdf in the local frame of the side being shaded.

use glam::Vec3A;

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BsdfKind {
    /// BRDF = albedo / π on both sides of the surface.
    Diffuse,
    /// Perfect specular reflection, reflectance = base colour, no Fresnel.
    Mirror,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    pub name: String,
    pub kind: BsdfKind,
    /// Albedo (diffuse) or reflectance (mirror): glTF baseColorFactor RGB.
    pub albedo: Vec3A,
    /// Emitted radiance, emissiveFactor × emissiveStrength (front face only).
    pub emission: Vec3A,
}

impl Material {
    /// glTF's default material (no `material` on the primitive): white,
    /// metallic 1, roughness 1, which we render as white diffuse.
    pub fn default_gltf() -> Self {
        Self { name: "(default)".into(), kind: BsdfKind::Diffuse, albedo: Vec3A::ONE, emission: Vec3A::ZERO }
    }

    /// Maps a glTF material; every feature it cannot model goes to `warn`.
    pub fn from_gltf(m: &gltf::Material<'_>, warn: &mut dyn FnMut(String)) -> Self {
        let name = m.name().map(str::to_string).unwrap_or_else(|| format!("material {}", m.index().unwrap_or(0)));
        let pbr = m.pbr_metallic_roughness();
        let base = pbr.base_color_factor();
        let (metallic, roughness) = (pbr.metallic_factor(), pbr.roughness_factor());
        if pbr.base_color_texture().is_some() || pbr.metallic_roughness_texture().is_some() {
            warn(format!("material '{name}': textures are not modelled; its factors are used"));
        }
        if m.normal_texture().is_some() || m.occlusion_texture().is_some() || m.emissive_texture().is_some() {
            warn(format!("material '{name}': normal/occlusion/emissive textures are not modelled"));
        }
        if m.alpha_mode() != gltf::material::AlphaMode::Opaque {
            warn(format!("material '{name}': alphaMode {:?} is not modelled; rendered opaque", m.alpha_mode()));
        }
        let kind = if metallic == 1.0 && roughness == 0.0 {
            BsdfKind::Mirror
        } else {
            if metallic != 0.0 {
                warn(format!(
                    "material '{name}': metallic={metallic} roughness={roughness} has no exact model; rendered as diffuse base colour"
                ));
            }
            BsdfKind::Diffuse
        };
        let clamp = |c: f32| if c.is_finite() { c.max(0.0) } else { 0.0 };
        let strength = m.emissive_strength().unwrap_or(1.0);
        let e = m.emissive_factor();
        let emission = Vec3A::new(clamp(e[0] * strength), clamp(e[1] * strength), clamp(e[2] * strength));
        Self { name, kind, albedo: Vec3A::new(clamp(base[0]), clamp(base[1]), clamp(base[2])), emission }
    }

    pub fn is_emissive(&self) -> bool {
        self.emission.max_element() > 0.0
    }

    /// BRDF value for a diffuse surface (independent of directions).
    #[inline]
    pub fn eval_diffuse(&self) -> Vec3A {
        self.albedo * std::f32::consts::FRAC_1_PI
    }
}

/// Mirror direction of incident direction `d` about normal `n`.
#[inline]
pub fn reflect(d: Vec3A, n: Vec3A) -> Vec3A {
    d - n * (2.0 * d.dot(n))
}
