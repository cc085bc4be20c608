//! Where reconstruction time goes on the bench scenes: the reference's pair
//! enumeration and threeway step, the production's pair windows alone, and
//! both whole searches with the points they find. Run with
//! `cargo run --release -p mimikry-benches --example profile`.

use std::time::{Duration, Instant};

use mimikry_reconstruction::intersect::{
    IntersectConfig, Method, intersect, intersections_from_pairs, pairs_production, pairs_reference,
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
    for (markers, cameras) in [
        (20usize, 6u32),
        (30, 6),
        (200, 6),
        (20, 16),
        (30, 16),
        (200, 16),
    ] {
        let rays = mimikry_benches::scene(markers, cameras, 7);
        let n = if markers * cameras as usize > 1000 {
            10
        } else {
            300
        };
        let (t_pr, pr) = time(n, || pairs_reference(&rays, &cfg));
        let (t_pp, pp) = time(n, || pairs_production(&rays, &cfg));
        let (t_ir, _) = time(n, || intersections_from_pairs(&rays, &pr, &cfg));
        let (t_r, r) = time(n, || intersect(&rays, &cfg, Method::Reference));
        let (t_p, p) = time(n, || intersect(&rays, &cfg, Method::Production));
        let marker_points = |ps: &[mimikry_reconstruction::Point]| {
            ps.iter()
                .filter(|p| p.rays.len() >= cameras as usize - 1)
                .count()
        };
        println!(
            "{markers}x{cameras}: {} rays, {} / {} pairs; reference: pairs {t_pr:?}, threeway step \
             {t_ir:?}, all {t_r:?}; production pair windows alone {t_pp:?}, all {t_p:?} ({:.1}x); \
             threeway points {} / {} (with {}+ rays: {} / {}), twoway {} / {}",
            rays.len(),
            pr.len(),
            pp.len(),
            t_r.as_secs_f64() / t_p.as_secs_f64(),
            r.threeway.len(),
            p.threeway.len(),
            cameras - 1,
            marker_points(&r.threeway),
            marker_points(&p.threeway),
            r.twoway.len(),
            p.twoway.len(),
        );
    }
}
