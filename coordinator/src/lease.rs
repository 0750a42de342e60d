//! The lease table: which work item is queued, leased (to whom, until when)
//! or done, as a pure state machine. Time comes in as an argument (`now`),
//! so tests need no clock; the service wraps it in a mutex.
//!
//! Rules (DESIGN §6): a lease carries a deadline renewed by heartbeats; an
//! item whose every lease expired goes back to the queue; when the queue is
//! empty, idle workers get duplicates of outstanding items (stragglers); the
//! first valid result wins; a result for an item already done is
//! acknowledged and dropped; an invalid one is refused and, if nobody else
//! holds the item, the item is queued again. A valid result from an expired
//! lease is still accepted while the item is pending.

use std::collections::{BTreeSet, HashMap, VecDeque};
use std::time::{Duration, Instant};

pub use crate::result_digest::result_digest;
use worker::{WorkItem, WorkOutput};

pub type WorkerId = u64;
pub type Attempt = u64;

/// At most this many workers render the same item at once.
pub const MAX_HOLDERS: usize = 2;

#[derive(Clone, Debug, PartialEq)]
pub struct Holder {
    pub attempt: Attempt,
    pub worker: WorkerId,
    pub deadline: Instant,
}

#[derive(Clone, Debug, PartialEq)]
pub enum ItemState {
    Queued,
    Leased(Vec<Holder>),
    Done,
}

/// An attempt of the current phase: its item and the worker it went to.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Issued {
    idx: usize,
    worker: WorkerId,
}

/// What became of a submitted result.
#[derive(Clone, Debug, PartialEq)]
pub enum SubmitOutcome {
    /// The tile's result now; `phase` is the table's phase it belongs to
    /// (read under the same lock, so the journal records the right one).
    Accepted {
        phase: u64,
    },
    /// The item was already done; the result was dropped. `differs` flags a
    /// result whose bits differ from the accepted one (a determinism bug).
    Duplicate {
        differs: bool,
    },
    Refused(String),
}

/// Counters for the report.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct LeaseCounters {
    pub leases: u64,
    pub duplicate_leases: u64,
    pub expired: u64,
    pub accepted: u64,
    pub duplicate_results: u64,
    pub refused: u64,
    /// Leases handed back by workers that shut down.
    pub released: u64,
}

pub struct LeaseTable {
    phase: u64,
    items: Vec<WorkItem>,
    state: Vec<ItemState>,
    /// Results accepted since the engine last took them: it folds them
    /// into the image as they come, so a phase's results are never all held.
    arrived: Vec<WorkOutput>,
    /// A digest of each accepted result, kept after the result is handed
    /// to the engine, to check late duplicates against.
    digests: Vec<u64>,
    queue: VecDeque<usize>,
    /// Items to offer first to the worker that rendered their tile last
    /// (its cached trees make the next pass cheap).
    preferred: HashMap<WorkerId, VecDeque<usize>>,
    leased: BTreeSet<usize>,
    last_worker: HashMap<u32, WorkerId>,
    /// Attempts of the current phase only (older ones are pruned when a
    /// phase starts: every attempt below `phase_first_attempt` belongs to an
    /// earlier phase, whose items are all done).
    attempts: HashMap<Attempt, Issued>,
    phase_first_attempt: Attempt,
    next_attempt: Attempt,
    remaining: usize,
    /// Leases that expired, per worker (for the status page).
    pub expired_by_worker: HashMap<WorkerId, u64>,
    pub lease_timeout: Duration,
    pub counters: LeaseCounters,
}

impl LeaseTable {
    pub fn new(lease_timeout: Duration) -> Self {
        Self {
            phase: 0,
            items: Vec::new(),
            state: Vec::new(),
            arrived: Vec::new(),
            digests: Vec::new(),
            queue: VecDeque::new(),
            preferred: HashMap::new(),
            leased: BTreeSet::new(),
            last_worker: HashMap::new(),
            attempts: HashMap::new(),
            phase_first_attempt: 1,
            next_attempt: 1,
            remaining: 0,
            expired_by_worker: HashMap::new(),
            lease_timeout,
            counters: LeaseCounters::default(),
        }
    }

    /// Starts a phase. `done` has the digest (see [`result_digest`]) of each
    /// item whose result the engine has already (from the journal).
    pub fn start_phase(&mut self, items: Vec<WorkItem>, mut done: Vec<Option<u64>>) {
        self.phase += 1;
        self.attempts.clear();
        self.phase_first_attempt = self.next_attempt;
        done.resize(items.len(), None);
        self.state = done.iter().map(|d| if d.is_some() { ItemState::Done } else { ItemState::Queued }).collect();
        self.remaining = done.iter().filter(|d| d.is_none()).count();
        self.digests = done.iter().map(|d| d.unwrap_or(0)).collect();
        self.arrived.clear();
        self.queue.clear();
        self.preferred.clear();
        self.leased.clear();
        for (i, item) in items.iter().enumerate() {
            if self.state[i] != ItemState::Queued {
                continue;
            }
            match self.last_worker.get(&item.tile) {
                Some(w) => self.preferred.entry(*w).or_default().push_back(i),
                None => self.queue.push_back(i),
            }
        }
        self.items = items;
    }

