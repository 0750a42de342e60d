//! Ray queries over the scene's triangles, backed by an obvhs CWBVH.
//!
//! obvhs types stay inside this module. Triangles are stored in the BVH's
//! primitive order (so a leaf's triangles are contiguous) as `RtTriangle`s:
//! precomputed edges, and — unlike obvhs's `Triangle` — correct barycentrics.

use glam::Vec3A;
use obvhs::{
    cwbvh::{builder::build_cwbvh_from_tris, CwBvh},
    ray::{Ray as BvhRay, RayHit},
    rt_triangle::RtTriangle,
    triangle::Triangle as BvhTriangle,
    BvhBuildParams,
};

use crate::scene::Triangle;

/// A closest hit: distance along the ray and the scene's triangle index.
#[derive(Clone, Copy, Debug)]
pub struct Hit {
    pub t: f32,
    pub triangle: u32,
}

pub struct Bvh {
    cwbvh: CwBvh,
    /// Triangles in BVH primitive order.
    tris: Vec<RtTriangle>,
    /// BVH primitive slot → index in `Scene::triangles`.
    original: Vec<u32>,
}

impl Bvh {
    pub fn build(triangles: &[Triangle]) -> Self {
        let input: Vec<BvhTriangle> = triangles.iter().map(|t| BvhTriangle { v0: t.v0, v1: t.v1, v2: t.v2 }).collect();
        let mut build_time = std::time::Duration::ZERO;
        let cwbvh = build_cwbvh_from_tris(&input, BvhBuildParams::medium_build(), &mut build_time);
        let original: Vec<u32> = cwbvh.primitive_indices.clone();
        let tris = original
            .iter()
            .map(|&i| {
                let t = &triangles[i as usize];
                RtTriangle::new(t.v0, t.v1, t.v2)
            })
            .collect();
        Self { cwbvh, tris, original }
    }

    /// Closest hit with t in [tmin, tmax].
    #[inline]
    pub fn intersect(&self, origin: Vec3A, dir: Vec3A, tmin: f32, tmax: f32) -> Option<Hit> {
        let ray = BvhRay::new(origin, dir, tmin, tmax);
        let mut hit = RayHit::none();
        let tris = &self.tris;
        if self.cwbvh.ray_traverse(ray, &mut hit, |r, id| tris[id].intersect(r)) {
            Some(Hit { t: hit.t, triangle: self.original[hit.primitive_id as usize] })
        } else {
            None
        }
    }

    /// True if anything lies on the ray with t in [tmin, tmax] (stops at the first).
    #[inline]
    pub fn occluded(&self, origin: Vec3A, dir: Vec3A, tmin: f32, tmax: f32) -> bool {
        let ray = BvhRay::new(origin, dir, tmin, tmax);
        let tris = &self.tris;
        !self.cwbvh.ray_traverse_miss(ray, |r, id| tris[id].intersect(r))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad(z: f32) -> Vec<Triangle> {
        let v = |x, y| Vec3A::new(x, y, z);
        vec![
            Triangle { v0: v(-1.0, -1.0), v1: v(1.0, -1.0), v2: v(1.0, 1.0), material: 0 },
            Triangle { v0: v(-1.0, -1.0), v1: v(1.0, 1.0), v2: v(-1.0, 1.0), material: 0 },
        ]
    }

    #[test]
    fn closest_hit_and_occlusion() {
        let mut tris = quad(-2.0);
        tris.extend(quad(-5.0).into_iter().map(|mut t| {
            t.material = 1;
            t
        }));
        let bvh = Bvh::build(&tris);
        let h = bvh.intersect(Vec3A::ZERO, Vec3A::NEG_Z, 0.0, f32::INFINITY).unwrap();
        assert!((h.t - 2.0).abs() < 1e-6);
        assert_eq!(tris[h.triangle as usize].material, 0);
        // from behind the first quad, the second is hit
        let h = bvh.intersect(Vec3A::new(0.1, 0.2, -3.0), Vec3A::NEG_Z, 0.0, f32::INFINITY).unwrap();
        assert_eq!(tris[h.triangle as usize].material, 1);
        assert!(bvh.occluded(Vec3A::ZERO, Vec3A::NEG_Z, 0.0, 10.0));
        assert!(!bvh.occluded(Vec3A::ZERO, Vec3A::NEG_Z, 0.0, 1.5));
        assert!(bvh.intersect(Vec3A::ZERO, Vec3A::Z, 0.0, f32::INFINITY).is_none());
    }
}
