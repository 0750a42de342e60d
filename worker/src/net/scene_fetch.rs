//! The worker's copy of a job's scene: from memory, from the disk cache
//! (files named by the scene's SHA-256, checked on read), or streamed from
//! the coordinator (bounded by the announced size) — then parsed and its
//! BVH built on a blocking thread.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use proto as pb;
use tonic::Status;

use super::session::{unreachable_from, Client, SessionConfig, SessionError, SessionSummary};
use crate::digest::digest;
use crate::job::JobSettings;
use crate::scene::CameraChoice;
use crate::trace::integrator::World;

/// The last scene a worker rendered, kept across jobs (`--stay`): its
/// bytes, and its parsed world with the BVH while the next job's scene
/// digest, camera and image size are the same. Only the latest is kept, so
/// a worker that serves many scenes holds one at a time.
#[derive(Default)]
pub struct SceneCache {
    bytes: Option<(String, Arc<Vec<u8>>)>,
    world: Option<(WorldKey, Arc<World>)>,
}

/// What a world is built from besides the bytes: the camera choice and the
/// image's aspect (the default camera frames for it).
type WorldKey = (String, String, u32, u32);

/// The job's scene: from memory, the disk cache, or the coordinator
/// (checked against its digest).
pub(super) async fn scene_bytes(
    cfg: &SessionConfig,
    client: &mut Client,
    join: &pb::JoinReply,
    job_id: &str,
    cache: &mut SceneCache,
    summary: &mut SessionSummary,
) -> Result<Arc<Vec<u8>>, SessionError> {
    if let Some((d, b)) = &cache.bytes {
        if *d == join.scene_digest {
            return Ok(b.clone());
        }
    }
    let b = match cfg.cache_dir.as_ref().and_then(|d| read_cached(d, &join.scene_digest)) {
        Some(b) => b,
        None => {
            let b = fetch_scene(client, join.worker_id, job_id, &join.scene_digest, join.scene_size)
                .await
                .map_err(|s| unreachable_from(cfg, &s))?;
            summary.scene_downloads += 1;
            if digest(&b) != join.scene_digest {
                return Err(SessionError::Job("the scene's bytes do not match its digest".into()));
            }
            if let Some(d) = &cfg.cache_dir {
                write_cached(d, &join.scene_digest, &b);
            }
            b
        }
    };
    let b = Arc::new(b);
    cache.bytes = Some((join.scene_digest.clone(), b.clone()));
    Ok(b)
}

/// The job's world: the cached one when it was built from the same scene,
/// camera and image size, else parsed and built anew (and cached).
pub(super) async fn world(
    bytes: Arc<Vec<u8>>,
    camera: &str,
    job: &JobSettings,
    digest: &str,
    cache: &mut SceneCache,
    summary: &mut SessionSummary,
) -> Result<Arc<World>, SessionError> {
    let key = (digest.to_string(), camera.to_string(), job.width, job.height);
    if let Some((k, w)) = &cache.world {
        if *k == key {
            tracing::info!(scene = digest, "reused the scene's world and BVH from the previous job");
            return Ok(w.clone());
        }
    }
    // the old world goes before the new one is built: one at a time
    cache.world = None;
    let t0 = std::time::Instant::now();
    let w = Arc::new(load_world(bytes, camera, job, digest).await?);
    summary.world_builds += 1;
    tracing::info!(
        scene = digest,
        triangles = w.scene.faces.len(),
        seconds = t0.elapsed().as_secs_f64(),
        "parsed the scene and built its BVH"
    );
    cache.world = Some((key, w.clone()));
    Ok(w)
}

/// Parses the scene and builds its BVH on a blocking thread (CPU work must
/// not hold the runtime's threads).
async fn load_world(bytes: Arc<Vec<u8>>, camera: &str, job: &JobSettings, digest: &str) -> Result<World, SessionError> {
    let choice: CameraChoice = if camera.is_empty() {
        CameraChoice::First
    } else {
        camera.parse().map_err(|e| SessionError::Job(format!("the job's camera: {e}")))?
    };
    let opts = crate::scene::LoadOptions { camera: choice, aspect: (job.width, job.height) };
    let name = format!("scene {digest}");
    tokio::task::spawn_blocking(move || crate::scene::load_with(&bytes, None, Path::new(&name), &opts).map(World::new))
        .await
        .map_err(|e| SessionError::Job(format!("loading the scene failed: {e}")))?
        .map_err(|e| SessionError::Job(e.to_string()))
}

async fn fetch_scene(
    client: &mut Client,
    worker_id: u64,
    job_id: &str,
    digest: &str,
    size: u64,
) -> Result<Vec<u8>, Status> {
    let req = pb::FetchSceneRequest { worker_id, scene_digest: digest.to_string(), job_id: job_id.to_string() };
    let mut stream = client.fetch_scene(req).await?.into_inner();
    if size > proto::MAX_SCENE_BYTES {
        return Err(Status::resource_exhausted(format!(
            "the coordinator announces a {size}-byte scene, over this worker's limit of {} bytes",
            proto::MAX_SCENE_BYTES
        )));
    }
    // grow as chunks arrive: the announced size is the sender's word
    let mut bytes = Vec::with_capacity(size.min(64 << 20) as usize);
    while let Some(chunk) = stream.message().await? {
        if chunk.offset != bytes.len() as u64 {
            return Err(Status::data_loss("scene chunks arrived out of order"));
        }
        if bytes.len() as u64 + chunk.data.len() as u64 > size {
            return Err(Status::data_loss(format!("the scene stream is longer than the announced {size} bytes")));
        }
        bytes.extend_from_slice(&chunk.data);
    }
    if bytes.len() as u64 != size {
        return Err(Status::data_loss(format!("the scene stream ended at {} of {size} bytes", bytes.len())));
    }
    Ok(bytes)
}

fn cache_file(dir: &Path, digest: &str) -> PathBuf {
    dir.join(format!("{}.scene", digest.replace(':', "-")))
}

fn read_cached(dir: &Path, d: &str) -> Option<Vec<u8>> {
    let b = std::fs::read(cache_file(dir, d)).ok()?;
    (digest(&b) == d).then_some(b)
}

fn write_cached(dir: &Path, d: &str, bytes: &[u8]) {
    let path = cache_file(dir, d);
    let tmp = path.with_extension(format!("tmp-{}", std::process::id()));
    let ok = std::fs::create_dir_all(dir).is_ok()
        && std::fs::write(&tmp, bytes).is_ok()
        && std::fs::rename(&tmp, &path).is_ok();
    if !ok {
        let _ = std::fs::remove_file(&tmp);
        tracing::warn!("could not cache the scene in {}", dir.display());
    }
}
