//! Ray queries over the scene's triangles, backed by an obvhs CWBVH.
//!
//! obvhs types stay inside this module. The BVH's primitives are groups of
//! four spatially close triangles stored as structure-of-arrays, tested
//! together with 4-wide SIMD (glam's `Vec4`, SSE2 on x86-64: the baseline,
//! so every x86-64 machine computes the same bits). In scenes like the
//! Cornell box, where big walls overlap every box, culling does little and
//! the cost is triangle tests; four per call cuts the traversal work by
//! about as much as the triangle tests cost.

use glam::{Vec3A, Vec4};
use obvhs::{
    aabb::Aabb,
    cwbvh::{builder::build_cwbvh, CwBvh},
    ray::Ray as BvhRay,
    BvhBuildParams,
};

use super::traversal;
use crate::scene::Triangle;

/// A closest hit: distance along the ray and the scene's triangle index.
#[derive(Clone, Copy, Debug)]
pub struct Hit {
    pub t: f32,
    pub triangle: u32,
}

/// Triangles per BVH primitive (SIMD lanes).
const LANES: usize = 4;
/// Marks an empty lane.
const NONE: u32 = u32::MAX;

/// Four triangles, structure-of-arrays: vertex 0, the edges −e1 = v0 − v1
/// and e2 = v2 − v0, and the normal n = (−e1) × e2.
#[derive(Clone, Copy, Debug)]
struct Group4 {
    v0: [Vec4; 3],
    neg_e1: [Vec4; 3],
    e2: [Vec4; 3],
    n: [Vec4; 3],
    ids: [u32; LANES],
}

