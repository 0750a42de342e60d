//! An equirectangular environment map: radiance from every direction that
//! leaves the scene, importance-sampled by a piecewise-constant 2-D
//! distribution (rows by their total, then a column within the row), each
//! texel weighted by its solid angle and sampled uniformly in solid angle
//! inside it, so that the density is exact.
//!
//! Orientation (DESIGN §5, as Blender maps it after its glTF import): in
//! glTF axes u = 0.5 + atan2(z, x)/2π, v = acos(y)/π from the top row, so
//! the image's centre column faces +X; `rotation` turns the map about +Y
//! (what faced +X then faces cos r·X − sin r·Z). Lookups are nearest-texel,
//! so the radiance is exactly the piecewise-constant function sampled.

use std::path::Path;

use glam::{Vec3A, Vec4};

use super::SceneError;

#[derive(Clone, Debug)]
pub struct Environment {
    pub width: u32,
    pub height: u32,
    /// Row-major linear RGB × strength, row 0 at the top (+Y); in `w` the
    /// solid-angle density with which [`Environment::sample`] picks a
    /// direction in the texel (0 for a black map): a lookup reads both from
    /// one cache line.
    pub texels: Vec<Vec4>,
    /// Radians about +Y.
    pub rotation: f32,
    /// Per row: cumulative column weights (normalised, last = 1).
    conditional: Vec<Cdf>,
    /// Cumulative row weights (normalised, last = 1).
    marginal: Cdf,
    /// Σ weights (0: black map, nothing to sample).
    total: f64,
    /// (sin, cos) of `rotation`, once: every lookup turns the direction.
    turn: (f32, f32),
    /// cos(π·y / height) for y = 0..=height: the rows' bounds in cos θ.
    row_cos: Vec<f64>,
}

/// A cumulative distribution with a guide table (Chen and Asau's index
/// table): `guide[j]` is the first entry above j/n, so the entry above `u`
/// is found a step or two from `guide[⌊u·n⌋]`, where a binary search over
/// a map's 2,048-entry rows took eleven dependent loads, most of them
/// cache misses (36 % of a render under a 2048×1024 sky).
#[derive(Clone, Debug)]
struct Cdf {
    values: Vec<f32>,
    guide: Vec<u32>,
}

impl Cdf {
    fn new(values: Vec<f32>) -> Self {
        let n = values.len();
        let mut guide = Vec::with_capacity(n);
        let mut i = 0;
        for j in 0..n {
            let t = j as f32 / n as f32;
            while i < n && values[i] <= t {
                i += 1;
            }
            guide.push(i as u32);
        }
        Self { values, guide }
    }

    /// The first index whose value exceeds `u` (`values.len()` if none):
    /// `partition_point(|&c| c <= u)` exactly, whatever the guide's rounding,
    /// since it steps back as well as forward.
    #[inline]
    fn find(&self, u: f32) -> usize {
        let n = self.values.len();
        if n == 0 || !(u >= 0.0) {
            return self.values.partition_point(|&c| c <= u);
        }
        let j = ((u * n as f32) as usize).min(n - 1);
        let mut i = self.guide[j] as usize;
        while i > 0 && self.values[i - 1] > u {
            i -= 1;
        }
        while i < n && self.values[i] <= u {
            i += 1;
        }
        i
    }

    /// The value before entry `i` (0 before the first).
    #[inline]
    fn below(&self, i: usize) -> f32 {
        if i == 0 {
            0.0
        } else {
            self.values[i - 1]
        }
    }
}

/// Cumulative sums of `w`, normalised to end at 1 (all zero: uniform).
fn cdf(w: &[f64]) -> Cdf {
    let total: f64 = w.iter().sum();
    let mut acc = 0.0;
    let mut out: Vec<f32> = w
        .iter()
        .map(|x| {
            acc += if total > 0.0 { *x } else { 1.0 };
            let denom = if total > 0.0 { total } else { w.len() as f64 };
            (acc / denom) as f32
        })
        .collect();
    if let Some(l) = out.last_mut() {
        *l = 1.0;
    }
    Cdf::new(out)
}

