//! The core without sockets: messages and the time in, effects out.

use std::time::Duration;

use mimikry_protocol::{
    CameraPose, Command, CommandAction, CounterName, Envelope, Hello, Message, Ray, Rays,
    RecordingKind, Status, TrackingState,
};

use super::routing;
use super::{Core, Effect, Notice, ShellCounters};
use crate::config::BeholderConfig;

mod alignment;
mod deadline;
mod skeleton;
mod wand;

pub(super) const MS: Duration = Duration::from_millis(1);
pub(super) const EPOCH: u64 = 99;

pub(super) fn core() -> Core {
    Core::new(BeholderConfig::default(), EPOCH, false)
}

pub(super) fn from(spotter_id: u16, epoch: u64, frame: u64, message: Message) -> Envelope {
    Envelope {
        spotter_id,
        frame,
        sender_epoch: epoch,
        sent_unix_ns: 0,
        message,
    }
}

pub(super) fn hello(id: u16, calibrated: bool) -> Envelope {
    from(
        id,
        1,
        0,
        Message::Hello(Hello {
            name: format!("cam{id}"),
            width_px: 640,
            height_px: 480,
            software_version: "0".into(),
            calibrated,
        }),
    )
}

pub(super) fn rays(id: u16, epoch: u64, frame: u64) -> Envelope {
    let ray = Ray {
        origin_m: [0.0, 0.0, 2.0],
        direction: [0.0, 0.0, -1.0],
        distorted_px: [1.0, 2.0],
        area_px: 9,
        mean_intensity: 200.0,
    };
    from(
        id,
        epoch,
        frame,
        Message::Rays(Rays {
            captured_unix_ns: 0,
            exposure: None,
            rays: vec![ray],
        }),
    )
}

pub(super) fn spotter_status(id: u16, calibrated: bool) -> Envelope {
    from(
        id,
        1,
        0,
        Message::Status(Status {
            daemon: mimikry_protocol::DaemonKind::Spotter,
            state: "detecting".into(),
            frame_rate_hz: 60.0,
            calibrated,
            reprojection_rms_px: None,
            blobs_per_frame: 0.0,
            acked_command_id: None,
            message: None,
            counters: vec![],
        }),
    )
}

pub(super) fn camera_pose(id: u16) -> Envelope {
    from(
        id,
        1,
        0,
        Message::CameraPose(CameraPose {
            name: format!("cam{id}"),
            width_px: 640,
            height_px: 480,
            focal_px: [500.0, 500.0],
            principal_point_px: [320.0, 240.0],
            world_from_camera_rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
            centre_m: [0.0, 0.0, 2.0],
            reprojection_rms_px: 0.1,
        }),
    )
}

/// Feeds a spotter message; its raw bytes are a marker of which message it was.
pub(super) fn feed(core: &mut Core, env: Envelope, raw: &[u8], at: Duration) -> Vec<Effect> {
    let mut out = Vec::new();
    core.spotter_message(env, raw.to_vec(), at, 5, &mut out);
    out
}

pub(super) fn command(
    core: &mut Core,
    id: u32,
    action: CommandAction,
    at: Duration,
) -> Vec<Effect> {
    let mut out = Vec::new();
    core.command(
        Command {
            command_id: id,
            action,
        },
        at,
        3,
        &mut out,
    );
    out
}

pub(super) fn poll(core: &mut Core, at: Duration) -> Vec<Effect> {
    let mut out = Vec::new();
    core.poll(at, 7, &ShellCounters::default(), &mut out);
    out
}

pub(super) fn statuses(effects: &[Effect]) -> Vec<Status> {
    effects
        .iter()
        .filter_map(|e| match e {
            Effect::Publish(env) => match &env.message {
                Message::Status(s) => Some(s.clone()),
                _ => None,
            },
            _ => None,
        })
        .collect()
}

pub(super) fn joints(effects: &[Effect]) -> Vec<(u64, u64)> {
    effects
        .iter()
        .filter_map(|e| match e {
            Effect::Publish(env) => match &env.message {
                Message::Joints(j) => Some((env.frame, j.trigger_unix_ns)),
                _ => None,
            },
            _ => None,
        })
        .collect()
}

pub(super) fn records(effects: &[Effect]) -> Vec<Vec<u8>> {
    effects
        .iter()
        .filter_map(|e| match e {
            Effect::Record { bytes, .. } => Some(bytes.clone()),
            _ => None,
        })
        .collect()
}

