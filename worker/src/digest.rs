//! The one digest format used everywhere: scenes, jobs, images.

use sha2::Digest;

/// "sha256:<hex>" of some bytes.
pub fn digest(bytes: &[u8]) -> String {
    let d = sha2::Sha256::digest(bytes);
    format!("sha256:{}", d.iter().map(|b| format!("{b:02x}")).collect::<String>())
}
