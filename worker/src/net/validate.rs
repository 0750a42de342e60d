//! Validation of everything a worker submits: a result is decoded into a
//! domain value only if every field is one an honest worker of this job
//! could have sent for this work item (DESIGN §6). The coordinator calls
//! [`output_from_wire`] outside its lease table's lock, before a result can
//! be accepted or compared with a duplicate.

use proto as pb;

use crate::job::{Budget, JobSettings, SamplerKind};
use crate::refine::{ContrastParts, NodeSummary};
use crate::sampler::TileResult;
use crate::trace::integrator::{PathStats, HARD_MAX_DEPTH};
use crate::trace::Tally;
use crate::work::{PilotPixel, PilotResult, Work, WorkItem, WorkOutput};

use super::wire::WireError;

fn err<T>(msg: impl Into<String>) -> Result<T, WireError> {
    Err(WireError(msg.into()))
}

/// The largest radiance component (and pilot colour, g or score) accepted.
/// Far above anything physical, and small enough that a mean over any
/// image the CLI allows (< 2^32 pixels) stays finite in f64 and f32.
pub const MAX_VALUE: f64 = 1e30;

/// Path counters, bounded by the work leased: at most twice the pixels'
/// largest counts (a worker that lost its cache traces a pilot again), and
/// per path at most [`HARD_MAX_DEPTH`] closest-hit and shadow rays. A
/// result's BVH tallies are diagnostics (reported, never used to place or
/// weight anything; the pilot's per-pixel BVH tests that the cost options
/// read are its statistics, checked by `pooled::unpack`) and a worker's
/// own: taken as sent, summed saturating.
fn stats_from_wire(
    s: Option<&pb::PathStats>,
    item: &WorkItem,
    job: &JobSettings,
) -> Result<(u64, PathStats), WireError> {
    let s = s.cloned().unwrap_or_default();
    let most_paths = (item.rect.pixels() as u64).saturating_mul(job.max_pixel_count()).saturating_mul(2);
    let most_rays = s.traced.saturating_mul(HARD_MAX_DEPTH as u64);
    if s.traced > most_paths
        || s.closest_rays > most_rays
        || s.shadow_rays > most_rays
        || s.discarded > s.traced
        || s.hits > s.closest_rays
    {
        return err(format!(
            "tile {}: path counters {s:?} exceed what the work allows ({most_paths} paths, {} rays per path)",
            item.tile, HARD_MAX_DEPTH
        ));
    }
    Ok((
        s.traced,
        PathStats {
            closest_rays: s.closest_rays,
            shadow_rays: s.shadow_rays,
            hits: s.hits,
            discarded: s.discarded,
            bvh: Tally { node_tests: s.node_tests, group_tests: s.group_tests },
        },
    ))
}

/// Finite, non-negative and at most [`MAX_VALUE`].
fn in_range(x: f64) -> bool {
    (0.0..=MAX_VALUE).contains(&x)
}

/// Decodes and validates a submitted result for `item` of `job`: the right
/// kind, the right size, finite non-negative values, counts the sampler can
/// produce, and (for the pilot) exactly the tile's pilot pixels.
pub fn output_from_wire(
    r: Option<&pb::submit_request::Result>,
    item: &WorkItem,
    job: &JobSettings,
    pilot_pixels: &[(u32, u32)],
) -> Result<WorkOutput, WireError> {
    match (r, &item.work) {
        (Some(pb::submit_request::Result::TileResult(t)), Work::Uniform | Work::Pass(_)) => {
            tile_from_wire(t, item, job)
        }
        (Some(pb::submit_request::Result::PilotResult(p)), Work::Pilot) => pilot_from_wire(p, item, job, pilot_pixels),
        (None, _) => err("submission carries no result"),
        _ => err(format!("tile {}: result kind does not match the leased work", item.tile)),
    }
}

