//! Radiance of one camera path: unidirectional path tracing with next-event
//! estimation (emitters, punctual lights and the environment sampled by
//! power) and multiple importance sampling between light and BSDF sampling
//! (Veach's power heuristic; delta lights and delta lobes take no MIS).
//!
//! `max_depth` has Mitsuba 3's meaning: the longest path in segments from the
//! camera (1 = emitters seen directly, 2 = direct lighting, …); −1 means
//! unbounded with Russian roulette from the fifth vertex, as Mitsuba does. A
//! hard cap of [`HARD_MAX_DEPTH`] segments ends paths that could otherwise
//! bounce for ever (a closed mirror box with roulette off).

use glam::Vec3A;

use crate::dimensions::PathDims;
use crate::rng::SampleRng;
use crate::scene::camera::Ray;
use crate::scene::light::LightSample;
use crate::scene::material::{reflect, BsdfKind, Material};
use crate::trace::bsdf::{Bsdf, Layers, PbrParams};
use crate::trace::bvh::Hit;
use crate::trace::sampling::{cosine_hemisphere_pdf, frame_from_normal, power_heuristic, sample_cosine_hemisphere};
use crate::trace::surface::{layer_inputs, passes_through, shade, Surface, MAX_PASS_THROUGH};
use crate::trace::Tally;

/// Paths never have more segments than this, whatever `max_depth` says.
pub const HARD_MAX_DEPTH: u32 = 1024;
/// Roulette starts once a path has this many vertices (Mitsuba's rr_depth).
pub const RR_DEPTH: u32 = 5;

pub use super::world::World;

#[derive(Clone, Copy, Debug)]
pub struct TraceSettings {
    /// Mitsuba's max_depth; −1 = unbounded with roulette.
    pub max_depth: i32,
    /// Constant radiance of rays that leave the scene.
    pub background: Vec3A,
}

/// What one camera path returns: radiance and the first hit's geometry.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PathSample {
    /// Linear RGB radiance; finite and non-negative.
    pub radiance: [f32; 3],
    /// Geometric factor |cos θ| / d² of the first hit (0 on a miss).
    pub g: f32,
    /// Distance to the first hit (∞ on a miss).
    pub depth: f32,
}

/// Per-path counters, summed by the caller.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PathStats {
    pub closest_rays: u64,
    pub shadow_rays: u64,
    /// Closest-hit rays that found a surface: the path vertices shaded.
    pub hits: u64,
    /// Paths whose radiance came out non-finite or negative and was zeroed.
    pub discarded: u64,
    /// The BVH walks' work over all these rays (closest-hit and shadow).
    pub bvh: Tally,
}

impl PathStats {
    /// Saturating: counters that arrive from the network are bounded, but
    /// a sum must never wrap or panic.
    pub fn add(&mut self, o: &PathStats) {
        self.closest_rays = self.closest_rays.saturating_add(o.closest_rays);
        self.shadow_rays = self.shadow_rays.saturating_add(o.shadow_rays);
        self.hits = self.hits.saturating_add(o.hits);
        self.discarded = self.discarded.saturating_add(o.discarded);
        self.bvh.add(&o.bvh);
    }
}

/// The closest hit that stops the ray (alpha cut-outs and, for rays other
/// than camera rays, unlit surfaces let it through).
#[inline(always)]
fn intersect(
    world: &World,
    ray: &Ray,
    camera: bool,
    segment: u32,
    rng: &mut SampleRng,
    tally: &mut Tally,
) -> Option<Hit> {
    if !world.pass_through {
        return world.bvh.intersect_at::<0>(ray.origin, ray.dir, ray.tmin, ray.tmax, tally);
    }
    intersect_passing(world, ray, camera, segment, rng, tally)
}

super::simd::out_of_line_in_the_loops_copy! {
    /// [`intersect`] in a scene where some surfaces let rays through (out
    /// of line, in the loop's copy: see the macro).
    fn intersect_passing, intersect_passing_avx2 => intersect_passing_body(
        world: &World,
        ray: &Ray,
        camera: bool,
        segment: u32,
        rng: &mut SampleRng,
        tally: &mut Tally,
    ) -> Option<Hit>
}

#[inline(always)]
fn intersect_passing_body(
    world: &World,
    ray: &Ray,
    camera: bool,
    segment: u32,
    rng: &mut SampleRng,
    tally: &mut Tally,
) -> Option<Hit> {
    let mut tmin = ray.tmin;
    for k in 0..MAX_PASS_THROUGH {
        let hit = world.bvh.intersect_at::<1>(ray.origin, ray.dir, tmin, ray.tmax, tally)?;
        let p = ray.origin + ray.dir * hit.t;
        if !passes_through(world, &hit, p, camera, (segment, 0, k), rng) {
            return Some(hit);
        }
        tmin = hit.t + world.ray_epsilon;
    }
    None
}

