//! The BVH's build: a top-down binned SAH partition of the triangles whose
//! leaves (at most four triangles each) are the SIMD groups, and whose
//! tree over those leaves is the binary BVH that obvhs's converter turns
//! into the wide one.
//!
//! Why our own partition: obvhs builds a binary tree over every triangle
//! (PLOC: its boxes, Morton codes, node list and search buffers, ~200 B
//! per triangle at the peak), and the groups then needed a second build
//! over their boxes. Here the triangles' boxes and one index each (28 B
//! per triangle) are all the partition holds, and it records the tree
//! over the groups as it goes: one build instead of two.
//!
//! The cost counts a leaf's SIMD tests, not its triangles (⌈n/4⌉ per
//! child), so splits that fill groups win. The result depends only on the
//! boxes: subtrees are built on disjoint slices in parallel and joined in
//! a fixed order, so any thread count gives the same tree.

use glam::Vec3;
use obvhs::{aabb::Aabb, bvh2::node::Bvh2Node, bvh2::Bvh2};

/// Triangles per leaf: the SIMD group's lanes.
pub const LEAF: usize = 4;
/// Bins per axis of the SAH sweep.
const BINS: usize = 16;
/// Subtrees with more triangles than this are split across threads.
pub(super) const PARALLEL_ABOVE: usize = 1 << 14;
/// One more box test in the wide BVH against one four-triangle SIMD test:
/// a box is a slab test on one lane of a node the walk decodes anyway, a
/// group ~30 vector operations. Only splits of ≤ 4 triangles weigh it
/// (above four the split is forced); on the Cornell boxes it took the
/// mirror scene's group tests from one per 2.9 to one per 2.3 of summed
/// box area and matched the PLOC groups' speed, and it leaves terrain
/// groups full (96 %).
const NODE_COST: f32 = 0.3;
/// Below this depth SAH picks the split; deeper, the object median does,
/// so a pathological scene (each split peeling off a few triangles) cannot
/// make the tree, or the recursion, deeper than ~this + log2(n).
const SAH_DEPTH: u32 = 48;

/// An axis-aligned box in 24 bytes (obvhs's `Aabb` takes 32).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    pub min: Vec3,
    pub max: Vec3,
}

impl Bounds {
    pub const EMPTY: Self = Self { min: Vec3::INFINITY, max: Vec3::NEG_INFINITY };

    pub fn of_points(points: &[Vec3]) -> Self {
        let mut b = Self::EMPTY;
        points.iter().for_each(|&p| b.grow_point(p));
        b
    }

    #[inline]
    fn grow(&mut self, o: &Self) {
        self.min = self.min.min(o.min);
        self.max = self.max.max(o.max);
    }

    #[inline]
    fn grow_point(&mut self, p: Vec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }

    #[inline]
    fn centre(&self) -> Vec3 {
        (self.min + self.max) * 0.5
    }

    /// Half the surface area (0 for an empty box).
    #[inline]
    fn half_area(&self) -> f32 {
        let d = (self.max - self.min).max(Vec3::ZERO);
        d.x * d.y + d.y * d.z + d.z * d.x
    }

    fn aabb(&self) -> Aabb {
        Aabb { min: self.min.into(), max: self.max.into() }
    }
}

/// A node in pre-order: `count` > 0 is a leaf of `order[first..first +
/// count]`; `count` = 0 is an inner node whose left child follows it and
/// whose right child is at `first`; `count` = [`LINK`] stands for the
/// subtree rooted at the start of chunk `first`.
#[derive(Clone, Copy, Debug)]
struct Node {
    bounds: Bounds,
    first: u32,
    count: u32,
}

/// A node that stands for a subtree built on another thread.
const LINK: u32 = u32::MAX;

/// Subtrees built apart, each in pre-order in its own chunk, joined by
/// [`LINK`] nodes. Copying them into one list would hold the tree twice at
/// the root's join, and the tree is a big scene's largest build structure.
struct Forest {
    chunks: Vec<Vec<Node>>,
    /// Where the link nodes are: (chunk, index).
    links: Vec<(usize, usize)>,
}