pub(super) fn counter(status: &Status, name: CounterName) -> u64 {
    status
        .counter(name)
        .unwrap_or_else(|| panic!("no counter {name:?}"))
}

#[test]
fn a_hello_is_in_the_next_status_at_once() {
    let mut c = core();
    poll(&mut c, Duration::ZERO);
    assert!(statuses(&poll(&mut c, 10 * MS)).is_empty(), "once a second");
    feed(&mut c, hello(3, true), b"hello", 20 * MS);
    let s = statuses(&poll(&mut c, 21 * MS));
    assert_eq!(s.len(), 1, "a new spotter is told at once");
    assert_eq!(counter(&s[0], CounterName::SpottersKnown), 1);
    assert_eq!(counter(&s[0], CounterName::SpottersOnline), 1);
    assert_eq!(counter(&s[0], CounterName::SpotterOnline(3)), 1);
    assert!(s[0].calibrated);
}

#[test]
fn a_silent_spotter_goes_offline_and_its_rays_bring_it_back() {
    let mut c = core();
    feed(&mut c, hello(1, true), b"h1", Duration::ZERO);
    feed(&mut c, hello(2, true), b"h2", Duration::ZERO);
    poll(&mut c, Duration::ZERO);
    feed(&mut c, rays(2, 1, 1), b"r", 500 * MS);
    assert!(
        statuses(&poll(&mut c, 600 * MS)).is_empty(),
        "600 ms is not past it"
    );
    let s = statuses(&poll(&mut c, 601 * MS));
    assert_eq!(s.len(), 1, "offline is told at once");
    assert_eq!(counter(&s[0], CounterName::SpottersOnline), 1);
    assert_eq!(counter(&s[0], CounterName::SpotterOnline(1)), 0);
    assert_eq!(counter(&s[0], CounterName::SpotterOnline(2)), 1);
    feed(&mut c, rays(1, 1, 2), b"r", 700 * MS);
    let s = statuses(&poll(&mut c, 701 * MS));
    assert_eq!(counter(&s[0], CounterName::SpottersOnline), 2);
}

#[test]
fn an_uncalibrated_spotter_gets_three_seconds() {
    let mut c = core();
    feed(&mut c, hello(1, false), b"h", Duration::ZERO);
    poll(&mut c, Duration::ZERO);
    assert_eq!(c.spotters().online(), 1);
    poll(&mut c, 2900 * MS);
    assert_eq!(c.spotters().online(), 1);
    poll(&mut c, 3001 * MS);
    assert_eq!(c.spotters().online(), 0);
}

#[test]
fn a_restarted_spotter_is_heard_only_after_its_new_hello() {
    let mut c = core();
    feed(&mut c, hello(1, true), b"h1", Duration::ZERO);
    command(
        &mut c,
        1,
        CommandAction::StartRecording {
            what: RecordingKind::Rays,
        },
        MS,
    );
    let out = feed(&mut c, rays(1, 2, 1), b"new epoch", 2 * MS);
    assert!(out.is_empty(), "{out:?}");
    let out = feed(&mut c, rays(1, 1, 1), b"old epoch", 3 * MS);
    assert_eq!(records(&out), vec![b"old epoch".to_vec()]);
}

#[test]
fn commands_are_acknowledged_in_the_next_status() {
    let mut c = core();
    poll(&mut c, Duration::ZERO);
    command(&mut c, 42, CommandAction::MatchModel, MS);
    assert_eq!(c.tracking_state(), TrackingState::Matching);
    let s = statuses(&poll(&mut c, 1000 * MS));
    assert_eq!(s[0].acked_command_id, Some(42));
    assert_eq!(
        s[0].message.as_deref(),
        Some(Notice::MatchPrompt.text().as_str())
    );
    assert_eq!(s[0].state, "Matching");
    let out = command(&mut c, 43, CommandAction::Shutdown, 1001 * MS);
    assert_eq!(out, vec![Effect::Shutdown]);
}

