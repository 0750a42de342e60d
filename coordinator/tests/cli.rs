//! The `coordinator` binary: outputs on success, clear errors (non-zero
//! exit, no panic) on bad input.

use std::path::PathBuf;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_coordinator"))
}

fn scene(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenes").join(name)
}

fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("coordinator-cli-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn fails_with(args: &[&str], needle: &str) {
    let out = bin().args(args).output().expect("binary runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{args:?} succeeded");
    assert!(!stderr.contains("panicked"), "{args:?} panicked: {stderr}");
    assert!(stderr.contains(needle), "{args:?}: expected {needle:?} in: {stderr}");
}

#[test]
fn render_writes_exr_with_attributes_png_heatmap_and_report() {
    let d = temp_dir("ok");
    let out = d.join("box.exr");
    let heat = d.join("heat.png");
    let report = d.join("r.json");
    let st = bin()
        .args(["render", scene("cornell-box.gltf").to_str().unwrap(), "-o", out.to_str().unwrap()])
        .args(["--width", "16", "--height", "12", "--spp", "16", "--max-depth", "4", "--png", "-q"])
        .args(["--heatmap", heat.to_str().unwrap(), "--report", report.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let summary = String::from_utf8_lossy(&st.stdout);
    assert!(summary.contains("sampler=adaptive") && summary.contains("λ=") && summary.contains("β="), "{summary}");
    let (img, attrs) = coordinator::output::read_exr(&out).unwrap();
    assert!(attrs["sceneDigest"].starts_with("sha256:") && !attrs["sceneDigest"].contains("sha256:sha256"));
    assert_eq!((img.width, img.height), (16, 12));
    assert!(img.samples.iter().all(|&s| s >= 16));
    for key in [
        "sampler",
        "lambda",
        "beta",
        "pilotSamples",
        "poolingSigma",
        "score",
        "seed",
        "sceneDigest",
        "averageSpp",
        "renderTime",
        "maxDepth",
    ] {
        assert!(attrs.contains_key(key), "EXR header lacks {key}: {attrs:?}");
    }
    assert!(out.with_extension("png").exists() && heat.exists());
    let rep: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert!(rep["delta"].as_f64().is_some() && rep["total_samples"].as_u64().unwrap() > 0);
    // the default score the render took, in both places
    assert_eq!((rep["score"].as_str(), rep["sequence"].as_str()), (Some("spread"), Some("qmc")), "{rep}");
    assert_eq!(attrs["score"], "spread");
    let first = rep["first_result_seconds"].as_f64().unwrap();
    assert!(first >= 0.0 && first <= rep["seconds"].as_f64().unwrap(), "{rep}");
    // what a big-scene benchmark reads from an in-process render: the
    // scene's preparation (the coordinator of a distributed one builds no BVH)
    assert!(rep["preparation"].is_null(), "{rep}");
    let direct = d.join("direct.json");
    let st = bin()
        .args(["render", scene("cornell-box.gltf").to_str().unwrap(), "-o", d.join("d.exr").to_str().unwrap()])
        .args(["--width", "16", "--height", "12", "--spp", "4", "--sampler", "uniform", "--direct", "-q"])
        .args(["--report", direct.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let rep: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&direct).unwrap()).unwrap();
    assert_eq!(rep["preparation"]["triangles"].as_u64(), Some(32), "{rep}");
    assert!(rep["preparation"]["build_seconds"].as_f64().unwrap() >= 0.0, "{rep}");
    // no temporary file is left behind
    let left: Vec<_> =
        std::fs::read_dir(&d).unwrap().flatten().filter(|e| e.file_name().to_string_lossy().contains(".tmp")).collect();
    assert!(left.is_empty());
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn default_output_is_scene_stem_in_working_directory() {
    let d = temp_dir("default");
    let st = bin()
        .current_dir(&d)
        .args([
            "render",
            scene("cornell-box.gltf").to_str().unwrap(),
            "--width",
            "4",
            "--height",
            "4",
            "--sampler",
            "uniform",
            "--spp",
            "1",
            "-q",
        ])
        .output()
        .unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    assert!(d.join("cornell-box.exr").exists());
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn bad_flags_are_clear_errors() {
    let s = scene("cornell-box.gltf");
    let s = s.to_str().unwrap();
    fails_with(&["render", s, "--width", "0"], "--width");
    fails_with(&["render", s, "--sampler", "uniform", "--spp", "0"], "--spp");
    fails_with(&["render", s, "--sampler", "bogus"], "unknown sampler");
    fails_with(&["render", s, "--sampler", "entropy", "--node-samples", "9"], "--node-samples");
    fails_with(&["render", s, "--sampler", "entropy", "--alpha", "2"], "--alpha");
    fails_with(&["render", s, "--sampler", "entropy", "--threshold", "-1"], "--threshold");
    fails_with(&["render", s, "--sampler", "entropy", "--max-level", "20"], "--max-level");
    fails_with(&["render", s, "--sampler", "entropy", "--spp", "2"], "--spp 2");
    fails_with(&["render", s, "--spp", "8"], "--spp 8");
    fails_with(&["render", s, "--threshold", "0.1"], "use --spp");
    fails_with(&["render", s, "--score", "bogus"], "--score");
    fails_with(&["render", s, "--sampler", "uniform", "--unbiased"], "--unbiased");
    fails_with(&["render", s, "--spp", "8", "--threshold", "0.1"], "cannot be used with");
    fails_with(&["render", s, "--max-depth", "0"], "--max-depth");
    fails_with(&["render", s, "--background", "1,2"], "--background");
    fails_with(&["render", s, "--tile-size", "0"], "--tile-size");
    fails_with(&["render", s, "--camera", "nope"], "camera \"nope\" not found");
    fails_with(&["render", s, "--sequence", "sobol"], "--sequence: unknown sequence 'sobol'");
}

#[test]
fn an_oversized_tile_is_refused_before_any_work() {
    // fully refined trees of 8 levels: ≈ 2 MiB per pilot pixel
    let s = scene("cornell-box.gltf");
    let args = ["render", s.to_str().unwrap(), "--sampler", "entropy", "--max-level", "8", "--spp", "64"];
    let mut big = args.to_vec();
    big.extend(["--tile-size", "512", "--width", "512", "--height", "512"]);
    fails_with(&big, "over the 64 MiB message limit; use --tile-size");
}

#[test]
fn bad_scene_files_are_clear_errors() {
    let d = temp_dir("bad");
    fails_with(&["render", d.join("missing.gltf").to_str().unwrap()], "missing.gltf");
    let junk = d.join("junk.gltf");
    std::fs::write(&junk, "{ this is not json").unwrap();
    fails_with(&["render", junk.to_str().unwrap()], "junk.gltf");
    let nan = d.join("nan.gltf");
    let mut b = worker::testing::GltfBuilder::default();
    let m = b.material(worker::testing::TestMaterial::diffuse([0.5; 3]));
    b.quad(m, [f32::NAN, 0.0, -1.0], [1.0, 0.0, -1.0], [1.0, 1.0, -1.0], [0.0, 1.0, -1.0]);
    b.camera([0.0; 3], [0.0, 0.0, 0.0, 1.0], 1.0);
    std::fs::write(&nan, b.to_json()).unwrap();
    fails_with(&["render", nan.to_str().unwrap()], "NaN");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn version_flag_works() {
    let out = bin().arg("--version").output().unwrap();
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains(env!("CARGO_PKG_VERSION")));
}
