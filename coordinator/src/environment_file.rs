//! Reads `--environment FILE`: an equirectangular map in OpenEXR (R, G, B
//! channels, any pixel type) or Radiance HDR (.hdr), as linear RGB rows
//! from the top.

use anyhow::{bail, Context};

use crate::config::EnvironmentSpec;
use crate::scene_package::EnvironmentMap;

/// Largest accepted map side (a 16k map is 2 GiB of f32 RGB already).
pub const MAX_SIDE: u32 = 16_384;

pub fn read(spec: &EnvironmentSpec) -> anyhow::Result<EnvironmentMap> {
    let path = &spec.path;
    let ext = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    let (width, height, rgb) = match ext.as_str() {
        "exr" => {
            let (img, _) =
                crate::output::read_exr(path).with_context(|| format!("--environment {}", path.display()))?;
            (img.width, img.height, img.rgb)
        }
        "hdr" => {
            let file =
                std::fs::File::open(path).with_context(|| format!("cannot read --environment {}", path.display()))?;
            let decoder = image::codecs::hdr::HdrDecoder::new(std::io::BufReader::new(file))
                .with_context(|| format!("--environment {} is not a Radiance HDR file", path.display()))?;
            let img = image::DynamicImage::from_decoder(decoder)
                .with_context(|| format!("--environment {}: cannot decode", path.display()))?
                .into_rgb32f();
            let (w, h) = img.dimensions();
            (w, h, img.pixels().map(|p| p.0).collect())
        }
        _ => bail!("--environment {}: use an .exr or .hdr equirectangular map", path.display()),
    };
    if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
        bail!("--environment {} is {width}x{height}; sides must be 1…{MAX_SIDE}", path.display());
    }
    Ok(EnvironmentMap { width, height, rgb, strength: spec.strength, rotation_deg: spec.rotation_deg })
}
