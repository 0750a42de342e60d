//! The per-pixel refinement quadtree (DESIGN §3.1, §3.6).
//!
//! A node is a square of its pixel; level n has side 2⁻ⁿ. Each node holds
//! ns = k² samples, one per cell of a k×k grid over the node (k even). A
//! child keeps the ns/4 parent samples inside it and traces new samples only
//! in its empty cells, so every sample belongs to exactly one leaf and a split
//! costs 3·ns new paths. Sample keys are (seed, pixel, node id, cell), with
//! the node id a 4-ary heap index, so a tree refined at δ₁ extends to any
//! δ₂ < δ₁ by splitting more nodes, with the same samples it would have had.
//!
//! The tree is a cache: evaluating it at a threshold traces only the nodes it
//! has not built yet, and evaluating at a higher threshold traces nothing.

use crate::refine::contrast::{ContrastParts, ImageMeans};
use crate::refine::criteria::{colour_defect, geometry_defect, Criterion};
use crate::trace::integrator::PathSample;

/// The highest supported `max_level`: a pixel then holds at most 4⁸·ns
/// samples, which keeps counts exact in the f32 `samples` channel.
pub const MAX_LEVEL_CAP: u32 = 8;

/// The tree samplers' parameters (defaults from the paper).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TreeParams {
    /// ns, samples per node: k² with k even (4, 16, 36, …).
    pub node_samples: u32,
    /// L, the deepest level a node may reach (the root is level 0).
    pub max_level: u32,
    /// α, the weight of colour against geometry in the contrast.
    pub alpha: f64,
    pub criterion: Criterion,
    /// Decide splits with one set of samples and estimate colours with an
    /// independent set (keyed apart), removing the selection bias of the
    /// paper's method at twice the paths per node.
    pub unbiased: bool,
}

impl Default for TreeParams {
    fn default() -> Self {
        Self { node_samples: 4, max_level: 4, alpha: 0.9, criterion: Criterion::Entropy, unbiased: false }
    }
}

impl TreeParams {
    /// k, the side of the node's stratification grid.
    pub fn k(&self) -> u32 {
        (self.node_samples as f64).sqrt().round() as u32
    }

    /// Checks ns is an even square, L ≤ cap, α ∈ [0, 1].
    pub fn validate(&self) -> Result<(), String> {
        let k = self.k();
        if k * k != self.node_samples || !k.is_multiple_of(2) || k == 0 {
            return Err(format!(
                "--node-samples {} must be the square of an even number (4, 16, 36, 64, …)",
                self.node_samples
            ));
        }
        if self.max_level > MAX_LEVEL_CAP {
            return Err(format!("--max-level {} is above the supported maximum {MAX_LEVEL_CAP}", self.max_level));
        }
        if !(0.0..=1.0).contains(&self.alpha) {
            return Err(format!("--alpha {} must lie in [0, 1]", self.alpha));
        }
        Ok(())
    }

    /// Paths per stored sample: 2 for the unbiased variant (a decision
    /// sample and an independent colour sample), else 1.
    pub fn paths_per_sample(&self) -> u32 {
        1 + self.unbiased as u32
    }

    /// The smallest count a pixel can have: ns (×2 unbiased).
    pub fn min_count(&self) -> u64 {
        self.node_samples as u64 * self.paths_per_sample() as u64
    }

    /// The largest count a pixel can reach: 4^(L+1)·ns/4 (×2 unbiased).
    pub fn max_count(&self) -> u64 {
        4u64.pow(self.max_level) * self.min_count()
    }

    /// A split adds 3·ns paths (×2 unbiased).
    pub fn split_cost(&self) -> u64 {
        3 * self.min_count()
    }
}

/// One sample as a node holds it: the path's result and where in the node's
/// grid it lies (cell (i, j), offset (u, v) ∈ [0,1)² inside the cell).
#[derive(Clone, Copy, Debug)]
struct Held {
    sample: PathSample,
    i: u16,
    j: u16,
    u: f32,
    v: f32,
}