impl Environment {
    /// `rgb` row-major (row 0 = top); non-finite or negative texels are 0.
    pub fn new(width: u32, height: u32, rgb: Vec<[f32; 3]>, strength: f32, rotation_deg: f32) -> Result<Self, String> {
        if width == 0 || height == 0 || rgb.len() != width as usize * height as usize {
            return Err(format!("environment map {width}x{height} has {} texels", rgb.len()));
        }
        if !(strength.is_finite() && strength >= 0.0) {
            return Err(format!("--environment-strength {strength} must be a finite number ≥ 0"));
        }
        if !rotation_deg.is_finite() {
            return Err(format!("--environment-rotation {rotation_deg} must be a finite number of degrees"));
        }
        let clean = |c: f32| if c.is_finite() && c > 0.0 { c * strength } else { 0.0 };
        let mut texels: Vec<Vec4> = rgb.iter().map(|c| Vec4::new(clean(c[0]), clean(c[1]), clean(c[2]), 0.0)).collect();
        drop(rgb);
        let (w, h) = (width as usize, height as usize);
        // a texel's weight: its luminance × its solid angle (recomputed
        // below rather than kept: 8 B a texel of a 4k map is 64 MB)
        let weight = |t: &Vec4, solid: f64| (t.x + t.y + t.z) as f64 * solid;
        let mut rows = Vec::with_capacity(h);
        let mut conditional = Vec::with_capacity(h);
        let mut row = Vec::with_capacity(w);
        for (y, texels) in texels.chunks(w).enumerate() {
            let solid = Self::row_solid_angle(y, h, w);
            row.clear();
            row.extend(texels.iter().map(|t| weight(t, solid)));
            rows.push(row.iter().sum::<f64>());
            conditional.push(cdf(&row));
        }
        let total: f64 = rows.iter().sum();
        if total > 0.0 {
            for (y, texels) in texels.chunks_mut(w).enumerate() {
                let solid = Self::row_solid_angle(y, h, w);
                let solid32 = solid as f32;
                for t in texels {
                    t.w = if solid32 > 0.0 { (weight(t, solid) / total) as f32 / solid32 } else { 0.0 };
                }
            }
        }
        let rotation = rotation_deg.to_radians();
        let row_cos = (0..=h).map(|y| (std::f64::consts::PI * y as f64 / h as f64).cos()).collect();
        Ok(Self {
            width,
            height,
            texels,
            rotation,
            conditional,
            marginal: cdf(&rows),
            total,
            turn: (libm::sinf(rotation), libm::cosf(rotation)),
            row_cos,
        })
    }

    pub fn is_black(&self) -> bool {
        !(self.total > 0.0)
    }

    /// Total weight, proportional to the power the map sends into a scene.
    pub fn mean_radiance(&self) -> f32 {
        let n = self.texels.len().max(1) as f32;
        self.texels.iter().map(|t| t.x + t.y + t.z).sum::<f32>() / (3.0 * n)
    }

    /// Solid angle of one texel of row `y` (of `h` rows, `w` columns).
    fn row_solid_angle(y: usize, h: usize, w: usize) -> f64 {
        let (t0, t1) = (std::f64::consts::PI * y as f64 / h as f64, std::f64::consts::PI * (y + 1) as f64 / h as f64);
        (t0.cos() - t1.cos()) * 2.0 * std::f64::consts::PI / w as f64
    }

    fn to_map(&self, d: Vec3A) -> Vec3A {
        let (s, c) = self.turn;
        Vec3A::new(d.x * c - d.z * s, d.y, d.x * s + d.z * c)
    }

    fn to_world(&self, m: Vec3A) -> Vec3A {
        let (s, c) = self.turn;
        Vec3A::new(m.x * c + m.z * s, m.y, -m.x * s + m.z * c)
    }

    /// Texel (column, row) a world direction falls in.
    fn texel_of(&self, d: Vec3A) -> (usize, usize) {
        let m = self.to_map(d);
        let u = 0.5 + libm::atan2f(m.z, m.x) / (2.0 * std::f32::consts::PI);
        let v = libm::acosf(m.y.clamp(-1.0, 1.0)) / std::f32::consts::PI;
        let x = ((u * self.width as f32) as usize).min(self.width as usize - 1);
        let y = ((v * self.height as f32) as usize).min(self.height as usize - 1);
        (x, y)
    }

    /// Radiance arriving from direction `d` (unit, pointing away from the scene).
    pub fn radiance(&self, d: Vec3A) -> Vec3A {
        self.radiance_and_pdf(d).0
    }

    /// Solid-angle density of [`Environment::sample`] for direction `d`.
    pub fn pdf(&self, d: Vec3A) -> f32 {
        self.radiance_and_pdf(d).1
    }

