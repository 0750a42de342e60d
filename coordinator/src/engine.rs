//! Drives one job through its phases over an [`Executor`]: the uniform
//! sampler in one pass; the tree samplers as pilot, then passes at δ until
//! the budget is met. Which machine renders a work item is the executor's
//! business; the engine only sees items go out and results come back, and
//! it folds them in tile order, so the image never depends on who rendered
//! what or when.

use std::time::{Duration, Instant};

use worker::refine::{split_thresholds, ImageMeans, PixelValue};
use worker::sampler::adaptive::{pooled_score, solve_lambda};
use worker::sampler::allocation::{allocate, Allocation, Defects, PixelStats, Request};
use worker::sampler::pilot::{image_means, DeltaCurve};
use worker::sampler::pooled::unpack;
use worker::sampler::PassParams;
use worker::{Budget, JobSettings, PathStats, Rect, SamplerKind, Work, WorkItem, WorkOutput};

use crate::assemble::Image;
use crate::budget::DeltaSearch;

#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    #[error("{0}")]
    Executor(String),
    #[error("a work item of the {phase} phase came back as the wrong kind of result")]
    WrongOutput { phase: &'static str },
    #[error("interrupted")]
    Interrupted,
}

/// Where an executor hands each output as it arrives.
pub type Sink<'a> = &'a mut dyn FnMut(WorkOutput) -> Result<(), EngineError>;

/// Runs work items somewhere and hands each output to `sink` as soon as it
/// is accepted, in any order (the engine's folds do not depend on it), so
/// that no phase's results are ever held all at once.
pub trait Executor {
    fn run(&mut self, phase: &str, items: Vec<WorkItem>, sink: Sink) -> Result<(), EngineError>;

    /// The next phase's items wait on a whole-image step (adaptive's
    /// allocation): an executor may let its idle workers trace ahead
    /// ([`worker::Renderer::trace_ahead`]) until its next `run`.
    fn between_phases(&mut self) {}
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
    /// From the engine's start to its end, waiting for workers included.
    pub elapsed: Duration,
    /// Distributed renders: how long the job waited for its first worker.
    pub waited: Duration,
    /// adaptive: what the whole-image allocation chose.
    pub allocation: Option<AllocationRecord>,
    /// From the engine's start to the first result it folded in.
    pub first_result: Option<Duration>,
}

/// The adaptive sampler's allocation, for the report and the EXR header.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct AllocationRecord {
    pub beta: f64,
    pub lambda: f64,
    pub mean_score: f64,
    /// Paths per pixel the cap kept the image from spending.
    pub shortfall: f64,
    /// The cross-validation's predicted relMSE and work at β, each over
    /// uniform's at the same budget.
    pub predicted_relmse: f64,
    pub predicted_work: f64,
}

impl RenderOutcome {
    /// Render time from the first lease (the wait for workers left out).
    pub fn render_time(&self) -> Duration {
        self.elapsed.saturating_sub(self.waited)
    }

    /// Paths traced that the final image does not use.
    pub fn wasted(&self) -> u64 {
        self.traced.saturating_sub(self.image.total_samples())
    }
}

/// The work items of one phase: every tile, the same work.
fn items(tiles: &[Rect], work: Work) -> Vec<WorkItem> {
    tiles.iter().enumerate().map(|(i, &rect)| WorkItem { tile: i as u32, rect, work: work.clone() }).collect()
}

/// What the phases of a job have produced so far.
struct Progress {
    image: Image,
    stats: PathStats,
    traced: u64,
    work_items: u64,
    start: Instant,
    first_result: Option<Duration>,
}

impl Progress {
    /// Runs one phase of tile results and places them, in tile order.
    fn pass(&mut self, exec: &mut dyn Executor, tiles: &[Rect], phase: &str, work: Work) -> Result<u64, EngineError> {
        self.pass_items(exec, tiles, phase, items(tiles, work))
    }

