//! Continuous calibration on a live studio of six ray-level spotters at
//! 60 Hz (every process the real binary): after the poses were estimated
//! and the actor matched, camera 3 is knocked (or drifts) in the studio
//! while its spotter keeps the pose it estimated. The beholder must say so
//! in its Status within 2 s, re-solve the camera from the tracked markers
//! within 10 s, and keep the labels right throughout.

use std::time::{Duration, Instant};

use mimikry_protocol::{CounterName, DaemonKind, Message, Status, TrackingState};
use mimikry_system_tests::{Serial, Studio, counter};

mod common;

/// The tests measure timing: one at a time.
static SERIAL: Serial = Serial::new();

const RATE_HZ: f64 = 60.0;

/// What the test saw of camera 3 and the labels.
#[derive(Debug, Default)]
struct Seen {
    /// Take seconds after the move began when the Status first said
    /// camera 3 moved.
    moved_after_s: Option<f64>,
    /// ... and when it first carried camera 3's correction.
    resolved_after_s: Option<f64>,
    /// The correction then: degrees and millimetres.
    correction: Option<(f64, f64)>,
    /// The last correction seen and how many different ones there were.
    last_correction: Option<(f64, f64)>,
    corrections: u32,
    /// Cameras other than 3 ever said to have moved.
    false_alarms: Vec<u16>,
    /// Camera 3's residual in the last Status, millimetres.
    residual_mm: Option<f64>,
    /// The first Status message that said a camera was lost.
    lost: Option<String>,
}

/// A tracking studio whose camera 3 tilts by `tilt_deg` and shifts by
/// 10 mm sideways from take second `at_s` over `over_s` (0: at once); the
/// tracking must begin well before.
fn studio(base: u16, (at_s, over_s): (f64, f64), tilt_deg: f64) -> Studio {
    let mut studio = Studio::start_beholder_only(base, 6, RATE_HZ, "");
    studio.add_to_spotters_sim(&format!(
        "[sim.bump]\ncamera = \"cam3\"\nat_s = {at_s}\nover_s = {over_s}\ntilt_deg = {tilt_deg}\nshift_mm = 10.0\n"
    ));
    for i in 1..=6 {
        studio.start_spotter(i, false);
    }
    studio.calibrate_and_track();
    let now_s = take_now(&studio);
    println!("tracking at take second {now_s:.1}");
    assert!(
        now_s + 3.0 < at_s,
        "tracking began at take second {now_s:.1}, too late for the move at {at_s}"
    );
    studio
}

