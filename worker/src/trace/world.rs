//! The read-only world paths are traced in: the scene, its BVH and light
//! table, and the scale-derived offsets.

use crate::scene::light::Lights;
use crate::scene::Scene;
use crate::trace::bvh::Bvh;

/// The read-only world a path is traced in.
pub struct World {
    pub scene: Scene,
    pub bvh: Bvh,
    pub lights: Lights,
    /// Lower clamp on the first-hit distance in g = |cos θ| / d² (DESIGN §3.2).
    pub min_distance: f32,
    /// Offset for spawned rays, relative to the scene's size.
    pub ray_epsilon: f32,
    /// Some material lets rays through: intersections test each hit.
    pub pass_through: bool,
    /// Some triangle has vertex attributes or a textured material: hits
    /// may need interpolation (false: every hit takes the flat fast path).
    pub has_attributes: bool,
}

impl World {
    pub fn new(scene: Scene) -> Self {
        let bvh = Bvh::build(scene.faces.len(), |i| scene.triangle(i));
        let lights = Lights::new(&scene);
        let diag = scene.diagonal().max(f32::MIN_POSITIVE);
        let extent = scene.bounds_min.abs().max(scene.bounds_max.abs()).max_element().max(diag);
        let pass_through = scene.has_pass_through();
        let has_attributes =
            scene.shading.iter().any(|s| s.flags != 0) || scene.materials.iter().any(|m| m.is_textured());
        Self { min_distance: 1e-6 * diag, ray_epsilon: 1e-5 * extent, scene, bvh, lights, pass_through, has_attributes }
    }
}
