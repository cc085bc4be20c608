//! The detector against the floor on a noisy shared machine: both run in
//! alternating rounds of 100 frames on the same bench frame, and the
//! median of the per-round ratios is printed (it moves far less than two
//! separate criterion runs). Run with
//! `cargo run --release -p mimikry-benches --example detect_ratio [MARKERS]`.

use std::time::Instant;

use mimikry_detection::{DetectConfig, Detector, Frame, read_floor};

fn main() {
    let markers: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(50);
    let image = mimikry_benches::blob_frame(markers, false);
    let frame = Frame {
        width: image.width,
        height: image.height,
        data: &image.data,
    };
    let cfg = DetectConfig::default();
    let mut detector = Detector::new();
    let per_round = 100;
    let (mut ratios, mut detect_s, mut floor_s) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..400 {
        let start = Instant::now();
        for _ in 0..per_round {
            let blobs = detector.detect(std::hint::black_box(&frame), &cfg);
            std::hint::black_box(blobs.map(|b| b.len()).unwrap_or(0));
        }
        let td = start.elapsed().as_secs_f64() / f64::from(per_round);
        let start = Instant::now();
        for _ in 0..per_round {
            std::hint::black_box(read_floor(std::hint::black_box(&frame)));
        }
        let tf = start.elapsed().as_secs_f64() / f64::from(per_round);
        ratios.push(td / tf);
        detect_s.push(td);
        floor_s.push(tf);
    }
    ratios.sort_by(f64::total_cmp);
    detect_s.sort_by(f64::total_cmp);
    floor_s.sort_by(f64::total_cmp);
    let q = |v: &[f64], f: f64| v[((v.len() - 1) as f64 * f) as usize];
    println!(
        "{markers} markers: detect median {:.1} us, floor {:.1} us; detect / floor p25 {:.3}, median {:.3}, p75 {:.3}",
        q(&detect_s, 0.5) * 1e6,
        q(&floor_s, 0.5) * 1e6,
        q(&ratios, 0.25),
        q(&ratios, 0.5),
        q(&ratios, 0.75)
    );
}
