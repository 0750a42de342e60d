//! Homogeneity defects h ∈ [0, 1] of a node's samples (DESIGN §3.3).
//!
//! Rigau, Feixas and Sbert measure how far a node's samples are from
//! homogeneous by the Shannon entropy of their normalised values (the paper's
//! §3, eqs. 5–8): h = 1 − H/log₂ n is 0 for equal samples and 1 when one
//! sample carries everything. `binary_entropy_defect` uses only the extremes,
//! and `classic_defect` is the Mitchell/Simmons contrast the paper compares
//! against. All are pure functions over a slice; they compute in f64, so
//! scaling every input by a power of two leaves the result bit-identical.
//! Degenerate input (Σx = 0) is perfectly homogeneous: h = 0.

/// Which homogeneity measure a tree sampler uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Criterion {
    /// The paper's Shannon-entropy defect.
    Entropy,
    /// Entropy of the two-point distribution (max, min).
    BinaryEntropy,
    /// Mitchell's contrast (max − min)/(max + min); depth ratio for geometry.
    Classic,
}

impl Criterion {
    pub fn name(self) -> &'static str {
        match self {
            Criterion::Entropy => "entropy",
            Criterion::BinaryEntropy => "binary-entropy",
            Criterion::Classic => "classic",
        }
    }
}

#[inline]
fn clamp01(h: f64) -> f64 {
    if h.is_nan() {
        0.0
    } else {
        h.clamp(0.0, 1.0)
    }
}

/// Shannon entropy defect (the paper): p_j = x_j / Σx,
/// H = −Σ p_j log₂ p_j (0·log 0 = 0), h = 1 − H / log₂ n. Inputs ≥ 0, n ≥ 2.
pub fn entropy_defect(xs: &[f32]) -> f64 {
    let sum: f64 = xs.iter().map(|&x| x as f64).sum();
    if !(sum > 0.0) || xs.len() < 2 {
        return 0.0;
    }
    let mut h = 0.0f64;
    for &x in xs {
        let p = x as f64 / sum;
        if p > 0.0 {
            h -= p * libm::log2(p);
        }
    }
    clamp01(1.0 - h / libm::log2(xs.len() as f64))
}

/// Binary-entropy defect: p = max / (max + min), h = 1 − H₂(p) with
/// H₂(p) = −p log₂ p − (1 − p) log₂(1 − p).
pub fn binary_entropy_defect(xs: &[f32]) -> f64 {
    let (lo, hi) = min_max(xs);
    let s = lo + hi;
    if !(s > 0.0) {
        return 0.0;
    }
    let p = hi / s;
    let q = lo / s;
    let mut h2 = 0.0;
    if p > 0.0 {
        h2 -= p * libm::log2(p);
    }
    if q > 0.0 {
        h2 -= q * libm::log2(q);
    }
    clamp01(1.0 - h2)
}

/// Classic contrast for colour: h = (max − min) / (max + min).
pub fn classic_defect(xs: &[f32]) -> f64 {
    let (lo, hi) = min_max(xs);
    let s = lo + hi;
    if !(s > 0.0) {
        return 0.0;
    }
    clamp01((hi - lo) / s)
}

/// Classic geometry defect from first-hit distances: h_g = 1 − min d / max d,
/// a miss counting as d = ∞ (so hits mixed with misses give 1, all misses 0).
pub fn classic_geometry_defect(depths: &[f32]) -> f64 {
    let misses = depths.iter().filter(|d| !d.is_finite()).count();
    if misses == depths.len() {
        return 0.0;
    }
    if misses > 0 {
        return 1.0;
    }
    let (lo, hi) = min_max(depths);
    if !(hi > 0.0) {
        return 0.0;
    }
    clamp01(1.0 - lo / hi)
}

fn min_max(xs: &[f32]) -> (f64, f64) {
    xs.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &x| (lo.min(x as f64), hi.max(x as f64)))
}

