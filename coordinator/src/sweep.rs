//! `coordinator sweep`: the speed/accuracy trade as data. Renders every
//! sampler × budget of a scene in-process, measures each image against a
//! reference (DESIGN §8), writes one CSV row per render and, on request, a
//! log–log plot of relMSE against wall time and against average spp.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{bail, Context};
use clap::Parser;
use worker::{Renderer, SamplerKind};

use crate::assemble::Image;
use crate::cli::{Cli, Command, RenderArgs, SweepArgs};
use crate::config::RenderConfig;
use crate::engine::render_job;
use crate::local::LocalExecutor;
use crate::metrics::{compare, Metrics, RELMSE_EPSILON};
use crate::preview::heat_scale;
use crate::progress::Progress;
use crate::render::load_scene;
use crate::tiling::tiles;

/// One render of the sweep.
#[derive(Clone, Debug)]
pub struct Row {
    /// The scene's file name.
    pub scene: String,
    pub seed: u64,
    pub sampler: String,
    pub variant: String,
    pub target_spp: u32,
    pub achieved_spp: f64,
    pub delta: Option<f64>,
    /// adaptive: the shrinkage β its allocation chose.
    pub beta: Option<f64>,
    pub seconds: f64,
    /// The process's CPU seconds over the render ([`crate::cpu_time`]).
    pub cpu_seconds: Option<f64>,
    pub paths: u64,
    pub metrics: Option<Metrics>,
    pub note: String,
}

pub const CSV_HEADER: &str = "scene,seed,sampler,variant,target_spp,achieved_spp,delta,beta,seconds,cpu_seconds,paths,relmse,rmse,mae,mean_ratio_r,mean_ratio_g,mean_ratio_b,stuck_black,note";

impl Row {
    pub fn csv(&self) -> String {
        let f = |x: Option<f64>| x.map(|v| format!("{v:.6e}")).unwrap_or_default();
        let m = self.metrics;
        format!(
            "{},{},{},{},{},{:.4},{},{},{:.3},{},{},{},{},{},{},{},{},{},{}",
            self.scene.replace(',', ";"),
            self.seed,
            self.sampler,
            self.variant,
            self.target_spp,
            self.achieved_spp,
            f(self.delta),
            self.beta.map(|b| format!("{b:.1}")).unwrap_or_default(),
            self.seconds,
            self.cpu_seconds.map(|c| format!("{c:.3}")).unwrap_or_default(),
            self.paths,
            f(m.map(|m| m.relmse)),
            f(m.map(|m| m.rmse)),
            f(m.map(|m| m.mae)),
            f(m.map(|m| m.mean_ratio[0])),
            f(m.map(|m| m.mean_ratio[1])),
            f(m.map(|m| m.mean_ratio[2])),
            m.map(|m| m.stuck_black.to_string()).unwrap_or_default(),
            self.note.replace(',', ";")
        )
    }
}

/// One sampler configuration of a sweep.
#[derive(Clone, Debug, PartialEq)]
pub struct Config {
    pub sampler: String,
    /// "" for the sampler's defaults, else the variant's name.
    pub variant: String,
    pub unbiased: bool,
    pub node_samples: u32,
}

/// The variants a sampler can be asked for as `SAMPLER/VARIANT`.
fn variants_of(sampler: &str) -> &'static [&'static str] {
    match sampler {
        "entropy-pilot" => &["score-variance"],
        "adaptive" => &[
            "path-cost-gate",
            "path-cost-work",
            "score-variance",
            "score-variance+path-cost-gate",
            "score-spread",
            "score-spread+path-cost-gate",
            "rounding-nets",
        ],
        "entropy" | "binary-entropy" | "classic" => &["unbiased", "ns16"],
        _ => &[],
    }
}

