//! The worker's side of the protocol: join a coordinator, fetch the scene
//! once (cached on disk by its digest), then lease work, render it on a
//! rayon pool, submit results and renew leases by heartbeats until the job
//! is done. The only async module of the crate.
//!
//! Failures: a refusal (wrong token, protocol or feature mismatch) ends the
//! session with [`SessionError::Refused`] and the coordinator's reason. A
//! lost connection is retried with exponential backoff; a result whose
//! submission failed is simply lost, and its lease expires and is rendered
//! again elsewhere, with the same bits.

use std::collections::{HashMap, HashSet};
use std::future::Future;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use proto::{self as pb, PROTOCOL_VERSION};
use tokio::sync::mpsc;
use tonic::{Code, Status};

pub use super::connect::Auth;
pub(super) use super::connect::Client;
use super::connect::{connect, refused};

use crate::job::JobSettings;
use crate::net::wire::{job_from_wire, lease_from_wire, output_to_wire};
use crate::work::{Renderer, WorkOutput};

/// The features this worker can render (checked by the coordinator on join).
/// What a worker offers on join: every sampler it can render.
pub const FEATURES: &[&str] = &crate::sampler::SAMPLER_NAMES;

#[derive(Clone, Debug)]
pub struct SessionConfig {
    /// `http://HOST:PORT`, or `https://HOST:PORT` with TLS.
    pub coordinator: String,
    /// Render threads (0 = every core).
    pub threads: usize,
    pub token: Option<String>,
    pub name: String,
    /// Keep waiting for the next job after one is done (a long-lived pool).
    pub stay: bool,
    /// Where fetched scenes are cached by digest; None keeps them in memory only.
    pub cache_dir: Option<PathBuf>,
    /// PEM file of the CA that signed the coordinator's certificate (None:
    /// the system's trusted roots).
    pub tls_ca: Option<PathBuf>,
    /// The name to verify the coordinator's certificate against, when it
    /// differs from the URL's host (e.g. connecting by IP address).
    pub tls_domain: Option<String>,
    /// Give up after failing to reach the coordinator for this long (ignored with `stay`).
    pub give_up_after: Duration,
    /// Trace adaptive's likely pass ahead while no work is leased
    /// ([`crate::TracingAhead`]).
    pub trace_ahead: bool,
    /// Also at normal priority where idle priority is not to be had (a
    /// worker on a machine of its own, not one beside the coordinator).
    pub trace_ahead_anywhere: bool,
    /// The scene this process's coordinator already parsed (in-process
    /// workers only): used instead of fetching and parsing the package.
    pub handed: Option<super::scene_fetch::HandedScene>,
}

#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    #[error("the coordinator refused this worker: {0}")]
    Refused(String),
    #[error("cannot reach the coordinator at {url}: {message}")]
    Unreachable { url: String, message: String },
    #[error("bad coordinator URL {url:?}: {message} (expected http://HOST:PORT or https://HOST:PORT)")]
    BadUrl { url: String, message: String },
    #[error("TLS setup failed: {0}")]
    Tls(String),
    #[error("the job cannot be rendered here: {0}")]
    Job(String),
    #[error("render threads could not start: {0}")]
    Threads(String),
    /// The coordinator runs another job (or was restarted): join again.
    #[error("the coordinator no longer runs this worker's job: {0}")]
    Rejoin(String),
}

/// What a session did, for logs and tests.
#[derive(Clone, Debug, Default)]
pub struct SessionSummary {
    pub jobs: usize,
    pub submitted: u64,
    pub accepted: u64,
    pub refused: u64,
    pub scene_downloads: u64,
    /// Scenes parsed and BVHs built (a `--stay` worker reuses the last).
    pub world_builds: u64,
    /// Jobs that rendered the scene the coordinator handed over in-process.
    pub handed_scenes: u64,
}

/// How long a shutting-down worker waits for its leases to be handed back.
const RELEASE_WITHIN: Duration = Duration::from_secs(3);

