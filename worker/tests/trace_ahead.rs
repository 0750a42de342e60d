//! adaptive's paths traced ahead of the pass (while the coordinator
//! allocates) leave every image bit unchanged, and are counted.

use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use worker::sampler::PassParams;
use worker::scene::{load_with, CameraChoice, LoadOptions};
use worker::{Budget, JobSettings, Rect, Renderer, SamplerKind, Work, WorkItem, WorkOutput, World};

fn cornell_box(size: u32) -> Arc<World> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/cornell-box.gltf");
    let bytes = std::fs::read(&path).expect("shipped scene");
    let opts = LoadOptions { camera: CameraChoice::First, aspect: (size, size), ..LoadOptions::default() };
    Arc::new(World::new(load_with(&bytes, path.parent(), &path, &opts).expect("shipped scene loads")))
}

/// Pilot then pass of one tile; `ahead` traces ahead in between (to the
/// end, or stopped at once).
fn pilot_and_pass(world: &Arc<World>, job: &JobSettings, extra: &[u32], ahead: Option<bool>) -> worker::TileResult {
    let r = Renderer::new(world.clone(), job.clone());
    let rect = Rect { x0: 0, y0: 0, width: job.width, height: job.height };
    r.run(&WorkItem { tile: 0, rect, work: Work::Pilot });
    if let Some(stopped) = ahead {
        r.trace_ahead(&AtomicBool::new(stopped));
    }
    let pass = PassParams::Allocated { lambda: 1.0, beta: 0.0, extra: Arc::new(extra.to_vec()) };
    let WorkOutput::Tile(t) = r.run(&WorkItem { tile: 0, rect, work: Work::Pass(pass) }) else {
        panic!("a pass gives a tile");
    };
    // nothing is traced ahead once the pass has run
    r.trace_ahead(&AtomicBool::new(false));
    t
}

#[test]
fn paths_traced_ahead_change_no_bit_and_are_counted() {
    let size = 6u32;
    let world = cornell_box(size);
    // N = 32: K = 16 pilot paths, 16 traced ahead per pixel
    let job = JobSettings {
        width: size,
        height: size,
        max_depth: 6,
        budget: Budget::Spp(32),
        sampler: SamplerKind::Adaptive,
        ..Default::default()
    };
    // fewer, exactly as many and more extra paths than were traced ahead
    let extra: Vec<u32> = (0..size * size).map(|p| [0, 3, 15, 16, 17, 40][p as usize % 6]).collect();
    let plain = pilot_and_pass(&world, &job, &extra, None);
    let stopped = pilot_and_pass(&world, &job, &extra, Some(true));
    let ahead = pilot_and_pass(&world, &job, &extra, Some(false));
    let bits = |t: &worker::TileResult| t.radiance.iter().map(|c| c.map(f32::to_bits)).collect::<Vec<_>>();
    assert_eq!(bits(&plain), bits(&ahead), "tracing ahead changed the image");
    assert_eq!(bits(&plain), bits(&stopped));
    assert_eq!(plain.samples, ahead.samples);
    assert_eq!(plain.traced, extra.iter().map(|&e| e as u64).sum::<u64>(), "the plain pass traces its extra paths");
    assert_eq!((stopped.traced, stopped.stats), (plain.traced, plain.stats), "stopped at once: nothing ahead");
    // the pixels that wanted fewer than 16 extra paths wasted the 16 traced
    // ahead and traced their own; the others traced only the rest
    let wasted: u64 = extra.iter().filter(|&&e| e < 16).count() as u64 * 16;
    assert_eq!(ahead.traced, plain.traced + wasted, "every path traced ahead is reported with the pass");
    assert!(ahead.stats.closest_rays > plain.stats.closest_rays);
}

/// A pixel traced ahead a step at a time, then continued to its count, has
/// the bits of its paths summed in one go.
#[test]
fn a_sum_traced_ahead_in_steps_and_continued_is_one_sum() {
    use worker::sampler::pooled::{ahead_paths, trace_ahead};
    use worker::sampler::uniform::{continued_sum, progressive_sum};
    let world = cornell_box(4);
    let job = JobSettings { width: 4, height: 4, max_depth: 6, budget: Budget::Spp(64), ..Default::default() };
    let (k, most) = (32, ahead_paths(&job));
    assert_eq!(most, 32);
    let mut st = worker::PathStats::default();
    for (x, y) in [(0, 0), (2, 3)] {
        let mut ahead = None;
        let mut counts = Vec::new();
        while ahead.map_or(0, |a: ([f64; 3], u32)| a.1) < most {
            let a = trace_ahead(&world, &job, (x, y), ahead, &mut st);
            counts.push(a.1);
            assert_eq!(a.0, progressive_sum(&world, &job, x, y, k, k + a.1, &mut st), "after {} paths", a.1);
            ahead = Some(a);
        }
        assert_eq!(counts, [8, 16, 24, 32], "four steps");
        let (sum, c) = ahead.expect("traced");
        let whole = progressive_sum(&world, &job, x, y, k, k + 45, &mut st);
        assert_eq!(continued_sum(sum, &world, &job, (x, y), (k + c, k + 45), &mut st), whole);
    }
}