#[derive(Clone, Debug)]
struct Node {
    id: u64,
    level: u32,
    /// Origin in units of the node's own side: the node covers
    /// [ix·2⁻ⁿ, (ix+1)·2⁻ⁿ) × [iy·2⁻ⁿ, (iy+1)·2⁻ⁿ) of the pixel.
    ix: u32,
    iy: u32,
    /// The samples that decide whether the node splits.
    samples: Vec<Held>,
    /// The unbiased variant's independent set that estimates the colour
    /// (empty otherwise).
    colour: Vec<Held>,
    parts: ContrastParts,
    /// Index of the first of four consecutive children, 0 if none yet.
    children: u32,
}

/// A node as the pilot reports it (see [`PixelTree::summary`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NodeSummary {
    pub parent: Option<u32>,
    pub level: u32,
    pub parts: ContrastParts,
}

/// For every summarised node, the largest δ below which it is split: min C
/// over the node and its ancestors (nodes at level L never split; nodes with
/// C = 0 never split). Appends the positive ones to `out`. With a tree built
/// under [`SplitRule::Full`], the pixel's count at δ is
/// ns + 3·ns·#{thresholds > δ}.
pub fn split_thresholds(nodes: &[NodeSummary], params: &TreeParams, means: &ImageMeans, out: &mut Vec<f64>) {
    let mut t = vec![0.0f64; nodes.len()];
    for (i, n) in nodes.iter().enumerate() {
        let above = n.parent.map(|p| t[p as usize]).unwrap_or(f64::INFINITY);
        t[i] = if n.level >= params.max_level { 0.0 } else { above.min(n.parts.contrast(means)) };
        if t[i] > 0.0 {
            out.push(t[i]);
        }
    }
}

/// Whether a node splits.
#[derive(Clone, Copy, Debug)]
pub enum SplitRule {
    /// Split every node that could split at some δ ≥ 0 (the pilot).
    Full,
    /// Split while C > δ.
    Threshold { delta: f64, means: ImageMeans },
}

/// What a tree evaluates to: the pixel's colour and geometric factor (means
/// over leaves weighted by area) and its sample count.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PixelValue {
    pub colour: [f64; 3],
    pub g: f64,
    pub count: u32,
}

/// Where a new sample goes and what it is called: the node id and cell
/// index of its key, and its position in the pixel, in [0,1)².
pub struct SampleRequest {
    pub node: u64,
    pub cell: u32,
    pub x: f64,
    pub y: f64,
}

/// The per-pixel quadtree.
#[derive(Clone, Debug)]
pub struct PixelTree {
    nodes: Vec<Node>,
    /// Paths this tree has traced (its cost so far).
    traced: u64,
}

impl PixelTree {
    /// Builds the root: ns samples, one per cell. `jitter(node, cell)` gives
    /// the sample's offset in its cell, `trace` the path for a request.
    pub fn new<J, T>(params: &TreeParams, jitter: &mut J, trace: &mut T) -> Self
    where
        J: FnMut(u64, u32) -> (f32, f32),
        T: FnMut(&SampleRequest) -> PathSample,
    {
        let empty = vec![None; params.node_samples as usize];
        let samples = fill(params, 0, 0, 0, 0, 0, empty.clone(), jitter, trace);
        let colour =
            if params.unbiased { fill(params, 0, 0, 0, 0, COLOUR_SET, empty, jitter, trace) } else { Vec::new() };
        let parts = node_parts(params, &samples, 0);
        let root = Node { id: 0, level: 0, ix: 0, iy: 0, samples, colour, parts, children: 0 };
        Self { nodes: vec![root], traced: params.min_count() }
    }

    /// Paths traced so far.
    pub fn traced(&self) -> u64 {
        self.traced
    }

    /// Evaluates the tree under `rule`, building (tracing) missing nodes.
    pub fn evaluate<J, T>(&mut self, params: &TreeParams, rule: SplitRule, jitter: &mut J, trace: &mut T) -> PixelValue
    where
        J: FnMut(u64, u32) -> (f32, f32),
        T: FnMut(&SampleRequest) -> PathSample,
    {
        self.eval_node(0, params, rule, jitter, trace)
    }

