//! The beholder's core, pure in the way of `quinn-proto` and the spotter's
//! `state.rs`: no sockets, threads, files or clocks. The shell
//! ([`crate::live`]) hands in decoded messages, commands and the time
//! (monotonic `at` since start and the wall clock's `now_unix_ns`); the
//! core keeps the spotter registry, assembles and processes frames, decides
//! what is recorded, streamed and published, acknowledges commands and
//! builds the Status, and hands back [`Effect`]s for the shell to carry
//! out.

mod acks;
pub mod deadline;
mod effect;
mod frames;
mod notice;
mod recording;
mod registry;
pub mod routing;
mod skeleton;
mod status;
#[cfg(test)]
mod tests;
mod timeout;
mod wand;
mod watch;

use std::time::Duration;

use mimikry_body::SegmentLengths;
use mimikry_calibration::continuous::Watch;
use mimikry_protocol::{
    Command, CommandAction, Envelope, Joints, Message, RecordingKind, TrackingState,
};
use mimikry_reconstruction::assembly::{Added, AssembledFrame};
use mimikry_reconstruction::{Method, Processor};

use self::acks::Acks;
use self::frames::Frames;
use self::status::Pace;
use crate::config::BeholderConfig;
pub use deadline::Deadline;
pub use effect::Effect;
pub use mimikry_reconstruction::clock::Clocks;
pub use notice::Notice;
pub use registry::{Registry, Seen, SpotterInfo};
pub use status::ShellCounters;
pub use wand::{WandJob, WandSolution};

/// Debug data the mimic asked for.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
struct DebugData {
    rays: bool,
    intersections: bool,
    cameras: bool,
}

/// The beholder's state.
#[derive(Debug)]
pub struct Core {
    cfg: BeholderConfig,
    epoch: u64,
    processor: Processor,
    /// Triggers, assembly, deadline, clocks, alignment.
    frames: Frames,
    /// Continuous calibration: each camera's rays against the tracked markers.
    watch: Watch,
    /// The live wand calibration, while there is one.
    wand: Option<wand::WandSession>,
    spotters: Registry,
    debug: DebugData,
    /// Some while a recording is open: when it started.
    recording_since: Option<Duration>,
    /// Commands acknowledged and refused, and the core's own.
    acks: Acks,
    notice: Option<Notice>,
    /// The skeleton last saved (or resumed with), and when.
    skeleton_saved: Option<(SegmentLengths, Duration)>,
    /// When Statuses went out and what happened since.
    pace: Pace,
}

impl Core {
    /// A core for this configuration; `epoch` identifies this run in every
    /// message it sends; with `match_now` matching starts at once.
    pub fn new(cfg: BeholderConfig, epoch: u64, match_now: bool) -> Core {
        // The trackers' motion model stays at its 60 Hz default: told the
        // trigger rate of the slow image-level studio (10 Hz), the
        // predictive tracker's process noise opens its gates to half a
        // metre and the labels fail (51 % right); scaling it with the rate
        // is open work.
        let mut processor = Processor::new(cfg.processing, Method::Production);
        if match_now {
            processor.start_matching();
        }
        Core {
            frames: Frames::new(&cfg.timing),
            watch: Watch::new(cfg.continuous),
            wand: None,
            cfg,
            epoch,
            processor,
            spotters: Registry::default(),
            debug: DebugData::default(),
            recording_since: None,
            acks: Acks::default(),
            notice: None,
            skeleton_saved: None,
            pace: Pace::default(),
        }
    }

    /// The spotters known so far.
    pub fn spotters(&self) -> &Registry {
        &self.spotters
    }

    /// The message the next Status carries.
    pub fn notice(&self) -> Option<&Notice> {
        self.notice.as_ref()
    }

    /// The processor's state.
    pub fn tracking_state(&self) -> TrackingState {
        self.processor.state()
    }

    /// Whether a recording is open.
    pub fn recording(&self) -> bool {
        self.recording_since.is_some()
    }

    /// The trigger for `frame` went out at `at` (wall clock
    /// `trigger_unix_ns`); `raw` is the Trigger message as sent.
    pub fn trigger_sent(
        &mut self,
        frame: u64,
        at: Duration,
        trigger_unix_ns: u64,
        raw: Vec<u8>,
        out: &mut Vec<Effect>,
    ) {
        self.frames.triggered(frame, at, trigger_unix_ns);
        self.record(trigger_unix_ns, raw, out);
    }

