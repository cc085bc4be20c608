//! `beholder send`: the commands it sends and what it says of their
//! acknowledgements.

use clap::Subcommand;
use mimikry_protocol::{CommandAction, ImageMode, RecordingKind, WandStep};

/// A command for `beholder send`.
#[derive(Debug, Subcommand)]
pub(crate) enum Action {
    /// Spotters estimate their pose from the floor target.
    EstimatePose,
    /// Start model matching (the actor stands in a T-pose).
    MatchModel,
    /// Set the spotters' binarisation threshold.
    SetThreshold {
        /// Grey level 1..=255 (0 would make every pixel a blob).
        #[arg(value_parser = clap::value_parser!(u8).range(1..=255))]
        threshold: u8,
    },
    /// Start recording rays (beholder) or frames (spotters).
    StartRecording {
        /// `rays` or `frames`.
        what: Kind,
    },
    /// Stop recording rays or frames.
    StopRecording {
        /// `rays` or `frames`.
        what: Kind,
    },
    /// The spotters' JPEG preview stream.
    ImageStream {
        /// `off`, `grey` or `binarised`.
        mode: Mode,
        /// JPEG quality 1..=100.
        #[arg(long, default_value_t = 30)]
        quality: u8,
        /// Previews per second at most.
        #[arg(long, default_value_t = 5.0)]
        rate_hz: f32,
        /// Each side divided by this.
        #[arg(long, default_value_t = 4)]
        downscale: u8,
    },
    /// Switch the beholder's debug data.
    DebugData {
        /// Send the rays.
        #[arg(long)]
        rays: bool,
        /// Send the intersections.
        #[arg(long)]
        intersections: bool,
        /// Send the camera poses.
        #[arg(long)]
        cameras: bool,
    },
    /// Shut the whole system down.
    Shutdown,
    /// Start or end a wand calibration: spotters without a pose send their
    /// blobs' pixels (record them with start-recording rays, then
    /// calibrate-wand).
    Wand {
        /// on or off.
        #[arg(value_enum)]
        switch: Switch,
    },
    /// A live wand calibration in the beholder: `start` (the L-frame
    /// lying still, then the wave), `stop` (solve), `accept` (pose files
    /// saved in `[wand] out_dir`, poses sent to the spotters) or `discard`.
    WandCalibration {
        /// start, stop, accept or discard.
        #[arg(value_enum)]
        step: Step,
    },
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub(crate) enum Step {
    Start,
    Stop,
    Accept,
    Discard,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub(crate) enum Switch {
    On,
    Off,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub(crate) enum Kind {
    Rays,
    Frames,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub(crate) enum Mode {
    Off,
    Grey,
    Binarised,
}

impl Action {
    pub(crate) fn to_wire(&self) -> CommandAction {
        let kind = |k: &Kind| match k {
            Kind::Rays => RecordingKind::Rays,
            Kind::Frames => RecordingKind::Frames,
        };
        match self {
            Action::EstimatePose => CommandAction::EstimatePose,
            Action::MatchModel => CommandAction::MatchModel,
            Action::SetThreshold { threshold } => CommandAction::SetThreshold {
                threshold: *threshold,
            },
            Action::StartRecording { what } => CommandAction::StartRecording { what: kind(what) },
            Action::StopRecording { what } => CommandAction::StopRecording { what: kind(what) },
            Action::ImageStream {
                mode,
                quality,
                rate_hz,
                downscale,
            } => CommandAction::ImageStream {
                mode: match mode {
                    Mode::Off => ImageMode::Off,
                    Mode::Grey => ImageMode::Grey,
                    Mode::Binarised => ImageMode::Binarised,
                },
                jpeg_quality: *quality,
                max_rate_hz: *rate_hz,
                downscale: *downscale,
            },
            Action::DebugData {
                rays,
                intersections,
                cameras,
            } => CommandAction::DebugData {
                rays: *rays,
                intersections: *intersections,
                cameras: *cameras,
            },
            Action::Shutdown => CommandAction::Shutdown,
            Action::Wand { switch } => CommandAction::Wand {
                on: matches!(switch, Switch::On),
            },
            Action::WandCalibration { step } => CommandAction::WandCalibration {
                step: match step {
                    Step::Start => WandStep::Start,
                    Step::Stop => WandStep::Stop,
                    Step::Accept => WandStep::Accept,
                    Step::Discard => WandStep::Discard,
                },
            },
        }
    }
}

/// What `beholder send` says of the acknowledgements of `action`: a line
/// per daemon that carried it out, and the refusals (the error). A
/// spotter's acknowledgement says what became of the command; the
/// beholder's carries its notice for the user, which is the command's
/// result only for matching and ray recordings (for the rest it was
/// taken, or forwarded, and its notice is about something else).
pub(crate) fn acknowledgements(
    action: &Action,
    acks: &[mimikry_daemon::send::Ack],
) -> (Vec<String>, Vec<String>) {
    let beholder_says = matches!(
        action,
        Action::MatchModel
            | Action::StartRecording { what: Kind::Rays }
            | Action::StopRecording { what: Kind::Rays }
    );
    let mut said = Vec::new();
    let mut refusals = Vec::new();
    if acks.is_empty() {
        said.push("sent".to_string());
    }
    for a in acks {
        let (who, result) = match a.daemon {
            mimikry_protocol::DaemonKind::Spotter => {
                (format!("spotter {}", a.spotter_id), a.message.as_deref())
            }
            other => (
                format!("{other:?}").to_lowercase(),
                a.message.as_deref().filter(|_| beholder_says || a.refused),
            ),
        };
        match (a.refused, result) {
            (true, Some(m)) => refusals.push(format!("refused by {who}: {m}")),
            (true, None) => refusals.push(format!("refused by {who}")),
            (false, Some(m)) => said.push(format!("acknowledged by {who}: {m}")),
            (false, None) => said.push(format!("acknowledged by {who}")),
        }
    }
    (said, refusals)
}

#[cfg(test)]
mod tests {
    use super::*;
    use mimikry_daemon::send::Ack;
    use mimikry_protocol::DaemonKind;

    fn ack(daemon: DaemonKind, spotter_id: u16, message: &str, refused: bool) -> Ack {
        Ack {
            daemon,
            spotter_id,
            message: Some(message.into()),
            refused,
        }
    }

    #[test]
    fn send_says_each_command_s_own_result_and_fails_on_a_refusal() {
        let threshold = Action::SetThreshold { threshold: 120 };
        // The beholder's notice is not the threshold's result.
        let acks = [
            ack(DaemonKind::Beholder, 0, "matching: no pair of knees", false),
            ack(DaemonKind::Spotter, 1, "threshold set to 120", false),
        ];
        let (said, refusals) = acknowledgements(&threshold, &acks);
        assert_eq!(
            said,
            [
                "acknowledged by beholder",
                "acknowledged by spotter 1: threshold set to 120"
            ]
        );
        assert!(refusals.is_empty());
        // One spotter refuses: the error says who and why.
        let acks = [
            ack(DaemonKind::Spotter, 1, "threshold set to 120", false),
            ack(DaemonKind::Spotter, 2, "set-threshold refused: why", true),
        ];
        let (said, refusals) = acknowledgements(&threshold, &acks);
        assert_eq!(said, ["acknowledged by spotter 1: threshold set to 120"]);
        assert_eq!(
            refusals,
            ["refused by spotter 2: set-threshold refused: why"]
        );
        // Matching's result is the beholder's notice.
        let acks = [ack(DaemonKind::Beholder, 0, "stand in a T-pose", false)];
        let (said, _) = acknowledgements(&Action::MatchModel, &acks);
        assert_eq!(said, ["acknowledged by beholder: stand in a T-pose"]);
    }
}
