//! Ray queries over the scene's triangles, backed by an obvhs CWBVH.
//!
//! obvhs types stay inside this module. The BVH's primitives are groups of
//! four spatially close triangles stored as structure-of-arrays, tested
//! together with 4-wide SIMD (glam's `Vec4`, SSE2 on x86-64: the baseline;
//! the path loop's AVX2 copy runs the same operations, so every x86-64
//! machine computes the same bits: [`super::simd`]). In scenes like the
//! Cornell box, where big walls overlap every box, culling does little and
//! the cost is triangle tests; four per call cuts the traversal work by
//! about as much as the triangle tests cost.

use glam::{Vec3A, Vec4};
use obvhs::{
    bvh2::reinsertion::ReinsertionOptimizer,
    cwbvh::{bvh2_to_cwbvh::bvh2_to_cwbvh, CwBvh},
    ray::Ray as BvhRay,
};

use super::bvh_build::{self, Bounds, Partition};
use super::instanced::Instanced;
use super::traversal::{self, Start, Tally};
use crate::scene::{Instance, Triangle};

/// A closest hit: distance along the ray, the scene's triangle index and
/// the triangle's unit front-face normal (in world space), and the
/// instance it belongs to ([`NO_INSTANCE`] for a world-space triangle).
#[derive(Clone, Copy, Debug)]
pub struct Hit {
    pub t: f32,
    pub triangle: u32,
    pub normal: Vec3A,
    pub instance: u32,
}

/// [`Hit::instance`] of a world-space triangle.
pub const NO_INSTANCE: u32 = u32::MAX;

/// Triangles per BVH primitive (SIMD lanes).
const LANES: usize = bvh_build::LEAF;
/// Share of the binary tree's nodes each reinsertion round reconsiders.
const REINSERTION_BATCH: f32 = 0.05;
/// Marks an empty lane.
const NONE: u32 = u32::MAX;

/// Four triangles, structure-of-arrays: vertex 0, the edges −e1 = v0 − v1
/// and e2 = v2 − v0, and the front-face normal n = (v1 − v0) × (v2 − v0),
/// unnormalised ([`Triangle::cross`]: the hit's normal is read from here,
/// so the world keeps no per-triangle normal table).
#[derive(Clone, Copy, Debug)]
struct Group4 {
    v0: [Vec4; 3],
    neg_e1: [Vec4; 3],
    e2: [Vec4; 3],
    n: [Vec4; 3],
    /// |n|, so the hit's unit normal costs a division, not a square root
    len: Vec4,
    ids: [u32; LANES],
}

impl Group4 {
    fn new(tris: &[(u32, Triangle)]) -> Self {
        let mut v0 = [[0f32; LANES]; 3];
        let mut neg_e1 = [[0f32; LANES]; 3];
        let mut e2 = [[0f32; LANES]; 3];
        let mut n = [[0f32; LANES]; 3];
        let mut len = [0f32; LANES];
        let mut ids = [NONE; LANES];
        for (lane, (id, t)) in tris.iter().enumerate() {
            let (a, b, c) = (t.v0, t.v0 - t.v1, t.v2 - t.v0);
            let nn = t.cross();
            for k in 0..3 {
                v0[k][lane] = a[k];
                neg_e1[k][lane] = b[k];
                e2[k][lane] = c[k];
                n[k][lane] = nn[k];
            }
            len[lane] = nn.length();
            ids[lane] = *id;
        }
        // empty lanes keep a zero normal: t = 0/0 = NaN, never a hit
        let v = |a: [[f32; LANES]; 3]| a.map(Vec4::from_array);
        Self { v0: v(v0), neg_e1: v(neg_e1), e2: v(e2), n: v(n), len: Vec4::from_array(len), ids }
    }

    /// Lane `lane`'s unit front-face normal: the bits of
    /// `triangle.cross().normalize()` (glam divides by the length, which
    /// is stored).
    #[inline]
    fn front_normal(&self, lane: usize) -> Vec3A {
        let [x, y, z] = self.n.map(|c| c.to_array()[lane]);
        Vec3A::new(x, y, z) / self.len.to_array()[lane]
    }

