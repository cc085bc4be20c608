//! `spotter run`: the camera daemon. One named main thread owns the sockets,
//! the camera and the state machine; pose estimation and frame recording run
//! on their own named threads behind bounded channels, so neither stalls
//! the trigger loop.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TryRecvError, TrySendError, sync_channel};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use mimikry_detection::{DetectConfig, Detector, GreyView};
use mimikry_geometry::{Camera, Intrinsics, PoseFile};
use mimikry_protocol::{
    BadMessageLog, Counter, CounterName, DaemonKind, DecodeLimits, Envelope, Hello, Image, Message,
    Rays, Status, decode, encode, spotter_subscriptions,
};
use nalgebra::Isometry3;

use crate::calib::{BoardSpec, PoseEstimate, estimate_pose};
use crate::config::SpotterConfig;
use crate::leds::{Leds, Lighting, LightsOffOnDrop};
use crate::preview::encode_preview;
use crate::source::{CaptureRequest, FrameSource};
use crate::state::{Effect, Machine, OnTrigger, State};

pub use mimikry_daemon::unix_ns;

/// Everything `run` needs besides the config.
pub struct RunParts {
    /// The camera.
    pub source: Box<dyn FrameSource>,
    /// The lights.
    pub leds: Box<dyn Leds>,
    /// Lens model.
    pub intrinsics: Intrinsics,
    /// A pose loaded at start-up (then the spotter starts in Detecting).
    pub pose: Option<PoseFile>,
}

impl std::fmt::Debug for RunParts {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RunParts")
            .field("source", &self.source.describe())
            .field("pose", &self.pose.is_some())
            .finish_non_exhaustive()
    }
}

struct PoseJob {
    width: u32,
    height: u32,
    data: Vec<u8>,
    /// The lens at the time (a wand calibration may have replaced it).
    intrinsics: Intrinsics,
}

/// What the pose thread answers.
type PoseResult = Result<PoseEstimate, String>;

fn spawn_pose_worker(board: BoardSpec) -> Result<(SyncSender<PoseJob>, Receiver<PoseResult>)> {
    let (job_tx, job_rx) = sync_channel::<PoseJob>(1);
    let (res_tx, res_rx) = sync_channel(1);
    std::thread::Builder::new()
        .name("spotter-pose".into())
        .spawn(move || {
            for job in job_rx {
                let _span = tracing::info_span!("estimate_pose").entered();
                let view = GreyView {
                    width: job.width,
                    height: job.height,
                    data: &job.data,
                };
                let result =
                    estimate_pose(&view, &job.intrinsics, &board).map_err(|e| e.to_string());
                if res_tx.send(result).is_err() {
                    break;
                }
            }
        })
        .context("starting the pose thread")?;
    Ok((job_tx, res_rx))
}

/// A frame recording in progress: frames go to the writer thread.
struct FrameRecording {
    path: PathBuf,
    tx: SyncSender<(u64, u64, Vec<u8>)>,
    frames: u64,
    dropped: u64,
    bytes: Arc<std::sync::atomic::AtomicU64>,
    started: Instant,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl FrameRecording {
    fn start(
        dir: &Path,
        name: &str,
        spotter_id: u16,
        epoch: u64,
        size: (u32, u32),
    ) -> Result<FrameRecording> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let stamp = unix_ns() / 1_000_000_000;
        let mut path = dir.join(format!("frames-{name}-{stamp}.mrec"));
        let mut n = 1;
        while path.exists() {
            path = dir.join(format!("frames-{name}-{stamp}-{n}.mrec"));
            n += 1;
        }
        let metadata = format!(
            "# Frame recording of a spotter.\nspotter_id = {spotter_id}\nname = {name:?}\nwidth_px = {}\nheight_px = {}\n",
            size.0, size.1
        );
        let mut writer = mimikry_recording::Writer::create(
            &path,
            &mimikry_recording::FileHeader {
                content: mimikry_recording::Content::Frames,
                metadata,
            },
        )
        .with_context(|| format!("creating {}", path.display()))?;
        let (tx, rx) = sync_channel::<(u64, u64, Vec<u8>)>(8);
        let bytes = Arc::new(std::sync::atomic::AtomicU64::new(0));
        let bytes_w = bytes.clone();
        let (w, h) = size;
        let thread = std::thread::Builder::new()
            .name("spotter-rec".into())
            .spawn(move || {
                for (frame, captured_unix_ns, pixels) in rx {
                    let env = Envelope {
                        spotter_id,
                        frame,
                        sender_epoch: epoch,
                        sent_unix_ns: captured_unix_ns,
                        message: Message::Frame(mimikry_protocol::Frame {
                            width_px: w,
                            height_px: h,
                            captured_unix_ns,
                            pixels,
                        }),
                    };
                    let result = encode(&env)
                        .map_err(|e| e.to_string())
                        .and_then(|b| writer.append(unix_ns(), &b).map_err(|e| e.to_string()));
                    if let Err(e) = result {
                        tracing::error!(error = %e, "frame recording failed; stopping it");
                        break;
                    }
                    bytes_w.store(writer.bytes(), Ordering::Relaxed);
                }
                if let Err(e) = writer.sync() {
                    tracing::error!(error = %e, "finishing the frame recording");
                }
            })
            .context("starting the recording thread")?;
        tracing::info!(path = %path.display(), "frame recording started");
        Ok(FrameRecording {
            path,
            tx,
            frames: 0,
            dropped: 0,
            bytes,
            started: Instant::now(),
            thread: Some(thread),
        })
    }

