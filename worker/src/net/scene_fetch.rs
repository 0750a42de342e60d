//! The worker's copy of a job's scene: the world kept from the last job on
//! the same scene, or the file from the disk cache (named by the scene's
//! SHA-256, checked on read) or streamed from the coordinator (bounded by
//! the announced size) — then parsed and its BVH built on a blocking thread.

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
/// parsed world with the BVH, reused by every later job on the same scene
/// digest, whatever its camera or image size (only the camera is picked
/// again). The file's bytes are not kept: with the world at hand they are
/// never needed, and a big scene's are ~20 B per triangle. Only the latest
/// scene is kept, so a worker that serves many scenes holds one at a time.
#[derive(Default)]
pub struct SceneCache {
    world: Option<(String, Arc<World>)>,
}

fn camera_choice(camera: &str) -> Result<CameraChoice, SessionError> {
    if camera.is_empty() {
        Ok(CameraChoice::First)
    } else {
        camera.parse().map_err(|e| SessionError::Job(format!("the job's camera: {e}")))
    }
}

/// The kept world when it was built from scene `digest`, seen through this
/// job's camera; None when the scene is another (or none is kept).
pub(super) fn kept_world(
    camera: &str,
    job: &JobSettings,
    digest: &str,
    cache: &SceneCache,
) -> Result<Option<Arc<World>>, SessionError> {
    let Some((d, w)) = &cache.world else { return Ok(None) };
    // another scene, or the same loaded another way
    if d != digest || w.scene.instancing != job.instances {
        return Ok(None);
    }
    let name = format!("scene {digest}");
    let cam = w
        .scene
        .camera_for(Path::new(&name), &camera_choice(camera)?, (job.width, job.height))
        .map_err(|e| SessionError::Job(e.to_string()))?;
    tracing::info!(scene = digest, "reused the scene's world and BVH from the previous job");
    Ok(Some(if cam == w.camera { w.clone() } else { Arc::new(w.with_camera(cam)) }))
}

/// The job's scene bytes: from the disk cache or the coordinator (checked
/// against its digest).
pub(super) async fn scene_bytes(
    cfg: &SessionConfig,
    client: &mut Client,
    join: &pb::JoinReply,
    job_id: &str,
    summary: &mut SessionSummary,
) -> Result<Vec<u8>, SessionError> {
    if let Some(b) = cfg.cache_dir.as_ref().and_then(|d| read_cached(d, &join.scene_digest)) {
        return Ok(b);
    }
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
    Ok(b)
}

/// Parses `bytes` and builds the world (kept in `cache` for later jobs).
pub(super) async fn world(
    bytes: Vec<u8>,
    camera: &str,
    job: &JobSettings,
    digest: &str,
    cache: &mut SceneCache,
    summary: &mut SessionSummary,
) -> Result<Arc<World>, SessionError> {
    // the old world goes before the new one is built: one at a time
    cache.world = None;
    let t0 = std::time::Instant::now();
    let w = Arc::new(load_world(bytes, camera, job, digest).await?);
    summary.world_builds += 1;
    tracing::info!(
        scene = digest,
        triangles = w.scene.drawn_triangles(),
        instances = w.scene.instances.len(),
        seconds = t0.elapsed().as_secs_f64(),
        "parsed the scene and built its BVH"
    );
    cache.world = Some((digest.to_string(), w.clone()));
    Ok(w)
}

/// Parses the scene and builds its BVH on a blocking thread (CPU work must
/// not hold the runtime's threads); the bytes go once parsed, before the
/// BVH's build.
async fn load_world(bytes: Vec<u8>, camera: &str, job: &JobSettings, digest: &str) -> Result<World, SessionError> {
    let opts = crate::scene::LoadOptions {
        camera: camera_choice(camera)?,
        aspect: (job.width, job.height),
        instances: job.instances,
    };
    let name = format!("scene {digest}");
    tokio::task::spawn_blocking(move || {
        let scene = crate::scene::load_with(&bytes, None, Path::new(&name), &opts);
        drop(bytes);
        scene.map(World::new)
    })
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
