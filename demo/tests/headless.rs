//! `mimikry-demo --headless --rays --rate 30`: the whole studio of
//! ray-level spotters (free-running Pi cameras v2, aligned) on
//! loopback, driven as a user would, a status line a second, the accuracy
//! at the end, and no process left behind.

use std::process::Command;

#[test]
fn a_short_headless_demo_tracks_and_leaves_nothing_running() {
    let dir = tempfile::tempdir().expect("a directory");
    let bin_dir = std::path::Path::new(env!("CARGO_BIN_EXE_mimikry-demo"))
        .parent()
        .expect("target dir")
        .to_path_buf();
    let out = Command::new(env!("CARGO_BIN_EXE_mimikry-demo"))
        .args([
            "--headless",
            "--rays",
            // The cameras (free-running Pi cameras v2) at the trigger rate.
            // With triggers at 60 Hz and cameras at 40 fps, two runs in
            // three put a foot 388 mm off in one frame (an open defect of
            // the alignment at rates that differ; RMS 5 mm).
            "--rate",
            "30",
            "--seconds",
            "8",
            "--base-port",
            "17320",
        ])
        .arg("--bin-dir")
        .arg(&bin_dir)
        .arg("--run-dir")
        .arg(dir.path())
        .output()
        .expect("the demo runs");
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(out.status.success(), "{text}\n{err}");
    let status_lines = text.lines().filter(|l| l.starts_with("t=")).count();
    assert!(status_lines >= 6, "{status_lines} status lines:\n{text}");
    assert!(
        text.lines()
            .any(|l| l.starts_with("t=") && l.contains("tracking")),
        "{text}"
    );
    let accuracy = text
        .lines()
        .find(|l| l.starts_with("accuracy against the simulation's truth"))
        .unwrap_or_else(|| panic!("no accuracy line:\n{text}"));
    let rms: f64 = accuracy
        .split("RMS ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or(f64::MAX);
    assert!(rms <= 1.5, "{accuracy}");
    assert!(text.contains("every process stopped"), "{text}");
    // Nothing of this run is left: no process has the run directory as its
    // working directory any more.
    let dir_s = dir.path().display().to_string();
    for entry in std::fs::read_dir("/proc")
        .expect("/proc")
        .filter_map(Result::ok)
    {
        if let Ok(cwd) = std::fs::read_link(entry.path().join("cwd")) {
            assert!(
                cwd.display().to_string() != dir_s,
                "process {:?} is still running",
                entry.file_name()
            );
        }
    }
}
