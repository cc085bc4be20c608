//! Group `blob_detection`: functions `mimikry`, `opencv_simple_blob_detector`
//! (configured as the thesis's Listing 5.13) and `read_floor` (one pass that
//! reads every pixel), parameter `{markers}markers_clean` / `_noisy` on
//! 1640x1232 frames from the virtual studio; the same frames for all three
//! in the same run. Each function passes over one frame again and again,
//! so the frame is read from the cache.
//!
//! Group `blob_detection_fresh`: the same functions and parameters, each
//! pass over the next copy of the frame in a ring larger than the cache
//! (`mimikry_benches::fresh_ring`), so every frame is read from memory as
//! the spotter reads a frame new from the camera.

use criterion::measurement::WallTime;
use criterion::{
    BenchmarkGroup, BenchmarkId, Criterion, Throughput, criterion_group, criterion_main,
};
use mimikry_benches::next_in_turn;
use mimikry_detection::{DetectConfig, Detector, GreyView, read_floor};
use opencv::core::{KeyPoint, Mat, Ptr, Vector, no_array};
use opencv::features2d::{SimpleBlobDetector, SimpleBlobDetector_Params};
use opencv::prelude::*;

/// The thesis's SimpleBlobDetector (Listing 5.13); the rest OpenCV's defaults.
fn thesis_simple_blob_detector() -> opencv::Result<Ptr<SimpleBlobDetector>> {
    let mut p = SimpleBlobDetector_Params::default()?;
    p.min_threshold = 120.0;
    p.max_threshold = 121.0;
    p.min_repeatability = 1;
    p.filter_by_color = true;
    p.blob_color = 255;
    p.filter_by_area = true;
    p.min_area = 1.0;
    p.max_area = 500.0;
    SimpleBlobDetector::create(p)
}

/// The three functions on `buffers` (each one `width` x `height` frame),
/// each pass over the next buffer in turn.
fn bench_frames(
    group: &mut BenchmarkGroup<'_, WallTime>,
    id: &str,
    (width, height): (u32, u32),
    buffers: &[&[u8]],
) {
    let cfg = DetectConfig::default();
    let frames: Vec<GreyView<'_>> = buffers
        .iter()
        .map(|data| GreyView {
            width,
            height,
            data,
        })
        .collect();
    group.throughput(Throughput::Bytes(u64::from(width) * u64::from(height)));
    let mut detector = Detector::new();
    let mut i = 0;
    group.bench_function(BenchmarkId::new("mimikry", id), |b| {
        b.iter(|| {
            let f = &frames[next_in_turn(&mut i, frames.len())];
            detector
                .detect(std::hint::black_box(f), &cfg)
                .map(|blobs| blobs.len())
        });
    });
    let mats: opencv::Result<Vec<_>> = buffers
        .iter()
        .map(|data| Mat::new_rows_cols_with_data(height as i32, width as i32, data))
        .collect();
    match (thesis_simple_blob_detector(), mats) {
        (Ok(mut sbd), Ok(mats)) => {
            let mut keypoints = Vector::<KeyPoint>::new();
            group.bench_function(BenchmarkId::new("opencv_simple_blob_detector", id), |b| {
                b.iter(|| {
                    let mat = &mats[next_in_turn(&mut i, mats.len())];
                    sbd.detect(std::hint::black_box(mat), &mut keypoints, &no_array())
                        .map(|()| keypoints.len())
                });
            });
        }
        (Err(e), _) | (_, Err(e)) => eprintln!("OpenCV unavailable: {e}"),
    }
    group.bench_function(BenchmarkId::new("read_floor", id), |b| {
        b.iter(|| {
            read_floor(std::hint::black_box(
                &frames[next_in_turn(&mut i, frames.len())],
            ))
        });
    });
}

fn blob_detection(c: &mut Criterion) {
    let images: Vec<(String, mimikry_sim::render::GreyImage)> = [13usize, 50]
        .into_iter()
        .flat_map(|markers| {
            [false, true].map(|noisy| {
                let id = format!("{markers}markers_{}", if noisy { "noisy" } else { "clean" });
                (id, mimikry_benches::blob_frame(markers, noisy))
            })
        })
        .collect();
    let mut group = c.benchmark_group("blob_detection");
    for (id, image) in &images {
        bench_frames(&mut group, id, (image.width, image.height), &[&image.data]);
    }
    group.finish();
    let mut group = c.benchmark_group("blob_detection_fresh");
    for (id, image) in &images {
        let ring = mimikry_benches::fresh_ring(&image.data);
        let buffers: Vec<&[u8]> = ring.iter().map(Vec::as_slice).collect();
        bench_frames(&mut group, id, (image.width, image.height), &buffers);
    }
    group.finish();
}

criterion_group!(benches, blob_detection);
criterion_main!(benches);
