//! `render` over gRPC: the coordinator serves the job, in-process and remote
//! workers lease its tiles through the same API, and the engine's phases run
//! on the lease table. Accepted tiles are journaled for resume.

use std::collections::{BTreeMap, HashMap};
use std::net::SocketAddr;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use tokio::runtime::Runtime;
use worker::digest::digest;
use worker::net::session::SessionConfig;
use worker::net::wire::job_to_wire;
use worker::net::HandedScene;
use worker::{Budget, WorkItem, WorkOutput};

use crate::config::RenderConfig;
use crate::engine::{render_job, EngineError, Executor, RenderOutcome, Sink};
use crate::journal::{index, journal_path, Entry, Journal};
use crate::lease::{result_digest, LeaseCounters, LeaseTable};
use crate::progress::Progress;
use crate::render::{load_scene, write_outputs};
use crate::report::{write_report, Report};
use crate::service::{JobState, JobStatus, WorkerRecord};
use crate::tiling::tiles;

/// Runs phases on the lease table and waits for workers to finish them.
pub struct GrpcExecutor {
    state: Arc<JobState>,
    journaled: Journaled,
    pub from_journal: u64,
}

impl Executor for GrpcExecutor {
    fn run(&mut self, phase: &str, items: Vec<WorkItem>, sink: Sink) -> Result<(), EngineError> {
        let p = self.state.phase_index.fetch_add(1, Ordering::SeqCst) as u32 + 1;
        // journaled results go to the sink one by one; the table keeps only
        // their digests (to check late duplicates against)
        let mut done = vec![None; items.len()];
        for (slot, item) in done.iter_mut().zip(&items) {
            if let Some(o) = self.journaled_output(p, item) {
                *slot = Some(result_digest(&o));
                sink(o)?;
            }
        }
        let resumed = done.iter().filter(|d| d.is_some()).count();
        self.from_journal += resumed as u64;
        let st = &self.state;
        if resumed > 0 {
            tracing::info!(phase = p, resumed, "tiles taken from the journal");
        }
        let n = items.len();
        st.progress.start_phase(phase, (n - resumed) as u64);
        let poisoned = || EngineError::Executor("lease table poisoned".into());
        let mut table = st.table.lock().map_err(|_| poisoned())?;
        table.start_phase(items, done);
        st.set_status(JobStatus::Running);
        loop {
            let arrived = table.take_arrived();
            if !arrived.is_empty() {
                // fold outside the lock: the service keeps accepting meanwhile
                drop(table);
                arrived.into_iter().try_for_each(&mut *sink)?;
                table = st.table.lock().map_err(|_| poisoned())?;
                continue;
            }
            if table.is_complete() {
                break;
            }
            if let Some(e) = st.failure() {
                return Err(EngineError::Executor(e));
            }
            // woken by every accepted result and by a failure; otherwise
            // asleep until the first lease can expire
            let now = Instant::now();
            let wait = table.next_deadline(now).saturating_duration_since(now);
            let (t, _) = st.phase_done.wait_timeout(table, wait).map_err(|_| poisoned())?;
            table = t;
            table.expire(Instant::now());
        }
        st.set_status(JobStatus::Between);
        drop(table);
        st.progress.finish_phase();
        if let Some(j) = &st.journal {
            if let Err(e) = j.sync() {
                tracing::error!("{e}");
            }
        }
        Ok(())
    }
}

impl GrpcExecutor {
    /// The journal's result for `item` in phase `p`, if it is for this very
    /// item (taken: each is handed to the engine once).
    fn journaled_output(&mut self, p: u32, item: &WorkItem) -> Option<WorkOutput> {
        let e = self.journaled.remove(&(p, item.tile))?;
        (e.item == *item).then_some(e.output)
    }
}

