//! The watch on synthetic cameras and markers.

use super::*;
use nalgebra::{Translation3, UnitQuaternion};

/// Markers over the volume at frame `n`.
fn markers(n: u32) -> Vec<Point3<f64>> {
    (0..13)
        .map(|j| {
            let f = f64::from(n) * 0.05 + f64::from(j) * 1.7;
            Point3::new(
                0.8 * f.sin(),
                0.8 * (1.3 * f).cos(),
                0.1 + 1.7 * (0.7 * f).sin().abs(),
            )
        })
        .collect()
}

/// The rays of a camera at `origin` whose true pose is `moved` after
/// the one it sends from.
fn rays(
    id: u16,
    origin: Point3<f64>,
    moved: &Isometry3<f64>,
    markers: &[Point3<f64>],
) -> Vec<SentRay> {
    markers
        .iter()
        .map(|m| SentRay {
            spotter_id: id,
            origin_m: origin,
            direction: moved.rotation.inverse() * (m - moved * origin).normalize(),
        })
        .collect()
}

#[test]
fn a_knocked_camera_is_noticed_solved_and_corrected() {
    let mut watch = Watch::new(WatchOptions::default());
    let still = Isometry3::identity();
    let knock = Isometry3::from_parts(
        Translation3::new(0.0, 0.01, 0.0),
        UnitQuaternion::new(Vector3::x() * 0.5f64.to_radians()),
    );
    let (a, b) = (Point3::new(3.0, 0.0, 2.5), Point3::new(-3.0, 0.5, 2.5));
    let mut moved_at = None;
    let mut resolved_at = None;
    for n in 0..900u32 {
        let t = f64::from(n) / 60.0;
        let m = markers(n);
        let pose_b = if t >= 5.0 { knock } else { still };
        let mut all = rays(1, a, &still, &m);
        all.extend(rays(2, b, &pose_b, &m));
        for e in watch.observe(t, &all, &m) {
            match e {
                WatchEvent::Moved { spotter_id: 2, .. } => moved_at = Some(t),
                WatchEvent::Resolved {
                    spotter_id: 2,
                    rotation_deg,
                    shift_mm,
                    ..
                } => {
                    resolved_at = Some(t);
                    assert!((rotation_deg - 0.5).abs() < 1e-3, "{rotation_deg} deg");
                    assert!(shift_mm > 5.0, "{shift_mm} mm");
                }
                // Half the window past 1 mm a frame before half past 3 mm.
                WatchEvent::Drifting { spotter_id: 2, .. } => assert!(moved_at.is_none()),
                other => panic!("unexpected {other:?}"),
            }
        }
    }
    let moved_at = moved_at.expect("noticed");
    assert!((5.0..5.5).contains(&moved_at), "noticed at {moved_at} s");
    assert!(resolved_at.expect("re-solved") < 10.0);
    let c = watch.correction(2).expect("a correction");
    assert!((c.rotation.angle() - 0.5f64.to_radians()).abs() < 1e-6);
    assert!(((c * b) - (knock * b)).norm() < 1e-6);
    assert!(watch.correction(1).is_none());
    let (_, cam) = watch.cameras().find(|(id, _)| *id == 2).expect("camera 2");
    assert!(!cam.moved && cam.resolved == 1);
}

#[test]
fn a_new_pose_drops_the_correction_and_ghosts_are_not_matched() {
    let mut watch = Watch::new(WatchOptions::default());
    let knock = Isometry3::from_parts(
        Translation3::new(0.0, 0.01, 0.0),
        UnitQuaternion::identity(),
    );
    let a = Point3::new(3.0, 0.0, 2.5);
    for n in 0..300u32 {
        let m = markers(n);
        let mut r = rays(1, a, &knock, &m);
        // A ghost far from every marker.
        r.push(SentRay {
            spotter_id: 1,
            origin_m: a,
            direction: Vector3::z(),
        });
        watch.observe(f64::from(n) / 60.0, &r, &m);
    }
    assert!(watch.correction(1).is_some());
    let moved_origin = a + Vector3::new(0.01, 0.0, 0.0);
    let m = markers(301);
    let events = watch.observe(5.1, &rays(1, moved_origin, &Isometry3::identity(), &m), &m);
    assert_eq!(events, vec![WatchEvent::PoseChanged { spotter_id: 1 }]);
    assert!(watch.correction(1).is_none());
}