/// The colour defect of `criterion` over one channel's values.
#[inline]
pub fn colour_defect(criterion: Criterion, xs: &[f32]) -> f64 {
    match criterion {
        Criterion::Entropy => entropy_defect(xs),
        Criterion::BinaryEntropy => binary_entropy_defect(xs),
        Criterion::Classic => classic_defect(xs),
    }
}

/// The geometry defect of `criterion`: over g = |cos θ|/d² for the entropy
/// measures, over the distances d for the classic one.
#[inline]
pub fn geometry_defect(criterion: Criterion, g: &[f32], depths: &[f32]) -> f64 {
    match criterion {
        Criterion::Entropy => entropy_defect(g),
        Criterion::BinaryEntropy => binary_entropy_defect(g),
        Criterion::Classic => classic_geometry_defect(depths),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 5e-5
    }

    /// DESIGN §3.3's table of worked values (ns = 4).
    #[test]
    fn worked_values() {
        let rows: [([f32; 4], f64, f64, f64); 6] = [
            ([1.0, 1.0, 1.0, 1.0], 0.0, 0.0, 0.0),
            ([1.0, 0.0, 0.0, 0.0], 1.0, 1.0, 1.0),
            ([1.0, 1.0, 0.0, 0.0], 0.5, 1.0, 1.0),
            ([2.0, 1.0, 1.0, 0.0], 0.25, 1.0, 1.0),
            ([3.0, 1.0, 1.0, 1.0], 0.1038, 0.1887, 0.5),
            ([0.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0),
        ];
        for (xs, e, b, c) in rows {
            assert!(close(entropy_defect(&xs), e), "entropy {xs:?}: {}", entropy_defect(&xs));
            assert!(close(binary_entropy_defect(&xs), b), "binary {xs:?}: {}", binary_entropy_defect(&xs));
            assert!(close(classic_defect(&xs), c), "classic {xs:?}: {}", classic_defect(&xs));
        }
    }

    #[test]
    fn one_hot_among_sixteen() {
        let mut xs = [0.0f32; 16];
        xs[7] = 1e30;
        assert_eq!(entropy_defect(&xs), 1.0);
        // (2, 1, 1, …, 1) of 16: hand-computed H = 3.9411
        let mut ys = [1.0f32; 16];
        ys[0] = 2.0;
        let sum = 17.0f64;
        let h = -(2.0 / sum) * (2.0f64 / sum).log2() - 15.0 * (1.0 / sum) * (1.0f64 / sum).log2();
        assert!(close(entropy_defect(&ys), 1.0 - h / 4.0));
    }

    #[test]
    fn geometry_hits_and_misses() {
        let inf = f32::INFINITY;
        assert_eq!(classic_geometry_defect(&[1.0, 2.0, inf, 1.0]), 1.0);
        assert_eq!(classic_geometry_defect(&[inf; 4]), 0.0);
        assert!(close(classic_geometry_defect(&[1.0, 2.0, 2.0, 4.0]), 0.75));
        // the entropy measures see a miss as g = 0
        assert!(close(geometry_defect(Criterion::Entropy, &[1.0, 1.0, 0.0, 0.0], &[]), 0.5));
    }

    proptest! {
        #[test]
        fn defects_in_unit_interval(xs in proptest::collection::vec(0.0f32..1e6, 4..=16)) {
            for c in [Criterion::Entropy, Criterion::BinaryEntropy, Criterion::Classic] {
                let h = colour_defect(c, &xs);
                prop_assert!((0.0..=1.0).contains(&h), "{c:?} {h}");
            }
            let h = classic_geometry_defect(&xs);
            prop_assert!((0.0..=1.0).contains(&h));
        }

        #[test]
        fn defects_scale_invariant_by_powers_of_two(
            xs in proptest::collection::vec(0.0f32..1e3, 4..=16),
            e in -20i32..=20,
        ) {
            let s = 2f32.powi(e);
            let ys: Vec<f32> = xs.iter().map(|x| x * s).collect();
            for c in [Criterion::Entropy, Criterion::BinaryEntropy, Criterion::Classic] {
                prop_assert_eq!(colour_defect(c, &xs).to_bits(), colour_defect(c, &ys).to_bits());
            }
        }
    }
}
