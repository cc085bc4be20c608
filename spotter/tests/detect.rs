//! `spotter detect` on virtual-studio frames: the blobs CSV of docs/design.md,
//! every marker found once, centres compared with the truth.

#![expect(clippy::unwrap_used, reason = "test fixtures")]

use std::process::Command;

use mimikry_geometry::{DistortedPx, Rig};
use mimikry_sim::rays::rng_for;
use mimikry_sim::render::{FrameOptions, render_points};

fn spotter(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_spotter"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn blobs_csv_of_rendered_frames() {
    let dir = tempfile::tempdir().unwrap();
    let cam = Rig::load("builtin:ring6").unwrap().cameras()[0].clone();
    // 24 markers of 1.5 to 6 px radius spread over the image.
    let points: Vec<_> = (0..24)
        .map(|k| {
            let px = DistortedPx {
                x: 150.0 + 230.0 * f64::from(k % 6) + 0.31 * f64::from(k),
                y: 150.0 + 290.0 * f64::from(k / 6) + 0.17 * f64::from(k),
            };
            let radius_px = 1.5 + 4.5 * f64::from(k) / 23.0;
            let depth = cam.intrinsics.fx * 0.01 / radius_px;
            let d = cam.direction_in_camera(px).unwrap();
            cam.ray_in_world(px).unwrap().at(depth / d.z)
        })
        .collect();
    let mut truth = Vec::new();
    for (n, noise) in [0.0, FrameOptions::default().sensor_noise]
        .iter()
        .enumerate()
    {
        let options = FrameOptions {
            sensor_noise: *noise,
            ..FrameOptions::default()
        };
        let (image, t) = render_points(&cam, &points, &options, &mut rng_for(5, n as u64, 0));
        let name = format!("frame_{n}.pgm");
        image.write_pgm(&dir.path().join(&name)).unwrap();
        truth.push((name, t));
    }
    let csv = dir.path().join("blobs.csv");
    let out = spotter(&[
        "detect",
        "--input",
        dir.path().to_str().unwrap(),
        "--out",
        csv.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("file,x_px,y_px,area_px,mean_intensity"));
    let rows: Vec<(String, f64, f64)> = lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            assert_eq!(f.len(), 5, "{l}");
            let area: u32 = f[3].parse().unwrap();
            let mean: f64 = f[4].parse().unwrap();
            assert!((1..=500).contains(&area) && mean >= 160.0, "{l}");
            (
                f[0].to_string(),
                f[1].parse().unwrap(),
                f[2].parse().unwrap(),
            )
        })
        .collect();
    // Measured (deterministic): RMS 0.0036 and 0.0071 px; held at 2x.
    for ((name, t), limit) in truth.iter().zip([0.008, 0.015]) {
        let found: Vec<_> = rows.iter().filter(|r| &r.0 == name).collect();
        assert_eq!(found.len(), t.len(), "{name}: one blob per marker");
        let mut sq = 0.0;
        for b in t {
            let e = found
                .iter()
                .map(|r| (r.1 - b.centre.x).hypot(r.2 - b.centre.y))
                .fold(f64::INFINITY, f64::min);
            assert!(e < 0.2, "{name}: marker at {:?} off by {e} px", b.centre);
            sq += e * e;
        }
        let rms = (sq / t.len() as f64).sqrt();
        println!("{name}: centroid RMS {rms:.4} px");
        assert!(rms <= limit, "{name}: RMS {rms} px");
    }

    // A higher threshold leaves fewer bright pixels per blob.
    let area_sum = |csv: &std::path::Path| -> u64 {
        std::fs::read_to_string(csv)
            .unwrap()
            .lines()
            .skip(1)
            .map(|l| l.split(',').nth(3).unwrap().parse::<u64>().unwrap())
            .sum()
    };
    let default_area = area_sum(&csv);
    let out = spotter(&[
        "detect",
        "--input",
        dir.path().to_str().unwrap(),
        "--threshold",
        "250",
        "--out",
        csv.to_str().unwrap(),
    ]);
    assert!(out.status.success());
    assert!(area_sum(&csv) < default_area);
    // An unreadable image is named.
    std::fs::write(dir.path().join("broken.png"), b"no png").unwrap();
    let out = spotter(&[
        "detect",
        "--input",
        dir.path().to_str().unwrap(),
        "--out",
        csv.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        stderr.contains("broken.png") && stderr.trim().lines().count() == 1,
        "{stderr}"
    );
}
