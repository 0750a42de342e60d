//! Progress on a terminal (an indicatif bar: tiles, paths/s, ETA) and plain
//! log lines otherwise.

use std::io::IsTerminal;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// Where the current phase stands (for the status page).
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct PhaseProgress {
    pub name: String,
    pub tiles_done: u64,
    pub tiles_total: u64,
    pub paths: u64,
    pub seconds: f64,
}

#[derive(Clone)]
pub struct Progress {
    inner: Arc<Inner>,
}

struct Inner {
    bar: Option<ProgressBar>,
    paths: AtomicU64,
    phase_start: Mutex<Option<(String, u64, Instant)>>,
    done: AtomicU64,
    /// Workers that have joined (distributed renders).
    workers: AtomicU64,
    quiet: bool,
}

impl Progress {
    /// A bar when stderr is a terminal (unless `quiet`), log lines otherwise.
    pub fn new(quiet: bool) -> Self {
        let bar = (!quiet && std::io::stderr().is_terminal()).then(|| {
            let b = ProgressBar::with_draw_target(Some(0), ProgressDrawTarget::stderr());
            b.set_style(
                ProgressStyle::with_template("{prefix:>6} [{bar:40}] {pos}/{len} tiles  {msg}  ETA {eta}")
                    .unwrap_or_else(|_| ProgressStyle::default_bar())
                    .progress_chars("=> "),
            );
            b
        });
        Self {
            inner: Arc::new(Inner {
                bar,
                paths: AtomicU64::new(0),
                phase_start: Mutex::new(None),
                done: AtomicU64::new(0),
                workers: AtomicU64::new(0),
                quiet,
            }),
        }
    }

    pub fn hidden() -> Self {
        Self::new(true)
    }

    pub fn start_phase(&self, name: &str, tiles: u64) {
        self.inner.paths.store(0, Ordering::Relaxed);
        self.inner.done.store(0, Ordering::Relaxed);
        if let Ok(mut p) = self.inner.phase_start.lock() {
            *p = Some((name.to_string(), tiles, Instant::now()));
        }
        if let Some(b) = &self.inner.bar {
            b.reset();
            b.set_length(tiles);
            b.set_prefix(name.to_string());
        }
    }

    pub fn tile_done(&self, paths: u64) {
        let total = self.inner.paths.fetch_add(paths, Ordering::Relaxed).wrapping_add(paths);
        let done = self.inner.done.fetch_add(1, Ordering::Relaxed) + 1;
        let (rate, tiles) = match self.inner.phase_start.lock().ok().and_then(|p| p.clone()) {
            Some((_, tiles, t0)) => (total as f64 / t0.elapsed().as_secs_f64().max(1e-9), tiles),
            None => (0.0, 0),
        };
        let workers = self.inner.workers.load(Ordering::Relaxed);
        let who = if workers > 0 { format!("  {workers} workers") } else { String::new() };
        if let Some(b) = &self.inner.bar {
            b.set_message(format!("{:.2} M paths/s{who}", rate / 1e6));
            b.inc(1);
        } else if !self.inner.quiet && tiles > 0 && (done * 10 / tiles) != ((done - 1) * 10 / tiles) {
            tracing::info!(tiles_done = done, tiles, mpaths_per_s = format!("{:.2}", rate / 1e6), "progress");
        }
    }

    /// The current phase: its name, tiles done and total, paths, seconds.
    pub fn snapshot(&self) -> PhaseProgress {
        let (name, total, elapsed) = match self.inner.phase_start.lock().ok().and_then(|p| p.clone()) {
            Some((n, t, t0)) => (n, t, t0.elapsed().as_secs_f64()),
            None => (String::new(), 0, 0.0),
        };
        PhaseProgress {
            name,
            tiles_done: self.inner.done.load(Ordering::Relaxed),
            tiles_total: total,
            paths: self.inner.paths.load(Ordering::Relaxed),
            seconds: elapsed,
        }
    }

    pub fn set_workers(&self, n: usize) {
        self.inner.workers.store(n as u64, Ordering::Relaxed);
    }

    pub fn finish_phase(&self) {
        if let Some(b) = &self.inner.bar {
            b.finish_and_clear();
        }
    }
}
