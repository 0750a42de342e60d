//! Radiance of one camera path: unidirectional path tracing with next-event
//! estimation (emitters sampled by power) and multiple importance sampling
//! between light and BSDF sampling (Veach's power heuristic).
//!
//! `max_depth` has Mitsuba 3's meaning: the longest path in segments from the
//! camera (1 = emitters seen directly, 2 = direct lighting, …); −1 means
//! unbounded with Russian roulette from the fifth vertex, as Mitsuba does. A
//! hard cap of [`HARD_MAX_DEPTH`] segments ends paths that could otherwise
//! bounce for ever (a closed mirror box with roulette off).

use glam::Vec3A;

use crate::rng::SampleRng;
use crate::scene::camera::Ray;
use crate::scene::light::Lights;
use crate::scene::material::{reflect, BsdfKind};
use crate::scene::Scene;
use crate::trace::bvh::Bvh;
use crate::trace::sampling::{cosine_hemisphere_pdf, frame_from_normal, power_heuristic, sample_cosine_hemisphere};

/// Paths never have more segments than this, whatever `max_depth` says.
pub const HARD_MAX_DEPTH: u32 = 1024;
/// Roulette starts once a path has this many vertices (Mitsuba's rr_depth).
pub const RR_DEPTH: u32 = 5;
/// Random dimensions used per vertex: 3 light, 2 BSDF, 1 roulette.
const DIMS_PER_VERTEX: u64 = 6;

/// The read-only world a path is traced in.
pub struct World {
    pub scene: Scene,
    pub bvh: Bvh,
    pub lights: Lights,
    /// Unit front-face normal per triangle.
    pub normals: Vec<Vec3A>,
    /// Lower clamp on the first-hit distance in g = |cos θ| / d² (DESIGN §3.2).
    pub min_distance: f32,
    /// Offset for spawned rays, relative to the scene's size.
    pub ray_epsilon: f32,
}

impl World {
    pub fn new(scene: Scene) -> Self {
        let bvh = Bvh::build(&scene.triangles);
        let lights = Lights::new(&scene);
        let normals = scene.triangles.iter().map(|t| t.cross().normalize()).collect();
        let diag = scene.diagonal().max(f32::MIN_POSITIVE);
        let extent = scene.bounds_min.abs().max(scene.bounds_max.abs()).max_element().max(diag);
        Self { min_distance: 1e-6 * diag, ray_epsilon: 1e-5 * extent, scene, bvh, lights, normals }
    }
}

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
    /// Paths whose radiance came out non-finite or negative and was zeroed.
    pub discarded: u64,
}

impl PathStats {
    pub fn add(&mut self, o: &PathStats) {
        self.closest_rays += o.closest_rays;
        self.shadow_rays += o.shadow_rays;
        self.discarded += o.discarded;
    }
}

/// Traces one camera path. Random numbers: dimensions 0–1 were used by the
/// caller for the pixel position; vertex v uses 2 + 6(v − 1) onwards.
pub fn trace_path(
    world: &World,
    settings: &TraceSettings,
    camera_ray: Ray,
    rng: &mut SampleRng,
    stats: &mut PathStats,
) -> PathSample {
    let max_segments =
        if settings.max_depth < 0 { HARD_MAX_DEPTH } else { (settings.max_depth as u32).min(HARD_MAX_DEPTH) };
    let roulette = settings.max_depth < 0;
    let mut radiance = Vec3A::ZERO;
    let mut beta = Vec3A::ONE;
    let mut ray = camera_ray;
    let mut g = 0.0f32;
    let mut depth = f32::INFINITY;
    // BSDF pdf of the direction that produced `ray`; None for delta lobes
    // (camera, mirror), whose hits on emitters take full weight.
    let mut prev_bsdf_pdf: Option<f32> = None;
    let mut segments = 1u32;
    loop {
        // intersect next vertex
        stats.closest_rays += 1;
        let Some(hit) = world.bvh.intersect(ray.origin, ray.dir, ray.tmin, ray.tmax) else {
            radiance += beta * settings.background;
            break;
        };
        let n = world.normals[hit.triangle as usize];
        let material = &world.scene.materials[world.scene.triangles[hit.triangle as usize].material as usize];
        let cos_front = -ray.dir.dot(n);
        if segments == 1 {
            let d = hit.t.max(world.min_distance);
            g = cos_front.abs() / (d * d);
            depth = hit.t;
        }

        // accumulate emission (front face only), MIS-weighted against NEE
        if cos_front > 0.0 && material.is_emissive() {
            let w = match prev_bsdf_pdf {
                None => 1.0,
                Some(bsdf_pdf) => power_heuristic(bsdf_pdf, world.lights.pdf(hit.triangle, hit.t, cos_front)),
            };
            radiance += beta * material.emission * w;
        }
        if segments >= max_segments {
            break;
        }

        // shade the side the ray arrived on: BSDFs are two-sided
        let ns = if cos_front > 0.0 { n } else { -n };
        let p = ray.origin + ray.dir * hit.t;
        let origin = p + ns * world.ray_epsilon;
        rng.set_dimension(2 + DIMS_PER_VERTEX * (segments as u64 - 1));
        let (u_light, v_light, w_light) = (rng.next_f32(), rng.next_f32(), rng.next_f32());
        let (u_bsdf, v_bsdf) = rng.next_2d();
        let u_rr = rng.next_f32();

        let wi = match material.kind {
            BsdfKind::Diffuse => {
                // sample direct illumination from the emitters
                if let Some(ls) = world.lights.sample(origin, u_light, v_light, w_light) {
                    let cos_surf = ls.wi.dot(ns);
                    if cos_surf > 0.0 {
                        stats.shadow_rays += 1;
                        if !world.bvh.occluded(origin, ls.wi, 0.0, ls.distance * (1.0 - 1e-4)) {
                            let bsdf_pdf = cosine_hemisphere_pdf(cos_surf);
                            let w = power_heuristic(ls.pdf, bsdf_pdf);
                            radiance += beta * material.eval_diffuse() * ls.radiance * (cos_surf * w / ls.pdf);
                        }
                    }
                }
                // next direction: cosine-weighted, so f·cos/pdf = albedo
                let local = sample_cosine_hemisphere(u_bsdf, v_bsdf);
                let (t, b) = frame_from_normal(ns);
                let wi = (t * local.x + b * local.y + ns * local.z).normalize();
                let pdf = cosine_hemisphere_pdf(wi.dot(ns));
                if !(pdf > 0.0) {
                    break;
                }
                beta *= material.albedo;
                prev_bsdf_pdf = Some(pdf);
                wi
            }
            BsdfKind::Mirror => {
                beta *= material.albedo;
                prev_bsdf_pdf = None;
                reflect(ray.dir, ns)
            }
        };
        segments += 1;

        // possibly terminate the path with Russian roulette
        let beta_max = beta.max_element();
        if !(beta_max > 0.0) {
            break;
        }
        if roulette && segments > RR_DEPTH {
            let q = beta_max.min(0.95);
            if u_rr >= q {
                break;
            }
            beta /= q;
        }
        ray = Ray { origin, dir: wi, tmin: 0.0, tmax: f32::INFINITY };
    }
    let ok = radiance.is_finite() && radiance.min_element() >= 0.0;
    if !ok {
        stats.discarded += 1;
        radiance = Vec3A::ZERO;
    }
    PathSample { radiance: radiance.to_array(), g, depth }
}
