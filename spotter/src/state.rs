//! The spotter's state machine (thesis 5.2.2), pure: commands, triggers and
//! pose results go in, what to do comes out. No sockets, clocks or devices.
//!
//! `Idle -> EstimatingPose -> Detecting -> Exiting`; any state can go to
//! `Exiting`; a pose-estimation command from `Detecting` calibrates again.
//! A failed estimate keeps the state (the board may have been covered) and
//! is tried again on a later trigger.

use mimikry_protocol::{CommandAction, ImageMode, RecordingKind};

use crate::leds::Lighting;

/// The spotter's phase.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    /// No pose yet; waiting for a pose-estimation command.
    Idle,
    /// Looking for the floor target (white LEDs on).
    EstimatingPose,
    /// Finding markers and sending rays (IR LEDs on).
    Detecting,
    /// No pose, a wand calibration running: finding markers and sending
    /// their pixels (IR LEDs on).
    Wanding,
    /// Shutting down (LEDs off).
    Exiting,
}

impl State {
    /// Lower-case name, as in Status messages.
    pub fn name(self) -> &'static str {
        match self {
            State::Idle => "idle",
            State::EstimatingPose => "estimating_pose",
            State::Detecting => "detecting",
            State::Wanding => "wanding",
            State::Exiting => "exiting",
        }
    }

    /// The lights this state wants.
    pub fn lighting(self) -> Lighting {
        match self {
            State::Idle | State::Exiting => Lighting::Off,
            State::EstimatingPose => Lighting::White,
            State::Detecting | State::Wanding => Lighting::Ir,
        }
    }
}

/// The JPEG preview settings (off by default).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PreviewSettings {
    /// Off, grey or binarised.
    pub mode: ImageMode,
    /// JPEG quality, 1..=100.
    pub jpeg_quality: u8,
    /// Most previews per second.
    pub max_rate_hz: f32,
    /// Each side divided by this, 1..=16.
    pub downscale: u8,
}

impl Default for PreviewSettings {
    /// Off; when switched on without values: quality 30, 5 Hz, a quarter size.
    fn default() -> Self {
        PreviewSettings {
            mode: ImageMode::Off,
            jpeg_quality: 30,
            max_rate_hz: 5.0,
            downscale: 4,
        }
    }
}

/// What to do on a trigger.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OnTrigger {
    /// Nothing (idle, or a pose estimate is still running).
    Ignore,
    /// Capture a frame for pose estimation.
    EstimatePose,
    /// Capture, detect and send rays.
    Detect,
}

/// Something the daemon must do after a transition.
#[derive(Debug, Clone, PartialEq)]
pub enum Effect {
    /// Switch the lights.
    Lights(Lighting),
    /// Start recording raw frames.
    StartFrameRecording,
    /// Stop recording raw frames.
    StopFrameRecording,
    /// Take this pose (from an accepted wand calibration) and save it.
    AdoptPose {
        /// The pose, checked.
        world_from_camera: nalgebra::Isometry3<f64>,
        /// Its reprojection RMS, pixels.
        rms_px: f64,
        /// What it came from (the pose file's `board`).
        source: String,
        /// The lens it was solved for, checked (`None`: keep the own).
        lens: Option<mimikry_geometry::Intrinsics>,
    },
}

/// The state machine with the run-time settings commands change.
#[derive(Debug, Clone)]
pub struct Machine {
    state: State,
    pose_in_flight: bool,
    /// Seconds (of the caller's clock) before which a failed estimate is not retried.
    retry_after_s: f64,
    threshold: u8,
    preview: PreviewSettings,
    message: Option<String>,
    acked: Option<u32>,
    /// The last command acknowledged, when it was refused.
    refused: Option<u32>,
    calibrated: bool,
}

/// Seconds between attempts while the floor target is not found.
pub const POSE_RETRY_S: f64 = 1.0;

impl Machine {
    /// Starts in `Idle`, or in `Detecting` when a pose was loaded.
    pub fn new(have_pose: bool, threshold: u8) -> Machine {
        Machine {
            state: if have_pose {
                State::Detecting
            } else {
                State::Idle
            },
            pose_in_flight: false,
            retry_after_s: 0.0,
            threshold,
            preview: PreviewSettings::default(),
            message: None,
            acked: None,
            refused: None,
            calibrated: have_pose,
        }
    }

