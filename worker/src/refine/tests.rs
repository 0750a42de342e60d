//! Property tests of the quadtree on synthetic samples (no path tracing).

use proptest::prelude::*;

use super::*;
use crate::trace::integrator::PathSample;

/// A synthetic "scene": radiance is a function of the position in the pixel.
fn field(kind: u8, x: f64, _y: f64, key_noise: u64) -> PathSample {
    let v = match kind {
        0 => 0.0, // black
        1 => 1.0, // flat
        2 => {
            if x < 0.37 {
                1.0
            } else {
                0.0
            }
        } // an edge
        _ => (crate::rng::mix64(key_noise) >> 40) as f64 / (1u64 << 24) as f64, // noise
    } as f32;
    PathSample { radiance: [v, 0.5 * v, 0.25 * v], g: 1.0, depth: 1.0 }
}

fn build(kind: u8, params: &TreeParams, rule: SplitRule) -> (PixelTree, PixelValue, Vec<(f64, f64, PathSample)>) {
    let mut taken = Vec::new();
    let mut jit = |node: u64, cell: u32| {
        let h = crate::rng::hash_words(&[node, cell as u64]);
        ((h >> 40) as f32 / (1u64 << 24) as f32, ((h >> 16) & 0xff_ffff) as f32 / (1u64 << 24) as f32)
    };
    let mut trace = |r: &SampleRequest| {
        let s = field(kind, r.x, r.y, crate::rng::hash_words(&[r.node, r.cell as u64, 99]));
        taken.push((r.x, r.y, s));
        s
    };
    let mut t = PixelTree::new(params, &mut jit, &mut trace);
    let v = t.evaluate(params, rule, &mut jit, &mut trace);
    (t, v, taken)
}

fn threshold(delta: f64) -> SplitRule {
    SplitRule::Threshold { delta, means: ImageMeans { luminance: 0.5, g: 1.0 } }
}

#[test]
fn black_pixel_never_splits_even_at_zero() {
    let p = TreeParams::default();
    let (_, v, _) = build(0, &p, threshold(0.0));
    assert_eq!(v.count, 4);
    assert_eq!(v.colour, [0.0; 3]);
}

#[test]
fn noisy_pixel_at_zero_delta_reaches_the_maximum() {
    for (ns, l) in [(4, 4), (16, 2), (4, 0)] {
        let p = TreeParams { node_samples: ns, max_level: l, ..Default::default() };
        let (_, v, taken) = build(3, &p, threshold(0.0));
        assert_eq!(v.count as u64, p.max_count());
        assert_eq!(taken.len() as u64, p.max_count(), "every path traced once");
    }
}

#[test]
fn huge_delta_keeps_the_root() {
    let p = TreeParams::default();
    let (_, v, _) = build(3, &p, threshold(1e300));
    assert_eq!(v.count, 4);
}

#[test]
fn samples_stay_in_their_cells_and_are_reused() {
    let p = TreeParams::default();
    let (_, v, taken) = build(2, &p, threshold(0.0));
    assert!(taken.iter().all(|(x, y, _)| (0.0..1.0).contains(x) && (0.0..1.0).contains(y)));
    // no sample traced twice: the count equals the distinct positions
    let mut pos: Vec<(u64, u64)> = taken.iter().map(|(x, y, _)| (x.to_bits(), y.to_bits())).collect();
    pos.sort();
    pos.dedup();
    assert_eq!(pos.len(), taken.len());
    assert_eq!(v.count as usize, taken.len());
}

