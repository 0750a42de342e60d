//! Progressive stratified pixel samples: the 2-D Sobol (0,2)-sequence with a
//! per-pixel random digital shift (XOR scramble). Every prefix of 4^j points
//! puts exactly one point in each cell of a 2^j × 2^j grid, and with a
//! uniform random shift each point is uniform in the pixel, so the mean of
//! any prefix is unbiased. Integer-only: the same bits on every machine.

/// Point `i` of Sobol dimension 0 (the van der Corput sequence), as 32 bits.
#[inline]
fn sobol0(i: u32) -> u32 {
    i.reverse_bits()
}

/// Point `i` of Sobol dimension 1 (generator: Pascal's matrix mod 2).
#[inline]
pub(crate) fn sobol1(mut i: u32) -> u32 {
    let mut v = 1u32 << 31;
    let mut r = 0;
    while i != 0 {
        if i & 1 != 0 {
            r ^= v;
        }
        i >>= 1;
        v ^= v >> 1;
    }
    r
}

/// Point `i` of the pixel's sequence, in [0,1)², for the pixel's scramble.
#[inline]
pub fn sample_2d(i: u32, scramble: u64) -> (f32, f32) {
    let x = sobol0(i) ^ (scramble as u32);
    let y = sobol1(i) ^ ((scramble >> 32) as u32);
    // top 24 bits: exact in f32 and never 1.0
    let f = |b: u32| (b >> 8) as f32 * (1.0 / (1u32 << 24) as f32);
    (f(x), f(y))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prefixes_of_powers_of_four_are_stratified() {
        for scramble in [0u64, 0x1234_5678_9abc_def0, u64::MAX, crate::rng::mix64(3)] {
            for j in 0..=5u32 {
                let side = 1u32 << j;
                let n = side * side;
                let mut seen = vec![false; n as usize];
                for i in 0..n {
                    let (x, y) = sample_2d(i, scramble);
                    assert!((0.0..1.0).contains(&x) && (0.0..1.0).contains(&y));
                    let cell = (y * side as f32) as u32 * side + (x * side as f32) as u32;
                    assert!(!seen[cell as usize], "j = {j}: two points in cell {cell}");
                    seen[cell as usize] = true;
                }
                // and every later block of 4^j points too
                let mut seen = vec![false; n as usize];
                for i in n..2 * n {
                    let (x, y) = sample_2d(i, scramble);
                    let cell = (y * side as f32) as u32 * side + (x * side as f32) as u32;
                    assert!(!seen[cell as usize]);
                    seen[cell as usize] = true;
                }
            }
        }
    }

    #[test]
    fn first_dimension_is_bit_reversal() {
        assert_eq!(sobol0(1), 1 << 31);
        assert_eq!(sobol1(1), 1 << 31);
        assert_eq!(sobol1(2), 3 << 30);
        assert_eq!(sobol1(3), 1 << 30);
    }
}