/// The variants `--variants` adds to a sampler: every one but those that
/// name the score the sampler takes by default with `sequence` (they would
/// render its default, or its default with the gate, a second time).
fn swept_variants(sampler: &str, sequence: worker::job::Sequence) -> impl Iterator<Item = &'static str> {
    let default = SamplerKind::parse(sampler).ok().map(|k| format!("score-{}", crate::cli::default_score(k, sequence)));
    variants_of(sampler).iter().copied().filter(move |v| !v.split('+').any(|part| Some(part) == default.as_deref()))
}

/// The sweep's `--sequence`, with `render`'s error for a bad one.
pub fn sequence(a: &SweepArgs) -> anyhow::Result<worker::job::Sequence> {
    worker::job::Sequence::parse(&a.sequence).map_err(|e| anyhow::anyhow!("--sequence: {e}"))
}

/// Every sampler with its defaults (an entry `SAMPLER/VARIANT` asks for
/// that variant alone); with `variants`, each sampler's variants too
/// (`swept_variants` under `sequence`).
pub fn configurations(
    samplers: &[String],
    variants: bool,
    sequence: worker::job::Sequence,
) -> anyhow::Result<Vec<Config>> {
    let config = |sampler: &str, variant: &str| Config {
        sampler: sampler.to_string(),
        variant: variant.to_string(),
        unbiased: variant == "unbiased",
        node_samples: if variant == "ns16" { 16 } else { 4 },
    };
    let mut out = Vec::new();
    for s in samplers {
        if let Some((sampler, variant)) = s.split_once('/') {
            let known = variants_of(sampler);
            if !known.contains(&variant) {
                bail!(
                    "--samplers {s}: {sampler} has no variant {variant:?} (it has: {})",
                    if known.is_empty() { "none".to_string() } else { known.join(", ") }
                );
            }
            out.push(config(sampler, variant));
            continue;
        }
        out.push(config(s, ""));
        if variants {
            out.extend(swept_variants(s, sequence).map(|v| config(s, v)));
        }
    }
    Ok(out)
}

/// One scene of a sweep: its file, the `render` flags it needs (e.g. an
/// environment) and the reference its renders are measured against.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepScene {
    pub path: PathBuf,
    pub flags: Vec<String>,
    pub reference: PathBuf,
}

impl SweepScene {
    pub fn name(&self) -> String {
        self.path.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_default()
    }
}

/// The `render` arguments of one sweep point, parsed by clap from the same
/// definition as `render` itself, so every default is `render`'s.
pub fn base_args(a: &SweepArgs, scene: &SweepScene, sampler: &str, spp: u32, seed: u64) -> anyhow::Result<RenderArgs> {
    let mut argv: Vec<String> = vec![
        "coordinator".into(),
        "render".into(),
        scene.path.display().to_string(),
        format!("--sampler={sampler}"),
        format!("--spp={spp}"),
        format!("--width={}", a.width),
        format!("--height={}", a.height),
        format!("--max-depth={}", a.max_depth),
        format!("--seed={seed}"),
        format!("--sequence={}", a.sequence),
        format!("--threads={}", a.threads),
        "--direct".into(),
        "--quiet".into(),
    ];
    argv.extend(scene.flags.iter().cloned());
    match Cli::try_parse_from(argv)
        .with_context(|| format!("the render flags of {}: {:?}", scene.path.display(), scene.flags))?
        .command
    {
        Command::Render(r) => Ok(*r),
        _ => unreachable!("the argument list starts with `render`"),
    }
}

/// A variant's flags on top of `render`'s defaults: `score-X` is `--score
/// X`, `path-cost-X` is `--path-cost X`, `rounding-X` is `--rounding X`,
/// and `+` joins several (`score-spread+path-cost-gate`).
fn apply_variant(args: &mut RenderArgs, variant: &str) {
    for part in variant.split('+') {
        if let Some(score) = part.strip_prefix("score-") {
            args.score = Some(score.into());
        }
        if let Some(cost) = part.strip_prefix("path-cost-") {
            args.path_cost = cost.into();
        }
        if let Some(rounding) = part.strip_prefix("rounding-") {
            args.rounding = rounding.into();
        }
    }
}

