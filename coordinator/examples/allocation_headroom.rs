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
//! excluded: what the default can reach at best) and with each pixel's own
//! error (any per-pixel score). `--rate` is the error's convergence rate α
//! (relMSE ∝ n^−α; 1 for independent samples, measure it from two budgets:
//! α = log(relMSE₆₄ / relMSE₂₅₆) / log 4).

use std::path::PathBuf;

use anyhow::bail;
use clap::Parser;
use coordinator::output::read_exr;
use worker::sampler::allocation::{headroom, EPSILON};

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
    let (w, h) = (reference.width as usize, reference.height as usize);
    let mut errors = vec![0.0f64; w * h];
    for path in &renders {
        let path = path.display().to_string();
        let (image, _) = read_exr(&PathBuf::from(&path))?;
        if (image.width, image.height) != (reference.width, reference.height) {
            bail!("{path} is {}×{}, the reference {w}×{h}: render at the reference's size", image.width, image.height);
        }
        for (e, (a, r)) in errors.iter_mut().zip(image.rgb.iter().zip(&reference.rgb)) {
            *e += (0..3)
                .map(|c| {
                    let (a, r) = (a[c] as f64, r[c] as f64);
                    (a - r).powi(2) / (r * r + EPSILON)
                })
                .sum::<f64>()
                / renders.len() as f64;
        }
    }
    let mut smooth = vec![0.0f64; w * h];
    for y in 0..h {
        for x in 0..w {
            let (mut sum, mut n) = (0.0, 0.0);
            for qy in y.saturating_sub(1)..=(y + 1).min(h - 1) {
                for qx in x.saturating_sub(1)..=(x + 1).min(w - 1) {
                    sum += errors[qy * w + qx];
                    n += 1.0;
                }
            }
            smooth[y * w + x] = sum / n;
        }
    }
    let relmse = errors.iter().sum::<f64>() / (3 * w * h) as f64;
    println!(
        "{} renders at {spp} spp, uniform relMSE {relmse:.4e}; headroom (adaptive/uniform relMSE at equal spp, \
         exact errors, rate {rate}): pooled as the allocation pools {:.3}, per pixel {:.3}",
        renders.len(),
        headroom(&smooth, w, h, spp, true, rate),
        headroom(&smooth, w, h, spp, false, rate)
    );
    Ok(())
}
