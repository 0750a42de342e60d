//! Image → tiles, in a fixed row-major order. Tile ids index that order.

use worker::Rect;

/// Cuts a width × height image into tiles of at most `size` × `size`
/// (the last row and column are cut short; a tile larger than the image is
/// the whole image).
pub fn tiles(width: u32, height: u32, size: u32) -> Vec<Rect> {
    let size = size.max(1);
    let mut out = Vec::new();
    for y0 in (0..height).step_by(size as usize) {
        for x0 in (0..width).step_by(size as usize) {
            out.push(Rect { x0, y0, width: size.min(width - x0), height: size.min(height - y0) });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiles_cover_the_image_once() {
        for (w, h, s) in [(10, 7, 3), (1, 1, 32), (64, 64, 32), (5, 300, 16), (3, 3, 1000)] {
            let t = tiles(w, h, s);
            let mut covered = vec![0u8; (w * h) as usize];
            for r in &t {
                assert!(r.width >= 1 && r.height >= 1 && r.width <= s && r.height <= s);
                for y in r.y0..r.y0 + r.height {
                    for x in r.x0..r.x0 + r.width {
                        covered[(y * w + x) as usize] += 1;
                    }
                }
            }
            assert!(covered.iter().all(|&c| c == 1), "{w}x{h} by {s}");
        }
    }
}