/// Renders one configuration in-process; returns the image and its row.
fn render_one(cfg: &RenderConfig, world: Arc<worker::World>, reference: &Image) -> anyhow::Result<(Image, Row)> {
    let job = &cfg.job;
    let renderer = Arc::new(Renderer::new(world, job.clone()));
    let mut exec = LocalExecutor::new(renderer, cfg.threads, Progress::hidden())?;
    let cpu_before = crate::cpu_time::process_cpu_seconds();
    let o = render_job(job, &tiles(job.width, job.height, cfg.tile_size), &mut exec)?;
    let cpu_seconds = crate::cpu_time::process_cpu_seconds().zip(cpu_before).map(|(after, before)| after - before);
    let metrics = compare(&o.image, reference).map_err(anyhow::Error::msg)?;
    let row = Row {
        scene: String::new(),
        seed: job.seed,
        sampler: job.sampler.name().to_string(),
        variant: String::new(),
        target_spp: job.spp(),
        achieved_spp: o.image.mean_spp(),
        delta: o.delta,
        beta: o.allocation.map(|a| a.beta),
        seconds: o.elapsed.as_secs_f64(),
        cpu_seconds,
        paths: o.traced,
        metrics: Some(metrics),
        note: String::new(),
    };
    Ok((o.image, row))
}

/// A comma-separated list of numbers, or `default` when the flag is absent.
pub fn number_list<T: std::str::FromStr>(flag: &str, value: Option<&str>, default: &str) -> anyhow::Result<Vec<T>> {
    let text = value.unwrap_or(default);
    let out: Vec<T> = text
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<T>().map_err(|_| anyhow::anyhow!("{flag} {text:?}: {s:?} is not a whole number")))
        .collect::<Result<_, _>>()?;
    if out.is_empty() {
        bail!("{flag} {text:?} names nothing to render");
    }
    Ok(out)
}

/// What a sweep renders: samplers × budgets × seeds.
pub struct Plan {
    pub configs: Vec<Config>,
    pub budgets: Vec<u32>,
    pub seeds: Vec<u64>,
}

/// Every point of one scene, the samplers alternating within each budget
/// and seed so that machine load falls on all of them alike.
pub fn sweep_scene(a: &SweepArgs, scene: &SweepScene, plan: &Plan, bar: &Progress) -> anyhow::Result<Vec<Row>> {
    let (reference, _) = crate::output::read_exr(&scene.reference)?;
    if (reference.width, reference.height) != (a.width, a.height) {
        bail!(
            "the reference {} is {}x{} but the sweep renders {}x{}: pass --width/--height to match",
            scene.reference.display(),
            reference.width,
            reference.height,
            a.width,
            a.height
        );
    }
    let world = Arc::new(worker::World::new(load_scene(&base_args(a, scene, "uniform", 1, 0)?.config()?)?.scene));
    let mut rows = Vec::new();
    if let Some(d) = &a.images {
        std::fs::create_dir_all(d).with_context(|| format!("cannot create {}", d.display()))?;
    }
    for &spp in &plan.budgets {
        for &seed in &plan.seeds {
            for Config { sampler, variant, unbiased, node_samples } in &plan.configs {
                let mut args = base_args(a, scene, sampler, spp, seed)?;
                args.node_samples = *node_samples;
                args.unbiased = *unbiased;
                apply_variant(&mut args, variant);
                let mut row = match args.config() {
                    Err(e) => Row {
                        scene: String::new(),
                        seed,
                        sampler: sampler.clone(),
                        variant: variant.clone(),
                        target_spp: spp,
                        achieved_spp: 0.0,
                        delta: None,
                        beta: None,
                        seconds: 0.0,
                        cpu_seconds: None,
                        paths: 0,
                        metrics: None,
                        note: format!("skipped: {e}"),
                    },
                    Ok(cfg) => {
                        let (image, mut row) = render_one(&cfg, world.clone(), &reference)?;
                        row.variant = variant.clone();
                        if let Some(d) = &a.images {
                            let stem = format!(
                                "{}{sampler}{}-{spp}{}",
                                if a.suite.is_some() { format!("{}-", scene.name()) } else { String::new() },
                                if variant.is_empty() { String::new() } else { format!("-{variant}") },
                                if plan.seeds.len() > 1 { format!("-seed{seed}") } else { String::new() },
                            );
                            crate::preview::write_preview(&d.join(format!("{stem}.png")), &image)
                                .map_err(anyhow::Error::msg)?;
                            let (lo, hi) = heat_scale(&cfg.job, &image);
                            crate::preview::write_heatmap(&d.join(format!("{stem}-heat.png")), &image, lo, hi)
                                .map_err(anyhow::Error::msg)?;
                        }
                        row
                    }
                };
                row.scene = scene.path.file_name().map(|s| s.to_string_lossy().to_string()).unwrap_or_default();
                tracing::info!(scene = %row.scene, sampler = %row.sampler, variant = %row.variant, spp, seed, relmse = ?row.metrics.map(|m| m.relmse), "sweep point");
                rows.push(row);
                bar.tile_done(0);
            }
        }
    }
    Ok(rows)
}

