//! Multi-process tests of the distributed renderer (issue: distribution):
//! real binaries on 127.0.0.1, ephemeral ports, bounded in time.

mod common;

use std::process::Command;
use std::time::{Duration, Instant};

use common::*;

const SMALL: &[&str] = &["--width", "40", "--height", "32", "--tile-size", "8", "--max-depth", "6"];

#[test]
fn three_worker_processes_match_the_embedded_render() {
    let dir = temp_dir("three");
    let scene = scene("cornell-mirror.gltf");
    for sampler in [
        &["--sampler", "uniform", "--spp", "16"][..],
        &["--sampler", "entropy", "--spp", "24"][..],
        &["--sampler", "entropy-pilot", "--spp", "24"][..],
        // its workers trace ahead while the coordinator allocates
        &["--sampler", "adaptive", "--spp", "32"][..],
    ] {
        let args: Vec<&str> = SMALL.iter().chain(sampler).copied().collect();
        let reference = embedded_image(&dir, sampler[1], &scene, &args);
        let out = dir.join(format!("{}-distributed.exr", sampler[1]));
        let mut cargs = args.clone();
        cargs.extend(["--local-workers", "0"]);
        let (mut c, url) = served_coordinator(&scene, &out, &cargs);
        let mut ws: Vec<Proc> = (0..3).map(|_| worker(&url, &["--threads", "1"])).collect();
        let st = c.wait(LIMIT);
        assert!(st.success(), "coordinator failed:\n{}", c.log());
        for w in &mut ws {
            let st = w.wait(Duration::from_secs(30));
            assert!(st.success(), "worker failed:\n{}", w.log());
        }
        assert!(image(&out) == reference, "{}: 3 workers differ from the embedded render", sampler[1]);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_textured_scene_renders_the_same_on_three_workers() {
    // textures, normal maps and punctual lights travel with the scene
    let dir = temp_dir("textured");
    let scene = scene("textured.gltf");
    let args: Vec<&str> = SMALL.iter().chain(&["--sampler", "uniform", "--spp", "8"]).copied().collect();
    let reference = embedded_image(&dir, "textured", &scene, &args);
    let out = dir.join("textured-distributed.exr");
    let mut cargs = args.clone();
    cargs.extend(["--local-workers", "0"]);
    let (mut c, url) = served_coordinator(&scene, &out, &cargs);
    let mut ws: Vec<Proc> = (0..3).map(|_| worker(&url, &["--threads", "1"])).collect();
    assert!(c.wait(LIMIT).success(), "coordinator failed:\n{}", c.log());
    for w in &mut ws {
        assert!(w.wait(Duration::from_secs(30)).success(), "worker failed:\n{}", w.log());
    }
    assert!(image(&out) == reference, "3 workers differ from the embedded render of a textured scene");
    // and the direct render agrees bit for bit too
    let direct = dir.join("textured-direct.exr");
    let mut dargs = args.clone();
    dargs.push("--direct");
    let mut d = coordinator(&scene, &direct, &dargs);
    assert!(d.wait(LIMIT).success(), "{}", d.log());
    assert!(image(&direct) == reference, "direct and embedded renders differ");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn in_process_workers_handed_the_parsed_scene_render_what_a_fetching_worker_renders() {
    // the in-process workers take the scene the coordinator parsed from the
    // file (and the map it read), a worker process fetches the package: the
    // same scene, so the same bits, for two in-process workers sharing one
    // world as for one
    let dir = temp_dir("handed");
    let sky = scene("sky.hdr");
    let sky = sky.to_str().unwrap();
    let scene = scene("materials.gltf");
    let args: Vec<&str> =
        SMALL.iter().chain(&["--sampler", "adaptive", "--spp", "16", "--environment", sky]).copied().collect();
    let mut two = args.clone();
    two.extend(["--local-workers", "2", "--threads", "1"]);
    let reference = embedded_image(&dir, "two", &scene, &two);
    assert!(embedded_image(&dir, "one", &scene, &args) == reference, "one and two in-process workers differ");
    let out = dir.join("fetched.exr");
    let mut cargs = args.clone();
    cargs.extend(["--local-workers", "0"]);
    let (mut c, url) = served_coordinator(&scene, &out, &cargs);
    let mut w = worker(&url, &["--threads", "1"]);
    assert!(c.wait(LIMIT).success(), "coordinator failed:\n{}", c.log());
    assert!(w.wait(Duration::from_secs(30)).success(), "worker failed:\n{}", w.log());
    assert!(image(&out) == reference, "a fetching worker differs from the in-process ones");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn kept_instances_render_the_same_on_two_workers_as_in_process() {
    // the policy travels in the job: both workers build the two-level BVH
    let dir = temp_dir("instances");
    let scene = scene("features.gltf");
    let args: Vec<&str> =
        SMALL.iter().chain(&["--sampler", "uniform", "--spp", "8", "--instances", "keep"]).copied().collect();
    let direct = dir.join("instances-direct.exr");
    let mut dargs = args.clone();
    dargs.push("--direct");
    let mut d = coordinator(&scene, &direct, &dargs);
    assert!(d.wait(LIMIT).success(), "{}", d.log());
    let out = dir.join("instances-distributed.exr");
    let mut cargs = args.clone();
    cargs.extend(["--local-workers", "0"]);
    let (mut c, url) = served_coordinator(&scene, &out, &cargs);
    let mut ws: Vec<Proc> = (0..2).map(|_| worker(&url, &["--threads", "1"])).collect();
    assert!(c.wait(LIMIT).success(), "coordinator failed:\n{}", c.log());
    for w in &mut ws {
        assert!(w.wait(Duration::from_secs(30)).success(), "worker failed:\n{}", w.log());
    }
    assert!(image(&out) == image(&direct), "2 workers differ from the in-process render with kept instances");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_closed_stderr_neither_hangs_nor_loses_the_image() {
    // `coordinator render … 2>&1 | head -c 1`: every log write fails
    let dir = temp_dir("pipe");
    let out = dir.join("pipe.exr");
    let (c, _) = bins();
    let mut child = std::process::Command::new(c)
        .args(["render", scene("cornell-box.gltf").to_str().unwrap(), "-o", out.to_str().unwrap()])
        .args(SMALL)
        .args(["--spp", "16"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("coordinator starts");
    // close both pipes at once: the reader is gone before the first write
    drop(child.stdout.take());
    drop(child.stderr.take());
    let start = Instant::now();
    let status = loop {
        if let Some(st) = child.try_wait().expect("wait") {
            break st;
        }
        if start.elapsed() > Duration::from_secs(20) {
            let _ = child.kill();
            panic!("the coordinator hangs when its stderr is a broken pipe");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success(), "{status:?}");
    assert!(out.exists(), "the image was written");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_killed_worker_does_not_change_the_image() {
    let dir = temp_dir("kill-worker");
    let scene = scene("cornell-box.gltf");
    // adaptive: the victim dies in the pilot with paths traced ahead or
    // not; the survivor renders its tiles' passes without their caches
    for sampler in ["uniform", "adaptive"] {
        let args = [
            "--width",
            "64",
            "--height",
            "64",
            "--tile-size",
            "8",
            "--max-depth",
            "8",
            "--sampler",
            sampler,
            "--spp",
            "1024",
        ];
        let reference = embedded_image(&dir, &format!("ref-{sampler}"), &scene, &args);
        let out = dir.join(format!("killed-{sampler}.exr"));
        let report = dir.join(format!("report-{sampler}.json"));
        let mut cargs = args.to_vec();
        cargs.extend(["--local-workers", "0", "--lease-timeout", "1", "--report", report.to_str().unwrap()]);
        let (mut c, url) = served_coordinator(&scene, &out, &cargs);
        let mut victim = worker(&url, &["--threads", "1"]);
        let mut survivor = worker(&url, &["--threads", "1"]);
        std::thread::sleep(Duration::from_millis(400));
        victim.child.kill().expect("SIGKILL the worker");
        let _ = victim.child.wait();
        let st = c.wait(LIMIT);
        assert!(st.success(), "coordinator failed:\n{}", c.log());
        assert!(survivor.wait(Duration::from_secs(30)).success());
        assert!(image(&out) == reference, "{sampler}: the image changed after a worker was killed");
        // the victim died holding leases, which expired and were rendered again
        let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
        assert!(r["leases"]["expired"].as_u64().unwrap() > 0, "{sampler}: the worker was not killed mid-job: {r}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_worker_stopped_by_sigterm_hands_back_its_leases_and_exits_0() {
    let dir = temp_dir("sigterm");
    let scene = scene("cornell-box.gltf");
    let args = [
        "--width",
        "64",
        "--height",
        "64",
        "--tile-size",
        "16",
        "--max-depth",
        "8",
        "--sampler",
        "uniform",
        "--spp",
        "2048",
    ];
    let reference = embedded_image(&dir, "ref", &scene, &args);
    let out = dir.join("term.exr");
    let report = dir.join("report.json");
    let mut cargs = args.to_vec();
    // a lease timeout far beyond the test's bound: only a release frees the tiles
    cargs.extend(["--local-workers", "0", "--lease-timeout", "600", "--report", report.to_str().unwrap()]);
    let (mut c, url) = served_coordinator(&scene, &out, &cargs);
    let mut stopped = worker(&url, &["--threads", "1"]);
    std::thread::sleep(Duration::from_millis(1500));
    let t0 = Instant::now();
    let st = std::process::Command::new("kill").args(["-TERM", &stopped.child.id().to_string()]).status().unwrap();
    assert!(st.success());
    let exit = stopped.wait(Duration::from_secs(10));
    assert!(exit.success(), "SIGTERM must end the worker with 0, got {exit}: {}", stopped.log());
    assert!(t0.elapsed() < Duration::from_secs(5), "the worker took {:?} to stop", t0.elapsed());
    let mut rest = worker(&url, &["--threads", "2"]);
    assert!(c.wait(LIMIT).success(), "{}", c.log());
    assert!(rest.wait(Duration::from_secs(30)).success());
    assert!(image(&out) == reference, "the image changed after a worker was stopped");
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert!(r["leases"]["released"].as_u64().unwrap() > 0, "no lease was handed back: {r}");
    assert_eq!(r["leases"]["expired"].as_u64().unwrap(), 0, "{r}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_summary_separates_the_wait_for_workers_from_the_render() {
    let dir = temp_dir("wait");
    let scene = scene("cornell-box.gltf");
    let report = dir.join("r.json");
    let mut args: Vec<&str> = SMALL.iter().copied().chain(["--sampler", "uniform", "--spp", "4"]).collect();
    args.extend(["--local-workers", "0", "--report", report.to_str().unwrap()]);
    let (mut c, url) = served_coordinator(&scene, &dir.join("w.exr"), &args);
    std::thread::sleep(Duration::from_secs(2));
    let mut w = worker(&url, &[]);
    assert!(c.wait(LIMIT).success(), "{}", c.log());
    assert!(w.wait(Duration::from_secs(30)).success());
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let (waiting, render) = (r["waiting_seconds"].as_f64().unwrap(), r["seconds"].as_f64().unwrap());
    assert!(waiting >= 1.9, "the wait for the worker is not reported: {r}");
    assert!(render < waiting, "the render time still includes the wait: {r}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_killed_coordinator_resumes_from_its_journal() {
    let dir = temp_dir("resume");
    let scene = scene("cornell-box.gltf");
    let args = [
        "--width",
        "64",
        "--height",
        "64",
        "--tile-size",
        "8",
        "--max-depth",
        "8",
        "--sampler",
        "entropy",
        "--spp",
        "200",
        "--threads",
        "1",
    ];
    let reference = embedded_image(&dir, "ref", &scene, &args);
    let out = dir.join("resumed.exr");
    let journal = dir.join("resumed.exr.journal");
    let mut c = coordinator(&scene, &out, &args);
    // kill it once the journal holds some accepted tiles
    let t0 = Instant::now();
    let header = 200;
    while std::fs::metadata(&journal).map(|m| m.len()).unwrap_or(0) < header + 8_000 {
        assert!(
            c.child.try_wait().unwrap().is_none(),
            "finished before it could be killed; make the job bigger:\n{}",
            c.log()
        );
        assert!(t0.elapsed() < LIMIT, "journal never grew:\n{}", c.log());
        std::thread::sleep(Duration::from_millis(5));
    }
    c.child.kill().expect("SIGKILL the coordinator");
    let _ = c.child.wait();
    assert!(!out.exists(), "no output from a killed run");
    let report = dir.join("report.json");
    let mut rargs = args.to_vec();
    rargs.extend(["--report", report.to_str().unwrap()]);
    let mut c2 = coordinator(&scene, &out, &rargs);
    let st = c2.wait(LIMIT);
    assert!(st.success(), "resumed coordinator failed:\n{}", c2.log());
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let from_journal = r["items_from_journal"].as_u64().unwrap();
    let leased = r["leases"]["leases"].as_u64().unwrap();
    let accepted = r["leases"]["accepted"].as_u64().unwrap();
    let items = r["work_items"].as_u64().unwrap();
    assert!(from_journal > 0, "nothing was resumed: {r}");
    // every item is either from the journal or rendered once now: no
    // journaled tile was leased again
    assert_eq!(from_journal + accepted, items, "{r}");
    assert_eq!(leased, accepted, "{r}");
    assert!(image(&out) == reference, "the resumed image differs");
    assert!(!journal.exists(), "the journal is removed once the image is written");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn refusals_are_clear_and_the_coordinator_keeps_serving() {
    let dir = temp_dir("auth");
    let scene = scene("cornell-box.gltf");
    let out = dir.join("auth.exr");
    let args: Vec<&str> = SMALL
        .iter()
        .copied()
        .chain(["--sampler", "uniform", "--spp", "4", "--local-workers", "0", "--token", "s3cret"])
        .collect();
    let (mut c, url) = served_coordinator(&scene, &out, &args);
    let mut wrong = worker(&url, &["--token", "nope"]);
    assert!(!wrong.wait(Duration::from_secs(30)).success());
    assert!(wrong.log().contains("wrong token"), "{}", wrong.log());
    let mut none = worker(&url, &[]);
    assert!(!none.wait(Duration::from_secs(30)).success());
    assert!(none.log().contains("requires a token"), "{}", none.log());
    // a worker of another protocol version is refused, naming both versions
    let rt = tokio::runtime::Runtime::new().unwrap();
    let msg = rt.block_on(async {
        let mut client = proto::render_client::RenderClient::connect(url.clone()).await.unwrap();
        let mut req = tonic::Request::new(proto::JoinRequest {
            protocol_version: 99,
            features: vec!["uniform".into()],
            ..Default::default()
        });
        req.metadata_mut().insert("authorization", "Bearer s3cret".parse().unwrap());
        client.join(req).await.unwrap_err()
    });
    assert_eq!(msg.code(), tonic::Code::FailedPrecondition);
    assert!(
        msg.message().contains("99") && msg.message().contains(&proto::PROTOCOL_VERSION.to_string()),
        "{}",
        msg.message()
    );
    // a worker built from other code is refused, naming both builds
    let msg = rt.block_on(async {
        let mut client = proto::render_client::RenderClient::connect(url.clone()).await.unwrap();
        let mut req = tonic::Request::new(proto::JoinRequest {
            protocol_version: proto::PROTOCOL_VERSION,
            features: worker::sampler::SAMPLER_NAMES.iter().map(|s| s.to_string()).collect(),
            worker_version: "0.1.0+0123456789abcdef".into(),
            ..Default::default()
        });
        req.metadata_mut().insert("authorization", "Bearer s3cret".parse().unwrap());
        client.join(req).await.unwrap_err()
    });
    assert_eq!(msg.code(), tonic::Code::FailedPrecondition);
    assert!(msg.message().contains("0123456789abcdef") && msg.message().contains(worker::BUILD), "{}", msg.message());
    // the right token still works
    let mut good = worker(&url, &["--token", "s3cret"]);
    assert!(c.wait(LIMIT).success(), "{}", c.log());
    assert!(good.wait(Duration::from_secs(30)).success(), "{}", good.log());
    assert!(out.exists());
    // no token on a non-loopback address is refused before serving
    let mut open = coordinator(&scene, &dir.join("open.exr"), &["--listen", "0.0.0.0:0", "--local-workers", "0"]);
    assert!(!open.wait(Duration::from_secs(30)).success());
    assert!(open.log().contains("--token") && !open.log().contains("listening on"), "{}", open.log());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn hostile_results_are_refused_and_the_image_is_unaffected() {
    use proto::render_client::RenderClient;
    let dir = temp_dir("hostile");
    let scene_path = scene("cornell-box.gltf");
    let args: Vec<&str> = SMALL.iter().copied().chain(["--sampler", "uniform", "--spp", "4"]).collect();
    let reference = embedded_image(&dir, "ref", &scene_path, &args);
    let out = dir.join("hostile.exr");
    let mut cargs = args.clone();
    cargs.extend(["--local-workers", "0", "--lease-timeout", "0.5"]);
    let (mut c, url) = served_coordinator(&scene_path, &out, &cargs);
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(async {
        let mut cl = RenderClient::connect(url.clone()).await.unwrap();
        let j = cl
            .join(proto::JoinRequest {
                protocol_version: proto::PROTOCOL_VERSION,
                features: vec!["uniform".into()],
                worker_version: worker::BUILD.into(),
                ..Default::default()
            })
            .await
            .unwrap()
            .into_inner();
        let wid = j.worker_id;
        let job_id = j.job.as_ref().unwrap().job_id.clone();
        let job = worker::net::wire::job_from_wire(j.job.as_ref().unwrap()).unwrap();
        let lease = loop {
            let req = proto::LeaseRequest { worker_id: wid, max_items: 1, job_id: job_id.clone() };
            let r = cl.lease(req).await.unwrap().into_inner();
            if let Some(proto::lease_reply::Reply::Leases(l)) = r.reply {
                break l.items[0].clone();
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        };
        let item = worker::net::wire::lease_from_wire(&lease, &job).unwrap();
        // the true result, rendered with the library
        let world = std::sync::Arc::new(worker::World::new(
            worker::scene::load(&scene_path, &worker::scene::CameraChoice::First).unwrap(),
        ));
        let good = worker::Renderer::new(world, job.clone()).run(&item);
        let good_wire = worker::net::wire::output_to_wire(&good);
        let submit = |attempt: u64, tile: u32, result: proto::submit_request::Result| proto::SubmitRequest {
            worker_id: wid,
            attempt,
            tile,
            result: Some(result),
            job_id: job_id.clone(),
        };
        // a second client, to submit an attempt it was not issued
        let other = cl
            .join(proto::JoinRequest {
                protocol_version: proto::PROTOCOL_VERSION,
                features: vec!["uniform".into()],
                worker_version: worker::BUILD.into(),
                ..Default::default()
            })
            .await
            .unwrap()
            .into_inner()
            .worker_id;
        let bad = |f: &dyn Fn(&mut proto::TileResult)| {
            let mut w = good_wire.clone();
            if let proto::submit_request::Result::TileResult(t) = &mut w {
                f(t);
            }
            w
        };
        let cases = [
            (
                "wrong size",
                submit(
                    lease.attempt,
                    lease.tile,
                    bad(&|t| {
                        t.samples.pop();
                    }),
                ),
            ),
            (
                "NaN",
                submit(lease.attempt, lease.tile, bad(&|t| t.radiance[0..4].copy_from_slice(&f32::NAN.to_le_bytes()))),
            ),
            ("unknown tile", submit(lease.attempt, 9999, good_wire.clone())),
            ("never issued", submit(987_654, lease.tile, good_wire.clone())),
            (
                "huge radiance",
                submit(lease.attempt, lease.tile, bad(&|t| t.radiance[0..4].copy_from_slice(&1e35f32.to_le_bytes()))),
            ),
            (
                "more paths than leased",
                submit(lease.attempt, lease.tile, bad(&|t| t.stats.as_mut().unwrap().traced = u64::MAX)),
            ),
            (
                "another worker's attempt",
                proto::SubmitRequest { worker_id: other, ..submit(lease.attempt, lease.tile, good_wire.clone()) },
            ),
        ];
        for (what, req) in cases {
            let r = cl.submit(req).await.unwrap().into_inner();
            assert!(!r.accepted && !r.duplicate && !r.reason.is_empty(), "{what} was not refused: {r:?}");
        }
        // another job's (or an earlier coordinator's) calls: ABORTED, re-join
        let digest_part = job_id.split('/').next().unwrap().to_string();
        for stale in ["sha256:0000/0123456789abcdef".to_string(), format!("{digest_part}/0000000000000000")] {
            let e = cl
                .submit(proto::SubmitRequest {
                    job_id: stale.clone(),
                    ..submit(lease.attempt, lease.tile, good_wire.clone())
                })
                .await
                .unwrap_err();
            assert_eq!(e.code(), tonic::Code::Aborted, "{stale}: {e:?}");
            assert!(e.message().contains("join again"), "{}", e.message());
            let e = cl.lease(proto::LeaseRequest { worker_id: wid, max_items: 1, job_id: stale }).await.unwrap_err();
            assert_eq!(e.code(), tonic::Code::Aborted);
        }
        // the lease expires (no heartbeats); a valid late result still counts
        tokio::time::sleep(Duration::from_millis(900)).await;
        let r = cl.submit(submit(lease.attempt, lease.tile, good_wire.clone())).await.unwrap().into_inner();
        assert!(r.accepted, "a valid late result was not accepted: {r:?}");
        let r = cl.submit(submit(lease.attempt, lease.tile, good_wire.clone())).await.unwrap().into_inner();
        assert!(r.duplicate, "a second copy is a duplicate: {r:?}");
    });
    let mut w = worker(&url, &["--threads", "1"]);
    assert!(c.wait(LIMIT).success(), "{}", c.log());
    assert!(w.wait(Duration::from_secs(30)).success());
    assert!(image(&out) == reference, "hostile submissions changed the image");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_replaced_coordinator_refuses_the_old_jobs_calls_and_renders_its_own() {
    use proto::render_client::RenderClient;
    let dir = temp_dir("replaced");
    let scene_path = scene("cornell-box.gltf");
    let a_args: Vec<&str> = SMALL.iter().copied().chain(["--sampler", "uniform", "--spp", "8"]).collect();
    let b_args: Vec<&str> =
        SMALL.iter().copied().chain(["--sampler", "uniform", "--spp", "4", "--seed", "5"]).collect();
    let reference = embedded_image(&dir, "b", &scene_path, &b_args);
    let mut a_serve = a_args.clone();
    a_serve.extend(["--local-workers", "0"]);
    let (mut a, url) = served_coordinator(&scene_path, &dir.join("a.exr"), &a_serve);
    let port = url.rsplit(':').next().unwrap().to_string();
    let rt = tokio::runtime::Runtime::new().unwrap();
    let join = || proto::JoinRequest {
        protocol_version: proto::PROTOCOL_VERSION,
        features: vec!["uniform".into()],
        worker_version: worker::BUILD.into(),
        ..Default::default()
    };
    // a worker of job A holds a lease when A dies …
    let channel = rt.block_on(tonic::transport::Endpoint::from_shared(url.clone()).unwrap().connect()).unwrap();
    let mut old = RenderClient::new(channel);
    let j = rt.block_on(old.join(join())).unwrap().into_inner();
    let (old_id, old_job) = (j.worker_id, j.job.unwrap().job_id);
    let _ = a.child.kill();
    let _ = a.child.wait();
    // … and B, another job, takes the same port
    let listen = format!("127.0.0.1:{port}");
    let mut b_serve = b_args.clone();
    b_serve.extend(["--local-workers", "0", "--listen", &listen]);
    let out = dir.join("b.exr");
    let (mut b, _) = served_coordinator(&scene_path, &out, &b_serve);
    // worker ids restart at 1: someone joins B, so A's worker id is known there
    let new_id = rt.block_on(async {
        let mut fresh = RenderClient::connect(url.clone()).await.unwrap();
        fresh.join(join()).await.unwrap().into_inner().worker_id
    });
    assert_eq!(new_id, old_id, "the test needs the old worker id to exist in B");
    // the old channel reconnects silently; its calls name job A and are refused
    let e = rt
        .block_on(async {
            loop {
                match old.lease(proto::LeaseRequest { worker_id: old_id, max_items: 1, job_id: old_job.clone() }).await
                {
                    Err(e) if e.code() == tonic::Code::Unavailable => {
                        tokio::time::sleep(Duration::from_millis(50)).await
                    }
                    r => break r,
                }
            }
        })
        .unwrap_err();
    assert_eq!(e.code(), tonic::Code::Aborted, "{e:?}");
    let e = rt
        .block_on(old.heartbeat(proto::HeartbeatRequest {
            worker_id: old_id,
            attempts: vec![1],
            job_id: old_job.clone(),
        }))
        .unwrap_err();
    assert_eq!(e.code(), tonic::Code::Aborted);
    // a real worker renders B's job with B's settings
    let mut w = worker(&url, &["--threads", "1"]);
    assert!(b.wait(LIMIT).success(), "{}", b.log());
    assert!(w.wait(Duration::from_secs(30)).success(), "{}", w.log());
    assert!(image(&out) == reference, "B's image differs from its embedded render");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_malformed_scene_stops_the_coordinator_before_any_work() {
    let dir = temp_dir("badscene");
    let bad = dir.join("bad.gltf");
    let mut b = worker::testing::GltfBuilder::default();
    let m = b.material(worker::testing::TestMaterial::diffuse([0.5; 3]));
    b.quad(m, [f32::NAN, 0.0, -1.0], [1.0, 0.0, -1.0], [1.0, 1.0, -1.0], [0.0, 1.0, -1.0]);
    b.camera([0.0; 3], [0.0, 0.0, 0.0, 1.0], 1.0);
    std::fs::write(&bad, b.to_json()).unwrap();
    let mut c = coordinator(&bad, &dir.join("bad.exr"), &[]);
    assert!(!c.wait(Duration::from_secs(30)).success());
    let log = c.log();
    assert!(log.contains("NaN") && log.contains("bad.gltf"), "{log}");
    assert!(!log.contains("listening on"), "it served before refusing the scene: {log}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 11, item 8: the journal is deleted only once the image is durable.
/// An output that cannot be written (here a directory squats on its name,
/// so the final rename fails) leaves the journal, and the next run takes
/// every tile from it instead of rendering them again.
#[test]
fn durable_output_a_failed_write_keeps_the_journal() {
    let dir = temp_dir("durable");
    let scene = scene("cornell-box.gltf");
    let args: Vec<&str> =
        SMALL.iter().copied().chain(["--sampler", "uniform", "--spp", "8", "--threads", "1"]).collect();
    let out = dir.join("out.exr");
    let journal = dir.join("out.exr.journal");
    std::fs::create_dir_all(out.join("squatter")).unwrap();
    let mut c = coordinator(&scene, &out, &args);
    let st = c.wait(LIMIT);
    assert!(!st.success(), "writing over a directory cannot succeed:\n{}", c.log());
    assert!(c.log().contains("cannot write"), "the error names the write:\n{}", c.log());
    assert!(journal.exists(), "the journal must outlive a failed write");
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp-"))
        .collect();
    assert!(leftovers.is_empty(), "the temporary file is removed: {leftovers:?}");
    std::fs::remove_dir_all(&out).unwrap();
    let report = dir.join("report.json");
    let mut rargs = args.clone();
    rargs.extend(["--report", report.to_str().unwrap()]);
    let mut c2 = coordinator(&scene, &out, &rargs);
    assert!(c2.wait(LIMIT).success(), "the second run failed:\n{}", c2.log());
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(r["items_from_journal"], r["work_items"], "every tile came from the journal: {r}");
    assert_eq!(r["leases"]["leases"].as_u64(), Some(0), "nothing rendered twice: {r}");
    assert!(out.is_file() && !journal.exists(), "image written, journal gone");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 12, item 3: a `--stay` worker parses the scene and builds its BVH
/// once, and reuses them for the next jobs on the same scene, with another
/// image size and another camera too; those images are the ones a fresh
/// render makes.
#[test]
fn a_staying_worker_keeps_the_scene_and_its_bvh_across_jobs() {
    let dir = temp_dir("stay");
    let scene = scene("cornell-box.gltf");
    let listen = format!("127.0.0.1:{}", free_port());
    let base = ["--tile-size", "8", "--max-depth", "6", "--sampler", "uniform"];
    let jobs: [&[&str]; 3] = [
        &["--width", "40", "--height", "32", "--spp", "4"],
        &["--width", "24", "--height", "36", "--spp", "8"],
        &["--width", "24", "--height", "36", "--spp", "4", "--look-from", "0.1,0.3,-0.6", "--look-at", "0.3,0.25,0.3"],
    ];
    let args = |job: &[&'static str]| -> Vec<&'static str> { base.iter().chain(job).copied().collect() };
    let job = |k: usize| {
        let mut a: Vec<&str> = args(jobs[k]);
        a.extend(["--local-workers", "0", "--listen", listen.as_str()]);
        served_coordinator(&scene, &dir.join(format!("{k}.exr")), &a).0
    };
    let mut first = job(0);
    let mut w = Command::new(&bins().1);
    w.args(["--coordinator", &format!("http://{listen}"), "--stay", "--threads", "1"]);
    w.env("RUST_LOG", "info").env_remove("ENTROPY_TREE_TOKEN");
    let mut worker = Proc::spawn("worker", w);
    assert!(first.wait(LIMIT).success(), "first job failed:\n{}", first.log());
    for k in 1..jobs.len() {
        let mut next = job(k);
        assert!(next.wait(LIMIT).success(), "job {k} failed:\n{}", next.log());
    }
    let log = worker.log();
    assert_eq!(log.matches("parsed the scene and built its BVH").count(), 1, "{log}");
    assert_eq!(log.matches("reused the scene's world and BVH").count(), 2, "{log}");
    assert!(worker.child.try_wait().unwrap().is_none(), "a --stay worker outlives its jobs");
    for (k, &extra) in jobs.iter().enumerate().skip(1) {
        let fresh = embedded_image(&dir, &format!("fresh-{k}"), &scene, &args(extra));
        assert!(image(&dir.join(format!("{k}.exr"))) == fresh, "job {k} on the kept world differs from a fresh render");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