    pub fn phase(&self) -> u64 {
        self.phase
    }

    pub fn is_complete(&self) -> bool {
        self.remaining == 0
    }

    pub fn remaining(&self) -> usize {
        self.remaining
    }

    pub fn len(&self) -> usize {
        self.items.len()
    }

    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// The results accepted since the last call, in arrival order. Late
    /// duplicates are still compared against their digests.
    pub fn take_arrived(&mut self) -> Vec<WorkOutput> {
        std::mem::take(&mut self.arrived)
    }

    /// The earliest moment a lease can expire: the first deadline held, or
    /// a full lease period from `now` (a lease issued later expires later).
    pub fn next_deadline(&self, now: Instant) -> Instant {
        let held = self.leased.iter().filter_map(|&i| match &self.state[i] {
            ItemState::Leased(h) => h.iter().map(|h| h.deadline).min(),
            _ => None,
        });
        held.min().map_or(now + self.lease_timeout, |d| d.min(now + self.lease_timeout))
    }

    /// The item an attempt of the current phase was issued for, if any (so
    /// a result can be decoded against it outside the table's lock).
    pub fn item_of(&self, attempt: Attempt) -> Option<WorkItem> {
        self.attempts.get(&attempt).map(|a| self.items[a.idx].clone())
    }

    /// The next item to lease. Queues may hold stale entries (an item that
    /// was accepted from a late result while queued); they are skipped here.
    fn next_queued(&mut self, worker: WorkerId) -> Option<usize> {
        loop {
            let i = self.pop_any(worker)?;
            if self.state[i] == ItemState::Queued {
                return Some(i);
            }
        }
    }

    fn pop_any(&mut self, worker: WorkerId) -> Option<usize> {
        if let Some(i) = self.preferred.get_mut(&worker).and_then(|q| q.pop_front()) {
            return Some(i);
        }
        if let Some(i) = self.queue.pop_front() {
            return Some(i);
        }
        // steal from the longest preferred queue
        let victim = self
            .preferred
            .iter()
            .filter(|(_, q)| !q.is_empty())
            .max_by_key(|(w, q)| (q.len(), **w))
            .map(|(w, _)| *w)?;
        self.preferred.get_mut(&victim).and_then(|q| q.pop_back())
    }

    fn issue(&mut self, idx: usize, worker: WorkerId, now: Instant) -> (Attempt, WorkItem, Instant) {
        let attempt = self.next_attempt;
        self.next_attempt += 1;
        let deadline = now + self.lease_timeout;
        let h = Holder { attempt, worker, deadline };
        match &mut self.state[idx] {
            ItemState::Leased(holders) => holders.push(h),
            s => *s = ItemState::Leased(vec![h]),
        }
        self.leased.insert(idx);
        self.attempts.insert(attempt, Issued { idx, worker });
        self.counters.leases += 1;
        (attempt, self.items[idx].clone(), deadline)
    }

    /// Up to `max` leases for `worker`: queued items first, then duplicates
    /// of outstanding ones it does not hold already.
    pub fn lease(&mut self, worker: WorkerId, max: usize, now: Instant) -> Vec<(Attempt, WorkItem, Instant)> {
        self.expire(now);
        let mut out = Vec::new();
        while out.len() < max {
            match self.next_queued(worker) {
                Some(i) => out.push(self.issue(i, worker, now)),
                None => break,
            }
        }
        if out.len() < max {
            let candidates: Vec<usize> = self
                .leased
                .iter()
                .copied()
                .filter(|&i| match &self.state[i] {
                    ItemState::Leased(h) => h.len() < MAX_HOLDERS && h.iter().all(|h| h.worker != worker),
                    _ => false,
                })
                .take(max - out.len())
                .collect();
            for i in candidates {
                self.counters.duplicate_leases += 1;
                out.push(self.issue(i, worker, now));
            }
        }
        out
    }

    /// Renews `worker`'s leases; returns the attempts that are no longer needed.
    pub fn heartbeat(&mut self, worker: WorkerId, attempts: &[Attempt], now: Instant) -> Vec<Attempt> {
        let mut cancelled = Vec::new();
        for &a in attempts {
            match self.attempts.get(&a) {
                Some(&Issued { idx, .. }) => match &mut self.state[idx] {
                    ItemState::Leased(holders) => {
                        if let Some(h) = holders.iter_mut().find(|h| h.attempt == a && h.worker == worker) {
                            h.deadline = now + self.lease_timeout;
                        }
                    }
                    ItemState::Done => cancelled.push(a),
                    ItemState::Queued => {}
                },
                _ => cancelled.push(a),
            }
        }
        cancelled
    }

