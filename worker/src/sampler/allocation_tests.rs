//! The allocation's safety net and its guarantees, on synthetic pilots.

use super::*;

/// A pilot whose halves both have mean `m` and variance `var` in every channel.
fn px(m: f32, var: f32) -> PixelStats {
    PixelStats { mean: [[m; 3]; 2], var: [[var; 3]; 2], work: 1.0 }
}

/// A deterministic "random" number in [0, 1) per index.
fn noise_at(i: usize, salt: u64) -> f32 {
    SampleRng::from_hash(hash_words(&[i as u64, salt])).next_f32()
}

/// Pilots whose noise is drawn independently per pixel: neighbours say
/// nothing about a pixel.
fn structure_free(pixels: u32) -> Vec<PixelStats> {
    (0..pixels as usize)
        .map(|i| {
            let a = 0.5 + 2.0 * noise_at(i, 1);
            let mut s = px(0.5, a);
            // the halves disagree as independent halves do
            s.var[1] = [a * (0.5 + noise_at(i, 3)); 3];
            s
        })
        .collect()
}

fn req(w: u32, h: u32, spp: u32) -> Request {
    Request {
        width: w,
        height: h,
        spp,
        score: Score::Variance,
        cost: PathCost::Equal,
        rounding: Rounding::Paths,
        seed: 7,
    }
}

#[test]
fn pilot_size_and_cap() {
    assert_eq!(pilot_samples(16), 16);
    assert_eq!(pilot_samples(64), 32);
    assert_eq!(pilot_samples(66), 32);
    assert_eq!(pilot_samples(70), 34);
    assert_eq!(pilot_samples(256), 128);
    assert_eq!(cap(64), 1024);
}

#[test]
fn pooling_excludes_the_pixel_itself() {
    // 3×3 field, hot centre: the centre's pooled score ignores itself
    let mut v = vec![1.0; 9];
    v[4] = 1e6;
    let s = pooled(&v, 3, 3);
    assert!((s[4] - 1.0).abs() < 1e-12, "{}", s[4]);
    // a corner sees the hot centre with weight g(√2) among its 3 neighbours
    let (g1, g2) = ((-1.0f64 / 32.0).exp(), (-2.0f64 / 32.0).exp());
    // corner (0,0): neighbours (1,0), (0,1) at distance 1, (1,1) at √2, and
    // (2,0), (0,2) at 2, (2,1), (1,2) at √5, (2,2) at √8
    let g = |d2: f64| (-d2 / 32.0).exp();
    let num = 2.0 * g1 + g2 * 1e6 + 2.0 * g(4.0) + 2.0 * g(5.0) + g(8.0);
    let den = 2.0 * g1 + g2 + 2.0 * g(4.0) + 2.0 * g(5.0) + g(8.0);
    assert!((s[0] - (num / den).sqrt()).abs() < 1e-9 * s[0]);
    assert_eq!(pooled(&[5.0], 1, 1), vec![0.0]);
}

#[test]
fn window_weights_are_the_pooled_field_of_ones_bit_for_bit() {
    // below, at and above the (2R + 1)² field; odd and even; wide and tall
    for (w, h) in [(1, 1), (5, 30), (20, 20), (21, 21), (22, 21), (21, 64), (64, 23), (97, 40), (256, 31)] {
        let direct = gaussian_sum_excluding_centre(&vec![1.0; w * h], w, h);
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&window_weights(w, h)), bits(&direct), "{w}×{h}");
    }
}

proptest::proptest! {
    #[test]
    fn window_weights_match_pooling_ones_at_any_size(w in 1usize..80, h in 1usize..80) {
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let direct = gaussian_sum_excluding_centre(&vec![1.0; w * h], w, h);
        proptest::prop_assert_eq!(bits(&window_weights(w, h)), bits(&direct));
    }
}

#[test]
fn noise_without_spatial_structure_falls_back_to_uniform() {
    let (w, h) = (64u32, 64u32);
    let stats = structure_free(w * h);
    let a = allocate(&stats, &[], &req(w, h, 64));
    assert_eq!(a.beta, 0.0, "an uninformative score must not be trusted");
    assert_eq!((a.predicted_relmse, a.predicted_work), (1.0, 1.0), "uniform expects uniform's error");
    let (lo, hi) = (a.extra.iter().min().unwrap(), a.extra.iter().max().unwrap());
    assert!(hi - lo <= 1, "uniform to within rounding: {lo}..{hi}");
}

