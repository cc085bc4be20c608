//! Where reconstruction time goes: pair enumeration and the threeway step,
//! reference and production, on the bench scenes. Run with
//! `cargo run --release -p mimikry-benches --example profile`.

use std::time::{Duration, Instant};

use mimikry_reconstruction::intersect::{
    IntersectConfig, intersections_from_pairs, intersections_from_pairs_fast, pairs_production,
    pairs_reference,
};

fn time<T>(iterations: u32, mut f: impl FnMut() -> T) -> (Duration, T) {
    let mut out = f();
    let start = Instant::now();
    for _ in 0..iterations {
        out = f();
    }
    (start.elapsed() / iterations, out)
}

fn main() {
    let cfg = IntersectConfig::default();
    for (markers, cameras) in [(30usize, 6u32), (200, 6), (30, 16), (200, 16)] {
        let rays = mimikry_benches::scene(markers, cameras, 7);
        let n = if markers * cameras as usize > 1000 {
            10
        } else {
            300
        };
        let (t_pr, pr) = time(n, || pairs_reference(&rays, &cfg));
        let (t_pp, pp) = time(n, || pairs_production(&rays, &cfg));
        let (t_ir, ir) = time(n, || intersections_from_pairs(&rays, &pr, &cfg));
        let (t_if, ip) = time(n, || intersections_from_pairs_fast(&rays, &pp, &cfg));
        println!(
            "{markers}x{cameras}: {} rays, {} pairs; pairs {t_pr:?} / {t_pp:?}, threeway step {t_ir:?} / {t_if:?} \
             (reference / production); {} / {} threeway points",
            rays.len(),
            pr.len(),
            ir.threeway.len(),
            ip.threeway.len()
        );
    }
}