    /// [`Environment::radiance`] and [`Environment::pdf`] from one texel
    /// lookup (its atan2 and acos are most of what a lookup costs).
    pub fn radiance_and_pdf(&self, d: Vec3A) -> (Vec3A, f32) {
        let (x, y) = self.texel_of(d);
        let t = self.texels[y * self.width as usize + x];
        (Vec3A::from_vec4(t), t.w)
    }

    /// A direction by importance: (direction, radiance, solid-angle pdf).
    pub fn sample(&self, u: f32, v: f32) -> Option<(Vec3A, Vec3A, f32)> {
        if self.is_black() {
            return None;
        }
        let row = self.marginal.find(u).min(self.height as usize - 1);
        let lo = self.marginal.below(row);
        let span = (self.marginal.values[row] - lo).max(f32::MIN_POSITIVE);
        // reuse u's position inside the chosen row for the row's height
        let fy = ((u - lo) / span).clamp(0.0, 0.999_999);
        let cond = &self.conditional[row];
        let col = cond.find(v).min(self.width as usize - 1);
        let clo = cond.below(col);
        let fx = ((v - clo) / (cond.values[col] - clo).max(f32::MIN_POSITIVE)).clamp(0.0, 0.999_999);
        let uu = (col as f32 + fx) / self.width as f32;
        // cos θ uniform inside the row: uniform in solid angle over the texel
        let (c0, c1) = (self.row_cos[row], self.row_cos[row + 1]);
        let cos_t = (c0 - fy as f64 * (c0 - c1)) as f32;
        let phi = 2.0 * std::f32::consts::PI * (uu - 0.5);
        let st = (1.0 - cos_t * cos_t).max(0.0).sqrt();
        let m = Vec3A::new(st * libm::cosf(phi), cos_t, st * libm::sinf(phi));
        let d = self.to_world(m).normalize();
        // the sampled texel's density and radiance, not a lookup of `d`:
        // the same texel but for rounding at its border (where the lookup
        // could land in the neighbour), without the lookup's atan2 and acos
        let t = self.texels[row * self.width as usize + col];
        if !(t.w > 0.0) {
            return None;
        }
        Some((d, Vec3A::from_vec4(t), t.w))
    }
}

/// The root `extras.entropyTree.environment` a coordinator's scene package
/// carries: `{ "bufferView", "width", "height", "strength", "rotation" }`,
/// the view holding row-major little-endian f32 RGB.
pub const ENVIRONMENT_EXTRA: &str = "entropyTree";

pub fn from_document(
    doc: &gltf::Document,
    buffers: &[gltf::buffer::Data],
    path: &Path,
) -> Result<Option<Environment>, SceneError> {
    let bad = |problem: String| SceneError::Invalid {
        path: path.to_path_buf(),
        element: format!("extras.{ENVIRONMENT_EXTRA}.environment"),
        problem,
    };
    let Some(raw) = doc.as_json().extras.as_ref() else { return Ok(None) };
    let Ok(v) = serde_json::from_str::<serde_json::Value>(raw.get()) else { return Ok(None) };
    let Some(e) = v.get(ENVIRONMENT_EXTRA).and_then(|x| x.get("environment")) else { return Ok(None) };
    let num = |k: &str| e.get(k).and_then(|x| x.as_f64()).ok_or_else(|| bad(format!("{k} is missing")));
    let (w, h) = (num("width")? as u32, num("height")? as u32);
    let view = doc.views().nth(num("bufferView")? as usize).ok_or_else(|| bad("bufferView does not exist".into()))?;
    let data = buffers
        .get(view.buffer().index())
        .and_then(|b| b.0.get(view.offset()..view.offset() + view.length()))
        .ok_or_else(|| bad("bufferView lies outside its buffer".into()))?;
    if data.len() != w as usize * h as usize * 12 {
        return Err(bad(format!("{} bytes for a {w}x{h} RGB float map", data.len())));
    }
    let f = |i: usize| f32::from_le_bytes([data[i], data[i + 1], data[i + 2], data[i + 3]]);
    let rgb = (0..w as usize * h as usize).map(|i| [f(12 * i), f(12 * i + 4), f(12 * i + 8)]).collect();
    Environment::new(w, h, rgb, num("strength")? as f32, num("rotation")? as f32).map(Some).map_err(bad)
}

#[cfg(test)]
mod tests {
    use super::*;

