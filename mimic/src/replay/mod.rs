//! Replay mode: a ray recording is processed in-process by the beholder's
//! own library (assembly, reconstruction, tracking) on a loader thread, and
//! played back with play / pause / step, a timeline and a speed. Finished
//! takes export to joints CSV, C3D and BVH with a progress bar.

mod windows;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::sync::{Arc, Mutex};

use bevy::prelude::*;
use mimikry_protocol::{
    CommandAction, DaemonKind, Envelope, JOINT_NAMES, Joints, Message, TrackingState,
};
use mimikry_reconstruction::assembly::AssembledFrame;
use mimikry_reconstruction::{FrameOutput, Method, Processor};
use mimikry_recording::ReadOptions;
use mimikry_replay::{JointsCsvWriter, RecordingFrames, debug_message, frame_rate_hz};

use crate::AppMode;
use crate::commands::CommandRequests;
use crate::layers::DebugLayers;
use crate::view::{Ack, Frustum, Inbound, SystemView};

/// One processed frame of the take.
#[derive(Debug, Clone)]
pub struct ReplayFrame {
    /// The reconstruction's output.
    pub out: FrameOutput,
    /// The frame's rays.
    pub frame: AssembledFrame,
    /// Trigger time, nanoseconds since the Unix epoch.
    pub trigger_unix_ns: u64,
    /// Seconds since the take's first frame.
    pub time_s: f64,
}

enum Loaded {
    Frames(Vec<ReplayFrame>),
    /// The cameras of the CameraPose records read so far (a live
    /// beholder's recording).
    Cameras(std::collections::BTreeMap<u16, Frustum>),
    Done {
        note: Option<String>,
    },
    Failed(String),
}

/// The take being played.
#[derive(Debug, Resource)]
pub struct ReplayTake {
    /// The recording.
    pub path: PathBuf,
    /// Frames processed so far.
    pub frames: Vec<ReplayFrame>,
    /// Frames the recording says it holds (simulated recordings do).
    pub expected_frames: Option<u64>,
    /// Whether the whole recording has been read.
    pub loaded: bool,
    /// Why the recording could not be read (what was read stays).
    pub error: Option<String>,
    /// A remark about the recording (for example where it was cut off).
    pub note: Option<String>,
    loader: Mutex<Option<Receiver<Loaded>>>,
}

impl ReplayTake {
    /// Loading progress, 0..1 (None when the length is unknown).
    pub fn progress(&self) -> Option<f32> {
        if self.loaded {
            return Some(1.0);
        }
        let n = self.expected_frames?;
        Some((self.frames.len() as f32 / n.max(1) as f32).min(1.0))
    }

    /// Length of the take, seconds.
    pub fn duration_s(&self) -> f64 {
        self.frames.last().map_or(0.0, |f| f.time_s)
    }

    /// The frame shown at `position_s`.
    pub fn index_at(&self, position_s: f64) -> usize {
        self.frames
            .partition_point(|f| f.time_s <= position_s + 1e-9)
            .saturating_sub(1)
    }

    /// The capture's frame rate, hertz.
    pub fn frame_rate_hz(&self) -> f64 {
        let t: Vec<u64> = self.frames.iter().map(|f| f.trigger_unix_ns).collect();
        frame_rate_hz(&t)
    }
}

/// Play / pause / speed / position.
#[derive(Debug, Clone, PartialEq, Resource)]
pub struct ReplayClock {
    /// Playing or paused.
    pub playing: bool,
    /// Playback speed (1 = real time).
    pub speed: f32,
    /// Position in the take, seconds.
    pub position_s: f64,
    /// Frame shown last (None: none yet).
    pub shown: Option<usize>,
    /// Loop at the end instead of pausing.
    pub looping: bool,
}

impl Default for ReplayClock {
    fn default() -> Self {
        ReplayClock {
            playing: true,
            speed: 1.0,
            position_s: 0.0,
            shown: None,
            looping: false,
        }
    }
}

impl ReplayClock {
    /// Moves by `frames` frames (negative: back) and pauses.
    pub fn step(&mut self, take: &ReplayTake, frames: i64) {
        self.playing = false;
        let i = take.index_at(self.position_s) as i64 + frames;
        let i = i.clamp(0, take.frames.len().saturating_sub(1) as i64) as usize;
        if let Some(f) = take.frames.get(i) {
            self.position_s = f.time_s;
        }
    }
}

/// Plays a recording.
#[derive(Debug)]
pub struct ReplayPlugin {
    /// The recording.
    pub path: PathBuf,
}

