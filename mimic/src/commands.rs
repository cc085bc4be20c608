//! Commands the panel sends, and whether each was acknowledged.

use std::collections::VecDeque;

use bevy::ecs::system::SystemParam;
use bevy::prelude::{Message, MessageReader, Real, Res, ResMut, Resource, Time};
use mimikry_protocol::{CommandAction, DaemonKind, ImageMode, RecordingKind, WandStep};

use crate::view::Ack;

/// The panel asks for a command to go out (to spotter `spotter_id`, 0 = all).
#[derive(Debug, Clone, PartialEq, Message)]
pub struct SendCommand {
    /// Addressed spotter; 0 = all (and the beholder).
    pub spotter_id: u16,
    /// What to do.
    pub action: CommandAction,
}

/// The commands the panel asked for, each recorded in the [`CommandLog`]
/// as it is taken (what live and replay mode's senders share).
#[derive(SystemParam)]
pub struct CommandRequests<'w, 's> {
    time: Res<'w, Time<Real>>,
    requests: MessageReader<'w, 's, SendCommand>,
    log: ResMut<'w, CommandLog>,
}

impl std::fmt::Debug for CommandRequests<'_, '_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CommandRequests")
            .field("log", &*self.log)
            .finish_non_exhaustive()
    }
}

impl CommandRequests<'_, '_> {
    /// Each new request, recorded in the log as sent now and handed to
    /// `route` with its id and the log (where `route` says at once what
    /// became of it, when it knows).
    pub fn issue_each(&mut self, mut route: impl FnMut(&mut CommandLog, u32, &SendCommand)) {
        let now = self.time.elapsed_secs_f64();
        for r in self.requests.read() {
            let id = self.log.issue(r.spotter_id, &r.action, now);
            route(&mut self.log, id, r);
        }
    }
}

/// What became of a command.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// Sent, no acknowledgement yet.
    Pending,
    /// Acknowledged by at least one daemon.
    Acked,
    /// Nobody acknowledged it in time.
    NoAck,
    /// It could not be sent or carried out.
    Failed(String),
}

/// One command the panel sent.
#[derive(Debug, Clone, PartialEq)]
pub struct SentCommand {
    /// Its id (the daemons acknowledge it in their Status).
    pub id: u32,
    /// What it was, for people.
    pub label: String,
    /// Who it went to (0 = all).
    pub spotter_id: u16,
    /// When, seconds of the view's clock.
    pub sent_s: f64,
    /// Who acknowledged it so far.
    pub acks: Vec<(DaemonKind, u16)>,
    /// Outcome so far.
    pub outcome: Outcome,
}

/// The last commands and their outcomes (newest last).
#[derive(Debug, Clone, Resource)]
pub struct CommandLog {
    /// The commands.
    pub entries: VecDeque<SentCommand>,
    /// Seconds without acknowledgement after which a command counts as lost.
    pub ack_timeout_s: f64,
    next_id: u32,
}

impl CommandLog {
    /// An empty log; command ids start at a random point so that two mimics
    /// (or a restarted one) do not take each other's acknowledgements.
    pub fn new(ack_timeout_s: f64) -> CommandLog {
        CommandLog {
            entries: VecDeque::new(),
            ack_timeout_s,
            next_id: rand::random::<u32>() >> 1 | 1,
        }
    }

    /// Records a command as sent and returns its id.
    pub fn issue(&mut self, spotter_id: u16, action: &CommandAction, now_s: f64) -> u32 {
        let id = self.next_id;
        self.next_id = self.next_id.wrapping_add(1).max(1);
        self.entries.push_back(SentCommand {
            id,
            label: label(action, spotter_id),
            spotter_id,
            sent_s: now_s,
            acks: Vec::new(),
            outcome: Outcome::Pending,
        });
        while self.entries.len() > 50 {
            self.entries.pop_front();
        }
        id
    }