/// True if something that stops light lies on the ray within `tmax`.
#[inline(always)]
fn occluded(
    world: &World,
    origin: Vec3A,
    dir: Vec3A,
    tmax: f32,
    segment: u32,
    rng: &mut SampleRng,
    tally: &mut Tally,
) -> bool {
    occluded_at::<0>(world, origin, dir, tmax, segment, rng, tally)
}

/// [`occluded`] through the BVH's copy `SITE` (see `Bvh::intersect_at`).
#[inline(always)]
fn occluded_at<const SITE: u8>(
    world: &World,
    origin: Vec3A,
    dir: Vec3A,
    tmax: f32,
    segment: u32,
    rng: &mut SampleRng,
    tally: &mut Tally,
) -> bool {
    if !world.pass_through {
        return world.bvh.occluded_at::<SITE>(origin, dir, 0.0, tmax, tally);
    }
    occluded_passing(world, origin, dir, tmax, segment, rng, tally)
}

super::simd::out_of_line_in_the_loops_copy! {
    /// [`occluded`] in a scene where some surfaces let light through (out
    /// of line, in the loop's copy).
    fn occluded_passing, occluded_passing_avx2 => occluded_passing_body(
        world: &World,
        origin: Vec3A,
        dir: Vec3A,
        tmax: f32,
        segment: u32,
        rng: &mut SampleRng,
        tally: &mut Tally,
    ) -> bool
}

#[inline(always)]
fn occluded_passing_body(
    world: &World,
    origin: Vec3A,
    dir: Vec3A,
    tmax: f32,
    segment: u32,
    rng: &mut SampleRng,
    tally: &mut Tally,
) -> bool {
    let mut tmin = 0.0;
    for k in 0..MAX_PASS_THROUGH {
        let Some(hit) = world.bvh.intersect_at::<2>(origin, dir, tmin, tmax, tally) else { return false };
        if !passes_through(world, &hit, origin + dir * hit.t, false, (segment, 1, k), rng) {
            return true;
        }
        tmin = hit.t + world.ray_epsilon;
    }
    true
}

/// The state a path carries from vertex to vertex.
struct PathState {
    radiance: Vec3A,
    beta: Vec3A,
    /// BSDF pdf of the direction that produced the current ray; None for
    /// delta lobes (camera, mirror), whose hits on lights take full weight.
    prev_bsdf_pdf: Option<f32>,
    segments: u32,
    /// Absorption σ of the volume the ray travels in (None outside).
    sigma: Option<Vec3A>,
    /// The colour channel a dispersive refraction chose (0 R, 1 G, 2 B):
    /// from then on the path carries that channel alone, ×3.
    channel: Option<u8>,
}

/// Next-event estimation's contribution of one light sample, before beta:
/// f·cos from `eval`, MIS-weighted against the BSDF's own pdf.
#[inline]
fn light_term(ls: &LightSample, f_cos: Vec3A, bsdf_pdf: f32) -> Vec3A {
    let w = if ls.delta { 1.0 } else { power_heuristic(ls.pdf, bsdf_pdf) };
    f_cos * ls.radiance * (w / ls.pdf)
}

/// The scattering of one vertex: the next ray's direction, or None to end.
struct Scatter {
    wi: Vec3A,
    /// The new direction crosses the surface (transmission).
    through: bool,
}

