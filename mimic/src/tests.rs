//! The mimic's systems on `MinimalPlugins`: no window, no GPU, no sockets.

use std::sync::mpsc::{Receiver, SyncSender};
use std::time::Duration;

use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use mimikry_protocol::{
    CommandAction, Counter, CounterName, DaemonKind, Envelope, JOINT_COUNT, JointSample, Joints,
    Message, Status, TrackingState,
};

use crate::commands::{CommandLog, Outcome, SendCommand};
use crate::config::{MimicConfig, RigChoice};
use crate::layers::DebugLayers;
use crate::link::{Link, Outbound};
use crate::rigs::{JointLook, JointSphere, RigMaterials, ShownRigs};
use crate::view::Inbound;
use crate::{AppMode, Connection, CorePlugin, Phase};

struct TestApp {
    app: App,
    to_mimic: SyncSender<Inbound>,
    from_mimic: Receiver<Outbound>,
}

/// Live mode with a detached link; every update advances the clock 100 ms.
fn live_app() -> TestApp {
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, AssetPlugin::default()))
        .init_asset::<Mesh>()
        .init_asset::<StandardMaterial>()
        .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_millis(
            100,
        )))
        .add_plugins(CorePlugin {
            config: MimicConfig::default(),
            mode: AppMode::Live,
        });
    let (link, to_mimic, from_mimic) = Link::detached();
    app.insert_resource(link);
    crate::link::add_link_systems(&mut app, 2.5);
    app.insert_resource(ShownRigs(RigChoice::Simple))
        .add_systems(Startup, crate::rigs::spawn_simple_rig)
        .add_systems(
            Update,
            (
                crate::rigs::update_simple_rig,
                crate::layers::ask_for_layers,
            ),
        );
    app.update();
    TestApp {
        app,
        to_mimic,
        from_mimic,
    }
}

fn message(spotter_id: u16, message: Message) -> Inbound {
    message_of_epoch(spotter_id, 1, message)
}

fn message_of_epoch(spotter_id: u16, sender_epoch: u64, message: Message) -> Inbound {
    Inbound::Message {
        envelope: Box::new(Envelope {
            spotter_id,
            frame: 7,
            sender_epoch,
            sent_unix_ns: 0,
            message,
        }),
        received_unix_ns: 0,
    }
}

fn joints(state: TrackingState, last_known: usize) -> Inbound {
    let joints: [JointSample; JOINT_COUNT] = std::array::from_fn(|i| JointSample {
        position_m: [i as f64 * 0.1, 0.5, 1.0],
        measured: i != last_known,
        known: true,
    });
    message(
        0,
        Message::Joints(Joints {
            trigger_unix_ns: 0,
            instant_unix_ns: 0,
            state,
            joints,
        }),
    )
}

fn status(acked: Option<u32>) -> Inbound {
    message(
        0,
        Message::Status(Status {
            daemon: DaemonKind::Beholder,
            state: "ModelTracking".into(),
            frame_rate_hz: 60.0,
            calibrated: true,
            reprojection_rms_px: None,
            blobs_per_frame: 0.0,
            acked_command_id: acked,
            message: None,
            counters: vec![Counter::new(CounterName::SpottersOnline, 6)],
        }),
    )
}

fn sent(t: &TestApp) -> Vec<Outbound> {
    t.from_mimic.try_iter().collect()
}

#[test]
fn a_joints_message_moves_the_spheres_and_a_last_known_joint_looks_different() {
    let mut t = live_app();
    t.to_mimic.send(joints(TrackingState::Tracking, 5)).unwrap();
    t.app.update();
    t.app.update();
    let last_known = t.app.world().resource::<RigMaterials>().last_known.clone();
    let world = t.app.world_mut();
    let mut q = world.query::<(
        &JointSphere,
        &Transform,
        &Visibility,
        &JointLook,
        &MeshMaterial3d<StandardMaterial>,
    )>();
    let mut seen = 0;
    for (JointSphere(i), tf, vis, look, material) in q.iter(world) {
        seen += 1;
        let want = Vec3::new(i.index() as f32 * 0.1, 0.5, 1.0);
        assert!(
            tf.translation.distance(want) < 1e-6,
            "joint {i} at {}",
            tf.translation
        );
        assert_eq!(*vis, Visibility::Visible);
        if i.index() == 5 {
            assert_eq!(*look, JointLook::LastKnown);
            assert_eq!(material.0, last_known);
            assert!(tf.scale.x < 1.0);
        } else {
            assert_eq!(*look, JointLook::Measured);
            assert_ne!(material.0, last_known);
        }
    }
    assert_eq!(seen, JOINT_COUNT);
    assert_eq!(
        *t.app.world().resource::<State<Phase>>().get(),
        Phase::Tracking
    );

    // Measured again: the normal look comes back.
    t.to_mimic
        .send(joints(TrackingState::Tracking, 99))
        .unwrap();
    t.app.update();
    let world = t.app.world_mut();
    let mut q = world.query::<(&JointSphere, &JointLook)>();
    assert!(q.iter(world).all(|(_, l)| *l == JointLook::Measured));
}

