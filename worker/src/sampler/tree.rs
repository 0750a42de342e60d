//! The paper's samplers (`entropy`, `binary-entropy`, `classic`): one
//! quadtree per pixel, refined while a node's contrast exceeds δ. The tree
//! itself and its criteria live in [`crate::refine`]; this file binds it to
//! the path tracer: a node's sample is the path keyed (seed, pixel, node,
//! cell) through the point the tree asks for.

use super::{jitter, trace_key};
use crate::job::JobSettings;
use crate::refine::{PixelTree, PixelValue, SampleRequest, SplitRule};
use crate::rng::SampleKey;
use crate::trace::{PathStats, World};

/// Builds (or extends) one pixel's tree under `rule` and evaluates it.
pub fn tree_pixel(
    world: &World,
    job: &JobSettings,
    tree: &mut Option<PixelTree>,
    x: u32,
    y: u32,
    rule: SplitRule,
    stats: &mut PathStats,
) -> PixelValue {
    let key = |node, cell| SampleKey { seed: job.seed, x, y, node, stratum: cell };
    let mut jit = |node, cell| jitter(&key(node, cell));
    let mut trace = |r: &SampleRequest| trace_key(world, job, &key(r.node, r.cell), r.x, r.y, stats);
    let params = &job.tree_params();
    let t = tree.get_or_insert_with(|| PixelTree::new(params, &mut jit, &mut trace));
    t.evaluate(params, rule, &mut jit, &mut trace)
}