/// A two-sided Lambertian vertex: NEE and a cosine-weighted bounce.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn scatter_diffuse(
    world: &World,
    s: &Surface,
    origin: Vec3A,
    st: &mut PathState,
    dims: [f32; 5],
    rng: &mut SampleRng,
    stats: &mut PathStats,
) -> Option<Scatter> {
    let [u_light, v_light, w_light, u_bsdf, v_bsdf] = dims;
    let ns = s.ns;
    let shading_differs = s.bent;
    // sample direct illumination from the lights
    if let Some(ls) = world.lights.sample(&world.scene, origin, u_light, v_light, w_light) {
        let cos_surf = ls.wi.dot(ns);
        if cos_surf > 0.0 && (!shading_differs || ls.wi.dot(s.ng) > 0.0) {
            stats.shadow_rays += 1;
            if !occluded(world, origin, ls.wi, ls.distance * (1.0 - 1e-4), st.segments, rng, &mut stats.bvh) {
                let bsdf_pdf = cosine_hemisphere_pdf(cos_surf);
                let f_cos = s.base * std::f32::consts::FRAC_1_PI * cos_surf;
                if ls.delta {
                    st.radiance += st.beta * light_term(&ls, f_cos, bsdf_pdf);
                } else {
                    let w = power_heuristic(ls.pdf, bsdf_pdf);
                    st.radiance +=
                        st.beta * (s.base * std::f32::consts::FRAC_1_PI) * ls.radiance * (cos_surf * w / ls.pdf);
                }
            }
        }
    }
    // next direction: cosine-weighted, so f·cos/pdf = albedo
    let local = sample_cosine_hemisphere(u_bsdf, v_bsdf);
    let (t, b) = frame_from_normal(ns);
    let wi = (t * local.x + b * local.y + ns * local.z).normalize();
    let pdf = cosine_hemisphere_pdf(wi.dot(ns));
    if !(pdf > 0.0) || (shading_differs && wi.dot(s.ng) <= 0.0) {
        return None;
    }
    st.beta *= s.base;
    st.prev_bsdf_pdf = Some(pdf);
    Some(Scatter { wi, through: false })
}

