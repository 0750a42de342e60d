//! `render` over gRPC: the coordinator serves the job, in-process and remote
//! workers lease its tiles through the same API, and the engine's phases run
//! on the lease table. Accepted tiles are journaled for resume.

use std::collections::{BTreeMap, HashMap};
use std::net::SocketAddr;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use proto::render_server::RenderServer;
use proto::MAX_MESSAGE_BYTES;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::{Identity, Server, ServerTlsConfig};
use worker::session::{digest, resolve_token, SessionConfig, TOKEN_ENV};
use worker::wire::{job_to_wire, lease_from_wire, lease_to_wire, output_from_wire};
use worker::{Budget, JobSettings, WorkItem, WorkOutput};

use crate::cli::RenderArgs;
use crate::engine::{render_job, EngineError, Executor};
use crate::journal::{index, journal_path, Entry, Journal};
use crate::lease::{LeaseCounters, LeaseTable};
use crate::progress::Progress;
use crate::render::{job_from_args, load_scene, output_path, write_outputs, write_report, Report};
use crate::service::{JobState, JobStatus, RenderService, TokenCheck, WorkerRecord};
use crate::tiling::tiles;

/// Runs phases on the lease table and waits for workers to finish them.
pub struct GrpcExecutor {
    state: Arc<JobState>,
    journaled: HashMap<(u32, u32), Entry>,
    pub from_journal: u64,
}

impl Executor for GrpcExecutor {
    fn run(&mut self, phase: &str, items: Vec<WorkItem>) -> Result<Vec<WorkOutput>, EngineError> {
        let st = &self.state;
        let p = st.phase_index.fetch_add(1, Ordering::SeqCst) as u32 + 1;
        let prefilled: Vec<Option<WorkOutput>> = items
            .iter()
            .map(|item| {
                let e = self.journaled.get(&(p, item.tile))?;
                let same = lease_from_wire(&e.work, &st.job).ok().is_some_and(|w| w == *item);
                if !same {
                    return None;
                }
                output_from_wire(e.result.result.as_ref(), item, &st.job, &st.pilot_pixels).ok()
            })
            .collect();
        let resumed = prefilled.iter().filter(|p| p.is_some()).count();
        self.from_journal += resumed as u64;
        if resumed > 0 {
            tracing::info!(phase = p, resumed, "tiles taken from the journal");
        }
        if let Ok(mut cur) = st.current.lock() {
            *cur = items.iter().map(|i| (i.tile, lease_to_wire(0, i, 0))).collect();
        }
        let n = items.len();
        st.progress.start_phase(phase, (n - resumed) as u64);
        let mut table = st.table.lock().map_err(|_| EngineError::Executor("lease table poisoned".into()))?;
        table.start_phase(items, prefilled);
        st.set_status(JobStatus::Running);
        while !table.is_complete() {
            if let Some(e) = st.failure() {
                return Err(EngineError::Executor(e));
            }
            let (t, _) = st
                .phase_done
                .wait_timeout(table, Duration::from_millis(200))
                .map_err(|_| EngineError::Executor("lease table poisoned".into()))?;
            table = t;
            table.expire(Instant::now());
        }
        st.set_status(JobStatus::Between);
        let results = table.take_results();
        drop(table);
        st.progress.finish_phase();
        if let Some(j) = &st.journal {
            if let Ok(mut j) = j.lock() {
                if let Err(e) = j.sync() {
                    tracing::error!("{e}");
                }
            }
        }
        results
            .into_iter()
            .map(|r| r.ok_or_else(|| EngineError::Executor("a phase completed with a missing result".into())))
            .collect()
    }
}

