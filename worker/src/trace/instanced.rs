//! The second BVH level, for meshes kept instanced
//! ([`crate::scene::instancing`]): a wide BVH over the instances' subtrees
//! in world space, one per leaf (testing one is a whole walk, not a SIMD
//! lane, so the TLAS should cull each); a ray that reaches one is moved
//! into the instance's object space and walks that part of its
//! prototype's BVH.
//!
//! Each instance's prototype BVH is opened at its root: the top level
//! holds the world boxes of the root's children (up to eight per
//! instance), not one box around the whole instance ("partial
//! re-braiding", Benthin et al. 2017). A rotated instance's world box is
//! loose, and in a dense field every ray crosses many that overlap; its
//! children's boxes are tighter, so the top level culls in world space
//! what each instance's root test would have culled only after the
//! transform. On a field of 20,000 overlapping rocks a ray tests 56 nodes
//! and groups instead of 66, and 132 instead of 178 on 100,000
//! (BENCHMARKS.md §25); the level holds up to eight leaves per instance,
//! so it is built by obvhs's fast PLOC preset, whose tree tested as many
//! as the medium preset's there in two thirds of the build time.
//!
//! The ray's direction is transformed, not normalised, so a distance along
//! it is the same in both spaces and the closest hit's `tmax` carries from
//! one level and instance to the next. A hit's front normal is the
//! prototype's mapped by the inverse transpose: the direction the
//! flattened copy's own cross product has (the loader swaps a mirrored
//! copy's winding), so both ways of loading shade alike.

use glam::Vec3A;
use obvhs::{
    aabb::Aabb,
    bvh2::builder::build_bvh2,
    cwbvh::{bvh2_to_cwbvh::bvh2_to_cwbvh, CwBvh},
    ray::Ray as BvhRay,
    BvhBuildParams,
};

use super::bvh::{Bvh, Hit};
use super::traversal::{self, Start, Tally};
use crate::scene::Instance;

pub(super) struct Instanced {
    tlas: CwBvh,
    /// The TLAS's leaves in its primitive order: an instance (an index
    /// into `instances`) and where in its prototype's BVH to walk.
    leaves: Vec<(u32, Start)>,
    instances: Vec<Instance>,
    prototypes: Vec<Bvh>,
}

impl Instanced {
    /// The level over `instances` of `prototypes`. A prototype whose BVH
    /// holds no triangle adds no leaf.
    pub(super) fn build(prototypes: Vec<Bvh>, instances: Vec<Instance>) -> Self {
        let children: Vec<Vec<(Vec3A, Vec3A, Start)>> = prototypes.iter().map(Bvh::root_children).collect();
        let mut boxes = Vec::new();
        let mut leaves = Vec::new();
        for (k, inst) in instances.iter().enumerate() {
            for &(min, max, start) in &children[inst.prototype as usize] {
                let (min, max) = inst.world_bounds(min, max);
                boxes.push(Aabb { min, max });
                leaves.push((k as u32, start));
            }
        }
        let params = BvhBuildParams { max_prims_per_leaf: 1, ..BvhBuildParams::fast_build() };
        let mut spent = std::time::Duration::ZERO;
        let bvh2 = build_bvh2(&boxes, params, &mut spent);
        let mut tlas = bvh2_to_cwbvh(&bvh2, 1, true, false);
        // leaves in the TLAS's order: its walk indexes them directly
        let leaves = tlas.primitive_indices.iter().map(|&i| leaves[i as usize]).collect();
        tlas.primitive_indices = Vec::new();
        Self { tlas, leaves, instances, prototypes }
    }

    super::simd::out_of_line_in_the_loops_copy! {
        /// The closest hit with t in [tmin, tmax] among `flat`'s own
        /// triangles and the instances. Out of line and marked cold, so
        /// that scenes without instances carry none of it in their walk
        /// (the path loop is laid out for them); so it is compiled twice
        /// like the path loop ([`super::simd`]): called from the AVX2 copy,
        /// baseline code would make every AVX2 intrinsic of the node test a
        /// call.
        #[cold]
        pub(super) fn intersect(&self), intersect_avx2 => intersect_body(
            flat: &Bvh,
            o: Vec3A,
            d: Vec3A,
            tmin: f32,
            tmax: f32,
            tally: &mut Tally,
        ) -> Option<Hit>
    }

    super::simd::out_of_line_in_the_loops_copy! {
        /// Whether any instance lies on the ray with t in [tmin, tmax] (two
        /// copies, as [`Instanced::intersect`]).
        #[cold]
        pub(super) fn occluded(&self), occluded_avx2 => occluded_body(
            flat: &Bvh,
            o: Vec3A,
            d: Vec3A,
            tmin: f32,
            tmax: f32,
            tally: &mut Tally,
        ) -> bool
    }

