//! Load test of the coordinator: many simulated workers that return instant
//! (all-black, valid) results, to measure the tile results per second one
//! coordinator sustains, journal on, and its peak memory.
//!
//!   cargo build --release -p coordinator
//!   cargo run --release -p coordinator --example loadtest -- --workers 256 --size 8192 --tile 32
//!
//! It starts the real `coordinator` binary (next to this example's target
//! folder) on 127.0.0.1 with `--local-workers 0`, and the workers as tokio
//! tasks in this process, all speaking the real gRPC API.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use clap::Parser;
use proto::render_client::RenderClient;

#[derive(Parser)]
struct Args {
    #[arg(long, default_value_t = 256)]
    workers: usize,
    #[arg(long, default_value_t = 8192)]
    size: u32,
    #[arg(long, default_value_t = 32)]
    tile: u32,
    /// Leases per request (and in flight) per simulated worker.
    #[arg(long, default_value_t = 2)]
    in_flight: u32,
}

fn peak_rss_kib(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    s.lines().find(|l| l.starts_with("VmHWM:"))?.split_whitespace().nth(1)?.parse().ok()
}

/// CPU seconds (user + system) a process has used so far.
fn cpu_seconds(pid: u32) -> Option<f64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let rest = s.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    let exe = std::env::current_exe()?;
    let coordinator = exe.parent().and_then(|p| p.parent()).map(|p| p.join("coordinator")).expect("target dir");
    let scene = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/cornell-box.gltf");
    let dir = std::env::temp_dir().join(format!("loadtest-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let size = a.size.to_string();
    let tile = a.tile.to_string();
    let mut child = Command::new(&coordinator)
        .args(["render", scene.to_str().unwrap(), "-o", dir.join("out.exr").to_str().unwrap(), "-q"])
        .args(["--width", &size, "--height", &size, "--tile-size", &tile, "--sampler", "uniform", "--spp", "1"])
        .args(["--local-workers", "0", "--lease-timeout", "120", "--report", dir.join("report.json").to_str().unwrap()])
        .env("RUST_LOG", "error")
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()?;
    let pid = child.id();
    let mut lines = BufReader::new(child.stderr.take().expect("stderr")).lines();
    let url = loop {
        let l = lines.next().expect("coordinator exited before listening")?;
        if let Some(u) = l.strip_prefix("listening on ") {
            break u.trim().to_string();
        }
    };
    std::thread::spawn(move || for _ in lines {});
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    let done = Arc::new(AtomicU64::new(0));
    let t0 = Instant::now();
    let first = Arc::new(std::sync::Mutex::new(None::<Instant>));
    let cpu0 = cpu_seconds(pid).unwrap_or(0.0);
    let me = std::process::id();
    let gen0 = cpu_seconds(me).unwrap_or(0.0);
    let gen_end = Arc::new(std::sync::Mutex::new(0.0f64));
    let gen_end2 = gen_end.clone();
    let cpu_end = Arc::new(std::sync::Mutex::new(0.0f64));
    let cpu_end2 = cpu_end.clone();
    let (elapsed, total) = rt.block_on(async {
        let mut tasks = Vec::new();
        for i in 0..a.workers {
            let (url, done, first) = (url.clone(), done.clone(), first.clone());
            let in_flight = a.in_flight;
            tasks.push(tokio::spawn(async move {
                let mut c = RenderClient::connect(url).await?.max_decoding_message_size(proto::MAX_MESSAGE_BYTES);
                let j = c
                    .join(proto::JoinRequest {
                        protocol_version: proto::PROTOCOL_VERSION,
                        features: vec!["uniform".into()],
                        worker_name: format!("sim-{i}"),
                        threads: 1,
                        worker_version: worker::BUILD.into(),
                    })
                    .await?
                    .into_inner();
                let job_id = j.job.as_ref().map(|s| s.job_id.clone()).unwrap_or_default();
                loop {
                    let r = c
                        .lease(proto::LeaseRequest {
                            worker_id: j.worker_id,
                            max_items: in_flight,
                            job_id: job_id.clone(),
                        })
                        .await?
                        .into_inner();
                    match r.reply {
                        Some(proto::lease_reply::Reply::Leases(l)) => {
                            first.lock().unwrap().get_or_insert_with(Instant::now);
                            for lease in l.items {
                                let rect = lease.rect.unwrap_or_default();
                                let n = (rect.width * rect.height) as usize;
                                let result = proto::TileResult {
                                    radiance: vec![0; n * 12],
                                    samples: vec![1; n],
                                    stats: Some(proto::PathStats { traced: n as u64, ..Default::default() }),
                                };
                                let s = c
                                    .submit(proto::SubmitRequest {
                                        worker_id: j.worker_id,
                                        attempt: lease.attempt,
                                        tile: lease.tile,
                                        result: Some(proto::submit_request::Result::TileResult(result)),
                                        job_id: job_id.clone(),
                                    })
                                    .await?
                                    .into_inner();
                                if s.accepted {
                                    done.fetch_add(1, Ordering::Relaxed);
                                }
                            }
                        }
                        Some(proto::lease_reply::Reply::RetryAfterMs(ms)) => {
                            tokio::time::sleep(Duration::from_millis(ms)).await
                        }
                        _ => break,
                    }
                }
                Ok::<_, anyhow::Error>(())
            }));
        }
        let mut peak = 0;
        while !tasks.iter().all(|t| t.is_finished()) {
            peak = peak.max(peak_rss_kib(pid).unwrap_or(0));
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        let end = Instant::now();
        *cpu_end2.lock().unwrap() = cpu_seconds(pid).unwrap_or(0.0);
        *gen_end2.lock().unwrap() = cpu_seconds(me).unwrap_or(0.0);
        for t in tasks {
            t.await??;
        }
        let start = first.lock().unwrap().unwrap_or(t0);
        Ok::<_, anyhow::Error>(((end - start, peak), done.load(Ordering::Relaxed)))
    })?;
    let (elapsed, peak_serving) = elapsed;
    let mut peak = peak_serving;
    while child.try_wait()?.is_none() {
        peak = peak.max(peak_rss_kib(pid).unwrap_or(0));
        std::thread::sleep(Duration::from_millis(100));
    }
    let status = child.wait()?;
    let cpu = *cpu_end.lock().unwrap() - cpu0;
    let generator = *gen_end.lock().unwrap() - gen0;
    println!(
        "{} simulated workers, {}x{} image in {}-pixel tiles: {total} tile results in {:.2} s = {:.0} results/s (journal on), \
         the coordinator using {cpu:.1} CPU-s = {:.0} results per coordinator CPU-second \
         (the load generator: {generator:.1} CPU-s, {:.0} % of the CPU time both used); \
         coordinator peak RSS {:.0} MiB while serving, {:.0} MiB including EXR assembly and writing; exit {status}",
        a.workers,
        a.size,
        a.size,
        a.tile,
        elapsed.as_secs_f64(),
        total as f64 / elapsed.as_secs_f64(),
        total as f64 / cpu.max(1e-9),
        100.0 * generator / (generator + cpu).max(1e-9),
        peak_serving as f64 / 1024.0,
        peak as f64 / 1024.0,
    );
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}
