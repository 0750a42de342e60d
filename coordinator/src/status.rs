//! The live status page (`--status ADDR`): the image so far and its heat
//! map, progress with an ETA, a table of workers, and the same facts as
//! `/status.json` and in the Prometheus text format at `/metrics`. Served
//! with axum (the hyper/tower stack tonic already uses); read-only.
//!
//! Routes: `/` (the page), `/status.json`, `/metrics`, `/image.png`,
//! `/heatmap.png`. Off a loopback address every route needs the job's token,
//! as `Authorization: Bearer T` or `?token=T` (what a browser can send).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Instant;

use axum::extract::{Query, State};
use axum::http::{header, HeaderMap, StatusCode};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::get;
use axum::Router;

use crate::lease::LeaseCounters;
use crate::service::{JobState, JobStatus};

/// One worker's row.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct WorkerStatus {
    pub id: u64,
    pub name: String,
    pub threads: u32,
    pub tiles_done: u64,
    pub paths: u64,
    pub paths_per_second: f64,
    /// Seconds since the worker's last call.
    pub last_seen_seconds: f64,
    pub leases_held: usize,
    pub leases_expired: u64,
    pub results_refused: u64,
    pub done: bool,
}

/// Everything the page shows (`/status.json`).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Status {
    pub scene: String,
    pub width: u32,
    pub height: u32,
    pub sampler: String,
    /// "waiting", "running", "between phases" or "done".
    pub state: String,
    pub phase: String,
    pub phase_index: u64,
    pub tiles_done: u64,
    pub tiles_total: u64,
    /// Of the current phase; 100 once the job is done.
    pub percent: f64,
    pub paths: u64,
    pub paths_per_second: f64,
    pub elapsed_seconds: f64,
    /// The current phase's remaining time at its rate so far.
    pub eta_seconds: Option<f64>,
    pub workers: Vec<WorkerStatus>,
    pub leases: LeaseCounters,
    pub refused_by_reason: BTreeMap<String, u64>,
    pub journal_bytes: u64,
}

#[derive(Clone)]
struct App {
    state: Arc<JobState>,
    scene: String,
    token: Option<Arc<String>>,
}

/// The page's routes over the job's state; `token` None = open (loopback).
pub fn router(state: Arc<JobState>, scene: String, token: Option<Arc<String>>) -> Router {
    Router::new()
        .route("/", get(page))
        .route("/status.json", get(status_json))
        .route("/metrics", get(metrics))
        .route("/image.png", get(image_png))
        .route("/heatmap.png", get(heatmap_png))
        .with_state(App { state, scene, token })
}

/// Serves `router` on `listener` until `shutdown` resolves.
pub async fn serve(
    listener: tokio::net::TcpListener,
    router: Router,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    axum::serve(listener, router).with_graceful_shutdown(shutdown).await
}

fn authorised(app: &App, headers: &HeaderMap, query: &BTreeMap<String, String>) -> bool {
    let Some(want) = &app.token else { return true };
    let bearer = crate::service::bearer(headers.get(header::AUTHORIZATION).and_then(|v| v.to_str().ok()));
    let given = bearer.or(query.get("token").map(String::as_str));
    given.is_some_and(|g| crate::service::constant_time_eq(g.as_bytes(), want.as_bytes()))
}

type Q = Query<BTreeMap<String, String>>;

fn refuse() -> Response {
    (StatusCode::UNAUTHORIZED, "the status page needs the job's token: ?token=… or Authorization: Bearer …\n")
        .into_response()
}

async fn page(State(app): State<App>, headers: HeaderMap, Query(q): Q) -> Response {
    if !authorised(&app, &headers, &q) {
        return refuse();
    }
    Html(include_str!("status.html")).into_response()
}

async fn status_json(State(app): State<App>, headers: HeaderMap, Query(q): Q) -> Response {
    if !authorised(&app, &headers, &q) {
        return refuse();
    }
    match serde_json::to_string(&snapshot(&app.state, &app.scene)) {
        Ok(json) => {
            ([(header::CONTENT_TYPE, "application/json"), (header::CACHE_CONTROL, "no-store")], json).into_response()
        }
        Err(e) => (StatusCode::INTERNAL_SERVER_ERROR, e.to_string()).into_response(),
    }
}

async fn metrics(State(app): State<App>, headers: HeaderMap, Query(q): Q) -> Response {
    if !authorised(&app, &headers, &q) {
        return refuse();
    }
    let text = prometheus_text(&snapshot(&app.state, &app.scene));
    ([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], text).into_response()
}

async fn image_png(State(app): State<App>, headers: HeaderMap, Query(q): Q) -> Response {
    if !authorised(&app, &headers, &q) {
        return refuse();
    }
    png_of(&app.state, |img| {
        let rgb = crate::preview::preview_rgb(img);
        crate::preview::encode_png(img.width, img.height, &rgb, &[])
    })
}

async fn heatmap_png(State(app): State<App>, headers: HeaderMap, Query(q): Q) -> Response {
    if !authorised(&app, &headers, &q) {
        return refuse();
    }
    let job = app.state.job.clone();
    png_of(&app.state, move |img| {
        let (lo, hi) = crate::preview::heat_scale(&job, img);
        let (w, h, data, text) = crate::preview::heatmap(img, lo, hi);
        crate::preview::encode_png(w, h, &data, &text)
    })
}

fn png_of(state: &JobState, encode: impl FnOnce(&crate::assemble::Image) -> Result<Vec<u8>, String>) -> Response {
    let bytes = match state.preview.as_ref().map(|p| p.lock().map(|img| encode(&img))) {
        Some(Ok(Ok(b))) => b,
        _ => return (StatusCode::SERVICE_UNAVAILABLE, "no image yet\n").into_response(),
    };
    ([(header::CONTENT_TYPE, "image/png"), (header::CACHE_CONTROL, "no-store")], bytes).into_response()
}