    #[inline(always)]
    fn intersect_body(&self, flat: &Bvh, o: Vec3A, d: Vec3A, tmin: f32, tmax: f32, tally: &mut Tally) -> Option<Hit> {
        // the world-space triangles first: their hit bounds the instances' walk
        let mut best = flat.intersect_from::<1>(Start::ROOT, o, d, tmin, tmax, tally);
        let tmax = best.map_or(tmax, |h| h.t);
        let mut inner = Tally::default();
        // LLVM outlines a closure this large, and an outlined closure does
        // not have the AVX2 copy's features: it calls a leaf test that has
        let wide = super::simd::avx2();
        traversal::closest(&self.tlas, Start::ROOT, BvhRay::new(o, d, tmin, tmax), tally, |r, leaf| {
            #[cfg(target_arch = "x86_64")]
            if wide {
                // SAFETY: the CPU has AVX2
                return unsafe { self.closest_in_leaf_avx2(leaf, o, d, r.tmin, r.tmax, &mut best, &mut inner) };
            }
            let _ = wide;
            self.closest_in_leaf(leaf, o, d, r.tmin, r.tmax, &mut best, &mut inner)
        });
        tally.add(&inner);
        best
    }

    /// The hit closer than `tmax` on TLAS leaf `leaf`'s instance, into
    /// `best`; returns its distance (∞ for none).
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn closest_in_leaf(
        &self,
        leaf: usize,
        o: Vec3A,
        d: Vec3A,
        tmin: f32,
        tmax: f32,
        best: &mut Option<Hit>,
        tally: &mut Tally,
    ) -> f32 {
        let (id, start) = self.leaves[leaf];
        let inst = &self.instances[id as usize];
        let (oo, dd) = (inst.to_object.transform_point3a(o), inst.to_object.transform_vector3a(d));
        match self.prototypes[inst.prototype as usize].intersect_from::<1>(start, oo, dd, tmin, tmax, tally) {
            Some(h) if h.t < tmax => {
                let normal = inst.normal_to_world(h.normal);
                *best = Some(Hit { t: h.t, triangle: h.triangle, normal, instance: id });
                h.t
            }
            _ => f32::INFINITY,
        }
    }

    #[inline(always)]
    fn occluded_body(&self, flat: &Bvh, o: Vec3A, d: Vec3A, tmin: f32, tmax: f32, tally: &mut Tally) -> bool {
        if flat.occluded_from::<1>(Start::ROOT, o, d, tmin, tmax, tally) {
            return true;
        }
        let mut inner = Tally::default();
        let wide = super::simd::avx2();
        let hit = traversal::any(&self.tlas, Start::ROOT, BvhRay::new(o, d, tmin, tmax), tally, |r, leaf| {
            #[cfg(target_arch = "x86_64")]
            if wide {
                // SAFETY: the CPU has AVX2
                return unsafe { self.occluded_in_leaf_avx2(leaf, o, d, r.tmin, r.tmax, &mut inner) };
            }
            let _ = wide;
            self.occluded_in_leaf(leaf, o, d, r.tmin, r.tmax, &mut inner)
        });
        tally.add(&inner);
        hit
    }

    #[allow(clippy::too_many_arguments)]
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,bmi1,bmi2,lzcnt,popcnt")]
    unsafe fn closest_in_leaf_avx2(
        &self,
        leaf: usize,
        o: Vec3A,
        d: Vec3A,
        tmin: f32,
        tmax: f32,
        best: &mut Option<Hit>,
        tally: &mut Tally,
    ) -> f32 {
        self.closest_in_leaf(leaf, o, d, tmin, tmax, best, tally)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,bmi1,bmi2,lzcnt,popcnt")]
    unsafe fn occluded_in_leaf_avx2(
        &self,
        leaf: usize,
        o: Vec3A,
        d: Vec3A,
        tmin: f32,
        tmax: f32,
        tally: &mut Tally,
    ) -> f32 {
        self.occluded_in_leaf(leaf, o, d, tmin, tmax, tally)
    }

    /// −∞ if TLAS leaf `leaf`'s part of its instance lies on the ray, else ∞.
    #[inline(always)]
    fn occluded_in_leaf(&self, leaf: usize, o: Vec3A, d: Vec3A, tmin: f32, tmax: f32, tally: &mut Tally) -> f32 {
        let (id, start) = self.leaves[leaf];
        let inst = &self.instances[id as usize];
        let (oo, dd) = (inst.to_object.transform_point3a(o), inst.to_object.transform_vector3a(d));
        if self.prototypes[inst.prototype as usize].occluded_from::<1>(start, oo, dd, tmin, tmax, tally) {
            f32::NEG_INFINITY
        } else {
            f32::INFINITY
        }
    }
}
