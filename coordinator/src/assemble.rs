//! Places tile results into the image. Each pixel is written by exactly one
//! tile, so the image does not depend on the order tiles arrive in.

use worker::TileResult;

/// The assembled image: linear RGB and per-pixel sample counts.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    /// Row-major RGB, row 0 at the top.
    pub rgb: Vec<[f32; 3]>,
    pub samples: Vec<u32>,
}

impl Image {
    pub fn new(width: u32, height: u32) -> Self {
        let n = width as usize * height as usize;
        Self { width, height, rgb: vec![[0.0; 3]; n], samples: vec![0; n] }
    }

    /// Copies a tile's pixels in. The caller has validated the tile's shape.
    pub fn place(&mut self, tile: &TileResult) {
        let r = tile.rect;
        for py in 0..r.height {
            let src = py as usize * r.width as usize;
            let dst = (r.y0 + py) as usize * self.width as usize + r.x0 as usize;
            let n = r.width as usize;
            self.rgb[dst..dst + n].copy_from_slice(&tile.radiance[src..src + n]);
            self.samples[dst..dst + n].copy_from_slice(&tile.samples[src..src + n]);
        }
    }

    /// Σ samples, summed as integers (exact, order-independent).
    /// Paints a result into a preview: a tile's pixels, or a pilot's pixel
    /// means (every pixel for adaptive, a sparse subset for the trees).
    pub fn paint(&mut self, o: &worker::WorkOutput) {
        match o {
            worker::WorkOutput::Tile(t) => self.place(t),
            worker::WorkOutput::Pilot(p) => {
                for px in &p.pixels {
                    let i = px.y as usize * self.width as usize + px.x as usize;
                    if i < self.rgb.len() {
                        self.rgb[i] = px.colour.map(|c| c as f32);
                        self.samples[i] = px.count;
                    }
                }
            }
        }
    }

    pub fn total_samples(&self) -> u64 {
        self.samples.iter().map(|&s| s as u64).sum()
    }

    /// SHA-256 over the RGB bits and the counts, in image order: two
    /// renders are bit-identical exactly when their digests are equal.
    pub fn digest(&self) -> String {
        // a row at a time: at 8192² the whole image as bytes is another 1 GiB
        let w = (self.width as usize).max(1);
        let mut h = worker::digest::Digester::default();
        let mut row = Vec::with_capacity(w * 16);
        for (c, n) in self.rgb.chunks(w).zip(self.samples.chunks(w)) {
            row.clear();
            for (c, n) in c.iter().zip(n) {
                for v in c {
                    row.extend_from_slice(&v.to_bits().to_le_bytes());
                }
                row.extend_from_slice(&n.to_le_bytes());
            }
            h.update(&row);
        }
        h.finish()
    }

    pub fn mean_spp(&self) -> f64 {
        self.total_samples() as f64 / self.samples.len().max(1) as f64
    }
}
