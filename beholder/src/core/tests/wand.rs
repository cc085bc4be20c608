//! The live wand calibration in the core: collecting, the coverage the
//! mimic draws, the solve and save handed to the shell, the poses sent.

use mimikry_calibration::Calibration;
use mimikry_calibration::report::{CameraReport, Grade, Report};
use mimikry_protocol::{WandPhase, WandProgress, WandStep};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};

use super::*;
use crate::core::WandSolution;
use crate::core::wand::{COVERAGE_COLS, COVERAGE_ROWS};

fn blobs(id: u16, frame: u64, px: &[[f32; 2]]) -> Envelope {
    let rays = px
        .iter()
        .map(|p| Ray {
            origin_m: [0.0; 3],
            direction: [0.0, 0.0, 1.0],
            distorted_px: *p,
            area_px: 9,
            mean_intensity: 200.0,
        })
        .collect();
    from(
        id,
        1,
        frame,
        Message::Rays(Rays {
            captured_unix_ns: 0,
            exposure: None,
            rays,
        }),
    )
}

fn step(core: &mut Core, s: WandStep, at: Duration) -> Vec<Effect> {
    command(core, 40, CommandAction::WandCalibration { step: s }, at)
}

fn progress(effects: &[Effect]) -> Vec<WandProgress> {
    effects
        .iter()
        .filter_map(|e| match e {
            Effect::Publish(env) => match &env.message {
                Message::WandProgress(p) => Some(p.clone()),
                _ => None,
            },
            _ => None,
        })
        .collect()
}

fn solution(ids: &[u16]) -> WandSolution {
    let lens = mimikry_geometry::builtin_rig("ring6")
        .expect("ring6")
        .cameras()[0]
        .intrinsics;
    let cameras = ids
        .iter()
        .map(|id| CameraReport {
            name: format!("cam{id}"),
            samples_used: 3000,
            views_dropped: 2,
            coverage: 0.8,
            reprojection_rms_px: 0.21,
            moved_from_previous_mm: Some(1.5),
            turned_from_previous_deg: Some(0.01),
            focal_change_percent: None,
            principal_point_change_px: None,
        })
        .collect();
    let poses = ids
        .iter()
        .map(|id| {
            Isometry3::from_parts(
                Translation3::new(f64::from(*id), 2.0, 2.5),
                UnitQuaternion::from_euler_angles(0.1, 0.2, f64::from(*id)),
            )
        })
        .collect();
    WandSolution {
        spotter_ids: ids.to_vec(),
        names: ids.iter().map(|id| format!("cam{id}")).collect(),
        calibration: Calibration {
            world_from_camera: poses,
            intrinsics: vec![lens; ids.len()],
            report: Report {
                wand_mm: vec![0.0, 150.0, 500.0],
                samples: 3420,
                samples_used: 3400,
                mean_ray_error_mm: 0.51,
                wand_length_rms_mm: 0.47,
                wand_length_mean_error_mm: 0.0,
                reprojection_rms_px: 0.2,
                grade: Grade::Excellent,
                iterations: 7,
                rounds: 2,
                world_frame: "l_frame".into(),
                l_frame_arms_mm: Some([1000.0, 500.0]),
                l_frame_height_mm: Some(0.0),
                cameras,
            },
            kept: vec![],
        },
        source: "wand 0,150,500".into(),
        l_frame_instants: 60,
        samples: 3420,
        aligned: false,
    }
}

#[test]
fn the_spotters_are_told_to_send_their_blobs_for_the_whole_collection() {
    let forwarded = |s: WandStep| {
        let c = Command {
            command_id: 8,
            action: CommandAction::WandCalibration { step: s },
        };
        let env = routing::forward(0, &c, EPOCH, 1).expect("forwarded");
        match env.message {
            Message::Command(c) => (c.command_id, c.action),
            other => panic!("{other:?}"),
        }
    };
    assert_eq!(
        forwarded(WandStep::Start),
        (8, CommandAction::Wand { on: true })
    );
    for s in [WandStep::Stop, WandStep::Accept, WandStep::Discard] {
        assert_eq!(forwarded(s), (8, CommandAction::Wand { on: false }));
    }
}