/// The job's state now.
pub fn snapshot(st: &JobState, scene: &str) -> Status {
    let now = Instant::now();
    let phase = st.progress.snapshot();
    let status = st.status();
    let (held, expired, counters) = match st.table.lock() {
        Ok(t) => (t.leases_held(), t.expired_by_worker.clone(), t.counters.clone()),
        Err(_) => Default::default(),
    };
    let workers: Vec<WorkerStatus> = st
        .workers
        .lock()
        .map(|w| {
            w.iter()
                .map(|(&id, r)| {
                    let alive = r.joined.map_or(0.0, |t| now.duration_since(t).as_secs_f64());
                    WorkerStatus {
                        id,
                        name: r.name.clone(),
                        threads: r.threads,
                        tiles_done: r.accepted,
                        paths: r.paths,
                        paths_per_second: r.paths as f64 / alive.max(1e-9),
                        last_seen_seconds: r.last_seen.map_or(f64::INFINITY, |t| now.duration_since(t).as_secs_f64()),
                        leases_held: held.get(&id).copied().unwrap_or(0),
                        leases_expired: expired.get(&id).copied().unwrap_or(0),
                        results_refused: r.refused,
                        done: r.told_done,
                    }
                })
                .collect()
        })
        .unwrap_or_default();
    let done = status == JobStatus::Done;
    let percent = if done {
        100.0
    } else if phase.tiles_total > 0 {
        (100.0 * phase.tiles_done as f64 / phase.tiles_total as f64).min(99.9)
    } else {
        0.0
    };
    let rate = phase.tiles_done as f64 / phase.seconds.max(1e-9);
    let eta = (!done && phase.tiles_done > 0)
        .then(|| (phase.tiles_total - phase.tiles_done.min(phase.tiles_total)) as f64 / rate);
    let journal_bytes = st.journal.as_ref().and_then(|j| std::fs::metadata(j.path()).ok()).map_or(0, |m| m.len());
    Status {
        scene: scene.to_string(),
        width: st.job.width,
        height: st.job.height,
        sampler: st.job.sampler.name().to_string(),
        state: match status {
            JobStatus::Done => "done",
            JobStatus::Running => "running",
            JobStatus::Between if phase.name.is_empty() => "waiting",
            JobStatus::Between => "between phases",
        }
        .to_string(),
        phase: phase.name.clone(),
        phase_index: st.phase_index.load(Ordering::Relaxed),
        tiles_done: phase.tiles_done,
        tiles_total: phase.tiles_total,
        percent,
        paths: phase.paths,
        paths_per_second: phase.paths as f64 / phase.seconds.max(1e-9),
        elapsed_seconds: now.duration_since(st.started).as_secs_f64(),
        eta_seconds: eta,
        workers,
        leases: counters,
        refused_by_reason: st
            .refused_by_reason
            .lock()
            .map(|m| m.iter().map(|(k, v)| (k.to_string(), *v)).collect())
            .unwrap_or_default(),
        journal_bytes,
    }
}

/// The Prometheus text exposition format (version 0.0.4).
pub fn prometheus_text(s: &Status) -> String {
    let mut out = String::new();
    let mut metric = |name: &str, kind: &str, help: &str, samples: &[(String, f64)]| {
        let _ = writeln!(out, "# HELP entropy_tree_{name} {help}");
        let _ = writeln!(out, "# TYPE entropy_tree_{name} {kind}");
        for (labels, v) in samples {
            let _ = writeln!(out, "entropy_tree_{name}{labels} {v}");
        }
    };
    let one = |v: f64| vec![(String::new(), v)];
    metric("tiles_done", "gauge", "Tiles of the current phase accepted.", &one(s.tiles_done as f64));
    metric("tiles_total", "gauge", "Tiles of the current phase.", &one(s.tiles_total as f64));
    metric("phase", "gauge", "1-based index of the current phase.", &one(s.phase_index as f64));
    metric("done", "gauge", "1 once the job is done.", &one(if s.state == "done" { 1.0 } else { 0.0 }));
    metric("paths_total", "counter", "Camera paths in accepted results of the current phase.", &one(s.paths as f64));
    metric("leases_issued_total", "counter", "Leases issued.", &one(s.leases.leases as f64));
    metric("leases_expired_total", "counter", "Leases that expired.", &one(s.leases.expired as f64));
    metric(
        "leases_duplicated_total",
        "counter",
        "Duplicate leases of outstanding tiles.",
        &one(s.leases.duplicate_leases as f64),
    );
    metric(
        "leases_released_total",
        "counter",
        "Leases handed back by workers that stopped.",
        &one(s.leases.released as f64),
    );
    metric("results_accepted_total", "counter", "Results accepted.", &one(s.leases.accepted as f64));
    metric(
        "results_duplicate_total",
        "counter",
        "Results for tiles already done.",
        &one(s.leases.duplicate_results as f64),
    );
    let refused: Vec<(String, f64)> =
        s.refused_by_reason.iter().map(|(k, v)| (format!("{{reason=\"{k}\"}}"), *v as f64)).collect();
    metric("results_refused_total", "counter", "Results refused, by reason.", &refused);
    let connected = s.workers.iter().filter(|w| !w.done && w.last_seen_seconds < 10.0).count();
    metric(
        "workers_connected",
        "gauge",
        "Workers seen in the last 10 s and not yet told the job is done.",
        &one(connected as f64),
    );
    metric("journal_bytes", "gauge", "Size of the journal file.", &one(s.journal_bytes as f64));
    out
}
