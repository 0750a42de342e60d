//! The worker's side of the network: the gRPC session loop, the
//! conversions to and from `proto` (validating what arrives), and the
//! shared-token resolution both binaries use.

pub mod session;
pub mod token;
pub mod wire;
