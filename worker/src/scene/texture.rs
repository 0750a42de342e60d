//! Textures: decoded once per scene (8 bits per channel, as PNG and JPEG
//! store them) and shared read-only by every tile and thread. A lookup is
//! (texture, uv) → linear RGBA, with the glTF sampler's wrap modes and
//! filter, `KHR_texture_transform`, and sRGB decoding for colour textures.

use glam::{Vec2, Vec4};

/// How texture coordinates outside [0, 1) map back in (glTF sampler wrap).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wrap {
    Repeat,
    Clamp,
    Mirror,
}

impl Wrap {
    /// The texel index for integer coordinate `i` of an axis `n` texels long.
    #[inline]
    fn index(self, i: i64, n: u32) -> u32 {
        let n = n as i64;
        let j = match self {
            Wrap::Repeat => i.rem_euclid(n),
            Wrap::Clamp => i.clamp(0, n - 1),
            Wrap::Mirror => {
                let p = i.rem_euclid(2 * n);
                if p < n {
                    p
                } else {
                    2 * n - 1 - p
                }
            }
        };
        j as u32
    }
}

/// One decoded image with its sampler.
#[derive(Clone, Debug)]
pub struct Texture {
    pub width: u32,
    pub height: u32,
    /// Row-major RGBA8, row 0 at the top of the image (v = 0); shared by
    /// the textures that use the same image with different samplers.
    pub texels: std::sync::Arc<Vec<[u8; 4]>>,
    pub wrap_s: Wrap,
    pub wrap_t: Wrap,
    /// Nearest-texel lookups (the sampler's magFilter is NEAREST).
    pub nearest: bool,
}

/// How a material uses a texture: which one, which UV set, its transform.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TexRef {
    pub texture: u32,
    /// TEXCOORD_n set (0 or 1).
    pub tex_coord: u8,
    /// `KHR_texture_transform` as a 2×3 matrix (columns: x, y, offset).
    pub transform: Option<[Vec2; 3]>,
    /// normalTexture's `scale` (1 otherwise).
    pub scale: f32,
}

impl TexRef {
    pub fn new(texture: u32) -> Self {
        Self { texture, tex_coord: 0, transform: None, scale: 1.0 }
    }

    /// The coordinates to look up, after the texture transform.
    #[inline]
    pub fn uv(&self, uv: Vec2) -> Vec2 {
        match self.transform {
            None => uv,
            Some([x, y, o]) => x * uv.x + y * uv.y + o,
        }
    }
}

/// `KHR_texture_transform`'s matrix T · R · S (the specification's order).
pub fn transform_matrix(offset: [f32; 2], rotation: f32, scale: [f32; 2]) -> [Vec2; 3] {
    let (s, c) = (libm::sinf(rotation), libm::cosf(rotation));
    // columns of R·S, with R = [[c, s], [-s, c]] as the extension defines it
    let x = Vec2::new(c * scale[0], -s * scale[0]);
    let y = Vec2::new(s * scale[1], c * scale[1]);
    [x, y, Vec2::new(offset[0], offset[1])]
}

/// sRGB transfer function → linear, for each 8-bit value.
fn srgb_table() -> &'static [f32; 256] {
    static TABLE: std::sync::OnceLock<[f32; 256]> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        let mut t = [0.0f32; 256];
        for (i, v) in t.iter_mut().enumerate() {
            let c = i as f64 / 255.0;
            *v = if c <= 0.04045 { c / 12.92 } else { libm::pow((c + 0.055) / 1.055, 2.4) } as f32;
        }
        t
    })
}

impl Texture {
    #[inline]
    fn texel(&self, x: u32, y: u32, srgb: bool) -> Vec4 {
        let [r, g, b, a] = self.texels[(y as usize) * self.width as usize + x as usize];
        if srgb {
            let t = srgb_table();
            Vec4::new(t[r as usize], t[g as usize], t[b as usize], a as f32 / 255.0)
        } else {
            Vec4::new(r as f32, g as f32, b as f32, a as f32) / 255.0
        }
    }

    crate::trace::simd::out_of_line_in_the_loops_copy! {
        /// Linear RGBA at `uv` (glTF: v = 0 is the image's top row). Colour
        /// textures (`srgb`) are decoded before filtering, as GPUs do. In
        /// the path loop's copy: compiled for the baseline, its `floor`s
        /// were libm calls.
        pub fn sample(&self), sample_avx2 => sample_body(uv: Vec2, srgb: bool) -> Vec4
    }