#[test]
fn toggling_a_debug_layer_sends_the_command() {
    let mut t = live_app();
    sent(&t);
    t.app.world_mut().resource_mut::<DebugLayers>().rays = true;
    // Asked for in Update, sent in the next frame's PreUpdate.
    t.app.update();
    t.app.update();
    let out = sent(&t);
    assert!(
        out.iter().any(|o| o.spotter_id == 0
            && o.command.action
                == CommandAction::DebugData {
                    rays: true,
                    intersections: false,
                    cameras: true,
                }),
        "{out:?}"
    );
    // Unchanged layers send nothing.
    t.app.update();
    assert!(sent(&t).is_empty());
}

#[test]
fn the_connection_follows_the_beholder_and_a_reconnect_asks_for_the_layers_again() {
    let mut t = live_app();
    let state = |t: &TestApp| *t.app.world().resource::<State<Connection>>().get();
    assert_eq!(state(&t), Connection::Disconnected);
    t.to_mimic.send(status(None)).unwrap();
    t.app.update();
    t.app.update();
    assert_eq!(state(&t), Connection::Connected);
    let out = sent(&t);
    assert!(
        out.iter()
            .any(|o| matches!(o.command.action, CommandAction::DebugData { .. })),
        "connecting asks for the debug layers: {out:?}"
    );
    // 3 s of silence (30 updates of 100 ms): disconnected, still running.
    for _ in 0..30 {
        t.app.update();
    }
    assert_eq!(state(&t), Connection::Disconnected);
    // The beholder is back (restarted: its layers are off): asked again.
    t.to_mimic.send(status(None)).unwrap();
    t.app.update();
    t.app.update();
    assert_eq!(state(&t), Connection::Connected);
    assert!(
        sent(&t)
            .iter()
            .any(|o| matches!(o.command.action, CommandAction::DebugData { .. }))
    );
}

#[test]
fn a_restarted_beholder_is_asked_to_match_again_a_reconnected_one_is_not() {
    let mut t = live_app();
    let match_sent = |t: &TestApp| {
        sent(t)
            .iter()
            .any(|o| o.command.action == CommandAction::MatchModel)
    };
    t.to_mimic
        .send(joints(TrackingState::Tracking, 99))
        .unwrap();
    t.app.update();
    t.app.update();
    assert!(!match_sent(&t), "first connection: nothing to restart");
    // The network was away, the same beholder (epoch 1) is still tracking.
    for _ in 0..30 {
        t.app.update();
    }
    t.to_mimic
        .send(joints(TrackingState::Tracking, 99))
        .unwrap();
    t.app.update();
    t.app.update();
    assert!(!match_sent(&t), "the same beholder keeps its tracking");
    // It was killed and restarted: a new epoch, and it has forgotten the model.
    for _ in 0..30 {
        t.app.update();
    }
    if let Inbound::Message { envelope, .. } = status(None) {
        t.to_mimic
            .send(message_of_epoch(0, 2, envelope.message))
            .unwrap();
    }
    t.app.update();
    t.app.update();
    assert!(!match_sent(&t), "not before its Joints say it is idle");
    if let Inbound::Message { envelope, .. } = joints(TrackingState::Idle, 99) {
        t.to_mimic
            .send(message_of_epoch(0, 2, envelope.message))
            .unwrap();
    }
    t.app.update();
    t.app.update();
    assert!(match_sent(&t), "a restarted idle beholder matches again");
}

#[test]
fn a_restarted_beholder_that_resumed_with_its_saved_skeleton_is_left_alone() {
    let mut t = live_app();
    t.to_mimic
        .send(joints(TrackingState::Tracking, 99))
        .unwrap();
    t.app.update();
    t.app.update();
    // Silent, then a new epoch re-acquiring with its saved skeleton.
    for _ in 0..30 {
        t.app.update();
    }
    for state in [TrackingState::Lost, TrackingState::Tracking] {
        if let Inbound::Message { envelope, .. } = joints(state, 99) {
            t.to_mimic
                .send(message_of_epoch(0, 2, envelope.message))
                .unwrap();
        }
        t.app.update();
        t.app.update();
    }
    assert!(
        !sent(&t)
            .iter()
            .any(|o| o.command.action == CommandAction::MatchModel),
        "a resumed beholder is not asked to match"
    );
}

