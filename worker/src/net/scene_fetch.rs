//! The worker's copy of a job's scene: the world kept from the last job on
//! the same scene, or the file from the disk cache (named by the scene's
//! SHA-256, checked on read) or streamed from the coordinator (bounded by
//! the announced size) — then parsed and its BVH built on a blocking thread.
//! An in-process worker is handed the scene its coordinator already parsed
//! ([`HandedScene`]) and only builds the BVH.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use proto as pb;
use tonic::Status;

use super::session::{unreachable_from, Client, SessionConfig, SessionError, SessionSummary};
use crate::digest::digest;
use crate::job::JobSettings;
use crate::scene::{CameraChoice, Scene};
use crate::trace::integrator::World;

/// The scene a coordinator parsed (to validate it before serving), handed
/// to the workers it runs in its own process: the first of them to join a
/// job on that scene digest builds the world from it, and the others share
/// that world. Without it each would stream the package it already holds,
/// hash it and parse it again (under a 4096×2048 sky, 0.7 s before the
/// first tile, and a second copy of the scene in memory). The scene is the
/// file's own, which loads as its package does (`scene_package`'s tests),
/// so the image keeps its bits; a worker handed another digest, or whose
/// job loads the scene another way, fetches as a remote one does.
#[derive(Clone)]
pub struct HandedScene(Arc<Handed>);

struct Handed {
    digest: String,
    scene: std::sync::Mutex<Option<Scene>>,
    world: tokio::sync::OnceCell<Arc<World>>,
}

impl std::fmt::Debug for HandedScene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HandedScene").field("digest", &self.0.digest).finish_non_exhaustive()
    }
}

impl HandedScene {
    /// `scene` as parsed from the package named `digest`.
    pub fn new(digest: String, scene: Scene) -> Self {
        Self(Arc::new(Handed {
            digest,
            scene: std::sync::Mutex::new(Some(scene)),
            world: tokio::sync::OnceCell::new(),
        }))
    }

    /// The world built from the handed scene when it is scene `digest`
    /// (built once, on a blocking thread, by whoever asks first); None when
    /// it is another scene or its build failed.
    async fn world(&self, digest: &str) -> Option<Arc<World>> {
        if self.0.digest != digest {
            return None;
        }
        let built = self
            .0
            .world
            .get_or_try_init(|| async {
                let scene = self.0.scene.lock().ok().and_then(|mut s| s.take()).ok_or(())?;
                let t0 = std::time::Instant::now();
                let w = tokio::task::spawn_blocking(move || World::new(scene)).await.map_err(|_| ())?;
                tracing::info!(
                    scene = digest,
                    triangles = w.scene.drawn_triangles(),
                    seconds = t0.elapsed().as_secs_f64(),
                    "built the BVH of the scene the coordinator parsed"
                );
                Ok::<_, ()>(Arc::new(w))
            })
            .await;
        built.ok().cloned()
    }
}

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
    if d != digest {
        return Ok(None);
    }
    let w = seen_through(w, camera, job, digest)?;
    if w.is_some() {
        tracing::info!(scene = digest, "reused the scene's world and BVH from the previous job");
    }
    Ok(w)
}

/// The world of the scene this process's coordinator handed over, when it
/// is scene `digest`, seen through this job's camera (and kept in `cache`
/// like a world this worker built).
pub(super) async fn handed_world(
    handed: Option<&HandedScene>,
    camera: &str,
    job: &JobSettings,
    digest: &str,
    cache: &mut SceneCache,
    summary: &mut SessionSummary,
) -> Result<Option<Arc<World>>, SessionError> {
    let Some(w) = (match handed {
        Some(h) => h.world(digest).await,
        None => None,
    }) else {
        return Ok(None);
    };
    let w = seen_through(&w, camera, job, digest)?;
    if let Some(w) = &w {
        summary.handed_scenes += 1;
        cache.world = Some((digest.to_string(), w.clone()));
    }
    Ok(w)
}

/// `w` seen through the job's camera; None when the job loads the scene
/// another way (its instancing policy) than `w` was.
fn seen_through(
    w: &Arc<World>,
    camera: &str,
    job: &JobSettings,
    digest: &str,
) -> Result<Option<Arc<World>>, SessionError> {
    if w.scene.instancing != job.instances {
        return Ok(None);
    }
    let name = format!("scene {digest}");
    let cam = w
        .scene
        .camera_for(Path::new(&name), &camera_choice(camera)?, (job.width, job.height))
        .map_err(|e| SessionError::Job(e.to_string()))?;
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{Instancing, LoadOptions};
    use crate::testing::{GltfBuilder, TestMaterial};

    fn scene(instances: Instancing) -> Scene {
        let mut b = GltfBuilder::default();
        let m = b.material(TestMaterial::emitter([1.0; 3], [1.0; 3], 2.0));
        b.quad(m, [0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]);
        let opts = LoadOptions { camera: CameraChoice::First, aspect: (8, 8), instances };
        crate::scene::load_with(b.to_json().as_bytes(), None, Path::new("t.gltf"), &opts).unwrap()
    }

    #[tokio::test]
    async fn in_process_workers_share_one_world_built_from_the_handed_scene() {
        let job = JobSettings { width: 8, height: 8, ..Default::default() };
        let handed = HandedScene::new("sha256:a".into(), scene(job.instances));
        let (mut c1, mut c2, mut s) = (SceneCache::default(), SceneCache::default(), SessionSummary::default());
        let other = handed_world(Some(&handed), "", &job, "sha256:b", &mut c1, &mut s).await.unwrap();
        assert!(other.is_none() && c1.world.is_none(), "another scene's digest must be fetched");
        let w1 = handed_world(Some(&handed), "", &job, "sha256:a", &mut c1, &mut s).await.unwrap().unwrap();
        let w2 = handed_world(Some(&handed), "", &job, "sha256:a", &mut c2, &mut s).await.unwrap().unwrap();
        assert!(Arc::ptr_eq(&w1.bvh, &w2.bvh), "the second worker must share the first one's BVH");
        assert_eq!(s.handed_scenes, 2);
        assert!(c1.world.is_some() && c2.world.is_some(), "kept like a world the worker built");
        // the job loads the scene another way: fetch and parse it
        let keep = JobSettings { instances: Instancing::Keep, ..job.clone() };
        assert!(handed_world(Some(&handed), "", &keep, "sha256:a", &mut c1, &mut s).await.unwrap().is_none());
        // and another camera is picked from the handed scene
        let from =
            crate::scene::camera::LookAt { from: [0.3, 0.2, 3.0], at: [0.5; 3], up: [0.0, 1.0, 0.0], fov_deg: 30.0 };
        let from = CameraChoice::LookAt(from).to_string();
        let look = handed_world(Some(&handed), &from, &job, "sha256:a", &mut c1, &mut s).await.unwrap().unwrap();
        assert!(Arc::ptr_eq(&look.bvh, &w1.bvh) && look.camera != w1.camera);
    }
}
