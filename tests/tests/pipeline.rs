//! The studio without hardware, binary to binary: `mimikry-sim rays` writes a
//! recording of the CMU clip and its truth, `beholder replay` turns it into
//! joints, and the joints match the truth.

use std::process::Command;

use mimikry_sim::joints_csv::read_joints_csv;
use mimikry_system_tests::{binary, run_ok};

#[test]
fn simulated_take_to_joints() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("cmu.mrec");
    let truth = dir.path().join("truth.csv");
    let joints = dir.path().join("joints.csv");
    run_ok(
        Command::new(binary("mimikry-sim"))
            .args([
                "rays",
                "--rig",
                "builtin:ring6",
                "--motion",
                "/usr/share/assimp/models/BVH/01_01.bvh",
            ])
            .args(["--place", "-0.295,0.4235,0", "--noise-px", "0.2", "--out"])
            .arg(&rec)
            .arg("--truth")
            .arg(&truth),
    );
    run_ok(
        Command::new(binary("beholder"))
            .arg("replay")
            .arg(&rec)
            .arg("--joints")
            .arg(&joints),
    );
    let rows = read_joints_csv(&joints).unwrap();
    let truth = read_joints_csv(&truth).unwrap();
    assert_eq!(rows.len(), truth.len());
    let (mut sq, mut n, mut tracked) = (0.0, 0u32, 0);
    for (r, t) in rows.iter().zip(&truth) {
        // Scored inside the 2 m x 2 m cylinder around the studio centre,
        // where the rig is designed to see every marker; the clip jumps
        // 3.5 m forward and back and leaves it for a while.
        let inside = t.joints.iter().all(|p| {
            let p = p.unwrap();
            (p.x - 0.605).hypot(p.y - 0.4235) <= 1.0 && p.z <= 2.0
        });
        if !inside || r.state.as_deref() != Some("tracking") {
            continue;
        }
        tracked += 1;
        for j in 0..13 {
            if r.measured.unwrap()[j] {
                let e = (r.joints[j].unwrap() - t.joints[j].unwrap()).norm();
                assert!(e < 0.03, "frame {} joint {j}: {:.1} mm", r.frame, e * 1e3);
                sq += e * e;
                n += 1;
            }
        }
    }
    let rms = (sq / f64::from(n)).sqrt() * 1e3;
    println!("CMU 01_01: {tracked} tracked, {n} measured joints, rms {rms:.3} mm");
    assert!(
        tracked > 550,
        "tracked {tracked} frames inside the cylinder"
    );
    assert!(rms < 1.0);
}
