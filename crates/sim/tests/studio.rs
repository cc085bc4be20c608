//! The virtual studio's promises, checked through the real `mimikry-sim`
//! binary and the library.

#![expect(clippy::unwrap_used, reason = "test fixtures fail loudly")]

use std::path::{Path, PathBuf};
use std::process::Command;

use mimikry_geometry::{DistortedPx, Rig};
use mimikry_protocol::{DecodeLimits, Message};
use mimikry_recording::{ReadOptions, read_all};
use mimikry_sim::joints_csv::read_joints_csv;
use mimikry_sim::occlusion::Body;
use mimikry_sim::rays::visible_markers;
use mimikry_sim::render::GreyImage;
use mimikry_sim::{Joint, Motion, MotionOptions};
use nalgebra::Point3;

const CMU_CLIP: &str = "/usr/share/assimp/models/BVH/01_01.bvh";

fn sim(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_mimikry-sim"))
        .args(args)
        .output()
        .expect("mimikry-sim runs")
}

fn sim_ok(args: &[&str]) {
    let out = sim(args);
    assert!(
        out.status.success(),
        "mimikry-sim {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Truth markers per frame number.
fn truth(path: &Path) -> std::collections::HashMap<u64, Vec<Point3<f64>>> {
    read_joints_csv(path)
        .unwrap()
        .into_iter()
        .map(|r| (r.frame, r.joints.iter().map(|j| j.unwrap()).collect()))
        .collect()
}

/// Every ray of a noise-free recording passes within 0.01 mm of a true marker.
fn check_noise_free(rig: &str, motion: &str, frames: &str) {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("r.mrec");
    let csv = dir.path().join("t.csv");
    sim_ok(&[
        "rays",
        "--rig",
        rig,
        "--motion",
        motion,
        "--frames",
        frames,
        "--out",
        s(&rec),
        "--truth",
        s(&csv),
    ]);
    let truth = truth(&csv);
    let recording = read_all(&rec, ReadOptions::default()).unwrap();
    assert!(recording.truncation.is_none());
    let (mut rays, mut worst) = (0usize, 0.0f64);
    let mut hellos = 0;
    for record in &recording.records {
        let env = record.decode(&DecodeLimits::default()).unwrap();
        match env.message {
            Message::Hello(_) => hellos += 1,
            Message::Rays(r) => {
                let markers = &truth[&env.frame];
                for ray in &r.rays {
                    let o = Point3::from(ray.origin_m);
                    let d = nalgebra::Vector3::from(ray.direction);
                    assert!((d.norm() - 1.0).abs() < 1e-12);
                    let best = markers
                        .iter()
                        .map(|m| {
                            let v = m - o;
                            (v - d * v.dot(&d)).norm()
                        })
                        .fold(f64::INFINITY, f64::min);
                    worst = worst.max(best);
                    rays += 1;
                }
            }
            _ => {}
        }
    }
    let cameras = Rig::load(rig).unwrap().cameras().len();
    assert_eq!(hellos, cameras);
    assert!(rays > 100, "only {rays} rays");
    assert!(
        worst < 1e-5,
        "{motion}: a ray misses its marker by {:.6} mm",
        worst * 1e3
    );
}

#[test]
fn noise_free_rays_pass_through_their_markers() {
    check_noise_free("builtin:ring6", "builtin:walk", "300");
    check_noise_free("builtin:ring8", "builtin:squat", "200");
    check_noise_free("builtin:ring4", "builtin:wave", "200");
}

#[test]
fn cmu_clip_plays_as_an_adult() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("cmu.mrec");
    let csv = dir.path().join("cmu.csv");
    sim_ok(&[
        "rays",
        "--rig",
        "builtin:ring6",
        "--motion",
        CMU_CLIP,
        "--noise-px",
        "0.2",
        "--out",
        s(&rec),
        "--truth",
        s(&csv),
    ]);
    check_noise_free("builtin:ring6", CMU_CLIP, "400");
    let rows = read_joints_csv(&csv).unwrap();
    // 60 lead-in frames, a 1 s blend, then the 2751 motion frames of the
    // 120 fps clip resampled at 60 fps.
    assert!(rows.len() > 1400, "{} frames", rows.len());
    let m = |r: usize, j: usize| rows[r].joints[j].unwrap();
    let dist = |r: usize, a: usize, b: usize| (m(r, a) - m(r, b)).norm();
    // Heights: standing in the lead-in, and over the whole clip the head
    // reaches an adult's height while the feet touch the floor.
    let head0 = m(0, Joint::Head.index()).z;
    assert!((1.45..2.0).contains(&head0), "lead-in head at {head0:.3} m");
    let top = (0..rows.len())
        .map(|r| m(r, Joint::Head.index()).z)
        .fold(0.0, f64::max);
    assert!((1.45..2.1).contains(&top), "highest head {top:.3} m");
    let lowest_foot = (0..rows.len())
        .map(|r| {
            m(r, Joint::LeftFoot.index())
                .z
                .min(m(r, Joint::RightFoot.index()).z)
        })
        .fold(f64::INFINITY, f64::min);
    assert!(
        (0.0..0.15).contains(&lowest_foot),
        "lowest foot {lowest_foot:.3} m"
    );
    for r in [0, rows.len() / 3, rows.len() / 2, rows.len() - 1] {
        for (a, b, lo, hi) in [
            (
                Joint::LeftShoulder.index(),
                Joint::LeftElbow.index(),
                0.22,
                0.38,
            ),
            (
                Joint::LeftElbow.index(),
                Joint::LeftHand.index(),
                0.18,
                0.32,
            ),
            (
                Joint::RightShoulder.index(),
                Joint::RightElbow.index(),
                0.22,
                0.38,
            ),
            (
                Joint::RightElbow.index(),
                Joint::RightHand.index(),
                0.18,
                0.32,
            ),
            (Joint::LeftKnee.index(), Joint::LeftFoot.index(), 0.33, 0.55),
            (
                Joint::RightKnee.index(),
                Joint::RightFoot.index(),
                0.33,
                0.55,
            ),
            (
                Joint::LeftShoulder.index(),
                Joint::RightShoulder.index(),
                0.28,
                0.50,
            ),
        ] {
            let d = dist(r, a, b);
            assert!((lo..hi).contains(&d), "frame {r}: bone {a}-{b} is {d:.3} m");
        }
    }
    // The lead-in is a T-pose the thesis's matching accepts: feet 25..50 cm
    // apart at the same height, arms out at shoulder height, chest in front
    // of the shoulder line.
    let feet = dist(0, Joint::LeftFoot.index(), Joint::RightFoot.index());
    assert!(
        (0.25..0.50).contains(&feet),
        "lead-in feet {feet:.3} m apart"
    );
    assert!((m(0, Joint::LeftHand.index()).z - m(0, Joint::LeftShoulder.index()).z).abs() < 0.10);
    let shoulders_x =
        (m(0, Joint::LeftShoulder.index()).x + m(0, Joint::RightShoulder.index()).x) / 2.0;
    assert!(
        m(0, Joint::Chest.index()).x > shoulders_x + 0.05,
        "chest in front of the shoulders"
    );
}

/// The T-pose of every built-in motion, facing any direction near the
/// studio centre, shows every marker to at least three cameras of ring6 (the
/// thesis's model matching uses threeway points only), and to three cameras
/// of ring8 anywhere within a metre of the centre.
#[test]
fn every_builtin_motion_starts_in_a_t_pose_seen_by_three_cameras() {
    let ring6 = Rig::load("builtin:ring6").unwrap();
    let ring8 = Rig::load("builtin:ring8").unwrap();
    let c = mimikry_geometry::STUDIO_CENTRE_M;
    let mut cases = Vec::new();
    for yaw in (0..360).step_by(15) {
        cases.push((&ring6, c[0], c[1], f64::from(yaw)));
        cases.push((&ring6, c[0] - 0.2, c[1] + 0.2, f64::from(yaw)));
        cases.push((&ring8, c[0] + 0.6, c[1] - 0.4, f64::from(yaw)));
        cases.push((&ring8, c[0] - 0.8, c[1], f64::from(yaw)));
    }
    for name in Motion::builtin_names() {
        for &(rig, x, y, yaw) in &cases {
            let options = MotionOptions {
                place: mimikry_sim::Placement {
                    x_m: x,
                    y_m: y,
                    yaw_deg: yaw,
                },
                ..MotionOptions::default()
            };
            let motion = Motion::load(&name, None, options).unwrap();
            let m = motion.markers_at_frame(0);
            let feet = (m[Joint::LeftFoot.index()] - m[Joint::RightFoot.index()]).norm();
            assert!((0.25..0.50).contains(&feet), "{name}: feet {feet}");
            let facing = mimikry_sim::motion::facing_yaw(&m).to_degrees();
            let diff = (facing - yaw).rem_euclid(360.0);
            assert!(
                !(1e-6..=360.0 - 1e-6).contains(&diff),
                "{name}: faces {facing}, asked {yaw}"
            );
            assert!(
                (m[Joint::Hip.index()].x - x).abs() < 1e-9
                    && (m[Joint::Hip.index()].y - y).abs() < 1e-9
            );
            let body = Body::from_markers(&m);
            let mut seen = [0; 13];
            for cam in rig.cameras() {
                for (i, _, _) in visible_markers(cam, &m, &body) {
                    seen[i] += 1;
                }
            }
            assert!(
                seen.iter().all(|&n| n >= 3),
                "{name} on {} at ({x:.2}, {y:.2}) yaw {yaw}: cameras per marker {seen:?}",
                rig.source_name
            );
        }
    }
}

#[test]
fn the_torso_hides_markers_from_some_cameras() {
    let rig = Rig::load("builtin:ring6").unwrap();
    let motion = Motion::load("builtin:tpose", None, MotionOptions::default()).unwrap();
    let m = motion.markers_at_frame(0);
    let body = Body::from_markers(&m);
    let chest_seen = rig
        .cameras()
        .iter()
        .filter(|c| {
            visible_markers(c, &m, &body)
                .iter()
                .any(|v| v.0 == Joint::Chest.index())
        })
        .count();
    assert!(
        (2..6).contains(&chest_seen),
        "chest seen by {chest_seen} of 6"
    );
}

#[test]
fn scale_changes_body_size() {
    for (scale, lo, hi) in [(1.5 / 1.75, 1.45, 1.55), (2.0 / 1.75, 1.95, 2.05)] {
        let options = MotionOptions {
            scale,
            ..MotionOptions::default()
        };
        let m = Motion::load("builtin:tpose", None, options)
            .unwrap()
            .markers_at_frame(0);
        let top = m[Joint::Head.index()].z + 0.01;
        assert!(
            (lo..hi).contains(&top),
            "scale {scale}: top of head at {top}"
        );
    }
}

#[test]
fn an_actor_wears_the_markers_off_the_bodys_places_and_wobbling() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, extra: &[&str]| {
        let (out, truth) = (
            dir.path().join(format!("{name}.mrec")),
            dir.path().join(format!("{name}.csv")),
        );
        let mut args = vec![
            "rays",
            "--rig",
            "builtin:ring6",
            "--motion",
            "builtin:walk",
            "--frames",
            "180",
            "--out",
            s(&out),
            "--truth",
            s(&truth),
        ];
        args.extend_from_slice(extra);
        sim_ok(&args);
        truth
    };
    let plain = truth(&write("plain", &[]));
    let worn = truth(&write(
        "worn",
        &["--marker-shift-mm", "30", "--wobble-mm", "3"],
    ));
    let other = truth(&write(
        "other",
        &["--marker-shift-mm", "30", "--wobble-mm", "3", "--seed", "2"],
    ));
    let mut largest: f64 = 0.0;
    for (frame, p) in &plain {
        for (j, (a, b)) in p.iter().zip(&worn[frame]).enumerate() {
            let d = (a - b).norm();
            // Half to all of the 30 mm shift, give or take the 3 mm wobble
            // on each of three axes.
            assert!(
                (0.015 - 0.0052..=0.03 + 0.0052).contains(&d),
                "frame {frame} marker {j}: {d}"
            );
            largest = largest.max(d);
        }
        assert_ne!(
            worn[frame], other[frame],
            "another actor wears them otherwise"
        );
    }
    assert!(largest > 0.025, "{largest}");
    // The wobble moves a marker between frames while the shift does not
    // (frames 10 and 40: the T-pose lead-in, the body still).
    let still = truth(&write("still", &["--marker-shift-mm", "30"]));
    let moved = |t: &std::collections::HashMap<u64, Vec<Point3<f64>>>, f: u64| {
        (t[&f][0] - plain[&f][0]) - (t[&(f + 30)][0] - plain[&(f + 30)][0])
    };
    assert!(
        moved(&still, 10).norm() < 0.0005,
        "the shift stays in the torso's frame"
    );
    assert!(moved(&worn, 10).norm() > 1e-5, "the wobble moves");
    let (o, t) = (dir.path().join("bad.mrec"), dir.path().join("bad.csv"));
    assert_one_line_error(
        &[
            "rays",
            "--rig",
            "builtin:ring6",
            "--motion",
            "builtin:walk",
            "--out",
            s(&o),
            "--truth",
            s(&t),
            "--marker-shift-mm",
            "-5",
        ],
        "--marker-shift-mm",
    );
}

