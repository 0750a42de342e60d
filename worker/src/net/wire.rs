//! Conversions between the wire types of `proto` and the renderer's own.
//! Everything that arrives from the network is validated here, once, so the
//! rest of the code sees only well-formed domain values.

use proto as pb;

use crate::job::{Budget, JobSettings, Rect, SamplerKind};
use crate::refine::{ContrastParts, ImageMeans, NodeSummary, TreeParams};
use crate::sampler::PassParams;
use crate::sampler::TileResult;
use crate::trace::integrator::PathStats;
use crate::work::{PilotPixel, PilotResult, Work, WorkItem, WorkOutput};

/// A message that does not describe a valid value; the text says why.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("{0}")]
pub struct WireError(pub String);

fn err<T>(msg: impl Into<String>) -> Result<T, WireError> {
    Err(WireError(msg.into()))
}

pub fn job_to_wire(job: &JobSettings, job_id: &str, camera: Option<&str>) -> pb::JobSpec {
    pb::JobSpec {
        job_id: job_id.to_string(),
        camera: camera.unwrap_or("").to_string(),
        width: job.width,
        height: job.height,
        seed: job.seed,
        max_depth: job.max_depth,
        background: job.background.to_vec(),
        sampler: job.sampler.name().to_string(),
        spp: job.spp(),
        node_samples: job.tree.node_samples,
        max_level: job.tree.max_level,
        alpha: job.tree.alpha,
        unbiased: job.tree.unbiased,
        variance_min_spp: job.variance.min_spp,
        variance_max_spp: job.variance.max_spp,
        score: job.score.name().to_string(),
        sequence: job.sequence.name().to_string(),
    }
}

/// The job a worker renders. The budget of a tree sampler is the
/// coordinator's business; workers only see the δ of each pass.
pub fn job_from_wire(spec: &pb::JobSpec) -> Result<JobSettings, WireError> {
    let sampler = SamplerKind::parse(&spec.sampler).map_err(WireError)?;
    let background: [f32; 3] =
        spec.background.as_slice().try_into().map_err(|_| WireError("background must have 3 values".into()))?;
    let criterion = match sampler {
        SamplerKind::Tree(c) => c,
        _ => crate::refine::Criterion::Entropy,
    };
    // the trees' and variance's δ/τ come with each pass; the others need N
    let budget = match sampler {
        SamplerKind::Uniform | SamplerKind::EntropyPilot | SamplerKind::Adaptive => Budget::Spp(spec.spp),
        SamplerKind::Tree(_) | SamplerKind::Variance => Budget::Threshold(0.0),
    };
    let job = JobSettings {
        width: spec.width,
        height: spec.height,
        seed: spec.seed,
        max_depth: spec.max_depth,
        background,
        sampler,
        budget,
        tree: TreeParams {
            node_samples: spec.node_samples,
            max_level: spec.max_level,
            alpha: spec.alpha,
            criterion,
            unbiased: spec.unbiased,
        },
        variance: crate::sampler::variance::VarianceParams {
            min_spp: spec.variance_min_spp,
            max_spp: spec.variance_max_spp,
        },
        score: crate::sampler::adaptive::ScoreKind::parse(if spec.score.is_empty() { "entropy" } else { &spec.score })
            .map_err(WireError)?,
        sequence: crate::dimensions::Sequence::parse(&spec.sequence).map_err(WireError)?,
    };
    job.validate().map_err(WireError)?;
    Ok(job)
}

fn rect_to_wire(r: Rect) -> pb::Rect {
    pb::Rect { x0: r.x0, y0: r.y0, width: r.width, height: r.height }
}

fn rect_from_wire(r: Option<&pb::Rect>, job: &JobSettings) -> Result<Rect, WireError> {
    let Some(r) = r else { return err("lease has no rectangle") };
    let ok = r.width > 0
        && r.height > 0
        && r.x0.checked_add(r.width).is_some_and(|x| x <= job.width)
        && r.y0.checked_add(r.height).is_some_and(|y| y <= job.height);
    if !ok {
        return err(format!("rectangle {r:?} lies outside the {}x{} image", job.width, job.height));
    }
    Ok(Rect { x0: r.x0, y0: r.y0, width: r.width, height: r.height })
}

