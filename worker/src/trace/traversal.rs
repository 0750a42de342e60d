//! The walk over obvhs's compressed wide BVH, with our own traversal state
//! and node test in place of `CwBvh::ray_traverse`'s.
//!
//! The order of the walk is obvhs's own `traverse!` macro (the shadow walk
//! runs the macro itself; the closest-hit walk is the same loop written
//! out), so hits, ties and images are what obvhs's traversal gives. What
//! differs is cost (the profile of the Cornell box put 3 % of instructions
//! in zeroing obvhs's 256-byte stack for every ray and most of its node
//! test in converting child bounds one byte at a time; on a 2.4 M-triangle
//! scene a ray visited 11.6 nodes, 3.3 of which it entered no child of):
//!
//! - the stack is left uninitialised until pushed (a ray that never
//!   descends past the root, every ray in a small scene, never touches it);
//! - a node's quantised child bounds are widened to floats eight at a
//!   time with SSE2 unpacks (u8 → f32 is exact, so the same floats come
//!   out as obvhs's per-byte conversion gives);
//! - the closest-hit walk keeps the entry distance its node test computed
//!   for each child, and skips a child whose entry lies beyond the closest
//!   hit found since (obvhs would load the child and test its children only
//!   to find none closer): see [`beyond`] for why that skips nothing obvhs
//!   would have hit, short of a parent ~10^3 times larger than the hit's
//!   distance, where the entry's own rounding can exceed the skip's slack.

use std::mem::MaybeUninit;

use glam::{UVec2, Vec3A};
use obvhs::cwbvh::{node::CwBvhNode, CwBvh};
use obvhs::faststack::FastStack;
use obvhs::ray::Ray;

/// What a walk did: wide nodes tested and primitives (groups of ≤ 4
/// triangles) tested. Deterministic for a given ray and BVH, so it can
/// price a path where time cannot (DESIGN §4: counts never depend on
/// timing).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Tally {
    pub node_tests: u64,
    pub group_tests: u64,
}

impl Tally {
    /// Saturating, like every counter that may arrive from the network.
    pub fn add(&mut self, o: &Tally) {
        self.node_tests = self.node_tests.saturating_add(o.node_tests);
        self.group_tests = self.group_tests.saturating_add(o.group_tests);
    }

    /// Node and group tests together: the unit a path's work is priced in.
    pub fn tests(&self) -> u64 {
        self.node_tests.saturating_add(self.group_tests)
    }
}

/// obvhs's traversal stack depth (its builder keeps trees shallower).
const STACK_SIZE: usize = 32;

/// Storage for a traversal stack. Its own local, not a field beside the
/// walk's zeroed fields: LLVM merged the two into one 268-byte memset.
type Slots<T = UVec2> = [MaybeUninit<T>; STACK_SIZE];

/// A traversal stack whose slots are written before they are read.
struct Stack<'a, T = UVec2> {
    data: &'a mut Slots<T>,
    len: usize,
}

impl<'a, T> Stack<'a, T> {
    #[inline(always)]
    fn new(data: &'a mut Slots<T>) -> Self {
        Self { data, len: 0 }
    }
}

impl<T: Copy + Default> FastStack<T> for Stack<'_, T> {
    /// Full, it overwrites its top slot, as obvhs's stack does.
    #[inline(always)]
    fn push(&mut self, v: T) {
        self.data[self.len] = MaybeUninit::new(v);
        self.len = (self.len + 1).min(STACK_SIZE - 1);
    }
    #[inline(always)]
    fn pop_fast(&mut self) -> T {
        self.pop().unwrap_or_default()
    }
    #[inline(always)]
    fn pop(&mut self) -> Option<T> {
        if self.len == 0 {
            return None;
        }
        self.len -= 1;
        // SAFETY: every slot below `len` was written by `push`
        Some(unsafe { self.data[self.len].assume_init() })
    }
    #[inline(always)]
    fn len(&self) -> usize {
        self.len
    }
    #[inline(always)]
    fn is_empty(&self) -> bool {
        self.len == 0
    }
    #[inline(always)]
    fn clear(&mut self) {
        self.len = 0;
    }
}

/// Where a walk begins: the root node, or one child of the root (the level
/// above opened the root: [`super::instanced`]), an inner node or a leaf's
/// primitives. In the walks' own terms: the node group to enter and the
/// primitives to test first.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct Start {
    group: UVec2,
    primitives: UVec2,
}

