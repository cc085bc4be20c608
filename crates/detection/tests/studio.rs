//! Detection accuracy on frames from the virtual studio: markers of 1.5 to
//! 6 px radius, blurred, the larger ones saturated, with and without sensor
//! noise; and the markers of a walking actor.

use mimikry_detection::{DetectConfig, Detector};
use mimikry_geometry::{DistortedPx, Rig};
use mimikry_sim::rays::rng_for;
use mimikry_sim::render::{BlobTruth, FrameOptions, GreyImage, render_points};
use nalgebra::Point3;

/// 48 markers on a grid over the image of ring6's cam1, at depths that make
/// their radii run from 1.5 to 6 px.
fn grid_scene() -> (mimikry_geometry::Camera, Vec<Point3<f64>>) {
    let cam = Rig::load("builtin:ring6").expect("ring6").cameras()[0].clone();
    let mut points = Vec::new();
    for row in 0..6 {
        for col in 0..8 {
            let px = DistortedPx {
                x: 120.0 + 200.0 * f64::from(col) + 0.37 * f64::from(row),
                y: 110.0 + 200.0 * f64::from(row) + 0.21 * f64::from(col),
            };
            let k = f64::from(row * 8 + col) / 47.0;
            let radius_px = 1.5 + 4.5 * k;
            let depth = cam.intrinsics.fx * 0.01 / radius_px;
            let ray = cam.ray_in_world(px).expect("a ray");
            let d_cam = cam.direction_in_camera(px).expect("a direction");
            points.push(ray.at(depth / d_cam.z));
        }
    }
    (cam, points)
}

/// The blobs of a rendered frame, default settings.
fn detect(image: &GreyImage) -> Vec<mimikry_detection::Blob> {
    let frame = image.view();
    Detector::new()
        .detect(&frame, &DetectConfig::default())
        .expect("a frame")
        .to_vec()
}

/// Detects and matches to the truth; returns (rms px, worst px, missed, false).
fn score(image: &GreyImage, truth: &[BlobTruth]) -> (f64, f64, usize, usize) {
    let blobs = detect(image);
    let (mut sq, mut worst, mut missed) = (0.0, 0.0f64, 0);
    let mut matched = vec![false; blobs.len()];
    for t in truth {
        let best = blobs
            .iter()
            .enumerate()
            .map(|(i, b)| (i, (b.centre.x - t.centre.x).hypot(b.centre.y - t.centre.y)))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        match best {
            Some((i, e)) if e < 1.0 => {
                matched[i] = true;
                sq += e * e;
                worst = worst.max(e);
            }
            _ => missed += 1,
        }
    }
    let found = truth.len() - missed;
    let false_markers = matched.iter().filter(|m| !**m).count();
    (
        (sq / found.max(1) as f64).sqrt(),
        worst,
        missed,
        false_markers,
    )
}

#[test]
fn centroids_of_small_to_large_markers() {
    let (cam, points) = grid_scene();
    // Measured (deterministic): RMS 0.0038 px without noise, 0.0074 px
    // with the default sensor noise; held at 2x.
    for (noise, rms_limit) in [(0.0, 0.008), (FrameOptions::default().sensor_noise, 0.015)] {
        let options = FrameOptions {
            sensor_noise: noise,
            ..FrameOptions::default()
        };
        let (image, truth) = render_points(&cam, &points, &options, &mut rng_for(3, 1, 0));
        assert_eq!(truth.len(), 48);
        assert!(
            image.data.iter().filter(|&&v| v == 255).count() > 20,
            "some markers saturate"
        );
        let (rms, worst, missed, false_markers) = score(&image, &truth);
        println!(
            "noise {noise}: centroid rms {rms:.4} px, worst {worst:.4} px, missed {missed}, false {false_markers}"
        );
        assert_eq!((missed, false_markers), (0, 0), "noise {noise}");
        assert!(rms <= rms_limit, "noise {noise}: rms {rms:.4} px");
    }
}

#[test]
fn a_walking_actor_seen_by_every_camera() {
    let rig = Rig::load("builtin:ring6").expect("ring6");
    let motion =
        mimikry_sim::Motion::load("builtin:walk", None, mimikry_sim::MotionOptions::default())
            .expect("walk");
    let (mut sq, mut n, mut missed, mut false_markers) = (0.0, 0usize, 0, 0);
    for k in (0..600).step_by(37) {
        let markers = motion.markers_at_frame(k);
        let body = mimikry_sim::occlusion::Body::from_markers(&markers);
        for (i, cam) in rig.cameras().iter().enumerate() {
            let (image, truth) = mimikry_sim::render::render_frame(
                cam,
                &markers,
                &body,
                &FrameOptions::default(),
                &mut rng_for(5, k, i),
            );
            // Only frames whose markers are apart (two discs that touch are one blob).
            let apart = truth.iter().all(|a| {
                truth.iter().all(|b| {
                    a.marker == b.marker
                        || (a.centre.x - b.centre.x).hypot(a.centre.y - b.centre.y) > 12.0
                })
            });
            if !apart {
                continue;
            }
            let (rms, _, m, f) = score(&image, &truth);
            sq += rms * rms * truth.len() as f64;
            n += truth.len();
            missed += m;
            false_markers += f;
        }
    }
    let rms = (sq / n as f64).sqrt();
    println!("walk: {n} markers, rms {rms:.4} px, missed {missed}, false {false_markers}");
    assert!(n > 500);
    assert_eq!((missed, false_markers), (0, 0));
    assert!(rms <= 0.05, "rms {rms:.4} px");
}

#[test]
fn rays_pass_through_the_markers() {
    let (cam, points) = grid_scene();
    let options = FrameOptions {
        sensor_noise: 0.0,
        ..FrameOptions::default()
    };
    let (image, _) = render_points(&cam, &points, &options, &mut rng_for(3, 1, 0));
    let blobs = detect(&image);
    assert_eq!(blobs.len(), 48);
    for b in &blobs {
        let ray = cam.ray_in_world(b.centre).unwrap();
        let (o, d) = (ray.origin_m, ray.direction.into_inner());
        let best = points
            .iter()
            .map(|p| {
                let v = p - o;
                (v - d * v.dot(&d)).norm()
            })
            .fold(f64::INFINITY, f64::min);
        // 0.03 px at up to 9 m is under 0.2 mm.
        assert!(
            best < 0.0005,
            "a ray misses its marker by {:.3} mm",
            best * 1e3
        );
    }
}