/// A tile's pixels: the right size, finite non-negative radiance, counts
/// the sampler can produce.
fn tile_from_wire(t: &pb::TileResult, item: &WorkItem, job: &JobSettings) -> Result<WorkOutput, WireError> {
    let rect = item.rect;
    let n = rect.pixels();
    if t.radiance.len() != n * 12 || t.samples.len() != n {
        return err(format!(
            "tile {} is {}x{} = {n} pixels but the result has {} radiance bytes and {} counts",
            item.tile,
            rect.width,
            rect.height,
            t.radiance.len(),
            t.samples.len()
        ));
    }
    let mut radiance = Vec::with_capacity(n);
    for p in t.radiance.chunks_exact(12) {
        let c = [0, 1, 2].map(|i| f32::from_le_bytes([p[4 * i], p[4 * i + 1], p[4 * i + 2], p[4 * i + 3]]));
        if !c.iter().all(|v| in_range(*v as f64)) {
            return err(format!(
                "tile {} has radiance {c:?}: each value must be finite, non-negative and at most {MAX_VALUE:e}",
                item.tile
            ));
        }
        radiance.push(c);
    }
    // the most a pixel can get comes from the job; what lies below it
    // depends on the sampler
    let most = job.max_pixel_count();
    let valid = |s: u32| -> bool {
        let s = s as u64;
        s <= most
            && match (job.sampler, job.budget) {
                (SamplerKind::Uniform, _) => s == most,
                (SamplerKind::Variance, _) => job.variance.round_counts().contains(&(s as u32)),
                (SamplerKind::Adaptive, Budget::Spp(n)) => s >= crate::sampler::allocation::pilot_samples(n) as u64,
                (SamplerKind::EntropyPilot, _) => s >= crate::sampler::adaptive::PILOT_SAMPLES as u64,
                _ => {
                    let lo = job.tree.min_count();
                    s >= lo && (s - lo).is_multiple_of(job.tree.split_cost())
                }
            }
    };
    if let Some(bad) = t.samples.iter().find(|&&s| !valid(s)) {
        return err(format!("tile {} has a sample count {bad} the sampler cannot produce", item.tile));
    }
    let (traced, stats) = stats_from_wire(t.stats.as_ref(), item, job)?;
    Ok(WorkOutput::Tile(TileResult { rect, radiance, samples: t.samples.clone(), traced, stats }))
}

/// A pilot result: exactly the tile's pilot pixels, each well-formed.
fn pilot_from_wire(
    p: &pb::PilotResult,
    item: &WorkItem,
    job: &JobSettings,
    pilot_pixels: &[(u32, u32)],
) -> Result<WorkOutput, WireError> {
    let rect = item.rect;
    let expected = crate::sampler::pilot::tile_pilot_pixels(job, pilot_pixels, rect);
    let pixels = if !p.packed_stats.is_empty() || p.stats_stride != 0 {
        packed_pilot_from_wire(p, item, job, &expected)?
    } else {
        let got: Vec<(u32, u32)> = p.pixels.iter().map(|px| (px.x, px.y)).collect();
        if got != expected {
            return err(format!("tile {} pilot result covers pixels {got:?}, expected {expected:?}", item.tile));
        }
        p.pixels.iter().map(|px| pilot_pixel_from_wire(px, job)).collect::<Result<Vec<_>, _>>()?
    };
    let (traced, stats) = stats_from_wire(p.stats.as_ref(), item, job)?;
    Ok(WorkOutput::Pilot(PilotResult { tile: item.tile, pixels, traced, stats }))
}

