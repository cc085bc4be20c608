//! `beholder replay` and `beholder rays-csv` through the real binary, on
//! recordings from the virtual studio.

#![expect(clippy::unwrap_used, reason = "test fixtures fail loudly")]

use std::path::Path;
use std::process::Command;

use mimikry_geometry::Rig;
use mimikry_sim::joints_csv::read_joints_csv;
use mimikry_sim::rays::{RayOptions, write_ray_recording};
use mimikry_sim::{Motion, MotionOptions};

fn beholder(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_beholder"))
        .args(args)
        .output()
        .expect("beholder runs")
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn record(
    dir: &Path,
    motion: &str,
    frames: Option<u64>,
) -> (std::path::PathBuf, std::path::PathBuf) {
    let rig = Rig::load("builtin:ring6").unwrap();
    let motion = Motion::load(motion, None, MotionOptions::default()).unwrap();
    let rec = dir.join("take.mrec");
    let truth = dir.join("truth.csv");
    let options = RayOptions {
        noise_px: 0.2,
        ..RayOptions::default()
    };
    write_ray_recording(&rig, &motion, frames, &options, &rec, &truth).unwrap();
    (rec, truth)
}

#[test]
fn replay_writes_the_joints_csv_of_the_take() {
    let dir = tempfile::tempdir().unwrap();
    let (rec, truth) = record(dir.path(), "builtin:wave", Some(400));
    let joints = dir.path().join("joints.csv");
    let debug = dir.path().join("debug");
    let out = beholder(&[
        "replay",
        s(&rec),
        "--joints",
        s(&joints),
        "--debug",
        s(&debug),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&joints).unwrap();
    let header = text.lines().next().unwrap();
    assert!(header.starts_with("frame,time_s,state,measured,head_x,head_y,head_z,chest_x"));
    assert!(header.ends_with("right_foot_x,right_foot_y,right_foot_z"));
    let rows = read_joints_csv(&joints).unwrap();
    let truth = read_joints_csv(&truth).unwrap();
    assert_eq!(rows.len(), 400);
    let mut sq = 0.0;
    let mut n = 0;
    for (r, t) in rows.iter().zip(&truth) {
        assert_eq!(r.frame, t.frame);
        assert!(
            (r.time_s - t.time_s).abs() < 1e-6,
            "time {} vs {}",
            r.time_s,
            t.time_s
        );
        assert_eq!(r.state.as_deref(), Some("tracking"), "frame {}", r.frame);
        let measured = r.measured.unwrap();
        for (j, &m) in measured.iter().enumerate() {
            if m {
                let e = (r.joints[j].unwrap() - t.joints[j].unwrap()).norm();
                assert!(e < 0.01, "frame {} joint {j}: {e} m", r.frame);
                sq += e * e;
                n += 1;
            }
        }
    }
    let rms_mm = (sq / f64::from(n)).sqrt() * 1e3;
    println!("replay: {n} measured joints, rms {rms_mm:.3} mm");
    assert!(rms_mm < 0.8);
    let inter = std::fs::read_to_string(debug.join("intersections.csv")).unwrap();
    assert!(inter.lines().count() > 400 * 10);
}

#[test]
fn unknown_joints_are_empty_cells_before_matching() {
    // A take in which no marker is ever detected: matching never succeeds,
    // every joint stays unknown and its cells empty.
    let dir = tempfile::tempdir().unwrap();
    let rig = Rig::load("builtin:ring6").unwrap();
    let motion = Motion::load("builtin:tpose", None, MotionOptions::default()).unwrap();
    let rec = dir.path().join("dark.mrec");
    let truth = dir.path().join("truth.csv");
    let options = RayOptions {
        dropout: 1.0,
        ..RayOptions::default()
    };
    write_ray_recording(&rig, &motion, Some(5), &options, &rec, &truth).unwrap();
    let joints = dir.path().join("joints.csv");
    let out = beholder(&["replay", s(&rec), "--joints", s(&joints)]);
    assert!(out.status.success());
    let text = std::fs::read_to_string(&joints).unwrap();
    let rows: Vec<&str> = text.lines().skip(1).collect();
    assert_eq!(rows.len(), 5);
    for row in rows {
        assert!(row.contains(",matching,0000000000000"), "{row}");
        assert!(row.ends_with(&",".repeat(39)), "{row}");
    }
}

#[test]
fn rays_csv_lists_every_ray() {
    let dir = tempfile::tempdir().unwrap();
    let (rec, _) = record(dir.path(), "builtin:tpose", Some(10));
    let out_csv = dir.path().join("rays.csv");
    let out = beholder(&["rays-csv", s(&rec), s(&out_csv)]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&out_csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("frame,spotter_id,ox_mm,oy_mm,oz_mm,dx,dy,dz")
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert!(rows.len() > 10 * 40);
    for r in &rows {
        assert!((1.0..=10.0).contains(&r[0]) && (1.0..=6.0).contains(&r[1]));
        assert!(
            (r[2].hypot(r[3]) - 0.0).abs() > 1000.0,
            "camera centres are metres from the origin"
        );
        assert!(((r[5] * r[5] + r[6] * r[6] + r[7] * r[7]).sqrt() - 1.0).abs() < 1e-6);
    }
}

#[test]
fn truncated_and_corrupt_recordings() {
    let dir = tempfile::tempdir().unwrap();
    let (rec, _) = record(dir.path(), "builtin:tpose", Some(50));
    let bytes = std::fs::read(&rec).unwrap();
    // Cut in the middle of a record: the complete frames are used, the cut reported.
    let cut = dir.path().join("cut.mrec");
    std::fs::write(&cut, &bytes[..bytes.len() - 37]).unwrap();
    let joints = dir.path().join("j.csv");
    let out = beholder(&["replay", s(&cut), "--joints", s(&joints)]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("file ends inside record"), "{stderr}");
    assert_eq!(read_joints_csv(&joints).unwrap().len(), 50);
    // Garbage in the middle: an error naming the byte offset, or skipped.
    let mut bad = bytes.clone();
    let mid = bytes.len() / 2;
    bad[mid..mid + 8].copy_from_slice(b"garbage!");
    let badp = dir.path().join("bad.mrec");
    std::fs::write(&badp, &bad).unwrap();
    let out = beholder(&["replay", s(&badp), "--joints", s(&joints)]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        stderr.contains("at byte") && !stderr.contains("panicked"),
        "{stderr}"
    );
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    let out = beholder(&["replay", s(&badp), "--joints", s(&joints), "--skip-corrupt"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Not a recording at all.
    let out = beholder(&[
        "replay",
        s(&joints),
        "--joints",
        s(&dir.path().join("x.csv")),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1));
    assert!(stderr.contains("not a Mimikry recording"), "{stderr}");
}

#[test]
fn print_default_config_is_a_valid_config() {
    let out = beholder(&["print-default-config"]);
    assert!(out.status.success());
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("b.toml");
    std::fs::write(&path, &out.stdout).unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    for key in [
        "spotters_bind",
        "trigger_rate_hz",
        "frame_deadline_ms",
        "threeway_threshold_m",
        "segment_tolerance_m",
    ] {
        assert!(text.contains(key), "{key} missing");
    }
    let out = beholder(&[
        "replay",
        "/nonexistent.mrec",
        "--joints",
        "/tmp/x.csv",
        "--config",
        s(&path),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("/nonexistent.mrec"), "{stderr}");
    std::fs::write(&path, "[timing]\nrate = 5\n").unwrap();
    let out = beholder(&[
        "replay",
        "/nonexistent.mrec",
        "--joints",
        "/tmp/x.csv",
        "--config",
        s(&path),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("rate") && stderr.contains("b.toml"),
        "{stderr}"
    );
}

#[test]
fn the_labeller_is_chosen_by_flag_or_config_and_a_wrong_name_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    // A kick on four cameras, 5 % of the markers missed: the thesis's
    // nearest neighbour and the predictive tracker label it differently.
    let rig = Rig::load("builtin:ring4").unwrap();
    let motion = Motion::load("builtin:kick", None, MotionOptions::default()).unwrap();
    let rec = dir.path().join("take.mrec");
    let options = RayOptions {
        noise_px: 0.2,
        dropout: 0.05,
        ..RayOptions::default()
    };
    let truth = dir.path().join("truth.csv");
    write_ray_recording(&rig, &motion, Some(400), &options, &rec, &truth).unwrap();
    let run = |name: &str, extra: &[&str]| {
        let joints = dir.path().join(format!("{name}.csv"));
        let mut args = vec!["replay", s(&rec), "--joints", s(&joints)];
        args.extend_from_slice(extra);
        let out = beholder(&args);
        assert!(
            out.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        std::fs::read(&joints).unwrap()
    };
    let config = |name: &str, text: &str| {
        let path = dir.path().join(format!("{name}.toml"));
        std::fs::write(&path, text).unwrap();
        path
    };
    let predictive = run("default", &[]);
    let by_flag = run("flag", &["--labeller", "nearest"]);
    let key = config("key", "[processing.tracking]\nlabeller = \"nearest\"\n");
    let by_key = run("key", &["--config", s(&key)]);
    // Configs written before the labeller had its name keep working.
    let old = config("old", "[processing.tracking]\nmethod = \"nearest\"\n");
    let by_old_key = run("old", &["--config", s(&old)]);
    // The flag wins over the config.
    let over = run("over", &["--config", s(&key), "--labeller", "predictive"]);
    assert_ne!(predictive, by_flag, "--labeller nearest changed nothing");
    assert_eq!(by_flag, by_key);
    assert_eq!(by_flag, by_old_key);
    assert_eq!(predictive, over);
    let joints = dir.path().join("bad.csv");
    let out = beholder(&[
        "replay",
        s(&rec),
        "--joints",
        s(&joints),
        "--labeller",
        "skeletal",
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("skeletal") && stderr.contains("predictive, nearest"),
        "{stderr}"
    );
    let bad = config("bad", "[processing.tracking]\nlabeller = \"skeletal\"\n");
    let out = beholder(&[
        "replay",
        s(&rec),
        "--joints",
        s(&joints),
        "--config",
        s(&bad),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("bad.toml") && stderr.contains("skeletal"),
        "{stderr}"
    );
}

#[test]
fn a_missing_recording_is_one_line_naming_it_and_its_cause_once() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.mrec");
    let joints = dir.path().join("joints.csv");
    let out = beholder(&["replay", s(&missing), "--joints", s(&joints)]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(stderr.contains(s(&missing)), "{stderr}");
    // The OS's words once (they were said twice, by the error and its cause).
    let os = std::fs::File::open(&missing).unwrap_err().to_string();
    assert_eq!(stderr.matches(os.as_str()).count(), 1, "{stderr}");
}
