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

/// What became of a submitted result.
#[derive(Clone, Debug, PartialEq)]
pub enum SubmitOutcome {
    Accepted,
    /// The item was already done; the result was dropped. `differs` flags a
    /// result whose bits differ from the accepted one (a determinism bug).
    Duplicate {
        differs: bool,
    },
    Refused(String),
}

/// Counters for the report.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct LeaseCounters {
    pub leases: u64,
    pub duplicate_leases: u64,
    pub expired: u64,
    pub accepted: u64,
    pub duplicate_results: u64,
    pub refused: u64,
}

pub struct LeaseTable {
    phase: u64,
    items: Vec<WorkItem>,
    state: Vec<ItemState>,
    results: Vec<Option<WorkOutput>>,
    /// A digest of each accepted result, kept after the results are handed
    /// to the engine, to check late duplicates against.
    digests: Vec<u64>,
    queue: VecDeque<usize>,
    /// Items to offer first to the worker that rendered their tile last
    /// (its cached trees make the next pass cheap).
    preferred: HashMap<WorkerId, VecDeque<usize>>,
    leased: BTreeSet<usize>,
    last_worker: HashMap<u32, WorkerId>,
    attempts: HashMap<Attempt, (u64, usize)>,
    next_attempt: Attempt,
    remaining: usize,
    pub lease_timeout: Duration,
    pub counters: LeaseCounters,
}

impl LeaseTable {
    pub fn new(lease_timeout: Duration) -> Self {
        Self {
            phase: 0,
            items: Vec::new(),
            state: Vec::new(),
            results: Vec::new(),
            digests: Vec::new(),
            queue: VecDeque::new(),
            preferred: HashMap::new(),
            leased: BTreeSet::new(),
            last_worker: HashMap::new(),
            attempts: HashMap::new(),
            next_attempt: 1,
            remaining: 0,
            lease_timeout,
            counters: LeaseCounters::default(),
        }
    }

