//! `coordinator sweep` and `compare` on a tiny image.

use std::path::PathBuf;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_coordinator"))
}

#[test]
fn sweep_writes_one_finite_row_per_sampler_and_budget() {
    let d = std::env::temp_dir().join(format!("coordinator-sweep-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    let scene = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenes/cornell-box.gltf");
    let reference = d.join("ref.exr");
    let st = bin()
        .args(["render", scene.to_str().unwrap(), "-o", reference.to_str().unwrap(), "--direct", "-q"])
        .args(["--width", "64", "--height", "64", "--max-depth", "4", "--sampler", "uniform", "--spp", "256"])
        .output()
        .unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let csv = d.join("sweep.csv");
    let plot = d.join("sweep.svg");
    let st = bin()
        .args(["sweep", scene.to_str().unwrap(), "--reference", reference.to_str().unwrap(), "-q"])
        .args(["--width", "64", "--height", "64", "--max-depth", "4", "--spp", "8,32"])
        .args(["-o", csv.to_str().unwrap(), "--plot", plot.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines().filter(|l| !l.starts_with('#'));
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 7 * 2, "one row per sampler × budget:\n{text}");
    for r in &rows {
        let note = r[col("note")];
        if note.starts_with("skipped") {
            // variance, adaptive and entropy-pilot cannot go below their 16-path start
            assert!(
                ["variance", "entropy-pilot", "adaptive"].contains(&r[col("sampler")]) && r[col("target_spp")] == "8",
                "{note}"
            );
            continue;
        }
        let target: f64 = r[col("target_spp")].parse().unwrap();
        let achieved: f64 = r[col("achieved_spp")].parse().unwrap();
        assert!((achieved - target).abs() / target <= 0.05, "{r:?}");
        for c in ["relmse", "rmse", "mae", "mean_ratio_r", "seconds"] {
            let v: f64 = r[col(c)].parse().unwrap_or(f64::NAN);
            assert!(v.is_finite() && v >= 0.0, "{c} = {v} in {r:?}");
        }
    }
    assert!(std::fs::read_to_string(&plot).unwrap().contains("<svg"));
    // compare prints the same metrics and gates on --max-relmse
    let out = bin()
        .args(["compare", reference.to_str().unwrap(), reference.to_str().unwrap(), "--max-relmse", "0"])
        .output()
        .unwrap();
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("relMSE 0.000000e0"));
    let _ = std::fs::remove_dir_all(&d);
}