#[test]
fn collecting_counts_each_cameras_wand_views_where_they_fall_in_its_image() {
    let mut core = core();
    for id in [1, 2] {
        feed(&mut core, hello(id, false), b"h", MS);
    }
    // Before a start nothing is kept.
    feed(&mut core, blobs(1, 1, &[[10.0, 10.0]; 3]), b"r", 2 * MS);
    let started = progress(&step(&mut core, WandStep::Start, 10 * MS));
    assert_eq!(started.len(), 1, "the start is told at once");
    assert_eq!(started[0].phase, WandPhase::Collecting);
    assert!(started[0].cameras.is_empty());
    // cam1 sees the wand's three markers near its top-left and bottom-right
    // corners (640 x 480); cam2 sees two blobs: no view.
    let px = [[5.0, 5.0], [30.0, 20.0], [639.0, 479.0]];
    for frame in 2..12 {
        feed(&mut core, blobs(1, frame, &px), b"r", 20 * MS);
        feed(&mut core, blobs(2, frame, &px[..2]), b"r", 20 * MS);
    }
    assert!(
        progress(&poll(&mut core, 300 * MS)).is_empty(),
        "not yet due"
    );
    let p = progress(&poll(&mut core, 600 * MS));
    assert_eq!(p.len(), 1, "progress twice a second");
    let p = &p[0];
    assert_eq!(p.phase, WandPhase::Collecting);
    assert!((p.collected_s - 0.59).abs() < 1e-3, "{}", p.collected_s);
    let cam1 = &p.cameras[0];
    assert_eq!((cam1.spotter_id, cam1.name.as_str()), (1, "cam1"));
    assert_eq!((cam1.width_px, cam1.height_px), (640, 480));
    assert_eq!(cam1.views, 10);
    assert_eq!(
        (cam1.coverage_cols, cam1.coverage_rows),
        (COVERAGE_COLS, COVERAGE_ROWS)
    );
    let cols = usize::from(COVERAGE_COLS);
    assert_eq!(cam1.coverage.len(), cols * usize::from(COVERAGE_ROWS));
    // 640 / 16 = 40 px a column, 480 / 12 = 40 px a row.
    assert_eq!(
        cam1.coverage[0], 20,
        "two markers in the first cell, 10 views"
    );
    assert_eq!(cam1.coverage[cam1.coverage.len() - 1], 10);
    assert_eq!(cam1.coverage.iter().sum::<u32>(), 30);
    let cam2 = &p.cameras[1];
    assert_eq!(cam2.views, 0);
    assert_eq!(cam2.coverage.iter().sum::<u32>(), 0);
    // Stop hands every frame, both cameras' blobs, to the shell.
    let out = step(&mut core, WandStep::Stop, 700 * MS);
    let job = out
        .iter()
        .find_map(|e| match e {
            Effect::SolveWand(job) => Some(job.clone()),
            _ => None,
        })
        .expect("a solve");
    assert_eq!(
        job.frames.len(),
        10,
        "the frame before the start is not kept"
    );
    assert_eq!(job.frames[0].frame, 2);
    assert_eq!(job.frames[0].blobs_px[&1].len(), 3);
    assert_eq!(job.frames[0].blobs_px[&2], vec![[5.0, 5.0], [30.0, 20.0]]);
    assert_eq!(job.names[&2], "cam2");
    // Stopped, nothing more is kept and no progress is due.
    feed(&mut core, blobs(1, 20, &px), b"r", 800 * MS);
    assert!(progress(&poll(&mut core, 2000 * MS)).is_empty());
}

#[test]
fn a_single_markers_solve_reports_no_wand_length() {
    let mut cfg = BeholderConfig::default();
    cfg.wand.markers_mm = vec![0.0];
    let mut core = Core::new(cfg, EPOCH, false);
    for id in [3, 5] {
        feed(&mut core, hello(id, false), b"h", MS);
    }
    step(&mut core, WandStep::Start, 10 * MS);
    step(&mut core, WandStep::Stop, 30 * MS);
    let mut out = Vec::new();
    core.wand_solved(Ok(solution(&[3, 5])), 40 * MS, 9, &mut out);
    let p = &progress(&out)[0];
    assert_eq!(p.phase, WandPhase::Solved);
    assert_eq!(p.mean_ray_error_mm, Some(0.51));
    assert_eq!(p.wand_length_rms_mm, None);
}

#[test]
fn the_start_tells_how_far_below_the_l_frames_marker_centres_the_floor_is_taken() {
    let mut cfg = BeholderConfig::default();
    cfg.wand.l_frame_height_mm = 25.0;
    let mut core = Core::new(cfg, EPOCH, false);
    let p = &progress(&step(&mut core, WandStep::Start, 10 * MS))[0];
    let message = p.message.as_deref().unwrap();
    assert!(
        message.contains("25 mm below its marker centres") && message.contains("l_frame_height_mm"),
        "{message}"
    );
}