    /// Drops expired leases; items nobody holds any more go back to the
    /// front of the queue.
    pub fn expire(&mut self, now: Instant) {
        let mut requeue = Vec::new();
        for &i in &self.leased {
            if let ItemState::Leased(holders) = &mut self.state[i] {
                let before = holders.len();
                for h in holders.iter().filter(|h| h.deadline <= now) {
                    *self.expired_by_worker.entry(h.worker).or_default() += 1;
                }
                holders.retain(|h| h.deadline > now);
                self.counters.expired += (before - holders.len()) as u64;
                if holders.is_empty() {
                    requeue.push(i);
                }
            }
        }
        for i in requeue.into_iter().rev() {
            self.leased.remove(&i);
            self.state[i] = ItemState::Queued;
            self.queue.push_front(i);
        }
    }

    /// A result for `attempt`. `decode` validates it against the item it
    /// was leased for; it runs only when the result could be accepted.
    pub fn submit(
        &mut self,
        worker: WorkerId,
        attempt: Attempt,
        tile: u32,
        decode: impl FnOnce(&WorkItem) -> Result<WorkOutput, String>,
    ) -> SubmitOutcome {
        if attempt >= 1 && attempt < self.phase_first_attempt {
            // every item of an earlier phase is done
            self.counters.duplicate_results += 1;
            return SubmitOutcome::Duplicate { differs: false };
        }
        let Some(&Issued { idx, worker: holder }) = self.attempts.get(&attempt) else {
            self.counters.refused += 1;
            return SubmitOutcome::Refused(format!("attempt {attempt} was never issued"));
        };
        if holder != worker {
            self.counters.refused += 1;
            return SubmitOutcome::Refused(format!(
                "attempt {attempt} was issued to worker {holder}, not to worker {worker}"
            ));
        }
        let item = &self.items[idx];
        if item.tile != tile {
            self.counters.refused += 1;
            return SubmitOutcome::Refused(format!(
                "attempt {attempt} was issued for tile {}, not tile {tile}",
                item.tile
            ));
        }
        if self.state[idx] == ItemState::Done {
            self.counters.duplicate_results += 1;
            let differs = match decode(item) {
                Ok(o) => result_digest(&o) != self.digests[idx],
                Err(_) => false,
            };
            return SubmitOutcome::Duplicate { differs };
        }
        match decode(item) {
            Ok(output) => {
                self.digests[idx] = result_digest(&output);
                self.arrived.push(output);
                self.state[idx] = ItemState::Done;
                self.leased.remove(&idx);
                self.remaining = self.remaining.saturating_sub(1);
                self.last_worker.insert(tile, worker);
                self.counters.accepted += 1;
                SubmitOutcome::Accepted { phase: self.phase }
            }
            Err(reason) => {
                self.counters.refused += 1;
                if let ItemState::Leased(holders) = &mut self.state[idx] {
                    holders.retain(|h| h.attempt != attempt);
                    if holders.is_empty() {
                        self.leased.remove(&idx);
                        self.state[idx] = ItemState::Queued;
                        self.queue.push_front(idx);
                    }
                }
                SubmitOutcome::Refused(reason)
            }
        }
    }

    /// A worker hands back leases it will not finish (it is shutting down):
    /// items nobody else holds go to the front of the queue at once instead
    /// of waiting for the lease timeout. Returns how many were released.
    pub fn release(&mut self, worker: WorkerId, attempts: &[Attempt]) -> usize {
        let mut released = 0;
        for a in attempts {
            let Some(&Issued { idx, worker: holder }) = self.attempts.get(a) else { continue };
            if holder != worker {
                continue;
            }
            if let ItemState::Leased(holders) = &mut self.state[idx] {
                let before = holders.len();
                holders.retain(|h| h.attempt != *a);
                released += before - holders.len();
                if holders.is_empty() {
                    self.leased.remove(&idx);
                    self.state[idx] = ItemState::Queued;
                    self.queue.push_front(idx);
                }
            }
        }
        self.counters.released += released as u64;
        released
    }

    /// Outstanding leases per worker.
    pub fn leases_held(&self) -> HashMap<WorkerId, usize> {
        let mut held = HashMap::new();
        for &i in &self.leased {
            if let ItemState::Leased(holders) = &self.state[i] {
                for h in holders {
                    *held.entry(h.worker).or_default() += 1;
                }
            }
        }
        held
    }

    pub fn state(&self, idx: usize) -> &ItemState {
        &self.state[idx]
    }
}

#[cfg(test)]
#[path = "lease_tests.rs"]
mod tests;
