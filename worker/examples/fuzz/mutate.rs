//! Mutations: byte-level (bit flips, interesting values, insertions,
//! deletions, duplicated and spliced ranges) and, for glTF, structure-aware
//! edits of the JSON (numbers set to extremes, elements dropped or repeated,
//! keys removed, indices pointed elsewhere).

use serde_json::Value;

use crate::targets::Target;

/// SplitMix64: a small deterministic generator (`--seed`).
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(seed ^ 0x9e37_79b9_7f4a_7c15)
    }
    pub fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        worker::rng::mix64(self.0)
    }
    /// Uniform in 0..n (n ≥ 1).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

const INTERESTING: &[f64] =
    &[0.0, -0.0, 1.0, -1.0, 0.5, 2.0, 255.0, 65_536.0, 4_294_967_295.0, 1e30, -1e30, 3.4e38, 1e-30, 1e300, 7.0];

pub fn mutate(parent: &[u8], other: &[u8], target: Target, rng: &mut Rng) -> Vec<u8> {
    let mut out = parent.to_vec();
    let rounds = 1 + rng.below(4);
    for _ in 0..rounds {
        if target == Target::Gltf && rng.below(3) == 0 {
            if let Some(j) = json_mutation(&out, rng) {
                out = j;
                continue;
            }
        }
        byte_mutation(&mut out, other, rng);
    }
    out.truncate(1 << 22);
    out
}

fn byte_mutation(b: &mut Vec<u8>, other: &[u8], rng: &mut Rng) {
    if b.is_empty() {
        b.push(rng.next() as u8);
        return;
    }
    let i = rng.below(b.len());
    match rng.below(8) {
        0 => b[i] ^= 1 << rng.below(8),
        1 => b[i] = [0u8, 0xff, 0x7f, 0x80, b'0', b'9', b'-', b'"'][rng.below(8)],
        2 => {
            let n = 1 + rng.below(8);
            for _ in 0..n {
                b.insert(i, rng.next() as u8);
            }
        }
        3 => {
            let end = (i + 1 + rng.below(64)).min(b.len());
            b.drain(i..end);
        }
        4 => {
            // duplicate a range
            let end = (i + 1 + rng.below(256)).min(b.len());
            let chunk = b[i..end].to_vec();
            let at = rng.below(b.len());
            b.splice(at..at, chunk);
        }
        5 if !other.is_empty() => {
            // splice in a range of another corpus entry
            let j = rng.below(other.len());
            let end = (j + 1 + rng.below(512)).min(other.len());
            let at = rng.below(b.len());
            b.splice(at..at, other[j..end].iter().copied());
        }
        6 if b.len() >= 4 => {
            // a little-endian u32 set to an edge value (lengths, counts, offsets)
            let at = rng.below(b.len() - 3);
            let v: u32 = [0, 1, 0x7fff_ffff, 0xffff_ffff, 0x8000_0000, 12, 1 << 20][rng.below(7)];
            b[at..at + 4].copy_from_slice(&v.to_le_bytes());
        }
        _ => b.truncate(rng.below(b.len() + 1)),
    }
}

fn json_mutation(bytes: &[u8], rng: &mut Rng) -> Option<Vec<u8>> {
    let mut v: Value = serde_json::from_slice(bytes).ok()?;
    let mut count = 0usize;
    visit(&mut v, &mut |_| count += 1);
    let target = rng.below(count);
    let mut k = 0usize;
    let choice = rng.below(6);
    let pick = rng.next();
    visit(&mut v, &mut |node| {
        if k == target {
            edit(node, choice, pick);
        }
        k += 1;
    });
    serde_json::to_vec(&v).ok()
}

fn visit(v: &mut Value, f: &mut dyn FnMut(&mut Value)) {
    f(v);
    match v {
        Value::Array(a) => a.iter_mut().for_each(|x| visit(x, f)),
        Value::Object(o) => o.values_mut().for_each(|x| visit(x, f)),
        _ => {}
    }
}

fn edit(node: &mut Value, choice: usize, pick: u64) {
    match node {
        Value::Number(_) => {
            let x = INTERESTING[pick as usize % INTERESTING.len()];
            *node = if choice == 0 { Value::from(pick as u32 % 64) } else { serde_json::json!(x) };
        }
        Value::Array(a) if !a.is_empty() => {
            let i = pick as usize % a.len();
            match choice % 3 {
                0 => {
                    a.remove(i);
                }
                1 => {
                    let x = a[i].clone();
                    a.push(x);
                }
                _ => a.reverse(),
            }
        }
        Value::Object(o) if !o.is_empty() => {
            let key = o.keys().nth(pick as usize % o.len()).cloned().unwrap_or_default();
            if choice.is_multiple_of(2) {
                o.remove(&key);
            } else {
                o.insert(key, Value::from(pick as u32 % 8));
            }
        }
        Value::String(s) => {
            *s = ["", "%", "%ff%", "data:,", "MASK", "BLEND", "../x", "KHR_unknown"][pick as usize % 8].to_string()
        }
        Value::Bool(b) => *b = !*b,
        _ => *node = Value::Null,
    }
}
