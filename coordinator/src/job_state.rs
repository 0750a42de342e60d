//! A served job's shared state: its settings and scene package, the lease
//! table, the journal, who joined, and the status workers see. The gRPC
//! service and the executor both hold it.

use std::collections::BTreeMap;
use std::sync::atomic::AtomicU64;
use std::sync::{Arc, Condvar, Mutex};
use std::time::Instant;

use proto as pb;
use worker::JobSettings;

use crate::journal::{Journal, JournalWriter};
use crate::lease::{LeaseTable, WorkerId};
use crate::progress::Progress;

/// Where the job stands, as workers see it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JobStatus {
    /// Between phases (the coordinator is choosing δ): workers wait.
    Between,
    Running,
    Done,
}

/// Figures per worker, for the report.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct WorkerRecord {
    pub name: String,
    pub version: String,
    pub threads: u32,
    pub accepted: u64,
    pub duplicates: u64,
    pub refused: u64,
    pub paths: u64,
    #[serde(skip)]
    pub told_done: bool,
    #[serde(skip)]
    pub joined: Option<Instant>,
    /// The worker's last call of any kind.
    #[serde(skip)]
    pub last_seen: Option<Instant>,
}

/// Everything the service shares with the executor that drives phases.
pub struct JobState {
    pub job: JobSettings,
    pub spec: pb::JobSpec,
    pub scene: Arc<Vec<u8>>,
    pub digest: String,
    pub pilot_pixels: Vec<(u32, u32)>,
    pub table: Mutex<LeaseTable>,
    /// Signalled on every accepted result and on a failure.
    pub phase_done: Condvar,
    /// Notified whenever a worker has been told the job is done.
    pub told: tokio::sync::Notify,
    pub status: Mutex<JobStatus>,
    /// 1-based index of the current phase (journal key).
    pub phase_index: AtomicU64,
    pub workers: Mutex<BTreeMap<WorkerId, WorkerRecord>>,
    pub(crate) next_worker: AtomicU64,
    pub journal: Option<JournalWriter>,
    pub progress: Progress,
    /// When the first lease went out (the render's start, as users see it).
    pub first_lease: std::sync::OnceLock<Instant>,
    /// Duplicate results whose bits differed from the accepted one.
    pub nondeterministic: AtomicU64,
    /// Set when the job cannot finish (e.g. an in-process worker failed).
    failed: Mutex<Option<String>>,
    /// The image as accepted tiles land (kept only with `--status`).
    pub preview: Option<Mutex<crate::assemble::Image>>,
    /// Refused results by kind of reason (status page, metrics).
    pub refused_by_reason: Mutex<BTreeMap<&'static str, u64>>,
    /// When the engine started (ETA and the status page).
    pub started: Instant,
}

impl JobState {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        job: JobSettings,
        spec: pb::JobSpec,
        scene: Arc<Vec<u8>>,
        digest: String,
        table: LeaseTable,
        journal: Option<Journal>,
        progress: Progress,
    ) -> Self {
        Self {
            pilot_pixels: worker::sampler::pilot::pilot_pixels(job.width, job.height),
            job,
            spec,
            scene,
            digest,
            table: Mutex::new(table),
            phase_done: Condvar::new(),
            told: tokio::sync::Notify::new(),
            status: Mutex::new(JobStatus::Between),
            phase_index: AtomicU64::new(0),
            workers: Mutex::new(BTreeMap::new()),
            next_worker: AtomicU64::new(1),
            journal: journal.map(JournalWriter::spawn),
            progress,
            first_lease: std::sync::OnceLock::new(),
            nondeterministic: AtomicU64::new(0),
            failed: Mutex::new(None),
            preview: None,
            refused_by_reason: Mutex::new(BTreeMap::new()),
            started: Instant::now(),
        }
    }

    /// Marks the job as unable to finish; the executor returns the reason.
    pub fn fail(&self, reason: String) {
        if let Ok(mut f) = self.failed.lock() {
            f.get_or_insert(reason);
        }
        self.phase_done.notify_all();
    }

    pub fn failure(&self) -> Option<String> {
        self.failed.lock().ok().and_then(|f| f.clone())
    }

    pub fn status(&self) -> JobStatus {
        self.status.lock().map(|s| *s).unwrap_or(JobStatus::Done)
    }

    pub fn set_status(&self, s: JobStatus) {
        if let Ok(mut st) = self.status.lock() {
            *st = s;
        }
    }

    /// Records that `worker` heard the job is done.
    pub(crate) fn tell_done(&self, worker: WorkerId) {
        self.worker_event(worker, |w| w.told_done = true);
        self.told.notify_waiters();
    }

    /// True once every worker that joined has been told the job is done.
    pub fn all_workers_told(&self) -> bool {
        self.workers.lock().map(|w| w.values().all(|r| r.told_done)).unwrap_or(true)
    }

    pub(crate) fn worker_event(&self, id: WorkerId, f: impl FnOnce(&mut WorkerRecord)) {
        if let Ok(mut w) = self.workers.lock() {
            if let Some(r) = w.get_mut(&id) {
                f(r);
            }
        }
    }
}
