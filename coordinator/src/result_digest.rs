//! The duplicate check's digest: two results of one tile from honest,
//! deterministic workers have the same digest, and any bit that differs
//! changes it.

use worker::WorkOutput;

/// A 64-bit digest of every bit of a result that reaches the image:
/// radiance and counts, and every pilot field (colour, g, count, tree nodes,
/// steps, score, statistics). Path counters are left out: a worker that lost
/// its tile cache traces more paths for the same result.
pub fn result_digest(o: &WorkOutput) -> u64 {
    use worker::rng::mix64;
    let mut h = 0u64;
    let mut eat = |w: u64| h = mix64(h ^ w);
    match o {
        WorkOutput::Tile(t) => {
            for p in &t.radiance {
                eat(((p[0].to_bits() as u64) << 32) | p[1].to_bits() as u64);
                eat(p[2].to_bits() as u64);
            }
            t.samples.iter().for_each(|&s| eat(s as u64));
        }
        WorkOutput::Pilot(p) => {
            for px in &p.pixels {
                eat(((px.x as u64) << 32) | px.y as u64);
                px.colour.iter().for_each(|c| eat(c.to_bits()));
                eat(px.g.to_bits());
                eat(px.count as u64);
                eat(px.score.to_bits());
                eat(px.nodes.len() as u64);
                for n in &px.nodes {
                    eat(((n.parent.map_or(0, |p| p as u64 + 1)) << 32) | n.level as u64);
                    eat(n.parts.colour.to_bits());
                    eat(n.parts.geometry.to_bits());
                }
                eat(px.steps.len() as u64);
                for s in &px.steps {
                    eat(s.0.to_bits());
                    eat(s.1);
                }
                eat(px.stats.len() as u64);
                px.stats.iter().for_each(|s| eat(s.to_bits() as u64));
            }
        }
    }
    h
}