impl Start {
    /// The root: a group of one node, at index 0 (the group's single hit
    /// bit names relative index 0, whatever the ray's octant).
    pub(super) const ROOT: Start = Start::node(0);

    /// The subtree under node `index`.
    pub(super) const fn node(index: u32) -> Start {
        Start { group: UVec2::new(index, 0x8000_0000), primitives: UVec2::ZERO }
    }

    /// `count` (1..=24) primitives from `first`.
    pub(super) const fn primitives(first: u32, count: u32) -> Start {
        Start { group: UVec2::ZERO, primitives: UVec2::new(first, (1u32 << count) - 1) }
    }
}

/// The state `obvhs::traverse!` walks with (field names are the macro's).
struct Walk<'a> {
    stack: Stack<'a>,
    current_group: UVec2,
    primitive_group: UVec2,
    oct_inv4: u32,
    primitive_id: u32,
    hitmask: u32,
}

impl<'a> Walk<'a> {
    #[inline(always)]
    fn new(start: Start, dir: Vec3A, slots: &'a mut Slots) -> Self {
        let oct_inv4 = octant(dir);
        Self {
            stack: Stack::new(slots),
            current_group: start.group,
            primitive_group: start.primitives,
            oct_inv4,
            primitive_id: 0,
            hitmask: 0,
        }
    }
}

/// Entry distances of a node's eight children along the ray, by child
/// slot, as the node's test computed them (−∞ where nothing is known).
type Entries = [f32; 8];

/// A node group waiting on the closest-hit walk's stack: the children
/// still to visit (obvhs's group) and their entry distances.
#[derive(Clone, Copy, Default)]
struct Pending {
    group: UVec2,
    entries: Entries,
}

/// Whether a child entered at `entry` can hold no hit closer than `tmax`.
///
/// A child's primitives lie inside its quantised box (the quantisation
/// rounds outward), so in exact arithmetic every hit in it is at or beyond
/// the box's entry and obvhs's walk, visiting it, would accept none. The
/// slack covers what rounding does to the two computed distances: a child
/// is skipped only when its entry is beyond the hit by 2^−12 of the hit's
/// distance plus [`NODE_EPSILON`]. The entry is `q·scale + offset` in the
/// parent's frame, whose terms grow with the parent's size, so for a
/// parent more than ~10^3 times larger than the hit's distance (in scene
/// units) its rounding can exceed that slack; it is then the same rounding
/// with which the walk decided to enter the child at all.
#[inline(always)]
fn beyond(entry: f32, tmax: f32) -> bool {
    entry > tmax + tmax * (1.0 / 4096.0) + NODE_EPSILON
}

/// The closest primitive: `test(ray, primitive)` returns the distance of
/// its hit (≥ `ray.tmax` for none); the ray's `tmax` shrinks as hits are
/// found. Returns the distance and the primitive's position in the BVH's
/// primitive order, or None.
///
/// obvhs's `traverse!` loop, step for step, but for [`beyond`]: a child
/// popped from its group is skipped, unloaded, when the closest hit found
/// since its parent's test lies before its entry.
#[inline(always)]
pub(super) fn closest(
    bvh: &CwBvh,
    start: Start,
    mut ray: Ray,
    tally: &mut Tally,
    mut test: impl FnMut(&Ray, usize) -> f32,
) -> Option<(f32, u32)> {
    let mut slots: Slots<Pending> = [MaybeUninit::uninit(); STACK_SIZE];
    let mut stack = Stack::new(&mut slots);
    let oct_inv4 = octant(ray.direction);
    let oct = oct_inv4 & 0xff;
    let mut best = None;
    if bvh.nodes.is_empty() {
        return best;
    }
    let wide = super::simd::avx2();
    // the start, entered whatever the distances say
    let mut current = start.group;
    let mut entries: Entries = [f32::NEG_INFINITY; 8];
    let mut primitives = start.primitives;
    // counted in locals: the walk's state stays in registers
    let (mut nodes, mut groups) = (0u64, 0u64);
    loop {
        while primitives.y != 0 {
            let local = obvhs::cwbvh::firstbithigh(primitives.y);
            primitives.y &= !(1u32 << local);
            let id = primitives.x + local;
            groups += 1;
            let t = test(&ray, id as usize);
            if t < ray.tmax {
                best = Some((t, id));
                ray.tmax = t;
            }
        }
        // the next child of the current group that may still hold a
        // closer hit, in obvhs's order (its guess at near to far from the
        // ray's octant)
        let mut next = None;
        while current.y & 0xff00_0000 != 0 {
            let hits = current.y;
            let offset = obvhs::cwbvh::firstbithigh(hits);
            current.y &= !(1u32 << offset);
            let slot = (offset - 24) ^ oct;
            if beyond(entries[slot as usize], ray.tmax) {
                continue;
            }
            if current.y & 0xff00_0000 != 0 {
                stack.push(Pending { group: current, entries });
            }
            next = Some(current.x + (hits & !(u32::MAX << slot)).count_ones());
            break;
        }
        match next {
            Some(index) => {
                let node = &bvh.nodes[index as usize];
                nodes += 1;
                let hitmask = node_test(wide, node, &ray, oct_inv4, &mut entries);
                current = UVec2::new(node.child_base_idx, (hitmask & 0xff00_0000) | node.imask as u32);
                primitives = UVec2::new(node.primitive_base_idx, hitmask & 0x00ff_ffff);
            }
            None => current = UVec2::ZERO,
        }
        if primitives.y == 0 && current.y & 0xff00_0000 == 0 {
            match stack.pop() {
                Some(p) => (current, entries) = (p.group, p.entries),
                None => break,
            }
        }
    }
    tally.node_tests += nodes;
    tally.group_tests += groups;
    best
}