impl Forest {
    fn new() -> Self {
        Self { chunks: vec![Vec::new()], links: Vec::new() }
    }

    /// Takes `other`'s chunks; returns the chunk its root is now in.
    fn adopt(&mut self, mut other: Forest) -> u32 {
        let base = self.chunks.len();
        for &(c, i) in &other.links {
            other.chunks[c][i].first += base as u32;
            self.links.push((c + base, i));
        }
        self.chunks.append(&mut other.chunks);
        base as u32
    }

    fn node(&self, (chunk, i): (usize, usize)) -> ((usize, usize), Node) {
        let n = self.chunks[chunk][i];
        if n.count == LINK {
            self.node((n.first as usize, 0))
        } else {
            ((chunk, i), n)
        }
    }
}

/// The partition: a pre-order tree whose leaves are runs of `order`.
pub struct Tree {
    forest: Forest,
    order: Vec<u32>,
}

/// The tree in the form the wide BVH is built from.
pub struct Partition {
    /// The binary tree over the leaves, in obvhs's layout (root first,
    /// siblings adjacent, children after parents); leaf k is primitive k.
    pub bvh2: Bvh2,
    /// Leaf k's triangles: `order[start..start + count]` for `leaves[k]` =
    /// (start, count).
    pub leaves: Vec<(u32, u32)>,
    /// Triangle indices, leaf by leaf.
    pub order: Vec<u32>,
}

/// Partitions the triangles with boxes `boxes` (at least one). The boxes
/// are not needed afterwards: drop them before [`Tree::into_partition`],
/// whose node list is the peak of a big scene's build.
pub fn partition(boxes: &[Bounds]) -> Tree {
    assert!(!boxes.is_empty(), "a BVH of no triangles");
    let mut order: Vec<u32> = (0..boxes.len() as u32).collect();
    let mut forest = Forest::new();
    subtree(boxes, &mut order, 0, 0, &mut forest, 0);
    Tree { forest, order }
}

impl Tree {
    pub fn into_partition(self) -> Partition {
        let (bvh2, leaves) = to_bvh2(&self.forest);
        Partition { bvh2, leaves, order: self.order }
    }
}

/// Bounds and centroid bounds of `idx`'s boxes.
fn extent(boxes: &[Bounds], idx: &[u32]) -> (Bounds, Bounds) {
    let (mut b, mut c) = (Bounds::EMPTY, Bounds::EMPTY);
    for &i in idx {
        let bx = &boxes[i as usize];
        b.grow(bx);
        c.grow_point(bx.centre());
    }
    (b, c)
}

/// Bin of a centroid coordinate (the same expression when binning and when
/// partitioning, so both agree on every triangle).
#[inline]
fn bin(x: f32, lo: f32, scale: f32) -> usize {
    // a float → integer cast saturates (NaN → 0): never out of range
    (((x - lo) * scale) as usize).min(BINS - 1)
}

/// SIMD tests for a leaf side of n triangles.
#[inline]
fn tests(n: u32) -> f32 {
    n.div_ceil(LEAF as u32) as f32
}

/// The cheapest binned split: (axis, last bin of the left side), or None
/// when every centroid falls into one bin on every axis.
fn best_split(boxes: &[Bounds], idx: &[u32], centres: &Bounds) -> Option<(usize, usize)> {
    let mut best: Option<(f32, usize, usize)> = None;
    let ext = centres.max - centres.min;
    let mut bins = [[(Bounds::EMPTY, 0u32); BINS]; 3];
    let scale = Vec3::from_array([0, 1, 2].map(|a| if ext[a] > 0.0 { BINS as f32 / ext[a] } else { 0.0 }));
    for &i in idx {
        let b = &boxes[i as usize];
        let c = b.centre();
        for a in 0..3 {
            let slot = &mut bins[a][bin(c[a], centres.min[a], scale[a])];
            slot.0.grow(b);
            slot.1 += 1;
        }
    }
    for (a, bins) in bins.iter().enumerate() {
        if ext[a] <= 0.0 {
            continue;
        }
        // right-hand costs, bin i+1.. onwards
        let mut right = [0.0f32; BINS];
        let (mut rb, mut rc) = (Bounds::EMPTY, 0u32);
        for i in (1..BINS).rev() {
            rb.grow(&bins[i].0);
            rc += bins[i].1;
            right[i - 1] = if rc > 0 { rb.half_area() * tests(rc) } else { f32::NAN };
        }
        let (mut lb, mut lc) = (Bounds::EMPTY, 0u32);
        for i in 0..BINS - 1 {
            lb.grow(&bins[i].0);
            lc += bins[i].1;
            if lc == 0 || lc as usize == idx.len() {
                continue;
            }
            let cost = lb.half_area() * tests(lc) + right[i];
            // strict: ties keep the first axis and bin
            if best.is_none_or(|(c, _, _)| cost < c) {
                best = Some((cost, a, i));
            }
        }
    }
    best.map(|(_, a, i)| (a, i))
}