super::simd::out_of_line_in_the_loops_copy! {
    /// A vertex with the glTF BSDF: NEE on its smooth lobes, then one lobe
    /// sampled. Out of line, so that Lambertian scenes keep a small path
    /// loop; in the loop's copy, because compiled for the baseline the
    /// shadow ray's walk inside it called every intrinsic of its AVX2 node
    /// test as a function (11 % of a glossy scene's time, BENCHMARKS.md §26).
    #[allow(clippy::too_many_arguments)]
    fn scatter_pbr, scatter_pbr_avx2 => scatter_pbr_body(
        world: &World,
        material: &Material,
        s: &Surface,
        hit: &Hit,
        wo_world: Vec3A,
        st: &mut PathState,
        dims: [f32; 6],
        rng: &mut SampleRng,
        stats: &mut PathStats,
    ) -> Option<Scatter>
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn scatter_pbr_body(
    world: &World,
    material: &Material,
    s: &Surface,
    hit: &Hit,
    wo_world: Vec3A,
    st: &mut PathState,
    dims: [f32; 6],
    rng: &mut SampleRng,
    stats: &mut PathStats,
) -> Option<Scatter> {
    let [u_light, v_light, w_light, u_bsdf, v_bsdf, u_lobe] = dims;
    let ns = s.ns;
    let (t, b) = match s.tangent {
        Some(tg) => {
            let t = (Vec3A::from(tg.truncate()) - ns * ns.dot(Vec3A::from(tg.truncate()))).normalize_or_zero();
            if t == Vec3A::ZERO {
                frame_from_normal(ns)
            } else {
                (t, ns.cross(t))
            }
        }
        None => frame_from_normal(ns),
    };
    let mut params = material.pbr_params(s.base, s.mr);
    let texels = material.looks_up_layers.then(|| layer_inputs(world, -wo_world, hit, s, material));
    if let Some(t) = &texels {
        params = material.with_layer_texels(params, t);
    }
    if material.dispersion > 0.0 && !material.thin && params.transmission > 0.0 {
        params = disperse(material, params, st, rng);
    }
    let anisotropy = material.anisotropy.as_ref().map(|a| a.params(params.alpha, &texels.unwrap_or_default()));
    let (t, b) = match anisotropy {
        // the frame turned so that x is the anisotropy direction: the
        // tangent-space (x, y) of KHR_materials_anisotropy, y along the
        // bitangent n × t of the tangent's handedness
        Some((dir, _)) => {
            let handed = if s.tangent.is_some_and(|tg| tg.w < 0.0) { -1.0 } else { 1.0 };
            let ta = (t * dir.x + b * (dir.y * handed)).normalize_or_zero();
            if ta == Vec3A::ZERO {
                (t, b)
            } else {
                (ta, ns.cross(ta))
            }
        }
        None => (t, b),
    };
    let to_local = |w: Vec3A| Vec3A::new(w.dot(t), w.dot(b), w.dot(ns));
    let to_world = |l: Vec3A| (t * l.x + b * l.y + ns * l.z).normalize();
    let bsdf = if !material.has_layers() {
        Bsdf::new(params, to_local(wo_world), s.front)
    } else {
        let texels = texels.unwrap_or_default();
        let coat = material.clearcoat.as_ref().map(|c| {
            let mut coat = c.params(texels.coat);
            if let Some(n) = texels.coat_normal {
                coat.normal = to_local(n);
            }
            coat
        });
        let layers = Layers {
            anisotropy: anisotropy.map(|(_, a)| a),
            iridescence: material.iridescence.as_ref().map(|i| i.params(&texels)),
            sheen: material.sheen.as_ref().map(|sh| sh.params(texels.sheen)),
            coat,
        };
        Bsdf::layered(params, &layers, to_local(wo_world), s.front)
    };
    let offset = |through: bool| s.p + s.ng * if through { -world.ray_epsilon } else { world.ray_epsilon };
    if bsdf.has_smooth_lobe() {
        let reach = s.p + s.ng * world.ray_epsilon;
        if let Some(ls) = world.lights.sample(&world.scene, reach, u_light, v_light, w_light) {
            let through = ls.wi.dot(s.ng) < 0.0;
            let (f_cos, pdf) = bsdf.eval(to_local(ls.wi));
            if (through == (to_local(ls.wi).z < 0.0)) && f_cos.max_element() > 0.0 {
                stats.shadow_rays += 1;
                let tmax = ls.distance * (1.0 - 1e-4);
                if !occluded_at::<1>(world, offset(through), ls.wi, tmax, st.segments, rng, &mut stats.bvh) {
                    st.radiance += st.beta * light_term(&ls, f_cos, pdf);
                }
            }
        }
    }
    let sample = bsdf.sample(u_lobe, u_bsdf, v_bsdf)?;
    let wi = to_world(sample.wi);
    let through = wi.dot(s.ng) < 0.0;
    if through != (sample.wi.z < 0.0) {
        // shading and geometric normals disagree about the side: no leaks
        return None;
    }
    st.beta *= sample.weight;
    st.prev_bsdf_pdf = if sample.delta { None } else { Some(sample.pdf) };
    if through && !material.thin {
        // entering a volume through its front face, leaving through the back
        st.sigma = (s.front && material.absorption != Vec3A::ZERO).then_some(material.absorption);
    }
    Some(Scatter { wi, through })
}

/// Random numbers for a path's channel choice start here (beyond the
/// pass-through decisions', so adding them changed no other sample).
const DISPERSION_DIMENSION: u64 = 1 << 41;

/// `KHR_materials_dispersion`: the IOR of one colour channel. The first
/// dispersive vertex of a path picks the channel uniformly and keeps only
/// it, ×3 (an unbiased estimate of each channel); later ones use the same.
#[cold]
#[inline(never)]
fn disperse(material: &Material, params: PbrParams, st: &mut PathState, rng: &mut SampleRng) -> PbrParams {
    let channel = match st.channel {
        Some(c) => c,
        None => {
            rng.set_dimension(DISPERSION_DIMENSION + st.segments as u64);
            let c = ((rng.next_f32() * 3.0) as u8).min(2);
            let mut only = Vec3A::ZERO;
            only[c as usize] = 3.0;
            st.beta *= only;
            st.channel = Some(c);
            c
        }
    };
    material.dispersed(params, channel)
}

/// Adds what a ray that leaves the scene sees: the constant background and
/// the environment map (MIS-weighted against NEE's environment samples).
#[inline]
fn escape(world: &World, settings: &TraceSettings, dir: Vec3A, st: &mut PathState) {
    st.radiance += st.beta * settings.background;
    if let Some(env) = &world.scene.environment {
        let (radiance, map_pdf) = env.radiance_and_pdf(dir);
        let w = match st.prev_bsdf_pdf {
            None => 1.0,
            Some(p) => power_heuristic(p, world.lights.env_pdf_of(map_pdf)),
        };
        st.radiance += st.beta * radiance * w;
    }
}

/// The next direction from a surface vertex, by the material's BSDF (with
/// next-event estimation where the BSDF is not a delta).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn scatter_at(
    world: &World,
    material: &crate::scene::material::Material,
    s: &Surface,
    hit: &Hit,
    ray_dir: Vec3A,
    origin: Vec3A,
    st: &mut PathState,
    dims: &mut PathDims,
    stats: &mut PathStats,
) -> Option<Scatter> {
    match material.kind {
        BsdfKind::Diffuse => {
            let vd = dims.vertex(st.segments);
            let numbers = [vd.light_choice, vd.light.0, vd.light.1, vd.bsdf.0, vd.bsdf.1];
            scatter_diffuse(world, s, origin, st, numbers, &mut dims.rng, stats)
        }
        BsdfKind::Mirror => {
            let wi = reflect(ray_dir, s.ns);
            let f = crate::trace::microfacet::schlick(s.base, s.ns.dot(wi).clamp(0.0, 1.0));
            st.beta *= f;
            st.prev_bsdf_pdf = None;
            (wi.dot(s.ng) > 0.0).then_some(Scatter { wi, through: false })
        }
        BsdfKind::Pbr | BsdfKind::Unlit => {
            let vd = dims.vertex(st.segments);
            let u_lobe = dims.lobe(st.segments);
            let numbers = [vd.light_choice, vd.light.0, vd.light.1, vd.bsdf.0, vd.bsdf.1, u_lobe];
            scatter_pbr(world, material, s, hit, -ray_dir, st, numbers, &mut dims.rng, stats)
        }
    }
}