    fn pass_items(
        &mut self,
        exec: &mut dyn Executor,
        tiles: &[Rect],
        phase: &str,
        items: Vec<WorkItem>,
    ) -> Result<u64, EngineError> {
        let mut t = 0u64;
        let (image, stats, start, first) = (&mut self.image, &mut self.stats, self.start, &mut self.first_result);
        exec.run(phase, items, &mut |o| match o {
            WorkOutput::Tile(r) => {
                first.get_or_insert_with(|| start.elapsed());
                // tiles are disjoint: placing them in arrival order gives
                // the same image as any other order
                image.place(&r);
                stats.add(&r.stats);
                t = t.saturating_add(r.traced);
                Ok(())
            }
            WorkOutput::Pilot(_) => Err(EngineError::WrongOutput { phase: "pass" }),
        })?;
        self.work_items += tiles.len() as u64;
        self.traced = self.traced.saturating_add(t);
        Ok(t)
    }
}

/// The pilot phase's pixels (in image order; adaptive keeps only their
/// statistics) and their cost.
struct Pilot {
    pixels: Vec<worker::PilotPixel>,
    /// How many pixels were piloted.
    piloted: usize,
    /// m and m_g of the pilot's values (none kept for adaptive, which
    /// reads only the statistics: its estimate is the mean of all of a
    /// pixel's paths, summed by the worker that piloted it).
    means: ImageMeans,
    traced: u64,
    /// adaptive: every pixel's statistics.
    stats: Option<PilotStats>,
}

/// adaptive's pilot, row-major: every pixel's statistics and (entropy
/// score only, else empty) its entropy defects.
#[derive(Debug)]
struct PilotStats {
    stats: Vec<PixelStats>,
    defects: Vec<Defects>,
}

/// adaptive's pilot statistics, unpacked into image order as each tile
/// arrives: while other tiles still render, not in the step
/// between the phases, where every worker waits (a ninth of that step was
/// this loop); and the tiles' records are dropped at once (≈ 240 B per
/// pixel, twice that while they were put in image order).
struct Unpacked {
    stats: Vec<PixelStats>,
    /// The entropy score's defects (empty for the other scores).
    defects: Vec<Defects>,
    seen: Vec<bool>,
    score: worker::sampler::allocation::Score,
    k: u32,
    width: usize,
    height: usize,
}

impl Unpacked {
    fn for_job(job: &JobSettings) -> Option<Self> {
        if !matches!((job.sampler, job.budget), (SamplerKind::Adaptive, Budget::Spp(_))) {
            return None;
        }
        let pixels = job.width as usize * job.height as usize;
        let score = worker::sampler::pooled::score_of(job);
        let keeps_defects = score == worker::sampler::allocation::Score::Entropy;
        Some(Self {
            stats: vec![PixelStats::default(); pixels],
            defects: if keeps_defects { vec![[[0.0; 3]; 3]; pixels] } else { Vec::new() },
            seen: vec![false; pixels],
            score,
            k: worker::sampler::allocation::pilot_samples(job.spp()),
            width: job.width as usize,
            height: job.height as usize,
        })
    }

    fn add(&mut self, pixels: &[worker::PilotPixel]) -> Result<(), EngineError> {
        for p in pixels {
            // validated on arrival; a gap here is a bug, not a worker's fault
            let (x, y) = (p.x as usize, p.y as usize);
            if x >= self.width || y >= self.height {
                return Err(EngineError::Executor(format!("pilot pixel ({x}, {y}) is outside the image")));
            }
            let i = y * self.width + x;
            let (s, d) = unpack(&p.stats, self.score, self.k)
                .ok_or_else(|| EngineError::Executor(format!("pixel ({}, {}) has no pilot statistics", p.x, p.y)))?;
            (self.stats[i], self.seen[i]) = (s, true);
            if let Some(slot) = self.defects.get_mut(i) {
                *slot = d;
            }
        }
        Ok(())
    }