/// For a leaf's worth of triangles (≤ 4: one SIMD test), the best split
/// into two groups, when testing both (each only when a ray enters its box)
/// plus the node's own cost is cheaper than one test of the whole box: big
/// and small triangles side by side (a wall beside a box) are then tested
/// apart. Every two-way split is tried; the left side is moved to the front
/// and its length returned.
fn small_split(boxes: &[Bounds], idx: &mut [u32], bounds: &Bounds) -> Option<usize> {
    let n = idx.len();
    if n < 2 {
        return None;
    }
    let mut best: Option<(f32, u32)> = None;
    // masks with the first triangle on the left: each split once
    for mask in (1u32..(1 << n) - 1).filter(|m| m & 1 == 1) {
        let (mut l, mut r) = (Bounds::EMPTY, Bounds::EMPTY);
        for (k, &i) in idx.iter().enumerate() {
            if mask >> k & 1 == 1 {
                l.grow(&boxes[i as usize])
            } else {
                r.grow(&boxes[i as usize])
            }
        }
        let cost = l.half_area() + r.half_area();
        if best.is_none_or(|(c, _)| cost < c) {
            best = Some((cost, mask));
        }
    }
    let (cost, mask) = best?;
    if NODE_COST * bounds.half_area() + cost >= bounds.half_area() {
        return None;
    }
    let mut sorted = [0u32; LEAF];
    let on_left = |k: usize| mask >> k & 1 == 1;
    let left = (0..n).filter(|&k| on_left(k));
    let right = (0..n).filter(|&k| !on_left(k));
    for (slot, k) in left.chain(right).enumerate() {
        sorted[slot] = idx[k];
    }
    idx.copy_from_slice(&sorted[..n]);
    Some(mask.count_ones() as usize)
}

/// Moves the triangles for which `left` holds to the front; returns how many.
fn split_in_place(idx: &mut [u32], left: impl Fn(u32) -> bool) -> usize {
    let (mut i, mut j) = (0usize, idx.len());
    while i < j {
        if left(idx[i]) {
            i += 1;
        } else {
            j -= 1;
            idx.swap(i, j);
        }
    }
    i
}

/// Splits `idx` at the object median of its widest centroid axis, at a
/// multiple of four so the left side fills its groups.
fn median_split(boxes: &[Bounds], idx: &mut [u32], centres: &Bounds) -> usize {
    let ext = centres.max - centres.min;
    let axis = if ext.x >= ext.y && ext.x >= ext.z {
        0
    } else if ext.y >= ext.z {
        1
    } else {
        2
    };
    let mid = (LEAF * idx.len().div_ceil(2 * LEAF)).clamp(1, idx.len() - 1);
    idx.select_nth_unstable_by(mid, |&a, &b| {
        let (ca, cb) = (boxes[a as usize].centre()[axis], boxes[b as usize].centre()[axis]);
        ca.total_cmp(&cb).then(a.cmp(&b))
    });
    mid
}

