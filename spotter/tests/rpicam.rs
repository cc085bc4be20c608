//! The `rpicam:` source against a stand-in for rpicam-vid
//! (`tests/python/rpicam_vid_standin.py`: the tool's exact stream of I420
//! frames with 64-byte rows and `txt` metadata on stdout, CLOCK_BOOTTIME
//! sensor timestamps), run as a process: frames and their timestamps, rows
//! padded as on the Pi, frames the camera dropped counted, a camera that
//! stalls or exits noticed and restarted, and a missing camera or tool
//! named. The Python is the system's `python3` (standard library only).

use std::time::{Duration, Instant};

use spotter::leds::Lighting;
use spotter::source::{CaptureRequest, FrameSource, RpicamSettings, RpicamSource};

fn standin() -> String {
    format!(
        "{}/../tests/python/rpicam_vid_standin.py",
        env!("CARGO_MANIFEST_DIR")
    )
}

fn settings(width: u32, height: u32, fps: f64, standin_args: &[&str]) -> RpicamSettings {
    let mut program = vec!["python3".to_string(), standin()];
    program.extend(standin_args.iter().map(|s| s.to_string()));
    RpicamSettings {
        program,
        width,
        height,
        framerate_hz: fps,
        ..RpicamSettings::default()
    }
}

fn request(frame: u64) -> CaptureRequest {
    CaptureRequest {
        frame,
        trigger_unix_ns: 0,
        lighting: Lighting::Ir,
    }
}

/// Bright pixels of a frame (the stand-in's dots are 5x5 at 240 on 16).
fn bright(data: &[u8]) -> usize {
    data.iter().filter(|&&v| v > 200).count()
}

#[test]
fn frames_come_with_their_timestamps_and_the_pi_row_padding() {
    // 1640 wide: rows of 1664 bytes, found on the first frame.
    let opened = Instant::now();
    let mut source = RpicamSource::open(
        0,
        &settings(1640, 1232, 40.0, &["--dots", "3", "--drop-every", "10"]),
    )
    .unwrap();
    println!("first frame after {:?}", opened.elapsed());
    assert_eq!(source.stride(), Some(1664));
    assert_eq!(source.size(), (1640, 1232));
    // Captures as fast as they come: a new frame when there is one, the
    // last one again when none is due within a quarter period (6.25 ms).
    let mut stamps: Vec<u64> = Vec::new();
    let (mut captures, mut longest) = (0u64, Duration::ZERO);
    while stamps.len() < 40 {
        let asked = Instant::now();
        let frame = source.capture(&request(captures)).unwrap();
        longest = longest.max(asked.elapsed());
        captures += 1;
        assert_eq!(frame.data.len(), 1640 * 1232);
        // The dots survive the padding: 3 of 25 pixels each, no more.
        assert_eq!(bright(frame.data), 75, "capture {captures}");
        let t = source.frame_time().unwrap();
        assert_eq!(t.exposure_us, Some(2000));
        assert_eq!(t.analogue_gain, Some(2.0));
        assert_eq!(t.frame_duration_us, Some(25_000));
        let stamp = t.sensor_unix_ns.unwrap();
        if stamps.last() != Some(&stamp) {
            stamps.push(stamp);
        }
    }
    println!("{captures} captures for 40 frames, the longest {longest:?}");
    // No capture waits for the next frame (a quarter period and the
    // machine's slack).
    assert!(longest < Duration::from_millis(60), "{longest:?}");
    // The sensor's clock brought to the Unix epoch: the last frame began
    // within a few frame periods of now.
    let now = mimikry_daemon::unix_ns();
    let age_ms = (now as f64 - *stamps.last().unwrap() as f64) / 1e6;
    assert!(
        (0.0..=200.0).contains(&age_ms),
        "last frame {age_ms} ms old"
    );
    // Consecutive frames are one or two periods apart (every 10th is left
    // out).
    for w in stamps.windows(2) {
        let dt_ms = (w[1] - w[0]) as f64 / 1e6;
        assert!(dt_ms > 20.0, "{dt_ms} ms");
    }
    let counters = source.camera_counters();
    println!("{counters:?}");
    assert!(
        (3..=5).contains(&counters.missed_frames),
        "{counters:?}: 40 frames with every 10th dropped"
    );
    assert_eq!(counters.restarts, 0);
    // Every capture that was not a new frame repeated one (the first may
    // repeat the frame the opening took).
    let new_frames = captures - counters.repeated_frames;
    assert!(
        (39..=40).contains(&new_frames),
        "{counters:?}, {captures} captures"
    );
}