    /// Every pixel's statistics, row-major (the image order).
    fn finish(self) -> Result<PilotStats, EngineError> {
        match self.seen.iter().position(|s| !s) {
            Some(i) => {
                Err(EngineError::Executor(format!("pixel ({}, {}) has no pilot", i % self.width, i / self.width)))
            }
            None => Ok(PilotStats { stats: self.stats, defects: self.defects }),
        }
    }
}

fn run_pilot(
    job: &JobSettings,
    exec: &mut dyn Executor,
    tiles: &[Rect],
    progress: &mut Progress,
) -> Result<Pilot, EngineError> {
    let mut by_tile: Vec<Vec<worker::PilotPixel>> = vec![Vec::new(); tiles.len()];
    let mut traced = 0u64;
    let mut unpacked = Unpacked::for_job(job);
    let (stats, start, first) = (&mut progress.stats, progress.start, &mut progress.first_result);
    exec.run("pilot", items(tiles, Work::Pilot), &mut |o| match o {
        WorkOutput::Pilot(p) => {
            first.get_or_insert_with(|| start.elapsed());
            traced = traced.saturating_add(p.traced);
            stats.add(&p.stats);
            if let Some(u) = unpacked.as_mut() {
                return u.add(&p.pixels);
            }
            let slot = by_tile.get_mut(p.tile as usize).ok_or(EngineError::WrongOutput { phase: "pilot" })?;
            *slot = p.pixels;
            Ok(())
        }
        WorkOutput::Tile(_) => Err(EngineError::WrongOutput { phase: "pilot" }),
    })?;
    progress.work_items += tiles.len() as u64;
    progress.traced = progress.traced.saturating_add(traced);
    // image order, not tile order: m and m_g are sums whose rounding must
    // not depend on how the image was cut
    let (pixels, values, stats) = match unpacked {
        Some(u) => {
            let stats = u.finish()?;
            (Vec::new(), Vec::new(), Some(stats))
        }
        None => {
            let pixels = image_order(tiles, by_tile);
            let values = pixels.iter().map(|p| PixelValue { colour: p.colour, g: p.g, count: p.count }).collect();
            (pixels, values, None)
        }
    };
    let means = image_means(&values);
    let piloted = stats.as_ref().map_or(values.len(), |s| s.stats.len());
    Ok(Pilot { pixels, piloted, means, traced, stats })
}

/// The tiles' pilot pixels (each tile's row-major, as validated on arrival)
/// in image order: row by row, through each band of tiles left to right.
/// Linear in the pixels, where sorting them (128 bytes each, a whole
/// image of them for `adaptive`) was a tenth of the step between phases.
fn image_order(tiles: &[Rect], mut by_tile: Vec<Vec<worker::PilotPixel>>) -> Vec<worker::PilotPixel> {
    let mut order: Vec<usize> = (0..tiles.len()).collect();
    order.sort_by_key(|&i| (tiles[i].y0, tiles[i].x0));
    let mut out = Vec::with_capacity(by_tile.iter().map(Vec::len).sum());
    let mut rest = &order[..];
    while let Some(&first) = rest.first() {
        let band_len = rest.iter().take_while(|&&i| tiles[i].y0 == tiles[first].y0).count();
        let (band, after) = rest.split_at(band_len);
        let mut rows: Vec<std::iter::Peekable<std::vec::IntoIter<worker::PilotPixel>>> =
            band.iter().map(|&i| std::mem::take(&mut by_tile[i]).into_iter().peekable()).collect();
        let (y0, y1) = (tiles[first].y0, band.iter().map(|&i| tiles[i].y0 + tiles[i].height).max().unwrap_or(0));
        for y in y0..y1 {
            for row in &mut rows {
                while let Some(p) = row.next_if(|p| p.y == y) {
                    out.push(p);
                }
            }
        }
        // anything a band did not hand out (not row-major) still counts
        out.extend(rows.into_iter().flatten());
        rest = after;
    }
    // a grid of tiles is in order now; any other cut is sorted
    if !out.windows(2).all(|w| (w[0].y, w[0].x) < (w[1].y, w[1].x)) {
        out.sort_by_key(|p| (p.y, p.x));
    }
    out
}