/// Runs until the job is done (or, with `stay`, until `shutdown`). On
/// `shutdown` the leases in flight are handed back to the coordinator
/// (within `RELEASE_WITHIN`), so their tiles need not wait for the lease
/// timeout, and the session ends with `Ok`.
pub async fn run(cfg: SessionConfig, shutdown: impl Future<Output = ()>) -> Result<SessionSummary, SessionError> {
    tokio::pin!(shutdown);
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let mut summary = SessionSummary::default();
    let mut finished: HashSet<String> = HashSet::new();
    let mut scenes = super::scene_fetch::SceneCache::default();
    let pool = Arc::new(
        rayon::ThreadPoolBuilder::new()
            .num_threads(cfg.threads)
            .thread_name(|i| format!("render-{i}"))
            .build()
            .map_err(|e| SessionError::Threads(e.to_string()))?,
    );
    let mut backoff = Duration::from_millis(100);
    let mut failing_since: Option<std::time::Instant> = None;
    loop {
        let attempt = {
            let session = job_once(&cfg, &pool, &mut finished, &mut scenes, &mut summary, stop_rx.clone());
            tokio::pin!(session);
            tokio::select! {
                r = &mut session => r,
                _ = &mut shutdown => {
                    let _ = stop_tx.send(true);
                    // the session hands back its leases and returns; a
                    // session still joining or loading is simply dropped
                    let _ = tokio::time::timeout(RELEASE_WITHIN, &mut session).await;
                    Ok(JobEnd::Stopped)
                }
            }
        };
        match attempt {
            Ok(JobEnd::Done) => {
                failing_since = None;
                backoff = Duration::from_millis(100);
                if !cfg.stay {
                    return Ok(summary);
                }
            }
            Ok(JobEnd::Stopped) => return Ok(summary),
            Ok(JobEnd::AlreadyFinished) => {
                if !cfg.stay {
                    return Ok(summary);
                }
            }
            Err(SessionError::Rejoin(message)) => {
                tracing::warn!("{message}");
                failing_since = None;
                backoff = Duration::from_millis(100);
            }
            Err(SessionError::Unreachable { url, message }) => {
                let since = *failing_since.get_or_insert_with(std::time::Instant::now);
                if !cfg.stay && since.elapsed() > cfg.give_up_after {
                    return Err(SessionError::Unreachable { url, message });
                }
                tracing::warn!("coordinator unreachable ({message}); retrying in {:?}", backoff);
            }
            Err(e) => return Err(e),
        }
        tokio::select! {
            _ = tokio::time::sleep(backoff) => {}
            _ = &mut shutdown => return Ok(summary),
        }
        backoff = (backoff * 2).min(Duration::from_secs(10));
    }
}

enum JobEnd {
    Done,
    AlreadyFinished,
    /// Shutdown: the leases in flight were handed back.
    Stopped,
}

pub(super) fn unreachable_from(cfg: &SessionConfig, s: &Status) -> SessionError {
    if s.code() == Code::Aborted {
        SessionError::Rejoin(s.message().to_string())
    } else if refused(s) {
        SessionError::Refused(s.message().to_string())
    } else {
        SessionError::Unreachable { url: cfg.coordinator.clone(), message: format!("{}: {}", s.code(), s.message()) }
    }
}

/// A joined job: the connection, the worker's id and the job it names.
struct Joined {
    client: Client,
    worker_id: u64,
    job_id: String,
    job: JobSettings,
    lease_timeout_ms: u64,
}