/// Settings that make a journal belong to a job.
fn journal_header(cfg: &RenderConfig, digest: &str) -> BTreeMap<String, String> {
    let job = &cfg.job;
    let mut h = BTreeMap::new();
    let mut put = |k: &str, v: String| {
        h.insert(k.to_string(), v);
    };
    put("version", worker::VERSION.to_string());
    put("scene", digest.to_string());
    put("width", job.width.to_string());
    put("height", job.height.to_string());
    put("sampler", job.sampler.name().to_string());
    put(
        "budget",
        match job.budget {
            Budget::Spp(n) => format!("--spp {n}"),
            Budget::Threshold(d) => format!("--threshold {d:e}"),
        },
    );
    put("seed", job.seed.to_string());
    put("max-depth", job.max_depth.to_string());
    put("background", format!("{:?}", job.background));
    put("node-samples", job.tree.node_samples.to_string());
    put("max-level", job.tree.max_level.to_string());
    put("alpha", job.tree.alpha.to_string());
    put("unbiased", job.tree.unbiased.to_string());
    put("score", job.score.name().to_string());
    put("sequence", job.sequence.name().to_string());
    put("path-cost", job.path_cost.name().to_string());
    put("rounding", job.rounding.name().to_string());
    put("variance-spp", format!("{}..{}", job.variance.min_spp, job.variance.max_spp));
    put("tile-size", cfg.tile_size.to_string());
    put("camera", cfg.camera.to_string());
    if let Some(e) = &cfg.environment {
        put("environment", format!("{} ×{} {}°", e.path.display(), e.strength, e.rotation_deg));
    }
    h
}

/// Figures the distributed render adds to the report.
#[derive(serde::Serialize)]
pub struct DistributedReport {
    #[serde(flatten)]
    pub render: Report,
    pub listen: String,
    pub items_from_journal: u64,
    pub journal: Option<String>,
    pub leases: LeaseCounters,
    pub nondeterministic_duplicates: u64,
    pub workers: Vec<WorkerRecord>,
}

/// The render was stopped by SIGINT/SIGTERM; the journal holds its tiles.
#[derive(Debug, thiserror::Error)]
#[error("interrupted: {tiles} accepted tiles are in the journal {journal}; run the same command again to resume")]
pub struct Interrupted {
    pub tiles: u64,
    pub journal: String,
}

/// Journal entries of an earlier run by (phase, tile).
type Journaled = HashMap<(u32, u32), Entry>;
/// An in-process worker's task.
type LocalWorker =
    tokio::task::JoinHandle<Result<worker::net::session::SessionSummary, worker::net::session::SessionError>>;

/// The job's shared state, with its journal opened (or resumed), and the
/// parsed scene for the in-process workers (None when there are none).
fn job_state(cfg: &RenderConfig) -> anyhow::Result<(Arc<JobState>, Journaled, Option<HandedScene>)> {
    let job = &cfg.job;
    // the scene is loaded (and refused if malformed) before anything is served
    let loaded = load_scene(cfg)?;
    let package = if loaded.packaged {
        loaded.bytes
    } else {
        crate::scene_package::package(&cfg.scene, loaded.bytes, None).map_err(anyhow::Error::msg)?
    };
    let scene_digest = digest(&package);
    let handed = (cfg.serve.local_workers > 0).then(|| HandedScene::new(scene_digest.clone(), loaded.scene));
    let header = journal_header(cfg, &scene_digest);
    let (journal, entries) = Journal::open(&journal_path(&cfg.output), &header, cfg.serve.fresh, job)?;
    // the header already holds the scene digest and every setting
    let job_id = format!("{}/{:016x}", digest(format!("{header:?}").as_bytes()), process_epoch());
    let camera = cfg.camera.to_string();
    let spec = job_to_wire(job, &job_id, (!camera.is_empty()).then_some(camera.as_str()));
    let table = LeaseTable::new(cfg.serve.lease_timeout);
    let mut state = JobState::new(
        job.clone(),
        spec,
        Arc::new(package),
        scene_digest,
        table,
        Some(journal),
        Progress::new(cfg.quiet),
    );
    if cfg.serve.status.is_some() {
        state.preview = Some(std::sync::Mutex::new(crate::assemble::Image::new(job.width, job.height)));
    }
    Ok((Arc::new(state), index(entries), handed))
}

/// A random number per coordinator process: the job id's epoch, so that a
/// worker of an earlier process (same job, same port) is told to re-join.
fn process_epoch() -> u64 {
    use std::hash::{BuildHasher, Hasher};
    // std seeds RandomState from the OS's random source
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    h.write_u128(std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos()));
    h.write_u32(std::process::id());
    h.finish()
}