#[test]
fn a_solved_calibration_is_saved_then_its_poses_go_to_each_spotter() {
    let mut core = core();
    for id in [3, 5] {
        feed(&mut core, hello(id, false), b"h", MS);
    }
    step(&mut core, WandStep::Start, 10 * MS);
    // Accept before a solve: refused, nothing saved.
    let out = step(&mut core, WandStep::Accept, 20 * MS);
    assert!(!out.iter().any(|e| matches!(e, Effect::SaveWand(_))));
    let p = progress(&out);
    assert!(
        p[0].message
            .as_deref()
            .unwrap()
            .contains("no solved wand calibration"),
        "{p:?}"
    );
    step(&mut core, WandStep::Stop, 30 * MS);
    let mut out = Vec::new();
    core.wand_solved(Ok(solution(&[3, 5])), 40 * MS, 9, &mut out);
    let p = &progress(&out)[0];
    assert_eq!(p.phase, WandPhase::Solved);
    assert_eq!(p.grade.as_deref(), Some("Excellent"));
    assert_eq!(p.mean_ray_error_mm, Some(0.51));
    assert_eq!(p.wand_length_rms_mm, Some(0.47));
    assert_eq!(p.samples_used, Some(3400));
    assert_eq!(p.cameras.len(), 2, "{p:?}");
    assert_eq!(p.cameras[1].reprojection_rms_px, Some(0.21));
    assert_eq!(p.cameras[1].moved_mm, Some(1.5));
    // Nothing is sent to the spotters before the files are written.
    let out = step(&mut core, WandStep::Accept, 50 * MS);
    assert!(!out.iter().any(|e| matches!(e, Effect::ToSpotters(_))));
    let Some(Effect::SaveWand(saved)) = out.iter().find(|e| matches!(e, Effect::SaveWand(_)))
    else {
        panic!("{out:?}");
    };
    assert_eq!(saved.names, vec!["cam3", "cam5"]);
    // Saving failed: told, the spotters keep their poses.
    let mut out = Vec::new();
    core.wand_saved(Err("disk full".into()), 60 * MS, 9, &mut out);
    assert!(!out.iter().any(|e| matches!(e, Effect::ToSpotters(_))));
    assert!(
        progress(&out)[0]
            .message
            .as_deref()
            .unwrap()
            .contains("disk full")
    );
    assert_eq!(progress(&out)[0].phase, WandPhase::Solved);
    let mut out = Vec::new();
    core.wand_saved(Ok("calibration".into()), 70 * MS, 9, &mut out);
    let sent: Vec<(u16, CommandAction)> = out
        .iter()
        .filter_map(|e| match e {
            Effect::ToSpotters(env) => match &env.message {
                Message::Command(c) => Some((env.spotter_id, c.action.clone())),
                _ => None,
            },
            _ => None,
        })
        .collect();
    assert_eq!(sent.len(), 2);
    let truth = solution(&[3, 5]).calibration.world_from_camera;
    for ((id, action), pose) in sent.iter().zip(&truth) {
        let CommandAction::SetPose { pose: p } = action else {
            panic!("{action:?}");
        };
        let q = pose.rotation.coords;
        assert_eq!(p.world_from_camera_rotation_xyzw, [q.x, q.y, q.z, q.w]);
        assert_eq!(p.centre_m, <[f64; 3]>::from(pose.translation.vector));
        assert_eq!(p.source, "wand 0,150,500");
        assert_eq!(p.centre_m[0], f64::from(*id));
    }
    let p = &progress(&out)[0];
    assert_eq!(p.phase, WandPhase::Accepted);
    assert!(
        p.message.as_deref().unwrap().contains("calibration"),
        "{p:?}"
    );
}

#[test]
fn a_failed_solve_or_a_discard_is_told_and_collecting_ends_at_its_limit() {
    let mut core = core();
    feed(&mut core, hello(1, false), b"h", MS);
    step(&mut core, WandStep::Start, 10 * MS);
    step(&mut core, WandStep::Stop, 30 * MS);
    let mut out = Vec::new();
    core.wand_solved(
        Err("the take does not start with the L-frame".into()),
        40 * MS,
        9,
        &mut out,
    );
    let p = &progress(&out)[0];
    assert_eq!(p.phase, WandPhase::Failed);
    assert!(p.message.as_deref().unwrap().contains("L-frame"));
    let p = &progress(&step(&mut core, WandStep::Discard, 50 * MS))[0];
    assert_eq!(p.phase, WandPhase::Discarded);
    // Collecting stops by itself after [wand] max_seconds (120 s).
    step(&mut core, WandStep::Start, Duration::from_secs(1));
    let px = [[5.0, 5.0], [30.0, 20.0], [600.0, 400.0]];
    feed(&mut core, blobs(1, 1, &px), b"r", Duration::from_secs(100));
    feed(&mut core, blobs(1, 2, &px), b"r", Duration::from_secs(122));
    feed(&mut core, blobs(1, 3, &px), b"r", Duration::from_secs(123));
    let out = step(&mut core, WandStep::Stop, Duration::from_secs(130));
    let Some(Effect::SolveWand(job)) = out.iter().find(|e| matches!(e, Effect::SolveWand(_)))
    else {
        panic!("{out:?}");
    };
    assert_eq!(job.frames.len(), 1, "frames after the limit are not kept");
}

