//! Matching as people stand: T-poses with stances of 20 to 80 cm, arms
//! level or up to 25 degrees below horizontal with the elbows a little
//! bent, and the A-pose (arms 30 to 50 degrees down) when configured; every
//! facing in 30 degree steps, bodies of 1.50 to 2.00 m. The matcher gets
//! the 13 marker positions of the virtual actor (up to 1 mm of noise, in a
//! shuffled order) and must label every one right.

use mimikry_body::Joint;
use mimikry_reconstruction::matching::match_tpose;
use mimikry_reconstruction::{MatchConfig, MatchFailure, StartPose};
use mimikry_sim::body::BodyPose;
use nalgebra::{Point3, Vector3};

/// The actor standing with feet `stance_m` apart, arms `arm_down_deg`
/// below horizontal, elbows bent `elbow_deg`, facing `yaw_deg`.
fn standing(
    stance_m: f64,
    arm_down_deg: f64,
    elbow_deg: f64,
    yaw_deg: f64,
    height_m: f64,
) -> [Point3<f64>; 13] {
    let mut pose = BodyPose::tpose();
    pose.yaw = yaw_deg.to_radians();
    pose.root_m = [0.8, 0.6];
    for arm in &mut pose.arms {
        arm.abduction = (90.0 - arm_down_deg).to_radians();
        arm.elbow_flexion = elbow_deg.to_radians();
    }
    // The leg spread that puts the feet `stance_m` apart (bisection).
    let feet = |abduction: f64| {
        let mut p = pose;
        for leg in &mut p.legs {
            leg.abduction = abduction;
        }
        let m = p.markers(height_m);
        (m[Joint::LeftFoot.index()] - m[Joint::RightFoot.index()]).norm()
    };
    let (mut lo, mut hi) = (-0.3f64, 0.8f64);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if feet(mid) < stance_m {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    for leg in &mut pose.legs {
        leg.abduction = lo;
    }
    let mut m = pose.markers(height_m);
    // Standing on the floor: the lower foot at 5 cm (the marker's height).
    let floor = m[Joint::LeftFoot.index()]
        .z
        .min(m[Joint::RightFoot.index()].z)
        - 0.05;
    for (j, p) in m.iter_mut().enumerate() {
        p.z -= floor;
        // Deterministic noise up to 1 mm per axis.
        let k = j as f64 + stance_m * 7.0 + yaw_deg * 0.01 + height_m;
        *p += Vector3::new((k * 12.9898).sin(), (k * 78.233).sin(), (k * 37.719).sin()) * 1e-3;
    }
    m
}

/// Matches `markers` presented in a shuffled order; the joint each index
/// was given, or the failure.
fn matched(markers: &[Point3<f64>; 13], cfg: &MatchConfig) -> Result<Vec<usize>, MatchFailure> {
    let order = [7, 2, 12, 0, 9, 4, 11, 1, 6, 3, 10, 5, 8];
    let points: Vec<Point3<f64>> = order.iter().map(|&j| markers[j]).collect();
    let ids = match_tpose(&points, cfg)?;
    Ok(ids.values().map(|&i| order[i]).collect())
}

fn check(name: &str, cfg: &MatchConfig, stances: &[f64], arms: &[(f64, f64)]) {
    for &stance in stances {
        for &(down, elbow) in arms {
            for yaw in (0..360).step_by(30) {
                for height in [1.50, 1.75, 2.00] {
                    let m = standing(stance, down, elbow, f64::from(yaw), height);
                    let what = format!(
                        "{name}: stance {stance} m, arms {down} deg down, elbows {elbow} deg, facing {yaw}, {height} m"
                    );
                    match matched(&m, cfg) {
                        Ok(joints) => assert_eq!(joints, (0..13).collect::<Vec<_>>(), "{what}"),
                        Err(f) => panic!("{what}: {}", f.explain()),
                    }
                }
            }
        }
    }
}

#[test]
fn t_poses_as_people_stand_them_are_matched() {
    check(
        "T-pose",
        &MatchConfig::default(),
        &[0.20, 0.35, 0.50, 0.65, 0.80],
        &[(0.0, 0.0), (10.0, 10.0), (25.0, 10.0), (25.0, 0.0)],
    );
}

#[test]
fn the_a_pose_is_matched_when_configured() {
    let cfg = MatchConfig {
        pose: StartPose::APose,
        ..MatchConfig::default()
    };
    check(
        "A-pose",
        &cfg,
        &[0.25, 0.50, 0.80],
        &[(30.0, 10.0), (40.0, 5.0), (50.0, 10.0)],
    );
    // And a T-pose is no A-pose (nor the other way round).
    let t = standing(0.4, 0.0, 0.0, 0.0, 1.75);
    assert_eq!(matched(&t, &cfg), Err(MatchFailure::NoArms));
    let a = standing(0.4, 45.0, 5.0, 0.0, 1.75);
    assert_eq!(
        matched(&a, &MatchConfig::default()),
        Err(MatchFailure::NoArms)
    );
}

#[test]
fn stances_outside_the_range_are_refused_with_the_distance() {
    let cfg = MatchConfig::default();
    for (stance, says) in [(0.12, "feet 12 cm apart"), (0.95, "feet 95 cm apart")] {
        let m = standing(stance, 0.0, 0.0, 0.0, 1.75);
        let e = matched(&m, &cfg).unwrap_err();
        assert!(
            matches!(e, MatchFailure::Stance { .. }),
            "stance {stance}: {e:?}"
        );
        assert!(e.explain().starts_with(says), "{}", e.explain());
    }
}