#[test]
fn strong_structure_is_trusted() {
    // left half noisy, right half clean, the same in both pilot halves
    let (w, h) = (48u32, 32u32);
    let stats: Vec<PixelStats> =
        (0..(w * h) as usize).map(|i| if (i % w as usize) < 24 { px(0.5, 2.0) } else { px(0.5, 0.001) }).collect();
    let a = allocate(&stats, &[], &req(w, h, 64));
    assert!(a.beta >= 0.8, "β = {}", a.beta);
    // half the image nearly noiseless: its paths move to the noisy half,
    // which the cross-validation expects to cut the error well below
    // uniform's, at the same work (paths cost the same without costs)
    assert!(a.predicted_relmse > 0.0 && a.predicted_relmse < 0.8, "{}", a.predicted_relmse);
    assert_eq!(a.predicted_work, 1.0);
    let left = a.extra[5 * w as usize + 2];
    let right = a.extra[5 * w as usize + 45];
    assert!(left > 4 * right.max(1), "noisy side gets more: {left} vs {right}");
}

#[test]
fn the_budget_is_met_exactly() {
    let (w, h) = (40u32, 30u32);
    let stats: Vec<PixelStats> =
        (0..(w * h) as usize).map(|i| px(0.3, 0.05 + (i % 97) as f32 / 50.0 * ((i / 40) % 3) as f32)).collect();
    for spp in [16u32, 17, 33, 64, 200] {
        let a = allocate(&stats, &[], &req(w, h, spp));
        let k = pilot_samples(spp) as u64;
        let total: u64 = a.extra.iter().map(|&e| k + e as u64).sum();
        assert_eq!(total, spp as u64 * (w * h) as u64, "spp {spp}: β {} λ {}", a.beta, a.lambda);
        assert_eq!(a.shortfall, 0.0);
        assert!(a.extra.iter().all(|&e| e <= cap(spp)));
    }
    // a black image: no noise anywhere, the budget spread evenly
    let black = vec![px(0.0, 0.0); (w * h) as usize];
    let a = allocate(&black, &[], &req(w, h, 64));
    assert!(a.extra.iter().all(|&e| e == 32), "{:?}", &a.extra[..4]);
}

#[test]
fn nets_meet_the_budget_exactly_on_complete_nets() {
    let (w, h) = (40u32, 30u32);
    let stats: Vec<PixelStats> =
        (0..(w * h) as usize).map(|i| px(0.3, 0.05 + (i % 97) as f32 / 50.0 * ((i / 40) % 3) as f32)).collect();
    let nets = |spp: u32| Request { rounding: Rounding::Nets, ..req(w, h, spp) };
    for spp in [16u32, 17, 33, 64, 200, 256] {
        let a = allocate(&stats, &[], &nets(spp));
        let k = pilot_samples(spp) as u64;
        let total: u64 = a.extra.iter().map(|&e| k + e as u64).sum();
        assert_eq!(total, spp as u64 * (w * h) as u64, "spp {spp}: β {} λ {}", a.beta, a.lambda);
        assert_eq!(a.shortfall, 0.0);
        // every total is K, a power of two above it or the cap's K + cap,
        // but for the few pixels that made up the last step's difference
        let on_a_net = |n: u64| n == k || n == k + cap(spp) as u64 || (n > k && n.is_power_of_two());
        let off = a.extra.iter().filter(|&&e| !on_a_net(k + e as u64)).count();
        assert!(off * 20 <= a.extra.len(), "spp {spp}: {off} pixels off a net");
    }
    // no information: uniform, and at a power of two every pixel has N
    let a = allocate(&structure_free(64 * 64), &[], &Request { rounding: Rounding::Nets, ..req(64, 64, 64) });
    assert_eq!(a.beta, 0.0);
    assert!(a.extra.iter().all(|&e| e == 32));
}