/// Starts the in-process workers; each talks to `url` like a remote one.
fn start_local_workers(
    rt: &Runtime,
    cfg: &RenderConfig,
    url: &str,
    state: &Arc<JobState>,
    handed: Option<HandedScene>,
) -> Vec<LocalWorker> {
    let n = cfg.serve.local_workers;
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let per_worker = if cfg.threads > 0 { cfg.threads } else { (cores / n.max(1)).max(1) };
    (0..n)
        .map(|i| {
            let session = SessionConfig {
                coordinator: url.to_string(),
                threads: per_worker,
                token: cfg.serve.token.clone(),
                name: format!("local-{i}"),
                stay: false,
                cache_dir: None,
                // in-process workers trust the coordinator's own certificate
                tls_ca: cfg.serve.tls.as_ref().map(|t| t.ca.clone()),
                tls_domain: cfg.serve.tls.as_ref().map(|_| "localhost".to_string()),
                give_up_after: Duration::from_secs(10),
                trace_ahead: cfg.trace_ahead,
                // beside the coordinator's allocation: idle priority or not at all
                trace_ahead_anywhere: false,
                handed: handed.clone(),
            };
            let st = state.clone();
            rt.spawn(async move {
                let r = worker::net::session::run(session, std::future::pending()).await;
                if let Err(e) = &r {
                    // our own worker failing is a bug or a setup problem: stop
                    // the job rather than wait for work that will never come
                    st.fail(format!("the in-process worker failed: {e}"));
                }
                r
            })
        })
        .collect()
}

/// `render` over gRPC: serve the job, run the engine on the lease table,
/// write the outputs once the image is complete.
pub fn run_distributed(cfg: &RenderConfig) -> anyhow::Result<DistributedReport> {
    let job = cfg.job.clone();
    let (state, journaled, handed) = job_state(cfg)?;
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
    let addr = cfg.serve.listen;
    let listener =
        rt.block_on(tokio::net::TcpListener::bind(addr)).with_context(|| format!("cannot listen on {addr}"))?;
    let bound = listener.local_addr()?;
    worker::console::err(&format!("listening on {}://{bound}", cfg.scheme()));
    let tls = cfg.serve.tls.as_ref().map(crate::server::tls_config).transpose()?;
    let (shutdown_tx, shutdown_rx) = tokio::sync::oneshot::channel::<()>();
    let server = rt.spawn(crate::server::run(listener, state.clone(), cfg.serve.token.clone(), tls, async {
        let _ = shutdown_rx.await;
    }));
    let status_stop = start_status_page(&rt, cfg, &state)?;
    let local = if bound.ip().is_unspecified() { SocketAddr::from(([127, 0, 0, 1], bound.port())) } else { bound };
    let sessions = start_local_workers(&rt, cfg, &format!("{}://{local}", cfg.scheme()), &state, handed);

    // a signal flushes the journal and stops the engine, which returns
    let interrupted = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let (signal_state, flag) = (state.clone(), interrupted.clone());
    rt.spawn(async move {
        crate::server::signal().await;
        flag.store(true, Ordering::SeqCst);
        signal_state.fail("interrupted".into());
    });
    let tiles = tiles(job.width, job.height, cfg.tile_size);
    let engine_state = state.clone();
    let engine_start = Instant::now();
    let engine = std::thread::spawn(move || {
        let mut exec = GrpcExecutor { state: engine_state, journaled, from_journal: 0 };
        let r = render_job(&job, &tiles, &mut exec);
        (r, exec.from_journal)
    });
    let (outcome, from_journal) = engine.join().map_err(|_| anyhow::anyhow!("the render engine panicked"))?;
    let mut outcome = match outcome {
        Ok(o) => o,
        Err(e) => {
            let stopped = stop_journal(&state);
            rt.shutdown_timeout(Duration::from_secs(2));
            if interrupted.load(Ordering::SeqCst) {
                return Err(stopped.into());
            }
            return Err(e.into());
        }
    };
    outcome.waited = state.first_lease.get().map_or(Duration::ZERO, |t| t.saturating_duration_since(engine_start));
    state.set_status(JobStatus::Done);
    finish_serving(&rt, &state, sessions, shutdown_tx, server);
    let written = write_distributed(cfg, &state, &outcome, bound, from_journal);
    if let Some(stop) = status_stop {
        std::thread::sleep(cfg.serve.status_linger);
        let _ = stop.send(());
    }
    rt.shutdown_timeout(Duration::from_secs(2));
    written
}

