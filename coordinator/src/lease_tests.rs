//! The lease table's rules, one test per rule.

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
        assert_eq!(t.submit(1, *a, item.tile, |i| Ok(out(i, 1.0))), SubmitOutcome::Accepted { phase: 1 });
    }
    assert!(t.is_complete());
    assert_eq!(t.take_arrived().len(), 3);
    assert!(t.take_arrived().is_empty(), "each result is handed over once");
}

#[test]
fn the_engine_sleeps_until_the_first_lease_can_expire() {
    let (mut t, now) = table(2);
    // nothing leased: no lease can expire before a full period from now
    assert_eq!(t.next_deadline(now), now + Duration::from_secs(10));
    let (a, _, _) = t.lease(1, 1, now)[0];
    t.lease(2, 1, now + Duration::from_secs(3));
    assert_eq!(t.next_deadline(now + Duration::from_secs(4)), now + Duration::from_secs(10));
    // a heartbeat moves the first deadline to the other lease's
    t.heartbeat(1, &[a], now + Duration::from_secs(5));
    assert_eq!(t.next_deadline(now + Duration::from_secs(5)), now + Duration::from_secs(13));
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
    assert_eq!(t.submit(1, a, item.tile, |i| Ok(out(i, 1.0))), SubmitOutcome::Accepted { phase: 1 });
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
    assert_eq!(t.submit(1, a, item.tile, |i| Ok(out(i, 1.0))), SubmitOutcome::Accepted { phase: 1 });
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
    assert_eq!(t.submit(2, b, 0, |i| Ok(out(i, 1.0))), SubmitOutcome::Accepted { phase: 1 });
}

#[test]
fn prefilled_items_are_done_and_affinity_is_kept() {
    let mut t = LeaseTable::new(Duration::from_secs(10));
    let its = items(4);
    let now = Instant::now();
    t.start_phase(its.clone(), vec![Some(result_digest(&out(&its[0], 1.0))), None, None, None]);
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

#[test]
fn only_the_worker_that_was_issued_an_attempt_may_submit_it() {
    let (mut t, now) = table(1);
    let (a, item, _) = t.lease(1, 1, now)[0].clone();
    let r = t.submit(2, a, item.tile, |i| Ok(out(i, 1.0)));
    assert!(matches!(&r, SubmitOutcome::Refused(m) if m.contains("issued to worker 1, not to worker 2")), "{r:?}");
    assert!(!t.is_complete());
    assert_eq!(t.submit(1, a, item.tile, |i| Ok(out(i, 1.0))), SubmitOutcome::Accepted { phase: 1 });
}

#[test]
fn released_leases_are_queued_at_once_and_only_by_their_holder() {
    let (mut t, now) = table(2);
    let l = t.lease(1, 2, now);
    let attempts: Vec<Attempt> = l.iter().map(|x| x.0).collect();
    assert_eq!(t.release(2, &attempts), 0, "another worker cannot release them");
    assert_eq!(t.release(1, &attempts), 2);
    assert_eq!(t.state(0), &ItemState::Queued);
    // another worker gets them without waiting for the timeout
    assert_eq!(t.lease(2, 2, now).len(), 2);
    assert_eq!(t.counters.released, 2);
}

#[test]
fn attempts_of_finished_phases_are_pruned() {
    let (mut t, now) = table(3);
    for (a, item, _) in t.lease(1, 3, now) {
        t.submit(1, a, item.tile, |i| Ok(out(i, 1.0)));
    }
    t.start_phase(items(3), Vec::new());
    assert!(t.attempts.is_empty(), "the table keeps only the current phase's attempts");
    // an attempt never issued is still refused, an old one still a duplicate
    assert!(matches!(t.submit(1, 99, 0, |i| Ok(out(i, 1.0))), SubmitOutcome::Refused(_)));
    assert_eq!(t.submit(1, 2, 1, |i| Ok(out(i, 1.0))), SubmitOutcome::Duplicate { differs: false });
}

#[test]
fn duplicates_compare_every_pilot_field() {
    use worker::PilotPixel;
    let pixel = PilotPixel {
        x: 0,
        y: 0,
        colour: [0.5; 3],
        g: 1.0,
        count: 16,
        nodes: Vec::new(),
        steps: Vec::new(),
        score: 0.25,
        stats: vec![0.1; 12],
    };
    let pilot = |p: PilotPixel| {
        WorkOutput::Pilot(worker::PilotResult { tile: 0, pixels: vec![p], traced: 16, stats: PathStats::default() })
    };
    let base = result_digest(&pilot(pixel.clone()));
    let changes: [(&str, PilotPixel); 4] = [
        ("score", PilotPixel { score: 0.5, ..pixel.clone() }),
        ("g", PilotPixel { g: 2.0, ..pixel.clone() }),
        ("count", PilotPixel { count: 17, ..pixel.clone() }),
        ("stats", PilotPixel { stats: vec![0.2; 12], ..pixel.clone() }),
    ];
    for (what, p) in changes {
        assert_ne!(result_digest(&pilot(p)), base, "{what} is not covered by the duplicate check");
    }
    // path counters are not: a rebuilt cache traces more for the same bits
    let more = WorkOutput::Pilot(worker::PilotResult {
        tile: 0,
        pixels: vec![pixel],
        traced: 99,
        stats: PathStats::default(),
    });
    assert_eq!(result_digest(&more), base);
}