    /// A message from a spotter (accepted by
    /// [`routing::accept_from_spotter`]), with its bytes as received.
    pub fn spotter_message(
        &mut self,
        env: Envelope,
        raw: Vec<u8>,
        at: Duration,
        now_unix_ns: u64,
        out: &mut Vec<Effect>,
    ) {
        let id = env.spotter_id;
        match &env.message {
            Message::Hello(h) => {
                if self
                    .spotters
                    .hello(id, env.sender_epoch, &h.name, h.calibrated, raw.clone(), at)
                {
                    tracing::info!(spotter = id, name = %h.name, calibrated = h.calibrated, "spotter registered");
                }
                if let Some(s) = self.spotters.get_mut(id) {
                    s.size_px = [h.width_px, h.height_px];
                }
                self.frames.assembler.register(id, h.calibrated);
                self.pace.status_now = true;
                if !self.frames.assembler.all_calibrated()
                    && self.processor.state() != TrackingState::Idle
                {
                    self.notice = Some(Notice::WaitingForCalibration);
                }
            }
            _ => match self.spotters.seen(id, env.sender_epoch, at) {
                Seen::NewEpoch => {
                    tracing::debug!(spotter = id, "message from a new epoch before its Hello");
                    return;
                }
                Seen::BackOnline => {
                    tracing::info!(spotter = id, "spotter back online");
                    let calibrated = self.spotters.get(id).is_some_and(|s| s.calibrated);
                    self.frames.assembler.register(id, calibrated);
                    self.pace.status_now = true;
                }
                Seen::Known | Seen::Unknown => {}
            },
        }
        match &env.message {
            Message::Rays(r) => {
                let added = self
                    .frames
                    .assembler
                    .add_exposed(id, env.frame, &r.rays, r.exposure, at);
                let trigger = self.frames.triggers.get(&env.frame).copied();
                if matches!(added, Added::Accepted | Added::Late)
                    && let Some(t) = trigger
                {
                    self.frames.deadline.delivered(id, at.saturating_sub(t.at));
                }
                // Uncalibrated spotters' clocks too: a wand calibration
                // brings their exposures to the beholder's clock.
                if matches!(added, Added::Accepted | Added::Late | Added::Unregistered)
                    && let Some(t) = trigger
                {
                    self.frames.clocks.exchange(
                        id,
                        t.unix_ns,
                        r.captured_unix_ns,
                        env.sent_unix_ns,
                        now_unix_ns,
                    );
                }
                let trigger_unix_ns = trigger.map(|t| t.unix_ns);
                self.wand_rays(id, env.frame, &r.rays, r.exposure, trigger_unix_ns, at);
                if matches!(added, Added::Late | Added::Duplicate) {
                    self.frames.late_or_duplicate += 1;
                }
            }
            Message::Status(st) => {
                if let Some(s) = self.spotters.get_mut(id) {
                    if let Some(reason) = &st.message {
                        tracing::debug!(spotter = id, name = %s.name, %reason, "spotter status");
                    }
                    s.calibrated = st.calibrated;
                    let registered = st.calibrated && s.online;
                    self.frames.assembler.register(id, registered);
                }
                if self.notice == Some(Notice::WaitingForCalibration)
                    && self.frames.assembler.all_calibrated()
                {
                    self.notice = None;
                }
                out.push(Effect::PassOn(raw.clone()));
            }
            Message::Image(_) => out.push(Effect::PassOn(raw.clone())),
            Message::CameraPose(_) => {
                if self.debug.cameras {
                    out.push(Effect::PassOn(raw.clone()));
                }
                if let Some(s) = self.spotters.get_mut(id) {
                    s.camera_pose = Some(raw.clone());
                }
            }
            _ => {}
        }
        if matches!(
            env.message,
            Message::Rays(_) | Message::Hello(_) | Message::CameraPose(_)
        ) {
            self.record(now_unix_ns, raw, out);
        }
    }

    /// A command from the control socket, for the beholder (whether it is
    /// also forwarded to the spotters is [`routing::forward`]'s business);
    /// the next Status acknowledges it.
    pub fn command(
        &mut self,
        command: Command,
        at: Duration,
        now_unix_ns: u64,
        out: &mut Vec<Effect>,
    ) {
        match &command.action {
            CommandAction::MatchModel => {
                self.processor.start_matching();
                self.notice = Some(Notice::MatchPrompt);
            }
            CommandAction::DebugData {
                rays,
                intersections,
                cameras,
            } => {
                self.debug = DebugData {
                    rays: *rays,
                    intersections: *intersections,
                    cameras: *cameras,
                };
                // The cameras at once, not only with the spotters' next Status.
                if *cameras {
                    for (_, s) in self.spotters.iter() {
                        if let Some(raw) = &s.camera_pose {
                            out.push(Effect::PassOn(raw.clone()));
                        }
                    }
                }
            }
            CommandAction::StartRecording {
                what: RecordingKind::Rays,
            } => self.start_recording(command.command_id, at, out),
            CommandAction::StopRecording {
                what: RecordingKind::Rays,
            } => {
                let was_recording = self.recording_since.take();
                out.extend(was_recording.map(|_| Effect::StopRecording));
            }
            CommandAction::SetAlignment { mode } => {
                tracing::info!(mode = mode.name(), "alignment");
                self.frames.alignment.set_mode(*mode);
            }
            CommandAction::Shutdown => {
                tracing::info!("shutdown requested");
                out.push(Effect::Shutdown);
            }
            CommandAction::WandCalibration { step } => {
                self.wand_step(*step, at, now_unix_ns, out);
            }
            _ => {}
        }
        self.acks.acknowledged(command.command_id);
    }

