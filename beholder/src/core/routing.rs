//! Which messages the beholder takes from which socket, and which commands
//! it forwards to the spotters.

use mimikry_protocol::{
    Command, CommandAction, DecodeError, Envelope, Message, MessageKind, RecordingKind, WandStep,
};

/// Whether a message that arrived on the spotters' socket is one a spotter
/// may send; the error says why not.
pub fn accept_from_spotter(env: &Envelope) -> Result<(), DecodeError> {
    let kind = env.message.kind();
    match kind {
        MessageKind::Hello
        | MessageKind::Rays
        | MessageKind::Status
        | MessageKind::Image
        | MessageKind::CameraPose => {
            if env.spotter_id == 0 {
                Err(DecodeError::BadPayload {
                    kind,
                    reason: "spotter id 0 is not a spotter".into(),
                })
            } else {
                Ok(())
            }
        }
        _ => Err(DecodeError::BadPayload {
            kind,
            reason: "spotters do not send this kind of message".into(),
        }),
    }
}

/// The command in a message that arrived on the control socket; the error
/// says why it is not one.
pub fn accept_command(env: Envelope) -> Result<(u16, Command), DecodeError> {
    match env.message {
        Message::Command(c) => Ok((env.spotter_id, c)),
        other => Err(DecodeError::BadPayload {
            kind: other.kind(),
            reason: "only commands are accepted here".into(),
        }),
    }
}

/// Whether the spotters act on this command (the beholder forwards it on
/// its commands socket; it handles every command itself as well).
pub fn for_spotters(action: &CommandAction) -> bool {
    matches!(
        action,
        CommandAction::EstimatePose
            | CommandAction::SetThreshold { .. }
            | CommandAction::ImageStream { .. }
            | CommandAction::StartRecording {
                what: RecordingKind::Frames
            }
            | CommandAction::StopRecording {
                what: RecordingKind::Frames
            }
            | CommandAction::Shutdown
            | CommandAction::Wand { .. }
            | CommandAction::SetPose { .. }
    )
}

/// The message that forwards `command` to spotter `spotter_id` (0: all),
/// or `None` when the spotters have nothing to do with it. A live wand
/// calibration's step reaches them as `Wand { on }`: on at its start, off
/// at any other step.
pub fn forward(
    spotter_id: u16,
    command: &Command,
    sender_epoch: u64,
    now_unix_ns: u64,
) -> Option<Envelope> {
    let action = match &command.action {
        CommandAction::WandCalibration { step } => CommandAction::Wand {
            on: *step == WandStep::Start,
        },
        a if for_spotters(a) => a.clone(),
        _ => return None,
    };
    Some(Envelope {
        spotter_id,
        frame: 0,
        sender_epoch,
        sent_unix_ns: now_unix_ns,
        message: Message::Command(Command {
            command_id: command.command_id,
            action,
        }),
    })
}