/// obvhs's octant bits of a ray direction (which children come first).
#[inline(always)]
fn octant(dir: Vec3A) -> u32 {
    (if dir.x < 0.0 { 0 } else { 0x0404_0404 })
        | (if dir.y < 0.0 { 0 } else { 0x0202_0202 })
        | (if dir.z < 0.0 { 0 } else { 0x0101_0101 })
}

/// True if `test` finds any hit closer than `ray.tmax` (stops at the first).
#[inline(always)]
pub(super) fn any(
    bvh: &CwBvh,
    start: Start,
    ray: Ray,
    tally: &mut Tally,
    mut test: impl FnMut(&Ray, usize) -> f32,
) -> bool {
    if bvh.nodes.is_empty() {
        return false;
    }
    let mut slots = [MaybeUninit::uninit(); STACK_SIZE];
    let mut walk = Walk::new(start, ray.direction, &mut slots);
    let mut hit = false;
    let wide = super::simd::avx2();
    let mut node: &CwBvhNode;
    // a shadow walk stops at its first hit, so its distance never shrinks
    // and the entries are not read
    let mut entries: Entries = [0.0; 8];
    let (mut nodes, mut groups) = (0u64, 0u64);
    'walk: {
        obvhs::traverse!(
            bvh,
            node,
            walk,
            {
                nodes += 1;
                node_test(wide, node, &ray, walk.oct_inv4, &mut entries)
            },
            {
                groups += 1;
                if test(&ray, walk.primitive_id as usize) < ray.tmax {
                    hit = true;
                    break 'walk;
                }
            }
        );
    }
    tally.node_tests += nodes;
    tally.group_tests += groups;
    hit
}

/// The node test this CPU runs best: `wide` is [`super::simd::avx2`],
/// read once per ray (both tests give the same mask and entries). Writes
/// each child's entry distance to `entries`.
#[inline(always)]
fn node_test(wide: bool, node: &CwBvhNode, ray: &Ray, oct_inv4: u32, entries: &mut Entries) -> u32 {
    #[cfg(target_arch = "x86_64")]
    if wide {
        // SAFETY: `wide` is true only when the CPU has AVX2
        return unsafe { intersect_node_avx2(node, ray, oct_inv4, entries) };
    }
    let _ = wide;
    intersect_node(node, ray, oct_inv4, entries)
}

/// obvhs's nearest-entry clamp of a child's slab interval.
const NODE_EPSILON: f32 = 0.0001;

