//! PNG pictures of a render: an sRGB preview and the paper's
//! "supersampling temperature map" of sample counts.

use std::path::Path;

use crate::assemble::Image;
use worker::{Budget, JobSettings, SamplerKind};

/// Linear → sRGB-encoded 8 bit, clamped (no tone mapping).
pub fn srgb8(linear: f32) -> u8 {
    let c = if linear.is_finite() { linear.clamp(0.0, 1.0) } else { 0.0 };
    let s = if c <= 0.003_130_8 { 12.92 * c } else { 1.055 * libm::powf(c, 1.0 / 2.4) - 0.055 };
    (s * 255.0 + 0.5) as u8
}

/// Blue (fewest) → cyan → green → yellow → red (most), t ∈ [0, 1].
pub fn heat_colour(t: f64) -> [u8; 3] {
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 };
    let stops = [[0.0, 0.0, 1.0], [0.0, 1.0, 1.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0], [1.0, 0.0, 0.0]];
    let x = t * 4.0;
    let i = (x.floor() as usize).min(3);
    let f = x - i as f64;
    let c: Vec<u8> = (0..3).map(|k| ((stops[i][k] * (1.0 - f) + stops[i + 1][k] * f) * 255.0).round() as u8).collect();
    [c[0], c[1], c[2]]
}

/// Where a count sits on the heat map's scale: logarithmic from `lo` (blue)
/// to `hi` (red).
pub fn heat_position(count: u32, lo: u32, hi: u32) -> f64 {
    if hi <= lo {
        return 0.0;
    }
    let c = (count.max(lo).min(hi)) as f64;
    (c / lo as f64).ln() / (hi as f64 / lo as f64).ln()
}

/// An 8-bit RGB PNG in memory, with text chunks.
pub fn encode_png(width: u32, height: u32, rgb: &[u8], text: &[(&str, String)]) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, width, height);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        for (k, v) in text {
            enc.add_text_chunk(k.to_string(), v.clone()).map_err(|e| e.to_string())?;
        }
        let mut w = enc.write_header().map_err(|e| e.to_string())?;
        w.write_image_data(rgb).map_err(|e| e.to_string())?;
    }
    Ok(out)
}

fn write_png(path: &Path, width: u32, height: u32, rgb: &[u8], text: &[(&str, String)]) -> Result<(), String> {
    let bytes = encode_png(width, height, rgb, text).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    std::fs::write(path, bytes).map_err(|e| format!("cannot write {}: {e}", path.display()))
}

/// The sRGB preview's bytes (clamped, no tone mapping).
pub fn preview_rgb(image: &Image) -> Vec<u8> {
    image.rgb.iter().flat_map(|p| p.map(srgb8)).collect()
}

/// sRGB preview of the linear image.
pub fn write_preview(path: &Path, image: &Image) -> Result<(), String> {
    write_png(path, image.width, image.height, &preview_rgb(image), &[])
}

/// Height of the colour bar under the heat map.
const LEGEND_ROWS: u32 = 8;

/// The sample-density heat map: each pixel coloured by its count on a log
/// scale from `lo` (blue) to `hi` (red), with a colour bar of that scale
/// along the bottom (left = `lo`, right = `hi`; both also in the PNG's text).
pub fn write_heatmap(path: &Path, image: &Image, lo: u32, hi: u32) -> Result<(), String> {
    let (w, h, data, text) = heatmap(image, lo, hi);
    write_png(path, w, h, &data, &text)
}

/// The heat map's size, RGB bytes and PNG text (see [`write_heatmap`]).
pub fn heatmap(image: &Image, lo: u32, hi: u32) -> (u32, u32, Vec<u8>, [(&'static str, String); 2]) {
    let (w, h) = (image.width, image.height);
    let bar = if h >= 16 { LEGEND_ROWS.min(h / 8).max(2) } else { 0 };
    let mut data = Vec::with_capacity((w * (h + bar) * 3) as usize);
    for &s in &image.samples {
        data.extend(heat_colour(heat_position(s, lo, hi)));
    }
    for _ in 0..bar {
        for x in 0..w {
            data.extend(heat_colour(x as f64 / (w.max(2) - 1) as f64));
        }
    }
    let text = [
        ("Description", "sample-density heat map: blue = fewest, red = most samples per pixel".to_string()),
        (
            "Scale",
            format!("logarithmic; blue = {lo}, red = {hi} samples; bottom rows: colour bar, left = {lo}, right = {hi}"),
        ),
    ];
    (w, h + bar, data, text)
}

/// The heat map's fixed scale, the range a sampler's counts can take (so
/// maps of different renders compare): ns … 4^L·ns for the trees, min … max
/// for variance, K … K + cap for adaptive and entropy-pilot; the image's own range for
/// uniform.
pub fn heat_scale(job: &JobSettings, image: &crate::assemble::Image) -> (u32, u32) {
    if let (SamplerKind::Adaptive, Budget::Spp(n)) = (job.sampler, job.budget) {
        let k = worker::sampler::allocation::pilot_samples(n);
        (k, k + worker::sampler::allocation::cap(n))
    } else if let (SamplerKind::EntropyPilot, Budget::Spp(n)) = (job.sampler, job.budget) {
        let k = worker::sampler::adaptive::PILOT_SAMPLES;
        (k, k + worker::sampler::adaptive::cap(n) as u32)
    } else if job.sampler == SamplerKind::Variance {
        (job.variance.min_spp, job.variance.max_spp)
    } else if job.sampler.is_adaptive() {
        (job.tree.min_count() as u32, job.tree.max_count() as u32)
    } else {
        let lo = image.samples.iter().copied().min().unwrap_or(1).max(1);
        let hi = image.samples.iter().copied().max().unwrap_or(1).max(lo);
        (lo, hi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_endpoints() {
        assert_eq!(srgb8(0.0), 0);
        assert_eq!(srgb8(1.0), 255);
        assert_eq!(srgb8(f32::NAN), 0);
        assert_eq!(srgb8(0.5), 188); // 1.055·0.5^(1/2.4) − 0.055 = 0.7354
    }

    #[test]
    fn heat_scale_runs_blue_to_red() {
        assert_eq!(heat_colour(0.0), [0, 0, 255]);
        assert_eq!(heat_colour(1.0), [255, 0, 0]);
        assert_eq!(heat_position(4, 4, 1024), 0.0);
        assert_eq!(heat_position(1024, 4, 1024), 1.0);
        assert!((heat_position(64, 4, 1024) - 0.5).abs() < 1e-12);
    }
}
