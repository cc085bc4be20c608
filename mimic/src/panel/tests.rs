//! The panels' contents, without egui or a window: what the spotter table
//! and the instruction say, and the plugin on `MinimalPlugins`.

use bevy::prelude::*;
use mimikry_protocol::{CommandAction, Counter, CounterName, DaemonKind, Status, TrackingState};

use super::spotters::{COLUMNS, rows};
use super::status::instruction;
use super::{PanelPlugin, PanelState};
use crate::view::{SpotterView, SystemView};

fn status(daemon: DaemonKind, calibrated: bool, counters: Vec<Counter>) -> Status {
    Status {
        daemon,
        state: "detecting".into(),
        frame_rate_hz: 59.6,
        calibrated,
        reprojection_rms_px: Some(0.123),
        blobs_per_frame: 12.25,
        acked_command_id: None,
        message: Some("all well".into()),
        counters,
    }
}

fn view() -> SystemView {
    let mut view = SystemView::default();
    view.spotters.insert(
        1,
        SpotterView {
            name: Some("cam1".into()),
            status: Some(status(
                DaemonKind::Spotter,
                true,
                vec![Counter::new(CounterName::DroppedFrames, 3)],
            )),
            last_seen_s: 10.0,
            ..Default::default()
        },
    );
    view.spotters.insert(
        2,
        SpotterView {
            last_seen_s: 10.0,
            ..Default::default()
        },
    );
    view
}

#[test]
fn the_spotter_table_says_what_each_spotter_last_said() {
    let rows = rows(&view(), 10.5, 1.0);
    assert_eq!(rows.len(), 2);
    assert_eq!(rows[0].name, "cam1");
    assert_eq!(rows[0].state, "detecting");
    assert_eq!(rows[0].message.as_deref(), Some("all well"));
    assert_eq!(
        rows[0].cells,
        ["yes", "60", "12.2", "3", "0.12", "-", "-", "-", "-"].map(String::from)
    );
    assert_eq!(rows[0].cells.len() + 2, COLUMNS.len());
    // Heard of, no Status yet: its id and a question mark.
    assert_eq!((rows[1].name.as_str(), rows[1].state.as_str()), ("2", "?"));
    // A camera that stopped delivering shows in the state, its reason on hover.
    let mut failing = view();
    let st = failing
        .spotters
        .get_mut(&1)
        .unwrap()
        .status
        .as_mut()
        .unwrap();
    st.counters
        .push(Counter::new(CounterName::CameraFailing, 1));
    st.message = Some("rpicam:0: no frame for 140 ms (the camera stalled)".into());
    let failing_rows = super::spotters::rows(&failing, 10.5, 1.0);
    assert_eq!(failing_rows[0].state, "detecting, camera failing");
    assert!(
        failing_rows[0]
            .message
            .as_deref()
            .unwrap()
            .contains("stalled")
    );
}

#[test]
fn a_silent_spotter_is_offline_unless_the_beholder_says_otherwise() {
    let mut view = view();
    let rows_at = |view: &SystemView| rows(view, 12.0, 1.0);
    assert!(rows_at(&view).iter().all(|r| r.state == "offline"));
    // The beholder's word wins over the mimic's own clock, both ways.
    view.beholder = Some(status(
        DaemonKind::Beholder,
        true,
        vec![
            Counter::new(CounterName::SpotterOnline(1), 1),
            Counter::new(CounterName::SpotterOnline(2), 0),
            Counter::new(CounterName::SpotterDeliveryUs(1), 13_460),
            Counter::new(
                CounterName::SpotterClockOffsetUs(1),
                CounterName::signed(-1_250),
            ),
            Counter::new(CounterName::SpotterFrameAgeUs(1), 41_870),
            Counter::new(CounterName::SpotterResidualUm(1), 452),
            Counter::new(CounterName::SpotterMoved(1), 0),
            Counter::new(CounterName::SpotterCorrectionMdeg(1), 499),
            Counter::new(CounterName::SpotterCorrectionUm(1), 10_134),
            Counter::new(CounterName::AlignmentMode, 0),
            Counter::new(CounterName::AlignmentDelayUs, 48_520),
        ],
    ));
    let rows = rows_at(&view);
    assert_eq!(rows[0].state, "detecting");
    assert_eq!(rows[0].cells[5], "13.5");
    assert_eq!(rows[0].cells[6], "-1.25");
    assert_eq!(rows[0].cells[7], "41.9");
    assert_eq!(rows[0].cells[8], "0.45, corrected 0.50 deg 10.1 mm");
    // Held for moved: said in the state, first.
    let beholder = view.beholder.as_mut().unwrap();
    beholder.counters.retain(|c| !c.name.contains("correction"));
    beholder
        .counters
        .push(Counter::new(CounterName::SpotterMoved(1), 1));
    beholder
        .counters
        .retain(|c| c.name != "spotter_1_moved" || c.value == 1);
    let moved = rows_at(&view);
    assert_eq!(moved[0].state, "detecting, moved");
    assert_eq!(moved[0].cells[8], "0.45");
    assert_eq!(
        super::status::alignment_line(view.beholder.as_ref().unwrap()).as_deref(),
        Some("cameras aligned in time: accurate, the joints 48.5 ms behind the trigger")
    );
    assert_eq!(rows[1].state, "offline");
    assert_eq!(super::spotters::rows(&view, 10.0, 1.0)[1].state, "offline");
}

