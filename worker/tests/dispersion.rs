//! `KHR_materials_dispersion` in whole renders: a smooth glass pane (a
//! volume) over a black floor, seen straight down under the unit sky,
//! shows only its reflection, F0 of each channel's own IOR — so the
//! spread of the IORs shows channel by channel — and dispersion keeps the
//! image's energy (each channel estimated from a third of the paths, ×3).

mod common;

use common::*;
use serde_json::{json, Value};
use worker::scene::CameraChoice;
use worker::testing::{GltfBuilder, TestMaterial};
use worker::{Rect, World};

fn pane(dispersion: Option<f64>) -> Value {
    let mut b = GltfBuilder::default();
    let glass = b.material(TestMaterial::pbr([1.0; 3], 0.0, 0.0));
    let black = b.material(TestMaterial::diffuse([0.0; 3]));
    b.quad(glass, [-50.0, 0.5, 50.0], [50.0, 0.5, 50.0], [50.0, 0.5, -50.0], [-50.0, 0.5, -50.0]);
    b.quad(black, [-50.0, 0.0, 50.0], [50.0, 0.0, 50.0], [50.0, 0.0, -50.0], [-50.0, 0.0, -50.0]);
    let s = std::f32::consts::FRAC_1_SQRT_2;
    b.camera([0.0, 1.0, 0.0], [-s, 0.0, 0.0, s], 0.02);
    let mut v = doc(&b);
    let m = &mut v["materials"][glass];
    m["extensions"]["KHR_materials_transmission"] = json!({"transmissionFactor": 1.0});
    m["extensions"]["KHR_materials_volume"] = json!({"thicknessFactor": 1.0});
    m["extensions"]["KHR_materials_specular"] = json!({"specularFactor": 1.0});
    let mut used = vec!["KHR_materials_transmission", "KHR_materials_volume"];
    if let Some(d) = dispersion {
        m["extensions"]["KHR_materials_dispersion"] = json!({"dispersion": d});
        used.push("KHR_materials_dispersion");
    }
    for e in used {
        v["extensionsUsed"].as_array_mut().unwrap().push(json!(e));
    }
    v
}

fn seen(v: &Value, spp: u32) -> [f64; 3] {
    let s = under_unit_sky(load(v, CameraChoice::First).unwrap());
    mean_rgb(&render(&World::new(s), &uniform(4, spp, 4), Rect { x0: 0, y0: 0, width: 4, height: 4 }))
}

fn f0(ior: f64) -> f64 {
    ((ior - 1.0) / (ior + 1.0)).powi(2)
}

/// Paths per render: 16 pixels × `SPP`.
const SPP: u32 = 8192;
const PATHS: f64 = 16.0 * SPP as f64;

/// Four standard deviations of the mean of a path's reflected radiance:
/// each path reflects (weight 1, or 3 for its one channel when dispersive)
/// with probability F (F/3), else sees the black floor.
fn four_sigma(f: f64, dispersive: bool) -> f64 {
    let var = if dispersive { 3.0 * f - f * f } else { f - f * f };
    4.0 * (var / PATHS).sqrt()
}

#[test]
fn each_channel_reflects_the_f0_of_its_own_ior() {
    let bare = seen(&pane(None), SPP);
    for c in bare {
        assert!((c - 0.04).abs() < four_sigma(0.04, false), "no dispersion: {bare:?}");
    }
    // dispersion 20: half spread (1.5 − 1)·0.025·20 = 0.25, IORs 1.25 / 1.5 / 1.75
    let d = seen(&pane(Some(20.0)), SPP);
    for (got, ior) in d.iter().zip([1.25, 1.5, 1.75]) {
        let want = f0(ior);
        assert!((got - want).abs() < four_sigma(want, true), "{d:?}: channel of IOR {ior} against F0 {want}");
    }
}

#[test]
fn dispersion_keeps_the_energy_and_a_thin_surface_does_not_disperse() {
    // dispersion 1 moves F0 by under 1 %: the means agree with the
    // undispersed ones within the channel choice's noise
    let (bare, d) = (seen(&pane(None), SPP), seen(&pane(Some(1.0)), SPP));
    for (a, b) in bare.iter().zip(d) {
        assert!((a - b).abs() < four_sigma(0.04, true) + four_sigma(0.04, false), "{bare:?} against {d:?}");
    }
    // without the volume the surface is thin: no dispersion, and a warning
    let mut v = pane(Some(20.0));
    v["materials"][0]["extensions"].as_object_mut().unwrap().remove("KHR_materials_volume");
    let s = load(&v, CameraChoice::First).unwrap();
    assert!(s.warnings.iter().any(|w| w.contains("dispersion without KHR_materials_volume")), "{:?}", s.warnings);
    let thin = seen(&v, 64);
    let reference = {
        v["materials"][0]["extensions"].as_object_mut().unwrap().remove("KHR_materials_dispersion");
        seen(&v, 64)
    };
    assert_eq!(thin, reference);
}

#[test]
fn a_broken_dispersion_is_named() {
    let mut v = pane(Some(1.0));
    v["materials"][0]["name"] = json!("prism");
    v["materials"][0]["extensions"]["KHR_materials_dispersion"] = json!({"dispersion": -2.0});
    let e = load(&v, CameraChoice::First).unwrap_err().to_string();
    assert!(e.contains("prism") && e.contains("dispersion") && e.contains("Abbe"), "{e}");
}
