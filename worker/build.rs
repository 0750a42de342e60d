//! The build identity: a digest of the renderer's sources, so that a
//! coordinator can refuse workers built from other code (bit-identical
//! images need the same code, not only the same version number).

use std::path::{Path, PathBuf};

fn files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut all = Vec::new();
    for d in ["src", "../proto/proto"] {
        files(&root.join(d), &mut all);
        println!("cargo:rerun-if-changed={d}");
    }
    all.push(root.join("../proto/proto/render.proto"));
    all.sort();
    // FNV-1a over (relative path, contents): no dependency, stable everywhere
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for p in &all {
        let rel = p.strip_prefix(root).unwrap_or(p).to_string_lossy().replace('\\', "/");
        for b in rel.bytes().chain(std::fs::read(p).unwrap_or_default()) {
            h ^= b as u64;
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    }
    println!("cargo:rustc-env=WORKER_BUILD_ID={h:016x}");
}
