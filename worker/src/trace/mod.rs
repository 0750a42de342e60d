//! Light transport: the BVH, one camera path with next-event estimation,
//! and the sampling warps it draws from.

pub mod anisotropy;
pub mod bsdf;
pub mod bvh;
mod bvh_build;
pub mod coat;
mod instanced;
pub mod integrator;
pub mod iridescence;
pub mod microfacet;
pub mod sampling;
pub mod sheen;
pub mod simd;
pub mod surface;
mod traversal;
pub use traversal::Tally;
pub mod world;

pub use integrator::{trace_path, PathSample, PathStats, TraceSettings, World};