#[test]
fn the_instruction_follows_the_tracking_state_and_the_pose() {
    let tpose = Some("Stand in a T-pose facing any direction.");
    assert_eq!(instruction(TrackingState::Matching, Some(true)), tpose);
    assert_eq!(instruction(TrackingState::Lost, None), tpose);
    assert!(
        instruction(TrackingState::Idle, Some(false)).is_some_and(|t| t.contains("floor target"))
    );
    assert!(
        instruction(TrackingState::Idle, Some(true)).is_some_and(|t| t.contains("Match model"))
    );
    assert!(instruction(TrackingState::Idle, None).is_some_and(|t| t.contains("Match model")));
    assert_eq!(instruction(TrackingState::Tracking, Some(true)), None);
}

#[test]
fn the_previews_start_from_the_configured_settings() {
    let mut config = crate::config::MimicConfig::default();
    config.images.jpeg_quality = 55;
    config.images.downscale = 2;
    let mut app = App::new();
    app.add_plugins(MinimalPlugins)
        .add_plugins(crate::CorePlugin {
            config,
            mode: crate::AppMode::Live,
        })
        .add_plugins(PanelPlugin);
    app.update();
    let CommandAction::ImageStream {
        jpeg_quality,
        downscale,
        ..
    } = app.world().resource::<crate::PreviewRequest>().command()
    else {
        panic!("not an image command");
    };
    assert_eq!((jpeg_quality, downscale), (55, 2));
    let state = app.world().resource::<PanelState>();
    assert_eq!(state.target, 0, "commands go to every spotter at first");
    assert_eq!(state.threshold, 160);
}

fn wand_camera(id: u16, coverage: Vec<u32>) -> mimikry_protocol::WandCamera {
    mimikry_protocol::WandCamera {
        spotter_id: id,
        name: format!("cam{id}"),
        views: 812,
        coverage_cols: 4,
        coverage_rows: 3,
        coverage,
        width_px: 640,
        height_px: 480,
        samples_used: None,
        reprojection_rms_px: None,
        moved_mm: None,
    }
}

#[test]
fn the_wand_window_offers_the_steps_that_make_sense_and_says_the_result() {
    use super::wand::{camera_line, grades_text, heat_colour, result_line, steps_enabled};
    use mimikry_protocol::{Envelope, Message, WandPhase, WandProgress};

    // Start, Stop and solve, Accept, Discard.
    assert_eq!(steps_enabled(None), [true, false, false, false]);
    assert_eq!(
        steps_enabled(Some(WandPhase::Collecting)),
        [false, true, false, true]
    );
    assert_eq!(
        steps_enabled(Some(WandPhase::Solved)),
        [true, false, true, true]
    );
    assert_eq!(
        steps_enabled(Some(WandPhase::Failed)),
        [true, false, false, true]
    );
    assert_eq!(
        steps_enabled(Some(WandPhase::Accepted)),
        [true, false, false, false]
    );
    // Empty cells are grey; fuller cells are brighter, the fullest pale yellow.
    let empty = heat_colour(0, 10);
    assert_eq!(empty, heat_colour(0, 0));
    let brightness =
        |c: bevy_egui::egui::Color32| u32::from(c.r()) + u32::from(c.g()) + u32::from(c.b());
    let ramp: Vec<u32> = (1..=10).map(|n| brightness(heat_colour(n, 10))).collect();
    assert!(ramp.windows(2).all(|w| w[0] < w[1]), "{ramp:?}");
    assert_eq!(
        heat_colour(10, 10),
        bevy_egui::egui::Color32::from_rgb(255, 240, 120)
    );
    assert_ne!(heat_colour(1, 10), empty);

    let mut progress = WandProgress {
        phase: WandPhase::Collecting,
        collected_s: 12.5,
        cameras: vec![wand_camera(1, vec![0, 1, 2, 3, 0, 0, 0, 0, 9, 9, 9, 9])],
        grade: None,
        mean_ray_error_mm: None,
        wand_length_rms_mm: None,
        samples_used: None,
        message: Some("wave the wand".into()),
    };
    assert_eq!(camera_line(&progress.cameras[0]), "cam1: 812 views");
    assert_eq!(result_line(&progress), None);
    // The view keeps the beholder's last word.
    let mut view = SystemView::default();
    view.ingest(
        crate::view::Inbound::Message {
            envelope: Box::new(Envelope {
                spotter_id: 0,
                frame: 0,
                sender_epoch: 5,
                sent_unix_ns: 0,
                message: Message::WandProgress(progress.clone()),
            }),
            received_unix_ns: 0,
        },
        1.0,
    );
    assert_eq!(view.wand.as_ref(), Some(&progress));

    progress.phase = WandPhase::Solved;
    progress.grade = Some("Excellent".into());
    progress.mean_ray_error_mm = Some(0.512);
    progress.wand_length_rms_mm = Some(0.468);
    progress.samples_used = Some(3400);
    let c = &mut progress.cameras[0];
    c.samples_used = Some(3012);
    c.reprojection_rms_px = Some(0.207);
    c.moved_mm = Some(1.46);
    assert_eq!(
        camera_line(&progress.cameras[0]),
        "cam1: 812 views, 0.21 px, 3012 samples, moved 1.5 mm"
    );
    assert_eq!(
        result_line(&progress).as_deref(),
        Some("Excellent: mean ray error 0.51 mm, wand length RMS 0.47 mm, 3400 samples")
    );
    // A single waved marker has no length.
    progress.wand_length_rms_mm = None;
    assert_eq!(
        result_line(&progress).as_deref(),
        Some("Excellent: mean ray error 0.51 mm, a single marker (no length), 3400 samples")
    );
    let grades = grades_text();
    assert!(
        grades.contains("Exceptional <= 0.5 / 0.3") && grades.ends_with("else Poor"),
        "{grades}"
    );
}