pub fn lease_to_wire(attempt: u64, item: &WorkItem, expires_in_ms: u64) -> pb::Lease {
    let work = match &item.work {
        Work::Uniform => pb::lease::Work::Uniform(true),
        Work::Pilot => pb::lease::Work::Pilot(true),
        Work::Pass(pass) => {
            let means = pass.means();
            let (extra, beta) = match pass {
                PassParams::Allocated { extra, beta, .. } => (extra.to_vec(), *beta),
                _ => (Vec::new(), 0.0),
            };
            pb::lease::Work::Pass(pb::Pass {
                delta: pass.value(),
                mean_luminance: means.luminance,
                mean_g: means.g,
                extra,
                beta,
            })
        }
    };
    pb::Lease { attempt, tile: item.tile, rect: Some(rect_to_wire(item.rect)), work: Some(work), expires_in_ms }
}

pub fn lease_from_wire(l: &pb::Lease, job: &JobSettings) -> Result<WorkItem, WireError> {
    let rect = rect_from_wire(l.rect.as_ref(), job)?;
    let work = match &l.work {
        Some(pb::lease::Work::Uniform(_)) => Work::Uniform,
        Some(pb::lease::Work::Pilot(_)) => Work::Pilot,
        Some(pb::lease::Work::Pass(p)) => {
            if !(p.delta >= 0.0) || !p.mean_luminance.is_finite() || !p.mean_g.is_finite() {
                return err(format!("pass parameters {p:?} are not finite and non-negative"));
            }
            let means = ImageMeans { luminance: p.mean_luminance, g: p.mean_g };
            if job.sampler == SamplerKind::Adaptive {
                let cap = crate::sampler::allocation::cap(job.spp());
                if p.extra.len() != rect.pixels()
                    || p.extra.iter().any(|&e| e > cap)
                    || !(p.beta >= 0.0 && p.beta <= 1.0)
                {
                    return err(format!(
                        "an adaptive pass for {} pixels carries {} counts (each at most {cap}) and β {}",
                        rect.pixels(),
                        p.extra.len(),
                        p.beta
                    ));
                }
                let extra = std::sync::Arc::new(p.extra.clone());
                return Ok(WorkItem {
                    tile: l.tile,
                    rect,
                    work: Work::Pass(PassParams::Allocated { lambda: p.delta, beta: p.beta, extra }),
                });
            }
            match job.sampler.pass(p.delta, means) {
                Some(pass) => Work::Pass(pass),
                None => return err(format!("a pass was leased for a {} job, which has none", job.sampler.name())),
            }
        }
        None => return err("lease carries no work"),
    };
    Ok(WorkItem { tile: l.tile, rect, work })
}

fn stats_to_wire(traced: u64, s: &PathStats) -> pb::PathStats {
    pb::PathStats { traced, closest_rays: s.closest_rays, shadow_rays: s.shadow_rays, discarded: s.discarded }
}

fn stats_from_wire(s: Option<&pb::PathStats>) -> (u64, PathStats) {
    let s = s.cloned().unwrap_or_default();
    (s.traced, PathStats { closest_rays: s.closest_rays, shadow_rays: s.shadow_rays, discarded: s.discarded })
}

pub fn output_to_wire(o: &WorkOutput) -> pb::submit_request::Result {
    match o {
        WorkOutput::Tile(t) => {
            let mut radiance = Vec::with_capacity(t.radiance.len() * 12);
            for p in &t.radiance {
                for c in p {
                    radiance.extend_from_slice(&c.to_le_bytes());
                }
            }
            pb::submit_request::Result::TileResult(pb::TileResult {
                radiance,
                samples: t.samples.clone(),
                stats: Some(stats_to_wire(t.traced, &t.stats)),
            })
        }
        WorkOutput::Pilot(p) => pb::submit_request::Result::PilotResult(pb::PilotResult {
            pixels: p
                .pixels
                .iter()
                .map(|px| pb::PilotPixel {
                    x: px.x,
                    y: px.y,
                    colour: px.colour.to_vec(),
                    g: px.g,
                    count: px.count,
                    parent_plus_one: px.nodes.iter().map(|n| n.parent.map_or(0, |p| p + 1)).collect(),
                    level: px.nodes.iter().map(|n| n.level).collect(),
                    colour_part: px.nodes.iter().map(|n| n.parts.colour).collect(),
                    geometry_part: px.nodes.iter().map(|n| n.parts.geometry).collect(),
                    step_threshold: px.steps.iter().map(|s| s.0).collect(),
                    step_samples: px.steps.iter().map(|s| s.1).collect(),
                    score: px.score,
                    stats: px.stats.clone(),
                })
                .collect(),
            stats: Some(stats_to_wire(p.traced, &p.stats)),
        }),
    }
}