    /// The current state.
    pub fn state(&self) -> State {
        self.state
    }

    /// Whether the spotter has a pose.
    pub fn calibrated(&self) -> bool {
        self.calibrated
    }

    /// The binarisation threshold in use.
    pub fn threshold(&self) -> u8 {
        self.threshold
    }

    /// The preview settings in use.
    pub fn preview(&self) -> PreviewSettings {
        self.preview
    }

    /// The last message for the user (errors of pose estimation, ...).
    pub fn message(&self) -> Option<&str> {
        self.message.as_deref()
    }

    /// The last command acknowledged.
    pub fn acked(&self) -> Option<u32> {
        self.acked
    }

    /// The last command acknowledged, when it was refused (the message
    /// says why); `None` when it was carried out.
    pub fn refused(&self) -> Option<u32> {
        self.refused.filter(|&id| self.acked == Some(id))
    }

    /// The last command acknowledged could not be carried out after all
    /// (the daemon's part of it failed): refused, for `reason`.
    pub fn refuse(&mut self, reason: impl Into<String>) {
        self.message = Some(reason.into());
        self.refused = self.acked;
    }

    /// Sets the message shown in Status.
    pub fn set_message(&mut self, message: impl Into<String>) {
        self.message = Some(message.into());
    }

    fn go(&mut self, to: State, effects: &mut Vec<Effect>) {
        if self.state != to {
            tracing::info!(from = self.state.name(), to = to.name(), "state");
            self.state = to;
            effects.push(Effect::Lights(to.lighting()));
        }
    }

    /// The lights to switch on at start.
    pub fn initial_effects(&self) -> Vec<Effect> {
        vec![Effect::Lights(self.state.lighting())]
    }

    /// Applies a command (already known to be addressed to this spotter).
    /// The message then says what became of it (the acknowledgement's
    /// text); a command that cannot be carried out is [`Machine::refused`]
    /// and changes nothing.
    pub fn on_command(&mut self, command_id: u32, action: &CommandAction) -> Vec<Effect> {
        let mut effects = Vec::new();
        if self.state == State::Exiting {
            return effects;
        }
        let mut refused = false;
        match action {
            CommandAction::EstimatePose => {
                self.retry_after_s = 0.0;
                self.message = Some("looking for the floor target".into());
                self.go(State::EstimatingPose, &mut effects);
            }
            CommandAction::SetThreshold { threshold } => {
                if mimikry_protocol::THRESHOLD_RANGE.contains(threshold) {
                    self.threshold = *threshold;
                    self.message = Some(format!("threshold set to {threshold}"));
                } else {
                    let range = mimikry_protocol::THRESHOLD_RANGE;
                    tracing::warn!(threshold, "threshold refused");
                    self.message = Some(format!(
                        "set-threshold refused: threshold {threshold} is outside {}..={} \
                         (0 makes every pixel a blob); keeping {}",
                        range.start(),
                        range.end(),
                        self.threshold
                    ));
                    refused = true;
                }
            }
            CommandAction::ImageStream {
                mode,
                jpeg_quality,
                max_rate_hz,
                downscale,
            } => {
                self.preview = PreviewSettings {
                    mode: *mode,
                    jpeg_quality: (*jpeg_quality).clamp(1, 100),
                    max_rate_hz: if max_rate_hz.is_finite() {
                        max_rate_hz.clamp(0.1, 60.0)
                    } else {
                        PreviewSettings::default().max_rate_hz
                    },
                    downscale: (*downscale).clamp(1, 16),
                };
                let p = self.preview;
                self.message = Some(match p.mode {
                    ImageMode::Off => "preview off".into(),
                    mode => format!(
                        "preview {} at most {} Hz, JPEG quality {}, 1/{} size",
                        if mode == ImageMode::Grey {
                            "grey"
                        } else {
                            "binarised"
                        },
                        p.max_rate_hz,
                        p.jpeg_quality,
                        p.downscale
                    ),
                });
            }
            CommandAction::StartRecording {
                what: RecordingKind::Frames,
            } => effects.push(Effect::StartFrameRecording),
            CommandAction::StopRecording {
                what: RecordingKind::Frames,
            } => {
                // The daemon says what it finished, if it was recording.
                self.message = Some("no frame recording to stop".into());
                effects.push(Effect::StopFrameRecording);
            }
            CommandAction::Shutdown => {
                self.message = Some("shutting down".into());
                self.exit(&mut effects);
            }
            // Only a spotter without a pose changes: one with a pose detects anyway.
            CommandAction::Wand { on: true } if self.state == State::Idle => {
                self.message = Some("wand calibration: sending blob pixels".into());
                self.go(State::Wanding, &mut effects);
            }
            CommandAction::Wand { on: false } if self.state == State::Wanding => {
                self.message = Some("wand calibration ended".into());
                self.go(State::Idle, &mut effects);
            }
            CommandAction::Wand { on } => {
                self.message = Some(if *on {
                    format!("wand calibration: {} goes on as it is", self.state.name())
                } else {
                    "no wand calibration to end".into()
                });
            }
            CommandAction::SetPose { pose } => match crate::rays::world_from_camera(pose)
                .and_then(|p| Ok((p, crate::rays::lens(pose)?)))
            {
                Ok((world_from_camera, lens)) => {
                    self.calibrated = true;
                    self.message = Some(format!("pose set ({})", pose.source));
                    effects.push(Effect::AdoptPose {
                        world_from_camera,
                        rms_px: f64::from(pose.reprojection_rms_px),
                        source: pose.source.clone(),
                        lens,
                    });
                    self.go(State::Detecting, &mut effects);
                }
                Err(reason) => {
                    tracing::error!(%reason, "pose refused");
                    self.message = Some(format!("pose refused: {reason}"));
                    refused = true;
                }
            },
            // Meant for the beholder.
            CommandAction::MatchModel
            | CommandAction::DebugData { .. }
            | CommandAction::SetAlignment { .. }
            | CommandAction::WandCalibration { .. }
            | CommandAction::StartRecording {
                what: RecordingKind::Rays,
            }
            | CommandAction::StopRecording {
                what: RecordingKind::Rays,
            } => {}
        }
        self.acked = Some(command_id);
        self.refused = refused.then_some(command_id);
        effects
    }

