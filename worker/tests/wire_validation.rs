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
        let (tree, stats) = (!p.pixels[0].parent_plus_one.is_empty(), !p.pixels[0].stats.is_empty());
        if tree {
            // a tree that claims one more split than its nodes show
            p.pixels[0].count += (job.tree.split_cost()) as u32;
            assert!(
                output_from_wire(Some(&w), &item, &job, &pixels).is_err(),
                "{}: count vs nodes",
                job.sampler.name()
            );
        }
        if stats {
            let mut w = wire.clone();
            pilot_of(&mut w).pixels[0].stats[0] = f32::NAN;
            assert!(output_from_wire(Some(&w), &item, &job, &pixels).is_err(), "NaN statistics");
        }
    }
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