impl Plugin for ReplayPlugin {
    fn build(&self, app: &mut App) {
        // The beholder's default processing, as `beholder replay` uses it.
        let take = start_loading(
            &self.path,
            mimikry_reconstruction::ProcessorConfig::default(),
        );
        if let Some(cameras) = rig_cameras(&self.path)
            && let Some(mut view) = app.world_mut().get_resource_mut::<SystemView>()
        {
            view.cameras = cameras;
        }
        app.insert_resource(take)
            .insert_resource(ReplayClock::default())
            .insert_resource(ExportJob::default())
            .add_systems(
                PreUpdate,
                (collect_loaded, advance, show_frame, replay_commands)
                    .chain()
                    .run_if(in_state(AppMode::Replay)),
            )
            .add_systems(
                bevy_egui::EguiPrimaryContextPass,
                windows::replay_windows.run_if(in_state(AppMode::Replay)),
            );
    }
}

/// Starts the loader thread.
pub fn start_loading(
    path: &Path,
    processing: mimikry_reconstruction::ProcessorConfig,
) -> ReplayTake {
    let (tx, rx) = sync_channel::<Loaded>(8);
    let expected_frames = expected_frames(path);
    let p = path.to_path_buf();
    let spawned = std::thread::Builder::new()
        .name("mimic-replay".into())
        .spawn(move || load(&p, processing, &tx));
    let error = spawned
        .err()
        .map(|e| format!("cannot start the loader: {e}"));
    ReplayTake {
        path: path.to_path_buf(),
        frames: Vec::new(),
        expected_frames,
        loaded: error.is_some(),
        error,
        note: None,
        loader: Mutex::new(Some(rx)),
    }
}

fn load(path: &Path, processing: mimikry_reconstruction::ProcessorConfig, tx: &SyncSender<Loaded>) {
    let mut frames = match RecordingFrames::open(path, ReadOptions::default()) {
        Ok(f) => f,
        Err(e) => {
            tx.send(Loaded::Failed(format!("{}: {e}", path.display())))
                .ok();
            return;
        }
    };
    let mut processor = Processor::new(processing, Method::Production);
    processor.start_matching();
    let mut batch = Vec::new();
    let mut first = None;
    let mut cameras_sent = 0;
    loop {
        let next = frames.next_frame();
        let poses = frames.camera_poses();
        if poses.len() != cameras_sent {
            cameras_sent = poses.len();
            let cameras = poses
                .iter()
                .map(|(id, p)| (*id, Frustum::from_pose(p)))
                .collect();
            if tx.send(Loaded::Cameras(cameras)).is_err() {
                return;
            }
        }
        match next {
            Ok(Some(rf)) => {
                let out = processor.process(rf.frame.frame, &rf.frame.rays);
                // The instant the joints describe, as `beholder replay`.
                let t0 = *first.get_or_insert(rf.instant_unix_ns);
                batch.push(ReplayFrame {
                    out,
                    frame: rf.frame,
                    trigger_unix_ns: rf.trigger_unix_ns,
                    time_s: rf.instant_unix_ns.saturating_sub(t0) as f64 * 1e-9,
                });
                if batch.len() >= 120
                    && tx.send(Loaded::Frames(std::mem::take(&mut batch))).is_err()
                {
                    return;
                }
            }
            Ok(None) => break,
            Err(e) => {
                tx.send(Loaded::Frames(batch)).ok();
                tx.send(Loaded::Failed(format!("{}: {e}", path.display())))
                    .ok();
                return;
            }
        }
    }
    tx.send(Loaded::Frames(batch)).ok();
    let mut notes = Vec::new();
    if let Some(t) = frames.truncation() {
        notes.push(format!("the recording is cut off: {t}"));
    }
    if frames.bad_messages() > 0 {
        notes.push(format!(
            "{} messages did not decode and were skipped",
            frames.bad_messages()
        ));
    }
    tx.send(Loaded::Done {
        note: (!notes.is_empty()).then(|| notes.join("; ")),
    })
    .ok();
}

/// The recording's metadata (TOML), if it has any that parses.
fn metadata(path: &Path) -> Option<toml::Table> {
    let r = mimikry_recording::Reader::open(path, ReadOptions::default()).ok()?;
    r.header().metadata.parse::<toml::Table>().ok()
}

fn expected_frames(path: &Path) -> Option<u64> {
    metadata(path)?
        .get("frames")?
        .as_integer()
        .and_then(|n| u64::try_from(n).ok())
}