#[test]
fn a_command_shows_its_acknowledgement_or_its_failure() {
    let mut t = live_app();
    t.app.world_mut().write_message(SendCommand {
        spotter_id: 0,
        action: CommandAction::MatchModel,
    });
    t.app.update();
    let out = sent(&t);
    let id = out
        .iter()
        .find(|o| o.command.action == CommandAction::MatchModel)
        .map(|o| o.command.command_id)
        .unwrap();
    assert_eq!(
        t.app
            .world()
            .resource::<CommandLog>()
            .last_labelled("match model")
            .unwrap()
            .outcome,
        Outcome::Pending
    );
    t.to_mimic.send(status(Some(id))).unwrap();
    t.app.update();
    let log = t.app.world().resource::<CommandLog>();
    let e = log.last_labelled("match model").unwrap();
    assert_eq!(e.outcome, Outcome::Acked);
    assert_eq!(e.acks, vec![(DaemonKind::Beholder, 0)]);

    // The network thread could not send one: the panel says why.
    t.app.world_mut().write_message(SendCommand {
        spotter_id: 3,
        action: CommandAction::EstimatePose,
    });
    t.app.update();
    let id = sent(&t)
        .iter()
        .find(|o| o.command.action == CommandAction::EstimatePose)
        .map(|o| o.command.command_id)
        .unwrap();
    t.to_mimic
        .send(Inbound::SendFailed {
            command_id: id,
            reason: "no beholder at tcp://127.0.0.1:7003".into(),
        })
        .unwrap();
    t.app.update();
    let log = t.app.world().resource::<CommandLog>();
    assert_eq!(
        log.last_labelled("estimate pose (spotter 3)")
            .unwrap()
            .outcome,
        Outcome::Failed("no beholder at tcp://127.0.0.1:7003".into())
    );
}

