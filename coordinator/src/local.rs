//! The in-process executor: work items rendered on a rayon pool by one
//! [`Renderer`] whose tile caches persist between phases.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use rayon::prelude::*;
use worker::{Renderer, WorkItem, WorkOutput};

use crate::engine::{EngineError, Executor};
use crate::progress::Progress;

pub struct LocalExecutor {
    pub renderer: Arc<Renderer>,
    pool: rayon::ThreadPool,
    progress: Progress,
}

impl LocalExecutor {
    /// `threads` = 0 uses every core.
    pub fn new(renderer: Arc<Renderer>, threads: usize, progress: Progress) -> Result<Self, EngineError> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| EngineError::Executor(format!("cannot start {threads} render threads: {e}")))?;
        Ok(Self { renderer, pool, progress })
    }
}

impl Executor for LocalExecutor {
    fn run(&mut self, phase: &str, items: Vec<WorkItem>) -> Result<Vec<WorkOutput>, EngineError> {
        self.progress.start_phase(phase, items.len() as u64);
        let done = AtomicU64::new(0);
        let renderer = &self.renderer;
        let progress = &self.progress;
        let out = self.pool.install(|| {
            items
                .par_iter()
                .map(|item| {
                    let o = renderer.run(item);
                    let traced = match &o {
                        WorkOutput::Tile(t) => t.traced,
                        WorkOutput::Pilot(p) => p.traced,
                    };
                    done.fetch_add(1, Ordering::Relaxed);
                    progress.tile_done(traced);
                    o
                })
                .collect()
        });
        self.progress.finish_phase();
        Ok(out)
    }
}