#[test]
fn a_stalled_camera_is_noticed_and_restarted() {
    let s = settings(640, 480, 50.0, &["--stall-after", "25"]);
    let timeout = s.stall_timeout();
    assert_eq!(timeout, Duration::from_millis(140));
    let mut source = RpicamSource::open(0, &s).unwrap();
    assert_eq!(source.stride(), Some(640));
    let mut last_frame = Instant::now();
    let (mut frames, mut last_stamp) = (0, None);
    let error = loop {
        match source.capture(&request(frames)) {
            Ok(_) => {
                let stamp = source.frame_time().and_then(|t| t.sensor_unix_ns);
                if stamp != last_stamp {
                    frames += 1;
                    last_stamp = stamp;
                    last_frame = Instant::now();
                }
            }
            Err(e) => break e.to_string(),
        }
        assert!(frames < 200, "the stand-in never stalled");
    };
    let noticed = last_frame.elapsed();
    println!("stall noticed {noticed:?} after the last frame: {error}");
    assert!(
        error.contains("rpicam:0") && error.contains("stalled"),
        "{error}"
    );
    assert!(error.contains("restarting in 0.00 s"), "{error}");
    // Two frame periods and 100 ms, and the loop's own slack.
    assert!(
        noticed <= timeout + Duration::from_millis(150),
        "{noticed:?}"
    );
    // The next capture starts the tool again; frames follow.
    let stopped = Instant::now();
    let mut restarted = None;
    let back = loop {
        let got = source.capture(&request(frames)).is_ok();
        if restarted.is_none() && source.restarts() == 1 {
            restarted = Some(stopped.elapsed());
        }
        if got {
            break stopped.elapsed();
        }
        assert!(stopped.elapsed() < Duration::from_secs(5), "never back");
        std::thread::sleep(Duration::from_millis(10));
    };
    println!("restarted after {restarted:?}, a frame again after {back:?}");
    assert!(restarted.unwrap() < Duration::from_secs(1));
    assert_eq!(source.camera_counters().restarts, 1);
}

#[test]
fn a_camera_that_goes_away_comes_back_by_itself() {
    // The tool exits after 10 frames every time (a cable pulled and put
    // back): each exit is one error naming it, then frames again.
    let mut source =
        RpicamSource::open(0, &settings(320, 240, 100.0, &["--exit-after", "10"])).unwrap();
    let mut errors = Vec::new();
    let (mut frames, mut last_stamp) = (0, None);
    let until = Instant::now() + Duration::from_secs(20);
    while source.restarts() < 3 && Instant::now() < until {
        match source.capture(&request(frames)) {
            Ok(f) => {
                assert_eq!(bright(f.data), 75);
                let stamp = source.frame_time().and_then(|t| t.sensor_unix_ns);
                if stamp != last_stamp {
                    frames += 1;
                    last_stamp = stamp;
                }
            }
            Err(e) => errors.push(e.to_string()),
        }
    }
    while source.capture(&request(frames)).is_err() && Instant::now() < until {}
    assert_eq!(source.restarts(), 3, "{errors:?}");
    let ended: Vec<_> = errors
        .iter()
        .filter(|e| e.contains("the stream ended"))
        .collect();
    assert_eq!(ended.len(), 3, "{errors:?}");
    // Ten frames a run; one may be replaced by the next before it is taken.
    assert!(frames >= 25, "{frames} frames");
}

#[test]
fn no_camera_and_no_tool_are_named() {
    let e = RpicamSource::open(
        1,
        &settings(
            640,
            480,
            30.0,
            &["--fail", "ERROR: *** no cameras available ***"],
        ),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("rpicam:1") && e.contains("no cameras available"),
        "{e}"
    );
    let e = RpicamSource::open(
        0,
        &RpicamSettings {
            program: vec!["/nonexistent/rpicam-vid".into()],
            ..RpicamSettings::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("cannot start") && e.contains("rpicam-apps"),
        "{e}"
    );
    // A size the stream does not have: the first frame says so.
    let s = settings(640, 480, 30.0, &["--size", "320x240"]);
    let e = RpicamSource::open(0, &s).unwrap_err().to_string();
    assert!(e.contains("640x480"), "{e}");
}