/// Watches the output until take second `until_s`: the labels scored
/// before the move (from `at_s` over `over_s`), while it goes on or is
/// not yet re-solved, and after (`scores`), camera 3's state from the
/// Statuses.
fn watch(
    studio: &Studio,
    (at_s, over_s): (f64, f64),
    until_s: f64,
    scores: &mut [mimikry_demo::Score; 3],
) -> Seen {
    let mut seen = Seen::default();
    let mut take_s = 0.0;
    let deadline = Instant::now() + Duration::from_secs_f64(until_s + 30.0);
    let after = |take_s: f64| (take_s - at_s).max(0.0);
    while take_s < until_s {
        assert!(
            Instant::now() < deadline,
            "the take did not reach {until_s} s (logs in {})",
            studio.dir.path().display()
        );
        let Some(r) = studio.next(Duration::from_millis(100)) else {
            continue;
        };
        match &r.envelope.message {
            Message::Joints(j) => {
                take_s = r.envelope.frame as f64 / RATE_HZ;
                let phase = if take_s < at_s {
                    0
                } else if take_s < at_s + over_s || seen.resolved_after_s.is_none() {
                    1
                } else {
                    2
                };
                scores[phase].add(r.envelope.frame, j);
                if take_s < at_s {
                    assert_eq!(
                        j.state,
                        TrackingState::Tracking,
                        "frame {} before the move",
                        r.envelope.frame
                    );
                }
            }
            Message::Status(s) if s.daemon == DaemonKind::Beholder => {
                let moved = |id| counter(s, CounterName::SpotterMoved(id)) == Some(1);
                for id in [1, 2, 4, 5, 6] {
                    if moved(id) && !seen.false_alarms.contains(&id) {
                        seen.false_alarms.push(id);
                    }
                }
                if moved(3) && seen.moved_after_s.is_none() {
                    println!("after {:.2} s: {:?}", after(take_s), s.message);
                    seen.moved_after_s = Some(after(take_s));
                }
                if let Some(c) = correction(s)
                    && seen.last_correction != Some(c)
                {
                    println!("after {:.2} s: {:?}", after(take_s), s.message);
                    seen.resolved_after_s.get_or_insert(after(take_s));
                    seen.correction.get_or_insert(c);
                    seen.last_correction = Some(c);
                    seen.corrections += 1;
                }
                if seen.lost.is_none()
                    && let Some(m) = s.message.as_ref().filter(|m| m.contains(" lost"))
                {
                    println!("after {:.2} s: {m}", after(take_s));
                    seen.lost = Some(m.clone());
                }
                seen.residual_mm = counter(s, CounterName::SpotterResidualUm(3))
                    .map(|um| um as f64 * 1e-3)
                    .or(seen.residual_mm);
            }
            _ => {}
        }
    }
    seen
}

/// Camera 3's correction in a Status: degrees and millimetres.
fn correction(s: &Status) -> Option<(f64, f64)> {
    let mdeg = counter(s, CounterName::SpotterCorrectionMdeg(3))?;
    let um = counter(s, CounterName::SpotterCorrectionUm(3))?;
    (mdeg > 0 || um > 0).then_some((mdeg as f64 * 1e-3, um as f64 * 1e-3))
}

/// The first tracked frame's take second (tracking must have begun well
/// before the move).
fn take_now(studio: &Studio) -> f64 {
    let mut frame = 0;
    studio.wait_for("a tracked frame", Duration::from_secs(5), |r| {
        frame = r.envelope.frame;
        matches!(&r.envelope.message, Message::Joints(j) if j.state == TrackingState::Tracking)
    });
    frame as f64 / RATE_HZ
}

#[test]
fn a_knocked_camera_is_reported_within_2_s_and_re_solved_within_10_s() {
    let _one = SERIAL.lock();
    // Knocked at take second 25 (tracking begins near 14).
    let at_s = 25.0;
    let studio = studio(17420, (at_s, 0.0), 0.5);
    let mut scores = [(); 3].map(|_| mimikry_demo::Score::new(common::walk(RATE_HZ), 30));
    let seen = watch(&studio, (at_s, 0.0), at_s + 15.0, &mut scores);
    println!("knocked camera 3: {seen:?}");
    assert!(seen.false_alarms.is_empty(), "{:?}", seen.false_alarms);
    let moved = seen.moved_after_s.expect("camera 3 reported moved");
    assert!(moved <= 2.0, "reported {moved:.2} s after the knock");
    let resolved = seen.resolved_after_s.expect("camera 3 re-solved");
    assert!(
        resolved <= 10.0,
        "re-solved {resolved:.2} s after the knock"
    );
    let (deg, mm) = seen.correction.expect("a correction");
    assert!((deg - 0.5).abs() <= 0.05, "corrected by {deg:.3} deg");
    assert!((mm - 10.0).abs() <= 3.0, "corrected by {mm:.1} mm");
    let residual = seen.residual_mm.expect("camera 3's residual");
    assert!(
        residual <= 1.0,
        "camera 3's residual after: {residual:.2} mm"
    );
    assert_tracked_and_right(&scores);
}

