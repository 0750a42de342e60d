//! Error of an image against a reference (DESIGN §8): relMSE with ε = 0.01,
//! RMSE, MAE, per-channel mean ratio (bias).

use std::path::Path;

use crate::assemble::Image;

/// ε in relMSE = mean over pixels and channels of (a − r)² / (r² + ε).
pub const RELMSE_EPSILON: f64 = 0.01;

#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Metrics {
    pub relmse: f64,
    pub rmse: f64,
    pub mae: f64,
    /// mean(a) / mean(r) per channel.
    pub mean_ratio: [f64; 3],
    /// Pixels that are exactly black in `a` where the reference's luminance exceeds 0.01.
    pub stuck_black: u64,
}

/// One channel's relMSE term, (a − r)² / (r² + ε).
#[inline]
pub fn relmse_term(a: f64, r: f64) -> f64 {
    let d = a - r;
    d * d / (r * r + RELMSE_EPSILON)
}

pub fn compare(a: &Image, r: &Image) -> Result<Metrics, String> {
    if (a.width, a.height) != (r.width, r.height) {
        return Err(format!("image sizes differ: {}x{} vs reference {}x{}", a.width, a.height, r.width, r.height));
    }
    let n = (a.rgb.len() * 3).max(1) as f64;
    let (mut rel, mut se, mut ae) = (0.0f64, 0.0f64, 0.0f64);
    let (mut sa, mut sr) = ([0.0f64; 3], [0.0f64; 3]);
    let mut stuck = 0u64;
    for (pa, pr) in a.rgb.iter().zip(&r.rgb) {
        for c in 0..3 {
            let (x, y) = (pa[c] as f64, pr[c] as f64);
            let d = x - y;
            rel += relmse_term(x, y);
            se += d * d;
            ae += d.abs();
            sa[c] += x;
            sr[c] += y;
        }
        let lum = 0.299 * pr[0] as f64 + 0.587 * pr[1] as f64 + 0.114 * pr[2] as f64;
        if pa.iter().all(|&v| v == 0.0) && lum > 0.01 {
            stuck += 1;
        }
    }
    let ratio = [0, 1, 2].map(|c| if sr[c] > 0.0 { sa[c] / sr[c] } else { f64::NAN });
    Ok(Metrics { relmse: rel / n, rmse: (se / n).sqrt(), mae: ae / n, mean_ratio: ratio, stuck_black: stuck })
}

/// `coordinator compare`: the metrics of EXR `a` against reference `b` as
/// one line; an error when relMSE exceeds `max_relmse` (or is NaN).
pub fn compare_files(a: &Path, b: &Path, max_relmse: Option<f64>) -> anyhow::Result<String> {
    let (a, _) = crate::output::read_exr(a)?;
    let (b, _) = crate::output::read_exr(b)?;
    let m = compare(&a, &b).map_err(anyhow::Error::msg)?;
    let line = format!(
        "relMSE {:.6e} (eps {RELMSE_EPSILON})  RMSE {:.6e}  MAE {:.6e}  mean A/B {:.5} {:.5} {:.5}  stuck-black {}",
        m.relmse, m.rmse, m.mae, m.mean_ratio[0], m.mean_ratio[1], m.mean_ratio[2], m.stuck_black
    );
    if let Some(max) = max_relmse {
        if !(m.relmse <= max) {
            worker::console::out(&line);
            anyhow::bail!("relMSE {:.6e} exceeds --max-relmse {max}", m.relmse);
        }
    }
    Ok(line)
}