/// The CSV of a sweep: a comment line with the settings, the header, rows.
pub fn write_csv(a: &SweepArgs, what: &str, rows: &[Row]) -> anyhow::Result<()> {
    let mut f = std::fs::File::create(&a.output).with_context(|| format!("cannot write {}", a.output.display()))?;
    writeln!(f, "# relMSE epsilon {RELMSE_EPSILON}; {what}; {}x{}, max-depth {}", a.width, a.height, a.max_depth)?;
    writeln!(f, "{CSV_HEADER}")?;
    for r in rows {
        writeln!(f, "{}", r.csv())?;
    }
    Ok(())
}

pub fn run(a: &SweepArgs) -> anyhow::Result<Vec<Row>> {
    if let Some(dir) = &a.suite {
        return crate::suite::run(a, dir);
    }
    let (Some(path), Some(reference)) = (&a.scene, &a.reference) else {
        bail!("sweep needs a SCENE and --reference, or --suite DIR");
    };
    let samplers =
        a.samplers.as_deref().unwrap_or("uniform,classic,entropy,binary-entropy,variance,entropy-pilot,adaptive");
    let samplers: Vec<String> = samplers.split(',').map(|s| s.trim().to_string()).filter(|s| !s.is_empty()).collect();
    let plan = Plan {
        configs: configurations(&samplers, a.variants, sequence(a)?)?,
        budgets: number_list("--spp", a.spp.as_deref(), "4,8,16,32,60,128,256")?,
        seeds: number_list("--seeds", a.seeds.as_deref(), "0")?,
    };
    let scene = SweepScene { path: path.clone(), flags: Vec::new(), reference: reference.clone() };
    let bar = Progress::new(a.quiet);
    bar.start_phase("sweep", (plan.configs.len() * plan.budgets.len() * plan.seeds.len()) as u64);
    let rows = sweep_scene(a, &scene, &plan, &bar)?;
    bar.finish_phase();
    write_csv(a, &format!("reference {}", reference.display()), &rows)?;
    if let Some(p) = &a.plot {
        plot(p, &scene.name(), &rows)?;
    }
    Ok(rows)
}