#[test]
fn recordings_are_deterministic_for_a_seed() {
    let dir = tempfile::tempdir().unwrap();
    let run = |name: &str, seed: &str| {
        let rec = dir.path().join(format!("{name}.mrec"));
        let csv = dir.path().join(format!("{name}.csv"));
        sim_ok(&[
            "rays",
            "--rig",
            "builtin:ring4",
            "--motion",
            "builtin:turn",
            "--frames",
            "50",
            "--noise-px",
            "0.3",
            "--dropout",
            "0.05",
            "--ghosts",
            "2",
            "--seed",
            seed,
            "--out",
            s(&rec),
            "--truth",
            s(&csv),
        ]);
        std::fs::read(rec).unwrap()
    };
    assert_eq!(run("a", "7"), run("b", "7"));
    assert_ne!(run("a", "7"), run("c", "8"));
}

#[test]
fn joints_csv_plays_as_a_motion() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("a.mrec");
    let csv = dir.path().join("a.csv");
    sim_ok(&[
        "rays",
        "--rig",
        "builtin:ring6",
        "--motion",
        "builtin:wave",
        "--frames",
        "150",
        "--out",
        s(&rec),
        "--truth",
        s(&csv),
    ]);
    let options = MotionOptions {
        tpose_frames: 0,
        ..MotionOptions::default()
    };
    let replay = Motion::load(s(&csv), None, options).unwrap();
    let rows = read_joints_csv(&csv).unwrap();
    for k in [0u64, 75, 149] {
        let m = replay.markers_at_frame(k);
        for (j, (got, want)) in m.iter().zip(&rows[k as usize].joints).enumerate() {
            assert!((got - want.unwrap()).norm() < 1e-6, "frame {k} joint {j}");
        }
    }
}