async fn job_once(
    cfg: &SessionConfig,
    pool: &Arc<rayon::ThreadPool>,
    finished: &mut HashSet<String>,
    scenes: &mut super::scene_fetch::SceneCache,
    summary: &mut SessionSummary,
    stop: tokio::sync::watch::Receiver<bool>,
) -> Result<JobEnd, SessionError> {
    let mut client = connect(cfg).await?;
    let join = client
        .join(pb::JoinRequest {
            protocol_version: PROTOCOL_VERSION,
            features: FEATURES.iter().map(|s| s.to_string()).collect(),
            worker_name: cfg.name.clone(),
            threads: pool.current_num_threads() as u32,
            worker_version: crate::BUILD.to_string(),
        })
        .await
        .map_err(|s| unreachable_from(cfg, &s))?
        .into_inner();
    let spec = join.job.clone().ok_or_else(|| SessionError::Job("join reply has no job".into()))?;
    if finished.contains(&spec.job_id) {
        return Ok(JobEnd::AlreadyFinished);
    }
    let job = job_from_wire(&spec).map_err(|e| SessionError::Job(e.0))?;
    tracing::info!(worker_id = join.worker_id, job = %spec.job_id, path_loop = crate::trace::simd::name(), "joined");
    let kept = match super::scene_fetch::kept_world(&spec.camera, &job, &join.scene_digest, scenes)? {
        Some(w) => Some(w),
        None => {
            let handed = cfg.handed.as_ref();
            super::scene_fetch::handed_world(handed, &spec.camera, &job, &join.scene_digest, scenes, summary).await?
        }
    };
    let world = match kept {
        Some(w) => w,
        None => {
            let bytes = super::scene_fetch::scene_bytes(cfg, &mut client, &join, &spec.job_id, summary).await?;
            super::scene_fetch::world(bytes, &spec.camera, &job, &join.scene_digest, scenes, summary).await?
        }
    };
    let renderer = Arc::new(Renderer::new(world, job.clone()));
    let mut joined = Joined {
        client,
        worker_id: join.worker_id,
        job_id: spec.job_id.clone(),
        job,
        lease_timeout_ms: join.lease_timeout_ms,
    };
    let end = render_job(cfg, &mut joined, &renderer, pool, summary, stop).await;
    renderer.clear_caches();
    if let Ok(JobEnd::Done) = end {
        finished.insert(spec.job_id.clone());
        summary.jobs += 1;
        tracing::info!(worker_id = joined.worker_id, job = %spec.job_id, "job done");
    }
    end
}

/// Leases, renders, submits and heartbeats until the job is done, or hands
/// the leases back when `stop` is set.
async fn render_job(
    cfg: &SessionConfig,
    j: &mut Joined,
    renderer: &Arc<Renderer>,
    pool: &Arc<rayon::ThreadPool>,
    summary: &mut SessionSummary,
    mut stop: tokio::sync::watch::Receiver<bool>,
) -> Result<JobEnd, SessionError> {
    let max_in_flight = pool.current_num_threads() + 1;
    let heartbeat_every = Duration::from_millis((j.lease_timeout_ms / 3).clamp(50, proto::MAX_HEARTBEAT_MS));
    let (tx, mut rx) = mpsc::unbounded_channel::<(u64, u32, WorkOutput)>();
    let mut in_flight: HashMap<u64, u32> = HashMap::new();
    let mut next_lease = tokio::time::Instant::now();
    let mut heartbeat = tokio::time::interval(heartbeat_every);
    heartbeat.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    // while nothing is leased (the coordinator allocating, or the phase's
    // last tiles on other machines), the pool traces ahead at idle priority
    let mut ahead: Option<crate::TracingAhead> = None;
    loop {
        let now = tokio::time::Instant::now();
        if in_flight.len() < max_in_flight && now >= next_lease && !*stop.borrow() {
            let want = (max_in_flight - in_flight.len()) as u32;
            match take_leases(cfg, j, want, renderer, pool, &tx, &mut in_flight).await? {
                LeaseStep::Leased => {
                    if let Some(a) = ahead.take() {
                        a.stop_soon();
                    }
                    continue;
                }
                LeaseStep::RetryAfter(d) => {
                    next_lease = now + d;
                    if cfg.trace_ahead && in_flight.is_empty() && ahead.is_none() {
                        ahead = Some(crate::TracingAhead::start(
                            renderer,
                            pool.current_num_threads(),
                            cfg.trace_ahead_anywhere,
                        ));
                    }
                }
                // nothing in flight is needed any more (and the coordinator
                // may already be gone): stop
                LeaseStep::Done => return Ok(JobEnd::Done),
            }
        }
        let can_lease = in_flight.len() < max_in_flight;
        tokio::select! {
            _ = stop.changed() => {
                let attempts: Vec<u64> = in_flight.keys().copied().collect();
                let req = pb::ReleaseRequest { worker_id: j.worker_id, attempts, job_id: j.job_id.clone() };
                match j.client.release(req).await {
                    Ok(r) => tracing::info!(released = r.into_inner().released, "handed back the leases in flight"),
                    Err(s) => tracing::warn!("could not hand back the leases in flight: {}", s.message()),
                }
                return Ok(JobEnd::Stopped);
            }
            Some((attempt, tile, out)) = rx.recv() => {
                in_flight.remove(&attempt);
                submit(cfg, j, (attempt, tile, &out), summary).await?;
            }
            _ = heartbeat.tick() => {
                let attempts: Vec<u64> = in_flight.keys().copied().collect();
                let req = pb::HeartbeatRequest { worker_id: j.worker_id, attempts, job_id: j.job_id.clone() };
                match j.client.heartbeat(req).await {
                    Ok(r) => {
                        let r = r.into_inner();
                        if r.job_done {
                            return Ok(JobEnd::Done);
                        }
                        for c in r.cancelled {
                            tracing::debug!(attempt = c, "lease no longer needed");
                        }
                    }
                    Err(s) => return Err(unreachable_from(cfg, &s)),
                }
            }
            _ = tokio::time::sleep_until(next_lease), if can_lease => {}
        }
        // results of cancelled attempts still arrive and are submitted while
        // the job runs: the coordinator acknowledges and drops duplicates
    }
}