/// The children of `node` the ray enters: `CwBvhNode::intersect_ray_simd`'s
/// arithmetic in its order (the same bits), with the bytes widened in bulk;
/// each child's entry distance (its interval's start) goes to `entries`.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn intersect_node(node: &CwBvhNode, ray: &Ray, oct_inv4: u32, entries: &mut Entries) -> u32 {
    use std::arch::x86_64::*;
    let adj_dir_inv = node.compute_extent() * ray.inv_direction;
    let adj_origin = (Vec3A::from(node.p) - ray.origin) * ray.inv_direction;
    let (child_bits8, bit_index8) = node.get_child_and_index_bits(oct_inv4);
    // SAFETY: SSE2 is part of x86-64; every load reads eight bytes of an
    // eight-byte array
    unsafe {
        let zero = _mm_setzero_si128();
        // eight u8 → two vectors of four f32
        let widen = |v: &[u8; 8]| {
            let b = _mm_unpacklo_epi8(_mm_loadl_epi64(v.as_ptr() as *const __m128i), zero);
            (_mm_cvtepi32_ps(_mm_unpacklo_epi16(b, zero)), _mm_cvtepi32_ps(_mm_unpackhi_epi16(b, zero)))
        };
        let slabs = |lo: &[u8; 8], hi: &[u8; 8], negative: bool, scale: f32, offset: f32| {
            let (lo, hi) = (widen(lo), widen(hi));
            let (near, far) = if negative { (hi, lo) } else { (lo, hi) };
            let (s, o) = (_mm_set1_ps(scale), _mm_set1_ps(offset));
            let f = |q: __m128| _mm_add_ps(_mm_mul_ps(q, s), o);
            ((f(near.0), f(near.1)), (f(far.0), f(far.1)))
        };
        let (x_near, x_far) =
            slabs(&node.child_min_x, &node.child_max_x, ray.direction.x < 0.0, adj_dir_inv.x, adj_origin.x);
        let (y_near, y_far) =
            slabs(&node.child_min_y, &node.child_max_y, ray.direction.y < 0.0, adj_dir_inv.y, adj_origin.y);
        let (z_near, z_far) =
            slabs(&node.child_min_z, &node.child_max_z, ray.direction.z < 0.0, adj_dir_inv.z, adj_origin.z);
        let (eps, tmax) = (_mm_set1_ps(NODE_EPSILON), _mm_set1_ps(ray.tmax));
        let entered = |xn: __m128, xf: __m128, yn: __m128, yf: __m128, zn: __m128, zf: __m128, out: *mut f32| {
            let t0 = _mm_max_ps(_mm_max_ps(xn, _mm_max_ps(yn, zn)), eps);
            let t1 = _mm_min_ps(_mm_min_ps(xf, _mm_min_ps(yf, zf)), tmax);
            _mm_storeu_ps(out, t0);
            _mm_movemask_ps(_mm_cmple_ps(t0, t1)) as u32
        };
        let out = entries.as_mut_ptr();
        let mask = entered(x_near.0, x_far.0, y_near.0, y_far.0, z_near.0, z_far.0, out)
            | entered(x_near.1, x_far.1, y_near.1, y_far.1, z_near.1, z_far.1, out.add(4)) << 4;
        child_hits(mask, child_bits8, bit_index8)
    }
}