    fn exit(&mut self, effects: &mut Vec<Effect>) {
        effects.push(Effect::StopFrameRecording);
        self.go(State::Exiting, effects);
    }

    /// A signal or fatal error: go to `Exiting`.
    pub fn on_exit(&mut self) -> Vec<Effect> {
        let mut effects = Vec::new();
        if self.state != State::Exiting {
            self.exit(&mut effects);
        }
        effects
    }

    /// What a trigger arriving at `now_s` (caller's clock) should do.
    pub fn on_trigger(&mut self, now_s: f64) -> OnTrigger {
        match self.state {
            State::Detecting | State::Wanding => OnTrigger::Detect,
            State::EstimatingPose if !self.pose_in_flight && now_s >= self.retry_after_s => {
                self.pose_in_flight = true;
                OnTrigger::EstimatePose
            }
            State::Idle | State::EstimatingPose | State::Exiting => OnTrigger::Ignore,
        }
    }

    /// The result of a pose estimate started by [`OnTrigger::EstimatePose`].
    pub fn on_pose_result(&mut self, result: Result<f64, String>, now_s: f64) -> Vec<Effect> {
        let mut effects = Vec::new();
        self.pose_in_flight = false;
        if self.state != State::EstimatingPose {
            return effects;
        }
        match result {
            Ok(rms_px) => {
                self.calibrated = true;
                self.message = Some(format!("pose estimated, reprojection RMS {rms_px:.3} px"));
                self.go(State::Detecting, &mut effects);
            }
            Err(reason) => {
                self.message = Some(format!("pose estimation failed: {reason}"));
                self.retry_after_s = now_s + POSE_RETRY_S;
            }
        }
        effects
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_thesis_state_machine() {
        let mut m = Machine::new(false, 160);
        assert_eq!(m.state(), State::Idle);
        assert_eq!(m.on_trigger(0.0), OnTrigger::Ignore);
        let fx = m.on_command(1, &CommandAction::EstimatePose);
        assert_eq!(fx, vec![Effect::Lights(Lighting::White)]);
        assert_eq!(m.acked(), Some(1));
        assert_eq!(m.on_trigger(0.1), OnTrigger::EstimatePose);
        // One estimate at a time.
        assert_eq!(m.on_trigger(0.2), OnTrigger::Ignore);
        // A failure keeps the state and retries a second later.
        assert!(
            m.on_pose_result(Err("board not found".into()), 0.3)
                .is_empty()
        );
        assert_eq!(m.state(), State::EstimatingPose);
        assert!(m.message().unwrap().contains("board not found"));
        assert_eq!(m.on_trigger(0.5), OnTrigger::Ignore);
        assert_eq!(m.on_trigger(1.4), OnTrigger::EstimatePose);
        let fx = m.on_pose_result(Ok(0.04), 1.5);
        assert_eq!(fx, vec![Effect::Lights(Lighting::Ir)]);
        assert_eq!(m.state(), State::Detecting);
        assert!(m.calibrated());
        assert_eq!(m.on_trigger(1.6), OnTrigger::Detect);
        // Calibrate again from Detecting.
        m.on_command(2, &CommandAction::EstimatePose);
        assert_eq!(m.state(), State::EstimatingPose);
        let fx = m.on_command(3, &CommandAction::Shutdown);
        assert!(fx.contains(&Effect::Lights(Lighting::Off)));
        assert_eq!(m.state(), State::Exiting);
        assert_eq!(m.on_trigger(2.0), OnTrigger::Ignore);
    }

    #[test]
    fn a_spotter_without_a_pose_detects_while_a_wand_calibration_runs() {
        let mut m = Machine::new(false, 160);
        let fx = m.on_command(1, &CommandAction::Wand { on: true });
        assert_eq!(fx, vec![Effect::Lights(Lighting::Ir)]);
        assert_eq!(m.state(), State::Wanding);
        assert_eq!(m.state().name(), "wanding");
        assert_eq!(m.on_trigger(0.1), OnTrigger::Detect);
        assert!(!m.calibrated());
        let fx = m.on_command(2, &CommandAction::Wand { on: false });
        assert_eq!(fx, vec![Effect::Lights(Lighting::Off)]);
        assert_eq!(m.state(), State::Idle);
        assert_eq!(m.on_trigger(0.2), OnTrigger::Ignore);
        // Pose estimation can start from the wand mode.
        m.on_command(3, &CommandAction::Wand { on: true });
        m.on_command(4, &CommandAction::EstimatePose);
        assert_eq!(m.state(), State::EstimatingPose);
        // A spotter with a pose detects anyway: the wand mode changes nothing.
        let mut posed = Machine::new(true, 160);
        assert!(
            posed
                .on_command(5, &CommandAction::Wand { on: true })
                .is_empty()
        );
        assert!(
            posed
                .on_command(6, &CommandAction::Wand { on: false })
                .is_empty()
        );
        assert_eq!(posed.state(), State::Detecting);
        assert_eq!(posed.acked(), Some(6));
    }

    #[test]
    fn a_pose_set_by_the_beholder_is_adopted_from_any_state() {
        let pose = mimikry_protocol::SpotterPose {
            world_from_camera_rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
            centre_m: [1.0, 2.0, 3.0],
            reprojection_rms_px: 0.12,
            source: "wand 0,150,500".into(),
            lens: None,
        };
        let set = CommandAction::SetPose { pose: pose.clone() };
        let adopt = Effect::AdoptPose {
            world_from_camera: nalgebra::Isometry3::translation(1.0, 2.0, 3.0),
            rms_px: f64::from(0.12f32),
            source: "wand 0,150,500".into(),
            lens: None,
        };
        let mut wanding = Machine::new(false, 160);
        wanding.on_command(1, &CommandAction::Wand { on: true });
        let fx = wanding.on_command(2, &set);
        assert_eq!(fx, vec![adopt.clone(), Effect::Lights(Lighting::Ir)]);
        assert_eq!(wanding.state(), State::Detecting);
        assert!(wanding.calibrated());
        // Already detecting: the pose is taken, the lights stay.
        let mut posed = Machine::new(true, 160);
        assert_eq!(posed.on_command(3, &set), vec![adopt]);
        // A pose that is no rotation is refused: nothing changes.
        let mut bad = pose.clone();
        bad.world_from_camera_rotation_xyzw = [0.0, 0.0, 0.0, 2.0];
        let mut idle = Machine::new(false, 160);
        assert!(
            idle.on_command(8, &CommandAction::SetPose { pose: bad })
                .is_empty()
        );
        assert_eq!(idle.state(), State::Idle);
        assert!(!idle.calibrated());
        assert!(idle.message().unwrap().contains("refused"));
        assert_eq!(idle.refused(), Some(8));
        // So is a lens that is no lens.
        let mut bad = pose.clone();
        bad.lens = Some(mimikry_protocol::SpotterLens {
            width_px: 1640,
            height_px: 1232,
            focal_px: [-1.0, 1330.0],
            principal_point_px: [820.0, 616.0],
            distortion: [0.0; 5],
        });
        assert!(
            idle.on_command(9, &CommandAction::SetPose { pose: bad })
                .is_empty()
        );
        assert!(!idle.calibrated());
        assert!(
            idle.message().unwrap().contains("lens"),
            "{:?}",
            idle.message()
        );
        // An estimate in flight when the pose came is ignored when it ends.
        let mut estimating = Machine::new(false, 160);
        estimating.on_command(4, &CommandAction::EstimatePose);
        assert_eq!(estimating.on_trigger(0.0), OnTrigger::EstimatePose);
        estimating.on_command(5, &set);
        assert!(estimating.on_pose_result(Ok(0.3), 0.1).is_empty());
        assert_eq!(estimating.state(), State::Detecting);
        // Exiting stays exiting.
        let mut exiting = Machine::new(false, 160);
        exiting.on_command(6, &CommandAction::Shutdown);
        assert!(exiting.on_command(7, &set).is_empty());
    }

    #[test]
    fn a_loaded_pose_goes_straight_to_detecting() {
        let m = Machine::new(true, 160);
        assert_eq!(m.state(), State::Detecting);
        assert_eq!(m.initial_effects(), vec![Effect::Lights(Lighting::Ir)]);
    }

    #[test]
    fn commands_change_threshold_and_preview_within_range() {
        let mut m = Machine::new(true, 160);
        m.on_command(1, &CommandAction::SetThreshold { threshold: 200 });
        assert_eq!(m.threshold(), 200);
        m.on_command(
            2,
            &CommandAction::ImageStream {
                mode: ImageMode::Binarised,
                jpeg_quality: 0,
                max_rate_hz: f32::NAN,
                downscale: 99,
            },
        );
        let p = m.preview();
        assert_eq!(
            (p.mode, p.jpeg_quality, p.max_rate_hz, p.downscale),
            (ImageMode::Binarised, 1, 5.0, 16)
        );
        assert_eq!(
            m.on_command(
                3,
                &CommandAction::StartRecording {
                    what: RecordingKind::Frames
                }
            ),
            vec![Effect::StartFrameRecording]
        );
        // Ray recordings are the beholder's.
        assert!(
            m.on_command(
                4,
                &CommandAction::StartRecording {
                    what: RecordingKind::Rays
                }
            )
            .is_empty()
        );
    }

    #[test]
    fn a_threshold_out_of_range_is_refused_and_the_old_one_kept() {
        let mut m = Machine::new(true, 160);
        m.on_command(1, &CommandAction::SetThreshold { threshold: 0 });
        assert_eq!(m.threshold(), 160, "0 would make every pixel a blob");
        assert_eq!((m.acked(), m.refused()), (Some(1), Some(1)));
        let said = m.message().unwrap();
        assert!(
            said.contains("set-threshold refused")
                && said.contains("threshold 0")
                && said.contains("1..=255")
                && said.contains("keeping 160"),
            "{said}"
        );
        // The next command's acknowledgement says what became of it.
        m.on_command(2, &CommandAction::SetThreshold { threshold: 1 });
        assert_eq!(m.threshold(), 1);
        assert_eq!((m.acked(), m.refused()), (Some(2), None));
        assert_eq!(m.message(), Some("threshold set to 1"));
        m.on_command(3, &CommandAction::SetThreshold { threshold: 255 });
        assert_eq!(m.threshold(), 255);
        // A failure of the daemon's part refuses the command acknowledged.
        m.refuse("cannot record frames: disk full");
        assert_eq!(m.refused(), Some(3));
    }

    #[test]
    fn a_late_pose_result_after_shutdown_changes_nothing() {
        let mut m = Machine::new(false, 160);
        m.on_command(1, &CommandAction::EstimatePose);
        assert_eq!(m.on_trigger(0.0), OnTrigger::EstimatePose);
        m.on_exit();
        assert!(m.on_pose_result(Ok(0.1), 0.1).is_empty());
        assert_eq!(m.state(), State::Exiting);
    }
}