    proptest::proptest! {
        /// The guided search is the binary search, on any weights (runs of
        /// zero weight, single hot entries) and any u, edges included.
        #[test]
        fn the_guide_finds_what_a_binary_search_finds(
            w in proptest::collection::vec(
                proptest::prop_oneof![proptest::strategy::Just(0.0f64), 0.0f64..1.0, proptest::strategy::Just(1e6)],
                1..300,
            ),
            us in proptest::collection::vec(0.0f32..1.0, 1..50),
        ) {
            let c = cdf(&w);
            let edges = [0.0f32, f32::MIN_POSITIVE, 0.5, 1.0 - f32::EPSILON, 1.0, 2.0, -1.0, f32::NAN];
            let cuts: Vec<f32> = c.values.iter().flat_map(|&v| [v, f32::from_bits(v.to_bits().saturating_sub(1))]).collect();
            for &u in us.iter().chain(&edges).chain(&cuts) {
                proptest::prop_assert_eq!(c.find(u), c.values.partition_point(|&x| x <= u), "u = {}", u);
            }
        }
    }
    use crate::rng::SampleRng;

    #[test]
    fn orientation_matches_the_convention() {
        // R = u, G = 1 − v at texel centres
        let (w, h) = (64u32, 32u32);
        let rgb = (0..h)
            .flat_map(|y| (0..w).map(move |x| [(x as f32 + 0.5) / w as f32, 1.0 - (y as f32 + 0.5) / h as f32, 0.0]))
            .collect();
        let env = Environment::new(w, h, rgb, 1.0, 0.0).unwrap();
        let r = |d: Vec3A| env.radiance(d.normalize());
        assert!((r(Vec3A::X).x - 0.5).abs() < 0.02, "+X faces the centre column");
        assert!((r(Vec3A::NEG_Z).x - 0.25).abs() < 0.02, "−Z the first quarter");
        assert!((r(Vec3A::Z).x - 0.75).abs() < 0.02, "+Z the third quarter");
        assert!((r(Vec3A::new(1.0, 1.0, 0.0)).y - 0.75).abs() < 0.02, "45° up");
        // rotation 90°: what faced +X now faces −Z
        let rot =
            Environment::new(w, h, env.texels.iter().map(|t| t.truncate().to_array()).collect(), 2.0, 90.0).unwrap();
        let c = rot.radiance(Vec3A::NEG_Z);
        assert!((c.x - 1.0).abs() < 0.04, "{c}");
    }

    #[test]
    fn pdf_integrates_to_one_and_matches_samples() {
        // one hot texel (a sun) on a dim map: sampling must still be exact
        let (w, h) = (32u32, 16u32);
        let mut rgb = vec![[0.01f32; 3]; (w * h) as usize];
        rgb[(5 * w + 20) as usize] = [1e4; 3];
        let env = Environment::new(w, h, rgb, 1.0, 30.0).unwrap();
        let mut rng = SampleRng::from_hash(1);
        // E[L / pdf] over samples = ∫ L dω; compare with the direct sum
        let n = 200_000;
        let mut est = Vec3A::ZERO;
        for _ in 0..n {
            let (d, l, pdf) = env.sample(rng.next_f32(), rng.next_f32()).unwrap();
            assert!((env.pdf(d) - pdf).abs() <= 1e-3 * pdf);
            est += l / pdf;
        }
        est /= n as f32;
        let mut exact = 0.0f64;
        for y in 0..h {
            let (t0, t1) =
                (std::f64::consts::PI * y as f64 / h as f64, std::f64::consts::PI * (y + 1) as f64 / h as f64);
            let solid = (t0.cos() - t1.cos()) * 2.0 * std::f64::consts::PI / w as f64;
            for x in 0..w {
                exact += env.texels[(y * w + x) as usize].x as f64 * solid;
            }
        }
        assert!(((est.x as f64) - exact).abs() < 0.02 * exact, "{} vs {exact}", est.x);
    }

    #[test]
    fn black_map_samples_nothing() {
        let env = Environment::new(4, 2, vec![[0.0; 3]; 8], 1.0, 0.0).unwrap();
        assert!(env.is_black() && env.sample(0.5, 0.5).is_none() && env.pdf(Vec3A::Y) == 0.0);
        assert!(Environment::new(4, 2, vec![[0.0; 3]; 7], 1.0, 0.0).is_err());
        assert!(Environment::new(1, 1, vec![[f32::NAN; 3]], 1.0, 0.0).unwrap().is_black());
    }
}
