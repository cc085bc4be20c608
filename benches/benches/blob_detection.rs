//! Group `blob_detection`: functions `mimikry`, `opencv_simple_blob_detector`
//! (configured as the thesis's Listing 5.13) and `read_floor` (one pass that
//! reads every pixel), parameter `{markers}markers_clean` / `_noisy` on
//! 1640x1232 frames from the virtual studio; the same frames for all three
//! in the same run.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use mimikry_detection::{DetectConfig, Detector, Frame, read_floor};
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

fn blob_detection(c: &mut Criterion) {
    let cfg = DetectConfig::default();
    let mut group = c.benchmark_group("blob_detection");
    for markers in [13usize, 50] {
        for noisy in [false, true] {
            let image = mimikry_benches::blob_frame(markers, noisy);
            let frame = Frame {
                width: image.width,
                height: image.height,
                data: &image.data,
            };
            let id = format!("{markers}markers_{}", if noisy { "noisy" } else { "clean" });
            group.throughput(Throughput::Bytes(image.data.len() as u64));
            let mut detector = Detector::new();
            group.bench_with_input(BenchmarkId::new("mimikry", &id), &frame, |b, f| {
                b.iter(|| {
                    detector
                        .detect(std::hint::black_box(f), &cfg)
                        .map(|blobs| blobs.len())
                });
            });
            match (
                thesis_simple_blob_detector(),
                Mat::new_rows_cols_with_data(image.height as i32, image.width as i32, &image.data),
            ) {
                (Ok(mut sbd), Ok(mat)) => {
                    let mut keypoints = Vector::<KeyPoint>::new();
                    group.bench_function(
                        BenchmarkId::new("opencv_simple_blob_detector", &id),
                        |b| {
                            b.iter(|| {
                                sbd.detect(std::hint::black_box(&mat), &mut keypoints, &no_array())
                                    .map(|()| keypoints.len())
                            });
                        },
                    );
                }
                (Err(e), _) | (_, Err(e)) => eprintln!("OpenCV unavailable: {e}"),
            }
            group.bench_with_input(BenchmarkId::new("read_floor", &id), &frame, |b, f| {
                b.iter(|| read_floor(std::hint::black_box(f)));
            });
        }
    }
    group.finish();
}

criterion_group!(benches, blob_detection);
criterion_main!(benches);
