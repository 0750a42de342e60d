//! The live status page (`--status`): `/status.json` follows the render to
//! 100 % with its workers listed, `/metrics` parses as Prometheus text with
//! the counters the report has, `/image.png` ends as the final image, and
//! off loopback the page wants the token.

mod common;

use std::time::{Duration, Instant};

use common::*;

fn get(url: &str) -> Result<ureq::Response, Box<ureq::Error>> {
    ureq::get(url).timeout(Duration::from_secs(5)).call().map_err(Box::new)
}

fn decode_png(bytes: &[u8]) -> Vec<u8> {
    let mut r = png::Decoder::new(std::io::Cursor::new(bytes)).read_info().unwrap();
    let mut buf = vec![0; r.output_buffer_size().unwrap()];
    let info = r.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    buf
}

#[test]
fn the_status_page_follows_the_render_and_its_metrics_parse() {
    let dir = temp_dir("status");
    let scene = scene("cornell-box.gltf");
    let out = dir.join("s.exr");
    let report = dir.join("r.json");
    let status = format!("127.0.0.1:{}", free_port());
    let args = [
        "--width",
        "96",
        "--height",
        "64",
        "--tile-size",
        "16",
        "--max-depth",
        "6",
        "--spp",
        "256",
        "--local-workers",
        "0",
        "--png",
        "--status",
        &status,
        "--status-linger",
        "5",
        "--report",
        report.to_str().unwrap(),
    ];
    let (mut c, url) = served_coordinator(&scene, &out, &args);
    let base = format!("http://{status}");
    let page = get(&format!("{base}/")).unwrap().into_string().unwrap();
    assert!(page.contains("status.json") && page.contains("<table"), "{page}");
    let mut w = worker(&url, &["--threads", "1", "--name", "w-one"]);
    let mut w2 = worker(&url, &["--threads", "1", "--name", "w-two"]);
    // follow the render until the page says 100 %
    let t0 = Instant::now();
    let mut seen_running = false;
    let s: serde_json::Value = loop {
        let s: serde_json::Value =
            serde_json::from_str(&get(&format!("{base}/status.json")).unwrap().into_string().unwrap()).unwrap();
        seen_running |= s["state"] == "running";
        if s["percent"].as_f64().unwrap() >= 100.0 {
            break s;
        }
        assert!(t0.elapsed() < LIMIT, "the page never reached 100 %: {s}");
        std::thread::sleep(Duration::from_millis(100));
    };
    assert!(seen_running, "the page never showed the render running");
    assert_eq!(s["state"], "done");
    let names: Vec<&str> = s["workers"].as_array().unwrap().iter().map(|w| w["name"].as_str().unwrap()).collect();
    assert!(names.contains(&"w-one") && names.contains(&"w-two"), "{s}");
    // metrics: Prometheus text, consistent with the JSON
    let text = get(&format!("{base}/metrics")).unwrap().into_string().unwrap();
    let scrape = prometheus_parse::Scrape::parse(text.lines().map(|l| Ok(l.to_string()))).unwrap();
    let value = |name: &str| {
        scrape
            .samples
            .iter()
            .find(|s| s.metric == name)
            .map(|s| match s.value {
                prometheus_parse::Value::Counter(v)
                | prometheus_parse::Value::Gauge(v)
                | prometheus_parse::Value::Untyped(v) => v,
                _ => f64::NAN,
            })
            .unwrap_or_else(|| panic!("{name} missing from\n{text}"))
    };
    assert_eq!(value("entropy_tree_done"), 1.0);
    assert_eq!(value("entropy_tree_tiles_done"), value("entropy_tree_tiles_total"));
    assert_eq!(value("entropy_tree_leases_issued_total"), s["leases"]["leases"].as_f64().unwrap());
    assert!(value("entropy_tree_results_accepted_total") > 0.0);
    // the image the page shows is the final one
    let shown = get(&format!("{base}/image.png")).unwrap();
    let mut bytes = Vec::new();
    std::io::Read::read_to_end(&mut shown.into_reader(), &mut bytes).unwrap();
    assert!(c.wait(LIMIT).success(), "{}", c.log());
    assert!(w.wait(Duration::from_secs(30)).success() && w2.wait(Duration::from_secs(30)).success());
    let written = std::fs::read(dir.join("s.png")).unwrap();
    assert!(decode_png(&bytes) == decode_png(&written), "the page's image is not the final render");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn off_loopback_the_status_page_needs_the_token() {
    let dir = temp_dir("status-token");
    let scene = scene("cornell-box.gltf");
    let port = free_port();
    let status = format!("0.0.0.0:{port}");
    let args = [
        "--width",
        "16",
        "--height",
        "16",
        "--spp",
        "16",
        "--token",
        "s3cret",
        "--status",
        &status,
        "--status-linger",
        "30",
    ];
    let mut c = coordinator(&scene, &dir.join("t.exr"), &args);
    c.wait_for("status page on", Duration::from_secs(60));
    let base = format!("http://127.0.0.1:{port}");
    match get(&format!("{base}/status.json")) {
        Err(e) => assert!(matches!(*e, ureq::Error::Status(401, _)), "{e}"),
        Ok(r) => panic!("served without a token: {}", r.status()),
    }
    assert!(get(&format!("{base}/status.json?token=s3cret")).is_ok());
    let with_header = ureq::get(&format!("{base}/metrics")).set("Authorization", "Bearer s3cret").call();
    assert!(with_header.is_ok());
    // without a token at all such a --status is refused up front
    let mut open = coordinator(&scene, &dir.join("u.exr"), &["--status", "0.0.0.0:0"]);
    assert!(!open.wait(Duration::from_secs(30)).success());
    assert!(open.log().contains("--status") && open.log().contains("token"), "{}", open.log());
    let _ = c.child.kill();
    let _ = std::fs::remove_dir_all(&dir);
}