#[test]
fn spotter_commands_are_forwarded_and_the_rest_are_not() {
    let estimate = Command {
        command_id: 5,
        action: CommandAction::EstimatePose,
    };
    let fwd = routing::forward(3, &estimate, EPOCH, 11).expect("forwarded");
    assert_eq!(
        (fwd.spotter_id, fwd.sender_epoch, fwd.sent_unix_ns),
        (3, EPOCH, 11)
    );
    assert_eq!(fwd.message, Message::Command(estimate));
    for (action, forwarded) in [
        (CommandAction::MatchModel, false),
        (CommandAction::Shutdown, true),
        (
            CommandAction::StartRecording {
                what: RecordingKind::Rays,
            },
            false,
        ),
        (
            CommandAction::StartRecording {
                what: RecordingKind::Frames,
            },
            true,
        ),
    ] {
        let c = Command {
            command_id: 1,
            action,
        };
        assert_eq!(
            routing::forward(0, &c, EPOCH, 0).is_some(),
            forwarded,
            "{c:?}"
        );
    }
}

#[test]
fn only_spotters_may_send_spotter_messages() {
    assert!(routing::accept_from_spotter(&hello(1, true)).is_ok());
    assert!(
        routing::accept_from_spotter(&hello(0, true)).is_err(),
        "id 0"
    );
    let command = from(
        1,
        1,
        0,
        Message::Command(Command {
            command_id: 1,
            action: CommandAction::Shutdown,
        }),
    );
    assert!(routing::accept_from_spotter(&command).is_err());
    assert_eq!(routing::accept_command(command).unwrap().0, 1);
    assert!(routing::accept_command(hello(1, true)).is_err());
}

#[test]
fn a_recording_holds_hellos_triggers_and_rays_until_stopped() {
    let mut c = core();
    feed(&mut c, hello(1, true), b"h1", Duration::ZERO);
    feed(&mut c, hello(2, true), b"h2", Duration::ZERO);
    feed(&mut c, camera_pose(1), b"pose1", Duration::ZERO);
    let start = CommandAction::StartRecording {
        what: RecordingKind::Rays,
    };
    let out = command(&mut c, 9, start.clone(), MS);
    let [
        Effect::StartRecording {
            command_id,
            metadata,
            known,
        },
    ] = out.as_slice()
    else {
        panic!("{out:?}");
    };
    assert_eq!(*command_id, 9);
    // Spotter 1's camera pose after its Hello: a replay draws the camera.
    assert_eq!(
        known,
        &vec![b"h1".to_vec(), b"pose1".to_vec(), b"h2".to_vec()]
    );
    assert!(
        metadata.contains("1 = \"cam1\"") && metadata.contains("fps = 60"),
        "{metadata}"
    );
    c.recording_started("/r/rays-1.mrec");
    assert_eq!(
        c.notice(),
        Some(&Notice::Recording(
            "recording rays to /r/rays-1.mrec".into()
        ))
    );
    assert!(
        command(&mut c, 10, start, 2 * MS).is_empty(),
        "one at a time"
    );
    let mut out = Vec::new();
    c.trigger_sent(1, 3 * MS, 3, b"trigger".to_vec(), &mut out);
    out.extend(feed(&mut c, rays(1, 1, 1), b"rays", 4 * MS));
    out.extend(feed(&mut c, spotter_status(1, true), b"status", 4 * MS));
    out.extend(feed(&mut c, hello(3, true), b"h3", 4 * MS));
    out.extend(feed(&mut c, camera_pose(3), b"pose3", 4 * MS));
    assert_eq!(
        records(&out),
        vec![
            b"trigger".to_vec(),
            b"rays".to_vec(),
            b"h3".to_vec(),
            b"pose3".to_vec()
        ]
    );
    let out = command(
        &mut c,
        11,
        CommandAction::StopRecording {
            what: RecordingKind::Rays,
        },
        5 * MS,
    );
    assert_eq!(out, vec![Effect::StopRecording]);
    assert!(records(&feed(&mut c, rays(1, 1, 2), b"rays", 6 * MS)).is_empty());
}

#[test]
fn a_failed_recording_stops_and_says_why() {
    let mut c = core();
    command(
        &mut c,
        1,
        CommandAction::StartRecording {
            what: RecordingKind::Rays,
        },
        MS,
    );
    c.recording_failed("cannot create /nope: denied".into());
    assert!(!c.recording());
    let s = statuses(&poll(&mut c, 1000 * MS));
    assert_eq!(s[0].message.as_deref(), Some("cannot create /nope: denied"));
    assert!(records(&feed(&mut c, hello(1, true), b"h", 1001 * MS)).is_empty());
}

