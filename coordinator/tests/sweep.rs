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

#[test]
fn a_suite_sweep_renders_missing_references_and_writes_the_ratio_table() {
    let d = std::env::temp_dir().join(format!("coordinator-suite-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    let scenes = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenes");
    let suite = d.join("suite");
    std::fs::create_dir_all(&suite).unwrap();
    // absolute paths in the manifest, and a flag with a file relative to it
    std::fs::copy(scenes.join("sky.hdr"), suite.join("sky.hdr")).unwrap();
    let manifest = format!(
        "# two scenes\n{}\n{} --environment sky.hdr\n",
        scenes.join("cornell-box.gltf").display(),
        scenes.join("materials.gltf").display()
    );
    std::fs::write(suite.join("suite.txt"), manifest).unwrap();
    let csv = d.join("out/suite.csv");
    std::fs::create_dir_all(d.join("out")).unwrap();
    let st = bin()
        .args(["sweep", "--suite", suite.to_str().unwrap(), "-o", csv.to_str().unwrap(), "-q"])
        .args(["--width", "24", "--height", "24", "--max-depth", "3", "--spp", "16", "--seeds", "1,2"])
        .args(["--reference-spp", "64"])
        .output()
        .unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    for r in ["cornell-box.exr", "materials.exr"] {
        assert!(d.join("out/references").join(r).is_file(), "the missing reference {r} was rendered");
    }
    let text = std::fs::read_to_string(&csv).unwrap();
    let rows: Vec<&str> = text.lines().filter(|l| !l.starts_with('#')).skip(1).collect();
    assert_eq!(rows.len(), 2 * 2 * 2, "scenes × samplers × seeds:\n{text}");
    let md = std::fs::read_to_string(d.join("out/suite.md")).unwrap();
    let lines: Vec<&str> = md.lines().filter(|l| l.contains("| adaptive |")).collect();
    assert_eq!(lines.len(), 2, "one adaptive line per scene:\n{md}");
    for l in lines {
        let ratio: f64 = l.split('|').nth(5).unwrap().trim().parse().unwrap();
        assert!(ratio.is_finite() && ratio > 0.0, "{l}");
    }
    assert!(String::from_utf8_lossy(&st.stdout).contains("ratio to uniform"), "the table is printed");
    // a folder without a manifest gets an error that says what it needs
    let st = bin().args(["sweep", "--suite", d.to_str().unwrap(), "-o", csv.to_str().unwrap(), "-q"]).output().unwrap();
    assert!(!st.status.success());
    assert!(String::from_utf8_lossy(&st.stderr).contains("suite.txt"), "{}", String::from_utf8_lossy(&st.stderr));
    let _ = std::fs::remove_dir_all(&d);
}