    /// Takes in an acknowledgement.
    pub fn ack(&mut self, ack: Ack) {
        if let Some(e) = self.entries.iter_mut().find(|e| e.id == ack.command_id) {
            if !e.acks.contains(&(ack.daemon, ack.spotter_id)) {
                e.acks.push((ack.daemon, ack.spotter_id));
            }
            if !matches!(e.outcome, Outcome::Failed(_)) {
                e.outcome = Outcome::Acked;
            }
        }
    }

    /// Marks a command as failed.
    pub fn fail(&mut self, command_id: u32, reason: String) {
        if let Some(e) = self.entries.iter_mut().find(|e| e.id == command_id) {
            e.outcome = Outcome::Failed(reason);
        }
    }

    /// Pending commands older than the timeout become `NoAck`.
    pub fn expire(&mut self, now_s: f64) {
        for e in &mut self.entries {
            if e.outcome == Outcome::Pending && now_s - e.sent_s > self.ack_timeout_s {
                e.outcome = Outcome::NoAck;
            }
        }
    }

    /// The newest command with this label, if any.
    pub fn last_labelled(&self, label: &str) -> Option<&SentCommand> {
        self.entries.iter().rev().find(|e| e.label == label)
    }
}

/// A short description of a command.
pub fn label(action: &CommandAction, spotter_id: u16) -> String {
    let what = match action {
        CommandAction::EstimatePose => "estimate pose".to_string(),
        CommandAction::MatchModel => "match model".to_string(),
        CommandAction::SetThreshold { threshold } => format!("threshold {threshold}"),
        CommandAction::ImageStream {
            mode, jpeg_quality, ..
        } => match mode {
            ImageMode::Off => "images off".to_string(),
            ImageMode::Grey => format!("images grey q{jpeg_quality}"),
            ImageMode::Binarised => format!("images binarised q{jpeg_quality}"),
        },
        CommandAction::DebugData {
            rays,
            intersections,
            cameras,
        } => format!(
            "debug layers: rays {}, intersections {}, cameras {}",
            on_off(*rays),
            on_off(*intersections),
            on_off(*cameras)
        ),
        CommandAction::StartRecording { what } => format!("start recording {}", kind(*what)),
        CommandAction::StopRecording { what } => format!("stop recording {}", kind(*what)),
        CommandAction::Shutdown => "shutdown".to_string(),
        CommandAction::SetAlignment { mode } => format!("alignment {}", mode.name()),
        CommandAction::Wand { on } => format!("wand calibration {}", on_off(*on)),
        CommandAction::WandCalibration { step } => format!(
            "wand calibration: {}",
            match step {
                WandStep::Start => "start",
                WandStep::Stop => "stop and solve",
                WandStep::Accept => "accept",
                WandStep::Discard => "discard",
            }
        ),
        CommandAction::SetPose { pose } => format!("set pose ({})", pose.source),
    };
    if spotter_id == 0 {
        what
    } else {
        format!("{what} (spotter {spotter_id})")
    }
}

fn on_off(b: bool) -> &'static str {
    if b { "on" } else { "off" }
}

fn kind(k: RecordingKind) -> &'static str {
    match k {
        RecordingKind::Rays => "rays",
        RecordingKind::Frames => "frames",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_command_is_acked_by_whoever_answers_and_expires_otherwise() {
        let mut log = CommandLog::new(3.0);
        let a = log.issue(0, &CommandAction::MatchModel, 1.0);
        let b = log.issue(2, &CommandAction::EstimatePose, 1.0);
        assert_ne!(a, b);
        log.ack(Ack {
            command_id: a,
            daemon: DaemonKind::Beholder,
            spotter_id: 0,
        });
        log.ack(Ack {
            command_id: a,
            daemon: DaemonKind::Beholder,
            spotter_id: 0,
        });
        log.expire(5.0);
        assert_eq!(log.entries[0].outcome, Outcome::Acked);
        assert_eq!(log.entries[0].acks.len(), 1);
        assert_eq!(log.entries[1].outcome, Outcome::NoAck);
        assert_eq!(log.entries[1].label, "estimate pose (spotter 2)");
        log.fail(a, "gone".into());
        assert_eq!(log.entries[0].outcome, Outcome::Failed("gone".into()));
    }
}
