//! The read-only world paths are traced in: the scene, its BVH and light
//! table, the camera, and the scale-derived offsets.

use std::sync::Arc;

use crate::scene::camera::Camera;
use crate::scene::light::Lights;
use crate::scene::Scene;
use crate::trace::bvh::Bvh;

/// The read-only world a path is traced in. The scene, BVH and light table
/// are shared, so that a world with another camera ([`World::with_camera`])
/// costs nothing to make: a worker keeps them across jobs on one scene.
/// Cloning one clones the `Arc`s, not the scene.
#[derive(Clone)]
pub struct World {
    pub scene: Arc<Scene>,
    pub bvh: Arc<Bvh>,
    pub lights: Arc<Lights>,
    /// The camera this job renders through (the scene's own choice unless
    /// [`World::with_camera`] replaced it).
    pub camera: Camera,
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
        let bvh = Bvh::build(scene.flat_faces, |i| scene.triangle(i));
        let bvh = if scene.instances.is_empty() {
            bvh
        } else {
            // each prototype's BVH over its object-space faces, hits naming
            // the scene's face index
            let prototypes = scene
                .prototypes
                .iter()
                .map(|p| {
                    let first = p.faces.start;
                    Bvh::build_ids(p.faces.len(), first, |i| scene.triangle(first as usize + i))
                })
                .collect();
            bvh.with_instances(prototypes, scene.instances.clone())
        };
        let lights = Lights::new(&scene);
        let diag = scene.diagonal().max(f32::MIN_POSITIVE);
        let extent = scene.bounds_min.abs().max(scene.bounds_max.abs()).max_element().max(diag);
        let pass_through = scene.has_pass_through();
        let has_attributes =
            scene.shading.iter().any(|s| s.flags != 0) || scene.materials.iter().any(|m| m.is_textured());
        Self {
            min_distance: 1e-6 * diag,
            ray_epsilon: 1e-5 * extent,
            camera: scene.camera,
            scene: Arc::new(scene),
            bvh: Arc::new(bvh),
            lights: Arc::new(lights),
            pass_through,
            has_attributes,
        }
    }

    /// This world seen through `camera`: the scene, BVH and lights shared.
    pub fn with_camera(&self, camera: Camera) -> Self {
        Self { camera, ..self.clone() }
    }
}