    fn splits(&self, idx: usize, params: &TreeParams, rule: SplitRule) -> bool {
        let n = &self.nodes[idx];
        n.level < params.max_level
            && match rule {
                SplitRule::Full => n.parts.is_positive(),
                SplitRule::Threshold { delta, means } => n.parts.contrast(&means) > delta,
            }
    }

    fn eval_node<J, T>(
        &mut self,
        idx: usize,
        params: &TreeParams,
        rule: SplitRule,
        jitter: &mut J,
        trace: &mut T,
    ) -> PixelValue
    where
        J: FnMut(u64, u32) -> (f32, f32),
        T: FnMut(&SampleRequest) -> PathSample,
    {
        if !self.splits(idx, params, rule) {
            let n = &self.nodes[idx];
            return leaf_value(&n.samples, &n.colour);
        }
        if self.nodes[idx].children == 0 {
            self.build_children(idx, params, jitter, trace);
        }
        let first = self.nodes[idx].children as usize;
        let mut colour = [0.0f64; 3];
        let mut g = 0.0;
        let mut count = 0;
        // children are summed in a fixed order, so the value never depends
        // on the order in which they were built
        for c in 0..4 {
            let v = self.eval_node(first + c, params, rule, jitter, trace);
            for (acc, x) in colour.iter_mut().zip(v.colour) {
                *acc += x;
            }
            g += v.g;
            count += v.count;
        }
        PixelValue { colour: colour.map(|x| x * 0.25), g: g * 0.25, count }
    }

    fn build_children<J, T>(&mut self, idx: usize, params: &TreeParams, jitter: &mut J, trace: &mut T)
    where
        J: FnMut(u64, u32) -> (f32, f32),
        T: FnMut(&SampleRequest) -> PathSample,
    {
        let (id, level, ix, iy) = {
            let n = &self.nodes[idx];
            (n.id, n.level, n.ix, n.iy)
        };
        let first = self.nodes.len() as u32;
        for c in 0..4u32 {
            let (cx, cy) = (c & 1, c >> 1);
            let child_id = 4 * id + 1 + c as u64;
            let (cix, ciy) = (2 * ix + cx, 2 * iy + cy);
            let inherited = inherit(params, &self.nodes[idx].samples, cx, cy);
            self.traced += inherited.iter().filter(|h| h.is_none()).count() as u64;
            let samples = fill(params, child_id, level + 1, cix, ciy, 0, inherited, jitter, trace);
            let colour = if params.unbiased {
                let inherited = inherit(params, &self.nodes[idx].colour, cx, cy);
                self.traced += inherited.iter().filter(|h| h.is_none()).count() as u64;
                fill(params, child_id, level + 1, cix, ciy, COLOUR_SET, inherited, jitter, trace)
            } else {
                Vec::new()
            };
            let parts = node_parts(params, &samples, level + 1);
            self.nodes.push(Node {
                id: child_id,
                level: level + 1,
                ix: cix,
                iy: ciy,
                samples,
                colour,
                parts,
                children: 0,
            });
        }
        self.nodes[idx].children = first;
    }

    /// Every node's parent (None for the root), level and contrast parts, in
    /// build order (parents first): enough to compute split thresholds once
    /// the image means are known, away from the samples.
    pub fn summary(&self) -> Vec<NodeSummary> {
        let mut parent = vec![None; self.nodes.len()];
        for (i, n) in self.nodes.iter().enumerate() {
            if n.children != 0 {
                for c in 0..4 {
                    parent[n.children as usize + c] = Some(i as u32);
                }
            }
        }
        self.nodes
            .iter()
            .zip(parent)
            .map(|(n, parent)| NodeSummary { parent, level: n.level, parts: n.parts })
            .collect()
    }
}

/// Cell-index bit that keys the unbiased variant's colour set apart from
/// the decision set.
const COLOUR_SET: u32 = 1 << 31;

