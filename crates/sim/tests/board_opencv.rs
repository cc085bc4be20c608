//! The rendered floor target, fed to OpenCV's chessboard detector (an
//! independent implementation, through `opencv-python-headless`), gives
//! corners within 0.1 px on average and 0.3 px at worst of their true
//! projections, for every camera of every built-in rig.
//!
//! Needs Python with `cv2` and `numpy` (`.ci/run` installs them into a
//! virtualenv and points `MIMIKRY_PYTHON` at it).

use std::path::PathBuf;
use std::process::Command;

/// The interpreter with the checkers' packages: `$MIMIKRY_PYTHON` (set by
/// `.ci/run`) or `python3`.
fn python() -> String {
    std::env::var("MIMIKRY_PYTHON").unwrap_or_else(|_| "python3".into())
}

fn checker() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/python/check_board_corners.py")
}

#[test]
fn opencv_finds_the_floor_target_corners_where_they_are() {
    let dir = tempfile::tempdir().unwrap();
    let mut report = Vec::new();
    for rig_name in mimikry_geometry::BUILTIN_RIGS {
        let rig = mimikry_geometry::builtin_rig(rig_name).unwrap();
        for cam in rig.cameras() {
            let image = dir.path().join(format!("{rig_name}-{}.pgm", cam.name));
            let status = Command::new(env!("CARGO_BIN_EXE_mimikry-sim"))
                .args([
                    "board",
                    "--rig",
                    &format!("builtin:{rig_name}"),
                    "--camera",
                    &cam.name,
                ])
                .args(["--board", "11x8", "--square-mm", "121", "--out"])
                .arg(&image)
                .output()
                .unwrap();
            assert!(
                status.status.success(),
                "{}",
                String::from_utf8_lossy(&status.stderr)
            );
            let out = Command::new(python())
                .arg(checker())
                .arg(&image)
                .arg("11x8")
                .output()
                .expect("Python runs (set MIMIKRY_PYTHON to one with opencv-python-headless and numpy, or run .ci/run)");
            let stdout = String::from_utf8_lossy(&out.stdout).to_string();
            assert!(
                out.status.success(),
                "{rig_name} {}: {stdout}{}",
                cam.name,
                String::from_utf8_lossy(&out.stderr)
            );
            let v: Vec<f64> = stdout
                .split_whitespace()
                .map(|s| s.parse().unwrap())
                .collect();
            report.push(format!(
                "{rig_name} {}: mean {:.3} px, max {:.3} px (window {})",
                cam.name, v[0], v[1], v[2]
            ));
            assert!(
                v[0] <= 0.1 && v[1] <= 0.3,
                "{rig_name} {}: mean {} px, max {} px",
                cam.name,
                v[0],
                v[1]
            );
        }
    }
    println!("{}", report.join("\n"));
}