/// adaptive's packed pilot: one record of the job's statistics per pilot
/// pixel of the tile, each well-formed, and no per-pixel messages beside.
fn packed_pilot_from_wire(
    p: &pb::PilotResult,
    item: &WorkItem,
    job: &JobSettings,
    expected: &[(u32, u32)],
) -> Result<Vec<PilotPixel>, WireError> {
    if job.sampler != SamplerKind::Adaptive {
        return err(format!(
            "tile {} pilot result has packed statistics, which only the adaptive sampler sends",
            item.tile
        ));
    }
    if !p.pixels.is_empty() {
        return err(format!("tile {} pilot result has packed statistics and pixel records both", item.tile));
    }
    let stride = p.stats_stride as usize;
    if stride == 0 || p.packed_stats.len() != expected.len() * stride * 4 {
        return err(format!(
            "tile {} pilot result has {} bytes of statistics at {stride} values a pixel, expected {} pixels",
            item.tile,
            p.packed_stats.len(),
            expected.len()
        ));
    }
    let k = crate::sampler::allocation::pilot_samples(job.spp());
    let values = p.packed_stats.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]));
    let values: Vec<f32> = values.collect();
    let mut pixels = Vec::with_capacity(expected.len());
    for (&(x, y), stats) in expected.iter().zip(values.chunks_exact(stride)) {
        check_stats(x, y, stats, k, job)?;
        pixels.push(PilotPixel { count: k, stats: stats.to_vec(), ..PilotPixel::empty(x, y) });
    }
    Ok(pixels)
}

/// One pilot pixel: node arrays consistent with the tree's rules, steps in
/// range, finite non-negative values, adaptive's statistics well-formed.
fn pilot_pixel_from_wire(px: &pb::PilotPixel, job: &JobSettings) -> Result<PilotPixel, WireError> {
    let colour: [f64; 3] =
        px.colour.as_slice().try_into().map_err(|_| WireError("pilot colour needs 3 values".into()))?;
    let n = px.parent_plus_one.len();
    let tree = matches!(job.sampler, SamplerKind::Tree(_));
    if px.level.len() != n || px.colour_part.len() != n || px.geometry_part.len() != n || (tree && n == 0) {
        return err(format!("pilot pixel ({}, {}) has ragged node arrays", px.x, px.y));
    }
    if px.step_threshold.len() != px.step_samples.len()
        || px.step_threshold.iter().any(|t| !(*t >= 0.0))
        || px.step_samples.iter().any(|&s| s == 0 || s > job.variance.max_spp as u64)
    {
        return err(format!("pilot pixel ({}, {}) has malformed steps", px.x, px.y));
    }
    let steps: Vec<(f64, u64)> = px.step_threshold.iter().copied().zip(px.step_samples.iter().copied()).collect();
    if !colour.iter().all(|c| in_range(*c)) || !in_range(px.g) || !in_range(px.score) {
        return err(format!(
            "pilot pixel ({}, {}) has colour {colour:?}, g {} or score {} outside [0, {MAX_VALUE:e}]",
            px.x, px.y, px.g, px.score
        ));
    }
    let nodes = nodes_from_wire(px, job)?;
    check_pilot_count(px, job, tree)?;
    Ok(PilotPixel {
        x: px.x,
        y: px.y,
        colour,
        g: px.g,
        count: px.count,
        nodes,
        steps,
        score: px.score,
        stats: px.stats.clone(),
    })
}

/// A pilot pixel's tree nodes: each after its parent, one level below it.
fn nodes_from_wire(px: &pb::PilotPixel, job: &JobSettings) -> Result<Vec<NodeSummary>, WireError> {
    let n = px.parent_plus_one.len();
    let mut nodes = Vec::with_capacity(n);
    for i in 0..n {
        let parent = px.parent_plus_one[i].checked_sub(1);
        let level = px.level[i];
        let parts = ContrastParts { colour: px.colour_part[i], geometry: px.geometry_part[i] };
        let parent_ok = match parent {
            None => i == 0 && level == 0,
            Some(p) => (p as usize) < i && px.level[p as usize] + 1 == level,
        };
        if !parent_ok || level > job.tree.max_level {
            return err(format!("pilot pixel ({}, {}) node {i} has a bad parent or level", px.x, px.y));
        }
        if !in_range(parts.colour) || !in_range(parts.geometry) {
            return err(format!("pilot pixel ({}, {}) node {i} has non-finite contrast", px.x, px.y));
        }
        nodes.push(NodeSummary { parent, level, parts });
    }
    Ok(nodes)
}