/// Settings that make a journal belong to a job.
fn journal_header(job: &JobSettings, args: &RenderArgs, digest: &str) -> BTreeMap<String, String> {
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
    put("variance-spp", format!("{}..{}", job.variance.min_spp, job.variance.max_spp));
    put("tile-size", args.tile_size.to_string());
    put("camera", args.camera.clone().unwrap_or_default());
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

pub fn run_distributed(args: &RenderArgs) -> anyhow::Result<DistributedReport> {
    let job = job_from_args(args)?;
    // the scene is loaded (and refused if malformed) before anything is served
    let loaded = load_scene(args, &job)?;
    let package = crate::scene_package::package(&args.scene, loaded.bytes).map_err(anyhow::Error::msg)?;
    let scene_digest = digest(&package);
    let addr: SocketAddr = args.listen.parse().with_context(|| {
        format!("--listen {:?} is not HOST:PORT with a numeric IP (e.g. 127.0.0.1:0 or 0.0.0.0:7000)", args.listen)
    })?;
    let token = resolve_token(args.token.as_deref(), args.token_file.as_deref()).map_err(anyhow::Error::msg)?;
    if !addr.ip().is_loopback() && token.is_none() && !args.insecure {
        bail!(
            "--listen {addr} admits other machines, so workers must authenticate: give --token, --token-file or ${TOKEN_ENV} \
             (or --insecure to run without one on a trusted network)"
        );
    }
    if !(args.lease_timeout.is_finite() && args.lease_timeout >= 0.05) {
        bail!("--lease-timeout {} must be at least 0.05 seconds", args.lease_timeout);
    }
    let out = output_path(args);
    let jpath = journal_path(&out);
    let header = journal_header(&job, args, &scene_digest);
    let (journal, entries) = Journal::open(&jpath, &header, args.fresh)?;
    let journaled = index(entries);
    // the header already holds the scene digest and every setting
    let job_id = digest(format!("{header:?}").as_bytes());
    let spec = job_to_wire(&job, &job_id, args.camera.as_deref());
    let progress = Progress::new(args.quiet);
    let table = LeaseTable::new(Duration::from_secs_f64(args.lease_timeout));
    let state = Arc::new(JobState::new(
        job.clone(),
        spec,
        Arc::new(package),
        scene_digest.clone(),
        table,
        Some(journal),
        progress,
    ));

    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
    let listener =
        rt.block_on(tokio::net::TcpListener::bind(addr)).with_context(|| format!("cannot listen on {addr}"))?;
    let bound = listener.local_addr()?;
    let scheme = if args.tls_cert.is_some() { "https" } else { "http" };
    eprintln!("listening on {scheme}://{bound}");

    // the server: health + the render service behind the token check
    let (shutdown_tx, shutdown_rx) = tokio::sync::oneshot::channel::<()>();
    let render = RenderServer::new(RenderService { state: state.clone() })
        .max_decoding_message_size(MAX_MESSAGE_BYTES)
        .max_encoding_message_size(MAX_MESSAGE_BYTES);
    let render = InterceptedService::new(render, TokenCheck(token.clone().map(Arc::new)));
    let mut builder = Server::builder();
    if let (Some(c), Some(k)) = (&args.tls_cert, &args.tls_key) {
        let cert = std::fs::read(c).with_context(|| format!("cannot read --tls-cert {}", c.display()))?;
        let key = std::fs::read(k).with_context(|| format!("cannot read --tls-key {}", k.display()))?;
        builder = builder
            .tls_config(ServerTlsConfig::new().identity(Identity::from_pem(cert, key)))
            .context("TLS setup failed")?;
    }
    let server = rt.spawn(async move {
        let (reporter, health) = tonic_health::server::health_reporter();
        reporter.set_serving::<RenderServer<RenderService>>().await;
        builder
            .add_service(health)
            .add_service(render)
            .serve_with_incoming_shutdown(tokio_stream::wrappers::TcpListenerStream::new(listener), async {
                let _ = shutdown_rx.await;
            })
            .await
    });

    // in-process workers, over the same API
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let per_worker = if args.threads > 0 { args.threads } else { (cores / args.local_workers.max(1)).max(1) };
    let local_url = format!(
        "{scheme}://{}",
        if bound.ip().is_unspecified() { SocketAddr::from(([127, 0, 0, 1], bound.port())) } else { bound }
    );
    let mut sessions = Vec::new();
    for i in 0..args.local_workers {
        let cfg = SessionConfig {
            coordinator: local_url.clone(),
            threads: per_worker,
            token: token.clone(),
            name: format!("local-{i}"),
            stay: false,
            cache_dir: None,
            tls_ca: None,
            give_up_after: Duration::from_secs(10),
        };
        let st = state.clone();
        sessions.push(rt.spawn(async move {
            let r = worker::session::run(cfg, std::future::pending()).await;
            if let Err(e) = &r {
                // our own worker failing is a bug or a setup problem: stop
                // the job rather than wait for work that will never come
                st.fail(format!("the in-process worker failed: {e}"));
            }
            r
        }));
    }

    // the engine on its own thread; this thread watches for signals
    let tiles = tiles(job.width, job.height, args.tile_size);
    let engine_state = state.clone();
    let engine_job = job.clone();
    let engine = std::thread::spawn(move || {
        let mut exec = GrpcExecutor { state: engine_state, journaled, from_journal: 0 };
        let r = render_job(&engine_job, &tiles, &mut exec);
        (r, exec.from_journal)
    });
    let signal_state = state.clone();
    rt.spawn(async move {
        wait_for_signal().await;
        if let Some(j) = &signal_state.journal {
            if let Ok(mut j) = j.lock() {
                let _ = j.sync();
                eprintln!(
                    "interrupted: {} accepted tiles are in the journal {}; run the same command again to resume",
                    j.appended,
                    j.path().display()
                );
            }
        }
        std::process::exit(130);
    });
    let (outcome, from_journal) = engine.join().map_err(|_| anyhow::anyhow!("the render engine panicked"))?;
    let outcome = outcome?;
    state.set_status(JobStatus::Done);

    // let workers hear that the job is done before the server goes away
    let grace = Instant::now() + Duration::from_millis(proto::MAX_HEARTBEAT_MS + 1000);
    while !state.all_workers_told() && Instant::now() < grace {
        std::thread::sleep(Duration::from_millis(20));
    }
    for s in sessions {
        match rt.block_on(async { tokio::time::timeout(Duration::from_secs(5), s).await }) {
            Ok(Ok(Ok(_))) => {}
            Ok(Ok(Err(e))) => tracing::warn!("in-process worker ended with: {e}"),
            _ => tracing::warn!("in-process worker did not stop in time"),
        }
    }
    let _ = shutdown_tx.send(());
    let _ = rt.block_on(async { tokio::time::timeout(Duration::from_secs(2), server).await });

    let report = write_outputs(args, &job, &scene_digest, &outcome)?;
    // the image is safely written: the journal has done its job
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
    if let Some(p) = &args.report {
        write_report(p, &dreport)?;
    }
    Ok(dreport)
}

async fn wait_for_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => {}
                    _ = term.recv() => {}
                }
            }
            Err(_) => {
                let _ = tokio::signal::ctrl_c().await;
            }
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}
