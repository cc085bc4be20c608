//! Group `calibration`: the wand calibration's whole solve (initial poses
//! chained from essential matrices, bundle adjustment, L-frame world frame,
//! report) for a ring of cameras and a wave of wand samples at 0.2 px noise.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use mimikry_calibration::recorded::l_frame_views;
use mimikry_calibration::world::LFrame;
use mimikry_calibration::{
    CameraInput, IdentifyOptions, SolveOptions, Wand, WandSample, WorldFrame, samples_from_blobs,
    solve,
};
use mimikry_geometry::ring_rig;
use mimikry_sim::wand::{WandWave, l_frame_markers, observe};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn calibration(c: &mut Criterion) {
    let mut group = c.benchmark_group("calibration");
    group.sample_size(10);
    for (cameras, samples) in [(6u32, 3600usize), (16, 3600)] {
        let rig = ring_rig("bench", cameras).expect("a ring rig");
        let mut rng = ChaCha8Rng::seed_from_u64(26);
        let intrinsics: Vec<_> = rig.cameras().iter().map(|c| c.intrinsics).collect();
        let wand = Wand::default_three();
        // A wave long enough for `samples` samples (the wand is hidden now and then).
        let blobs = WandWave::default().blobs(&rig, samples as f64 / 55.0, 60.0, 0.2, &mut rng);
        let (mut wave, _) =
            samples_from_blobs(&intrinsics, blobs, &wand, &IdentifyOptions::default());
        wave.truncate(samples);
        assert_eq!(wave.len(), samples, "the wave gave too few samples");
        let l_frame = l_frame_views(
            &intrinsics,
            &observe(&rig, &l_frame_markers(), 0.05, &mut rng),
        );
        let inputs: Vec<CameraInput> = rig
            .cameras()
            .iter()
            .map(|c| CameraInput::new(c.name.clone(), c.intrinsics))
            .collect();
        let world = WorldFrame::LFrame {
            frame: LFrame::default(),
            views: l_frame,
        };
        let wave: Vec<WandSample> = wave;
        group.bench_function(
            BenchmarkId::new("solve", format!("{cameras}cams_{samples}samples")),
            |b| {
                b.iter(|| {
                    solve(&inputs, &wave, &wand, &world, &SolveOptions::default())
                        .expect("calibrated")
                })
            },
        );
    }
    group.finish();
}

criterion_group!(benches, calibration);
criterion_main!(benches);
