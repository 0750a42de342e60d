//! The samplers end to end, in-process: determinism, the budget, and the
//! extremes of DESIGN §9.

mod common;

use common::*;
use worker::refine::Criterion;
use worker::{Budget, JobSettings, SamplerKind};

const ALL: [SamplerKind; 7] = [
    SamplerKind::Adaptive,
    SamplerKind::EntropyPilot,
    SamplerKind::Uniform,
    SamplerKind::Tree(Criterion::Entropy),
    SamplerKind::Tree(Criterion::BinaryEntropy),
    SamplerKind::Tree(Criterion::Classic),
    SamplerKind::Variance,
];

fn job(sampler: SamplerKind, w: u32, h: u32, budget: Budget) -> JobSettings {
    JobSettings { width: w, height: h, max_depth: 8, sampler, budget, ..Default::default() }
}

#[test]
fn bit_identical_across_tile_sizes_and_thread_counts() {
    let world = world_from_json(&scene_json("cornell-mirror.gltf"));
    for sampler in ALL {
        let j = job(sampler, 24, 20, Budget::Spp(16));
        let a = render(&world, &j, 5, 1);
        let b = render(&world, &j, 64, 2);
        let c = render(&world, &j, 7, 2);
        assert_eq!(bits(&a), bits(&b), "{sampler:?}: tile 5/1 thread vs tile 64/2 threads");
        assert_eq!(bits(&a), bits(&c), "{sampler:?}: tile 5 vs tile 7");
        assert_eq!(a.delta, b.delta);
    }
    // the unbiased tree too
    let mut j = job(SamplerKind::Tree(Criterion::Entropy), 24, 20, Budget::Spp(32));
    j.tree.unbiased = true;
    assert_eq!(bits(&render(&world, &j, 5, 1)), bits(&render(&world, &j, 64, 2)));
}

#[test]
fn adaptive_meets_the_budget_exactly_and_records_its_allocation() {
    let world = world_from_json(&scene_json("cornell-mirror.gltf"));
    for n in [16u32, 17, 60, 256] {
        let j = job(SamplerKind::Adaptive, 64, 64, Budget::Spp(n));
        // without tracing ahead, so that every path traced is counted once
        let o = render_with(&world, &j, 32, 0, false);
        // the whole-image allocation spends exactly N·pixels paths
        assert_eq!(o.image.total_samples(), n as u64 * 64 * 64, "adaptive --spp {n}");
        let k = worker::sampler::allocation::pilot_samples(n);
        assert!(o.image.samples.iter().all(|&s| s >= k && s <= k + 16 * n));
        let a = o.allocation.expect("adaptive records its allocation");
        assert!((0.0..=1.0).contains(&a.beta) && a.lambda.is_finite() && a.shortfall == 0.0);
        // nothing is traced twice: the pilot is the first K paths of the image
        assert_eq!(o.traced, o.image.total_samples());
        // tracing ahead changes no bit, and its paths are counted
        let ahead = render_with(&world, &j, 32, 0, true);
        assert_eq!(bits(&ahead), bits(&o), "adaptive --spp {n}: tracing ahead changed the image");
        assert!(ahead.traced >= o.traced);
    }
    // rounded to complete nets: the same exact budget, the same bits for
    // any tile size or thread count, and (but for the pixels that made up
    // the last step's difference) every total K or a power of two
    for n in [16u32, 60, 256] {
        let mut j = job(SamplerKind::Adaptive, 64, 64, Budget::Spp(n));
        j.rounding = worker::sampler::allocation::Rounding::Nets;
        let o = render_with(&world, &j, 32, 0, false);
        assert_eq!(o.image.total_samples(), n as u64 * 64 * 64, "nets --spp {n}");
        assert_eq!(bits(&render(&world, &j, 7, 1)), bits(&o), "nets --spp {n}: tile 7/1 thread vs 32/all");
        let k = worker::sampler::allocation::pilot_samples(n);
        let off = o.image.samples.iter().filter(|&&s| s != k && !s.is_power_of_two() && s != k + 16 * n).count();
        assert!(off * 20 <= o.image.samples.len(), "nets --spp {n}: {off} pixels off a net");
    }
    // a black image: no noise to steer by, the budget is spread evenly
    let json = scene_json("cornell-box.gltf").replace("\"emissiveStrength\": 17.0", "\"emissiveStrength\": 0.0");
    let black = world_from_json(&json);
    let o = render(&black, &job(SamplerKind::Adaptive, 16, 16, Budget::Spp(64)), 8, 0);
    assert!(o.image.samples.iter().all(|&s| s == 64));
}

