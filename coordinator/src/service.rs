//! The gRPC service: validates requests, delegates to the lease table and
//! the journal, and maps domain outcomes to `tonic::Status` in one place.
//! No policy lives here.

use std::pin::Pin;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Instant;

use proto::render_server::Render;
use proto::{self as pb, PROTOCOL_VERSION, SCENE_CHUNK_BYTES};
use tonic::{Request, Response, Status};
use worker::net::wire::{lease_to_wire, output_from_wire};

use crate::lease::{SubmitOutcome, WorkerId};

pub use crate::job_state::{JobState, JobStatus, WorkerRecord};

fn internal<T>(_: T) -> Status {
    Status::internal("coordinator state is poisoned")
}

pub struct RenderService {
    pub state: Arc<JobState>,
}

type SceneStream = Pin<Box<dyn tokio_stream::Stream<Item = Result<pb::SceneChunk, Status>> + Send>>;

#[tonic::async_trait]
impl Render for RenderService {
    async fn join(&self, req: Request<pb::JoinRequest>) -> Result<Response<pb::JoinReply>, Status> {
        let r = req.into_inner();
        if r.protocol_version != PROTOCOL_VERSION {
            return Err(Status::failed_precondition(format!(
                "protocol version mismatch: the worker speaks {}, this coordinator speaks {PROTOCOL_VERSION}; run matching versions of worker and coordinator",
                r.protocol_version
            )));
        }
        let needed = self.state.job.sampler.name();
        if !r.features.iter().any(|f| f == needed) {
            return Err(Status::failed_precondition(format!(
                "this job needs the sampler {needed:?}, which the worker does not offer (it offers {:?}); run a worker of this coordinator's build",
                r.features
            )));
        }
        if r.worker_version != worker::BUILD {
            return Err(Status::failed_precondition(format!(
                "the worker is build {:?} but this coordinator is build {:?}: bit-identical images need the same code, so run the worker binary built with this coordinator",
                r.worker_version,
                worker::BUILD
            )));
        }
        let id = self.state.next_worker.fetch_add(1, Ordering::Relaxed);
        let n = {
            let mut w = self.state.workers.lock().map_err(internal)?;
            w.insert(
                id,
                WorkerRecord {
                    name: r.worker_name.clone(),
                    version: r.worker_version,
                    threads: r.threads,
                    joined: Some(Instant::now()),
                    last_seen: Some(Instant::now()),
                    ..Default::default()
                },
            );
            w.len()
        };
        self.state.progress.set_workers(n);
        tracing::info!(worker = id, name = %r.worker_name, threads = r.threads, "worker joined");
        let timeout = self.state.table.lock().map_err(internal)?.lease_timeout;
        Ok(Response::new(pb::JoinReply {
            worker_id: id,
            job: Some(self.state.spec.clone()),
            scene_digest: self.state.digest.clone(),
            scene_size: self.state.scene.len() as u64,
            lease_timeout_ms: timeout.as_millis() as u64,
            protocol_version: PROTOCOL_VERSION,
        }))
    }

    type FetchSceneStream = SceneStream;

    async fn fetch_scene(&self, req: Request<pb::FetchSceneRequest>) -> Result<Response<SceneStream>, Status> {
        let r = req.into_inner();
        self.this_job(&r.job_id)?;
        if r.scene_digest != self.state.digest {
            return Err(Status::not_found(format!("this coordinator serves only scene {}", self.state.digest)));
        }
        let scene = self.state.scene.clone();
        let chunks = (0..scene.len().div_ceil(SCENE_CHUNK_BYTES).max(1)).map(move |i| {
            let start = (i * SCENE_CHUNK_BYTES).min(scene.len());
            let end = (start + SCENE_CHUNK_BYTES).min(scene.len());
            Ok(pb::SceneChunk { offset: start as u64, data: scene[start..end].to_vec() })
        });
        Ok(Response::new(Box::pin(tokio_stream::iter(chunks))))
    }

