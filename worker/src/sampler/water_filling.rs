//! Water filling (DESIGN §3 "Adaptive allocation", step 5): the λ at which
//! the pixels' extra paths e_p = clip(λ·target_p − K, 0, cap) meet the
//! budget, first as a continuous sum, then on the exact integer total of
//! the stochastically rounded counts. Pure functions on plain slices.

use std::borrow::Cow;

/// Extra paths for weight `target` at λ.
#[inline]
pub(super) fn extra(lambda: f64, target: f64, k: f64, cap: f64) -> f64 {
    (lambda * target - k).clamp(0.0, cap)
}

/// How a pixel's real number of paths becomes a whole one.
///
/// Under QMC a pixel's error need not fall with every path: its paths are
/// a padded Owen-scrambled Sobol sequence, whose first 2^m points form a
/// complete net and whose points in between only a partial one, so where
/// QMC works well the error falls in steps at the powers of two (uniform on
/// `holdout-13`, an open scene: 320 paths gave *more* relMSE than 256, 384
/// barely less, 512 half; BENCHMARKS.md §21). Rounding each pixel's total
/// to a power of two, up with the probability that keeps its mean, spends
/// the same budget on complete nets only. It costs variance in the counts
/// (E[1/n] of 256-or-512 is 12.5 % above 1/384), which rooms, where paths
/// are long and QMC gains less, measured as 3–7 % more error: so whole
/// paths stay the default.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Rounding {
    /// To whole paths: up with probability equal to the fraction. Every
    /// path counts when they are independent (`--sequence random`).
    Paths,
    /// The pixel's total K + e to one of the totals at which its paths
    /// form complete nets, the pilot's K and the powers of two above it
    /// (and K + cap, the most a pixel may take), up with the probability
    /// that keeps the mean.
    Nets,
}

impl Rounding {
    pub fn name(self) -> &'static str {
        match self {
            Rounding::Paths => "paths",
            Rounding::Nets => "nets",
        }
    }
    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "paths" => Ok(Rounding::Paths),
            "nets" => Ok(Rounding::Nets),
            o => Err(format!("unknown --rounding {o:?}; choose nets or paths")),
        }
    }

    /// Extra paths `e` ∈ [0, cap] rounded with the pixel's own number
    /// `u` ∈ [0, 1). Never falls as `e` grows, for any `u`.
    #[inline]
    pub(super) fn round(self, e: f64, u: f64, k: f64, cap: f64) -> u32 {
        match self {
            Rounding::Paths => {
                // e is in [0, cap]: truncation is its floor (x86-64's
                // baseline has no floor instruction, and this runs for
                // every pixel at every step)
                let base = e as u32;
                base + (u < e - base as f64) as u32
            }
            Rounding::Nets => {
                let (lo, hi) = net_totals(k + e, k, k + cap);
                let up = hi > lo && u < (k + e - lo) / (hi - lo);
                ((if up { hi } else { lo }) - k) as u32
            }
        }
    }

    /// The count a pixel given `e` extra paths has on average as the
    /// relMSE sees it, 1 / E[1/n]: K + e itself for whole paths, the
    /// harmonic mean of the two net totals for nets (the
    /// cross-validation's predicted relMSE of a pixel is var / this).
    #[inline]
    pub(super) fn harmonic_count(self, e: f64, k: f64, cap: f64) -> f64 {
        let n = k + e;
        match self {
            Rounding::Paths => n,
            Rounding::Nets => {
                let (lo, hi) = net_totals(n, k, k + cap);
                if hi > lo {
                    let f = (n - lo) / (hi - lo);
                    1.0 / ((1.0 - f) / lo + f / hi)
                } else {
                    lo
                }
            }
        }
    }
}

/// The net totals around `n` ∈ [k, top]: the largest of K and the powers
/// of two above it that is ≤ n, and the next one (or `top`, the cap).
#[inline]
fn net_totals(n: f64, k: f64, top: f64) -> (f64, f64) {
    // the largest power of two ≤ x (x ≥ 1): x's exponent, mantissa zeroed
    let floor_pow2 = |x: f64| f64::from_bits(x.to_bits() & 0xfff0_0000_0000_0000);
    let lo = floor_pow2(n.max(1.0)).max(k).min(top);
    (lo, (floor_pow2(lo.max(1.0)) * 2.0).min(top))
}