/// [`intersect_node`] eight children at a time with AVX2: the same
/// arithmetic per lane (multiply, then add; max and min in the same operand
/// order; an ordered ≤), so the same mask. The walk takes it where
/// [`crate::trace::simd::avx2`] says the CPU has AVX2.
///
/// Not itself `#[target_feature]`: such a function stayed a call per node;
/// this one inlines into the path loop's AVX2 copy, and the intrinsics in
/// turn.
///
/// # Safety
/// The CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn intersect_node_avx2(node: &CwBvhNode, ray: &Ray, oct_inv4: u32, entries: &mut Entries) -> u32 {
    use std::arch::x86_64::*;
    let adj_dir_inv = node.compute_extent() * ray.inv_direction;
    let adj_origin = (Vec3A::from(node.p) - ray.origin) * ray.inv_direction;
    let (child_bits8, bit_index8) = node.get_child_and_index_bits(oct_inv4);
    // eight u8 → eight f32 (exact)
    #[inline(always)]
    unsafe fn widen(v: &[u8; 8]) -> __m256 {
        _mm256_cvtepi32_ps(_mm256_cvtepu8_epi32(_mm_loadl_epi64(v.as_ptr() as *const __m128i)))
    }
    #[inline(always)]
    unsafe fn slabs(lo: &[u8; 8], hi: &[u8; 8], negative: bool, scale: f32, offset: f32) -> (__m256, __m256) {
        let (lo, hi) = (widen(lo), widen(hi));
        let (near, far) = if negative { (hi, lo) } else { (lo, hi) };
        let (s, o) = (_mm256_set1_ps(scale), _mm256_set1_ps(offset));
        (_mm256_add_ps(_mm256_mul_ps(near, s), o), _mm256_add_ps(_mm256_mul_ps(far, s), o))
    }
    let (xn, xf) = slabs(&node.child_min_x, &node.child_max_x, ray.direction.x < 0.0, adj_dir_inv.x, adj_origin.x);
    let (yn, yf) = slabs(&node.child_min_y, &node.child_max_y, ray.direction.y < 0.0, adj_dir_inv.y, adj_origin.y);
    let (zn, zf) = slabs(&node.child_min_z, &node.child_max_z, ray.direction.z < 0.0, adj_dir_inv.z, adj_origin.z);
    let t0 = _mm256_max_ps(_mm256_max_ps(xn, _mm256_max_ps(yn, zn)), _mm256_set1_ps(NODE_EPSILON));
    let t1 = _mm256_min_ps(_mm256_min_ps(xf, _mm256_min_ps(yf, zf)), _mm256_set1_ps(ray.tmax));
    _mm256_storeu_ps(entries.as_mut_ptr(), t0);
    let entered = _mm256_castps_si256(_mm256_cmp_ps::<_CMP_LE_OQ>(t0, t1));
    // `child_hits` without its loop: each lane's bits shifted to its index
    // (every index is below 32, where a variable shift equals `<<`), the
    // lanes not entered cleared, and the eight ORed together
    let bytes = |v: u64| _mm256_cvtepu8_epi32(_mm_cvtsi64_si128(v as i64));
    let shifted = _mm256_and_si256(_mm256_sllv_epi32(bytes(child_bits8), bytes(bit_index8)), entered);
    let x = _mm_or_si128(_mm256_castsi256_si128(shifted), _mm256_extracti128_si256::<1>(shifted));
    let x = _mm_or_si128(x, _mm_shuffle_epi32::<0b01_00_11_10>(x));
    let x = _mm_or_si128(x, _mm_shuffle_epi32::<0b10_11_00_01>(x));
    _mm_cvtsi128_si32(x) as u32
}

/// The walk's hit mask from the entered children (`mask`, bit per child):
/// each entered child's bits (`get_child_and_index_bits`) shifted to its
/// index, as obvhs's node test builds it.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn child_hits(mask: u32, child_bits8: u64, bit_index8: u64) -> u32 {
    let mut hit_mask = 0u32;
    for child in 0..8 {
        if mask & (1 << child) != 0 {
            let bits = ((child_bits8 >> (child * 8)) as u32) & 0xff;
            let index = ((bit_index8 >> (child * 8)) as u32) & 0xff;
            hit_mask |= bits << index;
        }
    }
    hit_mask
}

