//! `sweep --suite DIR`: every scene of a sampler suite, each sampler against
//! uniform at equal spp and at equal time, over several seeds. One CSV of
//! every render and a Markdown table of the ratios (printed, and written
//! beside the CSV as `.md`).
//!
//! The suite is a folder with a `suite.txt`: one scene per line, the file
//! first, then any `render` flags it needs (paths relative to the folder);
//! `#` starts a comment.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};

use crate::cli::SweepArgs;
use crate::progress::Progress;
use crate::sweep::{base_args, configurations, number_list, sequence, sweep_scene, write_csv, Plan, Row, SweepScene};

/// The seed of references the suite renders itself: far from the sweep's.
const REFERENCE_SEED: u64 = 1_000_003;

/// The lines of a `suite.txt`: (scene file, its render flags).
pub fn parse_manifest(text: &str) -> Vec<(String, Vec<String>)> {
    text.lines()
        .map(|l| l.split('#').next().unwrap_or("").trim())
        .filter(|l| !l.is_empty())
        .map(|l| {
            let mut words = l.split_whitespace().map(str::to_string);
            let file = words.next().unwrap_or_default();
            (file, words.collect())
        })
        .collect()
}

/// The suite's scenes with their flags' file names resolved against `dir`.
fn scenes(dir: &Path, references: &Path) -> anyhow::Result<Vec<SweepScene>> {
    let manifest = dir.join("suite.txt");
    let text = std::fs::read_to_string(&manifest).with_context(|| {
        format!("cannot read {}: a suite folder lists its scenes there, one per line", manifest.display())
    })?;
    let entries = parse_manifest(&text);
    if entries.is_empty() {
        bail!("{} lists no scenes", manifest.display());
    }
    entries
        .into_iter()
        .map(|(file, flags)| {
            let path = dir.join(&file);
            if !path.is_file() {
                bail!("{} names {file}, which is not a file in {}", manifest.display(), dir.display());
            }
            let flags =
                flags
                    .into_iter()
                    .map(|f| {
                        if !f.starts_with('-') && dir.join(&f).exists() {
                            dir.join(&f).display().to_string()
                        } else {
                            f
                        }
                    })
                    .collect();
            let stem = path.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_default();
            Ok(SweepScene { path, flags, reference: references.join(format!("{stem}.exr")) })
        })
        .collect()
}

/// Renders the reference of `scene` (uniform, many paths) unless it exists.
fn ensure_reference(a: &SweepArgs, scene: &SweepScene) -> anyhow::Result<()> {
    if scene.reference.is_file() {
        return Ok(());
    }
    if let Some(d) = scene.reference.parent() {
        std::fs::create_dir_all(d).with_context(|| format!("cannot create {}", d.display()))?;
    }
    tracing::warn!(
        scene = %scene.path.display(),
        spp = a.reference_spp,
        "no reference yet: rendering one with uniform (kept in {} for the next run)",
        scene.reference.display()
    );
    let mut args = base_args(a, scene, "uniform", a.reference_spp, REFERENCE_SEED)?;
    args.output = Some(scene.reference.clone());
    crate::render::run_local(&args.config()?)?;
    Ok(())
}

pub fn run(a: &SweepArgs, dir: &Path) -> anyhow::Result<Vec<Row>> {
    let references =
        a.references.clone().unwrap_or_else(|| a.output.parent().unwrap_or(Path::new(".")).join("references"));
    let scenes = scenes(dir, &references)?;
    let samplers = a.samplers.as_deref().unwrap_or("uniform,adaptive");
    let samplers: Vec<String> = samplers.split(',').map(|s| s.trim().to_string()).filter(|s| !s.is_empty()).collect();
    if !samplers.iter().any(|s| s == "uniform") {
        bail!("--suite compares every sampler with uniform: add uniform to --samplers");
    }
    let plan = Plan {
        configs: configurations(&samplers, a.variants, sequence(a)?)?,
        budgets: number_list("--spp", a.spp.as_deref(), "64,256")?,
        seeds: number_list("--seeds", a.seeds.as_deref(), "1,2,3,4")?,
    };
    for s in &scenes {
        ensure_reference(a, s)?;
    }
    let bar = Progress::new(a.quiet);
    let per_scene = plan.configs.len() * plan.budgets.len() * plan.seeds.len();
    bar.start_phase("suite", (scenes.len() * per_scene) as u64);
    let mut rows = Vec::new();
    for s in &scenes {
        rows.extend(sweep_scene(a, s, &plan, &bar)?);
    }
    bar.finish_phase();
    write_csv(a, &format!("suite {}, references in {}", dir.display(), references.display()), &rows)?;
    let table = summary(&rows);
    let md: PathBuf = a.output.with_extension("md");
    std::fs::write(&md, &table).with_context(|| format!("cannot write {}", md.display()))?;
    worker::console::out(&table);
    Ok(rows)
}

