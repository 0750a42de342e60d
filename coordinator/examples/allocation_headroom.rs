//! How much could any score gain on this scene? The headroom of the
//! adaptive allocation: the equal-spp relMSE ratio to uniform it would reach
//! if it knew every pixel's error exactly (`worker::sampler::allocation::headroom`).
//!
//!   coordinator render S.gltf --sampler uniform --spp 64 --seed 1 -o u1.exr   # … seeds 1–4
//!   cargo run --release -p coordinator --example allocation_headroom -- REF.exr 64 u1.exr u2.exr u3.exr u4.exr [--rate 1.06]
//!
//! Each pixel's error is its relMSE term Σ_c (I − R)² / (R² + ε) averaged
//! over the renders, then over its 3×3 neighbourhood (four renders are too
//! few to know one pixel's error alone; the reference's own noise adds to
//! it, so a noisy reference flattens the field and understates the gain).
//! Printed: the headroom with the allocation's pooling (σ = 4 px, the pixel
//! excluded: what the default can reach at best), in-sample (counts from
//! the same errors they are judged on: flattering where a few seeds do not
//! pin a pixel's error down, as with fireflies) and cross-validated
//! (counts from half the renders, judged on the other half: noisy counts,
//! so an understatement); and in-sample with each pixel's own error (any
//! per-pixel score). `--rate` is the error's convergence rate α
//! (relMSE ∝ n^−α; 1 for independent samples, measure it from two budgets:
//! α = log(relMSE₆₄ / relMSE₂₅₆) / log 4).

use std::path::PathBuf;

use anyhow::bail;
use clap::Parser;
use coordinator::metrics::relmse_term;
use coordinator::output::read_exr;
use worker::sampler::allocation::headroom;

#[derive(Parser)]
struct Args {
    /// The reference image.
    reference: PathBuf,
    /// The renders' paths per pixel (the budget whose headroom is asked).
    spp: u32,
    /// Uniform renders at SPP of the same scene, different seeds.
    #[arg(required = true)]
    renders: Vec<PathBuf>,
    /// α of the error model relMSE ∝ n^−α.
    #[arg(long, default_value_t = 1.0)]
    rate: f64,
}

fn main() -> anyhow::Result<()> {
    let Args { reference, spp, renders, rate } = Args::parse();
    if !(rate.is_finite() && rate > 0.0) || spp == 0 {
        bail!("--rate must be a positive number and SPP at least 1");
    }
    let (reference, _) = read_exr(&reference)?;
    let size = (reference.width as usize, reference.height as usize);
    let mut fields = Vec::new();
    for path in &renders {
        let (image, _) = read_exr(path)?;
        if (image.width, image.height) != (reference.width, reference.height) {
            bail!(
                "{} is {}×{}, the reference {}×{}: render at the reference's size",
                path.display(),
                image.width,
                image.height,
                size.0,
                size.1
            );
        }
        fields.push(relmse_terms(&image.rgb, &reference.rgb));
    }
    let all = smoothed_mean(&fields, size);
    let relmse = all.iter().sum::<f64>() / (3 * size.0 * size.1) as f64;
    let cross = if fields.len() >= 2 {
        let (a, b) = fields.split_at(fields.len() / 2);
        let (a, b) = (smoothed_mean(a, size), smoothed_mean(b, size));
        let ab = headroom(&a, &b, size, spp, true, rate) + headroom(&b, &a, size, spp, true, rate);
        format!("{:.3}", ab / 2.0)
    } else {
        "- (needs two renders)".into()
    };
    println!(
        "{} renders at {spp} spp, uniform relMSE {relmse:.4e}, rate {rate}; headroom (adaptive/uniform relMSE at \
         equal spp) pooled as the allocation pools: in-sample {:.3}, cross-validated {cross}; per pixel, \
         in-sample {:.3}",
        renders.len(),
        headroom(&all, &all, size, spp, true, rate),
        headroom(&all, &all, size, spp, false, rate)
    );
    Ok(())
}

/// Σ_c (I − R)² / (R² + ε) per pixel: `compare`'s relMSE before its mean.
fn relmse_terms(image: &[[f32; 3]], reference: &[[f32; 3]]) -> Vec<f64> {
    image.iter().zip(reference).map(|(a, r)| (0..3).map(|c| relmse_term(a[c] as f64, r[c] as f64)).sum()).collect()
}

/// The renders' mean error field, then its 3×3 mean (clipped at the borders).
fn smoothed_mean(fields: &[Vec<f64>], (w, h): (usize, usize)) -> Vec<f64> {
    let n = fields.len().max(1) as f64;
    let mean: Vec<f64> = (0..w * h).map(|p| fields.iter().map(|f| f[p]).sum::<f64>() / n).collect();
    let mut smooth = vec![0.0f64; w * h];
    for y in 0..h {
        for x in 0..w {
            let (mut sum, mut count) = (0.0, 0.0);
            for qy in y.saturating_sub(1)..=(y + 1).min(h - 1) {
                for qx in x.saturating_sub(1)..=(x + 1).min(w - 1) {
                    sum += mean[qy * w + qx];
                    count += 1.0;
                }
            }
            smooth[y * w + x] = sum / count;
        }
    }
    smooth
}