/// A replay of a simulated take: it loads, plays, steps and pauses.
#[test]
fn a_replay_loads_plays_and_steps() {
    use mimikry_sim::rays::{RayOptions, write_ray_recording};
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("take.mrec");
    let truth = dir.path().join("truth.csv");
    let rig = mimikry_geometry::Rig::load("builtin:ring6").unwrap();
    let motion =
        mimikry_sim::Motion::load("builtin:walk", None, mimikry_sim::MotionOptions::default())
            .unwrap();
    write_ray_recording(
        &rig,
        &motion,
        Some(240),
        &RayOptions::default(),
        &rec,
        &truth,
    )
    .unwrap();

    let mut app = App::new();
    app.add_plugins(MinimalPlugins)
        .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_millis(
            50,
        )))
        .add_plugins(CorePlugin {
            config: MimicConfig::default(),
            mode: AppMode::Replay,
        })
        .add_plugins(crate::replay::ReplayPlugin { path: rec.clone() });
    // The rig's cameras come from the recording's metadata.
    assert_eq!(
        app.world()
            .resource::<crate::view::SystemView>()
            .cameras
            .len(),
        6
    );
    for _ in 0..200 {
        app.update();
        if app.world().resource::<crate::replay::ReplayTake>().loaded {
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let take = app.world().resource::<crate::replay::ReplayTake>();
    assert!(take.loaded && take.error.is_none(), "{:?}", take.error);
    assert_eq!(take.frames.len(), 240);
    assert_eq!(take.progress(), Some(1.0));
    let (tracked, _) = crate::replay::tracked(take);
    assert!(tracked > 200, "{tracked} tracked frames");

    // The export dialog's files are exactly what `beholder replay` writes.
    let frames: Vec<_> = take
        .frames
        .iter()
        .map(|f| (f.out.clone(), f.trigger_unix_ns, f.time_s))
        .collect();
    let out = |name: &str| dir.path().join(name).display().to_string();
    let paths = [out("m.csv"), out("m.c3d"), out("m.bvh")];
    let progress = std::sync::atomic::AtomicU32::new(0);
    let said = crate::replay::export(&frames, &paths, &progress).unwrap();
    assert!(said.contains("m.bvh"), "{said}");
    assert_eq!(progress.load(std::sync::atomic::Ordering::Relaxed), 1000);
    let (b_csv, b_c3d, b_bvh) = (out("b.csv"), out("b.c3d"), out("b.bvh"));
    mimikry_replay::replay(
        &rec,
        std::path::Path::new(&b_csv),
        None,
        &mimikry_reconstruction::ProcessorConfig::default(),
        (
            mimikry_recording::ReadOptions::default(),
            mimikry_reconstruction::alignment::AlignMode::default(),
        ),
        mimikry_replay::Exports {
            bvh: Some(std::path::Path::new(&b_bvh)),
            c3d: Some(std::path::Path::new(&b_c3d)),
        },
    )
    .unwrap();
    for (a, b) in paths.iter().zip([&b_csv, &b_c3d, &b_bvh]) {
        assert!(
            std::fs::read(a).unwrap() == std::fs::read(b).unwrap(),
            "{a} differs from {b}"
        );
    }
    assert!(crate::replay::export(&[], &paths, &progress).is_err());

    // Playing: 10 updates of 50 ms at speed 1 is 0.5 s into the take.
    let start = app
        .world()
        .resource::<crate::replay::ReplayClock>()
        .position_s;
    for _ in 0..10 {
        app.update();
    }
    let p = app
        .world()
        .resource::<crate::replay::ReplayClock>()
        .position_s;
    assert!((p - start - 0.5).abs() < 0.02, "{start} -> {p}");
    let frame_now = |app: &App| {
        app.world()
            .resource::<crate::view::SystemView>()
            .joints
            .as_ref()
            .map(|(f, _)| *f)
            .unwrap()
    };
    let shown = frame_now(&app);

    // A step pauses and shows the next frame.
    app.world_mut()
        .resource_scope(|world, mut clock: Mut<crate::replay::ReplayClock>| {
            let take = world.resource::<crate::replay::ReplayTake>();
            clock.step(take, 1);
        });
    app.update();
    app.update();
    assert_eq!(frame_now(&app), shown + 1);
    assert!(!app.world().resource::<crate::replay::ReplayClock>().playing);

    // Commands other than the debug layers need a live system.
    app.world_mut().write_message(SendCommand {
        spotter_id: 0,
        action: CommandAction::MatchModel,
    });
    app.update();
    let log = app.world().resource::<CommandLog>();
    assert!(matches!(
        log.last_labelled("match model").unwrap().outcome,
        Outcome::Failed(_)
    ));
}

#[test]
fn a_live_recording_shows_the_cameras_it_recorded() {
    use mimikry_protocol::{CameraPose, Hello, Trigger, encode};
    use mimikry_recording::{Content, FileHeader, Writer};
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("live.mrec");
    // As the beholder writes it: no rig in the metadata, the spotters'
    // Hello and CameraPose first.
    let header = FileHeader {
        content: Content::Rays,
        metadata: "producer = \"beholder\"\n".into(),
    };
    let mut w = Writer::create(&rec, &header).unwrap();
    let mut append = |spotter_id: u16, frame: u64, message: Message| {
        let env = Envelope {
            spotter_id,
            frame,
            sender_epoch: 1,
            sent_unix_ns: 0,
            message,
        };
        w.append(frame * 16_000_000, &encode(&env).unwrap())
            .unwrap();
    };
    append(
        4,
        0,
        Message::Hello(Hello {
            name: "north".into(),
            width_px: 1640,
            height_px: 1232,
            software_version: "0".into(),
            calibrated: true,
        }),
    );
    append(
        4,
        0,
        Message::CameraPose(CameraPose {
            name: "north".into(),
            width_px: 1640,
            height_px: 1232,
            focal_px: [1200.0, 1200.0],
            principal_point_px: [820.0, 616.0],
            world_from_camera_rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
            centre_m: [0.0, 3.0, 2.2],
            reprojection_rms_px: 0.3,
        }),
    );
    for frame in 1..=5 {
        append(
            0,
            frame,
            Message::Trigger(Trigger {
                trigger_unix_ns: frame * 16_000_000,
            }),
        );
    }
    w.sync().unwrap();
    drop(w);

    let mut app = App::new();
    app.add_plugins(MinimalPlugins)
        .add_plugins(CorePlugin {
            config: MimicConfig::default(),
            mode: AppMode::Replay,
        })
        .add_plugins(crate::replay::ReplayPlugin { path: rec });
    for _ in 0..200 {
        app.update();
        if app.world().resource::<crate::replay::ReplayTake>().loaded {
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let view = app.world().resource::<crate::view::SystemView>();
    let camera = view.cameras.get(&4).expect("the recorded camera");
    assert_eq!(camera.name, "north");
    assert!((camera.centre_m - Vec3::new(0.0, 3.0, 2.2)).length() < 1e-6);
}