    fn push(&mut self, frame: u64, data: &[u8]) {
        match self.tx.try_send((frame, unix_ns(), data.to_vec())) {
            Ok(()) => self.frames += 1,
            Err(TrySendError::Full(_)) => self.dropped += 1,
            Err(TrySendError::Disconnected(_)) => self.dropped += 1,
        }
    }

    fn summary(&self) -> String {
        format!(
            "recording {} ({} frames, {:.0} s, {:.1} MB, {} dropped)",
            self.path.display(),
            self.frames,
            self.started.elapsed().as_secs_f64(),
            self.bytes.load(Ordering::Relaxed) as f64 / 1e6,
            self.dropped
        )
    }

    fn finish(mut self) -> String {
        let summary = self.summary();
        let (tx, _) = sync_channel(1);
        drop(std::mem::replace(&mut self.tx, tx));
        if let Some(t) = self.thread.take() {
            t.join().ok();
        }
        tracing::info!(%summary, "frame recording finished");
        summary
    }
}

/// Counters reported in Status.
#[derive(Debug, Default)]
struct Counters {
    triggers: u64,
    frames: u64,
    dropped_frames: u64,
    capture_errors: u64,
    rays_sent: u64,
    send_dropped: u64,
    previews: u64,
    blobs_since_status: u64,
    frames_since_status: u64,
}

struct Daemon {
    cfg: SpotterConfig,
    source: Box<dyn FrameSource>,
    leds: LightsOffOnDrop<Box<dyn Leds>>,
    intrinsics: Intrinsics,
    camera: Option<Camera>,
    pose_rms_px: Option<f64>,
    machine: Machine,
    detector: Detector,
    push: zmq::Socket,
    sub: zmq::Socket,
    epoch: u64,
    beholder_epoch: Option<u64>,
    limits: DecodeLimits,
    bad_log: BadMessageLog,
    start: Instant,
    last_frame: Option<u64>,
    pose_tx: SyncSender<PoseJob>,
    pose_rx: Receiver<PoseResult>,
    recording: Option<FrameRecording>,
    last_preview: Option<Instant>,
    /// The last capture failed (the message says why until one succeeds).
    capture_failing: bool,
    /// Failed captures since the last good one, and the first one's words.
    capture_failures: (u64, String),
    last_status: Instant,
    counters: Counters,
}