    /// Something the user should read in the next Status.
    pub fn set_notice(&mut self, notice: Notice) {
        self.notice = Some(notice);
    }

    /// The time is `at`: frames whose deadline passed are processed and
    /// published, silent spotters go offline, and a Status goes out when
    /// one is due (`shell` gives the counters the shell keeps).
    pub fn poll(
        &mut self,
        at: Duration,
        now_unix_ns: u64,
        shell: &ShellCounters,
        out: &mut Vec<Effect>,
    ) {
        for frame in self
            .frames
            .assembler
            .poll(at, self.frames.deadline.current())
        {
            let trigger_unix_ns = self
                .frames
                .triggers
                .get(&frame.frame)
                .map_or(now_unix_ns, |t| t.unix_ns);
            self.process(frame, trigger_unix_ns, at, now_unix_ns, out);
        }
        self.housekeeping(at, now_unix_ns, shell, out);
    }

    /// A frame read from a recording, due now: processed, published, and
    /// the housekeeping of [`Core::poll`] done. Matching starts by itself.
    pub fn replay_frame(
        &mut self,
        frame: AssembledFrame,
        at: Duration,
        now_unix_ns: u64,
        shell: &ShellCounters,
        out: &mut Vec<Effect>,
    ) {
        if self.processor.state() == TrackingState::Idle {
            self.processor.start_matching();
        }
        self.process(frame, now_unix_ns, at, now_unix_ns, out);
        self.housekeeping(at, now_unix_ns, shell, out);
    }

    /// A replay starts over: match again.
    pub fn restart_matching(&mut self) {
        self.processor.start_matching();
    }

    /// Processes one frame whose trigger went out at `trigger_unix_ns`.
    fn process(
        &mut self,
        frame: AssembledFrame,
        trigger_unix_ns: u64,
        at: Duration,
        now_unix_ns: u64,
        out: &mut Vec<Effect>,
    ) {
        let clocks = &self.frames.clocks;
        let aligned = self.frames.alignment.align(&frame, trigger_unix_ns, |id| {
            clocks
                .offset_s(id, now_unix_ns)
                .map(|s| (s * 1e9).round() as i64)
        });
        let instant_unix_ns = aligned.instant_unix_ns;
        let mut rays = aligned.rays;
        let sent = self.corrected_rays(&mut rays);
        let frame = AssembledFrame { rays, ..frame };
        let learned = self.processor.skeletons_learned();
        let output = self.processor.process(frame.frame, &frame.rays);
        self.watch_cameras(at, &sent, &output);
        self.matching_notice(&output);
        let matched = self.processor.skeletons_learned() != learned;
        self.save_skeleton(matched, at, out);
        self.pace.frame();
        tracing::trace!(frame = frame.frame, state = ?output.state, rays = frame.rays.len(), "processed");
        let DebugData {
            rays,
            intersections,
            ..
        } = self.debug;
        let debug = (rays || intersections)
            .then(|| mimikry_replay::debug_message(&output, &frame, rays, intersections));
        let frame_no = output.frame;
        let joints = Message::Joints(Joints {
            trigger_unix_ns,
            state: output.state,
            joints: output.joints,
            instant_unix_ns,
        });
        if !self.cfg.streaming.vmc_target.is_empty() {
            out.push(Effect::Stream {
                output: Box::new(output),
                time_s: at.as_secs_f64(),
            });
        }
        out.push(self.envelope(0, frame_no, now_unix_ns, joints));
        if let Some(debug) = debug {
            out.push(self.envelope(0, frame_no, now_unix_ns, Message::Debug(debug)));
        }
    }

    fn envelope(&self, spotter_id: u16, frame: u64, now_unix_ns: u64, message: Message) -> Effect {
        Effect::Publish(Box::new(Envelope {
            spotter_id,
            frame,
            sender_epoch: self.epoch,
            sent_unix_ns: now_unix_ns,
            message,
        }))
    }

    fn housekeeping(
        &mut self,
        at: Duration,
        now_unix_ns: u64,
        shell: &ShellCounters,
        out: &mut Vec<Effect>,
    ) {
        let (timeout, idle_timeout) = self.spotter_timeouts();
        for id in self.spotters.expire(at, timeout, idle_timeout) {
            self.frames.forget(id);
            self.watch.forget(id);
            self.pace.status_now = true;
            let name = self
                .spotters
                .get(id)
                .map(|s| s.name.clone())
                .unwrap_or_default();
            tracing::warn!(spotter = id, %name, "spotter offline");
        }
        self.wand_progress_due(at, now_unix_ns, out);
        // A spotter that comes or goes is told at once, not with the next
        // regular Status.
        if let Some(frame_rate_hz) = self.pace.status_due(at, self.status_every()) {
            let status = self.status(frame_rate_hz as f32, at, now_unix_ns, shell);
            out.push(self.envelope(0, 0, now_unix_ns, Message::Status(status)));
        }
    }
}