    /// Möller–Trumbore on four triangles at once (both faces count), in the
    /// form with a precomputed normal: the distance t is found first, and
    /// the barycentric tests are skipped when no lane's t is in range.
    /// Returns the lane distances, ∞ where a lane misses.
    #[inline(always)]
    fn intersect(&self, o: Vec3A, d: Vec3A, tmin: f32, tmax: f32) -> Vec4 {
        let (dx, dy, dz) = (Vec4::splat(d.x), Vec4::splat(d.y), Vec4::splat(d.z));
        let [nx, ny, nz] = self.n;
        // c = v0 − o
        let cx = self.v0[0] - Vec4::splat(o.x);
        let cy = self.v0[1] - Vec4::splat(o.y);
        let cz = self.v0[2] - Vec4::splat(o.z);
        // n is (−e1) × e2 negated, exactly up to the sign of zeros, so
        // with w = 1/(n·d) the distance (n·c)·w and the barycentrics'
        // factor −w are the bits the (−e1) × e2 form gives (a zero t may
        // differ in sign only)
        let w = Vec4::ONE / (nx * dx + ny * dy + nz * dz);
        let t = (nx * cx + ny * cy + nz * cz) * w;
        let inv_det = -w;
        // NaN (det = 0, empty lanes) fails every comparison
        let in_range = t.cmpge(Vec4::splat(tmin)) & t.cmple(Vec4::splat(tmax));
        if !in_range.any() {
            return Vec4::INFINITY;
        }
        // r = d × c
        let rx = dy * cz - dz * cy;
        let ry = dz * cx - dx * cz;
        let rz = dx * cy - dy * cx;
        let [ex, ey, ez] = self.e2;
        let [fx, fy, fz] = self.neg_e1;
        let u = (rx * ex + ry * ey + rz * ez) * inv_det;
        let v = (rx * fx + ry * fy + rz * fz) * inv_det;
        let zero = Vec4::ZERO;
        let hit = in_range & u.cmpge(zero) & v.cmpge(zero) & (u + v).cmple(Vec4::ONE);
        Vec4::select(hit, t, Vec4::INFINITY)
    }
}

pub struct Bvh {
    cwbvh: CwBvh,
    /// Groups in BVH primitive order.
    groups: Vec<Group4>,
    /// The second level, for scenes with meshes kept instanced.
    instanced: Option<Box<Instanced>>,
}

impl Bvh {
    /// The BVH of `count` triangles, triangle `i` being `triangle(i)`.
    pub fn build(count: usize, triangle: impl Fn(usize) -> Triangle) -> Self {
        Self::build_ids(count, 0, triangle)
    }

    /// [`Bvh::build`] whose hits name triangle `i` as `first_id + i`.
    pub fn build_ids(count: usize, first_id: u32, triangle: impl Fn(usize) -> Triangle) -> Self {
        if count == 0 {
            return Self { cwbvh: CwBvh::default(), groups: Vec::new(), instanced: None };
        }
        // the partition's leaves (≤ 4 triangles, SAH counting SIMD tests)
        // are the groups, and its tree over them becomes the wide BVH
        let part = {
            let boxes: Vec<Bounds> = (0..count)
                .map(|i| {
                    let t = triangle(i);
                    Bounds::of_points(&[t.v0.into(), t.v1.into(), t.v2.into()])
                })
                .collect();
            bvh_build::partition(&boxes)
        }
        .into_partition();
        let Partition { mut bvh2, leaves, order } = part;
        bvh_build::release_free_memory();
        // moving subtrees to where they cost least: on the Cornell box the
        // top-down tree traces ~5 % fewer paths/s without it (obvhs's
        // medium preset's batch)
        ReinsertionOptimizer::default().run(&mut bvh2, REINSERTION_BATCH, None);
        let mut cwbvh = bvh2_to_cwbvh(&bvh2, 3, true, false);
        drop(bvh2);
        // groups made in the wide BVH's primitive order: traversal indexes
        // them by that order directly, so the index list itself is not kept
        let groups = cwbvh
            .primitive_indices
            .iter()
            .map(|&leaf| {
                let (start, n) = leaves[leaf as usize];
                let ids = &order[start as usize..(start + n) as usize];
                let tris: Vec<(u32, Triangle)> = ids.iter().map(|&i| (first_id + i, triangle(i as usize))).collect();
                Group4::new(&tris)
            })
            .collect();
        cwbvh.primitive_indices = Vec::new();
        bvh_build::release_free_memory();
        Self { cwbvh, groups, instanced: None }
    }

