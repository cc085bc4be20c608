//! The BVH export imported by Blender's own importer (File > Import >
//! Motion Capture (.bvh), run headless by `tests/python/check_blender_bvh.py`
//! inside Blender's Python), with the settings a user should choose: Scale 0.01,
//! Forward -Z, Up Y, Rotation Euler (Native), Start Frame 1, Update Scene
//! FPS and Update Scene Duration on, Scale FPS and Loop off. Every
//! marker-anchored pose bone's head, in world space at every frame, is held
//! against (a) the BVH's own forward kinematics (a small parser and FK in
//! the script, independent of Blender and of our Rust), which proves the
//! settings put the armature where the file means it (our world frame, Z up,
//! metres), and (b) the joints CSV of the same take, which the BVH's fixed
//! bones do not reproduce exactly (measured and held).
//!
//! Where `blender` is not on PATH the test says so in one line and passes.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use mimikry_sim::rays::{RayOptions, write_ray_recording};
use mimikry_sim::{Motion, MotionOptions};
use mimikry_system_tests::{GroupKillOnDrop, binary, run_ok};

/// (a): Blender's joints against the BVH's own FK. Measured 0.0011 mm
/// (Blender's single-precision matrices).
const FK_TOLERANCE_MM: f64 = 0.5;

/// (b): Blender's joints against the joints CSV, the walk below: measured
/// worst 3.41 mm (right knee), mean 0.628 mm over 7629 measured joints
/// (the same as `check_bvh.py` finds with bvhio: the BVH's bones keep their
/// length, the markers' distances do not); the same since the skeleton is
/// given the placed joints (2026-12-25). Held at the measured + 20 %.
const CSV_MAX_MM: f64 = 3.41 * 1.2;
const CSV_MEAN_MM: f64 = 0.628 * 1.2;

/// An executable file `name` in one of PATH's directories.
fn on_path(name: &str) -> Option<PathBuf> {
    use std::os::unix::fs::PermissionsExt;
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|dir| dir.join(name))
        .find(|p| {
            p.metadata()
                .is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
        })
}

/// The `key=value` numbers of the script's `RESULT` line.
fn result_value(stdout: &str, key: &str) -> f64 {
    let line = stdout
        .lines()
        .rev()
        .find(|l| l.starts_with("RESULT "))
        .unwrap_or_else(|| panic!("no RESULT line in Blender's output:\n{stdout}"));
    line.split_whitespace()
        .find_map(|kv| kv.strip_prefix(key)?.strip_prefix('='))
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no {key} in {line}"))
}

/// Runs Blender headless on `script` with `args` (killed after `timeout`);
/// returns its exit success and stdout.
fn run_blender(
    blender: &Path,
    dir: &Path,
    script: &Path,
    args: &[&Path],
    timeout: Duration,
) -> (bool, String, String) {
    let (out, err) = (dir.join("blender.out"), dir.join("blender.err"));
    let mut child = GroupKillOnDrop::spawn(
        Command::new(blender)
            .args([
                "--background",
                "--factory-startup",
                "--python-exit-code",
                "1",
            ])
            .arg("--python")
            .arg(script)
            .arg("--")
            .args(args)
            .args(["--fk-tolerance-mm", &FK_TOLERANCE_MM.to_string()])
            .current_dir(dir)
            .stdout(std::fs::File::create(&out).expect("Blender's stdout file"))
            .stderr(std::fs::File::create(&err).expect("Blender's stderr file")),
    )
    .unwrap_or_else(|e| panic!("{} does not start: {e}", blender.display()));
    let status = child
        .wait_for(timeout)
        .expect("waiting for Blender")
        .unwrap_or_else(|| panic!("Blender still running after {timeout:?}"));
    let read = |p: &Path| std::fs::read_to_string(p).unwrap_or_default();
    (status.success(), read(&out), read(&err))
}

#[test]
fn blenders_own_importer_puts_the_bvh_where_our_joints_are() {
    let Some(blender) = on_path("blender") else {
        // Straight to stderr, past the test harness's capture: seen in every
        // `cargo test` run, not only with --nocapture.
        use std::io::Write;
        writeln!(
            std::io::stderr(),
            "blender not installed: the Blender import check is skipped; apt-get install blender"
        )
        .ok();
        return;
    };
    let started = Instant::now();
    let dir = tempfile::tempdir().expect("a temporary directory");
    let rig = mimikry_geometry::Rig::load("builtin:ring6").expect("ring6");
    let motion = Motion::load("builtin:walk", None, MotionOptions::default()).expect("walk");
    let (rec, truth) = (dir.path().join("take.mrec"), dir.path().join("truth.csv"));
    let options = RayOptions {
        noise_px: 0.2,
        ..RayOptions::default()
    };
    write_ray_recording(&rig, &motion, Some(600), &options, &rec, &truth).expect("a recording");
    let (joints, bvh) = (dir.path().join("joints.csv"), dir.path().join("take.bvh"));
    run_ok(
        Command::new(binary("beholder"))
            .arg("replay")
            .arg(&rec)
            .arg("--joints")
            .arg(&joints)
            .arg("--bvh")
            .arg(&bvh),
    );
    let recorded = started.elapsed();

    let script = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("python")
        .join("check_blender_bvh.py");
    let per_frame = dir.path().join("per_frame.csv");
    let (ok, stdout, stderr) = run_blender(
        &blender,
        dir.path(),
        &script,
        &[&bvh, &joints, Path::new("--per-frame"), &per_frame],
        Duration::from_secs(120),
    );
    // Blender's own chatter ("Blender 3.4.1", "parsing bvh ...") stays out.
    for line in stdout
        .lines()
        .filter(|l| !(l.starts_with("Blender ") || l.starts_with('\t') || l.trim().is_empty()))
    {
        println!("blender: {line}");
    }
    assert!(
        ok,
        "{} with check_blender_bvh.py failed:\n{stdout}\n{stderr}",
        blender.display()
    );
    let frames = result_value(&stdout, "frames");
    let fk_max = result_value(&stdout, "fk_max_mm");
    let csv_max = result_value(&stdout, "csv_max_mm");
    let csv_mean = result_value(&stdout, "csv_mean_mm");
    assert!(frames >= 500.0, "{frames} BVH frames of a 600-frame take");
    assert!(
        std::fs::read_to_string(&per_frame)
            .expect("the per-frame CSV")
            .lines()
            .count()
            == frames as usize + 1,
        "one per-frame row a BVH frame"
    );
    println!("(a) Blender against the BVH's FK: worst {fk_max:.4} mm (bound {FK_TOLERANCE_MM} mm)");
    println!(
        "(b) Blender against the joints CSV: worst {csv_max:.3} mm (bound {CSV_MAX_MM:.3} mm), \
         mean {csv_mean:.3} mm (bound {CSV_MEAN_MM:.3} mm)"
    );
    assert!(fk_max <= FK_TOLERANCE_MM, "(a) {fk_max} mm");
    assert!(
        csv_max <= CSV_MAX_MM,
        "(b) worst {csv_max} mm, above {CSV_MAX_MM} mm"
    );
    assert!(
        csv_mean <= CSV_MEAN_MM,
        "(b) mean {csv_mean} mm, above {CSV_MEAN_MM} mm"
    );
    println!(
        "take and replay {:.1} s, Blender {:.1} s",
        recorded.as_secs_f64(),
        (started.elapsed() - recorded).as_secs_f64()
    );
}
