//! Entropy-based adaptive supersampling (Rigau, Feixas, Sbert): the pixel
//! quadtree ([`tree`]), the homogeneity measures ([`criteria`]) and the
//! importance-weighted contrast that decides splits ([`contrast`]).

pub mod contrast;
pub mod criteria;
pub mod tree;

#[cfg(test)]
mod tests;

pub use contrast::{ContrastParts, ImageMeans};
pub use criteria::Criterion;
pub use tree::{split_thresholds, NodeSummary, PixelTree, PixelValue, SampleRequest, SplitRule, TreeParams};