#[test]
fn extending_a_tree_equals_building_it_directly() {
    let p = TreeParams::default();
    let (_, direct, _) = build(3, &p, threshold(0.05));
    let mut jit = |node: u64, cell: u32| {
        let h = crate::rng::hash_words(&[node, cell as u64]);
        ((h >> 40) as f32 / (1u64 << 24) as f32, ((h >> 16) & 0xff_ffff) as f32 / (1u64 << 24) as f32)
    };
    let mut trace = |r: &SampleRequest| field(3, r.x, r.y, crate::rng::hash_words(&[r.node, r.cell as u64, 99]));
    let mut t = PixelTree::new(&p, &mut jit, &mut trace);
    t.evaluate(&p, threshold(0.5), &mut jit, &mut trace);
    let before = t.traced();
    let extended = t.evaluate(&p, threshold(0.05), &mut jit, &mut trace);
    assert_eq!(direct, extended);
    assert!(t.traced() >= before);
    // going back up costs nothing
    let after = t.traced();
    t.evaluate(&p, threshold(0.5), &mut jit, &mut trace);
    assert_eq!(t.traced(), after);
}

#[test]
fn split_thresholds_predict_counts() {
    let p = TreeParams::default();
    let means = ImageMeans { luminance: 0.5, g: 1.0 };
    let (t, _, _) = build(3, &p, SplitRule::Full);
    let mut th = Vec::new();
    tree::split_thresholds(&t.summary(), &p, &means, &mut th);
    let curve = crate::sampler::pilot::DeltaCurve::new(th, 1, &p);
    for delta in [0.0, 0.001, 0.01, 0.05, 0.2, 1.0] {
        let (_, v, _) = build(3, &p, SplitRule::Threshold { delta, means });
        assert_eq!(curve.spp(delta), v.count as f64, "δ = {delta}");
    }
}

proptest! {
    #[test]
    fn count_bounded_and_pixel_is_area_weighted_mean(kind in 0u8..4, ns_k in 1u32..=2, l in 0u32..=3, delta in 0.0f64..0.3) {
        let p = TreeParams { node_samples: (2 * ns_k) * (2 * ns_k), max_level: l, ..Default::default() };
        let (_, v, taken) = build(kind, &p, threshold(delta));
        prop_assert!(v.count as u64 <= p.max_count());
        prop_assert!(v.count >= p.node_samples);
        prop_assert_eq!((v.count - p.node_samples) % (3 * p.node_samples), 0);
        // each leaf at level n has area 4⁻ⁿ and holds ns samples, so the
        // area-weighted mean of leaves is Σ_s value_s · 4⁻ⁿ⁽ˢ⁾ / ns; for a
        // constant field it must equal the constant
        if kind == 1 {
            prop_assert!((v.colour[0] - 1.0).abs() < 1e-12);
        }
        prop_assert!(taken.len() as u32 >= v.count);
        prop_assert!(v.colour.iter().all(|c| c.is_finite() && *c >= 0.0));
    }

    #[test]
    fn scaling_radiance_by_powers_of_two_keeps_the_sample_map(e in -20i32..=20, delta in 0.0f64..0.2) {
        let p = TreeParams::default();
        let s = 2f32.powi(e);
        let mut jit = |node: u64, cell: u32| {
            let h = crate::rng::hash_words(&[node, cell as u64]);
            ((h >> 40) as f32 / (1u64 << 24) as f32, ((h >> 16) & 0xff_ffff) as f32 / (1u64 << 24) as f32)
        };
        let run = |scale: f32, jit: &mut dyn FnMut(u64, u32) -> (f32, f32)| {
            let mut trace = |r: &SampleRequest| {
                let mut x = field(3, r.x, r.y, crate::rng::hash_words(&[r.node, r.cell as u64, 99]));
                x.radiance = x.radiance.map(|c| c * scale);
                x
            };
            let means = ImageMeans { luminance: 0.5 * scale as f64, g: 1.0 };
            let mut jit2 = |a, b| jit(a, b);
            let mut t = PixelTree::new(&p, &mut jit2, &mut trace);
            t.evaluate(&p, SplitRule::Threshold { delta, means }, &mut jit2, &mut trace)
        };
        let a = run(1.0, &mut jit);
        let b = run(s, &mut jit);
        prop_assert_eq!(a.count, b.count);
        prop_assert_eq!((a.colour[0] * s as f64).to_bits(), b.colour[0].to_bits());
    }
}