/// A pilot pixel's count and statistics: what this job's pilot can produce.
fn check_pilot_count(px: &pb::PilotPixel, job: &JobSettings, tree: bool) -> Result<(), WireError> {
    let n = px.parent_plus_one.len();
    if px.count == 0 || px.count as u64 > job.max_pixel_count() {
        return err(format!(
            "pilot pixel ({}, {}) has count {}, outside [1, {}] for this job",
            px.x,
            px.y,
            px.count,
            job.max_pixel_count()
        ));
    }
    if tree {
        // every split adds 4 nodes and split_cost paths to the root's
        let splits = (n as u64 - 1) / 4;
        let want = job.tree.min_count() + splits * job.tree.split_cost();
        if !(n - 1).is_multiple_of(4) || px.count as u64 != want {
            return err(format!(
                "pilot pixel ({}, {}) has {n} nodes and count {}: a tree of {n} nodes holds {want} paths",
                px.x, px.y, px.count
            ));
        }
    } else if n != 0 {
        return err(format!("pilot pixel ({}, {}) carries tree nodes, but the job's sampler has no trees", px.x, px.y));
    }
    let count_ok = match job.sampler {
        SamplerKind::EntropyPilot => px.count == crate::sampler::adaptive::PILOT_SAMPLES,
        SamplerKind::Variance => job.variance.round_counts().contains(&px.count),
        _ => true, // trees above, adaptive below
    };
    if !count_ok {
        return err(format!(
            "pilot pixel ({}, {}) has count {}, which this sampler's pilot cannot produce",
            px.x, px.y, px.count
        ));
    }
    check_stats(px.x, px.y, &px.stats, px.count, job)
}

/// Pixel (x, y)'s pilot statistics, sent per pixel or packed: every value
/// in range, and for adaptive a record its score can read, from the
/// pilot's count of paths.
fn check_stats(x: u32, y: u32, stats: &[f32], count: u32, job: &JobSettings) -> Result<(), WireError> {
    if stats.iter().any(|&v| !in_range(v as f64)) {
        return err(format!("pilot pixel ({x}, {y}) has statistics outside [0, {MAX_VALUE:e}]"));
    }
    if job.sampler == SamplerKind::Adaptive {
        let score = crate::sampler::pooled::score_of(job);
        let k = crate::sampler::allocation::pilot_samples(job.spp());
        if crate::sampler::pooled::unpack(stats, score, k).is_none() || count != k {
            return err(format!(
                "pilot pixel ({x}, {y}) has malformed statistics ({} values, count {count})",
                stats.len()
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::job::Rect;
    use crate::net::wire::output_to_wire;

    #[test]
    fn tile_results_are_validated() {
        let job = JobSettings {
            width: 4,
            height: 4,
            sampler: SamplerKind::Uniform,
            budget: Budget::Spp(4),
            ..Default::default()
        };
        let item = WorkItem { tile: 0, rect: Rect { x0: 0, y0: 0, width: 2, height: 2 }, work: Work::Uniform };
        let good = WorkOutput::Tile(TileResult {
            rect: item.rect,
            radiance: vec![[0.5; 3]; 4],
            samples: vec![4; 4],
            traced: 16,
            stats: PathStats::default(),
        });
        let wire = output_to_wire(&good);
        assert_eq!(output_from_wire(Some(&wire), &item, &job, &[]).unwrap(), good);
        let mutate = |f: &dyn Fn(&mut pb::TileResult)| {
            let mut w = wire.clone();
            if let pb::submit_request::Result::TileResult(t) = &mut w {
                f(t);
            }
            output_from_wire(Some(&w), &item, &job, &[]).unwrap_err().0
        };
        assert!(mutate(&|t| t.samples.pop().map(|_| ()).unwrap_or(())).contains("pixels"));
        assert!(mutate(&|t| t.radiance[0..4].copy_from_slice(&f32::NAN.to_le_bytes())).contains("must be finite"));
        assert!(mutate(&|t| t.samples[0] = 5).contains("sample count 5"));
        assert!(output_from_wire(None, &item, &job, &[]).is_err());
    }
}