#[test]
fn matching_never_overwrites_a_recording_notice() {
    let mut c = core();
    feed(&mut c, hello(1, true), b"h", Duration::ZERO);
    command(&mut c, 1, CommandAction::MatchModel, MS);
    let mut out = Vec::new();
    c.trigger_sent(1, 2 * MS, 1, vec![], &mut out);
    feed(&mut c, rays(1, 1, 1), b"r", 3 * MS);
    poll(&mut c, 4 * MS);
    // One ray is no T-pose: the matcher says what it misses.
    assert!(
        matches!(c.notice(), Some(Notice::Matching(_))),
        "{:?}",
        c.notice()
    );
    c.recording_started("/r/x.mrec");
    c.trigger_sent(2, 20 * MS, 2, vec![], &mut out);
    feed(&mut c, rays(1, 1, 2), b"r", 21 * MS);
    poll(&mut c, 22 * MS);
    assert_eq!(
        c.notice(),
        Some(&Notice::Recording("recording rays to /r/x.mrec".into()))
    );
}

#[test]
fn camera_poses_go_out_when_asked_for_and_at_once() {
    let mut c = core();
    feed(&mut c, hello(1, true), b"h", Duration::ZERO);
    assert!(
        feed(&mut c, camera_pose(1), b"pose", MS).is_empty(),
        "not asked for"
    );
    let debug = |cameras| CommandAction::DebugData {
        rays: false,
        intersections: false,
        cameras,
    };
    assert_eq!(
        command(&mut c, 1, debug(true), 2 * MS),
        vec![Effect::PassOn(b"pose".to_vec())]
    );
    assert_eq!(
        feed(&mut c, camera_pose(1), b"pose2", 3 * MS),
        vec![Effect::PassOn(b"pose2".to_vec())]
    );
    assert!(command(&mut c, 2, debug(false), 4 * MS).is_empty());
}

#[test]
fn tracking_waits_for_every_pose_and_says_so_until_they_are_there() {
    let mut c = core();
    command(&mut c, 1, CommandAction::MatchModel, Duration::ZERO);
    feed(&mut c, hello(1, true), b"h1", MS);
    feed(&mut c, hello(2, false), b"h2", MS);
    assert_eq!(c.notice(), Some(&Notice::WaitingForCalibration));
    feed(&mut c, spotter_status(1, true), b"s1", 2 * MS);
    assert_eq!(c.notice(), Some(&Notice::WaitingForCalibration));
    feed(&mut c, spotter_status(2, true), b"s2", 3 * MS);
    assert_eq!(c.notice(), None);
}

#[test]
fn a_spotter_losing_its_pose_makes_the_beholder_uncalibrated() {
    let mut c = core();
    feed(&mut c, hello(1, true), b"h", Duration::ZERO);
    let out = feed(&mut c, spotter_status(1, false), b"status", MS);
    assert_eq!(
        out,
        vec![Effect::PassOn(b"status".to_vec())],
        "passed on as it is"
    );
    let s = statuses(&poll(&mut c, 2 * MS));
    assert!(!s[0].calibrated);
}

#[test]
fn vmc_gets_each_frame_before_the_joints_go_out() {
    let mut cfg = BeholderConfig::default();
    cfg.streaming.vmc_target = "127.0.0.1:39539".into();
    let mut c = Core::new(cfg, EPOCH, false);
    feed(&mut c, hello(1, true), b"h", Duration::ZERO);
    let mut out = Vec::new();
    c.trigger_sent(1, MS, 1, vec![], &mut out);
    feed(&mut c, rays(1, 1, 1), b"r", 2 * MS);
    let out = poll(&mut c, 3 * MS);
    let stream = out.iter().position(|e| matches!(e, Effect::Stream { .. }));
    let joints = out.iter().position(
        |e| matches!(e, Effect::Publish(env) if matches!(env.message, Message::Joints(_))),
    );
    assert!(stream.is_some() && stream < joints, "{out:?}");
}

#[test]
fn a_replayed_frame_starts_matching_by_itself() {
    let mut c = core();
    let mut out = Vec::new();
    let frame = mimikry_reconstruction::assembly::AssembledFrame {
        frame: 4,
        rays: vec![],
        reported: Default::default(),
        complete: true,
        exposures: Default::default(),
    };
    c.replay_frame(frame, MS, 77, &ShellCounters::default(), &mut out);
    assert_eq!(c.tracking_state(), TrackingState::Matching);
    assert_eq!(joints(&out), vec![(4, 77)]);
}
