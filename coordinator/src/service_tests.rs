//! The service against its own state, without a network: what a submit
//! journals when the engine has moved on meanwhile (issue 11, item 7).

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use proto as pb;
use proto::render_server::Render;
use tonic::Request;
use worker::{Budget, JobSettings, Rect, Work, WorkItem};

use super::*;
use crate::journal::{journal_path, Journal};
use crate::lease::LeaseTable;
use crate::progress::Progress;

#[test]
fn a_result_is_journaled_under_the_phase_it_was_accepted_in() {
    let dir = std::env::temp_dir().join(format!("service-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let jpath = journal_path(&dir.join("out.exr"));
    let header: BTreeMap<String, String> = [("k".to_string(), "v".to_string())].into_iter().collect();
    let job = JobSettings { width: 2, height: 2, budget: Budget::Spp(1), ..Default::default() };
    let (journal, _) = Journal::open(&jpath, &header, true, &job).unwrap();
    let spec = worker::net::wire::job_to_wire(&job, "sha256:00/1", None);
    let table = LeaseTable::new(Duration::from_secs(60));
    let state = Arc::new(JobState::new(
        job.clone(),
        spec.clone(),
        Arc::new(Vec::new()),
        "sha256:00".into(),
        table,
        Some(journal),
        Progress::hidden(),
    ));
    let item = WorkItem { tile: 0, rect: Rect { x0: 0, y0: 0, width: 2, height: 2 }, work: Work::Uniform };
    state.table.lock().unwrap().start_phase(vec![item.clone()], Vec::new());
    state.phase_index.store(1, Ordering::SeqCst);
    state.set_status(JobStatus::Running);
    let service = RenderService { state: state.clone() };
    let rt = tokio::runtime::Builder::new_current_thread().build().unwrap();
    let join = pb::JoinRequest {
        protocol_version: proto::PROTOCOL_VERSION,
        features: vec!["uniform".into()],
        worker_version: worker::BUILD.into(),
        ..Default::default()
    };
    let worker_id = rt.block_on(service.join(Request::new(join))).unwrap().into_inner().worker_id;
    let (attempt, _, _) = state.table.lock().unwrap().lease(worker_id, 1, Instant::now())[0].clone();
    let result = worker::WorkOutput::Tile(worker::TileResult {
        rect: item.rect,
        radiance: vec![[0.5; 3]; 4],
        samples: vec![1; 4],
        traced: 4,
        stats: worker::PathStats::default(),
    });
    // the engine has already moved on to its next phase when the result
    // arrives: what a submit that read the engine's phase after the
    // table's lock would have journaled as phase 2's work
    state.phase_index.store(2, Ordering::SeqCst);
    let submit = pb::SubmitRequest {
        worker_id,
        attempt,
        tile: 0,
        result: Some(worker::net::wire::output_to_wire(&result)),
        job_id: spec.job_id.clone(),
    };
    let reply = rt.block_on(service.submit(Request::new(submit))).unwrap().into_inner();
    assert!(reply.accepted, "{reply:?}");
    state.journal.as_ref().unwrap().sync().unwrap();
    let (_, entries) = Journal::open(&jpath, &header, false, &job).unwrap();
    assert_eq!(entries.len(), 1);
    assert_eq!(entries[0].phase, 1, "the record names the phase the result was accepted in");
    assert_eq!(entries[0].item, item);
    assert_eq!(entries[0].output, result);
    let _ = std::fs::remove_dir_all(&dir);
}