    /// This BVH with a second level: `instances` of `prototypes` (each
    /// prototype's own BVH, in object space).
    pub fn with_instances(mut self, prototypes: Vec<Bvh>, instances: Vec<Instance>) -> Self {
        self.instanced = (!instances.is_empty()).then(|| Box::new(Instanced::build(prototypes, instances)));
        self
    }

    /// The root's children, each as the box around it (min, max: the
    /// node's quantised bounds, which contain everything under the child)
    /// and where a walk of it starts. Empty for a BVH of no triangles.
    pub(super) fn root_children(&self) -> Vec<(Vec3A, Vec3A, Start)> {
        let Some(root) = self.cwbvh.nodes.first() else { return Vec::new() };
        (0..8)
            .filter(|&slot| !root.is_child_empty(slot))
            .map(|slot| {
                let b = root.child_aabb(slot);
                let start = if root.is_leaf(slot) {
                    let (first, count) = root.child_primitives(slot);
                    Start::primitives(first, count)
                } else {
                    Start::node(root.child_node_index(slot))
                };
                (b.min, b.max, start)
            })
            .collect()
    }

    /// Closest hit with t in [tmin, tmax].
    #[inline(always)]
    pub fn intersect(&self, origin: Vec3A, dir: Vec3A, tmin: f32, tmax: f32) -> Option<Hit> {
        self.intersect_at::<0>(origin, dir, tmin, tmax, &mut Tally::default())
    }

    /// [`Bvh::intersect`], one monomorphic copy per `SITE`. LLVM inlines
    /// obvhs's generic traversal only into a copy with a single caller, so
    /// the hot loop's call site (`SITE` 0) gets its own copy and the rare
    /// callers (pass-through, the glTF BSDF) use another. The walk's work
    /// is added to `tally`.
    #[inline(always)]
    pub fn intersect_at<const SITE: u8>(
        &self,
        origin: Vec3A,
        dir: Vec3A,
        tmin: f32,
        tmax: f32,
        tally: &mut Tally,
    ) -> Option<Hit> {
        // scenes without instances take one branch here and walk as before
        if let Some(level) = &self.instanced {
            return level.intersect(self, origin, dir, tmin, tmax, tally);
        }
        self.intersect_from::<SITE>(Start::ROOT, origin, dir, tmin, tmax, tally)
    }

    /// The closest hit among this BVH's own triangles under `start` (the
    /// root, or one of the root's children: [`Bvh::root_children`]).
    #[inline(always)]
    pub(super) fn intersect_from<const SITE: u8>(
        &self,
        start: Start,
        origin: Vec3A,
        dir: Vec3A,
        tmin: f32,
        tmax: f32,
        tally: &mut Tally,
    ) -> Option<Hit> {
        let ray = BvhRay::new(origin, dir, tmin, tmax);
        let groups = &self.groups;
        let mut best: Option<(usize, usize)> = None;
        traversal::closest(&self.cwbvh, start, ray, tally, |r, id| {
            let _site = SITE;
            let g = &groups[id];
            let t = g.intersect(r.origin, r.direction, r.tmin, r.tmax);
            let m = t.min_element();
            if m < r.tmax {
                // first lane at the minimum: a fixed choice on exact ties
                let lane = t.to_array().iter().position(|&x| x == m).unwrap_or(0);
                best = Some((id, lane));
            }
            m
        })
        .and_then(|(t, _)| {
            let (id, lane) = best?;
            let g = &groups[id];
            Some(Hit { t, triangle: g.ids[lane], normal: g.front_normal(lane), instance: NO_INSTANCE })
        })
    }

