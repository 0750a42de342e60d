//! TLS end to end: a throwaway CA and server certificate made in the test,
//! a coordinator with an in-process worker plus two worker processes over
//! https, a bit-identical image; a worker that trusts another CA is refused
//! with a message that says why.

mod common;

use std::path::Path;
use std::time::Duration;

use common::*;

const ARGS: &[&str] = &[
    "--width",
    "40",
    "--height",
    "32",
    "--tile-size",
    "8",
    "--max-depth",
    "6",
    "--sampler",
    "uniform",
    "--spp",
    "256",
];

/// A CA and a certificate it signed for localhost and 127.0.0.1, as PEM files.
fn certificates(dir: &Path, tag: &str) -> (std::path::PathBuf, std::path::PathBuf, std::path::PathBuf) {
    let ca_key = rcgen::KeyPair::generate().unwrap();
    let mut ca_params = rcgen::CertificateParams::new(Vec::<String>::new()).unwrap();
    ca_params.is_ca = rcgen::IsCa::Ca(rcgen::BasicConstraints::Unconstrained);
    ca_params.distinguished_name.push(rcgen::DnType::CommonName, format!("entropy-tree test CA {tag}"));
    let ca = ca_params.self_signed(&ca_key).unwrap();
    let key = rcgen::KeyPair::generate().unwrap();
    let params = rcgen::CertificateParams::new(vec!["localhost".to_string(), "127.0.0.1".to_string()]).unwrap();
    let cert = params.signed_by(&key, &ca, &ca_key).unwrap();
    let paths =
        (dir.join(format!("{tag}-ca.pem")), dir.join(format!("{tag}-cert.pem")), dir.join(format!("{tag}-key.pem")));
    std::fs::write(&paths.0, ca.pem()).unwrap();
    std::fs::write(&paths.1, cert.pem()).unwrap();
    std::fs::write(&paths.2, key.serialize_pem()).unwrap();
    paths
}

#[test]
fn tls_end_to_end_with_in_process_and_remote_workers() {
    let dir = temp_dir("tls");
    let scene = scene("cornell-box.gltf");
    let reference = embedded_image(&dir, "ref", &scene, ARGS);
    let (ca, cert, key) = certificates(&dir, "good");
    let (other_ca, _, _) = certificates(&dir, "other");
    let out = dir.join("tls.exr");
    let mut args = ARGS.to_vec();
    let (cert_s, key_s, ca_s) = (cert.to_str().unwrap(), key.to_str().unwrap(), ca.to_str().unwrap());
    args.extend(["--tls-cert", cert_s, "--tls-key", key_s, "--tls-ca", ca_s, "--local-workers", "1"]);
    let report = dir.join("r.json");
    args.extend(["--lease-timeout", "2", "--threads", "1", "--report", report.to_str().unwrap()]);
    let (mut c, url) = served_coordinator(&scene, &out, &args);
    assert!(url.starts_with("https://127.0.0.1:"), "{url}");
    // the remote workers start at once: the in-process worker renders from
    // the first moment, and a tiny image can be done before a worker that
    // started later has joined (seen once in a full `cargo test` run)
    let mut a = worker(&url, &["--tls-ca", ca_s, "--threads", "1"]);
    let mut b = worker(&url, &["--tls-ca", ca_s, "--threads", "1"]);
    // a worker that trusts another CA is refused at once, saying why
    let mut wrong = worker(&url, &["--tls-ca", other_ca.to_str().unwrap()]);
    let st = wrong.wait(Duration::from_secs(30));
    assert!(!st.success());
    assert!(
        wrong.log().contains("certificate was not accepted") && wrong.log().contains("--tls-ca"),
        "{}",
        wrong.log()
    );
    assert!(c.wait(LIMIT).success(), "{}", c.log());
    assert!(a.wait(Duration::from_secs(30)).success(), "{}", a.log());
    assert!(b.wait(Duration::from_secs(30)).success(), "{}", b.log());
    assert!(image(&out) == reference, "the TLS render differs from the plain one");
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let remote = r["workers"].as_array().unwrap().iter().filter(|w| w["name"].as_str().unwrap().starts_with("worker-"));
    assert!(
        remote.map(|w| w["accepted"].as_u64().unwrap()).sum::<u64>() > 0,
        "no tile came over TLS from a worker process: {r}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
