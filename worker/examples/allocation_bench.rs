//! Times adaptive's whole-image allocation (the step between the pilot and
//! the pass, on the coordinator) on synthetic pilot statistics: a smooth
//! noise field with a few hot spots, the shape real scenes give.
//!
//!     cargo run --release -p worker --example allocation_bench -- [SIZE] [SPP] [ROUNDS] [CLUSTERED]
//!
//! CLUSTERED = 1 puts the hot pixels in one region (the score is
//! informative, β > 0); 0 (the default) scatters them (β = 0).
//!
//! Prints each round's seconds, the median, and a digest of the counts
//! (a change that must not alter the allocation prints the same digest).

use std::time::Instant;

use worker::rng::SampleRng;
use worker::sampler::allocation::{allocate, PathCost, PixelStats, Request, Rounding, Score};

fn main() {
    let args: Vec<u64> = std::env::args().skip(1).map(|a| a.parse().expect("numbers: SIZE SPP ROUNDS")).collect();
    let size = *args.first().unwrap_or(&256) as u32;
    let spp = *args.get(1).unwrap_or(&64) as u32;
    let rounds = *args.get(2).unwrap_or(&7) as usize;
    let clustered = *args.get(3).unwrap_or(&0) != 0;
    let mut r = SampleRng::from_hash(42);
    let stats: Vec<PixelStats> = (0..size * size)
        .map(|p| {
            let (x, y) = ((p % size) as f32 / size as f32, (p / size) as f32 / size as f32);
            let level = 0.2 + 0.8 * (6.0 * x).sin().abs() * (4.0 * y).cos().abs();
            let hot_here = if clustered { x < 0.3 && y < 0.5 } else { true };
            let hot = if r.next_f32() < if clustered { 0.3 } else { 0.01 } && hot_here { 50.0 } else { 1.0 };
            let mut half = || {
                let m = level * (0.8 + 0.4 * r.next_f32());
                [m; 3].map(|c| c * (0.9 + 0.2 * r.next_f32()))
            };
            let (ma, mb) = (half(), half());
            let mut var = |m: [f32; 3]| m.map(|c| c * c * 0.5 * hot * (0.5 + r.next_f32()));
            let (va, vb) = (var(ma), var(mb));
            PixelStats { mean: [ma, mb], var: [va, vb], work: 1.0 }
        })
        .collect();
    let req = Request {
        width: size,
        height: size,
        spp,
        score: Score::Variance,
        cost: PathCost::Equal,
        rounding: Rounding::Paths,
        seed: 1,
    };
    let mut times = Vec::new();
    let mut digest = 0u64;
    for round in 0..rounds {
        let t0 = Instant::now();
        let a = allocate(&stats, &[], &req);
        let t = t0.elapsed().as_secs_f64();
        digest = a.extra.iter().fold(worker::rng::mix64(a.lambda.to_bits()), |h, &e| worker::rng::mix64(h ^ e as u64));
        println!("round {round}: {t:.4} s (beta {:.1}, lambda {:.4})", a.beta, a.lambda);
        times.push(t);
    }
    times.sort_by(f64::total_cmp);
    println!("{size}x{size} at {spp} spp: median {:.4} s, counts digest {digest:016x}", times[times.len() / 2]);
}