/// Intensity-weighted centroid above `background` in a window around `c`.
fn centroid(img: &GreyImage, c: DistortedPx, radius: f64, background: f64) -> DistortedPx {
    let (mut sx, mut sy, mut sw) = (0.0, 0.0, 0.0);
    let reach = radius.ceil() as i64;
    let (cx, cy) = (c.x.round() as i64, c.y.round() as i64);
    for y in cy - reach..=cy + reach {
        for x in cx - reach..=cx + reach {
            if x < 0 || y < 0 || x >= i64::from(img.width) || y >= i64::from(img.height) {
                continue;
            }
            let w = (f64::from(img.get(x as u32, y as u32)) - background).max(0.0);
            sx += w * x as f64;
            sy += w * y as f64;
            sw += w;
        }
    }
    DistortedPx {
        x: sx / sw,
        y: sy / sw,
    }
}

fn check_frames(noise: &str, background: f64, limit_px: f64, rms_limit_px: f64) {
    let dir = tempfile::tempdir().unwrap();
    let out: PathBuf = dir.path().join("frames");
    sim_ok(&[
        "frames",
        "--rig",
        "builtin:ring6",
        "--camera",
        "cam2",
        "--motion",
        "builtin:walk",
        "--frames",
        "6",
        "--tpose-frames",
        "3",
        "--sensor-noise",
        noise,
        "--out",
        s(&out),
    ]);
    let blobs = std::fs::read_to_string(out.join("blobs.csv")).unwrap();
    let mut lines = blobs.lines();
    assert_eq!(lines.next(), Some("file,x_px,y_px,area_px,mean_intensity"));
    let rows: Vec<(String, f64, f64, f64)> = lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (
                f[0].to_string(),
                f[1].parse().unwrap(),
                f[2].parse().unwrap(),
                f[3].parse().unwrap(),
            )
        })
        .collect();
    assert!(rows.len() >= 6 * 6, "{} blobs", rows.len());
    let (mut worst, mut sq, mut n) = (0.0f64, 0.0, 0);
    for (file, x, y, area) in &rows {
        let r = (area / std::f64::consts::PI).sqrt();
        let window = r + 3.5;
        // Markers closer than two windows disturb each other's centroid.
        let crowded = rows.iter().any(|o| {
            &o.0 == file
                && (o.1 != *x || o.2 != *y)
                && (o.1 - x).hypot(o.2 - y) < 2.0 * window + 2.0
        });
        if crowded {
            continue;
        }
        let img = GreyImage::read_pgm(&out.join(file)).unwrap();
        let c = centroid(&img, DistortedPx { x: *x, y: *y }, window, background);
        let e = (c.x - x).hypot(c.y - y);
        worst = worst.max(e);
        sq += e * e;
        n += 1;
    }
    assert!(n >= 30, "only {n} isolated blobs");
    let rms = (sq / f64::from(n)).sqrt();
    assert!(
        worst < limit_px,
        "noise {noise}: worst centroid error {worst:.4} px (rms {rms:.4})"
    );
    assert!(
        rms < rms_limit_px,
        "noise {noise}: rms centroid error {rms:.4} px"
    );
}