    /// Starts a phase. Items with a result already (from the journal) are done.
    pub fn start_phase(&mut self, items: Vec<WorkItem>, mut prefilled: Vec<Option<WorkOutput>>) {
        self.phase += 1;
        prefilled.resize(items.len(), None);
        self.state = prefilled.iter().map(|p| if p.is_some() { ItemState::Done } else { ItemState::Queued }).collect();
        self.remaining = prefilled.iter().filter(|p| p.is_none()).count();
        self.digests = prefilled.iter().map(|p| p.as_ref().map_or(0, digest)).collect();
        self.results = prefilled;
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

    /// The phase's results in item order (call once complete). Late
    /// duplicates are still compared against their digests.
    pub fn take_results(&mut self) -> Vec<Option<WorkOutput>> {
        std::mem::take(&mut self.results)
    }

    /// The item an attempt of the current phase was issued for, if any (so
    /// a result can be decoded against it outside the table's lock).
    pub fn item_of(&self, attempt: Attempt) -> Option<WorkItem> {
        match self.attempts.get(&attempt) {
            Some(&(phase, idx)) if phase == self.phase => Some(self.items[idx].clone()),
            _ => None,
        }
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
        self.attempts.insert(attempt, (self.phase, idx));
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
                Some(&(phase, idx)) if phase == self.phase => match &mut self.state[idx] {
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
        let Some(&(phase, idx)) = self.attempts.get(&attempt) else {
            self.counters.refused += 1;
            return SubmitOutcome::Refused(format!("attempt {attempt} was never issued"));
        };
        if phase != self.phase {
            // every item of an earlier phase is done
            self.counters.duplicate_results += 1;
            return SubmitOutcome::Duplicate { differs: false };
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
                Ok(o) => digest(&o) != self.digests[idx],
                Err(_) => false,
            };
            return SubmitOutcome::Duplicate { differs };
        }
        match decode(item) {
            Ok(output) => {
                self.digests[idx] = digest(&output);
                self.results[idx] = Some(output);
                self.state[idx] = ItemState::Done;
                self.leased.remove(&idx);
                self.remaining = self.remaining.saturating_sub(1);
                self.last_worker.insert(tile, worker);
                self.counters.accepted += 1;
                SubmitOutcome::Accepted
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

    pub fn state(&self, idx: usize) -> &ItemState {
        &self.state[idx]
    }
}

/// A 64-bit digest of a result's bits (radiance, counts, pilot values).
fn digest(o: &WorkOutput) -> u64 {
    use worker::rng::mix64;
    let mut h = 0u64;
    let mut eat = |w: u64| h = mix64(h ^ w);
    match o {
        WorkOutput::Tile(t) => {
            for p in &t.radiance {
                eat(((p[0].to_bits() as u64) << 32) | p[1].to_bits() as u64);
                eat(p[2].to_bits() as u64);
            }
            t.samples.iter().for_each(|&s| eat(s as u64));
        }
        WorkOutput::Pilot(p) => {
            for px in &p.pixels {
                eat(((px.x as u64) << 32) | px.y as u64);
                px.colour.iter().for_each(|c| eat(c.to_bits()));
                px.nodes
                    .iter()
                    .for_each(|n| eat(n.parts.colour.to_bits() ^ n.parts.geometry.to_bits().rotate_left(17)));
                px.steps.iter().for_each(|s| eat(s.0.to_bits() ^ s.1));
            }
        }
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;
    use worker::{PathStats, Rect, TileResult, Work};

    fn items(n: u32) -> Vec<WorkItem> {
        (0..n)
            .map(|i| WorkItem { tile: i, rect: Rect { x0: i, y0: 0, width: 1, height: 1 }, work: Work::Uniform })
            .collect()
    }

    fn out(item: &WorkItem, v: f32) -> WorkOutput {
        WorkOutput::Tile(TileResult {
            rect: item.rect,
            radiance: vec![[v; 3]],
            samples: vec![1],
            traced: 1,
            stats: PathStats::default(),
        })
    }

    fn table(n: u32) -> (LeaseTable, Instant) {
        let mut t = LeaseTable::new(Duration::from_secs(10));
        t.start_phase(items(n), Vec::new());
        (t, Instant::now())
    }

    #[test]
    fn lease_submit_complete() {
        let (mut t, now) = table(3);
        let l = t.lease(1, 5, now);
        assert_eq!(l.len(), 3);
        for (a, item, _) in &l {
            assert_eq!(t.submit(1, *a, item.tile, |i| Ok(out(i, 1.0))), SubmitOutcome::Accepted);
        }
        assert!(t.is_complete());
        assert_eq!(t.take_results().iter().filter(|r| r.is_some()).count(), 3);
    }

    #[test]
    fn expired_lease_requeues_and_late_result_is_accepted() {
        let (mut t, now) = table(1);
        let (a, item, _) = t.lease(1, 1, now)[0].clone();
        // no heartbeat: after the timeout the item goes to another worker
        let later = now + Duration::from_secs(11);
        let (b, _, _) = t.lease(2, 1, later)[0];
        assert_ne!(a, b);
        assert_eq!(t.counters.expired, 1);
        // the late result of the expired lease still wins while pending
        assert_eq!(t.submit(1, a, item.tile, |i| Ok(out(i, 1.0))), SubmitOutcome::Accepted);
        assert_eq!(t.submit(2, b, item.tile, |i| Ok(out(i, 1.0))), SubmitOutcome::Duplicate { differs: false });
        assert_eq!(t.submit(2, b, item.tile, |i| Ok(out(i, 2.0))), SubmitOutcome::Duplicate { differs: true });
    }

    #[test]
    fn a_late_result_for_a_requeued_item_is_not_leased_again() {
        let (mut t, now) = table(2);
        let (a, item, _) = t.lease(1, 1, now)[0].clone();
        // refused once, so the item is queued again …
        assert!(matches!(t.submit(1, a, item.tile, |_| Err("bad".into())), SubmitOutcome::Refused(_)));
        // … then a valid result for the same attempt arrives
        assert_eq!(t.submit(1, a, item.tile, |i| Ok(out(i, 1.0))), SubmitOutcome::Accepted);
        let next = t.lease(2, 5, now);
        assert_eq!(next.len(), 1, "only the other item is still to do");
        assert_ne!(next[0].1.tile, item.tile);
        t.submit(2, next[0].0, next[0].1.tile, |i| Ok(out(i, 1.0)));
        assert!(t.is_complete());
        // a straggler after completion is a harmless duplicate
        assert_eq!(t.submit(1, a, item.tile, |i| Ok(out(i, 1.0))), SubmitOutcome::Duplicate { differs: false });
    }

    #[test]
    fn heartbeats_keep_leases_alive() {
        let (mut t, now) = table(1);
        let (a, _, _) = t.lease(1, 1, now)[0];
        for s in 1..5 {
            assert!(t.heartbeat(1, &[a], now + Duration::from_secs(8 * s)).is_empty());
        }
        t.expire(now + Duration::from_secs(35));
        assert!(matches!(t.state(0), ItemState::Leased(_)));
        t.expire(now + Duration::from_secs(60));
        assert_eq!(t.state(0), &ItemState::Queued);
    }

    #[test]
    fn stragglers_get_duplicates_but_not_twice_to_the_same_worker() {
        let (mut t, now) = table(2);
        let l1 = t.lease(1, 2, now);
        assert_eq!(l1.len(), 2);
        assert!(t.lease(1, 2, now).is_empty(), "a worker never holds two leases of one item");
        let l2 = t.lease(2, 2, now);
        assert_eq!(l2.len(), 2);
        assert_eq!(t.counters.duplicate_leases, 2);
        assert!(t.lease(3, 2, now).is_empty(), "at most MAX_HOLDERS holders");
    }

    #[test]
    fn refused_results_requeue_and_unknown_attempts_are_refused() {
        let (mut t, now) = table(1);
        let (a, item, _) = t.lease(1, 1, now)[0].clone();
        assert!(
            matches!(t.submit(1, 999, 0, |i| Ok(out(i, 1.0))), SubmitOutcome::Refused(r) if r.contains("never issued"))
        );
        assert!(matches!(t.submit(1, a, 7, |i| Ok(out(i, 1.0))), SubmitOutcome::Refused(r) if r.contains("tile 0")));
        assert!(matches!(t.submit(1, a, item.tile, |_| Err("bad size".into())), SubmitOutcome::Refused(_)));
        assert_eq!(t.state(0), &ItemState::Queued);
        let (b, _, _) = t.lease(2, 1, now)[0];
        assert_eq!(t.submit(2, b, 0, |i| Ok(out(i, 1.0))), SubmitOutcome::Accepted);
    }

    #[test]
    fn prefilled_items_are_done_and_affinity_is_kept() {
        let mut t = LeaseTable::new(Duration::from_secs(10));
        let its = items(4);
        let now = Instant::now();
        t.start_phase(its.clone(), vec![Some(out(&its[0], 1.0)), None, None, None]);
        assert_eq!(t.remaining(), 3);
        // worker 7 renders tile 2, worker 8 the others
        let l = t.lease(8, 1, now);
        assert_eq!(l[0].1.tile, 1);
        t.submit(8, l[0].0, 1, |i| Ok(out(i, 1.0)));
        let l = t.lease(7, 1, now);
        t.submit(7, l[0].0, 2, |i| Ok(out(i, 1.0)));
        let l = t.lease(8, 1, now);
        t.submit(8, l[0].0, 3, |i| Ok(out(i, 1.0)));
        assert!(t.is_complete());
        // next phase: tile 2 goes to worker 7 first
        t.start_phase(its, Vec::new());
        assert_eq!(t.lease(7, 1, now)[0].1.tile, 2);
        // stale attempt from phase 1 is a harmless duplicate
        assert_eq!(t.submit(8, 1, 1, |i| Ok(out(i, 1.0))), SubmitOutcome::Duplicate { differs: false });
    }
}