/// [`extra`] rounded by `rounding` with the pixel's own number `u`.
#[inline]
pub(super) fn count(lambda: f64, target: f64, u: f64, k: f64, cap: f64, rounding: Rounding) -> u32 {
    rounding.round(extra(lambda, target, k, cap), u, k, cap)
}

/// The target of a pixel with score s: (1 − β)·mean(s) + β·s. One
/// expression wherever a target is needed, so that every caller gets the
/// same bits without keeping a vector of targets per β.
#[derive(Clone, Copy)]
pub(super) struct Blend {
    mean: f64,
    beta: f64,
}

impl Blend {
    pub(super) fn of(mean: f64, beta: f64) -> Self {
        Self { mean, beta }
    }
    #[inline]
    pub(super) fn target(self, s: f64) -> f64 {
        (1.0 - self.beta) * self.mean + self.beta * s
    }
}

/// The values largest first, in `f64::total_cmp`'s order: the order in
/// which pixels start taking extra paths as λ grows, and (since every
/// pixel saturates at the same multiple of its start) stop. Only the
/// values are needed, not which pixel holds them (equal values are the
/// same bits, so their order among themselves changes nothing that is
/// computed from the sequence), so the sort moves 8-byte keys alone, in
/// O(pixels) with a radix sort: a comparison sort was a fifth of the
/// allocation, and a radix sort of (key, index) pairs still a tenth.
pub(super) fn descending(values: &[f64]) -> Cow<'_, [f64]> {
    // total_cmp's order as an unsigned key: negative values have every bit
    // but the sign flipped, then the sign bit is flipped; inverted (!) so
    // that ascending keys are descending values. The map is its own
    // inverse up to the final `!`, so the values come back bit for bit.
    let flip = |b: u64| b ^ ((((b as i64) >> 63) as u64) >> 1);
    let first = values.first().map(|v| v.to_bits());
    if values.iter().all(|v| Some(v.to_bits()) == first) {
        // one value everywhere (β = 0 gives every pixel mean(s)): already
        // sorted, and no copy
        return Cow::Borrowed(values);
    }
    let mut keys: Vec<u64> = values.iter().map(|v| !(flip(v.to_bits()) ^ (1 << 63))).collect();
    radsort::sort(&mut keys);
    Cow::Owned(keys.into_iter().map(|k| f64::from_bits(flip(!k ^ (1 << 63)))).collect())
}

/// λ with mean_p extra(λ, target_p) = `want` (continuous), exactly: the
/// sum is piecewise linear in λ with breaks where a pixel starts (λ = K/t)
/// and where it reaches the cap (λ = (K + cap)/t); walking the breaks in
/// order finds the segment, O(pixels) once sorted ([`descending`]). When
/// the cap keeps the budget out of reach, the λ at which every pixel is
/// capped.
pub(super) fn solve_continuous(targets: &[f64], k: f64, cap: f64, want: f64) -> f64 {
    // β = 1 around a mean of 0 maps every finite target to itself exactly
    solve_sorted(&descending(targets), Blend::of(0.0, 1.0), k, cap, want)
}

/// [`solve_continuous`] over scores already in descending order, mapped to
/// targets by `blend` (increasing in the score, so the order holds for the
/// targets and the positive ones are a prefix).
pub(super) fn solve_sorted(sorted: &[f64], blend: Blend, k: f64, cap: f64, want: f64) -> f64 {
    let goal = want * sorted.len() as f64;
    let n_live = sorted.partition_point(|&s| blend.target(s) > 0.0);
    let target = |i: usize| blend.target(sorted[i]);
    if n_live == 0 || goal <= 0.0 {
        return 0.0;
    }
    // f(λ) = λ·slope − K·active + cap·saturated
    let (mut slope, mut active, mut saturated) = (0.0f64, 0.0f64, 0.0f64);
    let (mut ia, mut ib) = (0usize, 0usize);
    let f = |l: f64, slope: f64, active: f64, saturated: f64| l * slope - k * active + cap * saturated;
    let start = |i: usize| k / target(i);
    let stop = |i: usize| (k + cap) / target(i);
    while ib < n_live {
        // starts come first on a tie: a pixel saturates only after it started
        let (at, is_start) = if ia < n_live && start(ia) <= stop(ib) { (start(ia), true) } else { (stop(ib), false) };
        if slope > 0.0 && f(at, slope, active, saturated) >= goal {
            return (goal + k * active - cap * saturated) / slope;
        }
        if is_start {
            slope += target(ia);
            active += 1.0;
            ia += 1;
        } else {
            slope -= target(ib);
            active -= 1.0;
            saturated += 1.0;
            ib += 1;
        }
    }
    stop(n_live - 1)
}