/// entropy-pilot's plan: λ over every pixel's pooled score, for `spp`.
fn plan_lambda(job: &JobSettings, pilot: &Pilot, spp: u32) -> f64 {
    let (w, h) = (job.width, job.height);
    // indices in usize: w·h reaches 2^32 at the largest image the CLI allows
    let mut raw = vec![0.0f64; w as usize * h as usize];
    for p in &pilot.pixels {
        raw[p.y as usize * w as usize + p.x as usize] = p.score;
    }
    let at = |x: u32, y: u32| raw[y as usize * w as usize + x as usize];
    let scores: Vec<(f64, u32, u32)> =
        (0..h).flat_map(|y| (0..w).map(move |x| (x, y))).map(|(x, y)| (pooled_score(&at, x, y, w, h), x, y)).collect();
    solve_lambda(&scores, spp, job.seed)
}

/// adaptive's plan: the whole-image allocation from every pixel's pilot.
fn plan_allocation(job: &JobSettings, pilot: &Pilot) -> Result<Allocation, EngineError> {
    let PilotStats { stats, defects } =
        pilot.stats.as_ref().ok_or_else(|| EngineError::Executor("the pilot kept no statistics".into()))?;
    let score = worker::sampler::pooled::score_of(job);
    let req = Request {
        width: job.width,
        height: job.height,
        spp: job.spp(),
        score,
        cost: job.path_cost,
        rounding: job.rounding,
        seed: job.seed,
    };
    let a = allocate(stats, defects, &req);
    if !(a.lambda.is_finite() && a.beta.is_finite()) {
        return Err(EngineError::Executor(format!("the allocation is not finite (λ {}, β {})", a.lambda, a.beta)));
    }
    if a.shortfall > 0.0 {
        tracing::warn!(shortfall = a.shortfall, "the per-pixel cap kept the image from spending the whole budget");
    }
    Ok(a)
}

/// The pass items of an allocation: each tile carries its pixels' counts.
/// They go out largest first (longest-processing-time order), so that the
/// phase does not end waiting on one expensive tile taken last; the image
/// does not depend on the order.
fn allocated_items(job: &JobSettings, tiles: &[Rect], a: &Allocation) -> Vec<WorkItem> {
    let w = job.width as usize;
    let mut items: Vec<(u64, WorkItem)> = tiles
        .iter()
        .enumerate()
        .map(|(i, &rect)| {
            let extra: Vec<u32> = (rect.y0..rect.y0 + rect.height)
                .flat_map(|y| (rect.x0..rect.x0 + rect.width).map(move |x| (x, y)))
                .map(|(x, y)| a.extra[y as usize * w + x as usize])
                .collect();
            let paths = extra.iter().map(|&e| e as u64).sum::<u64>() + rect.pixels() as u64;
            let pass = PassParams::Allocated { lambda: a.lambda, beta: a.beta, extra: std::sync::Arc::new(extra) };
            (paths, WorkItem { tile: i as u32, rect, work: Work::Pass(pass) })
        })
        .collect();
    items.sort_by_key(|(paths, item)| (std::cmp::Reverse(*paths), item.tile));
    items.into_iter().map(|(_, item)| item).collect()
}

/// The tree and variance samplers' exact spp(δ) (or spp(τ)) of the pilot.
fn pilot_curve(job: &JobSettings, pilot: &Pilot) -> DeltaCurve {
    match job.sampler {
        SamplerKind::Variance => DeltaCurve::from_steps(
            pilot.pixels.iter().flat_map(|p| p.steps.iter().copied()).collect(),
            pilot.piloted as u64,
            job.variance.min_spp as f64,
        ),
        _ => {
            let mut thresholds = Vec::new();
            for p in &pilot.pixels {
                split_thresholds(&p.nodes, &job.tree, &pilot.means, &mut thresholds);
            }
            DeltaCurve::new(thresholds, pilot.piloted as u64, &job.tree_params())
        }
    }
}

