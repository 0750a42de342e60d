//! What a path needs at a hit: position, geometric and shading normals,
//! and the material's inputs after textures and vertex colours. A flat,
//! untextured triangle (the Cornell box) skips every lookup: the fast path
//! is the factors and the face normal, exactly as before textures existed.
//! Also the rays' pass-through rules for alpha and unlit materials.

use glam::{Vec2, Vec3A, Vec4};

use super::integrator::World;
use crate::rng::SampleRng;
use crate::scene::camera::Ray;
use crate::scene::material::{AlphaMode, BsdfKind, LayerTexels, Material};
use crate::scene::mesh::flags;
use crate::scene::{Instance, Scene, Triangle};
use crate::trace::bvh::{Hit, NO_INSTANCE};

/// A hit, shaded.
#[derive(Clone, Copy, Debug)]
pub struct Surface {
    pub p: Vec3A,
    /// Unit geometric normal, turned to the side the ray came from.
    pub ng: Vec3A,
    /// Unit shading normal on the same side (= ng for flat triangles).
    pub ns: Vec3A,
    /// ns differs from ng (interpolated or mapped normals).
    pub bent: bool,
    /// The ray arrived on the front (counter-clockwise) face.
    pub front: bool,
    /// −ray.dir · front normal.
    pub cos_front: f32,
    /// Base colour (RGB) after texture and vertex colour.
    pub base: Vec3A,
    /// The metallic-roughness texel (B metal, G rough), if textured.
    pub mr: Option<Vec4>,
    /// Tangent (xyz) and handedness (w) for the shading frame, if any.
    pub tangent: Option<Vec4>,
    /// Emitted radiance toward the ray (front face only).
    pub emission: Vec3A,
}

/// Barycentrics (b1, b2) of point `p` in triangle `t`.
#[inline]
pub fn barycentrics(t: &Triangle, p: Vec3A) -> (f32, f32) {
    let (e1, e2, vp) = (t.v1 - t.v0, t.v2 - t.v0, p - t.v0);
    let (d00, d01, d11) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
    let (d20, d21) = (vp.dot(e1), vp.dot(e2));
    let denom = d00 * d11 - d01 * d01;
    if !(denom.abs() > 0.0) {
        return (0.0, 0.0);
    }
    let b1 = (d11 * d20 - d01 * d21) / denom;
    let b2 = (d00 * d21 - d01 * d20) / denom;
    (b1.clamp(0.0, 1.0), b2.clamp(0.0, 1.0 - b1.clamp(0.0, 1.0)))
}

/// Interpolated vertex attributes at a hit.
struct Attributes {
    normal: Option<Vec3A>,
    uv: [Vec2; 2],
    color: Vec4,
    tangent: Option<Vec4>,
}

/// The instance a hit belongs to, if any.
#[inline]
fn instance_of<'a>(scene: &'a Scene, hit: &Hit) -> Option<&'a Instance> {
    (hit.instance != NO_INSTANCE).then(|| &scene.instances[hit.instance as usize])
}

/// `p` in the space of the hit's triangle (its prototype's for an instance).
#[inline]
fn in_triangle_space(instance: Option<&Instance>, p: Vec3A) -> Vec3A {
    instance.map_or(p, |i| i.to_object.transform_point3a(p))
}

/// The attributes at barycentrics (b1, b2); an instance's normals and
/// tangents are mapped to world space vertex by vertex, before they are
/// interpolated, as flattening maps them when it loads the copy.
fn attributes(scene: &Scene, triangle: u32, b1: f32, b2: f32, instance: Option<&Instance>) -> Attributes {
    let s = scene.shading_of(triangle as usize);
    let b0 = 1.0 - b1 - b2;
    let vd = &scene.vertices;
    let [i, j, k] = s.v.map(|v| v as usize);
    let lerp2 = |a: &[Vec2]| a[i] * b0 + a[j] * b1 + a[k] * b2;
    let lerp4 = |a: &[Vec4]| a[i] * b0 + a[j] * b1 + a[k] * b2;
    let normal = |v: usize| instance.map_or(vd.normal[v], |x| x.normal_to_world(vd.normal[v]));
    let tangent = |v: usize| {
        let t = vd.tangent[v];
        instance.map_or(t, |x| {
            let w = x.to_world.transform_vector3a(Vec3A::from(t.truncate())).normalize_or_zero();
            w.extend(if x.mirrors { -t.w } else { t.w })
        })
    };
    let has = |bit: u8| s.flags & bit != 0;
    Attributes {
        normal: has(flags::NORMAL)
            .then(|| normal(i) * b0 + normal(j) * b1 + normal(k) * b2)
            .and_then(|n| n.try_normalize()),
        uv: [
            if has(flags::UV0) { lerp2(&vd.uv0) } else { Vec2::ZERO },
            if has(flags::UV1) { lerp2(&vd.uv1) } else { Vec2::ZERO },
        ],
        color: if has(flags::COLOR) { lerp4(&vd.color) } else { Vec4::ONE },
        tangent: has(flags::TANGENT)
            .then(|| tangent(i) * b0 + tangent(j) * b1 + tangent(k) * b2)
            .filter(|t| t.truncate().length_squared() > 1e-12),
    }
}

