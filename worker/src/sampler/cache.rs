//! Per-pixel state of one tile, kept between the phases of a job (pilot,
//! passes) so that a later pass only traces paths the earlier ones did not.
//! A tile rendered without it (another worker, after a fault) gives the
//! same bits at more cost.

use crate::job::SamplerKind;
use crate::refine::PixelTree;
use crate::sampler::variance::VariancePixel;
use crate::trace::PathStats;

#[derive(Clone, Debug, Default)]
pub struct TileCache {
    pub trees: Vec<Option<PixelTree>>,
    pub variance: Vec<Option<VariancePixel>>,
    /// entropy-pilot: each pixel's pilot sum and raw score.
    pub pilot: Vec<Option<([f64; 3], f64)>>,
    /// entropy-pilot: paths traced (pilot, halo around the tile, extra).
    pub ep_traced: u64,
    /// adaptive: paths K…K + c of a pixel traced ahead of its pass, while
    /// the coordinator allocated (their sum and c); the pass continues the
    /// sum when it asks for at least c, so the bits are the same. Empty
    /// until the tile's first path traced ahead (most tiles never are: a
    /// short allocation reaches a few of them): written through
    /// [`Self::ahead_slot`].
    pub ahead: Vec<Option<([f64; 3], u32)>>,
    /// The paths traced ahead and their rays, reported with the tile's
    /// pass whether it used them or not.
    pub ahead_traced: u64,
    pub ahead_stats: PathStats,
    /// Whether the tile still waits for its pass (set by the pilot,
    /// cleared by the pass): nothing is traced ahead after it.
    pub ahead_open: bool,
}

impl TileCache {
    pub fn traced(&self) -> u64 {
        self.trees.iter().flatten().map(|t| t.traced()).sum::<u64>()
            + self.variance.iter().flatten().map(|v| v.traced()).sum::<u64>()
            + self.ep_traced
    }

    /// Pixel `local`'s slot for paths traced ahead, the tile's slots made
    /// (one per piloted pixel) on the first call.
    pub fn ahead_slot(&mut self, local: usize) -> Option<&mut Option<([f64; 3], u32)>> {
        if self.ahead.is_empty() {
            self.ahead = vec![None; self.pilot.len()];
        }
        self.ahead.get_mut(local)
    }

    /// Sizes the state `sampler` keeps for `pixels` pixels (the others
    /// stay empty: a cache kept for every tile of an image between phases
    /// holds only what its sampler reads).
    pub fn resize(&mut self, pixels: usize, sampler: SamplerKind) {
        fn fit<T: Clone>(v: &mut Vec<Option<T>>, n: usize) {
            if v.len() != n {
                *v = vec![None; n];
            }
        }
        match sampler {
            SamplerKind::Tree(_) | SamplerKind::Uniform => fit(&mut self.trees, pixels),
            SamplerKind::Variance => fit(&mut self.variance, pixels),
            SamplerKind::EntropyPilot => fit(&mut self.pilot, pixels),
            SamplerKind::Adaptive => {
                fit(&mut self.pilot, pixels);
                if self.ahead.len() != pixels {
                    self.ahead = Vec::new();
                }
            }
        }
    }
}