impl Group4 {
    fn new(tris: &[(u32, Triangle)]) -> Self {
        let mut v0 = [[0f32; LANES]; 3];
        let mut neg_e1 = [[0f32; LANES]; 3];
        let mut e2 = [[0f32; LANES]; 3];
        let mut n = [[0f32; LANES]; 3];
        let mut ids = [NONE; LANES];
        for (lane, (id, t)) in tris.iter().enumerate() {
            let (a, b, c) = (t.v0, t.v0 - t.v1, t.v2 - t.v0);
            let nn = b.cross(c);
            for k in 0..3 {
                v0[k][lane] = a[k];
                neg_e1[k][lane] = b[k];
                e2[k][lane] = c[k];
                n[k][lane] = nn[k];
            }
            ids[lane] = *id;
        }
        // empty lanes keep a zero normal: t = 0/0 = NaN, never a hit
        let v = |a: [[f32; LANES]; 3]| a.map(Vec4::from_array);
        Self { v0: v(v0), neg_e1: v(neg_e1), e2: v(e2), n: v(n), ids }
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
        let inv_det = Vec4::ONE / (nx * dx + ny * dy + nz * dz);
        let t = (nx * cx + ny * cy + nz * cz) * inv_det;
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

/// `items[k] = old items[order[k]]` for a permutation `order`, by
/// following its cycles (a byte per item of extra memory).
fn permute_in_place<T: Copy>(items: &mut [T], order: &[u32]) {
    let mut placed = vec![false; items.len()];
    for start in 0..items.len() {
        if placed[start] {
            continue;
        }
        let first = items[start];
        let mut k = start;
        loop {
            placed[k] = true;
            let from = order[k] as usize;
            if from == start {
                items[k] = first;
                break;
            }
            items[k] = items[from];
            k = from;
        }
    }
}

impl Triangle {
    /// Grows `b` corner by corner (min and max are order-sensitive only in
    /// the sign of zero, so groups' boxes keep the order they always had).
    fn extend_box(&self, b: &mut Aabb) {
        b.extend(self.v0);
        b.extend(self.v1);
        b.extend(self.v2);
    }

    fn aabb(&self) -> Aabb {
        let mut b = Aabb::empty();
        self.extend_box(&mut b);
        b
    }
}

pub struct Bvh {
    cwbvh: CwBvh,
    /// Groups in BVH primitive order.
    groups: Vec<Group4>,
}

impl Bvh {
    /// The BVH of `count` triangles, triangle `i` being `triangle(i)`.
    pub fn build(count: usize, triangle: impl Fn(usize) -> Triangle) -> Self {
        // the leaves of a binary SAH BVH with at most four triangles per leaf
        // are the groups: spatially tight, so their boxes cull well
        let mut build_time = std::time::Duration::ZERO;
        // the binary BVH and its input are dropped before the wide BVH is
        // built: at millions of triangles they are the peak of memory
        let (mut groups, bounds) = {
            // obvhs's builder reads only each primitive's box: boxes are
            // two thirds the size of triangles and give the same tree
            let input: Vec<Aabb> = (0..count).map(|i| triangle(i).aabb()).collect();
            let mut leaf_params = BvhBuildParams::medium_build();
            leaf_params.max_prims_per_leaf = LANES as u32;
            let bvh2 = obvhs::bvh2::builder::build_bvh2(&input, leaf_params, &mut build_time);
            drop(input);
            let mut groups: Vec<Group4> = Vec::new();
            let mut bounds: Vec<Aabb> = Vec::new();
            for node in bvh2.nodes.iter().filter(|n| n.is_leaf()) {
                let range = node.first_index as usize..(node.first_index + node.prim_count) as usize;
                for c in bvh2.primitive_indices[range].chunks(LANES) {
                    let tris: Vec<(u32, Triangle)> = c.iter().map(|&i| (i, triangle(i as usize))).collect();
                    groups.push(Group4::new(&tris));
                    let mut b = Aabb::empty();
                    tris.iter().for_each(|(_, t)| t.extend_box(&mut b));
                    bounds.push(b);
                }
            }
            (groups, bounds)
        };
        let mut cwbvh = build_cwbvh(&bounds, BvhBuildParams::medium_build(), &mut build_time);
        drop(bounds);
        // groups in the wide BVH's primitive order, permuted in place (a
        // second copy would be the peak of memory); traversal indexes them
        // by that order directly, so the index list itself is not kept
        permute_in_place(&mut groups, &cwbvh.primitive_indices);
        cwbvh.primitive_indices = Vec::new();
        Self { cwbvh, groups }
    }

    /// Closest hit with t in [tmin, tmax].
    #[inline]
    pub fn intersect(&self, origin: Vec3A, dir: Vec3A, tmin: f32, tmax: f32) -> Option<Hit> {
        self.intersect_at::<0>(origin, dir, tmin, tmax)
    }

    /// [`Bvh::intersect`], one monomorphic copy per `SITE`. LLVM inlines
    /// obvhs's generic traversal only into a copy with a single caller, so
    /// the hot loop's call site (`SITE` 0) gets its own copy and the rare
    /// callers (pass-through, the glTF BSDF) use another.
    #[inline]
    pub fn intersect_at<const SITE: u8>(&self, origin: Vec3A, dir: Vec3A, tmin: f32, tmax: f32) -> Option<Hit> {
        let ray = BvhRay::new(origin, dir, tmin, tmax);
        let groups = &self.groups;
        let mut best = NONE;
        traversal::closest(&self.cwbvh, ray, |r, id| {
            let _site = SITE;
            let g = &groups[id];
            let t = g.intersect(r.origin, r.direction, r.tmin, r.tmax);
            let m = t.min_element();
            if m < r.tmax {
                // first lane at the minimum: a fixed choice on exact ties
                let lane = t.to_array().iter().position(|&x| x == m).unwrap_or(0);
                best = g.ids[lane];
            }
            m
        })
        .filter(|_| best != NONE)
        .map(|(t, _)| Hit { t, triangle: best })
    }

    /// True if anything lies on the ray with t in [tmin, tmax] (stops at the first).
    #[inline]
    pub fn occluded(&self, origin: Vec3A, dir: Vec3A, tmin: f32, tmax: f32) -> bool {
        self.occluded_at::<0>(origin, dir, tmin, tmax)
    }

    /// [`Bvh::occluded`], one copy per `SITE` (see [`Bvh::intersect_at`]).
    #[inline]
    pub fn occluded_at<const SITE: u8>(&self, origin: Vec3A, dir: Vec3A, tmin: f32, tmax: f32) -> bool {
        let ray = BvhRay::new(origin, dir, tmin, tmax);
        let groups = &self.groups;
        traversal::any(&self.cwbvh, ray, |r, id| {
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
        let bvh = Bvh::build(tris.len(), |i| tris[i]);
        let rt: Vec<obvhs::rt_triangle::RtTriangle> =
            tris.iter().map(|t| obvhs::rt_triangle::RtTriangle::new(t.v0, t.v1, t.v2)).collect();
        let mut agree = 0;
        for _ in 0..2000 {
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
                    agree += 1;
                }
                None => assert!(brute.0.is_infinite() || brute.0 < 1e-6, "missed a hit at {}", brute.0),
            }
            assert_eq!(bvh.occluded(o, d, 0.0, f32::INFINITY), ours.is_some());
        }
        assert!(agree > 100);
    }
}