fn lookup(scene: &Scene, t: &crate::scene::texture::TexRef, uv: &[Vec2; 2], srgb: bool) -> Vec4 {
    match scene.textures.get(t.texture as usize) {
        Some(tex) => tex.sample(t.uv(uv[t.tex_coord.min(1) as usize]), srgb),
        None => Vec4::ONE,
    }
}

/// Shades a hit of `ray` on triangle `hit.triangle`.
#[inline(always)]
pub fn shade(world: &World, ray: &Ray, hit: &Hit) -> Surface {
    let scene = &world.scene;
    let n = hit.normal;
    let material = &scene.materials[scene.faces[hit.triangle as usize].material as usize];
    let cos_front = -ray.dir.dot(n);
    let front = cos_front > 0.0;
    let ng = if front { n } else { -n };
    let p = ray.origin + ray.dir * hit.t;
    let emission = if front { material.emission } else { Vec3A::ZERO };
    let plain =
        !world.has_attributes || (scene.shading_of(hit.triangle as usize).flags == 0 && !material.is_textured());
    // the literal is written in each branch on purpose: building one Surface
    // before the branch costs 2.4 % more instructions per path (callgrind)
    if plain {
        return Surface {
            p,
            ng,
            ns: ng,
            bent: false,
            front,
            cos_front,
            base: material.albedo,
            mr: None,
            tangent: None,
            emission,
        };
    }
    shade_attributes(
        world,
        ray,
        hit,
        Surface {
            p,
            ng,
            ns: ng,
            bent: false,
            front,
            cos_front,
            base: material.albedo,
            mr: None,
            tangent: None,
            emission,
        },
    )
}

/// [`shade`] for a triangle with vertex attributes or a textured material.
#[inline(never)]
fn shade_attributes(world: &World, ray: &Ray, hit: &Hit, flat: Surface) -> Surface {
    let scene = &world.scene;
    let n = hit.normal;
    let tri = scene.triangle(hit.triangle as usize);
    let material = &scene.materials[tri.material as usize];
    let Surface { p, ng, front, cos_front, emission, .. } = flat;
    let instance = instance_of(scene, hit);
    let (b1, b2) = barycentrics(&tri, in_triangle_space(instance, p));
    let a = attributes(scene, hit.triangle, b1, b2, instance);
    let mut base = material.albedo * Vec3A::from(a.color.truncate());
    if let Some(t) = &material.base_texture {
        base *= Vec3A::from(lookup(scene, t, &a.uv, true).truncate());
    }
    let mr = material.metallic_roughness_texture.as_ref().map(|t| lookup(scene, t, &a.uv, false));
    let mut emission = emission;
    if let (true, Some(t)) = (front, &material.emissive_texture) {
        emission *= Vec3A::from(lookup(scene, t, &a.uv, true).truncate());
    }
    // the interpolated normal on the ray's side, bent by a normal map
    let unmapped = a.normal.unwrap_or(n);
    let mut ns = unmapped;
    let mut tangent = a.tangent;
    if let Some(t) = &material.normal_texture {
        if let Some((bent, tt)) = bend(unmapped, a.tangent, lookup(scene, t, &a.uv, false), t.scale) {
            ns = bent;
            tangent = Some(tt);
        }
    }
    let ns = match facing_viewer(ns, front, ray.dir) {
        Some(ns) => ns,
        None => {
            tangent = None;
            ng
        }
    };
    Surface { p, ng, ns, bent: ns != ng, front, cos_front, base: base.max(Vec3A::ZERO), mr, tangent, emission }
}