#[test]
fn a_pixel_never_steers_its_own_count() {
    // perturbing one pixel's pilot moves its count only through the
    // image-wide λ and β, by O(1/pixels)
    let (w, h) = (64u32, 64u32);
    let base: Vec<PixelStats> =
        (0..(w * h) as usize).map(|i| px(0.4, 0.02 + 0.5 * ((i % 64) as f32 / 64.0) * noise_at(i, 9))).collect();
    let p = 33 * 64 + 20;
    let a = allocate(&base, &[], &req(w, h, 64));
    let v = |stats: &[PixelStats]| -> Vec<f64> {
        stats
            .iter()
            .map(|s| noise(s.mean[0].map(f64::from), s.var[0].map(f64::from), [0.0; 3], Score::Variance))
            .collect()
    };
    for hot in [0.0f32, 1e-6, 0.3, 1e6] {
        let mut stats = base.clone();
        stats[p].var = [[hot; 3]; 2];
        // the pixel's own score is exactly unmoved, however wild its pilot
        assert_eq!(pooled(&v(&base), 64, 64)[p], pooled(&v(&stats), 64, 64)[p]);
        if hot <= 0.3 {
            // and within the typical range its count moves only through λ
            // and β: by a path at most, or for nets (whose steps are whole
            // powers of two) not at all here
            let b = allocate(&stats, &[], &req(w, h, 64));
            assert!(a.extra[p].abs_diff(b.extra[p]) <= 1, "hot {hot}: {} -> {}", a.extra[p], b.extra[p]);
            let nets = |r: Request| Request { rounding: Rounding::Nets, ..r };
            let (an, bn) = (allocate(&base, &[], &nets(req(w, h, 64))), allocate(&stats, &[], &nets(req(w, h, 64))));
            assert_eq!(an.extra[p], bn.extra[p], "hot {hot}: nets");
        }
    }
    // while a neighbour's samples do move it
    let mut stats = base.clone();
    stats[p + 1].var = [[1e3; 3]; 2];
    assert!(allocate(&stats, &[], &req(w, h, 64)).extra[p] > a.extra[p] + 5);
}

#[test]
fn extremes_stay_sound() {
    // 1×1 and thin images, one hot pixel, huge values
    let a = allocate(&[px(1.0, 1.0)], &[], &req(1, 1, 64));
    assert_eq!(a.extra, vec![32]);
    let mut thin = vec![px(0.1, 0.01); 100];
    thin[50] = px(1e30, 1e30);
    let a = allocate(&thin, &[], &req(100, 1, 32));
    let total: u64 = a.extra.iter().map(|&e| e as u64 + 16).sum();
    assert_eq!(total, 3200);
    assert!(a.lambda.is_finite() && a.beta.is_finite());
}

#[test]
fn a_path_costs_its_neighbours_work_not_its_own() {
    let pool = Pooling::new(3, 3);
    let mut stats = vec![px(0.5, 0.1); 9];
    stats[4].work = 1e6; // a wild centre: only its neighbours pay for it
    let c = path_costs(&stats, &pool, PathCost::Work);
    assert!((c[4] - (1.0 + PATH_SETUP_COST)).abs() < 1e-12, "{}", c[4]);
    assert!(c[0] > 1e4, "the corner sees the centre: {}", c[0]);
    assert_eq!(path_costs(&stats, &pool, PathCost::Equal), vec![1.0; 9]);
    // a 1×1 image has no neighbours: one test a path, plus the setup
    assert_eq!(path_costs(&[px(0.5, 0.1)], &Pooling::new(1, 1), PathCost::Work), vec![1.0 + PATH_SETUP_COST]);
}

#[test]
fn expensive_paths_get_fewer_extra_paths_for_the_same_noise() {
    // the same noise everywhere in structure (left noisy, right clean), but
    // the top half's paths make 8 BVH tests and the bottom's 1
    let (w, h) = (48u32, 32u32);
    let stats: Vec<PixelStats> = (0..(w * h) as usize)
        .map(|i| {
            let mut s = if (i % w as usize) < 24 { px(0.5, 2.0) } else { px(0.5, 0.001) };
            s.work = if i / (w as usize) < 16 { 8.0 } else { 1.0 };
            s
        })
        .collect();
    let with = |cost| allocate(&stats, &[], &Request { cost, ..req(w, h, 64) });
    let (costed, equal) = (with(PathCost::Work), with(PathCost::Equal));
    let (top, bottom) = (4 * w as usize + 2, 28 * w as usize + 2);
    // equal costs: the two noisy quarters are alike
    assert!(equal.extra[top].abs_diff(equal.extra[bottom]) <= 1, "{} vs {}", equal.extra[top], equal.extra[bottom]);
    // costed: n ∝ 1/√c, so the cheap quarter's total is √(9/2) ≈ 2.1× the dear one's
    let ratio = (32 + costed.extra[bottom]) as f64 / (32 + costed.extra[top]) as f64;
    assert!(ratio > 2.0 && ratio < 3.0, "{ratio}");
    assert!(costed.beta > 0.0);
    for a in [&costed, &equal] {
        assert_eq!(a.extra.iter().map(|&e| e as u64 + 32).sum::<u64>(), 64 * (w * h) as u64, "the budget is paths");
    }
}

