//! Group `reconstruction`: functions `reference` and `production`, parameter
//! `{markers}x{cameras}` (docs/design.md's bench names), plus labelling and
//! tracking of the 13-marker actor.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use mimikry_geometry::Rig;
use mimikry_reconstruction::intersect::{IntersectConfig, Method, intersect};
use mimikry_reconstruction::{LabellerKind, Processor, ProcessorConfig, RayObs};
use mimikry_sim::occlusion::Body;
use mimikry_sim::rays::{RayOptions, detect, rng_for};
use mimikry_sim::{Motion, MotionOptions};

fn reconstruction(c: &mut Criterion) {
    let cfg = IntersectConfig::default();
    let mut group = c.benchmark_group("reconstruction");
    group.sample_size(20);
    group.warm_up_time(std::time::Duration::from_millis(500));
    group.measurement_time(std::time::Duration::from_secs(2));
    for cameras in [6u32, 12, 16] {
        for markers in [13usize, 20, 30, 100, 200] {
            let rays = mimikry_benches::scene(markers, cameras, 7);
            let id = format!("{markers}x{cameras}");
            group.throughput(Throughput::Elements(rays.len() as u64));
            for (name, method) in [
                ("reference", Method::Reference),
                ("production", Method::Production),
            ] {
                group.bench_with_input(BenchmarkId::new(name, &id), &rays, |b, rays| {
                    b.iter(|| intersect(std::hint::black_box(rays), &cfg, method));
                });
            }
        }
    }
    group.finish();
}

/// A walk of the 13-marker actor seen by ring6: per frame, intersections,
/// labelling and tracking.
fn labelling(c: &mut Criterion) {
    let rig = Rig::load("builtin:ring6").expect("ring6");
    let motion = Motion::load("builtin:walk", None, MotionOptions::default()).expect("walk");
    let options = RayOptions {
        noise_px: 0.2,
        ..RayOptions::default()
    };
    let frames: Vec<Vec<RayObs>> = (0..300)
        .map(|k| {
            let m = motion.markers_at_frame(k);
            let body = Body::from_markers(&m);
            let mut rays = Vec::new();
            for (i, cam) in rig.cameras().iter().enumerate() {
                let mut rng = rng_for(1, k + 1, i);
                for d in detect(cam, &m, &body, &options, &mut rng).expect("detections") {
                    rays.push(RayObs {
                        spotter_id: (i + 1) as u16,
                        origin_m: d.ray.origin_m,
                        direction: d.ray.direction,
                    });
                }
            }
            rays
        })
        .collect();
    let mut group = c.benchmark_group("labelling");
    group.throughput(Throughput::Elements(frames.len() as u64));
    // The predictive tracker (the default) and the thesis's nearest
    // neighbour beside it.
    for (name, method) in [
        ("match_and_track_13x6_300_frames", LabellerKind::Predictive),
        ("nearest_neighbour_13x6_300_frames", LabellerKind::Nearest),
    ] {
        let mut config = ProcessorConfig::default();
        config.tracking.labeller = method;
        group.bench_function(name, |b| {
            b.iter(|| {
                let mut p = Processor::new(config, Method::Production);
                p.start_matching();
                for (k, rays) in frames.iter().enumerate() {
                    std::hint::black_box(p.process(k as u64 + 1, rays));
                }
            });
        });
    }
    group.finish();
}

criterion_group!(benches, reconstruction, labelling);
criterion_main!(benches);