/// What a material's layers need beyond [`Surface`] (whose size every
/// path pays for, so it carries nothing of theirs): the specular,
/// transmission, sheen, anisotropy and iridescence textures' texels, the clear coat's weight and roughness
/// texels and its unit normal where that is not `s.ns` (the unmapped normal
/// under a base normal map, or the coat's own map). Computed again from the
/// hit, only for materials that have any of these
/// ([`Material::looks_up_layers`]).
#[inline(never)]
pub fn layer_inputs(world: &World, ray_dir: Vec3A, hit: &Hit, s: &Surface, material: &Material) -> LayerTexels {
    let scene = &world.scene;
    let instance = instance_of(scene, hit);
    let (b1, b2) = barycentrics(&scene.triangle(hit.triangle as usize), in_triangle_space(instance, s.p));
    let a = attributes(scene, hit.triangle, b1, b2, instance);
    let texel =
        |t: &Option<crate::scene::texture::TexRef>, srgb: bool| t.as_ref().map(|t| lookup(scene, t, &a.uv, srgb));
    let mut out = LayerTexels::default();
    if let Some(l) = &material.layer_textures {
        out.specular = texel(&l.specular, false).map_or(1.0, |t| t.w);
        out.specular_color = texel(&l.specular_color, true).map_or(Vec3A::ONE, |t| Vec3A::from(t.truncate()));
        out.transmission = texel(&l.transmission, false).map_or(1.0, |t| t.x);
    }
    if let Some(sh) = &material.sheen {
        let color = texel(&sh.color_texture, true).map_or(Vec3A::ONE, |t| Vec3A::from(t.truncate()));
        out.sheen = color.extend(texel(&sh.roughness_texture, false).map_or(1.0, |t| t.w));
    }
    if let Some(i) = &material.iridescence {
        out.iridescence = Vec2::new(
            texel(&i.texture, false).map_or(1.0, |t| t.x),
            texel(&i.thickness_texture, false).map_or(1.0, |t| t.y),
        );
    }
    if let Some(t) = material.anisotropy.as_ref().and_then(|a| texel(&a.texture, false)) {
        out.anisotropy = Vec3A::from(t.truncate());
    }
    if let Some(c) = material.clearcoat.as_ref().filter(|c| c.looks_up) {
        out.coat = Vec2::new(
            texel(&c.texture, false).map_or(1.0, |t| t.x),
            texel(&c.roughness_texture, false).map_or(1.0, |t| t.y),
        );
        let unmapped = a.normal.unwrap_or(hit.normal);
        // the coat is bent by its own normal map, not by the base's
        let own = c
            .normal_texture
            .as_ref()
            .and_then(|t| bend(unmapped, a.tangent, lookup(scene, t, &a.uv, false), t.scale).map(|(bent, _)| bent));
        let nc = facing_viewer(own.unwrap_or(unmapped), s.front, ray_dir).unwrap_or(s.ng);
        out.coat_normal = (nc != s.ns).then_some(nc);
    }
    out
}

/// Normal `n` bent by a tangent-space normal-map texel (× `scale` in x, y),
/// and the tangent made orthogonal to `n`; None without a usable tangent.
fn bend(n: Vec3A, tangent: Option<Vec4>, texel: Vec4, scale: f32) -> Option<(Vec3A, Vec4)> {
    let tg = tangent?;
    let m = (Vec3A::from(texel.truncate()) * 2.0 - Vec3A::ONE) * Vec3A::new(scale, scale, 1.0);
    let tt = (Vec3A::from(tg.truncate()) - n * n.dot(Vec3A::from(tg.truncate()))).normalize_or_zero();
    let bt = n.cross(tt) * if tg.w < 0.0 { -1.0 } else { 1.0 };
    let bent = (tt * m.x + bt * m.y + n * m.z).normalize_or_zero();
    (bent != Vec3A::ZERO && tt != Vec3A::ZERO).then(|| (bent, tt.extend(tg.w)))
}

/// A shading normal turned to the side the ray arrived on; None where it
/// faces away from the viewer, since it would leak light there (the caller
/// keeps the geometric normal, which decides sidedness).
fn facing_viewer(n: Vec3A, front: bool, ray_dir: Vec3A) -> Option<Vec3A> {
    let n = if front { n } else { -n };
    (n.dot(-ray_dir) > 0.0 && n.is_finite()).then_some(n)
}

/// The coverage (alpha) of a hit for pass-through: base alpha × texture
/// alpha × vertex alpha.
fn coverage(scene: &Scene, material: &Material, hit: &Hit, p: Vec3A) -> f32 {
    let tri = scene.triangle(hit.triangle as usize);
    let mut alpha = material.alpha;
    let s = scene.shading_of(hit.triangle as usize);
    if material.base_texture.is_some() || s.flags & flags::COLOR != 0 {
        let instance = instance_of(scene, hit);
        let (b1, b2) = barycentrics(&tri, in_triangle_space(instance, p));
        let a = attributes(scene, hit.triangle, b1, b2, instance);
        alpha *= a.color.w;
        if let Some(t) = &material.base_texture {
            alpha *= lookup(scene, t, &a.uv, true).w;
        }
    }
    alpha
}

/// Random dimensions for pass-through decisions start here (far from the
/// path's own 2 + 6·v layout, so adding them changed no other sample).
const PASS_DIMENSION: u64 = 1 << 40;
/// Decisions per path vertex (the hard cap on transparent layers per ray).
pub const MAX_PASS_THROUGH: u64 = 1024;

/// Whether a ray goes through the hit surface instead of stopping there.
/// `camera`: the ray is a camera ray (unlit surfaces stop those only).
/// `stream` separates closest-hit (0) and shadow (1) decisions.
#[inline]
pub fn passes_through(
    world: &World,
    hit: &Hit,
    p: Vec3A,
    camera: bool,
    decision: (u32, u64, u64),
    rng: &mut SampleRng,
) -> bool {
    let scene = &world.scene;
    let material = &scene.materials[scene.faces[hit.triangle as usize].material as usize];
    if material.kind == BsdfKind::Unlit {
        return !camera;
    }
    match material.alpha_mode {
        AlphaMode::Opaque => false,
        AlphaMode::Mask(cutoff) => coverage(scene, material, hit, p) < cutoff,
        AlphaMode::Blend => {
            let (segment, stream, k) = decision;
            rng.set_dimension(PASS_DIMENSION + ((segment as u64 * 2 + stream) * MAX_PASS_THROUGH + k));
            rng.next_f32() >= coverage(scene, material, hit, p)
        }
    }
}