#[test]
fn structure_free_noise_with_uneven_costs_moves_paths_to_the_cheap_side() {
    // the noise says nothing, but the left half's paths make 10 BVH tests
    // and the right's none: at equal work the cheap side should take more
    // (n ∝ 1/√c), and the cross-validation should see that
    let (w, h) = (64u32, 64u32);
    let mut stats = structure_free(w * h);
    for (i, s) in stats.iter_mut().enumerate() {
        s.work = if (i % 64) < 32 { 10.0 } else { 0.0 };
    }
    let a = allocate(&stats, &[], &Request { cost: PathCost::Work, ..req(w, h, 64) });
    assert!(a.beta > 0.0, "β = {}", a.beta);
    let side = |left: bool| {
        let px: Vec<u64> = (0..(w * h) as usize)
            .filter(|i| ((i % 64) < 32) == left && (i % 64).abs_diff(32) > 12)
            .map(|i| a.extra[i] as u64)
            .collect();
        px.iter().sum::<u64>() as f64 / px.len() as f64
    };
    assert!(side(false) > 2.0 * side(true), "cheap {} vs dear {}", side(false), side(true));
    // with equal costs the same noise stays uniform
    let e = allocate(&stats, &[], &req(w, h, 64));
    assert_eq!(e.beta, 0.0);
}

#[test]
fn the_gate_keeps_beta_only_as_far_as_its_gain_pays_for_the_time() {
    // the left half twice as noisy as the right, and its paths make 8
    // BVH tests to the right's 1: n ∝ s moves paths left for a 3 % lower
    // relMSE at equal paths, but 11 % more work
    let (w, h) = (48u32, 32u32);
    let field = |dear_noise: bool| -> Vec<PixelStats> {
        (0..(w * h) as usize)
            .map(|i| {
                let noisy = (i % w as usize) < 24;
                let mut s = if noisy { px(0.5, 2.0) } else { px(0.5, 1.0) };
                s.work = if noisy == dear_noise { 8.0 } else { 1.0 };
                s
            })
            .collect()
    };
    let with = |stats: &[PixelStats], cost| allocate(stats, &[], &Request { cost, ..req(w, h, 64) });
    let dear = field(true);
    let (equal, gate) = (with(&dear, PathCost::Equal), with(&dear, PathCost::Gate));
    assert_eq!(equal.beta, 1.0);
    assert!(gate.beta < equal.beta, "gate β {} against {}", gate.beta, equal.beta);
    assert_eq!(gate.extra.iter().map(|&e| e as u64 + 32).sum::<u64>(), 64 * (w * h) as u64, "the budget is paths");
    // cheap noise: the score's paths cost less than uniform's, so the gate
    // has nothing to take back
    let cheap = field(false);
    assert_eq!(with(&cheap, PathCost::Gate).beta, with(&cheap, PathCost::Equal).beta);
    // no information: uniform, whatever the costs
    let mut flat = structure_free(w * h);
    flat.iter_mut().enumerate().for_each(|(i, s)| s.work = (i % 5) as f32);
    assert_eq!(with(&flat, PathCost::Gate).beta, 0.0);
}