/// Elsewhere obvhs's own node test, which keeps no distances: nothing is
/// skipped.
#[cfg(not(target_arch = "x86_64"))]
#[inline(always)]
fn intersect_node(node: &CwBvhNode, ray: &Ray, oct_inv4: u32, entries: &mut Entries) -> u32 {
    *entries = [f32::NEG_INFINITY; 8];
    node.intersect_ray(ray, oct_inv4)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SampleRng;
    use obvhs::{cwbvh::builder::build_cwbvh_from_tris, triangle::Triangle, BvhBuildParams};

    /// Random triangles in a box, and random rays through it.
    fn scene(n: usize, seed: u64) -> (Vec<Triangle>, SampleRng) {
        let mut r = SampleRng::from_hash(seed);
        let p = |r: &mut SampleRng| {
            Vec3A::new(r.next_f32() * 8.0 - 4.0, r.next_f32() * 8.0 - 4.0, r.next_f32() * 8.0 - 4.0)
        };
        let tris = (0..n)
            .map(|_| {
                let c = p(&mut r);
                let q = |r: &mut SampleRng| c + p(r) * 0.1;
                Triangle { v0: q(&mut r), v1: q(&mut r), v2: q(&mut r) }
            })
            .collect();
        (tris, r)
    }

    /// Every node test of a deep tree (the SSE2 one and, where the CPU has
    /// it, the AVX2 one) gives obvhs's mask, and so every walk
    /// finds obvhs's hits in obvhs's order.
    #[test]
    fn node_tests_and_walks_match_obvhs() {
        let (tris, mut r) = scene(3000, 11);
        let bvh = build_cwbvh_from_tris(&tris, BvhBuildParams::medium_build(), &mut Default::default());
        assert!(bvh.nodes.len() > 50, "a tree with depth: {} nodes", bvh.nodes.len());
        let (mut hits, mut nodes_tested, mut skipped, mut walked) = (0, 0, 0u64, 0u64);
        for i in 0..4000 {
            let o = Vec3A::new(r.next_f32() - 0.5, r.next_f32() - 0.5, r.next_f32() - 0.5) * 12.0;
            let mut d = Vec3A::new(r.next_f32() - 0.5, r.next_f32() - 0.5, r.next_f32() - 0.5).normalize_or_zero();
            if i % 7 == 0 {
                d = Vec3A::new(0.0, 0.0, if i % 2 == 0 { 1.0 } else { -1.0 }); // axis-aligned: inverse clamps
            }
            let tmax = if i % 3 == 0 { 3.0 } else { f32::INFINITY };
            let ray = Ray::new(o, d, 0.0, tmax);
            for node in &bvh.nodes {
                let mut slots = [MaybeUninit::uninit(); STACK_SIZE];
                let walk = Walk::new(Start::ROOT, d, &mut slots);
                let theirs = node.intersect_ray(&ray, walk.oct_inv4);
                let mut entries = [0.0; 8];
                assert_eq!(intersect_node(node, &ray, walk.oct_inv4, &mut entries), theirs);
                #[cfg(target_arch = "x86_64")]
                if crate::trace::simd::detected() {
                    let mut wide = [0.0; 8];
                    // SAFETY: the CPU has AVX2
                    assert_eq!(unsafe { intersect_node_avx2(node, &ray, walk.oct_inv4, &mut wide) }, theirs);
                    assert_eq!(wide.map(f32::to_bits), entries.map(f32::to_bits));
                }
                nodes_tested += 1;
            }
            let test = |ray: &Ray, id: usize| tris[bvh.primitive_indices[id] as usize].intersect(ray);
            let mut theirs = obvhs::ray::RayHit::none();
            let found = bvh.ray_traverse(ray, &mut theirs, test);
            let (mut full, mut full_tally) = (None, Tally::default());
            unskipped(&bvh, ray, &mut full_tally, &mut full, test);
            // the tally counts exactly the primitives the walk tested, and
            // each node at most once
            let (mut tally, mut calls) = (Tally::default(), 0u64);
            let ours = closest(&bvh, Start::ROOT, ray, &mut tally, |r, id| {
                calls += 1;
                test(r, id)
            });
            assert_eq!(ours.map(|h| (h.0.to_bits(), h.1)), found.then_some((theirs.t.to_bits(), theirs.primitive_id)));
            assert_eq!(tally.group_tests, calls);
            assert!(tally.node_tests >= 1 && tally.node_tests <= bvh.nodes.len() as u64, "{tally:?}");
            // skipping children entered beyond the hit finds the same hit
            // with no more tests than obvhs's walk makes
            assert_eq!(ours, full);
            assert!(tally.node_tests <= full_tally.node_tests && tally.group_tests <= full_tally.group_tests);
            skipped += full_tally.tests() - tally.tests();
            walked += full_tally.tests();
            let (mut any_tally, mut any_calls) = (Tally::default(), 0u64);
            let occluded = any(&bvh, Start::ROOT, ray, &mut any_tally, |r, id| {
                any_calls += 1;
                test(r, id)
            });
            assert_eq!(occluded, !bvh.ray_traverse_miss(ray, test));
            assert_eq!(any_tally.group_tests, any_calls);
            // until the first hit both walks are the same walk; the shadow
            // query stops there
            assert!(any_tally.group_tests <= tally.group_tests, "{any_tally:?} {tally:?}");
            if !found {
                assert_eq!(any_tally, tally);
            }
            hits += found as usize;
        }
        assert!(hits > 500 && nodes_tested > 100_000, "{hits} hits");
        // and skips some: this cloud of small triangles has many children
        // behind each hit
        assert!(skipped * 40 > walked, "{skipped} of {walked} tests skipped");
    }

    /// A grid of coplanar quads (edges shared, so rays through an edge hit
    /// two triangles at the same distance) beside a cloud of small
    /// triangles, everything scaled by `scale`.
    fn tiles_and_cloud(seed: u64, scale: f32) -> Vec<Triangle> {
        let (mut tris, _) = scene(400, seed);
        for i in 0..8 {
            for j in 0..8 {
                let (x, z) = (i as f32 - 4.0, j as f32 - 4.0);
                let c = |dx: f32, dz: f32| Vec3A::new(x + dx, -1.0, z + dz);
                tris.push(Triangle { v0: c(0.0, 0.0), v1: c(1.0, 0.0), v2: c(1.0, 1.0) });
                tris.push(Triangle { v0: c(0.0, 0.0), v1: c(1.0, 1.0), v2: c(0.0, 1.0) });
            }
        }
        for t in &mut tris {
            (t.v0, t.v1, t.v2) = (t.v0 * scale, t.v1 * scale, t.v2 * scale);
        }
        tris
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]

        /// Whatever the scene's scale, skipping children behind the hit
        /// finds the hit obvhs's walk finds (the same distance bits and
        /// the same triangle, ties included) with no more tests.
        #[test]
        fn skipping_finds_the_unskipped_hit_at_every_scale(
            seed in 0u64..1000,
            exponent in -3i32..=4,
            lattice in proptest::bool::ANY,
        ) {
            let scale = 10f32.powi(exponent);
            let tris = tiles_and_cloud(seed, scale);
            let bvh = build_cwbvh_from_tris(&tris, BvhBuildParams::medium_build(), &mut Default::default());
            let mut r = SampleRng::from_hash(seed ^ 0x5eed);
            for _ in 0..200 {
                let o = Vec3A::new(r.next_f32() - 0.5, r.next_f32() * 0.5, r.next_f32() - 0.5) * 10.0 * scale;
                // rays at lattice points aim at the tiles' shared edges
                let target = if lattice {
                    Vec3A::new((r.next_f32() * 8.0 - 4.0).round(), -1.0, r.next_f32() * 8.0 - 4.0) * scale
                } else {
                    Vec3A::new(r.next_f32() - 0.5, r.next_f32() - 0.5, r.next_f32() - 0.5) * 8.0 * scale
                };
                let d = (target - o).normalize_or_zero();
                let ray = Ray::new(o, d, 0.0, f32::INFINITY);
                let test = |ray: &Ray, id: usize| tris[bvh.primitive_indices[id] as usize].intersect(ray);
                let (mut tally, mut full_tally, mut full) = (Tally::default(), Tally::default(), None);
                let ours = closest(&bvh, Start::ROOT, ray, &mut tally, test);
                unskipped(&bvh, ray, &mut full_tally, &mut full, test);
                proptest::prop_assert_eq!(ours.map(|h| (h.0.to_bits(), h.1)), full.map(|h| (h.0.to_bits(), h.1)));
                proptest::prop_assert!(tally.tests() <= full_tally.tests());
            }
        }
    }

    /// The closest hit by obvhs's `traverse!` loop itself, nothing skipped.
    fn unskipped(
        bvh: &CwBvh,
        mut ray: Ray,
        tally: &mut Tally,
        best: &mut Option<(f32, u32)>,
        test: impl Fn(&Ray, usize) -> f32,
    ) {
        let mut slots = [MaybeUninit::uninit(); STACK_SIZE];
        let mut walk = Walk::new(Start::ROOT, ray.direction, &mut slots);
        let mut entries = [0.0; 8];
        let mut node: &CwBvhNode;
        obvhs::traverse!(
            bvh,
            node,
            walk,
            {
                tally.node_tests += 1;
                node_test(crate::trace::simd::avx2(), node, &ray, walk.oct_inv4, &mut entries)
            },
            {
                tally.group_tests += 1;
                let t = test(&ray, walk.primitive_id as usize);
                if t < ray.tmax {
                    *best = Some((t, walk.primitive_id));
                    ray.tmax = t;
                }
            }
        );
    }

    #[test]
    fn a_full_stack_overwrites_its_top_and_an_empty_one_pops_nothing() {
        let mut slots = [MaybeUninit::uninit(); STACK_SIZE];
        let mut s = Stack::new(&mut slots);
        assert_eq!(s.pop(), None);
        for i in 0..40 {
            s.push(UVec2::splat(i));
        }
        assert_eq!(s.len(), STACK_SIZE - 1);
        assert_eq!(s.pop(), Some(UVec2::splat(30)));
        assert_eq!(s.pop(), Some(UVec2::splat(29)));
    }
}