fn finite_non_negative(x: f64) -> bool {
    x.is_finite() && x >= 0.0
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
        if !c.iter().all(|v| finite_non_negative(*v as f64)) {
            return err(format!("tile {} has non-finite or negative radiance {c:?}", item.tile));
        }
        radiance.push(c);
    }
    let valid = |s: u32| -> bool {
        let s = s as u64;
        match (job.sampler, job.budget) {
            (SamplerKind::Uniform, Budget::Spp(n)) => s == n as u64,
            (SamplerKind::Variance, _) => job.variance.round_counts().contains(&(s as u32)),
            (SamplerKind::Adaptive, Budget::Spp(n)) => {
                let k = crate::sampler::allocation::pilot_samples(n) as u64;
                s >= k && s <= k + crate::sampler::allocation::cap(n) as u64
            }
            (SamplerKind::EntropyPilot, Budget::Spp(n)) => {
                let k = crate::sampler::adaptive::PILOT_SAMPLES as u64;
                s >= k && s as f64 <= k as f64 + crate::sampler::adaptive::cap(n) + 1.0
            }
            _ => {
                let (lo, hi) = (job.tree.min_count(), job.tree.max_count());
                s >= lo && s <= hi && (s - lo).is_multiple_of(job.tree.split_cost())
            }
        }
    };
    if let Some(bad) = t.samples.iter().find(|&&s| !valid(s)) {
        return err(format!("tile {} has a sample count {bad} the sampler cannot produce", item.tile));
    }
    let (traced, stats) = stats_from_wire(t.stats.as_ref());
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
    let got: Vec<(u32, u32)> = p.pixels.iter().map(|px| (px.x, px.y)).collect();
    if got != expected {
        return err(format!("tile {} pilot result covers pixels {got:?}, expected {expected:?}", item.tile));
    }
    let mut pixels = Vec::with_capacity(p.pixels.len());
    for px in &p.pixels {
        pixels.push(pilot_pixel_from_wire(px, job)?);
    }
    let (traced, stats) = stats_from_wire(p.stats.as_ref());
    Ok(WorkOutput::Pilot(PilotResult { tile: item.tile, pixels, traced, stats }))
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
    if !colour.iter().all(|c| finite_non_negative(*c)) || !finite_non_negative(px.g) || !finite_non_negative(px.score) {
        return err(format!("pilot pixel ({}, {}) has non-finite values", px.x, px.y));
    }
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
        if !finite_non_negative(parts.colour) || !finite_non_negative(parts.geometry) {
            return err(format!("pilot pixel ({}, {}) node {i} has non-finite contrast", px.x, px.y));
        }
        nodes.push(NodeSummary { parent, level, parts });
    }
    if job.sampler == SamplerKind::Adaptive {
        let score = crate::sampler::pooled::score_of(job);
        let k = crate::sampler::allocation::pilot_samples(job.spp());
        if crate::sampler::pooled::unpack(&px.stats, score).is_none() || px.count != k {
            return err(format!(
                "pilot pixel ({}, {}) has malformed statistics ({} values, count {})",
                px.x,
                px.y,
                px.stats.len(),
                px.count
            ));
        }
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_sampler_round_trips() {
        for s in ["uniform", "entropy", "binary-entropy", "classic", "variance", "entropy-pilot", "adaptive"] {
            let sampler = SamplerKind::parse(s).unwrap();
            let budget =
                if sampler.is_adaptive() && !matches!(sampler, SamplerKind::EntropyPilot | SamplerKind::Adaptive) {
                    Budget::Threshold(0.0)
                } else {
                    Budget::Spp(64)
                };
            let job = JobSettings { sampler, budget, ..Default::default() };
            let back = job_from_wire(&job_to_wire(&job, "j", None)).unwrap();
            assert_eq!(back.tree_params(), job.tree_params(), "{s}");
            assert_eq!((back.sampler, back.budget), (job.sampler, job.budget), "{s}");
        }
    }

    #[test]
    fn job_round_trip() {
        let job = JobSettings {
            sampler: SamplerKind::Uniform,
            budget: Budget::Spp(9),
            background: [0.1, 0.2, 0.3],
            ..Default::default()
        };
        assert_eq!(job_from_wire(&job_to_wire(&job, "j", None)).unwrap(), job);
        let mut bad = job_to_wire(&job, "j", None);
        bad.width = 0;
        assert!(job_from_wire(&bad).unwrap_err().0.contains("--width"));
    }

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
        assert!(mutate(&|t| t.radiance[0..4].copy_from_slice(&f32::NAN.to_le_bytes())).contains("non-finite"));
        assert!(mutate(&|t| t.samples[0] = 5).contains("sample count 5"));
        assert!(output_from_wire(None, &item, &job, &[]).is_err());
    }
}