/// Starts the status page if `--status` asked for one; the sender stops it.
fn start_status_page(
    rt: &Runtime,
    cfg: &RenderConfig,
    state: &Arc<JobState>,
) -> anyhow::Result<Option<tokio::sync::oneshot::Sender<()>>> {
    let Some(addr) = cfg.serve.status else { return Ok(None) };
    let listener = rt
        .block_on(tokio::net::TcpListener::bind(addr))
        .with_context(|| format!("cannot listen on --status {addr}"))?;
    let bound = listener.local_addr()?;
    // on loopback the page is open, like the gRPC port; elsewhere it needs the token
    let token = (!bound.ip().is_loopback()).then(|| cfg.serve.token.clone().map(Arc::new)).flatten();
    let router = crate::status::router(state.clone(), cfg.scene.display().to_string(), token);
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    rt.spawn(async move {
        if let Err(e) = crate::status::serve(listener, router, async {
            let _ = rx.await;
        })
        .await
        {
            tracing::warn!("the status page stopped: {e}");
        }
    });
    worker::console::err(&format!("status page on http://{bound}/"));
    Ok(Some(tx))
}

/// Flushes the journal of a job that stops before its end.
fn stop_journal(state: &JobState) -> Interrupted {
    let mut stopped = Interrupted { tiles: 0, journal: String::new() };
    if let Some(j) = &state.journal {
        let _ = j.sync();
        stopped = Interrupted { tiles: j.appended(), journal: j.path().display().to_string() };
    }
    stopped
}

/// Lets workers hear that the job is done before the server goes away.
fn finish_serving(
    rt: &Runtime,
    state: &JobState,
    sessions: Vec<
        tokio::task::JoinHandle<Result<worker::net::session::SessionSummary, worker::net::session::SessionError>>,
    >,
    shutdown: tokio::sync::oneshot::Sender<()>,
    server: tokio::task::JoinHandle<anyhow::Result<()>>,
) {
    rt.block_on(async {
        let grace = tokio::time::Instant::now() + Duration::from_millis(proto::MAX_HEARTBEAT_MS + 1000);
        loop {
            // registered before the check, so a worker told in between still wakes us
            let told = state.told.notified();
            if state.all_workers_told() {
                break;
            }
            if tokio::time::timeout_at(grace, told).await.is_err() {
                break;
            }
        }
        for s in sessions {
            match tokio::time::timeout(Duration::from_secs(5), s).await {
                Ok(Ok(Ok(_))) => {}
                Ok(Ok(Err(e))) => tracing::warn!("in-process worker ended with: {e}"),
                _ => tracing::warn!("in-process worker did not stop in time"),
            }
        }
        let _ = shutdown.send(());
        if let Ok(Ok(Err(e))) = tokio::time::timeout(Duration::from_secs(2), server).await {
            tracing::warn!("{e:#}");
        }
    });
}

/// Writes the outputs, then removes the journal (the image is durable).
fn write_distributed(
    cfg: &RenderConfig,
    state: &JobState,
    outcome: &RenderOutcome,
    bound: SocketAddr,
    from_journal: u64,
) -> anyhow::Result<DistributedReport> {
    let report = write_outputs(cfg, &state.digest, outcome)?;
    let jpath = journal_path(&cfg.output);
    let _ = std::fs::remove_file(&jpath);
    let counters = state.table.lock().map(|t| t.counters.clone()).unwrap_or_default();
    let workers = state.workers.lock().map(|w| w.values().cloned().collect()).unwrap_or_default();
    let dreport = DistributedReport {
        render: report,
        listen: bound.to_string(),
        items_from_journal: from_journal,
        journal: Some(jpath.display().to_string()),
        leases: counters,
        nondeterministic_duplicates: state.nondeterministic.load(Ordering::Relaxed),
        workers,
    };
    if let Some(p) = &cfg.outputs.report {
        write_report(p, &dreport)?;
    }
    Ok(dreport)
}
