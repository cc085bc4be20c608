//! The detector against the floor on a noisy shared machine: both run in
//! alternating rounds of 100 frames, and the median of the per-round
//! ratios is printed (it moves far less than two separate criterion runs).
//! Twice: passing over one frame again and again (read from the cache),
//! and over a ring of copies larger than the cache (each frame read from
//! memory, as the spotter reads a frame new from the camera). For
//! comparison it also times OpenCV's plain threshold pass over the same
//! frames (read every pixel, write a binary image), the reference pass the
//! spotter issue measured. Run with
//! `cargo run --release -p mimikry-benches --example detect_ratio [MARKERS]`.

use std::time::Instant;

use mimikry_benches::next_in_turn;
use mimikry_detection::{DetectConfig, Detector, GreyView, read_floor};
use opencv::core::Mat;
use opencv::imgproc;

fn main() {
    let markers: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(50);
    let image = mimikry_benches::blob_frame(markers, false);
    let ring = mimikry_benches::fresh_ring(&image.data);
    let cfg = DetectConfig::default();
    let mut detector = Detector::new();
    let cases = [
        ("one frame, from the cache", vec![image.data.clone()]),
        ("a ring of copies, from memory", ring),
    ];
    for (what, buffers) in &cases {
        let frames: Vec<GreyView<'_>> = buffers
            .iter()
            .map(|data| GreyView {
                width: image.width,
                height: image.height,
                data,
            })
            .collect();
        let per_round = 100;
        let (mut ratios, mut detect_s, mut floor_s) = (Vec::new(), Vec::new(), Vec::new());
        let mut i = 0;
        for _ in 0..400 {
            let start = Instant::now();
            for _ in 0..per_round {
                let f = &frames[next_in_turn(&mut i, frames.len())];
                let blobs = detector.detect(std::hint::black_box(f), &cfg);
                std::hint::black_box(blobs.map(|b| b.len()).unwrap_or(0));
            }
            let td = start.elapsed().as_secs_f64() / f64::from(per_round);
            let start = Instant::now();
            for _ in 0..per_round {
                let f = &frames[next_in_turn(&mut i, frames.len())];
                std::hint::black_box(read_floor(std::hint::black_box(f)));
            }
            let tf = start.elapsed().as_secs_f64() / f64::from(per_round);
            ratios.push(td / tf);
            detect_s.push(td);
            floor_s.push(tf);
        }
        let threshold_s = opencv_threshold_pass(buffers, &image, cfg.threshold, per_round);
        ratios.sort_by(f64::total_cmp);
        detect_s.sort_by(f64::total_cmp);
        floor_s.sort_by(f64::total_cmp);
        let q = |v: &[f64], f: f64| v[((v.len() - 1) as f64 * f) as usize];
        println!(
            "{markers} markers, {what}: detect median {:.1} us, floor {:.1} us; detect / floor p25 {:.3}, median {:.3}, p75 {:.3}",
            q(&detect_s, 0.5) * 1e6,
            q(&floor_s, 0.5) * 1e6,
            q(&ratios, 0.25),
            q(&ratios, 0.5),
            q(&ratios, 0.75)
        );
        match threshold_s {
            Ok(t) => println!(
                "{markers} markers, {what}: OpenCV threshold pass median {:.1} us; detect / threshold pass {:.3}",
                t * 1e6,
                q(&detect_s, 0.5) / t
            ),
            Err(e) => eprintln!("OpenCV threshold pass unavailable: {e}"),
        }
    }
}

/// The median time of OpenCV's `threshold` (binary, at the detector's
/// threshold) over `buffers` in turn (each a frame of `image`'s size), in
/// rounds of `per_round` calls, seconds.
fn opencv_threshold_pass(
    buffers: &[Vec<u8>],
    image: &mimikry_sim::render::GreyImage,
    threshold: u8,
    per_round: u32,
) -> opencv::Result<f64> {
    // One thread, as the detector and the floor run (OpenCV would split
    // the pass over every core).
    opencv::core::set_num_threads(1)?;
    let srcs = buffers
        .iter()
        .map(|data| Mat::new_rows_cols_with_data(image.height as i32, image.width as i32, data))
        .collect::<opencv::Result<Vec<_>>>()?;
    let mut bin = Mat::default();
    let mut times = Vec::new();
    let mut i = 0;
    for _ in 0..100 {
        let start = Instant::now();
        for _ in 0..per_round {
            imgproc::threshold(
                std::hint::black_box(&srcs[next_in_turn(&mut i, srcs.len())]),
                &mut bin,
                f64::from(threshold) - 1.0,
                255.0,
                imgproc::THRESH_BINARY,
            )?;
        }
        times.push(start.elapsed().as_secs_f64() / f64::from(per_round));
    }
    times.sort_by(f64::total_cmp);
    Ok(times[times.len() / 2])
}