#[test]
fn rendered_blobs_are_where_blobs_csv_says() {
    // Noise-free: background exactly 12.
    check_frames("0", 12.0, 0.05, 0.02);
    // Default sensor noise (2 grey levels): weigh only clearly bright pixels.
    check_frames("2", 12.0 + 3.0 * 2.0, 0.10, 0.05);
}

#[test]
fn board_writes_image_pose_and_corners() {
    let dir = tempfile::tempdir().unwrap();
    let img = dir.path().join("floor.pgm");
    sim_ok(&[
        "board",
        "--rig",
        "builtin:ring6",
        "--camera",
        "cam1",
        "--board",
        "11x8",
        "--square-mm",
        "121",
        "--out",
        s(&img),
    ]);
    let image = GreyImage::read_pgm(&img).unwrap();
    assert_eq!((image.width, image.height), (1640, 1232));
    let pose = mimikry_geometry::PoseFile::read(&dir.path().join("floor.pose.toml")).unwrap();
    let rig = Rig::load("builtin:ring6").unwrap();
    let truth = rig.camera("cam1").unwrap().centre_m();
    let c = pose.camera_centre_mm;
    assert!((c[0] / 1000.0 - truth.x).abs() < 1e-9 && (c[2] / 1000.0 - truth.z).abs() < 1e-9);
    let corners = std::fs::read_to_string(dir.path().join("floor.corners.csv")).unwrap();
    assert_eq!(corners.lines().count(), 1 + 88);
    // Black and white squares are both there.
    let dark = image.data.iter().filter(|&&v| v < 60).count();
    let bright = image.data.iter().filter(|&&v| v > 180).count();
    assert!(
        dark > 10_000 && bright > 10_000,
        "dark {dark}, bright {bright}"
    );

    let views = dir.path().join("views");
    sim_ok(&[
        "board",
        "--rig",
        "builtin:ring6",
        "--camera",
        "cam3",
        "--board",
        "8x5",
        "--square-mm",
        "30",
        "--pose",
        "random",
        "--views",
        "3",
        "--out",
        s(&views),
    ]);
    for v in 1..=3 {
        assert!(views.join(format!("view_{v:03}.pgm")).exists());
        let corners =
            std::fs::read_to_string(views.join(format!("view_{v:03}.corners.csv"))).unwrap();
        assert_eq!(corners.lines().count(), 1 + 40);
    }
}

