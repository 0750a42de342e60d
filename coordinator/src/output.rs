//! OpenEXR output: float32 R, G, B and the per-pixel `samples` count, with
//! the render's settings as header attributes. Written to a temporary file
//! beside the target and renamed, so a reader never sees half a file.

use std::collections::BTreeMap;
use std::path::Path;

use exr::prelude::{
    read_first_flat_layer_from_file, AttributeValue, Blocks, Compression, Encoding, Layer, LayerAttributes, LineOrder,
    SpecificChannels, Text, Vec2, WritableImage,
};

use crate::assemble::Image;
use crate::engine::RenderOutcome;
use worker::{Budget, JobSettings, SamplerKind};

/// A header attribute value.
#[derive(Clone, Debug, PartialEq)]
pub enum Attr {
    Text(String),
    F64(f64),
    I32(i32),
}

#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("cannot write {path}: {message}")]
    Write { path: String, message: String },
    #[error("cannot read {path}: {message}")]
    Read { path: String, message: String },
}

/// Writes `path` atomically (temporary file + rename).
pub fn write_exr(path: &Path, image: &Image, attributes: &BTreeMap<String, Attr>) -> Result<(), OutputError> {
    let err = |message: String| OutputError::Write { path: path.display().to_string(), message };
    let size = (image.width as usize, image.height as usize);
    // No NaN or Inf reaches the file: the integrator guarantees it and this
    // is the last line of defence.
    let finite = |v: f32| if v.is_finite() { v.max(0.0) } else { 0.0 };
    // pixels are read from the image as the file is written, never copied
    // into per-channel buffers (at 8192² a copy is another 1 GiB)
    let channels = SpecificChannels::build()
        .with_channel("B")
        .with_channel("G")
        .with_channel("R")
        .with_channel("samples")
        .with_pixel_fn(|p: Vec2<usize>| {
            let i = p.y() * size.0 + p.x();
            let c = image.rgb[i];
            (finite(c[2]), finite(c[1]), finite(c[0]), image.samples[i] as f32)
        });
    let mut layer_attributes = LayerAttributes::default();
    for (k, v) in attributes {
        let value = match v {
            Attr::Text(s) => AttributeValue::Text(Text::new_or_none(s).unwrap_or_else(|| Text::from("?"))),
            Attr::F64(x) => AttributeValue::F64(*x),
            Attr::I32(x) => AttributeValue::I32(*x),
        };
        if let Some(key) = Text::new_or_none(k) {
            layer_attributes.other.insert(key, value);
        }
    }
    let encoding =
        Encoding { compression: Compression::ZIP16, blocks: Blocks::ScanLines, line_order: LineOrder::Increasing };
    let layer = Layer::new(size, layer_attributes, encoding, channels);
    let tmp = temp_path(path);
    exr::image::Image::from_layer(layer).write().to_file(&tmp).map_err(|e| err(e.to_string()))?;
    durable_rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        err(e.to_string())
    })
}

/// Syncs `tmp` to disk, renames it to `path` and syncs the directory, so
/// that once this returns the file survives a machine crash (the journal
/// is deleted only after that).
pub fn durable_rename(tmp: &Path, path: &Path) -> std::io::Result<()> {
    std::fs::File::open(tmp)?.sync_all()?;
    std::fs::rename(tmp, path)?;
    #[cfg(unix)]
    {
        let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
        std::fs::File::open(dir)?.sync_all()?;
    }
    Ok(())
}

/// `dir/.name.tmp-<pid>`: same directory, so the rename is atomic.
pub fn temp_path(path: &Path) -> std::path::PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_else(|| "out".into());
    path.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
}