/// Appends the subtree over `idx` (which starts at `offset` in the whole
/// order) to chunk `chunk` of `forest`, root first.
fn subtree(boxes: &[Bounds], idx: &mut [u32], offset: u32, depth: u32, forest: &mut Forest, chunk: usize) {
    let out = &mut forest.chunks[chunk];
    let (bounds, centres) = extent(boxes, idx);
    let mid = if idx.len() <= LEAF {
        match small_split(boxes, idx, &bounds) {
            Some(mid) => mid,
            None => {
                out.push(Node { bounds, first: offset, count: idx.len() as u32 });
                return;
            }
        }
    } else {
        let split = if depth < SAH_DEPTH { best_split(boxes, idx, &centres) } else { None };
        match split {
            Some((axis, last)) => {
                let ext = centres.max[axis] - centres.min[axis];
                let (lo, scale) = (centres.min[axis], BINS as f32 / ext);
                split_in_place(idx, |i| bin(boxes[i as usize].centre()[axis], lo, scale) <= last)
            }
            None => median_split(boxes, idx, &centres),
        }
    };
    let at = out.len();
    out.push(Node { bounds, first: 0, count: 0 });
    let (left, right) = idx.split_at_mut(mid);
    let right_offset = offset + mid as u32;
    if left.len() + right.len() > PARALLEL_ABOVE {
        // the children become links to chunks of their own
        let link = Node { bounds: Bounds::EMPTY, first: 0, count: LINK };
        out.extend([link, link]);
        out[at].first = (at + 2) as u32;
        let (mut l, mut r) = (Forest::new(), Forest::new());
        rayon::join(
            || subtree(boxes, left, offset, depth + 1, &mut l, 0),
            || subtree(boxes, right, right_offset, depth + 1, &mut r, 0),
        );
        for (k, sub) in [(at + 1, l), (at + 2, r)] {
            let root = forest.adopt(sub);
            forest.chunks[chunk][k].first = root;
            forest.links.push((chunk, k));
        }
    } else {
        subtree(boxes, left, offset, depth + 1, forest, chunk);
        let next = forest.chunks[chunk].len() as u32;
        forest.chunks[chunk][at].first = next;
        subtree(boxes, right, right_offset, depth + 1, forest, chunk);
    }
}

/// The pre-order tree in obvhs's layout, leaves numbered in pre-order.
fn to_bvh2(forest: &Forest) -> (Bvh2, Vec<(u32, u32)>) {
    let nodes: usize = forest.chunks.iter().map(Vec::len).sum();
    let mut out: Vec<Bvh2Node> = Vec::with_capacity(nodes);
    let mut leaves: Vec<(u32, u32)> = Vec::with_capacity(nodes.div_ceil(2));
    out.push(Bvh2Node::default());
    // ((chunk, index), its slot): the left child is popped first, so leaves
    // come in pre-order
    let mut stack = vec![((0usize, 0usize), 0usize)];
    let mut depth = 0;
    while let Some((at, slot)) = stack.pop() {
        let ((chunk, i), n) = forest.node(at);
        if n.count > 0 {
            out[slot] = Bvh2Node::new(n.bounds.aabb(), 1, leaves.len() as u32);
            leaves.push((n.first, n.count));
        } else {
            let c = out.len();
            out.extend([Bvh2Node::default(); 2]);
            out[slot] = Bvh2Node::new(n.bounds.aabb(), 0, c as u32);
            stack.push(((chunk, n.first as usize), c + 1));
            stack.push(((chunk, i + 1), c));
        }
        depth = depth.max(stack.len());
    }
    let bvh2 = Bvh2 {
        nodes: out,
        primitive_indices: (0..leaves.len() as u32).collect(),
        children_are_ordered_after_parents: true,
        max_depth: (2 * depth).max(obvhs::bvh2::DEFAULT_MAX_STACK_DEPTH),
        ..Default::default()
    };
    (bvh2, leaves)
}