fn assert_one_line_error(args: &[&str], needle: &str) {
    let out = sim(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{args:?}: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "one line: {stderr}");
    assert!(
        stderr.contains(needle),
        "{stderr:?} should mention {needle:?}"
    );
}

#[test]
fn bad_input_is_one_clear_line() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o.mrec");
    let truth = dir.path().join("o.csv");
    let o = s(&out);
    let t = s(&truth);
    assert_one_line_error(
        &[
            "rays",
            "--rig",
            "builtin:ring6",
            "--motion",
            "/nonexistent.bvh",
            "--out",
            o,
            "--truth",
            t,
        ],
        "/nonexistent.bvh",
    );
    let junk = dir.path().join("junk.bvh");
    std::fs::write(&junk, "HIERARCHY\nROOT Hips\n{ OFFSET 0 0\n").unwrap();
    assert_one_line_error(
        &[
            "rays",
            "--rig",
            "builtin:ring6",
            "--motion",
            s(&junk),
            "--out",
            o,
            "--truth",
            t,
        ],
        "junk.bvh",
    );
    let map = dir.path().join("map.toml");
    std::fs::write(
        &map,
        mimikry_sim::bvh::CMU_MARKER_MAP.replace("\"LeftForeArm\"", "\"LeftElbow\""),
    )
    .unwrap();
    assert_one_line_error(
        &[
            "rays",
            "--rig",
            "builtin:ring6",
            "--motion",
            CMU_CLIP,
            "--marker-map",
            s(&map),
            "--out",
            o,
            "--truth",
            t,
        ],
        "LeftElbow",
    );
    let rig = dir.path().join("rig.toml");
    std::fs::write(&rig, "[[camera]]\nname = \"a\"\nwidth = 640\n").unwrap();
    assert_one_line_error(
        &[
            "rays",
            "--rig",
            s(&rig),
            "--motion",
            "builtin:walk",
            "--out",
            o,
            "--truth",
            t,
        ],
        "rig.toml",
    );
    assert_one_line_error(
        &[
            "rays",
            "--rig",
            "builtin:ring6",
            "--motion",
            "builtin:dance",
            "--out",
            o,
            "--truth",
            t,
        ],
        "builtin:walk",
    );
    assert_one_line_error(
        &[
            "rays",
            "--rig",
            "builtin:ring6",
            "--motion",
            "builtin:walk",
            "--out",
            "/nonexistent/dir/x.mrec",
            "--truth",
            t,
        ],
        "/nonexistent/dir/x.mrec",
    );
    assert_one_line_error(
        &[
            "board",
            "--rig",
            "builtin:ring6",
            "--camera",
            "cam9",
            "--out",
            o,
        ],
        "cam9",
    );
    assert_one_line_error(
        &[
            "board",
            "--rig",
            "builtin:ring6",
            "--camera",
            "cam1",
            "--board",
            "11",
            "--out",
            o,
        ],
        "--board",
    );
    let csv = dir.path().join("bad.csv");
    std::fs::write(&csv, "frame,time\n1,0\n").unwrap();
    assert_one_line_error(
        &[
            "rays",
            "--rig",
            "builtin:ring6",
            "--motion",
            s(&csv),
            "--out",
            o,
            "--truth",
            t,
        ],
        "bad.csv",
    );
}

#[test]
fn help_documents_every_command() {
    for cmd in ["rays", "frames", "board"] {
        let out = sim(&[cmd, "--help"]);
        assert!(out.status.success());
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(
            text.contains("--rig") && text.contains("--out"),
            "{cmd}: {text}"
        );
    }
}