/// Traces one camera path; `dims` gives each vertex's numbers (the caller
/// has used the pixel position's). Inlined into each of the path loop's
/// compiled copies (`sampler::trace_key`, [`super::simd`]).
#[inline(always)]
pub fn trace_path(
    world: &World,
    settings: &TraceSettings,
    camera_ray: Ray,
    dims: &mut PathDims,
    stats: &mut PathStats,
) -> PathSample {
    let max_segments =
        if settings.max_depth < 0 { HARD_MAX_DEPTH } else { (settings.max_depth as u32).min(HARD_MAX_DEPTH) };
    let roulette = settings.max_depth < 0;
    let mut st = PathState {
        radiance: Vec3A::ZERO,
        beta: Vec3A::ONE,
        prev_bsdf_pdf: None,
        segments: 1,
        sigma: None,
        channel: None,
    };
    let mut ray = camera_ray;
    let mut g = 0.0f32;
    let mut depth = f32::INFINITY;
    loop {
        // intersect next vertex
        stats.closest_rays += 1;
        let Some(hit) = intersect(world, &ray, st.segments == 1, st.segments, &mut dims.rng, &mut stats.bvh) else {
            escape(world, settings, ray.dir, &mut st);
            break;
        };
        stats.hits += 1;
        if let Some(sigma) = st.sigma {
            // Beer–Lambert through the volume the ray crossed
            st.beta *=
                Vec3A::new(libm::expf(-sigma.x * hit.t), libm::expf(-sigma.y * hit.t), libm::expf(-sigma.z * hit.t));
        }
        let material = &world.scene.materials[world.scene.faces[hit.triangle as usize].material as usize];
        let s = shade(world, &ray, &hit);
        if st.segments == 1 {
            let d = hit.t.max(world.min_distance);
            g = s.cos_front.abs() / (d * d);
            depth = hit.t;
        }
        if material.kind == BsdfKind::Unlit {
            // only camera rays stop on unlit surfaces: they see its colour
            st.radiance += st.beta * s.base;
            break;
        }

        // accumulate emission (front face only), MIS-weighted against NEE
        if s.cos_front > 0.0 && s.emission.max_element() > 0.0 {
            let w = match st.prev_bsdf_pdf {
                None => 1.0,
                Some(bsdf_pdf) => power_heuristic(bsdf_pdf, world.lights.pdf(hit.triangle, hit.t, s.cos_front)),
            };
            let emission = match &material.clearcoat {
                None => s.emission,
                Some(c) => s.emission * crate::scene::material::coat_transmittance(c.factor, s.cos_front),
            };
            st.radiance += st.beta * emission * w;
        }
        if st.segments >= max_segments {
            break;
        }

        // shade the side the ray arrived on: BSDFs are two-sided
        let origin = s.p + s.ng * world.ray_epsilon;
        let scatter = scatter_at(world, material, &s, &hit, ray.dir, origin, &mut st, dims, stats);
        let Some(Scatter { wi, through }) = scatter else { break };
        st.segments += 1;

        // possibly terminate the path with Russian roulette
        let beta_max = st.beta.max_element();
        if !(beta_max > 0.0) {
            break;
        }
        if roulette && st.segments > RR_DEPTH {
            let q = beta_max.min(0.95);
            // the vertex the path just left: its roulette slot
            if dims.roulette(st.segments - 1) >= q {
                break;
            }
            st.beta /= q;
        }
        let origin = if through { s.p - s.ng * world.ray_epsilon } else { origin };
        ray = Ray { origin, dir: wi, tmin: 0.0, tmax: f32::INFINITY };
    }
    let mut radiance = st.radiance;
    let ok = radiance.is_finite() && radiance.min_element() >= 0.0;
    if !ok {
        stats.discarded += 1;
        radiance = Vec3A::ZERO;
    }
    PathSample { radiance: radiance.to_array(), g, depth }
}
