//! Conversions between the wire types of `proto` and the renderer's own.
//! Everything that arrives from the network is validated here, once, so the
//! rest of the code sees only well-formed domain values.

use proto as pb;

use crate::job::{Budget, JobSettings, Rect, SamplerKind};
use crate::refine::{ImageMeans, TreeParams};
use crate::sampler::PassParams;
use crate::trace::integrator::PathStats;
use crate::work::{Work, WorkItem, WorkOutput};

pub use super::validate::output_from_wire;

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
        path_cost: job.path_cost.name().to_string(),
        rounding: job.rounding.name().to_string(),
        instances: job.instances.name().to_string(),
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
        path_cost: crate::sampler::allocation::PathCost::parse(if spec.path_cost.is_empty() {
            "equal"
        } else {
            &spec.path_cost
        })
        .map_err(WireError)?,
        // empty: a coordinator from before the field, which rounded to paths
        rounding: crate::sampler::allocation::Rounding::parse(if spec.rounding.is_empty() {
            "paths"
        } else {
            &spec.rounding
        })
        .map_err(WireError)?,
        instances: crate::scene::Instancing::parse(if spec.instances.is_empty() { "auto" } else { &spec.instances })
            .map_err(WireError)?,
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

/// An upper bound on the encoded size of the largest message a tile of
/// `tile_size` pixels a side produces under `job`: its tile result, its
/// pilot result (every node of a fully refined tree, adaptive's statistics),
/// or an adaptive pass lease with its per-pixel counts. Checked against
/// [`proto::MAX_MESSAGE_BYTES`] before any work is leased.
pub fn largest_message(job: &JobSettings, tile_size: u32) -> u64 {
    let side = |n: u32| tile_size.min(n) as u64;
    let pixels = side(job.width) * side(job.height);
    let tile = 64 + pixels * (12 + 5 + 2);
    let pilot_pixels = match job.sampler {
        SamplerKind::EntropyPilot | SamplerKind::Adaptive => pixels,
        SamplerKind::Tree(_) | SamplerKind::Variance => {
            let s = crate::sampler::pilot::pilot_stride(job.width, job.height) as u64;
            let per_axis = |n: u32| (side(n).div_ceil(s) + 1).min(side(n));
            per_axis(job.width) * per_axis(job.height)
        }
        SamplerKind::Uniform => 0,
    };
    let nodes = match job.sampler {
        SamplerKind::Tree(_) => (4u64.pow(job.tree.max_level + 1) - 1) / 3,
        _ => 0,
    };
    let steps = job.variance.round_counts().len() as u64;
    // x, y, colour, g, count, score and framing; 21 statistics; per node a
    // parent, a level and two doubles; per step a double and a count
    let per_pilot_pixel = 80 + 21 * 4 + nodes * (5 + 2 + 9 + 9) + steps * (9 + 10);
    let pilot = 64 + pilot_pixels * per_pilot_pixel;
    let lease = 128 + pixels * 5;
    tile.max(pilot).max(lease)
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
    pb::Lease {
        attempt,
        tile: item.tile,
        rect: Some(rect_to_wire(item.rect)),
        work: Some(work),
        expires_in_ms,
        job_id: String::new(),
    }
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
    pb::PathStats {
        traced,
        closest_rays: s.closest_rays,
        shadow_rays: s.shadow_rays,
        discarded: s.discarded,
        hits: s.hits,
        node_tests: s.bvh.node_tests,
        group_tests: s.bvh.group_tests,
    }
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
        WorkOutput::Pilot(p) if packs(&p.pixels) => {
            let stride = p.pixels[0].stats.len();
            let mut packed = Vec::with_capacity(p.pixels.len() * stride * 4);
            for px in &p.pixels {
                px.stats.iter().for_each(|v| packed.extend_from_slice(&v.to_le_bytes()));
            }
            pb::submit_request::Result::PilotResult(pb::PilotResult {
                pixels: Vec::new(),
                stats: Some(stats_to_wire(p.traced, &p.stats)),
                packed_stats: packed,
                stats_stride: stride as u32,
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
            ..Default::default()
        }),
    }
}

/// Whether a pilot's pixels go packed: adaptive's, which carry statistics
/// of one length and nothing the packed form drops (see `PilotResult` in
/// the proto).
fn packs(pixels: &[crate::work::PilotPixel]) -> bool {
    let Some(first) = pixels.first() else { return false };
    let stride = first.stats.len();
    stride > 0
        && pixels.iter().all(|px| {
            px.stats.len() == stride
                && px.nodes.is_empty()
                && px.steps.is_empty()
                && px.colour == [0.0; 3]
                && px.g == 0.0
                && px.score == 0.0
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
            instances: crate::scene::Instancing::Keep,
            ..Default::default()
        };
        assert_eq!(job_from_wire(&job_to_wire(&job, "j", None)).unwrap(), job);
        // a coordinator from before the field: auto, which flattens what it did
        let mut old = job_to_wire(&job, "j", None);
        old.instances.clear();
        assert_eq!(job_from_wire(&old).unwrap().instances, crate::scene::Instancing::Auto);
        old.instances = "two-level".into();
        assert!(job_from_wire(&old).unwrap_err().0.contains("auto, flatten or keep"));
        let mut bad = job_to_wire(&job, "j", None);
        bad.width = 0;
        assert!(job_from_wire(&bad).unwrap_err().0.contains("--width"));
    }
}
