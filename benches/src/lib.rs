//! Scenes for the benches: many markers seen by rings of cameras.

#![forbid(unsafe_code)]

use mimikry_geometry::{DistortedPx, ring_rig};
use mimikry_reconstruction::RayObs;
use nalgebra::Point3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// `count` random points at least `min_separation_m` apart, uniform in the
/// studio's 2 m x 2 m cylinder, 0.1..2.0 m high.
fn cylinder_points(rng: &mut ChaCha8Rng, count: usize, min_separation_m: f64) -> Vec<Point3<f64>> {
    let c = mimikry_geometry::STUDIO_CENTRE_M;
    let mut points: Vec<Point3<f64>> = Vec::with_capacity(count);
    while points.len() < count {
        let r = rng.random_range(0.0f64..1.0).sqrt();
        let a = rng.random_range(0.0..std::f64::consts::TAU);
        let p = Point3::new(
            c[0] + r * a.cos(),
            c[1] + r * a.sin(),
            rng.random_range(0.1..2.0),
        );
        if points.iter().all(|q| (q - p).norm() > min_separation_m) {
            points.push(p);
        }
    }
    points
}

/// `markers` random markers (at least 4 cm apart) in the 2 m x 2 m cylinder
/// of the studio, 0.1..2.0 m high, seen without occlusion by a ring of
/// `cameras` cameras with 0.2 px pixel noise. Returns the frame's rays.
pub fn scene(markers: usize, cameras: u32, seed: u64) -> Vec<RayObs> {
    let rig = ring_rig("bench", cameras).expect("a ring rig");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let points = cylinder_points(&mut rng, markers, 0.04);
    let noise = Normal::new(0.0, 0.2).expect("a valid sigma");
    let mut rays = Vec::new();
    for (i, cam) in rig.cameras().iter().enumerate() {
        for px in cam
            .project_world_to_distorted_px(&points)
            .into_iter()
            .flatten()
        {
            let noisy = DistortedPx {
                x: px.x + noise.sample(&mut rng),
                y: px.y + noise.sample(&mut rng),
            };
            if !cam.intrinsics.contains(noisy) {
                continue;
            }
            if let Ok(ray) = cam.ray_in_world(noisy) {
                rays.push(RayObs {
                    spotter_id: (i + 1) as u16,
                    origin_m: ray.origin_m,
                    direction: ray.direction,
                });
            }
        }
    }
    rays
}

/// A 1640x1232 grey frame of ring6's first camera showing `markers` random
/// markers (at least 10 cm apart) in the studio cylinder, with the default
/// sensor noise or none.
pub fn blob_frame(markers: usize, noisy: bool) -> mimikry_sim::render::GreyImage {
    use mimikry_sim::render::{FrameOptions, render_points};
    let rig = ring_rig("bench", 6).expect("a ring rig");
    let cam = &rig.cameras()[0];
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let points = cylinder_points(&mut rng, markers, 0.1);
    let options = FrameOptions {
        sensor_noise: if noisy {
            FrameOptions::default().sensor_noise
        } else {
            0.0
        },
        ..FrameOptions::default()
    };
    render_points(
        cam,
        &points,
        &options,
        &mut mimikry_sim::rays::rng_for(11, markers as u64, 0),
    )
    .0
}

/// Bytes a ring of frame copies spans at least: eight times the bench
/// machine's last-level cache (32 MiB of L3), so frames visited in turn
/// are each read from memory.
pub const FRESH_RING_BYTES: usize = 256 << 20;

/// Copies of `data` spanning at least [`FRESH_RING_BYTES`]. Visited in
/// turn, every pass reads a frame that is not in any cache, as the spotter
/// does: each frame is new from the camera (on the Pi, 512 KiB of L2 and
/// no L3, no 2 MB frame stays in cache anyway). Passes over one frame
/// again and again read it from the cache instead.
pub fn fresh_ring(data: &[u8]) -> Vec<Vec<u8>> {
    let copies = FRESH_RING_BYTES.div_ceil(data.len().max(1));
    vec![data.to_vec(); copies]
}

/// The index of the next of `n` items visited in turn (0, 1, .., n - 1,
/// 0, ..), advancing `i`.
pub fn next_in_turn(i: &mut usize, n: usize) -> usize {
    let at = *i;
    *i = if at + 1 >= n { 0 } else { at + 1 };
    at
}

#[cfg(test)]
mod tests {
    #[test]
    fn items_are_visited_in_turn() {
        let mut i = 0;
        let seen: Vec<usize> = (0..7).map(|_| super::next_in_turn(&mut i, 3)).collect();
        assert_eq!(seen, [0, 1, 2, 0, 1, 2, 0]);
        let mut j = 0;
        assert_eq!([0, 0].map(|_| super::next_in_turn(&mut j, 1)), [0, 0]);
    }
}
