//! The intersections against the reference and the truth.

use mimikry_geometry::Rig;
use mimikry_reconstruction::intersect::{self, IntersectConfig, Method, PointEstimate};
use mimikry_sim::{Motion, MotionOptions};

use super::harness::*;

#[test]
fn production_finds_the_same_points_as_the_reference() {
    // Every 3rd frame of the built-in motions and the CMU clip, with 5 %
    // dropouts and ghosts, seen by ring6; the walk and the wave also by 12
    // and 16 cameras. The production's points are the reference's, except
    // that it need not report a point whose every ray belongs to other
    // points (the reference finds those by testing every pair).
    for (rig, motion, ghosts) in [
        ("builtin:ring6", "builtin:walk", 0),
        ("builtin:ring6", "builtin:squat", 2),
        ("builtin:ring6", "builtin:wave", 5),
        ("builtin:ring6", CMU_CLIP, 2),
        ("builtin:ring12", "builtin:walk", 2),
        ("builtin:ring16", "builtin:wave", 3),
    ] {
        let rig_name = rig;
        let rig = Rig::load(rig).unwrap();
        let mut s = Scenario::new(motion);
        s.rays.ghosts = ghosts;
        s.rays.dropout = 0.05;
        let m = Motion::load(
            motion,
            None,
            MotionOptions {
                place: s.place,
                ..MotionOptions::default()
            },
        )
        .unwrap();
        let (mut frames, mut points, mut twoway, mut left_out) = (0, 0, 0, 0);
        for k in (0..600).step_by(3) {
            let (rays, _, _) = frame_rays(&rig, &m, k, &s);
            let cfg = IntersectConfig::default();
            let a = intersect::intersect(&rays, &cfg, Method::Reference);
            let b = intersect::intersect(&rays, &cfg, Method::Production);
            let only = |x: &[intersect::Point], y: &[intersect::Point]| {
                x.iter()
                    .filter(|p| !y.contains(p))
                    .cloned()
                    .collect::<Vec<_>>()
            };
            let missing = only(&a.threeway, &b.threeway);
            let extra = only(&b.threeway, &a.threeway);
            let unexplained: Vec<_> = missing
                .iter()
                .filter(|p| !explained(p, &a.threeway))
                .collect();
            assert!(
                extra.is_empty() && unexplained.is_empty() && a.twoway == b.twoway,
                "{rig_name} {motion} frame {k}: threeway only in the reference {missing:?}, \
                 only in production {extra:?}; twoway only in the reference {:?}, only in \
                 production {:?}",
                only(&a.twoway, &b.twoway),
                only(&b.twoway, &a.twoway),
            );
            // (The CMU clip walks out of the studio and back.)
            frames += usize::from(!a.threeway.is_empty());
            points += a.threeway.len();
            twoway += a.twoway.len();
            left_out += missing.len();
        }
        assert!(
            frames >= 150,
            "{rig_name} {motion}: points in only {frames} frames"
        );
        println!(
            "{rig_name} {motion}: {frames} frames with points, {points} threeway and {twoway} twoway points; \
             left out by production: {left_out} made only of other points' rays"
        );
    }
}

#[test]
fn least_squares_beats_the_centroid() {
    // Measured on the walk: the thesis's centroid of pairwise midpoints
    // against the least-squares point of all rays.
    let rig = Rig::load("builtin:ring6").unwrap();
    let s = Scenario::new("builtin:walk");
    let m = Motion::load(
        s.motion,
        None,
        MotionOptions {
            place: s.place,
            ..MotionOptions::default()
        },
    )
    .unwrap();
    let mut errs = [Vec::new(), Vec::new()];
    for k in (0..600).step_by(3) {
        let (rays, truth, _) = frame_rays(&rig, &m, k, &s);
        for (slot, estimate) in [
            (0, PointEstimate::Centroid),
            (1, PointEstimate::LeastSquares),
        ] {
            let cfg = IntersectConfig {
                estimate,
                ..IntersectConfig::default()
            };
            // Errors of the points that belong to a marker (false
            // intersections far from every marker are not a matter of
            // position estimation).
            for p in intersect::intersect(&rays, &cfg, Method::Production).threeway {
                let e = truth
                    .iter()
                    .map(|t| (t - p.position_m).norm())
                    .fold(f64::INFINITY, f64::min);
                if e < 0.02 {
                    errs[slot].push(e);
                }
            }
        }
    }
    let rms = |v: &Vec<f64>| (v.iter().map(|e| e * e).sum::<f64>() / v.len() as f64).sqrt() * 1e3;
    println!(
        "threeway point error: centroid rms {:.3} mm, least squares rms {:.3} mm",
        rms(&errs[0]),
        rms(&errs[1])
    );
    assert!(rms(&errs[1]) < rms(&errs[0]));
    assert!(rms(&errs[1]) < 0.8);
}