#[test]
fn entropy_pilot_meets_the_budget_exactly_and_its_own_samples_do_not_steer_it() {
    let world = world_from_json(&scene_json("cornell-mirror.gltf"));
    for n in [16u32, 60, 256] {
        let o = render(&world, &job(SamplerKind::EntropyPilot, 64, 64, Budget::Spp(n)), 32, 0);
        let spp = o.image.mean_spp();
        assert!((spp - n as f64).abs() < 0.05, "entropy-pilot --spp {n}: achieved {spp}");
        assert!(o.image.samples.iter().all(|&s| s >= 16));
    }
}

#[test]
fn variance_and_unbiased_budgets_land_within_five_percent() {
    let world = world_from_json(&scene_json("cornell-mirror.gltf"));
    for n in [16u32, 60, 256] {
        let o = render(&world, &job(SamplerKind::Variance, 64, 64, Budget::Spp(n)), 32, 0);
        let spp = o.image.mean_spp();
        assert!((spp - n as f64).abs() / n as f64 <= 0.05, "variance --spp {n}: achieved {spp}");
        assert!(o.image.samples.iter().all(|s| [16, 32, 64, 128, 256, 512, 1024].contains(s)));
        let mut j = job(SamplerKind::Tree(Criterion::Entropy), 64, 64, Budget::Spp(n.max(8)));
        j.tree.unbiased = true;
        let o = render(&world, &j, 32, 0);
        let spp = o.image.mean_spp();
        assert!((spp - n.max(8) as f64).abs() / n.max(8) as f64 <= 0.05, "unbiased --spp {n}: achieved {spp}");
        // two paths per stored sample: counts are 8 + 24·j
        assert!(o.image.samples.iter().all(|&s| s >= 8 && (s - 8) % 24 == 0));
    }
}

#[test]
fn budget_lands_within_five_percent() {
    for scene in ["cornell-box.gltf", "cornell-mirror.gltf"] {
        let world = world_from_json(&scene_json(scene));
        for c in [Criterion::Entropy, Criterion::BinaryEntropy, Criterion::Classic] {
            for n in [16u32, 60, 256] {
                let o = render(&world, &job(SamplerKind::Tree(c), 64, 64, Budget::Spp(n)), 32, 0);
                let spp = o.image.mean_spp();
                assert!((spp - n as f64).abs() / n as f64 <= 0.05, "{scene} {c:?} --spp {n}: achieved {spp}");
                assert!(o.image.rgb.iter().flatten().all(|v| v.is_finite() && *v >= 0.0));
            }
        }
    }
}

#[test]
fn each_tree_sampler_uses_its_own_criterion() {
    let world = world_from_json(&scene_json("cornell-box.gltf"));
    let maps: Vec<Vec<u32>> = [Criterion::Entropy, Criterion::BinaryEntropy, Criterion::Classic]
        .into_iter()
        .map(|c| render(&world, &job(SamplerKind::Tree(c), 16, 16, Budget::Threshold(0.01)), 8, 0).image.samples)
        .collect();
    assert_ne!(maps[0], maps[1]);
    assert_ne!(maps[0], maps[2]);
    assert_ne!(maps[1], maps[2]);
}

#[test]
fn pilot_waste_is_small_at_the_papers_budget() {
    let world = world_from_json(&scene_json("cornell-box.gltf"));
    let o = render(&world, &job(SamplerKind::Tree(Criterion::Entropy), 128, 128, Budget::Spp(60)), 32, 0);
    let waste = o.wasted() as f64 / o.traced as f64;
    assert!(waste <= 0.10, "waste {waste}");
}