/// What asking for leases led to.
enum LeaseStep {
    /// Work was leased and is rendering.
    Leased,
    /// Nothing to do now: ask again after this long.
    RetryAfter(Duration),
    Done,
}

/// Leases up to `want` items and starts rendering them on the pool.
async fn take_leases(
    cfg: &SessionConfig,
    j: &mut Joined,
    want: u32,
    renderer: &Arc<Renderer>,
    pool: &Arc<rayon::ThreadPool>,
    tx: &mpsc::UnboundedSender<(u64, u32, WorkOutput)>,
    in_flight: &mut HashMap<u64, u32>,
) -> Result<LeaseStep, SessionError> {
    let req = pb::LeaseRequest { worker_id: j.worker_id, max_items: want, job_id: j.job_id.clone() };
    let reply = j.client.lease(req).await.map_err(|s| unreachable_from(cfg, &s))?;
    Ok(match reply.into_inner().reply {
        Some(pb::lease_reply::Reply::Leases(l)) if !l.items.is_empty() => {
            for lease in l.items {
                if lease.job_id != j.job_id {
                    return Err(SessionError::Rejoin(format!(
                        "leased work of job {:?} while joined to {:?}",
                        lease.job_id, j.job_id
                    )));
                }
                let item = match lease_from_wire(&lease, &j.job) {
                    Ok(i) => i,
                    Err(e) => {
                        tracing::warn!(attempt = lease.attempt, "ignoring a malformed lease: {e}");
                        continue;
                    }
                };
                in_flight.insert(lease.attempt, item.tile);
                let (r, tx) = (renderer.clone(), tx.clone());
                pool.spawn(move || {
                    let out = r.run(&item);
                    let _ = tx.send((lease.attempt, item.tile, out));
                });
            }
            LeaseStep::Leased
        }
        Some(pb::lease_reply::Reply::Leases(_)) => LeaseStep::RetryAfter(Duration::from_millis(50)),
        Some(pb::lease_reply::Reply::RetryAfterMs(ms)) => {
            LeaseStep::RetryAfter(Duration::from_millis(ms.clamp(1, 5000)))
        }
        Some(pb::lease_reply::Reply::Done(_)) | None => LeaseStep::Done,
    })
}

/// Submits one result; a refusal is logged and counted, not fatal.
async fn submit(
    cfg: &SessionConfig,
    j: &mut Joined,
    (attempt, tile, out): (u64, u32, &WorkOutput),
    summary: &mut SessionSummary,
) -> Result<(), SessionError> {
    let req = pb::SubmitRequest {
        worker_id: j.worker_id,
        attempt,
        tile,
        result: Some(output_to_wire(out)),
        job_id: j.job_id.clone(),
    };
    summary.submitted += 1;
    let r = j.client.submit(req).await.map_err(|s| unreachable_from(cfg, &s))?.into_inner();
    if r.accepted || r.duplicate {
        summary.accepted += r.accepted as u64;
    } else {
        summary.refused += 1;
        tracing::warn!(attempt, tile, "result refused: {}", r.reason);
    }
    Ok(())
}