    #[inline(always)]
    fn sample_body(&self, uv: Vec2, srgb: bool) -> Vec4 {
        if !uv.is_finite() {
            return self.texel(0, 0, srgb);
        }
        let (w, h) = (self.width, self.height);
        let x = uv.x as f64 * w as f64 - 0.5;
        let y = uv.y as f64 * h as f64 - 0.5;
        // far-away coordinates would lose all precision; clamp them into a
        // range where i64 and the wrap arithmetic stay exact
        let (x, y) = (x.clamp(-1e12, 1e12), y.clamp(-1e12, 1e12));
        if self.nearest {
            let (i, j) = ((x + 0.5).floor() as i64, (y + 0.5).floor() as i64);
            return self.texel(self.wrap_s.index(i, w), self.wrap_t.index(j, h), srgb);
        }
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = ((x - x0) as f32, (y - y0) as f32);
        let (i, j) = (x0 as i64, y0 as i64);
        let (i0, i1) = (self.wrap_s.index(i, w), self.wrap_s.index(i + 1, w));
        let (j0, j1) = (self.wrap_t.index(j, h), self.wrap_t.index(j + 1, h));
        let top = self.texel(i0, j0, srgb).lerp(self.texel(i1, j0, srgb), fx);
        let bottom = self.texel(i0, j1, srgb).lerp(self.texel(i1, j1, srgb), fx);
        top.lerp(bottom, fy)
    }

    /// The mean of every texel (linear), e.g. to weigh an emissive texture.
    pub fn mean(&self, srgb: bool) -> Vec4 {
        let n = (self.width as usize * self.height as usize).max(1);
        let mut sum = [0.0f64; 4];
        for y in 0..self.height {
            for x in 0..self.width {
                let t = self.texel(x, y, srgb);
                for (s, v) in sum.iter_mut().zip(t.to_array()) {
                    *s += v as f64;
                }
            }
        }
        Vec4::from_array(sum.map(|s| (s / n as f64) as f32))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tex(w: u32, h: u32, wrap: Wrap, nearest: bool) -> Texture {
        let texels = std::sync::Arc::new((0..w * h).map(|i| [(i * 10) as u8, 0, 0, 255]).collect());
        Texture { width: w, height: h, texels, wrap_s: wrap, wrap_t: wrap, nearest }
    }

    #[test]
    fn wrap_modes() {
        assert_eq!(Wrap::Repeat.index(-1, 4), 3);
        assert_eq!(Wrap::Repeat.index(5, 4), 1);
        assert_eq!(Wrap::Clamp.index(-3, 4), 0);
        assert_eq!(Wrap::Clamp.index(9, 4), 3);
        // mirrored repeat: 0 1 2 3 3 2 1 0 0 1 …
        let m: Vec<u32> = (-2..10).map(|i| Wrap::Mirror.index(i, 4)).collect();
        assert_eq!(m, vec![1, 0, 0, 1, 2, 3, 3, 2, 1, 0, 0, 1]);
    }

    #[test]
    fn bilinear_and_nearest_lookups() {
        // 2×1 texture: red 0 and 10/255
        let t = tex(2, 1, Wrap::Clamp, false);
        // texel centres
        assert!((t.sample(Vec2::new(0.25, 0.5), false).x - 0.0).abs() < 1e-6);
        assert!((t.sample(Vec2::new(0.75, 0.5), false).x - 10.0 / 255.0).abs() < 1e-6);
        // half-way between the centres
        assert!((t.sample(Vec2::new(0.5, 0.5), false).x - 5.0 / 255.0).abs() < 1e-6);
        let n = tex(2, 1, Wrap::Repeat, true);
        assert_eq!(n.sample(Vec2::new(0.49, 0.5), false).x, 0.0);
        assert_eq!(n.sample(Vec2::new(0.51, 0.5), false).x, 10.0 / 255.0);
        // repeat: u = 1.25 is u = 0.25
        assert_eq!(n.sample(Vec2::new(1.25, 0.5), false), n.sample(Vec2::new(0.25, 0.5), false));
        // NaN coordinates give a texel, never NaN
        assert!(t.sample(Vec2::new(f32::NAN, 0.0), false).is_finite());
    }

    #[test]
    fn srgb_decoding() {
        let t = srgb_table();
        assert_eq!(t[0], 0.0);
        assert_eq!(t[255], 1.0);
        // 188/255 in sRGB is ≈ 0.5029 linear
        assert!((t[188] - 0.5029).abs() < 1e-3, "{}", t[188]);
        // linear below the knee: 10/255/12.92
        assert!((t[10] - 10.0 / 255.0 / 12.92).abs() < 1e-7);
    }

    #[test]
    fn texture_transform_order() {
        // scale 2 then rotate 90° then offset (0.5, 0): (1, 0) → (0, -2) + offset
        let m = transform_matrix([0.5, 0.0], std::f32::consts::FRAC_PI_2, [2.0, 2.0]);
        let r = TexRef { transform: Some(m), ..TexRef::new(0) };
        let uv = r.uv(Vec2::new(1.0, 0.0));
        assert!((uv - Vec2::new(0.5, -2.0)).length() < 1e-5, "{uv}");
        // identity transform
        let id = TexRef { transform: Some(transform_matrix([0.0; 2], 0.0, [1.0; 2])), ..TexRef::new(0) };
        assert_eq!(id.uv(Vec2::new(0.3, 0.7)), Vec2::new(0.3, 0.7));
    }
}