/// Runs the daemon until `stop` is set or a Shutdown command arrives.
pub fn run(cfg: SpotterConfig, parts: RunParts, stop: Arc<AtomicBool>) -> Result<()> {
    let ctx = zmq::Context::new();
    let push = ctx.socket(zmq::PUSH).context("creating the rays socket")?;
    // Unsent messages are dropped at exit rather than holding it up.
    push.set_linger(200)?;
    push.set_sndhwm(1000)?;
    push.connect(&cfg.network.rays_connect)
        .with_context(|| format!("network.rays_connect {:?}", cfg.network.rays_connect))?;
    let sub = ctx
        .socket(zmq::SUB)
        .context("creating the commands socket")?;
    sub.set_rcvhwm(1000)?;
    for prefix in spotter_subscriptions(cfg.id) {
        sub.set_subscribe(&prefix)?;
    }
    sub.connect(&cfg.network.commands_connect)
        .with_context(|| {
            format!(
                "network.commands_connect {:?}",
                cfg.network.commands_connect
            )
        })?;
    let board = BoardSpec::parse(&cfg.pose.board, cfg.pose.square_mm)?;
    let (pose_tx, pose_rx) = spawn_pose_worker(board)?;
    let (camera, pose_rms_px) = match &parts.pose {
        Some(p) => {
            let iso = p.world_from_camera().map_err(anyhow::Error::msg)?;
            (
                Some(Camera::new(cfg.name.clone(), parts.intrinsics, iso)),
                Some(p.reprojection_rms_px),
            )
        }
        None => (None, None),
    };
    let machine = Machine::new(camera.is_some(), cfg.detect.threshold);
    let limits = DecodeLimits {
        max_payload_bytes: cfg.network.max_payload_bytes,
    };
    let mut d = Daemon {
        leds: LightsOffOnDrop::new(parts.leds),
        source: parts.source,
        intrinsics: parts.intrinsics,
        camera,
        pose_rms_px,
        machine,
        detector: Detector::new(),
        push,
        sub,
        epoch: rand::random::<u64>() | 1,
        beholder_epoch: None,
        limits,
        bad_log: BadMessageLog::new(Duration::from_secs(1)),
        start: Instant::now(),
        last_frame: None,
        pose_tx,
        pose_rx,
        recording: None,
        last_preview: None,
        capture_failing: false,
        capture_failures: (0, String::new()),
        last_status: Instant::now(),
        counters: Counters::default(),
        cfg,
    };
    tracing::info!(
        id = d.cfg.id,
        name = %d.cfg.name,
        source = %d.source.describe(),
        state = d.machine.state().name(),
        "spotter started"
    );
    let effects = d.machine.initial_effects();
    d.apply(effects);
    d.send_hello();
    d.send_status();
    let result = d.main_loop(&stop);
    let effects = d.machine.on_exit();
    d.apply(effects);
    d.send_status();
    tracing::info!("spotter stopped");
    result
}