/// Per scene, budget and sampler: the means over seeds and the ratios to
/// uniform. Equal time is relMSE × seconds (the error of an unbiased
/// estimator falls as 1/time), so a ratio below 1 means the sampler reaches
/// uniform's error sooner; in wall seconds (what a user waits) and in the
/// process's CPU seconds (its work, whatever else holds the machine's
/// cores: [`crate::cpu_time`]).
pub fn summary(rows: &[Row]) -> String {
    #[derive(Default)]
    struct Acc {
        relmse: Vec<f64>,
        seconds: Vec<f64>,
        cpu_seconds: Vec<Option<f64>>,
        mean_ratio: Vec<f64>,
        by_seed: BTreeMap<u64, f64>,
        beta: Vec<f64>,
    }
    let mut acc: BTreeMap<(String, u32, String), Acc> = BTreeMap::new();
    for r in rows {
        let Some(m) = r.metrics else { continue };
        let label = if r.variant.is_empty() { r.sampler.clone() } else { format!("{} ({})", r.sampler, r.variant) };
        let e = acc.entry((r.scene.clone(), r.target_spp, label)).or_default();
        e.relmse.push(m.relmse);
        e.seconds.push(r.seconds);
        e.cpu_seconds.push(r.cpu_seconds);
        e.mean_ratio.extend(m.mean_ratio);
        e.by_seed.insert(r.seed, m.relmse);
        e.beta.extend(r.beta);
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    // "lo–hi" of the values, to `digits` decimals
    let range = |v: &mut dyn Iterator<Item = f64>, digits: usize| {
        let v: Vec<f64> = v.collect();
        let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if v.is_empty() {
            "–".to_string()
        } else {
            format!("{lo:.digits$}–{hi:.digits$}")
        }
    };
    let mut out = String::from(
        "| scene | spp | sampler | relMSE | ratio to uniform (equal spp) | seeds' range | ratio (equal time) | ratio (equal CPU time) | seconds | mean ratio | β |\n\
         | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n",
    );
    for ((scene, spp, label), e) in &acc {
        if label == "uniform" {
            continue;
        }
        let Some(u) = acc.get(&(scene.clone(), *spp, "uniform".to_string())) else { continue };
        let (rel, urel) = (mean(&e.relmse), mean(&u.relmse));
        let equal_spp = rel / urel;
        let equal_time = rel * mean(&e.seconds) / (urel * mean(&u.seconds));
        // only where every render of both has its CPU seconds
        let cpu = |a: &Acc| a.cpu_seconds.iter().copied().collect::<Option<Vec<f64>>>().map(|v| mean(&v));
        let equal_cpu = match (cpu(e), cpu(u)) {
            (Some(c), Some(uc)) if uc > 0.0 => format!("{:.3}", rel * c / (urel * uc)),
            _ => "–".to_string(),
        };
        let mut per_seed = e.by_seed.iter().filter_map(|(s, v)| u.by_seed.get(s).map(|w| v / w));
        let mean_ratios = format!(
            "{:.4}–{:.4}",
            e.mean_ratio.iter().copied().fold(f64::INFINITY, f64::min),
            e.mean_ratio.iter().copied().fold(0.0, f64::max)
        );
        out += &format!(
            "| {scene} | {spp} | {label} | {rel:.3e} (uniform {urel:.3e}) | {equal_spp:.3} | {} | {equal_time:.3} | {equal_cpu} | {:.2} (uniform {:.2}) | {mean_ratios} | {} |\n",
            range(&mut per_seed, 3),
            mean(&e.seconds),
            mean(&u.seconds),
            range(&mut e.beta.iter().copied(), 1),
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::Metrics;

    #[test]
    fn the_manifest_takes_files_flags_and_comments() {
        let m = parse_manifest("# the suite\ncornell-box.gltf\n\nmaterials.gltf --environment sky.hdr  # glossy\n");
        assert_eq!(
            m,
            vec![
                ("cornell-box.gltf".to_string(), vec![]),
                ("materials.gltf".to_string(), vec!["--environment".to_string(), "sky.hdr".to_string()])
            ]
        );
    }

    fn row(scene: &str, sampler: &str, seed: u64, relmse: f64, seconds: f64, cpu_seconds: Option<f64>) -> Row {
        Row {
            scene: scene.into(),
            seed,
            sampler: sampler.into(),
            variant: String::new(),
            target_spp: 64,
            achieved_spp: 64.0,
            delta: None,
            beta: (sampler == "adaptive").then_some(0.1 * seed as f64),
            seconds,
            cpu_seconds,
            paths: 0,
            metrics: Some(Metrics { relmse, rmse: 0.0, mae: 0.0, mean_ratio: [1.0, 0.999, 1.001], stuck_black: 0 }),
            note: String::new(),
        }
    }

    #[test]
    fn the_summary_has_both_ratios_and_the_seeds_range() {
        let rows = [
            row("a.gltf", "uniform", 1, 2.0, 1.0, Some(2.0)),
            row("a.gltf", "adaptive", 1, 1.0, 1.5, Some(2.2)),
            row("a.gltf", "uniform", 2, 2.0, 1.0, Some(2.0)),
            row("a.gltf", "adaptive", 2, 1.6, 1.5, Some(2.6)),
            // a render without CPU seconds leaves that column empty
            row("b.gltf", "uniform", 1, 2.0, 1.0, None),
            row("b.gltf", "adaptive", 1, 1.0, 1.0, Some(1.0)),
        ];
        let t = summary(&rows);
        let line = t.lines().find(|l| l.contains("adaptive")).unwrap();
        // mean relMSE 1.3 vs 2.0 = 0.65 at equal spp; × 1.5 s / 1 s = 0.975 at equal time
        assert!(line.contains("| 0.650 |"), "{line}");
        assert!(line.contains("| 0.500–0.800 |"), "{line}");
        assert!(line.contains("| 0.975 |"), "{line}");
        // and × 2.4 / 2.0 CPU seconds = 0.780 at equal CPU time
        assert!(line.contains("| 0.975 | 0.780 |"), "{line}");
        let b = t.lines().find(|l| l.starts_with("| b.gltf")).unwrap();
        assert!(b.contains("| 0.500 | – |"), "{b}");
        assert!(line.contains("0.9990–1.0010"), "{line}");
        assert!(line.ends_with("| 0.1–0.2 |"), "β over the seeds: {line}");
        assert!(!t.lines().any(|l| l.contains("| uniform |")), "uniform is the baseline, not a row:\n{t}");
    }
}