    /// True if anything lies on the ray with t in [tmin, tmax] (stops at the first).
    #[inline(always)]
    pub fn occluded(&self, origin: Vec3A, dir: Vec3A, tmin: f32, tmax: f32) -> bool {
        self.occluded_at::<0>(origin, dir, tmin, tmax, &mut Tally::default())
    }

    /// [`Bvh::occluded`], one copy per `SITE` (see [`Bvh::intersect_at`]).
    #[inline(always)]
    pub fn occluded_at<const SITE: u8>(
        &self,
        origin: Vec3A,
        dir: Vec3A,
        tmin: f32,
        tmax: f32,
        tally: &mut Tally,
    ) -> bool {
        if let Some(level) = &self.instanced {
            return level.occluded(self, origin, dir, tmin, tmax, tally);
        }
        self.occluded_from::<SITE>(Start::ROOT, origin, dir, tmin, tmax, tally)
    }

    /// Whether one of this BVH's own triangles under `start` lies on the ray.
    #[inline(always)]
    pub(super) fn occluded_from<const SITE: u8>(
        &self,
        start: Start,
        origin: Vec3A,
        dir: Vec3A,
        tmin: f32,
        tmax: f32,
        tally: &mut Tally,
    ) -> bool {
        let ray = BvhRay::new(origin, dir, tmin, tmax);
        let groups = &self.groups;
        traversal::any(&self.cwbvh, start, ray, tally, |r, id| {
            let _site = SITE;
            groups[id].intersect(r.origin, r.direction, r.tmin, r.tmax).min_element()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SampleRng;

    fn quad(z: f32, material: u32) -> Vec<Triangle> {
        let v = |x, y| Vec3A::new(x, y, z);
        vec![
            Triangle { v0: v(-1.0, -1.0), v1: v(1.0, -1.0), v2: v(1.0, 1.0), material },
            Triangle { v0: v(-1.0, -1.0), v1: v(1.0, 1.0), v2: v(-1.0, 1.0), material },
        ]
    }

    #[test]
    fn closest_hit_and_occlusion() {
        let mut tris = quad(-2.0, 0);
        tris.extend(quad(-5.0, 1));
        tris.extend(quad(-7.0, 2));
        let bvh = Bvh::build(tris.len(), |i| tris[i]);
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

    /// The SIMD groups agree with a brute-force scalar test on random rays.
    #[test]
    fn agrees_with_brute_force() {
        let mut r = SampleRng::from_hash(5);
        let mut p = || Vec3A::new(r.next_f32() * 4.0 - 2.0, r.next_f32() * 4.0 - 2.0, r.next_f32() * 4.0 - 2.0);
        let tris: Vec<Triangle> = (0..37).map(|i| Triangle { v0: p(), v1: p(), v2: p(), material: i }).collect();
        brute_force_check(&tris, 2000, 100);
    }

    /// Enough small triangles that subtrees are built on other threads and
    /// joined by links: the tree still finds every closest hit, with the
    /// triangle's own normal.
    #[test]
    fn agrees_with_brute_force_across_subtrees_built_apart() {
        let mut r = SampleRng::from_hash(9);
        let mut u = || r.next_f32();
        let n = 3 * super::bvh_build::PARALLEL_ABOVE;
        let tris: Vec<Triangle> = (0..n as u32)
            .map(|i| {
                let c = Vec3A::new(u(), u(), u()) * 4.0 - 2.0;
                let mut q = || c + Vec3A::new(u(), u(), u()) * 0.1;
                Triangle { v0: q(), v1: q(), v2: q(), material: i }
            })
            .collect();
        brute_force_check(&tris, 150, 40);
    }

    /// Walks started at the root's children (what the instance level
    /// opens) find together what one walk from the root finds: the
    /// closest over them is the root walk's hit, bit for bit, and one of
    /// them is occluded exactly when the root walk is.
    #[test]
    fn walks_from_the_roots_children_cover_the_root() {
        let mut r = SampleRng::from_hash(11);
        let mut u = || r.next_f32();
        let tris: Vec<Triangle> = (0..600u32)
            .map(|i| {
                let c = Vec3A::new(u(), u(), u()) * 4.0 - 2.0;
                let mut q = || c + Vec3A::new(u(), u(), u()) * 0.3;
                Triangle { v0: q(), v1: q(), v2: q(), material: i }
            })
            .collect();
        let bvh = Bvh::build(tris.len(), |i| tris[i]);
        let children = bvh.root_children();
        assert!(children.len() >= 2, "{} children", children.len());
        let mut r = SampleRng::from_hash(12);
        let mut p = || Vec3A::new(r.next_f32() * 6.0 - 3.0, r.next_f32() * 6.0 - 3.0, r.next_f32() * 6.0 - 3.0);
        let mut hits = 0;
        for _ in 0..3000 {
            let (o, d) = (p(), p().normalize_or_zero());
            if d == Vec3A::ZERO {
                continue;
            }
            let whole = bvh.intersect(o, d, 0.0, f32::INFINITY);
            let mut best: Option<Hit> = None;
            let mut occluded = false;
            for &(lo, hi, start) in &children {
                let tmax = best.map_or(f32::INFINITY, |h| h.t);
                if let Some(h) = bvh.intersect_from::<0>(start, o, d, 0.0, tmax, &mut Tally::default()) {
                    if best.is_none_or(|b| h.t < b.t) {
                        best = Some(h);
                    }
                    // the child's box holds its hit
                    let at = o + d * h.t;
                    assert!(at.cmpge(lo - 1e-3).all() && at.cmple(hi + 1e-3).all(), "{at} outside {lo}..{hi}");
                }
                occluded |= bvh.occluded_from::<0>(start, o, d, 0.0, f32::INFINITY, &mut Tally::default());
            }
            assert_eq!(best.map(|h| h.t.to_bits()), whole.map(|h| h.t.to_bits()));
            if let (Some(a), Some(b)) = (best, whole) {
                assert_eq!(
                    tris[a.triangle as usize].cross().normalize(),
                    tris[b.triangle as usize].cross().normalize()
                );
                hits += 1;
            }
            assert_eq!(occluded, whole.is_some());
        }
        assert!(hits > 150, "{hits} hits");
        assert!(Bvh::build(0, |_| unreachable!()).root_children().is_empty());
    }

    fn brute_force_check(tris: &[Triangle], rays: usize, min_hits: usize) {
        let mut r = SampleRng::from_hash(tris.len() as u64);
        let mut p = || Vec3A::new(r.next_f32() * 4.0 - 2.0, r.next_f32() * 4.0 - 2.0, r.next_f32() * 4.0 - 2.0);
        let bvh = Bvh::build(tris.len(), |i| tris[i]);
        let rt: Vec<obvhs::rt_triangle::RtTriangle> =
            tris.iter().map(|t| obvhs::rt_triangle::RtTriangle::new(t.v0, t.v1, t.v2)).collect();
        let mut agree = 0;
        for _ in 0..rays {
            let (o, d) = (p(), p().normalize_or_zero());
            if d == Vec3A::ZERO {
                continue;
            }
            let ray = BvhRay::new(o, d, 0.0, f32::INFINITY);
            let brute = rt.iter().enumerate().map(|(i, t)| (t.intersect(&ray), i)).fold((f32::INFINITY, 0), |a, b| {
                if b.0 < a.0 {
                    b
                } else {
                    a
                }
            });
            let ours = bvh.intersect(o, d, 0.0, f32::INFINITY);
            match ours {
                Some(h) => {
                    assert!((h.t - brute.0).abs() <= 1e-4 * brute.0.max(1.0), "t {} vs {}", h.t, brute.0);
                    let tri = tris[h.triangle as usize];
                    assert_eq!(h.normal.to_array(), tri.cross().normalize().to_array(), "the normal's bits");
                    agree += 1;
                }
                None => assert!(brute.0.is_infinite() || brute.0 < 1e-6, "missed a hit at {}", brute.0),
            }
            assert_eq!(bvh.occluded(o, d, 0.0, f32::INFINITY), ours.is_some());
        }
        assert!(agree > min_hits, "{agree} hits");
    }
}