/// Reads an EXR's R, G, B (and `samples`, if present) — for `compare` and tests.
pub fn read_exr(path: &Path) -> Result<(Image, BTreeMap<String, String>), OutputError> {
    let err = |message: String| OutputError::Read { path: path.display().to_string(), message };
    let img = read_first_flat_layer_from_file(path).map_err(|e| err(e.to_string()))?;
    let layer = &img.layer_data;
    let (w, h) = (layer.size.width(), layer.size.height());
    let find = |name: &str| layer.channel_data.list.iter().find(|c| c.name.to_string() == name);
    let get = |name: &str| -> Result<Vec<f32>, OutputError> {
        let c = find(name).ok_or_else(|| err(format!("no channel {name}")))?;
        Ok(c.sample_data.values_as_f32().collect())
    };
    let (r, g, b) = (get("R")?, get("G")?, get("B")?);
    let samples = match find("samples") {
        Some(c) => c.sample_data.values_as_f32().map(|v| v as u32).collect(),
        None => vec![0; w * h],
    };
    let mut attrs = BTreeMap::new();
    for (k, v) in &layer.attributes.other {
        let s = match v {
            AttributeValue::Text(t) => t.to_string(),
            AttributeValue::F64(x) => x.to_string(),
            AttributeValue::F32(x) => x.to_string(),
            AttributeValue::I32(x) => x.to_string(),
            other => format!("{other:?}"),
        };
        attrs.insert(k.to_string(), s);
    }
    let rgb = (0..w * h).map(|i| [r[i], g[i], b[i]]).collect();
    Ok((Image { width: w as u32, height: h as u32, rgb, samples }, attrs))
}

/// Header attributes of the EXR (DESIGN §7).
pub fn exr_attributes(
    job: &JobSettings,
    scene: &Path,
    digest: &str,
    outcome: &RenderOutcome,
) -> BTreeMap<String, Attr> {
    let mut a = BTreeMap::new();
    let t = |s: &str| Attr::Text(s.to_string());
    a.insert("renderer".into(), t(&format!("entropy-tree coordinator {}", worker::VERSION)));
    a.insert("sampler".into(), t(job.sampler.name()));
    a.insert("seed".into(), t(&job.seed.to_string()));
    a.insert("maxDepth".into(), Attr::I32(job.max_depth));
    a.insert("sequence".into(), t(job.sequence.name()));
    a.insert("sceneFile".into(), t(&scene.display().to_string()));
    a.insert("sceneDigest".into(), t(digest));
    a.insert("averageSpp".into(), Attr::F64(outcome.image.mean_spp()));
    a.insert("renderTime".into(), Attr::F64(outcome.render_time().as_secs_f64()));
    a.insert("background".into(), t(&format!("{:?}", job.background)));
    match job.budget {
        Budget::Spp(n) => a.insert("targetSpp".into(), Attr::I32(n as i32)),
        Budget::Threshold(d) => a.insert("threshold".into(), Attr::F64(d)),
    };
    if let (SamplerKind::Adaptive, Some(al)) = (job.sampler, outcome.allocation) {
        use worker::sampler::allocation as alloc;
        a.insert("lambda".into(), Attr::F64(al.lambda));
        a.insert("beta".into(), Attr::F64(al.beta));
        a.insert("pilotSamples".into(), Attr::I32(alloc::pilot_samples(job.spp()) as i32));
        a.insert("poolingSigma".into(), Attr::F64(alloc::SIGMA));
        a.insert("meanScore".into(), Attr::F64(al.mean_score));
        a.insert("shortfall".into(), Attr::F64(al.shortfall));
        a.insert("predictedRelmseRatio".into(), Attr::F64(al.predicted_relmse));
        a.insert("predictedWorkRatio".into(), Attr::F64(al.predicted_work));
        a.insert("score".into(), t(job.score.name()));
        a.insert("pathCost".into(), t(job.path_cost.name()));
        a.insert("rounding".into(), t(job.rounding.name()));
    } else if job.sampler == SamplerKind::EntropyPilot {
        a.insert("lambda".into(), Attr::F64(outcome.delta.unwrap_or(f64::NAN)));
        a.insert("score".into(), t(job.score.name()));
    } else if job.sampler == SamplerKind::Variance {
        a.insert("varianceThreshold".into(), Attr::F64(outcome.delta.unwrap_or(f64::NAN)));
        a.insert("minSpp".into(), Attr::I32(job.variance.min_spp as i32));
        a.insert("maxSpp".into(), Attr::I32(job.variance.max_spp as i32));
    } else if job.sampler.is_adaptive() {
        a.insert("unbiased".into(), Attr::I32(job.tree.unbiased as i32));
        a.insert("delta".into(), Attr::F64(outcome.delta.unwrap_or(f64::NAN)));
        a.insert("alpha".into(), Attr::F64(job.tree.alpha));
        a.insert("maxLevel".into(), Attr::I32(job.tree.max_level as i32));
        a.insert("nodeSamples".into(), Attr::I32(job.tree.node_samples as i32));
        if let Some(m) = outcome.means {
            a.insert("imageMeanLuminance".into(), Attr::F64(m.luminance));
            a.insert("imageMeanG".into(), Attr::F64(m.g));
        }
    }
    a
}
