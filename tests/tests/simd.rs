//! The path loop has two compiled copies, the portable one (SSE2) and one
//! for AVX2, chosen at run time (`ENTROPY_TREE_SIMD=sse2` forces the
//! portable one). Both must give the same bits — every function the loop
//! calls out of line included — in one process and on a farm whose
//! machines differ.

mod common;

use std::process::Command;
use std::time::Duration;

use common::*;

const SMALL: &[&str] = &["--width", "32", "--height", "24", "--tile-size", "8", "--max-depth", "6"];

fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// A direct render with the portable copy forced.
fn portable_image(dir: &std::path::Path, tag: &str, scene: &std::path::Path, args: &[&str]) -> (Vec<u32>, Vec<u32>) {
    let out = dir.join(format!("{tag}-sse2.exr"));
    let mut c = Command::new(&bins().0);
    c.arg("render").arg(scene).arg("-o").arg(&out).args(args).args(["--direct", "-q"]);
    c.env("RUST_LOG", "warn").env("ENTROPY_TREE_SIMD", "sse2");
    let mut p = Proc::spawn("coordinator", c);
    assert!(p.wait(LIMIT).success(), "{}", p.log());
    image(&out)
}

#[test]
fn the_portable_and_avx2_path_loops_render_the_same_images() {
    if !has_avx2() {
        eprintln!("no AVX2 on this CPU: both runs would take the portable copy");
        return;
    }
    let dir = temp_dir("simd");
    let sky = scene("sky.hdr");
    let sky = sky.to_str().unwrap();
    // glossy lobes under an environment (scatter_pbr, the map's sampling),
    // alpha cut-outs and kept instances (the walks that let rays through),
    // refraction, textures, clear coats (their own normal under a normal
    // map), sheens (their albedo table is built inside whichever copy
    // runs), anisotropic GGX, thin films, dispersion's channel choice
    for (name, extra) in [
        ("materials.gltf", &["--environment", sky][..]),
        ("coated.gltf", &["--environment", sky][..]),
        ("sheen.gltf", &["--environment", sky][..]),
        ("brushed.gltf", &["--environment", sky][..]),
        ("iridescent.gltf", &["--environment", sky][..]),
        ("dispersion.gltf", &["--environment", sky][..]),
        ("features.gltf", &["--instances", "keep"][..]),
        ("glass.gltf", &[][..]),
        ("textured.gltf", &[][..]),
    ] {
        let args: Vec<&str> =
            SMALL.iter().chain(extra).chain(&["--sampler", "uniform", "--spp", "4"]).copied().collect();
        let portable = portable_image(&dir, name, &scene(name), &args);
        let out = dir.join(format!("{name}-avx2.exr"));
        let mut dargs = args.clone();
        dargs.push("--direct");
        let mut d = coordinator(&scene(name), &out, &dargs);
        assert!(d.wait(LIMIT).success(), "{}", d.log());
        assert!(image(&out) == portable, "{name}: the AVX2 path loop's image differs from the portable one's");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_farm_of_portable_and_avx2_workers_renders_the_embedded_image() {
    let dir = temp_dir("simd-farm");
    let scene = scene("features.gltf");
    let args: Vec<&str> = SMALL.iter().chain(&["--sampler", "adaptive", "--spp", "16"]).copied().collect();
    let reference = embedded_image(&dir, "features", &scene, &args);
    let out = dir.join("features-farm.exr");
    let mut cargs = args.clone();
    cargs.extend(["--local-workers", "0"]);
    let (mut c, url) = served_coordinator(&scene, &out, &cargs);
    let mut portable = Command::new(&bins().1);
    portable.arg("--coordinator").arg(&url).args(["--threads", "1", "--give-up-after", "20"]);
    portable.env("RUST_LOG", "warn").env("ENTROPY_TREE_SIMD", "sse2").env_remove("ENTROPY_TREE_TOKEN");
    let mut ws = vec![Proc::spawn("worker (sse2)", portable), worker(&url, &["--threads", "1"])];
    assert!(c.wait(LIMIT).success(), "coordinator failed:\n{}", c.log());
    for w in &mut ws {
        assert!(w.wait(Duration::from_secs(30)).success(), "{} failed:\n{}", w.name, w.log());
    }
    assert!(image(&out) == reference, "a mixed farm's image differs from the embedded render");
    let _ = std::fs::remove_dir_all(&dir);
}
