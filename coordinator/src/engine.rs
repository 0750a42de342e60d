//! Drives one job through its phases over an [`Executor`]: the uniform
//! sampler in one pass; the tree samplers as pilot, then passes at δ until
//! the budget is met. Which machine renders a work item is the executor's
//! business; the engine only sees items go out and results come back, and
//! it folds them in tile order, so the image never depends on who rendered
//! what or when.

use std::time::{Duration, Instant};

use worker::allocate::{pooled_score, solve_lambda};
use worker::pilot::{image_means, DeltaCurve};
use worker::refine::{split_thresholds, ImageMeans, PixelValue};
use worker::{Budget, JobSettings, PathStats, Rect, SamplerKind, Work, WorkItem, WorkOutput};

use crate::assemble::Image;
use crate::budget::DeltaSearch;

#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    #[error("{0}")]
    Executor(String),
    #[error("work item for tile {tile} came back as the wrong kind of result")]
    WrongOutput { tile: u32 },
    #[error("interrupted")]
    Interrupted,
}

/// Runs work items somewhere and returns their outputs in item order.
pub trait Executor {
    fn run(&mut self, phase: &str, items: Vec<WorkItem>) -> Result<Vec<WorkOutput>, EngineError>;
}

/// One pass of the δ search: the threshold and the average it achieved.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct PassRecord {
    pub delta: f64,
    pub spp: f64,
    pub traced: u64,
}

#[derive(Clone, Debug)]
pub struct RenderOutcome {
    pub image: Image,
    /// The δ of the final pass (tree samplers).
    pub delta: Option<f64>,
    pub means: Option<ImageMeans>,
    pub passes: Vec<PassRecord>,
    /// Paths traced in all, and by the pilot.
    pub traced: u64,
    pub pilot_traced: u64,
    pub pilot_pixels: usize,
    pub stats: PathStats,
    pub work_items: u64,
    pub elapsed: Duration,
}

impl RenderOutcome {
    /// Paths traced that the final image does not use.
    pub fn wasted(&self) -> u64 {
        self.traced.saturating_sub(self.image.total_samples())
    }
}

pub fn render_job(job: &JobSettings, tiles: &[Rect], exec: &mut dyn Executor) -> Result<RenderOutcome, EngineError> {
    let start = Instant::now();
    let items = |work: Work| -> Vec<WorkItem> {
        tiles.iter().enumerate().map(|(i, &rect)| WorkItem { tile: i as u32, rect, work }).collect()
    };
    let mut stats = PathStats::default();
    let mut traced = 0u64;
    let mut work_items = 0u64;
    let mut image = Image::new(job.width, job.height);
    let fold = |outputs: Vec<WorkOutput>,
                image: &mut Image,
                stats: &mut PathStats,
                traced: &mut u64|
     -> Result<u64, EngineError> {
        let mut t = 0;
        for o in outputs {
            match o {
                WorkOutput::Tile(r) => {
                    image.place(&r);
                    stats.add(&r.stats);
                    t += r.traced;
                }
                WorkOutput::Pilot(p) => return Err(EngineError::WrongOutput { tile: p.tile }),
            }
        }
        *traced += t;
        Ok(t)
    };

    if !job.sampler.is_adaptive() {
        let out = exec.run("render", items(Work::Uniform))?;
        work_items += tiles.len() as u64;
        fold(out, &mut image, &mut stats, &mut traced)?;
        return Ok(RenderOutcome {
            image,
            delta: None,
            means: None,
            passes: Vec::new(),
            traced,
            pilot_traced: 0,
            pilot_pixels: 0,
            stats,
            work_items,
            elapsed: start.elapsed(),
        });
    }

    // pilot: the fixed subset of pixels, refined fully
    let pilot_out = exec.run("pilot", items(Work::Pilot))?;
    work_items += tiles.len() as u64;
    let mut pilot_pixels = Vec::new();
    let mut pilot_traced = 0;
    for o in pilot_out {
        let WorkOutput::Pilot(p) = o else {
            return Err(EngineError::WrongOutput { tile: u32::MAX });
        };
        pilot_traced += p.traced;
        stats.add(&p.stats);
        pilot_pixels.extend(p.pixels);
    }
    // image order, not tile order: m and m_g are sums whose rounding must
    // not depend on how the image was cut
    pilot_pixels.sort_by_key(|p| (p.y, p.x));
    let values: Vec<PixelValue> =
        pilot_pixels.iter().map(|p| PixelValue { colour: p.colour, g: p.g, count: p.count }).collect();
    traced += pilot_traced;
    let means = image_means(&values);
    let (delta, passes) = if let (SamplerKind::EntropyPilot, Budget::Spp(n)) = (job.sampler, job.budget) {
        // λ over every pixel's pooled score, then one pass
        let (w, h) = (job.width, job.height);
        let mut raw = vec![0.0f64; (w * h) as usize];
        for p in &pilot_pixels {
            raw[(p.y * w + p.x) as usize] = p.score;
        }
        let at = |x: u32, y: u32| raw[(y * w + x) as usize];
        let scores: Vec<(f64, u32, u32)> = (0..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .map(|(x, y)| (pooled_score(&at, x, y, w, h), x, y))
            .collect();
        let lambda = solve_lambda(&scores, n, job.seed);
        let out = exec.run("pass", items(Work::Pass { delta: lambda, means }))?;
        work_items += tiles.len() as u64;
        let t = fold(out, &mut image, &mut stats, &mut traced)?;
        (lambda, vec![PassRecord { delta: lambda, spp: image.mean_spp(), traced: t }])
    } else {
        let curve = match job.sampler {
            SamplerKind::Variance => DeltaCurve::from_steps(
                pilot_pixels.iter().flat_map(|p| p.steps.iter().copied()).collect(),
                values.len() as u64,
                job.variance.min_spp as f64,
            ),
            _ => {
                let mut thresholds = Vec::new();
                for p in &pilot_pixels {
                    split_thresholds(&p.nodes, &job.tree, &means, &mut thresholds);
                }
                DeltaCurve::new(thresholds, values.len() as u64, &job.tree_params())
            }
        };
        let mut passes = Vec::new();
        let (mut delta, mut search) = match job.budget {
            Budget::Threshold(d) => (d, None),
            Budget::Spp(n) => {
                let s = DeltaSearch::new(curve, n as f64);
                (s.first(), Some(s))
            }
        };
        loop {
            let out = exec.run("pass", items(Work::Pass { delta, means }))?;
            work_items += tiles.len() as u64;
            let t = fold(out, &mut image, &mut stats, &mut traced)?;
            let spp = image.mean_spp();
            passes.push(PassRecord { delta, spp, traced: t });
            tracing::info!(pass = passes.len(), delta, spp, "pass done");
            match search.as_mut().and_then(|s| s.next(delta, spp)) {
                Some(next) => delta = next,
                None => break,
            }
        }
        (delta, passes)
    };
    Ok(RenderOutcome {
        image,
        delta: Some(delta),
        means: Some(means),
        passes,
        traced,
        pilot_traced,
        pilot_pixels: values.len(),
        stats,
        work_items,
        elapsed: start.elapsed(),
    })
}
