//! The gRPC wire contract between coordinator and workers, generated from
//! `proto/render.proto` (see that file for every message's meaning). No
//! domain logic lives here: conversions to and from the renderer's types are
//! in the crates that own those types.

#![allow(clippy::all, missing_docs)]

pub mod render {
    tonic::include_proto!("entropytree.render.v1");
}

pub use render::*;

/// The protocol version this build speaks. Bump it on any incompatible change.
pub const PROTOCOL_VERSION: u32 = 2;

/// Largest message either side accepts (bytes). Tile results of a 256×256
/// tile are ≈ 1 MiB; scenes travel in 1 MiB chunks.
pub const MAX_MESSAGE_BYTES: usize = 64 << 20;

/// The largest scene a worker accepts (bytes): the stream is refused
/// beyond it, and beyond the size the coordinator announced.
pub const MAX_SCENE_BYTES: u64 = 16 << 30;

/// Scene chunk size for FetchScene.
pub const SCENE_CHUNK_BYTES: usize = 1 << 20;

/// Workers heartbeat at least this often (or every third of the lease
/// timeout, if shorter), so a finished job reaches them within it; the
/// coordinator keeps serving that long after the job is done.
pub const MAX_HEARTBEAT_MS: u64 = 2000;