impl Daemon {
    fn now_s(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    fn main_loop(&mut self, stop: &AtomicBool) -> Result<()> {
        loop {
            if stop.load(Ordering::SeqCst) {
                tracing::info!("signal received, exiting");
                return Ok(());
            }
            if self.machine.state() == State::Exiting {
                return Ok(());
            }
            let trigger = self.receive(Duration::from_millis(20))?;
            if let Some((frame, trigger_unix_ns)) = trigger {
                self.on_trigger(frame, trigger_unix_ns);
            }
            self.poll_pose();
            if self.last_status.elapsed() >= Duration::from_secs(1) {
                self.send_status();
            }
        }
    }

    /// Drains the commands socket (waiting up to `wait` for the first
    /// message); returns the newest trigger's frame number and send time.
    fn receive(&mut self, wait: Duration) -> Result<Option<(u64, u64)>> {
        let mut newest: Option<(u64, u64)> = None;
        let ready = match self.sub.poll(zmq::POLLIN, wait.as_millis() as i64) {
            Ok(n) => n,
            // A signal: the main loop looks at the stop flag next.
            Err(zmq::Error::EINTR) => return Ok(None),
            Err(e) => return Err(e).context("polling the commands socket"),
        };
        if ready == 0 {
            return Ok(None);
        }
        loop {
            let bytes = match self.sub.recv_bytes(zmq::DONTWAIT) {
                Ok(b) => b,
                Err(zmq::Error::EAGAIN | zmq::Error::EINTR) => return Ok(newest),
                Err(e) => return Err(e).context("receiving from the beholder"),
            };
            let env = match decode(&bytes, &self.limits) {
                Ok(env) => env,
                Err(e) => {
                    if let Some(line) = self.bad_log.record(&e, self.start.elapsed()) {
                        tracing::warn!(error = %line.error, suppressed = line.suppressed_since_last, "dropped a bad message from the beholder");
                    }
                    continue;
                }
            };
            if self.beholder_epoch != Some(env.sender_epoch) {
                if self.beholder_epoch.is_some() {
                    tracing::info!("the beholder restarted; registering again");
                }
                self.beholder_epoch = Some(env.sender_epoch);
                self.last_frame = None;
                self.send_hello();
            }
            match env.message {
                Message::Trigger(t) => {
                    // Only the newest is served; the frames skipped count
                    // as dropped when it is (see on_trigger).
                    self.counters.triggers += 1;
                    newest = Some((env.frame, t.trigger_unix_ns));
                }
                Message::Command(c) if env.spotter_id == 0 || env.spotter_id == self.cfg.id => {
                    tracing::info!(id = c.command_id, action = ?c.action, "command");
                    let effects = self.machine.on_command(c.command_id, &c.action);
                    self.apply(effects);
                    // Acknowledge at once.
                    self.send_status();
                }
                _ => {}
            }
        }
    }

    fn on_trigger(&mut self, frame: u64, trigger_unix_ns: u64) {
        if let Some(last) = self.last_frame
            && frame > last + 1
        {
            // Frames not served: superseded by a newer trigger or lost on
            // the way (the beholder numbers every one).
            self.counters.dropped_frames += (frame - last - 1).min(1_000_000);
        }
        self.last_frame = Some(frame);
        let action = self.machine.on_trigger(self.now_s());
        match action {
            OnTrigger::Ignore => {}
            OnTrigger::EstimatePose => self.capture_for_pose(frame, trigger_unix_ns),
            OnTrigger::Detect => self.detect(frame, trigger_unix_ns),
        }
    }

    fn capture_for_pose(&mut self, frame: u64, trigger_unix_ns: u64) {
        let request = CaptureRequest {
            frame,
            trigger_unix_ns,
            lighting: self.machine.state().lighting(),
        };
        let job = match self.source.capture(&request) {
            Ok(c) => PoseJob {
                width: c.width,
                height: c.height,
                data: c.data.to_vec(),
                intrinsics: self.intrinsics,
            },
            Err(e) => {
                self.counters.capture_errors += 1;
                let effects = self
                    .machine
                    .on_pose_result(Err(e.to_string()), self.now_s());
                self.apply(effects);
                return;
            }
        };
        if self.pose_tx.try_send(job).is_err() {
            let effects = self
                .machine
                .on_pose_result(Err("pose worker busy".into()), self.now_s());
            self.apply(effects);
        }
    }

    fn poll_pose(&mut self) {
        let result = match self.pose_rx.try_recv() {
            Ok(r) => r,
            Err(TryRecvError::Empty) => return,
            Err(TryRecvError::Disconnected) => Err("pose worker stopped".into()),
        };
        let now = self.now_s();
        match result {
            Ok(estimate) => {
                let effects = self.machine.on_pose_result(Ok(estimate.rms_px), now);
                if self.machine.state() == State::Detecting {
                    let (board, square_mm) = (self.cfg.pose.board.clone(), self.cfg.pose.square_mm);
                    self.adopt_pose(
                        &estimate.world_from_camera,
                        estimate.rms_px,
                        &board,
                        square_mm,
                    );
                }
                self.apply(effects);
            }
            Err(reason) => {
                tracing::warn!(%reason, "pose estimation failed; still looking for the floor target");
                let effects = self.machine.on_pose_result(Err(reason), now);
                self.apply(effects);
            }
        }
        // Hello first: the beholder learns the new calibration before the Status.
        self.send_hello();
        self.send_status();
    }

    /// Takes a pose (estimated from `board`, or set by the beholder) and saves it.
    /// Takes the lens a wand calibration solved the pose for: saves it as
    /// the camera_info file ([`SpotterConfig::lens_path`]; the one before
    /// kept as `<stem>.previous.yaml`) and uses it from now on; a lens of
    /// another image size is refused (the pose is still taken) and said.
    fn adopt_lens(&mut self, lens: &Intrinsics) -> Result<String, String> {
        let own = (self.intrinsics.width_px, self.intrinsics.height_px);
        if (lens.width_px, lens.height_px) != own {
            return Err(format!(
                "lens for {}x{} px refused: this camera's images are {}x{} px",
                lens.width_px, lens.height_px, own.0, own.1
            ));
        }
        let path = self.cfg.lens_path();
        if path.exists() {
            let previous = path.with_extension("previous.yaml");
            std::fs::copy(&path, &previous)
                .map_err(|e| format!("cannot keep {}: {e}", path.display()))?;
        }
        self.intrinsics = *lens;
        let hint = if self.cfg.intrinsics.as_os_str().is_empty() {
            " (set intrinsics to it to start with it)"
        } else {
            ""
        };
        mimikry_geometry::write_camera_info(&path, &self.cfg.name, lens)
            .map(|()| format!("lens saved to {}{hint}", path.display()))
            .map_err(|e| format!("lens taken but not saved: {e}"))
    }

    fn adopt_pose(
        &mut self,
        world_from_camera: &Isometry3<f64>,
        rms_px: f64,
        board: &str,
        square_mm: f64,
    ) {
        self.camera = Some(Camera::new(
            self.cfg.name.clone(),
            self.intrinsics,
            *world_from_camera,
        ));
        self.pose_rms_px = Some(rms_px);
        let c = world_from_camera.translation.vector * 1000.0;
        tracing::info!(
            centre_mm = %format!("[{:.1}, {:.1}, {:.1}]", c.x, c.y, c.z),
            rms_px,
            board,
            "pose adopted"
        );
        let file = PoseFile::new(world_from_camera, rms_px, board, square_mm);
        let path = &self.cfg.pose_path();
        match file.write(path) {
            Ok(()) => self.machine.set_message(format!(
                "pose from {board} (reprojection RMS {rms_px:.3} px), saved to {}",
                path.display()
            )),
            Err(e) => {
                tracing::error!(error = %e, "cannot save the pose");
                self.machine
                    .set_message(format!("pose estimated but not saved: {e}"));
            }
        }
    }

    fn detect(&mut self, frame: u64, trigger_unix_ns: u64) {
        let _span = tracing::trace_span!("detect", frame).entered();
        let request = CaptureRequest {
            frame,
            trigger_unix_ns,
            lighting: self.machine.state().lighting(),
        };
        let captured_unix_ns = unix_ns();
        // The ray-level virtual studio knows its blobs without a frame.
        if let Some(found) = self.source.detections(&request) {
            match found {
                Ok(blobs) => {
                    self.counters.frames += 1;
                    self.counters.frames_since_status += 1;
                    self.send_rays(frame, captured_unix_ns, &blobs);
                }
                Err(e) => {
                    self.counters.capture_errors += 1;
                    tracing::error!(error = %e, "capture failed");
                    self.machine.set_message(e.to_string());
                }
            }
            return;
        }
        let captured = match self.source.capture(&request) {
            Ok(c) => c,
            Err(e) => {
                self.counters.capture_errors += 1;
                tracing::error!(error = %e, "capture failed");
                self.machine.set_message(e.to_string());
                if self.capture_failures.0 == 0 {
                    self.capture_failures.1 = e.to_string();
                }
                self.capture_failures.0 += 1;
                if !std::mem::replace(&mut self.capture_failing, true) {
                    // No markers to light while the camera is away.
                    self.set_lights(Lighting::Off);
                }
                return;
            }
        };
        if std::mem::take(&mut self.capture_failing) {
            // Said until the next message: a camera back within a second
            // would otherwise never show in a Status.
            let (n, first) = std::mem::take(&mut self.capture_failures);
            self.machine.set_message(format!(
                "the camera delivers again after {n} failed capture{}; the first: {first}",
                if n == 1 { "" } else { "s" }
            ));
            // The frame still borrows the source: the LEDs by their field.
            if let Err(err) = self.leds.set(request.lighting) {
                tracing::error!(error = %err, "LEDs");
                self.machine.set_message(err.to_string());
            }
        }
        let (width, height, data) = (captured.width, captured.height, captured.data);
        self.counters.frames += 1;
        self.counters.frames_since_status += 1;
        let cfg = DetectConfig {
            threshold: self.machine.threshold(),
            ..self.cfg.detect
        };
        let blobs = match self.detector.detect(
            &GreyView {
                width,
                height,
                data,
            },
            &cfg,
        ) {
            // A copy (a dozen blobs) frees the detector's buffers for the send.
            Ok(b) => b.to_vec(),
            Err(e) => {
                self.counters.capture_errors += 1;
                tracing::error!(error = %e, "frame unusable");
                return;
            }
        };
        // The preview and the recording need the frame after the source is
        // free again: copy it only when one of them is on.
        let preview = self.machine.preview();
        let due = self.last_preview.is_none_or(|t| {
            t.elapsed().as_secs_f64() >= 1.0 / f64::from(preview.max_rate_hz.max(0.1))
        });
        let want_preview = preview.mode != mimikry_protocol::ImageMode::Off && due;
        let data = (want_preview || self.recording.is_some()).then(|| data.to_vec());
        let Some(blob_px) = self.send_rays(frame, captured_unix_ns, &blobs) else {
            return;
        };
        let Some(data) = data else {
            return;
        };
        if let Some(r) = &mut self.recording {
            r.push(frame, &data);
        }
        if want_preview {
            self.last_preview = Some(Instant::now());
            match encode_preview(&data, width, height, self.machine.threshold(), &preview) {
                Ok(Some(p)) => {
                    let env = Envelope {
                        spotter_id: self.cfg.id,
                        frame,
                        sender_epoch: self.epoch,
                        sent_unix_ns: unix_ns(),
                        message: Message::Image(Image {
                            width_px: p.width_px,
                            height_px: p.height_px,
                            mode: preview.mode,
                            jpeg: p.jpeg,
                            blobs_px: blob_px,
                        }),
                    };
                    if self.send(&env) {
                        self.counters.previews += 1;
                    }
                }
                Ok(None) => {}
                Err(e) => tracing::warn!(error = %e, "preview failed"),
            }
        }
    }

    /// Sends the rays of `blobs` (world rays with a pose; without one, in a
    /// wand calibration, the pixels with camera-frame directions) and
    /// returns the blob centres for the preview.
    fn send_rays(
        &mut self,
        frame: u64,
        captured_unix_ns: u64,
        blobs: &[mimikry_detection::Blob],
    ) -> Option<Vec<[f32; 2]>> {
        self.counters.blobs_since_status += blobs.len() as u64;
        let rays = match (&self.camera, self.machine.state()) {
            (Some(camera), _) => crate::rays::rays(camera, blobs),
            (None, State::Wanding) => crate::rays::camera_frame_rays(&self.intrinsics, blobs),
            (None, _) => return None,
        };
        tracing::trace!(frame, rays = rays.len(), "rays");
        let blob_px: Vec<[f32; 2]> = rays.iter().map(|r| r.distorted_px).collect();
        let env = Envelope {
            spotter_id: self.cfg.id,
            frame,
            sender_epoch: self.epoch,
            sent_unix_ns: unix_ns(),
            message: Message::Rays(Rays {
                captured_unix_ns,
                rays,
                exposure: self
                    .source
                    .frame_time()
                    .and_then(|t| t.exposure(self.source.size().1)),
            }),
        };
        if self.send(&env) {
            self.counters.rays_sent += 1;
        }
        Some(blob_px)
    }

    fn send(&mut self, env: &Envelope) -> bool {
        let bytes = match encode(env) {
            Ok(b) => b,
            Err(e) => {
                tracing::error!(error = %e, "cannot encode");
                return false;
            }
        };
        // Never block the trigger loop on a slow or absent beholder.
        match self.push.send(bytes, zmq::DONTWAIT) {
            Ok(()) => true,
            Err(_) => {
                self.counters.send_dropped += 1;
                false
            }
        }
    }

    fn send_hello(&mut self) {
        let (w, h) = self.source.size();
        let env = Envelope {
            spotter_id: self.cfg.id,
            frame: 0,
            sender_epoch: self.epoch,
            sent_unix_ns: unix_ns(),
            message: Message::Hello(Hello {
                name: self.cfg.name.clone(),
                width_px: w,
                height_px: h,
                software_version: env!("CARGO_PKG_VERSION").into(),
                calibrated: self.machine.calibrated(),
            }),
        };
        self.send(&env);
    }

    fn send_status(&mut self) {
        let elapsed = self.last_status.elapsed().as_secs_f64().max(1e-3);
        self.last_status = Instant::now();
        let c = &mut self.counters;
        let fps = c.frames_since_status as f64 / elapsed;
        let blobs = if c.frames_since_status > 0 {
            c.blobs_since_status as f64 / c.frames_since_status as f64
        } else {
            0.0
        };
        c.frames_since_status = 0;
        c.blobs_since_status = 0;
        let camera = self.source.camera_counters();
        let counter = Counter::new;
        let mut counters = vec![
            counter(CounterName::Triggers, c.triggers),
            counter(CounterName::Frames, c.frames),
            counter(CounterName::DroppedFrames, c.dropped_frames),
            counter(CounterName::CaptureErrors, c.capture_errors),
            counter(CounterName::CameraMissedFrames, camera.missed_frames),
            counter(CounterName::CameraRepeatedFrames, camera.repeated_frames),
            counter(CounterName::CameraRestarts, camera.restarts),
            counter(CounterName::CameraFailing, u64::from(self.capture_failing)),
            counter(CounterName::RaysMessages, c.rays_sent),
            counter(CounterName::SendDropped, c.send_dropped),
            counter(CounterName::Previews, c.previews),
            counter(CounterName::BadMessages, self.bad_log.total()),
            counter(CounterName::Threshold, u64::from(self.machine.threshold())),
        ];
        let mut message = self.machine.message().map(str::to_string);
        if let Some(r) = &self.recording {
            counters.push(counter(CounterName::RecordedFrames, r.frames));
            counters.push(counter(CounterName::RecordingDropped, r.dropped));
            message = Some(r.summary());
        }
        tracing::debug!(state = self.machine.state().name(), fps, blobs, "status");
        let env = Envelope {
            spotter_id: self.cfg.id,
            frame: self.last_frame.unwrap_or(0),
            sender_epoch: self.epoch,
            sent_unix_ns: unix_ns(),
            message: Message::Status(Status {
                daemon: DaemonKind::Spotter,
                state: self.machine.state().name().into(),
                frame_rate_hz: fps as f32,
                calibrated: self.machine.calibrated(),
                reprojection_rms_px: self.pose_rms_px.map(|v| v as f32),
                blobs_per_frame: blobs as f32,
                acked_command_id: self.machine.acked(),
                message,
                counters,
            }),
        };
        self.send(&env);
        if let Some(camera) = &self.camera {
            let pose = camera_pose(camera, self.pose_rms_px.unwrap_or(0.0));
            self.send(&Envelope {
                message: Message::CameraPose(pose),
                ..env
            });
        }
    }

    fn set_lights(&mut self, lighting: Lighting) {
        if let Err(err) = self.leds.set(lighting) {
            tracing::error!(error = %err, "LEDs");
            self.machine.set_message(err.to_string());
        }
    }

    fn apply(&mut self, effects: Vec<Effect>) {
        for e in effects {
            match e {
                Effect::Lights(l) => self.set_lights(l),
                Effect::StartFrameRecording => {
                    if self.recording.is_some() {
                        continue;
                    }
                    match FrameRecording::start(
                        &self.cfg.recording_directory,
                        &self.cfg.name,
                        self.cfg.id,
                        self.epoch,
                        self.source.size(),
                    ) {
                        Ok(r) => {
                            self.machine.set_message(r.summary());
                            self.recording = Some(r);
                        }
                        Err(err) => {
                            tracing::error!(error = %format!("{err:#}"), "cannot record frames");
                            self.machine
                                .set_message(format!("cannot record frames: {err:#}"));
                        }
                    }
                }
                Effect::StopFrameRecording => {
                    if let Some(r) = self.recording.take() {
                        let summary = r.finish();
                        self.machine.set_message(format!("finished {summary}"));
                    }
                }
                Effect::AdoptPose {
                    world_from_camera,
                    rms_px,
                    source,
                    lens,
                } => {
                    let lens_said = lens.map(|l| {
                        let said = self.adopt_lens(&l);
                        if let Err(e) = &said {
                            tracing::error!(error = %e, "lens not adopted");
                        }
                        said.unwrap_or_else(|e| e)
                    });
                    self.adopt_pose(&world_from_camera, rms_px, &source, 0.0);
                    if let Some(said) = lens_said {
                        let pose_said = self.machine.message().unwrap_or_default().to_string();
                        self.machine.set_message(format!("{pose_said}; {said}"));
                    }
                    // The beholder learns the new calibration before the Status.
                    self.send_hello();
                }
            }
        }
    }
}

/// The wire form of a camera's intrinsics and pose.
fn camera_pose(camera: &Camera, rms_px: f64) -> mimikry_protocol::CameraPose {
    let iso = camera.world_from_camera();
    let q = iso.rotation.coords;
    let i = &camera.intrinsics;
    mimikry_protocol::CameraPose {
        name: camera.name.clone(),
        width_px: i.width_px,
        height_px: i.height_px,
        focal_px: [i.fx, i.fy],
        principal_point_px: [i.cx, i.cy],
        world_from_camera_rotation_xyzw: [q.x, q.y, q.z, q.w],
        centre_m: iso.translation.vector.into(),
        reprojection_rms_px: rms_px as f32,
    }
}