/// The λ whose rounded counts ([`count`] with the pixels' numbers `u`) sum
/// to `goal`, or come nearest: bisection on the integer total, starting
/// around the continuous solution `l0`. A whole number of paths per pixel
/// cannot hit every real total, so the budget is met on the integers.
pub(super) fn solve_integer(
    targets: &[f64],
    u: &[f64],
    (k, cap, rounding): (f64, f64, Rounding),
    goal: u64,
    l0: f64,
) -> f64 {
    use rayon::prelude::*;
    let at = |l: f64, p: usize| count(l, targets[p], u[p], k, cap, rounding);
    // integer sums: the same total in any order, so in parallel
    let total = |l: f64| -> u64 { (0..targets.len()).into_par_iter().map(|p| at(l, p) as u64).sum() };
    let (mut lo, mut hi) = bracket(&total, goal, l0);
    // Counts never fall as λ grows (λ·t is monotone for t ≥ 0, and so is
    // floor(e) + [u < e − floor(e)] in e), so inside [lo, hi] only pixels
    // whose counts differ at the two ends can move the total: each step
    // re-counts those alone, and its total is exactly the whole image's.
    // (Both roundings are monotone in e: [`Rounding::round`].)
    let (mut t_lo, mut t_hi) = (total(lo), total(hi));
    let mut live: Vec<(u32, u32, u32)> = (0..targets.len())
        .into_par_iter()
        .filter_map(|p| {
            let (a, b) = (at(lo, p), at(hi, p));
            (a != b).then_some((p as u32, a, b))
        })
        .collect();
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        let counts: Vec<u32> = live.iter().map(|&(p, _, _)| at(mid, p as usize)).collect();
        let gained: u64 = live.iter().zip(&counts).map(|(&(_, a, _), &c)| c.saturating_sub(a) as u64).sum();
        let t_mid = t_lo + gained;
        if t_mid < goal {
            (lo, t_lo) = (mid, t_mid);
            live.iter_mut().zip(&counts).for_each(|(e, &c)| e.1 = c);
        } else {
            (hi, t_hi) = (mid, t_mid);
            live.iter_mut().zip(&counts).for_each(|(e, &c)| e.2 = c);
        }
        live.retain(|e| e.1 != e.2);
    }
    if t_hi.abs_diff(goal) <= t_lo.abs_diff(goal) {
        hi
    } else {
        lo
    }
}

/// Makes the counts sum to `goal` when the λ nearest it missed by less
/// than one pixel's largest step (`step`: net totals jump by up to a power
/// of two, so the nearest λ can miss by that much; whole paths miss only
/// where the cap binds): one path more (or less) for as many pixels,
/// spread evenly over the image, only where the pixel can take (give) one.
/// A larger miss is the cap's, and is left for the caller to report.
/// Which pixels move depends on the image's totals alone, not on any
/// pixel's own paths. Returns the total the counts then spend.
pub(super) fn settle(extra: &mut [u32], targets: &[f64], goal: u64, cap: u32, step: u64) -> u64 {
    let spent: u64 = extra.iter().map(|&e| e as u64).sum();
    let (mut left, up) = (spent.abs_diff(goal), spent < goal);
    if left == 0 || left > step {
        return spent;
    }
    let stride = (extra.len() as u64 / left).max(1) as usize;
    // evenly first; a second sweep, pixel by pixel, takes what it could not
    for every in [stride, 1] {
        for (e, &t) in extra.iter_mut().zip(targets).step_by(every) {
            if left == 0 {
                return goal;
            }
            if up && t > 0.0 && *e < cap {
                *e += 1;
                left -= 1;
            } else if !up && *e > 0 {
                *e -= 1;
                left -= 1;
            }
        }
    }
    // what neither sweep could place (no pixel could take or give one)
    if up {
        goal - left
    } else {
        goal + left
    }
}