#[test]
fn nothing_is_watched_when_disabled() {
    let mut watch = Watch::new(WatchOptions {
        enabled: false,
        ..WatchOptions::default()
    });
    let m = markers(0);
    assert!(
        watch
            .observe(
                0.0,
                &rays(1, Point3::new(3.0, 0.0, 2.5), &Isometry3::identity(), &m),
                &m
            )
            .is_empty()
    );
    assert_eq!(watch.cameras().count(), 0);
}

#[test]
fn a_camera_knocked_by_degrees_is_lost_and_found_again_when_its_pose_is_set() {
    let mut watch = Watch::new(WatchOptions::default());
    let still = Isometry3::identity();
    // 20 degrees at 3 m: every ray passes its marker by about a metre.
    // (Knocked by 5 degrees, 260 mm, enough rays still fall near some
    // marker here for the camera to be re-solved: 5.000 degrees.)
    let knock = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 0.0),
        UnitQuaternion::new(Vector3::x() * 20f64.to_radians()),
    );
    let (a, b, c) = (
        Point3::new(3.0, 0.0, 2.5),
        Point3::new(-3.0, 0.5, 2.5),
        Point3::new(0.0, 3.0, 2.5),
    );
    let (mut lost_at, mut others_lost, mut moved_events) = (None, 0, 0);
    for n in 0..600u32 {
        let t = f64::from(n) / 60.0;
        let m = markers(n);
        let pose_b = if t >= 5.0 { knock } else { still };
        let mut all = rays(1, a, &still, &m);
        all.extend(rays(2, b, &pose_b, &m));
        all.extend(rays(3, c, &still, &m));
        for e in watch.observe(t, &all, &m) {
            match e {
                WatchEvent::Lost {
                    spotter_id: 2,
                    matched_share,
                } => {
                    assert!(matched_share < 0.1, "{matched_share}");
                    lost_at.get_or_insert(t);
                }
                WatchEvent::Lost { .. } => others_lost += 1,
                WatchEvent::Moved { .. } | WatchEvent::ResolveFailed { .. } => moved_events += 1,
                _ => {}
            }
        }
    }
    let lost_at = lost_at.expect("camera 2 lost");
    assert!(
        (5.0..=7.0).contains(&lost_at),
        "lost {:.2} s after the knock",
        lost_at - 5.0
    );
    assert_eq!(others_lost, 0);
    assert!(watch.moved(2), "held for moved: its rays are left out");
    assert_eq!(watch.correction(2), None, "no correction from nothing");
    println!(
        "lost {:.2} s after the knock; {moved_events} other events",
        lost_at - 5.0
    );
    // Its pose estimated again (sent from the knocked pose): watched afresh.
    let knocked_origin = knock * b;
    let mut events = Vec::new();
    for n in 600..700u32 {
        let t = f64::from(n) / 60.0;
        let m = markers(n);
        let mut all = rays(1, a, &still, &m);
        all.extend(rays(
            2,
            knocked_origin + Vector3::new(0.0, 0.0, 1e-2),
            &still,
            &m,
        ));
        all.extend(rays(3, c, &still, &m));
        events.extend(watch.observe(t, &all, &m));
    }
    assert!(
        events.contains(&WatchEvent::PoseChanged { spotter_id: 2 }),
        "{events:?}"
    );
    assert!(!watch.moved(2));
}

#[test]
fn a_camera_that_sends_nothing_or_whose_actor_is_barely_tracked_is_not_lost() {
    let mut watch = Watch::new(WatchOptions::default());
    let still = Isometry3::identity();
    let knock = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 0.0),
        UnitQuaternion::new(Vector3::x() * 5f64.to_radians()),
    );
    let (a, b) = (Point3::new(3.0, 0.0, 2.5), Point3::new(-3.0, 0.5, 2.5));
    for n in 0..300u32 {
        let t = f64::from(n) / 60.0;
        // Only four markers tracked: no verdict on camera 2, whose rays
        // meet none of them.
        let m: Vec<Point3<f64>> = markers(n).into_iter().take(4).collect();
        let mut all = rays(1, a, &still, &m);
        all.extend(rays(2, b, &knock, &m));
        let events = watch.observe(t, &all, &m);
        assert!(
            !events.iter().any(|e| matches!(e, WatchEvent::Lost { .. })),
            "{events:?}"
        );
        // Camera 3 sees nothing at all.
    }
    assert!(!watch.moved(3));
}
