//! What an honest worker sends passes validation for every sampler, and a
//! result changed in any one field an attacker controls is refused.

use std::path::Path;
use std::sync::Arc;

use proto as pb;
use worker::net::wire::{output_from_wire, output_to_wire};
use worker::scene::{load_bytes, CameraChoice};
use worker::testing::{GltfBuilder, TestMaterial};
use worker::{Budget, JobSettings, Rect, Renderer, SamplerKind, Work, WorkItem, World};

fn world() -> Arc<World> {
    let mut b = GltfBuilder::default();
    let lamp = b.material(TestMaterial::emitter([0.5; 3], [4.0; 3], 1.0));
    let grey = b.material(TestMaterial::diffuse([0.6; 3]));
    b.inward_box(grey, 1.0);
    b.quad(lamp, [-0.3, 0.99, -0.3], [0.3, 0.99, -0.3], [0.3, 0.99, 0.3], [-0.3, 0.99, 0.3]);
    b.camera([0.0, 0.0, 0.9], [0.0, 0.0, 0.0, 1.0], 1.2);
    let scene = load_bytes(b.to_json().as_bytes(), None, Path::new("t.gltf"), &CameraChoice::First).unwrap();
    Arc::new(World::new(scene))
}

fn jobs() -> Vec<JobSettings> {
    let base = JobSettings { width: 16, height: 16, max_depth: 4, ..Default::default() };
    let mut out = Vec::new();
    for name in ["entropy", "binary-entropy", "classic", "variance"] {
        let sampler = SamplerKind::parse(name).unwrap();
        out.push(JobSettings { sampler, budget: Budget::Threshold(0.0), ..base.clone() });
    }
    let mut unbiased =
        JobSettings { sampler: SamplerKind::parse("entropy").unwrap(), budget: Budget::Threshold(0.0), ..base.clone() };
    unbiased.tree.unbiased = true;
    out.push(unbiased);
    out.push(JobSettings { sampler: SamplerKind::EntropyPilot, budget: Budget::Spp(32), ..base.clone() });
    out.push(JobSettings { sampler: SamplerKind::Adaptive, budget: Budget::Spp(32), ..base });
    out
}

fn pilot_wire(job: &JobSettings) -> (WorkItem, Vec<(u32, u32)>, pb::submit_request::Result) {
    let item = WorkItem { tile: 0, rect: Rect { x0: 0, y0: 0, width: 16, height: 16 }, work: Work::Pilot };
    let pilot_pixels = worker::sampler::pilot::pilot_pixels(job.width, job.height);
    let out = Renderer::new(world(), job.clone()).run(&item);
    (item, pilot_pixels, output_to_wire(&out))
}

fn pilot_of(r: &mut pb::submit_request::Result) -> &mut pb::PilotResult {
    match r {
        pb::submit_request::Result::PilotResult(p) => p,
        _ => panic!("a pilot item gives a pilot result"),
    }
}

#[test]
fn honest_pilot_results_of_every_sampler_pass_and_round_trip() {
    for job in jobs() {
        let (item, pixels, wire) = pilot_wire(&job);
        let back = output_from_wire(Some(&wire), &item, &job, &pixels)
            .unwrap_or_else(|e| panic!("{}: an honest pilot was refused: {e}", job.sampler.name()));
        assert_eq!(output_to_wire(&back), wire, "{}", job.sampler.name());
    }
}