#[test]
fn uncalibrated_spotters_exposures_are_kept_on_the_beholders_clock() {
    use mimikry_protocol::Exposure;
    let mut core = core();
    for id in [1, 2] {
        feed(&mut core, hello(id, false), b"h", MS);
    }
    step(&mut core, WandStep::Start, 10 * MS);
    // Spotter 1's clock is 20 ms ahead of the beholder's, spotter 2's 7 ms
    // behind; each camera exposed its first row 5 ms before the trigger
    // (1 ms exposure), the messages take 0.1 ms each way.
    let base_ns: u64 = 1_800_000_000_000_000_000;
    let offsets_ns: [i64; 2] = [20_000_000, -7_000_000];
    let px = [[5.0, 5.0], [30.0, 20.0], [600.0, 400.0]];
    for frame in 1..=30u64 {
        let at = Duration::from_millis(20 + 17 * frame);
        let trigger_ns = base_ns + frame * 16_666_667;
        let mut out = Vec::new();
        core.trigger_sent(frame, at, trigger_ns, b"t".to_vec(), &mut out);
        for (id, offset) in [1u16, 2].into_iter().zip(offsets_ns) {
            let spotter = |beholder_ns: u64| (beholder_ns as i64 + offset) as u64;
            let mut env = blobs(id, frame, &px);
            env.sent_unix_ns = spotter(trigger_ns + 2_100_000);
            if let Message::Rays(r) = &mut env.message {
                r.captured_unix_ns = spotter(trigger_ns + 100_000);
                r.exposure = Some(Exposure {
                    start_unix_ns: spotter(trigger_ns - 5_000_000),
                    exposure_ns: 1_000_000,
                    readout_ns: 23_300_000,
                    rows_px: 480,
                    camera_frame: frame,
                });
            }
            core.spotter_message(env, b"r".to_vec(), at, trigger_ns + 2_200_000, &mut out);
        }
    }
    let out = step(&mut core, WandStep::Stop, 700 * MS);
    let job = out
        .iter()
        .find_map(|e| match e {
            Effect::SolveWand(job) => Some(job.clone()),
            _ => None,
        })
        .expect("a solve");
    assert_eq!(job.frames.len(), 30);
    for f in &job.frames {
        let trigger_ns = base_ns + f.frame * 16_666_667;
        for id in [1u16, 2] {
            let e = f.exposed.get(&id).expect("the exposure kept");
            let error_ns = e.first_row_mid_unix_ns - (trigger_ns - 4_500_000) as i64;
            assert!(
                error_ns.abs() < 100_000,
                "frame {} spotter {id}: {error_ns} ns off",
                f.frame
            );
            assert_eq!(
                (e.readout_ns, e.rows_px, e.camera_frame),
                (23_300_000, 480, f.frame)
            );
        }
    }
}

#[test]
fn a_step_that_cannot_be_carried_out_is_refused_in_the_acknowledging_status() {
    let mut core = core();
    poll(&mut core, Duration::ZERO);
    // Nothing collecting, nothing solved: both refused, nothing done.
    for (k, (id, s, says)) in [
        (
            41,
            WandStep::Stop,
            "wand calibration stop refused: no wand calibration is collecting",
        ),
        (
            42,
            WandStep::Accept,
            "wand calibration accept refused: no solved wand calibration to accept",
        ),
    ]
    .into_iter()
    .enumerate()
    {
        let t0 = (k as u32 + 1) * 10_000 * MS;
        let out = command(
            &mut core,
            id,
            CommandAction::WandCalibration { step: s },
            t0,
        );
        assert!(
            !out.iter()
                .any(|e| matches!(e, Effect::SaveWand(_) | Effect::SolveWand(_)))
        );
        let st = statuses(&poll(&mut core, t0 + 1000 * MS));
        assert_eq!(st[0].acked_command_id, Some(id));
        assert!(st[0].refused(id), "{st:?}");
        assert_eq!(st[0].message.as_deref(), Some(says));
        // Said once; the counter stays while it is the command acknowledged.
        let later = statuses(&poll(&mut core, t0 + 3000 * MS));
        assert!(later[0].refused(id), "{later:?}");
        assert_ne!(later[0].message.as_deref(), Some(says));
    }
    // A step carried out is acknowledged without a refusal.
    let start = CommandAction::WandCalibration {
        step: WandStep::Start,
    };
    command(&mut core, 43, start, 40_000 * MS);
    let st = statuses(&poll(&mut core, 41_000 * MS));
    assert_eq!(st[0].acked_command_id, Some(43));
    assert!(!st[0].refused(43) && !st[0].refused(42), "{st:?}");
}
