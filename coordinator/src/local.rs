//! The in-process executor: work items rendered on a rayon pool by one
//! [`Renderer`] whose tile caches persist between phases.

use std::sync::Arc;

use worker::{Renderer, TracingAhead, WorkItem, WorkOutput};

use crate::engine::{EngineError, Executor, Sink};
use crate::progress::Progress;

pub struct LocalExecutor {
    pub renderer: Arc<Renderer>,
    pool: rayon::ThreadPool,
    progress: Progress,
    /// Threads tracing ahead between phases (stopped by the next phase).
    ahead: Option<TracingAhead>,
    trace_ahead: bool,
}

impl LocalExecutor {
    /// `threads` = 0 uses every core.
    pub fn new(renderer: Arc<Renderer>, threads: usize, progress: Progress) -> Result<Self, EngineError> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| EngineError::Executor(format!("cannot start {threads} render threads: {e}")))?;
        Ok(Self { renderer, pool, progress, ahead: None, trace_ahead: true })
    }

    /// Leaves the render threads idle between phases instead of tracing ahead.
    pub fn without_tracing_ahead(mut self) -> Self {
        self.trace_ahead = false;
        self
    }
}

impl Executor for LocalExecutor {
    /// The render threads idle while the coordinator allocates: as many
    /// threads trace ahead at idle priority in the meantime.
    fn between_phases(&mut self) {
        self.ahead = None;
        if self.trace_ahead {
            self.ahead = Some(TracingAhead::start(&self.renderer, self.pool.current_num_threads(), false));
        }
    }

    fn run(&mut self, phase: &str, items: Vec<WorkItem>, sink: Sink) -> Result<(), EngineError> {
        // each stops at the end of its pixel
        self.ahead = None;
        self.progress.start_phase(phase, items.len() as u64);
        let renderer = &self.renderer;
        let progress = &self.progress;
        let pool = &self.pool;
        let (count, tail_ahead) = (items.len(), self.trace_ahead);
        let phase_over = std::sync::atomic::AtomicBool::new(false);
        let over = &phase_over;
        // a bounded channel: the render threads wait rather than pile up
        // results the sink has not taken yet
        let (tx, rx) = std::sync::mpsc::sync_channel::<WorkOutput>(2 * pool.current_num_threads().max(1));
        let sunk = std::thread::scope(|scope| {
            scope.spawn(move || {
                // each render thread takes the next item in the order given
                // (the engine puts expensive items first), so the phase's
                // end is not one big tile on one core
                let next = std::sync::atomic::AtomicUsize::new(0);
                pool.broadcast(|_| {
                    loop {
                        let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(item) = items.get(k) else { break };
                        let o = renderer.run(item);
                        progress.tile_done(match &o {
                            WorkOutput::Tile(t) => t.traced,
                            WorkOutput::Pilot(p) => p.traced,
                        });
                        // a send fails only once the sink has stopped taking
                        // results (an error): the remaining items are skipped
                        if tx.send(o).is_err() {
                            next.store(items.len(), std::sync::atomic::Ordering::Relaxed);
                            break;
                        }
                    }
                    // out of items while others render the phase's last
                    // ones: trace ahead until they are in (nothing to do
                    // outside adaptive's pilot)
                    if tail_ahead {
                        renderer.trace_ahead(over);
                    }
                });
            });
            let sunk = rx.iter().take(count).try_for_each(sink);
            phase_over.store(true, std::sync::atomic::Ordering::Relaxed);
            // unblocks a render thread waiting to send after an error
            drop(rx);
            sunk
        });
        self.progress.finish_phase();
        sunk
    }
}
