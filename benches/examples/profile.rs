use mimikry_reconstruction::intersect::*;
use std::time::Instant;
fn main() {
    let cfg = IntersectConfig::default();
    for (m, c) in [(30usize, 6u32), (200, 6), (200, 16)] {
        let rays = mimikry_benches::scene(m, c, 7);
        let t = Instant::now();
        let n = 5;
        let mut pr = Vec::new();
        for _ in 0..n {
            pr = pairs_reference(&rays, &cfg);
        }
        let tr = t.elapsed() / n;
        let t = Instant::now();
        let mut pp = Vec::new();
        for _ in 0..n {
            pp = pairs_production(&rays, &cfg);
        }
        let tp = t.elapsed() / n;
        let t = Instant::now();
        let mut x = Intersections::default();
        for _ in 0..n {
            x = intersections_from_pairs(&rays, &pr, &cfg);
        }
        let ti = t.elapsed() / n;
        let t = Instant::now();
        let mut y = Intersections::default();
        for _ in 0..n {
            y = intersections_from_pairs_fast(&rays, &pp, &cfg);
        }
        let tf = t.elapsed() / n;
        println!(
            "  fast rest {:?} threeway {} full ref {:?} full prod {:?}",
            tf,
            y.threeway.len(),
            tr + ti,
            tp + tf
        );
        println!(
            "{m}x{c}: {} rays, pairs ref {} in {:?}, prod {} in {:?}, rest {:?}, threeway {}",
            rays.len(),
            pr.len(),
            tr,
            pp.len(),
            tp,
            ti,
            x.threeway.len()
        );
    }
}