/// Hands memory freed by the build back to the OS. glibc raises its mmap
/// threshold after big frees, and the subtrees' chunks are freed in the
/// arenas of the threads that built them, so without this a big scene kept
/// 224–284 MiB while rendering, by timing alone, and the wide BVH's build
/// ran on top of the partition's leftovers.
pub fn release_free_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim takes no pointers; it only walks glibc's own free
    // lists (and is thread-safe)
    unsafe {
        libc::malloc_trim(0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SampleRng;

    fn random_boxes(n: usize, seed: u64) -> Vec<Bounds> {
        let mut r = SampleRng::from_hash(seed);
        (0..n)
            .map(|_| {
                let p = Vec3::new(r.next_f32(), r.next_f32(), r.next_f32()) * 10.0;
                let q = p + Vec3::new(r.next_f32(), r.next_f32(), r.next_f32()) * 0.3;
                Bounds::of_points(&[p, q])
            })
            .collect()
    }

    /// Every triangle is in exactly one leaf of ≤ 4; every node's box holds
    /// its children's (leaves: their triangles').
    fn check(boxes: &[Bounds], p: &Partition) {
        let mut seen = vec![false; boxes.len()];
        for &(start, count) in &p.leaves {
            assert!((1..=LEAF as u32).contains(&count));
            for &t in &p.order[start as usize..(start + count) as usize] {
                assert!(!std::mem::replace(&mut seen[t as usize], true), "triangle {t} twice");
            }
        }
        assert!(seen.iter().all(|&s| s), "a triangle in no leaf");
        let inside = |outer: &Aabb, inner: &Aabb| outer.min.cmple(inner.min).all() && outer.max.cmpge(inner.max).all();
        for (k, n) in p.bvh2.nodes.iter().enumerate() {
            if n.prim_count == 0 {
                let c = n.first_index as usize;
                assert!(c > k, "children after parents");
                assert!(inside(&n.aabb, &p.bvh2.nodes[c].aabb) && inside(&n.aabb, &p.bvh2.nodes[c + 1].aabb));
            } else {
                let (start, count) = p.leaves[n.first_index as usize];
                for &t in &p.order[start as usize..(start + count) as usize] {
                    assert!(inside(&n.aabb, &boxes[t as usize].aabb()));
                }
            }
        }
    }

    #[test]
    fn leaves_cover_every_triangle_once_and_boxes_nest() {
        for n in [1, 2, 4, 5, 9, 100, 5000] {
            let boxes = random_boxes(n, n as u64);
            check(&boxes, &partition(&boxes).into_partition());
        }
    }

    #[test]
    fn coincident_centroids_still_split_into_groups() {
        // every box the same: no split separates them, the median does
        let boxes = vec![Bounds::of_points(&[Vec3::ZERO, Vec3::ONE]); 37];
        let p = partition(&boxes).into_partition();
        check(&boxes, &p);
        assert_eq!(p.leaves.len(), 10, "37 triangles fill 9 groups of 4 and one of 1");
    }

    #[test]
    fn the_tree_does_not_depend_on_the_thread_count() {
        let boxes = random_boxes(3 * PARALLEL_ABOVE, 7);
        let run = |threads| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| partition(&boxes).into_partition())
        };
        let (a, b) = (run(1), run(3));
        assert_eq!(a.order, b.order);
        assert_eq!(a.leaves, b.leaves);
        let key =
            |p: &Partition| p.bvh2.nodes.iter().map(|n| (n.aabb, n.prim_count, n.first_index)).collect::<Vec<_>>();
        assert_eq!(key(&a), key(&b));
    }

    #[test]
    fn groups_are_mostly_full() {
        // a grid of unit squares (two triangles each): SAH counting SIMD
        // tests should pack nearly every leaf with four
        let mut boxes = Vec::new();
        for y in 0..64 {
            for x in 0..64 {
                let p = Vec3::new(x as f32, y as f32, 0.0);
                boxes.push(Bounds::of_points(&[p, p + Vec3::new(1.0, 1.0, 0.0)]));
                boxes.push(Bounds::of_points(&[p, p + Vec3::new(1.0, 1.0, 0.0)]));
            }
        }
        let p = partition(&boxes).into_partition();
        check(&boxes, &p);
        let fill = boxes.len() as f64 / (p.leaves.len() * LEAF) as f64;
        assert!(fill > 0.9, "groups {:.0} % full", fill * 100.0);
    }
}
