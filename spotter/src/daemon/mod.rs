//! `spotter run`: the camera daemon. One named main thread owns the sockets,
//! the camera and the state machine; pose estimation and frame recording run
//! on their own named threads behind bounded channels, so neither stalls
//! the trigger loop.

mod detect;
mod frame_recording;
mod pose;
mod send;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, SyncSender};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use mimikry_detection::Detector;
use mimikry_geometry::{Camera, Intrinsics, PoseFile};
use mimikry_protocol::{BadMessageLog, DecodeLimits, Message, decode, spotter_subscriptions};

use crate::calib::BoardSpec;
use crate::config::SpotterConfig;
use crate::leds::{Leds, Lighting, LightsOffOnDrop};
use crate::source::FrameSource;
use crate::state::{Effect, Machine, OnTrigger, State};
use frame_recording::FrameRecording;
use pose::{PoseJob, PoseResult, spawn_pose_worker};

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
                    // Acknowledge at once, with what became of it.
                    self.send_ack();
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
                    if let Some(r) = &self.recording {
                        let said = format!("already recording: {}", r.summary());
                        self.machine.set_message(said);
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
                                .refuse(format!("cannot record frames: {err:#}"));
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
