//! Where a camera path's numbers come from after its pixel position: the
//! job's `--sequence`. `qmc` (the default) draws every per-vertex decision
//! from the padded Owen-scrambled Sobol sequence of [`crate::qmc`]; `random`
//! draws them from the keyed generator of [`crate::rng`], exactly as before
//! QMC existed (kept for comparison and for bit-compatibility with older
//! images). Either way a value depends only on the sample's name
//! (seed, pixel, node, stratum), so DESIGN §4's determinism holds.

use crate::qmc::PaddedSobol;
use crate::rng::{hash_words, SampleKey, SampleRng};

/// The job's choice of number source for path dimensions.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Sequence {
    #[default]
    Qmc,
    Random,
}

impl Sequence {
    pub const NAMES: &'static str = "qmc, random";

    pub fn name(self) -> &'static str {
        match self {
            Sequence::Qmc => "qmc",
            Sequence::Random => "random",
        }
    }

    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "qmc" => Ok(Sequence::Qmc),
            "random" => Ok(Sequence::Random),
            _ => Err(format!("unknown sequence '{s}': expected one of {}", Self::NAMES)),
        }
    }
}

/// Random dimensions per vertex in the keyed layout: 3 light, 2 BSDF,
/// 1 roulette (vertex v starts at 2 + 6(v − 1); 0–1 are the pixel jitter).
const DIMS_PER_VERTEX: u64 = 6;
/// The glTF BSDF's lobe choice at vertex v uses keyed dimension
/// LOBE_DIMENSION + v (outside the 2 + 6·v layout, so Lambert and mirror
/// scenes draw the numbers they drew before the BSDF existed).
const LOBE_DIMENSION: u64 = 1 << 39;
/// QMC slots per vertex: light choice, light point, BSDF direction,
/// roulette, lobe.
const SLOTS_PER_VERTEX: u64 = 8;

/// The numbers of one path vertex for light and BSDF sampling.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VertexDims {
    /// Which light (1-D).
    pub light_choice: f32,
    /// The point on it (2-D).
    pub light: (f32, f32),
    /// The BSDF direction (2-D).
    pub bsdf: (f32, f32),
}

/// The number source of one camera path.
#[derive(Clone, Debug)]
pub struct PathDims {
    /// Keyed numbers: every dimension with `Random`, and with `Qmc` the
    /// decisions that are not per-vertex sampling (alpha, pass-through).
    pub rng: SampleRng,
    qmc: Option<PaddedSobol>,
}

impl PathDims {
    /// The source for the path named `key`. Its QMC stream is the
    /// (seed, pixel, node) sequence and its index the key's stratum, so the
    /// first 2^m paths of a pixel (or of a tree node) are stratified in
    /// every slot.
    #[inline(always)]
    pub fn new(key: &SampleKey, sequence: Sequence) -> Self {
        let qmc = match sequence {
            Sequence::Random => None,
            Sequence::Qmc => {
                let stream = hash_words(&[key.seed, ((key.x as u64) << 32) | key.y as u64, key.node, 0x0a11_d1e5]);
                Some(PaddedSobol::new(stream, key.stratum))
            }
        };
        Self { rng: SampleRng::new(key), qmc }
    }

    /// Light and BSDF numbers of vertex `v` (the first vertex is 1).
    #[inline(always)]
    pub fn vertex(&mut self, v: u32) -> VertexDims {
        match &self.qmc {
            Some(q) => {
                let slot = SLOTS_PER_VERTEX * v as u64;
                VertexDims { light_choice: q.get_1d(slot), light: q.get_2d(slot + 1), bsdf: q.get_2d(slot + 2) }
            }
            None => {
                self.rng.set_dimension(2 + DIMS_PER_VERTEX * (v as u64 - 1));
                let light_choice = self.rng.next_f32();
                let light = self.rng.next_2d();
                let bsdf = self.rng.next_2d();
                VertexDims { light_choice, light, bsdf }
            }
        }
    }

    /// The Russian-roulette number of vertex `v`.
    #[inline]
    pub fn roulette(&mut self, v: u32) -> f32 {
        match &self.qmc {
            Some(q) => q.get_1d(SLOTS_PER_VERTEX * v as u64 + 3),
            None => {
                self.rng.set_dimension(2 + DIMS_PER_VERTEX * (v as u64 - 1) + 5);
                self.rng.next_f32()
            }
        }
    }

    /// The lobe choice of the glTF BSDF at vertex `v`.
    #[inline]
    pub fn lobe(&mut self, v: u32) -> f32 {
        match &self.qmc {
            Some(q) => q.get_1d(SLOTS_PER_VERTEX * v as u64 + 4),
            None => {
                self.rng.set_dimension(LOBE_DIMENSION + v as u64);
                self.rng.next_f32()
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(stratum: u32) -> SampleKey {
        SampleKey { seed: 3, x: 10, y: 20, node: 0, stratum }
    }

    #[test]
    fn random_reproduces_the_keyed_layout() {
        let mut d = PathDims::new(&key(5), Sequence::Random);
        let mut r = SampleRng::new(&key(5));
        r.set_dimension(2 + 6);
        let want: Vec<f32> = (0..6).map(|_| r.next_f32()).collect();
        let v = d.vertex(2);
        assert_eq!([v.light_choice, v.light.0, v.light.1, v.bsdf.0, v.bsdf.1], want[..5]);
        assert_eq!(d.roulette(2), want[5]);
    }

    #[test]
    fn qmc_depends_only_on_the_name() {
        let a = PathDims::new(&key(7), Sequence::Qmc).vertex(3);
        let b = PathDims::new(&key(7), Sequence::Qmc).vertex(3);
        assert_eq!(a, b);
        assert_ne!(a, PathDims::new(&key(8), Sequence::Qmc).vertex(3));
        assert_ne!(a, PathDims::new(&key(7), Sequence::Qmc).vertex(4));
        let other_pixel = SampleKey { x: 11, ..key(7) };
        assert_ne!(a, PathDims::new(&other_pixel, Sequence::Qmc).vertex(3));
    }

    #[test]
    fn a_pixels_first_paths_stratify_the_light() {
        // the light points of a pixel's first 16 paths: one per 4x4 cell
        let mut seen = [false; 16];
        for s in 0..16 {
            let (u, v) = PathDims::new(&key(s), Sequence::Qmc).vertex(1).light;
            let cell = (v * 4.0) as usize * 4 + (u * 4.0) as usize;
            assert!(!seen[cell]);
            seen[cell] = true;
        }
    }

    #[test]
    fn names_round_trip() {
        for s in [Sequence::Qmc, Sequence::Random] {
            assert_eq!(Sequence::parse(s.name()), Ok(s));
        }
        assert!(Sequence::parse("sobol").unwrap_err().contains("qmc, random"));
    }
}