/// The parent samples that fall into child (cx, cy), placed in the child's
/// cells: a parent cell (i, j) covers child cells (2i′, 2j′)…(2i′+1, 2j′+1)
/// and its sample lands in one of them, with its offset rescaled exactly.
fn inherit(params: &TreeParams, parent: &[Held], cx: u32, cy: u32) -> Vec<Option<Held>> {
    let k = params.k();
    let half = k / 2;
    let mut cells: Vec<Option<Held>> = vec![None; (k * k) as usize];
    for h in parent {
        let (i, j) = (h.i as u32, h.j as u32);
        if (i >= half) as u32 != cx || (j >= half) as u32 != cy {
            continue;
        }
        let (bu, bv) = ((h.u >= 0.5) as u32, (h.v >= 0.5) as u32);
        let ci = 2 * (i - cx * half) + bu;
        let cj = 2 * (j - cy * half) + bv;
        cells[(cj * k + ci) as usize] = Some(Held {
            sample: h.sample,
            i: ci as u16,
            j: cj as u16,
            u: 2.0 * h.u - bu as f32,
            v: 2.0 * h.v - bv as f32,
        });
    }
    cells
}

/// Traces a new sample in every empty cell of a node at `level` with origin
/// (ix, iy) (in units of its side); `set` is 0 or [`COLOUR_SET`].
#[allow(clippy::too_many_arguments)]
fn fill<J, T>(
    params: &TreeParams,
    node: u64,
    level: u32,
    ix: u32,
    iy: u32,
    set: u32,
    cells: Vec<Option<Held>>,
    jitter: &mut J,
    trace: &mut T,
) -> Vec<Held>
where
    J: FnMut(u64, u32) -> (f32, f32),
    T: FnMut(&SampleRequest) -> PathSample,
{
    let k = params.k();
    let side = 0.5f64.powi(level as i32);
    cells
        .into_iter()
        .enumerate()
        .map(|(cell, held)| {
            held.unwrap_or_else(|| {
                let (i, j) = (cell as u32 % k, cell as u32 / k);
                let key = set | cell as u32;
                let (u, v) = jitter(node, key);
                let x = (ix as f64 + (i as f64 + u as f64) / k as f64) * side;
                let y = (iy as f64 + (j as f64 + v as f64) / k as f64) * side;
                let sample = trace(&SampleRequest { node, cell: key, x, y });
                Held { sample, i: i as u16, j: j as u16, u, v }
            })
        })
        .collect()
}

fn node_parts(params: &TreeParams, samples: &[Held], level: u32) -> ContrastParts {
    // a few small vectors per node: negligible next to the 3·ns paths a split traces
    let channel = |f: &dyn Fn(&Held) -> f32| samples.iter().map(f).collect::<Vec<f32>>();
    let rgb = [0, 1, 2].map(|i| channel(&|h| h.sample.radiance[i]));
    let geo = channel(&|h| h.sample.g);
    let depth = channel(&|h| h.sample.depth);
    let mean = |xs: &[f32]| xs.iter().map(|&x| x as f64).sum::<f64>() / xs.len() as f64;
    let c = params.criterion;
    let h = [0, 1, 2].map(|i| colour_defect(c, &rgb[i]));
    let m = [0, 1, 2].map(|i| mean(&rgb[i]));
    ContrastParts::new(h, m, geometry_defect(c, &geo, &depth), mean(&geo), level, params.alpha)
}

/// A leaf's value: the mean of its samples, or of its independent colour
/// set when there is one; the count includes both sets.
fn leaf_value(samples: &[Held], colour_set: &[Held]) -> PixelValue {
    let estimate = if colour_set.is_empty() { samples } else { colour_set };
    let mut colour = [0.0f64; 3];
    let mut g = 0.0;
    for h in estimate {
        for (acc, x) in colour.iter_mut().zip(h.sample.radiance) {
            *acc += x as f64;
        }
        g += h.sample.g as f64;
    }
    let inv = 1.0 / estimate.len() as f64;
    PixelValue { colour: colour.map(|x| x * inv), g: g * inv, count: (samples.len() + colour_set.len()) as u32 }
}