/// Cameras of a simulated recording's rig (spotter n is camera n).
fn rig_cameras(path: &Path) -> Option<std::collections::BTreeMap<u16, Frustum>> {
    let meta = metadata(path)?;
    let text = meta.get("rig")?.as_str()?;
    let rig = mimikry_geometry::Rig::from_toml_str(&path.display().to_string(), text).ok()?;
    Some(
        rig.cameras()
            .iter()
            .enumerate()
            .map(|(i, c)| ((i + 1) as u16, Frustum::from_camera(c)))
            .collect(),
    )
}

fn collect_loaded(mut take: ResMut<ReplayTake>, mut view: ResMut<SystemView>) {
    if take.loaded {
        return;
    }
    let Ok(mut guard) = take.loader.lock() else {
        return;
    };
    let Some(rx) = guard.as_ref() else { return };
    let mut got: Vec<Loaded> = Vec::new();
    while let Ok(l) = rx.try_recv() {
        got.push(l);
    }
    let finished = got
        .iter()
        .any(|l| matches!(l, Loaded::Done { .. } | Loaded::Failed(_)));
    if finished {
        *guard = None;
    }
    drop(guard);
    for l in got {
        match l {
            Loaded::Frames(f) => take.frames.extend(f),
            // Measured poses win over a simulator's rig.
            Loaded::Cameras(c) => view.cameras.extend(c),
            Loaded::Done { note } => {
                take.loaded = true;
                take.note = note;
                tracing::info!(frames = take.frames.len(), "recording loaded");
            }
            Loaded::Failed(e) => {
                tracing::error!(error = %e, "recording");
                take.loaded = true;
                take.error = Some(e);
            }
        }
    }
}

fn advance(time: Res<Time<Real>>, take: Res<ReplayTake>, mut clock: ResMut<ReplayClock>) {
    if !clock.playing || take.frames.is_empty() {
        return;
    }
    let end = take.duration_s();
    let mut p = clock.position_s + time.delta_secs_f64() * f64::from(clock.speed);
    if p > end {
        if !take.loaded {
            // Still loading: wait at the newest frame.
            p = end;
        } else if clock.looping {
            p = 0.0;
        } else {
            p = end;
            clock.playing = false;
        }
    }
    clock.position_s = p.max(0.0);
}

/// Puts the frame at the clock's position into the view.
pub fn show_frame(
    time: Res<Time<Real>>,
    take: Res<ReplayTake>,
    layers: Res<DebugLayers>,
    mut clock: ResMut<ReplayClock>,
    mut view: ResMut<SystemView>,
) {
    if take.frames.is_empty() {
        return;
    }
    let i = take.index_at(clock.position_s);
    if clock.shown == Some(i) && !layers.is_changed() {
        return;
    }
    clock.shown = Some(i);
    let f = &take.frames[i];
    let now = time.elapsed_secs_f64();
    let message = |message| Inbound::Message {
        envelope: Box::new(Envelope {
            spotter_id: 0,
            frame: f.out.frame,
            sender_epoch: 0,
            sent_unix_ns: f.trigger_unix_ns,
            message,
        }),
        // Replayed frames have no live latency.
        received_unix_ns: 0,
    };
    view.ingest(
        message(Message::Joints(Joints {
            trigger_unix_ns: 0,
            state: f.out.state,
            joints: f.out.joints,
            instant_unix_ns: 0,
        })),
        now,
    );
    view.debug = (layers.rays || layers.intersections)
        .then(|| debug_message(&f.out, &f.frame, layers.rays, layers.intersections));
}

/// In a replay the debug layers are switched here; the rest needs a live
/// system.
fn replay_commands(mut requests: CommandRequests) {
    requests.issue_each(|log, id, r| match r.action {
        CommandAction::DebugData { .. } => log.ack(Ack {
            command_id: id,
            daemon: DaemonKind::Mimic,
            spotter_id: 0,
        }),
        _ => log.fail(id, "not available while replaying a recording".into()),
    });
}

/// Tracked frames of the take and the first one.
pub fn tracked(take: &ReplayTake) -> (usize, Option<u64>) {
    let mut n = 0;
    let mut first = None;
    for f in &take.frames {
        if f.out.state == TrackingState::Tracking {
            n += 1;
            first.get_or_insert(f.out.frame);
        }
    }
    (n, first)
}