/// λs around `l0` whose totals bracket `goal`: ±10 %, widened by halving
/// and doubling (a cap that keeps the goal out of reach stops after 64
/// doublings).
fn bracket(total: &dyn Fn(f64) -> u64, goal: u64, l0: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (l0 * 0.9, l0 * 1.1 + 1e-9);
    let mut guard = 0;
    while total(hi) < goal && guard < 64 {
        hi *= 2.0;
        guard += 1;
    }
    while total(lo) > goal && lo > 0.0 {
        lo *= 0.5;
        if lo < 1e-300 {
            lo = 0.0;
        }
    }
    (lo, hi)
}

/// λ with mean_p extra(λ, target_p) = `want` (continuous), by bisection:
/// the reference the exact solver is tested against.
#[cfg(test)]
pub(super) fn solve_continuous_bisection(targets: &[f64], k: f64, cap: f64, want: f64) -> f64 {
    let mean = |l: f64| targets.iter().map(|&t| extra(l, t, k, cap)).sum::<f64>() / targets.len().max(1) as f64;
    let avg = targets.iter().sum::<f64>() / targets.len().max(1) as f64;
    let guess = if avg > 0.0 { (k + want) / avg } else { 1.0 };
    let (mut lo, mut hi) = (0.0f64, guess.max(f64::MIN_POSITIVE));
    let mut guard = 0;
    while mean(hi) < want && guard < 2000 {
        lo = hi;
        hi *= 2.0;
        guard += 1;
    }
    for _ in 0..48 {
        let mid = 0.5 * (lo + hi);
        if mean(mid) < want {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    hi
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{hash_words, SampleRng};

    fn at(i: usize, salt: u64) -> f64 {
        SampleRng::from_hash(hash_words(&[i as u64, salt])).next_f32() as f64
    }

    /// The reference: bisection that counts every pixel at every step
    /// (the bracket is shared: the steps inside it are what is tested).
    fn solve_integer_by_recounting(
        targets: &[f64],
        u: &[f64],
        k: f64,
        cap: f64,
        goal: u64,
        l0: f64,
        r: Rounding,
    ) -> f64 {
        let total = |l: f64| -> u64 { targets.iter().zip(u).map(|(&t, &u)| count(l, t, u, k, cap, r) as u64).sum() };
        let (mut lo, mut hi) = bracket(&total, goal, l0);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if total(mid) < goal {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        if total(hi).abs_diff(goal) <= total(lo).abs_diff(goal) {
            hi
        } else {
            lo
        }
    }

    #[test]
    fn the_exact_lambda_agrees_with_bisection() {
        // spread targets, zeros and a cap that binds for some pixels
        for (salt, want, cap) in [(1u64, 20.0, 100.0), (2, 90.0, 100.0), (3, 5.0, 10.0), (4, 300.0, 200.0)] {
            let targets: Vec<f64> =
                (0..5000).map(|i| if i % 7 == 0 { 0.0 } else { at(i, salt).powi(3) * 10.0 }).collect();
            let exact = solve_continuous(&targets, 32.0, cap, want);
            let reference = solve_continuous_bisection(&targets, 32.0, cap, want);
            let mean = |l: f64| targets.iter().map(|&t| extra(l, t, 32.0, cap)).sum::<f64>() / targets.len() as f64;
            let live = targets.iter().filter(|&&t| t > 0.0).count() as f64 / targets.len() as f64;
            if cap * live >= want {
                assert!((exact - reference).abs() <= 1e-9 * reference, "{salt}: {exact} vs {reference}");
                assert!((mean(exact) - want).abs() <= 1e-9 * want, "{salt}: mean {} for {want}", mean(exact));
            } else {
                // out of reach: every pixel that can take paths is capped
                assert!((mean(exact) - cap * live).abs() <= 1e-9 * cap, "{salt}: {}", mean(exact));
            }
        }
        assert_eq!(solve_continuous(&[0.0, 0.0], 16.0, 10.0, 5.0), 0.0, "nothing to weight");
    }

    #[test]
    fn the_radix_order_is_the_comparison_order_bit_for_bit() {
        // many ties, zeros of both signs, negatives, huge, tiny and
        // subnormal values, infinities
        let mut targets: Vec<f64> = (0..5000).map(|i| (at(i, 9) * 8.0).floor() * 0.25).collect();
        targets.extend([0.0, -0.0, 1e300, 1e-300, 0.0, -2.5, -1e-310, 5e-324, f64::INFINITY, f64::NEG_INFINITY]);
        let mut want = targets.clone();
        want.sort_by(|a, b| b.total_cmp(a));
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&descending(&targets)), bits(&want));
        assert_eq!(bits(&descending(&[3.0; 7])), bits(&[3.0; 7]), "one value");
        assert!(descending(&[]).is_empty());
    }

    proptest::proptest! {
        /// Any bit patterns (NaNs of both signs, infinities, subnormals,
        /// both zeros, repeats): the radix sort gives the comparison sort's
        /// sequence bit for bit.
        #[test]
        fn the_radix_order_is_the_comparison_order_for_any_bits(
            bits in proptest::collection::vec(proptest::prelude::any::<u64>(), 0..300),
            repeat in 0usize..4,
        ) {
            let mut values: Vec<f64> = bits.iter().map(|&b| f64::from_bits(b)).collect();
            let copies: Vec<f64> = values.iter().take(repeat * 20).copied().collect();
            values.extend(copies);
            let mut want = values.clone();
            want.sort_by(|a, b| b.total_cmp(a));
            let got: Vec<u64> = descending(&values).iter().map(|x| x.to_bits()).collect();
            proptest::prop_assert_eq!(got, want.iter().map(|x| x.to_bits()).collect::<Vec<_>>());
        }
    }

    #[test]
    fn counts_never_fall_as_lambda_grows() {
        // K = 16 with the cap at 100 (a top total of 116, not a power of
        // two) and K = 24 (not one either) with 1000
        for (r, k, cap) in
            [(Rounding::Paths, 16.0, 100.0), (Rounding::Nets, 16.0, 100.0), (Rounding::Nets, 24.0, 1000.0)]
        {
            for p in 0..2000 {
                let (t, u) = (at(p, 1) * 4.0, at(p, 2));
                let mut last = 0;
                for i in 0..400 {
                    let c = count(i as f64 * 0.37 * cap / 100.0, t, u, k, cap, r);
                    assert!(c >= last, "{r:?} pixel {p} at step {i}: {c} after {last}");
                    assert!(c as f64 <= cap);
                    last = c;
                }
            }
        }
    }

    /// Hand-computed: K = 32, cap = 1024 (totals 32, 64, 128, …, 1024 and
    /// the cap's 1056). 48 paths in all lie halfway between 32 and 64.
    #[test]
    fn nets_round_a_total_between_the_powers_of_two_around_it() {
        let (k, cap) = (32.0, 1024.0);
        let nets = |e: f64, u: f64| Rounding::Nets.round(e, u, k, cap);
        assert_eq!((nets(16.0, 0.49), nets(16.0, 0.51)), (32, 0), "48: up to 64 below u = 0.5");
        assert_eq!((nets(0.0, 0.0), nets(32.0, 0.99), nets(96.0, 0.0)), (0, 32, 96), "totals on a net stay");
        assert_eq!((nets(224.0, 0.2), nets(224.0, 0.9)), (224, 224), "256 is a net");
        assert_eq!((nets(288.0, 0.24), nets(288.0, 0.26)), (480, 224), "320: up to 512 with probability 1/4");
        assert_eq!((nets(1008.0, 0.49), nets(1008.0, 0.51), nets(cap, 0.999)), (1024, 992, 1024), "the cap's 1056");
        // 1/E[1/n]: 48 → 1/((1/32 + 1/64)/2) = 128/3; on a net, n
        let harmonic = |e: f64| Rounding::Nets.harmonic_count(e, k, cap);
        assert!((harmonic(16.0) - 128.0 / 3.0).abs() < 1e-12);
        assert_eq!((harmonic(32.0), harmonic(cap)), (64.0, 1056.0));
        assert_eq!(Rounding::Paths.harmonic_count(16.0, k, cap), 48.0);
        // a K that is not a power of two (spp 100): 50, then 64, 128, …
        assert_eq!(
            (Rounding::Nets.round(7.0, 0.49, 50.0, 1600.0), Rounding::Nets.round(7.0, 0.51, 50.0, 1600.0)),
            (14, 0)
        );
    }

    #[test]
    fn settling_meets_the_goal_only_for_a_rounding_miss() {
        let targets = vec![1.0; 100];
        let mut extra = vec![64u32; 100];
        assert_eq!(settle(&mut extra, &targets, 6400 + 7, 1024, 1056), 6407);
        assert_eq!(extra.iter().map(|&e| e as u64).sum::<u64>(), 6407);
        assert_eq!(extra.iter().filter(|&&e| e == 65).count(), 7, "one path each, for seven pixels");
        assert!(extra[0] == 65 && extra[14] == 65 && extra[1] == 64, "spread at a stride of 100 / 7");
        assert_eq!(settle(&mut extra, &targets, 6400 - 3, 1024, 1056), 6397);
        assert_eq!(extra.iter().map(|&e| e as u64).sum::<u64>(), 6397);
        // a miss larger than a step is the cap's: left alone
        let mut capped = vec![1024u32; 100];
        assert_eq!(settle(&mut capped, &targets, 200_000, 1024, 1056), 102_400, "the capped total");
        assert!(capped.iter().all(|&e| e == 1024));
        // no pixel that takes no paths (target 0) is given one
        let mut some = vec![0u32, 10, 0, 10];
        assert_eq!(settle(&mut some, &[0.0, 1.0, 0.0, 1.0], 23, 1024, 1056), 23);
        assert_eq!(some, [0, 12, 0, 11]);
    }

    /// The mean of a rounded count is the real count it rounds, for either
    /// rounding: the budget is kept on average before λ is solved on the
    /// integers.
    #[test]
    fn rounding_keeps_the_mean() {
        for r in [Rounding::Paths, Rounding::Nets] {
            for e in [0.0, 3.7, 16.0, 100.0, 250.5, 700.0, 1023.0] {
                let n = 20_000;
                let mean = (0..n).map(|i| r.round(e, (i as f64 + 0.5) / n as f64, 32.0, 1024.0) as f64).sum::<f64>()
                    / n as f64;
                assert!((mean - e).abs() < 0.05, "{r:?} {e}: mean {mean}");
            }
        }
    }

    #[test]
    fn recounting_only_the_undecided_pixels_gives_the_same_lambda() {
        // zeros, a cap that binds for some, a far-off start and an
        // unreachable goal
        for (salt, goal_per, cap, l0) in
            [(1u64, 20.0, 100.0, 10.0), (2, 90.0, 100.0, 3.0), (3, 5.0, 10.0, 1e3), (4, 300.0, 200.0, 50.0)]
        {
            let targets: Vec<f64> =
                (0..3000).map(|i| if i % 7 == 0 { 0.0 } else { at(i, salt).powi(3) * 10.0 }).collect();
            let u: Vec<f64> = (0..3000).map(|i| at(i, salt + 100)).collect();
            let goal = (goal_per * targets.len() as f64) as u64;
            for r in [Rounding::Paths, Rounding::Nets] {
                let fast = solve_integer(&targets, &u, (32.0, cap, r), goal, l0);
                let slow = solve_integer_by_recounting(&targets, &u, 32.0, cap, goal, l0, r);
                assert_eq!(fast.to_bits(), slow.to_bits(), "{salt} {r:?}: {fast} vs {slow}");
            }
        }
    }
}
