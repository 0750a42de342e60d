//! All-dimension quasi-Monte Carlo: a padded, Owen-scrambled Sobol
//! (0,2)-sequence for every dimension a path draws after its pixel position
//! (light choice, light point, BSDF direction, roulette, lobe — at every
//! vertex).
//!
//! Each *slot* (one 1-D or 2-D decision of one vertex) gets its own
//! 64-bit seed hashed from the path's stream (job seed, pixel, tree node)
//! and the slot number. A slot's point for sample index i is
//!
//! 1. the index shuffled by a nested uniform (Owen) permutation of its bits,
//!    so that the first 2^m indices map onto one aligned block of 2^m
//!    Sobol points — a (0,m,2)-net whatever the shuffle — and different slots
//!    visit their strata in independent orders (this is the "padding":
//!    without it, slots that share an index would be correlated);
//! 2. Sobol point (dimension 0, dimension 1) of the shuffled index;
//! 3. each coordinate Owen-scrambled with its own seed, which keeps the net
//!    and makes every point uniform on [0,1)², so any estimator stays
//!    unbiased for any count, not only powers of two.
//!
//! The permutations are hash-based (Laine–Karras style: additions and
//! multiplications only carry towards higher bits, so in the bit-reversed
//! domain every output digit depends only on more significant input
//! digits, which is what Owen scrambling requires). Integer-only, so the same
//! bits come out on every machine (DESIGN §4).

use crate::rng::mix64;

/// A hash-based permutation of `x` in which bit j of the result depends only
/// on bits 0..=j of `x` (a bijection for any seed).
#[inline(always)]
fn lk_permute(mut x: u32, seed: u32) -> u32 {
    x ^= x.wrapping_mul(0x3d20_adea);
    x = x.wrapping_add(seed);
    x = x.wrapping_mul((seed >> 16) | 1);
    x ^= x.wrapping_mul(0x0552_6c56);
    x ^= x.wrapping_mul(0x53a2_2864);
    x
}

/// Owen scrambling of a 32-bit binary fraction: digit k (from the most
/// significant) is flipped by a function of digits 1..k−1 only.
#[inline(always)]
pub fn owen_scramble(v: u32, seed: u32) -> u32 {
    lk_permute(v.reverse_bits(), seed).reverse_bits()
}

/// The generator matrix of Sobol dimension 1 applied to each byte of the
/// index and bit-reversed (Pascal's matrix mod 2 is linear over GF(2), so a
/// point is the XOR of four table entries). Reversed because the scramble
/// that follows works in the reversed domain.
const SOBOL1_REVERSED: [[u32; 256]; 4] = sobol1_tables();

const fn sobol1_tables() -> [[u32; 256]; 4] {
    let mut columns = [0u32; 32];
    let mut v = 1u32 << 31;
    let mut k = 0;
    while k < 32 {
        columns[k] = v;
        v ^= v >> 1;
        k += 1;
    }
    let mut t = [[0u32; 256]; 4];
    let mut b = 0;
    while b < 4 {
        let mut byte = 0;
        while byte < 256 {
            let mut r = 0u32;
            let mut bit = 0;
            while bit < 8 {
                if byte & (1 << bit) != 0 {
                    r ^= columns[8 * b + bit];
                }
                bit += 1;
            }
            t[b][byte] = r.reverse_bits();
            byte += 1;
        }
        b += 1;
    }
    t
}

/// Sobol dimension 1 of index `i`, bit-reversed.
#[inline(always)]
fn sobol1_reversed(i: u32) -> u32 {
    let t = &SOBOL1_REVERSED;
    t[0][(i & 0xff) as usize]
        ^ t[1][((i >> 8) & 0xff) as usize]
        ^ t[2][((i >> 16) & 0xff) as usize]
        ^ t[3][(i >> 24) as usize]
}

