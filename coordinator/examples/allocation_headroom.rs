//! How much could any score gain on this scene? The headroom of the
//! adaptive allocation: the equal-spp relMSE ratio to uniform it would reach
//! if it knew every pixel's error exactly (`worker::sampler::allocation::headroom`).
//!
//!   coordinator render S.gltf --sampler uniform --spp 64 --seed 1 -o u1.exr   # … seeds 1–4
//!   cargo run --release -p coordinator --example allocation_headroom -- REF.exr 64 u1.exr u2.exr u3.exr u4.exr
//!
//! Each pixel's error is its relMSE term Σ_c (I − R)² / (R² + ε) averaged
//! over the renders, then over its 3×3 neighbourhood (four renders are too
//! few to know one pixel's error alone; the reference's own noise adds to
//! it, so a noisy reference flattens the field and understates the gain).
//! Printed: the headroom with the allocation's pooling (σ = 4 px, the pixel
//! excluded: what the default can reach at best) and with each pixel's own
//! error (any per-pixel score).

use std::path::PathBuf;

use anyhow::{bail, Context};
use coordinator::output::read_exr;
use worker::sampler::allocation::{headroom, EPSILON};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 3 {
        bail!("usage: allocation_headroom REFERENCE.exr SPP RENDER.exr [RENDER.exr …] (uniform renders at SPP)");
    }
    let spp: u32 = args[1].parse().with_context(|| format!("SPP must be a whole number, not {:?}", args[1]))?;
    let (reference, _) = read_exr(&PathBuf::from(&args[0]))?;
    let (w, h) = (reference.width as usize, reference.height as usize);
    let mut errors = vec![0.0f64; w * h];
    let renders = &args[2..];
    for path in renders {
        let (image, _) = read_exr(&PathBuf::from(path))?;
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
         exact errors): pooled as the allocation pools {:.3}, per pixel {:.3}",
        renders.len(),
        headroom(&smooth, w, h, spp, true),
        headroom(&smooth, w, h, spp, false)
    );
    Ok(())
}
