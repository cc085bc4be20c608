//! Group `blob_detection`: functions `mimikry` and `read_floor` (DESIGN.md's
//! names; `opencv_simple_blob_detector` joins them with the spotter's
//! OpenCV bindings), parameter `{markers}markers_clean` / `_noisy` on
//! 1640x1232 frames from the virtual studio.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use mimikry_detection::{DetectConfig, Detector, Frame, read_floor};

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
            group.bench_with_input(BenchmarkId::new("read_floor", &id), &frame, |b, f| {
                b.iter(|| read_floor(std::hint::black_box(f)));
            });
        }
    }
    group.finish();
}

criterion_group!(benches, blob_detection);
criterion_main!(benches);
