//! Counter-based, keyed random numbers (DESIGN §4).
//!
//! Every camera path is named by a [`SampleKey`]; every random number of that
//! path is `hash(key, dimension)`. There is no hidden stream state, so a
//! sample's value depends only on its name: the image is the same whatever the
//! tile size, thread count or worker that renders it. The hash is integer-only
//! (SplitMix64's finaliser, a bijection with full avalanche), so it gives the
//! same bits on every machine.

/// The name of one camera path: job seed, pixel, refinement-tree node and
/// stratum within that node. `node` is the 4-ary heap index of the node in its
/// pixel's quadtree (root = 0, child c of i = 4i + 1 + c); samplers without a
/// tree use node 0 and number their samples with `stratum`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct SampleKey {
    pub seed: u64,
    pub x: u32,
    pub y: u32,
    pub node: u64,
    pub stratum: u32,
}

/// SplitMix64's output function: a fast 64-bit bijection with good avalanche.
#[inline]
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

const GOLDEN: u64 = 0x9e37_79b9_7f4a_7c15;

/// Hashes a sequence of words into one 64-bit value (order matters).
#[inline]
pub fn hash_words(words: &[u64]) -> u64 {
    let mut h = 0x243f_6a88_85a3_08d3u64;
    for &w in words {
        h = mix64(h ^ mix64(w.wrapping_add(GOLDEN)));
    }
    h
}

impl SampleKey {
    /// The 64-bit name of this sample, from which all its dimensions derive.
    #[inline]
    pub fn hash(&self) -> u64 {
        hash_words(&[self.seed, ((self.x as u64) << 32) | self.y as u64, self.node, self.stratum as u64])
    }
}

/// The random numbers of one sample: dimension `d` is `mix64(key + d·φ)`.
/// `next_f32` walks the dimensions in order; the integrator consumes them in a
/// fixed pattern, so a path replays exactly from its key.
#[derive(Clone, Debug)]
pub struct SampleRng {
    key: u64,
    dim: u64,
}

impl SampleRng {
    pub fn new(key: &SampleKey) -> Self {
        Self { key: key.hash(), dim: 0 }
    }

    /// A generator for an arbitrary 64-bit name (used for per-pixel decisions
    /// that are not camera paths, e.g. stochastic rounding).
    pub fn from_hash(key: u64) -> Self {
        Self { key, dim: 0 }
    }

    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        let v = mix64(self.key.wrapping_add(self.dim.wrapping_mul(GOLDEN)));
        self.dim += 1;
        v
    }

    /// Uniform in [0, 1): the top 24 bits, so every value is exact in f32 and
    /// 1.0 can never come out.
    #[inline]
    pub fn next_f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 * (1.0 / (1u64 << 24) as f32)
    }

    #[inline]
    pub fn next_2d(&mut self) -> (f32, f32) {
        let a = self.next_f32();
        (a, self.next_f32())
    }

    /// Skips to dimension `d` (so that, e.g., each bounce starts at a fixed
    /// offset whatever the previous bounce consumed).
    #[inline]
    pub fn set_dimension(&mut self, d: u64) {
        self.dim = d;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(stratum: u32) -> SampleKey {
        SampleKey { seed: 7, x: 3, y: 5, node: 1, stratum }
    }

    #[test]
    fn same_key_same_stream() {
        let mut a = SampleRng::new(&key(2));
        let mut b = SampleRng::new(&key(2));
        for _ in 0..100 {
            assert_eq!(a.next_u64(), b.next_u64());
        }
    }

    #[test]
    fn different_keys_differ() {
        let mut a = SampleRng::new(&key(2));
        let mut b = SampleRng::new(&key(3));
        let same = (0..100).filter(|_| a.next_u64() == b.next_u64()).count();
        assert_eq!(same, 0);
        // swapping x and y must give another key
        let k1 = SampleKey { seed: 0, x: 1, y: 2, node: 0, stratum: 0 };
        let k2 = SampleKey { seed: 0, x: 2, y: 1, node: 0, stratum: 0 };
        assert_ne!(k1.hash(), k2.hash());
    }

    #[test]
    fn floats_in_unit_interval_and_balanced() {
        let mut r = SampleRng::new(&key(0));
        let n = 100_000;
        let mut sum = 0.0f64;
        let mut ones = 0u64;
        for _ in 0..n {
            let u = r.next_f32();
            assert!((0.0..1.0).contains(&u));
            sum += u as f64;
            ones += (r.next_u64().count_ones()) as u64;
        }
        let mean = sum / n as f64;
        assert!((mean - 0.5).abs() < 0.01, "mean {mean}");
        let bit_balance = ones as f64 / (64.0 * n as f64);
        assert!((0.48..0.52).contains(&bit_balance), "bit balance {bit_balance}");
    }

    #[test]
    fn set_dimension_replays() {
        let mut a = SampleRng::new(&key(9));
        let vals: Vec<u64> = (0..10).map(|_| a.next_u64()).collect();
        a.set_dimension(4);
        assert_eq!(a.next_u64(), vals[4]);
    }
}