    async fn lease(&self, req: Request<pb::LeaseRequest>) -> Result<Response<pb::LeaseReply>, Status> {
        let r = req.into_inner();
        self.this_job(&r.job_id)?;
        self.known(r.worker_id)?;
        let reply = match self.state.status() {
            JobStatus::Done => {
                self.state.tell_done(r.worker_id);
                pb::lease_reply::Reply::Done(true)
            }
            JobStatus::Between => pb::lease_reply::Reply::RetryAfterMs(20),
            JobStatus::Running => {
                let now = Instant::now();
                let mut table = self.state.table.lock().map_err(internal)?;
                let max = (r.max_items as usize).clamp(1, 64);
                let leases = table.lease(r.worker_id, max, now);
                if leases.is_empty() {
                    pb::lease_reply::Reply::RetryAfterMs(50)
                } else {
                    self.state.first_lease.get_or_init(|| now);
                    let items = leases
                        .iter()
                        .map(|(a, item, deadline)| {
                            let mut l =
                                lease_to_wire(*a, item, deadline.saturating_duration_since(now).as_millis() as u64);
                            l.job_id.clone_from(&self.state.spec.job_id);
                            l
                        })
                        .collect();
                    pb::lease_reply::Reply::Leases(pb::Leases { items })
                }
            }
        };
        Ok(Response::new(pb::LeaseReply { reply: Some(reply) }))
    }

    async fn heartbeat(&self, req: Request<pb::HeartbeatRequest>) -> Result<Response<pb::HeartbeatReply>, Status> {
        let r = req.into_inner();
        self.this_job(&r.job_id)?;
        self.known(r.worker_id)?;
        let done = self.state.status() == JobStatus::Done;
        if done {
            self.state.tell_done(r.worker_id);
        }
        let cancelled = self.state.table.lock().map_err(internal)?.heartbeat(r.worker_id, &r.attempts, Instant::now());
        Ok(Response::new(pb::HeartbeatReply { cancelled, job_done: done }))
    }

    async fn release(&self, req: Request<pb::ReleaseRequest>) -> Result<Response<pb::ReleaseReply>, Status> {
        let r = req.into_inner();
        self.this_job(&r.job_id)?;
        self.known(r.worker_id)?;
        let released = self.state.table.lock().map_err(internal)?.release(r.worker_id, &r.attempts);
        if released > 0 {
            tracing::info!(worker = r.worker_id, released, "a worker handed back its leases");
        }
        Ok(Response::new(pb::ReleaseReply { released: released as u32 }))
    }

    async fn submit(&self, req: Request<pb::SubmitRequest>) -> Result<Response<pb::SubmitReply>, Status> {
        let r = req.into_inner();
        self.this_job(&r.job_id)?;
        self.known(r.worker_id)?;
        let st = &self.state;
        // decode and validate outside the table's lock: it is the costly part
        let item = st.table.lock().map_err(internal)?.item_of(r.attempt);
        let decoded = item
            .as_ref()
            .map(|item| output_from_wire(r.result.as_ref(), item, &st.job, &st.pilot_pixels).map_err(|e| e.0));
        // the journal records accepted results and the status page paints
        // them; keep a copy only when one of them runs
        let copy = match (st.preview.is_some() || st.journal.is_some(), &decoded) {
            (true, Some(Ok(o))) => Some(o.clone()),
            _ => None,
        };
        // `submit` decodes only attempts of the current phase, and those
        // have an item, so `decoded` is there whenever it is asked for
        let outcome = st.table.lock().map_err(internal)?.submit(r.worker_id, r.attempt, r.tile, |_| {
            decoded.unwrap_or_else(|| Err(format!("attempt {} is not of the current phase", r.attempt)))
        });
        // the engine folds each accepted result as it comes
        let wake = matches!(outcome, SubmitOutcome::Accepted { .. });
        let reply = match outcome {
            SubmitOutcome::Accepted { phase } => {
                let paths = traced_of(&r);
                st.worker_event(r.worker_id, |w| {
                    w.accepted += 1;
                    w.paths = w.paths.saturating_add(paths);
                });
                st.progress.tile_done(paths);
                if let (Some(p), Some(o)) = (&st.preview, &copy) {
                    if let Ok(mut img) = p.lock() {
                        img.paint(o);
                    }
                }
                // the phase and the item were read under the table's lock with
                // the acceptance, so a pass that starts meanwhile cannot
                // relabel this result (an accepted attempt always has its item)
                if let (Some(j), Some(item), Some(o)) = (&st.journal, item, copy) {
                    // handed to the journal's thread: no disk wait on this one
                    j.append(phase as u32, item, o);
                }
                pb::SubmitReply { accepted: true, duplicate: false, reason: String::new() }
            }
            SubmitOutcome::Duplicate { differs } => {
                if differs {
                    st.nondeterministic.fetch_add(1, Ordering::Relaxed);
                    tracing::error!(
                        tile = r.tile,
                        "a duplicate result differs from the accepted one: results are not deterministic"
                    );
                }
                st.worker_event(r.worker_id, |w| w.duplicates += 1);
                pb::SubmitReply { accepted: false, duplicate: true, reason: String::new() }
            }
            SubmitOutcome::Refused(reason) => {
                tracing::warn!(worker = r.worker_id, attempt = r.attempt, tile = r.tile, "refused a result: {reason}");
                st.worker_event(r.worker_id, |w| w.refused += 1);
                if let Ok(mut by) = st.refused_by_reason.lock() {
                    *by.entry(refusal_kind(&reason)).or_default() += 1;
                }
                pb::SubmitReply { accepted: false, duplicate: false, reason }
            }
        };
        if wake {
            st.phase_done.notify_all();
        }
        Ok(Response::new(reply))
    }
}

