//! Chaos (issue 11): four worker processes and one coordinator render a
//! 256² entropy-pilot job while random workers are killed and restarted
//! every 1–3 s and the coordinator is killed once mid-job and resumed from
//! its journal. The image must be bit-identical to the embedded render and
//! no journaled tile may be rendered again.

mod common;

use std::time::{Duration, Instant};

use common::*;

const ARGS: &[&str] = &[
    "--width",
    "256",
    "--height",
    "256",
    "--tile-size",
    "32",
    "--max-depth",
    "6",
    "--sampler",
    "entropy-pilot",
    "--spp",
    "256",
];

#[test]
fn random_kills_and_a_coordinator_restart_leave_the_image_bit_identical() {
    let dir = temp_dir("chaos");
    let scene = scene("cornell-box.gltf");
    let reference = embedded_image(&dir, "ref", &scene, ARGS);
    let out = dir.join("chaos.exr");
    let journal = dir.join("chaos.exr.journal");
    let report = dir.join("report.json");
    let listen = format!("127.0.0.1:{}", free_port());
    let mut args = ARGS.to_vec();
    args.extend(["--local-workers", "0", "--listen", &listen, "--lease-timeout", "1"]);
    let (mut c, url) = served_coordinator(&scene, &out, &args);
    let mut workers: Vec<Proc> = (0..4).map(|_| worker(&url, &["--threads", "1"])).collect();
    // a fixed-seed generator: the same chaos every run
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut next = move |n: u64| {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state % n
    };
    let t0 = Instant::now();
    let (mut restarted, mut kills) = (false, 0);
    loop {
        std::thread::sleep(Duration::from_millis(1000 + next(2000)));
        if let Some(st) = c.child.try_wait().unwrap() {
            assert!(st.success(), "the coordinator failed:\n{}", c.log());
            break;
        }
        assert!(t0.elapsed() < LIMIT * 2, "the job did not finish under chaos:\n{}", c.log());
        let i = next(4) as usize;
        let _ = workers[i].child.kill();
        let _ = workers[i].child.wait();
        workers[i] = worker(&url, &["--threads", "1"]);
        kills += 1;
        let journaled = std::fs::metadata(&journal).map(|m| m.len()).unwrap_or(0) > 4_000;
        // the coordinator goes once workers have already been killed mid-job
        if !restarted && journaled && kills >= 2 {
            c.child.kill().expect("SIGKILL the coordinator");
            let _ = c.child.wait();
            let mut again = args.clone();
            again.extend(["--report", report.to_str().unwrap()]);
            c = served_coordinator(&scene, &out, &again).0;
            restarted = true;
        }
    }
    assert!(restarted, "the job ended before the coordinator could be killed; make it bigger");
    assert!(kills >= 2, "only {kills} worker kills");
    assert!(image(&out) == reference, "the image changed under chaos");
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let from_journal = r["items_from_journal"].as_u64().unwrap();
    let accepted = r["leases"]["accepted"].as_u64().unwrap();
    assert!(from_journal > 0, "nothing was resumed: {r}");
    assert_eq!(from_journal + accepted, r["work_items"].as_u64().unwrap(), "a journaled tile was rendered again: {r}");
    drop(workers);
    let _ = std::fs::remove_dir_all(&dir);
}