#[test]
fn black_scene_never_refines_and_has_no_nan() {
    // the Cornell box with its light switched off
    let json = scene_json("cornell-box.gltf").replace("\"emissiveStrength\": 17.0", "\"emissiveStrength\": 0.0");
    assert_ne!(json, scene_json("cornell-box.gltf"));
    let world = world_from_json(&json);
    for c in [Criterion::Entropy, Criterion::Classic] {
        for budget in [Budget::Threshold(0.0), Budget::Spp(60)] {
            let o = render(&world, &job(SamplerKind::Tree(c), 16, 16, budget), 8, 0);
            assert!(o.image.rgb.iter().flatten().all(|v| *v == 0.0));
            if budget == Budget::Threshold(0.0) {
                assert!(o.image.samples.iter().all(|&s| s == 4), "{c:?}: black image must not refine");
            }
        }
    }
}

#[test]
fn threshold_extremes_and_levels() {
    let world = world_from_json(&scene_json("cornell-box.gltf"));
    let entropy = SamplerKind::Tree(Criterion::Entropy);
    // huge δ: every pixel keeps its root
    let o = render(&world, &job(entropy, 16, 16, Budget::Threshold(1e30)), 8, 0);
    assert!(o.image.samples.iter().all(|&s| s == 4));
    // δ = 0: counts are ns + 3·ns·j, most pixels reach the maximum 4^L·ns
    let o = render(&world, &job(entropy, 16, 16, Budget::Threshold(0.0)), 8, 0);
    assert!(o.image.samples.iter().all(|&s| s <= 1024 && (s - 4) % 12 == 0));
    let full = o.image.samples.iter().filter(|&&s| s == 1024).count();
    assert!(full * 2 > o.image.samples.len(), "only {full} pixels reached the maximum at δ = 0");
    // L = 0: no splits at all
    let mut j = job(entropy, 8, 8, Budget::Threshold(0.0));
    j.tree.max_level = 0;
    let o = render(&world, &j, 8, 0);
    assert!(o.image.samples.iter().all(|&s| s == 4));
    // ns = 16 with a large L
    let mut j = job(entropy, 6, 6, Budget::Spp(200));
    j.tree.node_samples = 16;
    j.tree.max_level = 6;
    let o = render(&world, &j, 8, 0);
    assert!(o.image.samples.iter().all(|&s| s >= 16 && (s - 16) % 48 == 0));
    // tiny and thin images, tiles larger than the image
    for (w, h) in [(1, 1), (1, 37), (41, 1)] {
        for sampler in ALL {
            let o = render(&world, &job(sampler, w, h, Budget::Spp(16)), 64, 0);
            assert_eq!(o.image.samples.len(), (w * h) as usize);
            assert!(o.image.rgb.iter().flatten().all(|v| v.is_finite()));
        }
    }
}

#[test]
fn scaling_emitters_by_powers_of_two_keeps_the_sample_map() {
    let base = scene_json("cornell-box.gltf");
    let plain = world_from_json(&base);
    for e in [20i32, -20] {
        let s = 2f64.powi(e);
        let scaled = world_from_json(
            &base.replace("\"emissiveStrength\": 17.0", &format!("\"emissiveStrength\": {:e}", 17.0 * s)),
        );
        for c in [Criterion::Entropy, Criterion::BinaryEntropy, Criterion::Classic] {
            let j = job(SamplerKind::Tree(c), 16, 16, Budget::Spp(60));
            let a = render(&plain, &j, 8, 0);
            let b = render(&scaled, &j, 8, 0);
            assert_eq!(a.image.samples, b.image.samples, "{c:?} ×2^{e}: sample map changed");
            assert_eq!(a.delta, b.delta);
            for (pa, pb) in a.image.rgb.iter().zip(&b.image.rgb) {
                for k in 0..3 {
                    assert_eq!((pa[k] as f64 * s) as f32, pb[k], "{c:?} ×2^{e}: radiance not scaled exactly");
                }
            }
        }
    }
}