/// The export dialog's state.
#[derive(Debug, Default, Resource)]
pub struct ExportJob {
    /// Whether the dialog is open.
    pub open: bool,
    /// Joints CSV path (empty: not written).
    pub csv: String,
    /// C3D path (empty: not written).
    pub c3d: String,
    /// BVH path (empty: not written).
    pub bvh: String,
    /// Progress of a running export, thousandths.
    pub progress: Arc<AtomicU32>,
    /// The running export's result, once it is done.
    pub result: Arc<Mutex<Option<Result<String, String>>>>,
    /// Whether an export is running.
    pub running: bool,
    /// What the last export said.
    pub last: Option<Result<String, String>>,
}

impl ExportJob {
    /// Paths next to the recording, named after it.
    pub fn suggest(&mut self, recording: &Path) {
        let stem = recording.with_extension("");
        let s = stem.display();
        self.csv = format!("{s}.joints.csv");
        self.c3d = format!("{s}.c3d");
        self.bvh = format!("{s}.bvh");
    }

    /// Starts writing the files of the (fully loaded) take.
    pub fn start(&mut self, take: &ReplayTake) {
        let frames: Vec<(FrameOutput, u64, f64)> = take
            .frames
            .iter()
            .map(|f| (f.out.clone(), f.trigger_unix_ns, f.time_s))
            .collect();
        let paths = [self.csv.clone(), self.c3d.clone(), self.bvh.clone()];
        let progress = self.progress.clone();
        let result = self.result.clone();
        progress.store(0, Ordering::Relaxed);
        self.last = None;
        self.running = true;
        let spawned = std::thread::Builder::new()
            .name("mimic-export".into())
            .spawn(move || {
                let r = export(&frames, &paths, &progress);
                if let Ok(mut slot) = result.lock() {
                    *slot = Some(r);
                }
            });
        if let Err(e) = spawned {
            self.running = false;
            self.last = Some(Err(format!("cannot start the export: {e}")));
        }
    }

    /// Takes in the result of a finished export (into `last`).
    pub fn poll(&mut self) {
        let done = self.result.lock().ok().and_then(|mut r| r.take());
        if done.is_some() {
            self.running = false;
            self.last = done;
        }
    }
}

/// Writes the take's joints CSV, C3D and BVH (each only if its path is not
/// empty), counting progress in thousandths.
pub fn export(
    frames: &[(FrameOutput, u64, f64)],
    [csv, c3d, bvh]: &[String; 3],
    progress: &AtomicU32,
) -> Result<String, String> {
    if frames.is_empty() {
        return Err("the take has no frames".into());
    }
    let mut written = Vec::new();
    let n = frames.len() as u32;
    if !csv.is_empty() {
        let path = Path::new(csv);
        let mut w = JointsCsvWriter::create(path).map_err(|e| e.to_string())?;
        for (i, (out, _, t)) in frames.iter().enumerate() {
            w.write(out, *t).map_err(|e| e.to_string())?;
            progress.store(i as u32 * 500 / n, Ordering::Relaxed);
        }
        w.finish().map_err(|e| e.to_string())?;
        written.push(csv.clone());
    }
    progress.store(500, Ordering::Relaxed);
    let take: Vec<mimikry_body::Partial> = frames
        .iter()
        .map(|(o, _, _)| {
            mimikry_body::JointMap::from(o.joints).map(|j| j.measured.then(|| j.position_m.into()))
        })
        .collect();
    let triggers: Vec<u64> = frames.iter().map(|(_, t, _)| *t).collect();
    let fps = frame_rate_hz(&triggers);
    if !c3d.is_empty() {
        let bytes = mimikry_export::c3d::write_c3d(&JOINT_NAMES, &take, fps)
            .map_err(|e| format!("{c3d}: {e}"))?;
        std::fs::write(c3d, bytes).map_err(|e| format!("{c3d}: {e}"))?;
        written.push(c3d.clone());
    }
    progress.store(700, Ordering::Relaxed);
    if !bvh.is_empty() {
        let posed: Vec<mimikry_body::Observed> = frames
            .iter()
            .map(|(o, _, _)| mimikry_replay::observed(o))
            .collect();
        let (text, _) =
            mimikry_export::bvh::write_bvh(&posed, fps).map_err(|e| format!("{bvh}: {e}"))?;
        std::fs::write(bvh, text).map_err(|e| format!("{bvh}: {e}"))?;
        written.push(bvh.clone());
    }
    progress.store(1000, Ordering::Relaxed);
    if written.is_empty() {
        return Err("no file name given".into());
    }
    Ok(format!("wrote {}", written.join(", ")))
}