/// A refusal's kind, for counting (the reason text names the details).
fn refusal_kind(reason: &str) -> &'static str {
    if reason.contains("never issued") || reason.contains("not of the current phase") {
        "not_issued"
    } else if reason.contains("issued to worker") {
        "other_workers_attempt"
    } else if reason.contains("issued for tile") {
        "wrong_tile"
    } else {
        "invalid_result"
    }
}

fn traced_of(r: &pb::SubmitRequest) -> u64 {
    match &r.result {
        Some(pb::submit_request::Result::TileResult(t)) => t.stats.as_ref().map_or(0, |s| s.traced),
        Some(pb::submit_request::Result::PilotResult(p)) => p.stats.as_ref().map_or(0, |s| s.traced),
        None => 0,
    }
}

impl RenderService {
    /// Refuses a call for another job, or for this job under an earlier
    /// coordinator process (its epoch differs): ABORTED tells the worker to
    /// join again and re-read the job instead of rendering stale settings.
    fn this_job(&self, job_id: &str) -> Result<(), Status> {
        if job_id == self.state.spec.job_id {
            return Ok(());
        }
        Err(Status::aborted(format!(
            "this call is for job {job_id:?} but this coordinator runs job {:?} (another job, or a restarted coordinator): join again",
            self.state.spec.job_id
        )))
    }

    /// Checks the worker joined, and notes that it was seen now.
    fn known(&self, id: WorkerId) -> Result<(), Status> {
        let known = match self.state.workers.lock().map_err(internal)?.get_mut(&id) {
            Some(w) => {
                w.last_seen = Some(Instant::now());
                true
            }
            None => false,
        };
        if known {
            Ok(())
        } else {
            Err(Status::not_found(format!("worker {id} has not joined this job; join first")))
        }
    }
}

/// Checks the shared token in `authorization: Bearer <token>`.
#[derive(Clone)]
pub struct TokenCheck(pub Option<Arc<String>>);

impl tonic::service::Interceptor for TokenCheck {
    fn call(&mut self, req: Request<()>) -> Result<Request<()>, Status> {
        let Some(token) = &self.0 else { return Ok(req) };
        let given = bearer(req.metadata().get("authorization").and_then(|v| v.to_str().ok()));
        match given {
            Some(g) if constant_time_eq(g.as_bytes(), token.as_bytes()) => Ok(req),
            Some(_) => Err(Status::unauthenticated("wrong token: give the worker the coordinator's --token")),
            None => Err(Status::unauthenticated(
                "this coordinator requires a token: start the worker with --token, --token-file or $ENTROPY_TREE_TOKEN",
            )),
        }
    }
}

/// The token of an `authorization: Bearer <token>` value.
pub fn bearer(header: Option<&str>) -> Option<&str> {
    header?.strip_prefix("Bearer ")
}

pub fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

#[cfg(test)]
#[path = "service_tests.rs"]
mod tests;