#[test]
fn a_pilot_result_changed_in_any_field_is_refused() {
    type Mutation = (&'static str, fn(&mut pb::PilotResult));
    let mutations: [Mutation; 7] = [
        ("count + 1", |p| p.pixels[0].count += 1),
        ("count 0", |p| p.pixels[0].count = 0),
        ("huge colour", |p| p.pixels[0].colour[0] = 1e31),
        ("huge score", |p| p.pixels[0].score = 1e31),
        ("negative g", |p| p.pixels[0].g = -1.0),
        ("too many paths", |p| p.stats.as_mut().unwrap().traced = u64::MAX / 2),
        ("more rays than paths allow", |p| {
            let s = p.stats.as_mut().unwrap();
            s.closest_rays = s.traced.saturating_mul(100_000) + 1;
        }),
    ];
    for job in jobs() {
        let (item, pixels, wire) = pilot_wire(&job);
        if job.sampler == SamplerKind::Adaptive {
            continue; // packed: below
        }
        for (what, f) in mutations {
            let mut w = wire.clone();
            f(pilot_of(&mut w));
            assert!(
                output_from_wire(Some(&w), &item, &job, &pixels).is_err(),
                "{}: a pilot with {what} was accepted",
                job.sampler.name()
            );
        }
        let mut w = wire.clone();
        let p = pilot_of(&mut w);
        if !p.pixels[0].parent_plus_one.is_empty() {
            // a tree that claims one more split than its nodes show
            p.pixels[0].count += (job.tree.split_cost()) as u32;
            assert!(
                output_from_wire(Some(&w), &item, &job, &pixels).is_err(),
                "{}: count vs nodes",
                job.sampler.name()
            );
        }
    }
}

#[test]
fn adaptive_pilots_go_packed_and_a_changed_packing_is_refused() {
    let job = jobs().into_iter().find(|j| j.sampler == SamplerKind::Adaptive).unwrap();
    let (item, pixels, wire) = {
        let (item, pixels, mut wire) = pilot_wire(&job);
        (item, pixels, pilot_of(&mut wire).clone())
    };
    assert!(wire.pixels.is_empty(), "adaptive's pilot sends no per-pixel messages");
    let stride = wire.stats_stride as usize;
    assert_eq!(wire.packed_stats.len(), 16 * 16 * stride * 4, "one record per pixel of the tile");
    let accepts = |p: &pb::PilotResult| {
        let r = pb::submit_request::Result::PilotResult(p.clone());
        output_from_wire(Some(&r), &item, &job, &pixels).is_ok()
    };
    assert!(accepts(&wire));
    type Mutation = (&'static str, fn(&mut pb::PilotResult));
    let mutations: [Mutation; 7] = [
        ("too many paths", |p| p.stats.as_mut().unwrap().traced = u64::MAX / 2),
        ("a byte short", |p| {
            p.packed_stats.pop();
        }),
        ("a pixel short", |p| {
            let n = p.packed_stats.len() - 4 * p.stats_stride as usize;
            p.packed_stats.truncate(n);
        }),
        ("another stride", |p| p.stats_stride += 1),
        ("a NaN", |p| p.packed_stats[0..4].copy_from_slice(&f32::NAN.to_le_bytes())),
        ("a negative variance", |p| p.packed_stats[12..16].copy_from_slice(&(-1.0f32).to_le_bytes())),
        ("a pixel record beside", |p| p.pixels.push(pb::PilotPixel::default())),
    ];
    for (what, f) in mutations {
        let mut w = wire.clone();
        f(&mut w);
        assert!(!accepts(&w), "an adaptive pilot with {what} was accepted");
    }
    // packed statistics for a sampler that does not send them
    let other = jobs().into_iter().find(|j| j.sampler == SamplerKind::EntropyPilot).unwrap();
    let r = pb::submit_request::Result::PilotResult(wire.clone());
    let e = output_from_wire(Some(&r), &item, &other, &pixels).unwrap_err().0;
    assert!(e.contains("only the adaptive sampler"), "{e}");
}

#[test]
fn a_tile_result_with_a_huge_value_is_refused() {
    let job = JobSettings { width: 8, height: 8, max_depth: 4, budget: Budget::Spp(4), ..Default::default() };
    let item = WorkItem { tile: 0, rect: Rect { x0: 0, y0: 0, width: 8, height: 8 }, work: Work::Uniform };
    let wire = output_to_wire(&Renderer::new(world(), job.clone()).run(&item));
    assert!(output_from_wire(Some(&wire), &item, &job, &[]).is_ok());
    let mut w = wire.clone();
    if let pb::submit_request::Result::TileResult(t) = &mut w {
        t.radiance[0..4].copy_from_slice(&3e38f32.to_le_bytes());
    }
    let e = output_from_wire(Some(&w), &item, &job, &[]).unwrap_err().0;
    assert!(e.contains("at most 1e30"), "{e}");
    let mut w = wire;
    if let pb::submit_request::Result::TileResult(t) = &mut w {
        t.stats.as_mut().unwrap().traced = 8 * 8 * 4 * 2 + 1;
    }
    assert!(output_from_wire(Some(&w), &item, &job, &[]).unwrap_err().0.contains("path counters"));
}
