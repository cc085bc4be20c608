//! Group `protocol`: encoding and decoding a Rays message of 16 blobs and a
//! Joints message.

use criterion::{Criterion, criterion_group, criterion_main};
use mimikry_protocol::{
    DecodeLimits, Envelope, JointSample, Joints, Message, Ray, Rays, TrackingState, decode, encode,
};

fn protocol(c: &mut Criterion) {
    let rays = Envelope {
        spotter_id: 3,
        frame: 1234,
        sender_epoch: 99,
        sent_unix_ns: 1,
        message: Message::Rays(Rays {
            captured_unix_ns: 1,
            exposure: None,
            rays: (0..16)
                .map(|i| Ray {
                    origin_m: [1.0, 2.0, 2.2],
                    direction: [0.0, 0.6, -0.8],
                    distorted_px: [i as f32, 2.0 * i as f32],
                    area_px: 12,
                    mean_intensity: 220.0,
                })
                .collect(),
        }),
    };
    let joints = Envelope {
        spotter_id: 0,
        frame: 1234,
        sender_epoch: 99,
        sent_unix_ns: 1,
        message: Message::Joints(Joints {
            trigger_unix_ns: 1,
            instant_unix_ns: 1,
            state: TrackingState::Tracking,
            joints: [JointSample {
                position_m: [0.1, 0.2, 1.3],
                measured: true,
                known: true,
            }; 13],
        }),
    };
    let limits = DecodeLimits::default();
    let mut group = c.benchmark_group("protocol");
    for (name, env) in [("rays16", &rays), ("joints", &joints)] {
        let bytes = encode(env).expect("encodes");
        group.bench_function(format!("encode_{name}"), |b| {
            b.iter(|| encode(std::hint::black_box(env)))
        });
        group.bench_function(format!("decode_{name}"), |b| {
            b.iter(|| decode(std::hint::black_box(&bytes), &limits))
        });
    }
    group.finish();
}

criterion_group!(benches, protocol);
criterion_main!(benches);