/// relMSE against wall seconds and against average spp, log–log, one line
/// per sampler configuration.
pub fn plot(path: &Path, title: &str, rows: &[Row]) -> anyhow::Result<()> {
    use plotters::prelude::*;
    let root = SVGBackend::new(path, (1200, 500)).into_drawing_area();
    root.fill(&WHITE)?;
    let (left, right) = root.split_horizontally(600);
    let done: Vec<&Row> = rows.iter().filter(|r| r.metrics.is_some() && r.seconds > 0.0).collect();
    if done.is_empty() {
        bail!("nothing to plot: every sweep point was skipped");
    }
    let rel = |r: &Row| r.metrics.map(|m| m.relmse).unwrap_or(f64::NAN).max(1e-12);
    let range = |f: &dyn Fn(&Row) -> f64| {
        let lo = done.iter().map(|r| f(r)).fold(f64::INFINITY, f64::min);
        let hi = done.iter().map(|r| f(r)).fold(0.0f64, f64::max);
        (lo * 0.8)..(hi * 1.25)
    };
    let (yr, xt, xs) = (range(&rel), range(&|r| r.seconds), range(&|r| r.achieved_spp));
    let mut labels: Vec<String> = done.iter().map(|r| label(r)).collect();
    labels.dedup();
    let mut seen = Vec::new();
    for l in labels {
        if !seen.contains(&l) {
            seen.push(l);
        }
    }
    for (area, xlabel, xr, xf) in [
        (&left, "wall seconds", xt, (&|r: &Row| r.seconds) as &dyn Fn(&Row) -> f64),
        (&right, "average samples per pixel", xs, &|r: &Row| r.achieved_spp),
    ] {
        let mut chart = ChartBuilder::on(area)
            .caption(format!("{title}: relMSE (eps {RELMSE_EPSILON})"), ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(xr.log_scale(), yr.clone().log_scale())?;
        chart.configure_mesh().x_desc(xlabel).y_desc("relMSE").draw()?;
        for (i, l) in seen.iter().enumerate() {
            let colour = Palette99::pick(i).to_rgba();
            let mut pts: Vec<(f64, f64)> = done.iter().filter(|r| &label(r) == l).map(|r| (xf(r), rel(r))).collect();
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            chart
                .draw_series(LineSeries::new(pts.clone(), colour.stroke_width(2)))?
                .label(l.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
            chart.draw_series(pts.into_iter().map(|p| Circle::new(p, 3, colour.filled())))?;
        }
        chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw()?;
    }
    root.present()?;
    Ok(())
}

fn label(r: &Row) -> String {
    if r.variant.is_empty() {
        r.sampler.clone()
    } else {
        format!("{} ({})", r.sampler, r.variant)
    }
}

/// Side-by-side PNG of same-size PNGs (left to right, wrapping after `per_row`).
pub fn montage(out: &Path, inputs: &[PathBuf], per_row: usize) -> anyhow::Result<()> {
    let mut imgs = Vec::new();
    for p in inputs {
        let dec = png::Decoder::new(std::io::BufReader::new(
            std::fs::File::open(p).with_context(|| format!("cannot open {}", p.display()))?,
        ));
        let mut reader = dec.read_info()?;
        let mut buf = vec![0; reader.output_buffer_size().unwrap_or(0)];
        let info = reader.next_frame(&mut buf)?;
        if info.color_type != png::ColorType::Rgb || info.bit_depth != png::BitDepth::Eight {
            bail!("{}: montage takes 8-bit RGB PNGs", p.display());
        }
        buf.truncate(info.buffer_size());
        imgs.push((info.width, info.height, buf));
    }
    let cw = imgs.iter().map(|i| i.0).max().unwrap_or(1);
    let ch = imgs.iter().map(|i| i.1).max().unwrap_or(1);
    let cols = per_row.max(1).min(imgs.len().max(1)) as u32;
    let rows = (imgs.len() as u32).div_ceil(cols);
    let gap = 4;
    let (w, h) = (cols * cw + (cols - 1) * gap, rows * ch + (rows - 1) * gap);
    let mut data = vec![255u8; (w * h * 3) as usize];
    for (k, (iw, ih, buf)) in imgs.iter().enumerate() {
        let (ox, oy) = ((k as u32 % cols) * (cw + gap), (k as u32 / cols) * (ch + gap));
        for y in 0..*ih {
            let src = (y * iw * 3) as usize;
            let dst = (((oy + y) * w + ox) * 3) as usize;
            data[dst..dst + (*iw * 3) as usize].copy_from_slice(&buf[src..src + (*iw * 3) as usize]);
        }
    }
    let f = std::fs::File::create(out).with_context(|| format!("cannot write {}", out.display()))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(f), w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.write_header()?.write_image_data(&data)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(list: &[&str], variants: bool) -> anyhow::Result<Vec<String>> {
        names_under(list, variants, worker::job::Sequence::Qmc)
    }

    fn names_under(list: &[&str], variants: bool, sequence: worker::job::Sequence) -> anyhow::Result<Vec<String>> {
        let samplers: Vec<String> = list.iter().map(|s| s.to_string()).collect();
        Ok(configurations(&samplers, variants, sequence)?
            .into_iter()
            .map(|c| format!("{}/{}/{}/{}", c.sampler, c.variant, c.unbiased, c.node_samples))
            .collect())
    }

    #[test]
    fn samplers_name_their_variants() {
        assert_eq!(
            names(&["uniform", "adaptive/path-cost-gate"], false).unwrap(),
            ["uniform//false/4", "adaptive/path-cost-gate/false/4"]
        );
        assert_eq!(
            names(&["adaptive"], true).unwrap(),
            [
                "adaptive//false/4",
                "adaptive/path-cost-gate/false/4",
                "adaptive/path-cost-work/false/4",
                "adaptive/score-variance/false/4",
                "adaptive/score-variance+path-cost-gate/false/4",
                "adaptive/rounding-nets/false/4"
            ]
        );
        // with random numbers variance is the default score, so spread is the variant
        assert_eq!(
            names_under(&["adaptive"], true, worker::job::Sequence::Random).unwrap(),
            [
                "adaptive//false/4",
                "adaptive/path-cost-gate/false/4",
                "adaptive/path-cost-work/false/4",
                "adaptive/score-spread/false/4",
                "adaptive/score-spread+path-cost-gate/false/4",
                "adaptive/rounding-nets/false/4"
            ]
        );
        // the default's score can still be named alone
        assert_eq!(names(&["adaptive/score-spread"], false).unwrap(), ["adaptive/score-spread/false/4"]);
        assert_eq!(
            names(&["entropy-pilot"], true).unwrap(),
            ["entropy-pilot//false/4", "entropy-pilot/score-variance/false/4"]
        );
        assert_eq!(
            names(&["classic/ns16", "entropy/unbiased"], false).unwrap(),
            ["classic/ns16/false/16", "entropy/unbiased/true/4"]
        );
        let e = names(&["adaptive/fast"], false).unwrap_err().to_string();
        assert!(e.contains("no variant \"fast\"") && e.contains("path-cost-gate"), "{e}");
        assert!(names(&["uniform/unbiased"], false).unwrap_err().to_string().contains("none"));
    }

    #[test]
    fn a_variant_joined_by_plus_sets_each_of_its_flags() {
        let Command::Sweep(a) =
            Cli::try_parse_from(["coordinator", "sweep", "--suite", "scenes", "-o", "x.csv"]).unwrap().command
        else {
            unreachable!("the argument list starts with `sweep`")
        };
        let scene = SweepScene { path: "s.gltf".into(), flags: vec![], reference: "r.exr".into() };
        let mut args = base_args(&a, &scene, "adaptive", 64, 1).unwrap();
        let (score, cost) = (args.score.clone(), args.path_cost.clone());
        apply_variant(&mut args, "score-variance+path-cost-gate+rounding-nets");
        assert_eq!(
            (args.score.as_deref(), args.path_cost.as_str(), args.rounding.as_str()),
            (Some("variance"), "gate", "nets")
        );
        let mut plain = base_args(&a, &scene, "adaptive", 64, 1).unwrap();
        apply_variant(&mut plain, "");
        assert_eq!((plain.score, plain.path_cost), (score, cost), "no variant: render's defaults");
    }
}
