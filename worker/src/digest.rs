//! The one digest format used everywhere: scenes, jobs, images.

use sha2::Digest;

/// `"sha256:<hex>"` of some bytes.
pub fn digest(bytes: &[u8]) -> String {
    let mut h = Digester::default();
    h.update(bytes);
    h.finish()
}

/// The same digest fed in pieces (an image's, without a copy of the image).
#[derive(Default)]
pub struct Digester(sha2::Sha256);

impl Digester {
    pub fn update(&mut self, bytes: &[u8]) {
        self.0.update(bytes);
    }

    pub fn finish(self) -> String {
        let d = self.0.finalize();
        format!("sha256:{}", d.iter().map(|b| format!("{b:02x}")).collect::<String>())
    }
}