/// Passes at δ (τ) until the budget search accepts the average.
fn search_passes(
    job: &JobSettings,
    tiles: &[Rect],
    exec: &mut dyn Executor,
    pilot: &Pilot,
    progress: &mut Progress,
) -> Result<(f64, Vec<PassRecord>), EngineError> {
    let mut passes = Vec::new();
    let (mut value, mut search) = match job.budget {
        Budget::Threshold(d) => (d, None),
        Budget::Spp(n) => {
            let s = DeltaSearch::new(pilot_curve(job, pilot), n as f64);
            (s.first(), Some(s))
        }
    };
    while let Some(pass) = job.sampler.pass(value, pilot.means) {
        let t = progress.pass(exec, tiles, "pass", Work::Pass(pass))?;
        let spp = progress.image.mean_spp();
        passes.push(PassRecord { delta: value, spp, traced: t });
        tracing::info!(pass = passes.len(), delta = value, spp, "pass done");
        match search.as_mut().and_then(|s| s.next(value, spp)) {
            Some(next) => value = next,
            None => break,
        }
    }
    Ok((value, passes))
}

/// A job's phases: (uniform: one pass) or pilot → plan → pass → adjust.
pub fn render_job(job: &JobSettings, tiles: &[Rect], exec: &mut dyn Executor) -> Result<RenderOutcome, EngineError> {
    let start = Instant::now();
    let mut progress = Progress {
        image: Image::new(job.width, job.height),
        stats: PathStats::default(),
        traced: 0,
        work_items: 0,
        start,
        first_result: None,
    };
    if !job.sampler.is_adaptive() {
        progress.pass(exec, tiles, "render", Work::Uniform)?;
        return Ok(RenderOutcome {
            image: progress.image,
            delta: None,
            means: None,
            passes: Vec::new(),
            traced: progress.traced,
            pilot_traced: 0,
            pilot_pixels: 0,
            stats: progress.stats,
            work_items: progress.work_items,
            elapsed: start.elapsed(),
            waited: Duration::ZERO,
            allocation: None,
            first_result: progress.first_result,
        });
    }
    let pilot = run_pilot(job, exec, tiles, &mut progress)?;
    tracing::info!(seconds = start.elapsed().as_secs_f64(), "pilot done");
    let mut allocation = None;
    let (value, passes) = match (job.sampler, job.budget) {
        (SamplerKind::Adaptive, Budget::Spp(_)) => {
            exec.between_phases();
            let t0 = Instant::now();
            let a = plan_allocation(job, &pilot)?;
            tracing::info!(
                lambda = a.lambda,
                beta = a.beta,
                predicted_relmse = a.predicted_relmse,
                predicted_work = a.predicted_work,
                seconds = t0.elapsed().as_secs_f64(),
                "allocation planned"
            );
            let t1 = Instant::now();
            let t = progress.pass_items(exec, tiles, "pass", allocated_items(job, tiles, &a))?;
            tracing::info!(seconds = t1.elapsed().as_secs_f64(), "pass done");
            let lambda = a.lambda;
            allocation = Some(AllocationRecord {
                beta: a.beta,
                lambda,
                mean_score: a.mean_score,
                shortfall: a.shortfall,
                predicted_relmse: a.predicted_relmse,
                predicted_work: a.predicted_work,
            });
            (lambda, vec![PassRecord { delta: lambda, spp: progress.image.mean_spp(), traced: t }])
        }
        (SamplerKind::EntropyPilot, Budget::Spp(n)) => {
            let lambda = plan_lambda(job, &pilot, n);
            let t = progress.pass(exec, tiles, "pass", Work::Pass(PassParams::Adaptive { lambda }))?;
            (lambda, vec![PassRecord { delta: lambda, spp: progress.image.mean_spp(), traced: t }])
        }
        _ => search_passes(job, tiles, exec, &pilot, &mut progress)?,
    };
    Ok(RenderOutcome {
        image: progress.image,
        delta: Some(value),
        // adaptive keeps no pilot values to take the image's means from
        means: pilot.stats.is_none().then_some(pilot.means),
        passes,
        traced: progress.traced,
        pilot_traced: pilot.traced,
        pilot_pixels: pilot.piloted,
        stats: progress.stats,
        work_items: progress.work_items,
        elapsed: start.elapsed(),
        waited: Duration::ZERO,
        allocation,
        first_result: progress.first_result,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// adaptive's pilot, unpacked as tiles arrive in any order: row-major
    /// statistics; a pixel outside the image or one missing is
    /// an error that names it.
    #[test]
    fn adaptive_pilots_are_unpacked_into_image_order_as_they_arrive() {
        let job = JobSettings {
            width: 3,
            height: 2,
            sampler: SamplerKind::Adaptive,
            budget: Budget::Spp(32),
            score: worker::sampler::adaptive::ScoreKind::Variance,
            ..Default::default()
        };
        let pixel = |x: u32, y: u32| {
            let mut p = worker::PilotPixel::empty(x, y);
            p.colour = [x as f64, y as f64, 1.0];
            p.count = 16;
            p.stats = vec![(y * 3 + x) as f32; worker::sampler::pooled::STATS_VARIANCE];
            p.stats[12] = 1.0; // BVH tests per path
            p
        };
        let mut u = Unpacked::for_job(&job).expect("adaptive unpacks");
        // the right tile first, then the left one
        u.add(&[pixel(2, 0), pixel(2, 1)]).unwrap();
        u.add(&[pixel(0, 0), pixel(1, 0), pixel(0, 1), pixel(1, 1)]).unwrap();
        let stats = u.finish().unwrap();
        let order: Vec<f32> = stats.stats.iter().map(|s| s.mean[0][0]).collect();
        assert_eq!(order, [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]);
        assert_eq!(stats.stats[4].work, 1.0);

        let mut u = Unpacked::for_job(&job).unwrap();
        let e = u.add(&[pixel(3, 0)]).unwrap_err().to_string();
        assert!(e.contains("(3, 0)") && e.contains("outside"), "{e}");
        let mut u = Unpacked::for_job(&job).unwrap();
        u.add(&[pixel(0, 0), pixel(1, 0), pixel(2, 0), pixel(0, 1), pixel(2, 1)]).unwrap();
        let e = u.finish().unwrap_err().to_string();
        assert!(e.contains("(1, 1)") && e.contains("no pilot"), "{e}");
        let mut bad = pixel(0, 0);
        bad.stats.pop();
        assert!(Unpacked::for_job(&job).unwrap().add(&[bad]).is_err(), "malformed statistics");
        assert!(Unpacked::for_job(&JobSettings { sampler: SamplerKind::Uniform, ..job }).is_none());
    }

    #[test]
    fn pilot_pixels_come_out_in_image_order_whatever_the_cut() {
        for (w, h, size) in [(5u32, 3u32, 2u32), (64, 48, 16), (7, 9, 4), (1, 1, 8), (10, 4, 10)] {
            let tiles = crate::tiling::tiles(w, h, size);
            // every pixel of each tile, or a sparse row-major subset
            for sparse in [false, true] {
                let by_tile: Vec<Vec<worker::PilotPixel>> = tiles
                    .iter()
                    .map(|r| {
                        (r.y0..r.y0 + r.height)
                            .flat_map(|y| (r.x0..r.x0 + r.width).map(move |x| (x, y)))
                            .filter(|&(x, y)| !sparse || (x * 7 + y * 3) % 4 == 0)
                            .map(|(x, y)| worker::PilotPixel::empty(x, y))
                            .collect()
                    })
                    .collect();
                let mut want: Vec<(u32, u32)> = by_tile.iter().flatten().map(|p| (p.y, p.x)).collect();
                want.sort();
                let got: Vec<(u32, u32)> = image_order(&tiles, by_tile).iter().map(|p| (p.y, p.x)).collect();
                assert_eq!(got, want, "{w}x{h} cut by {size}, sparse {sparse}");
            }
        }
    }
}