/// Top 24 bits as a float in [0, 1): exact, never 1.0.
#[inline(always)]
fn unit(b: u32) -> f32 {
    (b >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
}

const GOLDEN: u64 = 0x9e37_79b9_7f4a_7c15;

/// The QMC points of one sample index of one stream.
#[derive(Clone, Copy, Debug)]
pub struct PaddedSobol {
    stream: u64,
    /// The sample index, bit-reversed once for all slots.
    index_reversed: u32,
}

impl PaddedSobol {
    /// `stream` names the sequence (e.g. a hash of job seed, pixel and tree
    /// node); `index` is the sample's position in it.
    #[inline]
    pub fn new(stream: u64, index: u32) -> Self {
        Self { stream, index_reversed: index.reverse_bits() }
    }

    #[inline(always)]
    fn slot_hash(&self, slot: u64) -> u64 {
        mix64(self.stream ^ slot.wrapping_add(1).wrapping_mul(GOLDEN))
    }

    /// The slot's shuffled index: a nested uniform permutation of the
    /// index's bits, seeded by the low half of the slot's hash.
    #[inline(always)]
    fn shuffled(&self, h: u64) -> u32 {
        lk_permute(self.index_reversed, h as u32).reverse_bits()
    }

    /// A 1-D point of `slot`: a scrambled van der Corput sequence.
    #[inline]
    pub fn get_1d(&self, slot: u64) -> f32 {
        let h = self.slot_hash(slot);
        // Sobol dimension 0 is the bit reversal of the index, so its
        // reversed form is the shuffled index itself
        let shuffled = self.shuffled(h);
        unit(lk_permute(shuffled, (h >> 32) as u32).reverse_bits())
    }

    /// A 2-D point of `slot`: Sobol dimensions 0 and 1, scrambled.
    #[inline]
    pub fn get_2d(&self, slot: u64) -> (f32, f32) {
        let h = self.slot_hash(slot);
        let shuffled = self.shuffled(h);
        let x = lk_permute(shuffled, (h >> 32) as u32).reverse_bits();
        let y = lk_permute(sobol1_reversed(shuffled), mix64(h) as u32).reverse_bits();
        (unit(x), unit(y))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_matches_the_generator_matrix() {
        for i in [0u32, 1, 2, 3, 255, 256, 1000, 65_535, 1 << 20, 0xdead_beef, u32::MAX] {
            assert_eq!(sobol1_reversed(i).reverse_bits(), crate::sequence::sobol1(i), "index {i}");
        }
    }

    #[test]
    fn permutations_are_bijections_that_only_carry_upwards() {
        for seed in [0u32, 1, 0x1234_5678, u32::MAX] {
            let mut seen = vec![false; 1 << 12];
            for x in 0..(1u32 << 12) {
                let y = lk_permute(x, seed);
                // the low 12 bits of the output depend only on the low 12 of the input
                assert_eq!(y & 0xfff, lk_permute(x | 0xabc0_0000, seed) & 0xfff);
                assert!(!seen[(y & 0xfff) as usize]);
                seen[(y & 0xfff) as usize] = true;
            }
        }
    }

    /// Every elementary interval of area 2^-m holds exactly one of the
    /// first 2^m points (the (0,m,2)-net property) for every shape.
    fn assert_net(points: &[(f32, f32)], m: u32) {
        for a in 0..=m {
            let (nx, ny) = (1u32 << a, 1u32 << (m - a));
            let mut seen = vec![false; (nx * ny) as usize];
            for &(x, y) in points {
                let cell = (y * ny as f32) as u32 * nx + (x * nx as f32) as u32;
                assert!(!seen[cell as usize], "m = {m}, {nx}x{ny}: two points in cell {cell}");
                seen[cell as usize] = true;
            }
        }
    }

    #[test]
    fn every_power_of_two_prefix_is_a_net_in_every_slot() {
        for stream in [0u64, 7, mix64(99)] {
            for slot in [0u64, 1, 17, 1 << 40] {
                let points: Vec<_> = (0..1024).map(|i| PaddedSobol::new(stream, i).get_2d(slot)).collect();
                for m in 0..=10 {
                    assert_net(&points[..1 << m], m);
                }
                // 1-D slots: the first 2^m points are one per interval
                for m in 0..=10u32 {
                    let mut seen = vec![false; 1 << m];
                    for i in 0..(1u32 << m) {
                        let u = PaddedSobol::new(stream, i).get_1d(slot);
                        let cell = (u * (1u32 << m) as f32) as usize;
                        assert!(!seen[cell]);
                        seen[cell] = true;
                    }
                }
            }
        }
    }

    #[test]
    fn slots_are_decorrelated() {
        // pairs of slots of one index, over many streams: correlation ≈ 0,
        // and a cross-slot 2-D projection is uniform over a 4x4 grid
        let n = 20_000;
        let (mut sab, mut sa, mut sb, mut saa) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        let mut grid = [0u32; 16];
        for s in 0..n {
            let p = PaddedSobol::new(mix64(s as u64), (s % 64) as u32);
            let a = p.get_1d(3) as f64;
            let b = p.get_2d(4).0 as f64;
            sab += a * b;
            sa += a;
            sb += b;
            saa += a * a;
            grid[(a * 4.0) as usize * 4 + (b * 4.0) as usize] += 1;
        }
        let n = n as f64;
        let cov = sab / n - (sa / n) * (sb / n);
        let var = saa / n - (sa / n).powi(2);
        assert!((cov / var).abs() < 0.03, "correlation {}", cov / var);
        for c in grid {
            assert!((c as f64 - n / 16.0).abs() < 0.1 * n / 16.0, "grid {grid:?}");
        }
    }

    #[test]
    fn points_are_uniform_for_any_count() {
        // mean over streams of the first 3 points (not a power of two)
        let n = 30_000;
        let mut sum = 0.0f64;
        for s in 0..n {
            for i in 0..3 {
                sum += PaddedSobol::new(mix64(s), i).get_2d(0).1 as f64;
            }
        }
        let mean = sum / (3 * n) as f64;
        assert!((mean - 0.5).abs() < 0.005, "mean {mean}");
    }
}