/// Every frame of every phase tracked, 99.9 % with the labels right, and
/// the accuracy of six cameras back after the re-solve.
fn assert_tracked_and_right(scores: &[mimikry_demo::Score; 3]) {
    for (phase, score) in ["before", "moving or not yet re-solved", "after"]
        .iter()
        .zip(scores)
    {
        assert_phase_tracked_and_right(phase, score);
    }
    let after = scores[2].summary();
    assert!(
        after.rms_mm <= 1.0,
        "RMS after the re-solve {:.2} mm",
        after.rms_mm
    );
}

/// Every frame of `phase` tracked, 99.9 % with the labels right.
fn assert_phase_tracked_and_right(phase: &str, score: &mimikry_demo::Score) {
    let s = score.summary();
    println!(
        "{phase}: {} frames tracked, {} not, labels right {:.2} %, RMS {:.2} mm, max {:.1} mm, mislabelled per joint {:?}",
        s.tracked_frames,
        s.untracked_frames,
        s.labels_right * 100.0,
        s.rms_mm,
        s.max_mm,
        s.mislabelled_joints
    );
    assert!(
        s.tracked_frames > 0 && s.untracked_frames == 0,
        "{phase}: {s:?}"
    );
    assert!(
        s.labels_right >= 0.999,
        "{phase}: labels right {:.2} %",
        s.labels_right * 100.0
    );
}

#[test]
fn a_slowly_drifting_camera_is_refined_as_it_goes() {
    let _one = SERIAL.lock();
    // From take second 25 over 20 s (a loose mount sagging).
    let (at_s, over_s) = (25.0, 20.0);
    let studio = studio(17430, (at_s, over_s), 0.5);
    let mut scores = [(); 3].map(|_| mimikry_demo::Score::new(common::walk(RATE_HZ), 30));
    let seen = watch(&studio, (at_s, over_s), at_s + over_s + 10.0, &mut scores);
    println!("drifting camera 3: {seen:?}");
    assert!(seen.false_alarms.is_empty(), "{:?}", seen.false_alarms);
    assert!(seen.corrections >= 2, "refined {} times", seen.corrections);
    let (deg, mm) = seen.last_correction.expect("a correction");
    assert!(
        (deg - 0.5).abs() <= 0.05,
        "corrected by {deg:.3} deg at the end"
    );
    assert!(
        (mm - 10.0).abs() <= 3.0,
        "corrected by {mm:.1} mm at the end"
    );
    // Refined whenever past 1 mm: the last Status may catch it on the way.
    let residual = seen.residual_mm.expect("camera 3's residual");
    assert!(
        residual <= 1.5,
        "camera 3's residual at the end: {residual:.2} mm"
    );
    assert_tracked_and_right(&scores);
}

#[test]
fn a_camera_knocked_by_degrees_is_reported_lost_within_2_s_and_left_out() {
    let _one = SERIAL.lock();
    // Knocked by 20 degrees at take second 25: its rays pass every marker
    // by a metre, none can re-solve it.
    let at_s = 25.0;
    let studio = studio(17440, (at_s, 0.0), 20.0);
    let mut scores = [(); 3].map(|_| mimikry_demo::Score::new(common::walk(RATE_HZ), 30));
    let seen = watch(&studio, (at_s, 0.0), at_s + 8.0, &mut scores);
    println!("camera 3 knocked by 20 degrees: {seen:?}");
    assert!(seen.false_alarms.is_empty(), "{:?}", seen.false_alarms);
    let moved = seen.moved_after_s.expect("camera 3 held for moved");
    assert!(moved <= 2.0, "held {moved:.2} s after the knock");
    let lost = seen.lost.expect("said lost");
    assert!(
        lost.contains("cam3") && lost.contains("estimate its pose again"),
        "{lost}"
    );
    assert!(seen.correction.is_none(), "no correction from no markers");
    // Five cameras track on: every frame, the labels right.
    assert_phase_tracked_and_right("before", &scores[0]);
    assert_phase_tracked_and_right("after", &scores[1]);
}