#[test]
fn headroom_on_hand_computed_fields() {
    // no structure to exploit: uniform is the best there is
    assert!((headroom(&[0.3; 64], &[0.3; 64], (8, 8), 64, true, 1.0) - 1.0).abs() < 1e-12);
    assert!((headroom(&[0.3; 64], &[0.3; 64], (8, 8), 64, false, 1.0) - 1.0).abs() < 1e-12);
    assert_eq!(headroom(&[0.0; 16], &[0.0; 16], (4, 4), 64, true, 1.0), 1.0, "an error-free image");
    // half the pixels 4× the error: weights 1 and 2, λ·(1 + 2) = 2·64, so
    // n = 128/3 and 256/3 (both above K = 32), and the ratio is
    // (1·64/(128/3) + 4·64/(256/3)) / (1 + 4) = (1.5 + 3) / 5 = 0.9
    let two: Vec<f64> = (0..64).map(|i| if i % 2 == 0 { 1.0 } else { 4.0 }).collect();
    assert!((headroom(&two, &two, (8, 8), 64, false, 1.0) - 0.9).abs() < 1e-12);
    // the floor binds: one pixel in 64 with all the error gets at most
    // K + cap, the rest keep K
    let mut one = vec![0.0; 64];
    one[9] = 1.0;
    let want = 64.0 / (32.0 + cap(64) as f64);
    assert!((headroom(&one, &one, (8, 8), 64, false, 1.0) - want).abs() < 1e-12);
    // pooling spreads a region's weight over its border: less than the
    // unpooled gain on a checker, where neighbours carry no information
    assert!((headroom(&two, &two, (8, 8), 64, true, 1.0) - 1.0).abs() < 0.05);
    // faster convergence (rate 2): n ∝ e^(1/3), weights 1 and 4^(1/3), and
    // the ratio Σ e·(64/n)² / Σ e; more gain than at rate 1 here
    let r = 4f64.powf(1.0 / 3.0);
    let (n1, n2) = (128.0 / (1.0 + r), 128.0 * r / (1.0 + r));
    let want2 = ((64.0 / n1).powi(2) + 4.0 * (64.0 / n2).powi(2)) / 5.0;
    assert!((headroom(&two, &two, (8, 8), 64, false, 2.0) - want2).abs() < 1e-12);
    assert!(want2 < 0.9);
    // counts guided by the wrong field: the checker's phase swapped sends
    // the paths to the quiet pixels, worse than uniform
    let swapped: Vec<f64> = two.iter().map(|&e| 5.0 - e).collect();
    assert!(headroom(&swapped, &two, (8, 8), 64, false, 1.0) > 1.0);
}

#[test]
fn the_spread_score_follows_the_estimators_error_not_the_paths_variance() {
    // left half: paths that vary a lot but whose sub-estimates agree (noise
    // the stratification removes); right half: quieter paths whose halves
    // and quarters disagree. The variance score sends the extra paths left,
    // spread right.
    let (w, h) = (64u32, 32u32);
    let pixel = |i: u32, spread: bool| {
        let left = i % w < w / 2;
        let d = if left { 0.0 } else { 0.1 * (0.5 + noise_at(i as usize, 5)) };
        let mut s = px(0.5, if left { 1.0 } else { 0.1 });
        s.mean = [[0.5 + d; 3], [0.5 - d; 3]];
        if spread {
            // what unpack makes of quarters 2d apart: 16 paths a half
            let v = spread_variance(0.0, 2.0 * d as f64, 16.0) as f32;
            s.var = [[v; 3]; 2];
        }
        s
    };
    let stats = |spread: bool| (0..w * h).map(|i| pixel(i, spread)).collect::<Vec<_>>();
    let mean_extra = |a: &Allocation, left: bool| {
        let xs: Vec<f64> =
            (0..(w * h) as usize).filter(|&p| (p as u32 % w < w / 2) == left).map(|p| a.extra[p] as f64).collect();
        xs.iter().sum::<f64>() / xs.len() as f64
    };
    let variance = allocate(&stats(false), &[], &req(w, h, 64));
    let spread = allocate(&stats(true), &[], &Request { score: Score::Spread, ..req(w, h, 64) });
    assert!(variance.beta > 0.5 && mean_extra(&variance, true) > 2.0 * mean_extra(&variance, false));
    assert!(spread.beta > 0.5 && mean_extra(&spread, false) > 2.0 * mean_extra(&spread, true), "{spread:?}");
    // both meet the budget exactly
    for a in [&variance, &spread] {
        let total: u64 = a.extra.iter().map(|&e| e as u64).sum();
        assert_eq!(total, 32 * (w * h) as u64);
    }
}

#[test]
fn path_cost_names_parse_and_the_old_one_says_what_replaced_it() {
    for c in [PathCost::Equal, PathCost::Gate, PathCost::Work] {
        assert_eq!(PathCost::parse(c.name()), Ok(c));
    }
    let e = PathCost::parse("vertices").unwrap_err();
    assert!(e.contains("`work`") && e.contains("BVH tests"), "{e}");
    let e = PathCost::parse("time").unwrap_err();
    assert!(e.contains("equal, gate or work"), "{e}");
}
