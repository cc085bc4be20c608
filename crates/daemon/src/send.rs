//! One command to a running beholder (and through it to the spotters),
//! waiting for the acknowledgements in the Status messages of its output
//! stream: what the mimic's buttons do, for `beholder send`, the demo, the
//! tests and scripts.

use std::time::{Duration, Instant};

use mimikry_protocol::{
    Command, CommandAction, DaemonKind, DecodeLimits, EncodeError, Envelope, Message, decode,
    encode,
};

/// Why a command was not delivered or not acknowledged.
#[derive(Debug, thiserror::Error)]
pub enum SendError {
    /// A socket could not be made, connected or used.
    #[error("{what}: {source}")]
    Socket {
        /// What was being done, with the endpoint.
        what: String,
        /// ZeroMQ's error.
        source: zmq::Error,
    },
    /// The command could not be encoded.
    #[error(transparent)]
    Encode(#[from] EncodeError),
    /// Nobody acknowledged the command in time.
    #[error(
        "no acknowledgement within {wait_s:.1} s (is a beholder running at {control} / {output}?)"
    )]
    NoAcknowledgement {
        /// How long it waited, seconds.
        wait_s: f64,
        /// The control endpoint.
        control: String,
        /// The output endpoint.
        output: String,
    },
}

fn socket_err(what: impl Into<String>) -> impl FnOnce(zmq::Error) -> SendError {
    let what = what.into();
    move |source| SendError::Socket { what, source }
}

/// Who acknowledged a command, and what became of it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Ack {
    /// Beholder or spotter.
    pub daemon: DaemonKind,
    /// The spotter's id (0 for the beholder).
    pub spotter_id: u16,
    /// The acknowledging Status's message, if any: a spotter's says what
    /// became of the command; the beholder's is its notice for the user.
    pub message: Option<String>,
    /// The daemon refused the command (the message says why).
    pub refused: bool,
}

/// Sends `action` (to `spotter_id`, 0 = all) through `control` and collects
/// the acknowledgements seen on `output` within `wait`. No acknowledgement is
/// an error, except for Shutdown (the system may be gone before it says so).
pub fn send_command(
    control: &str,
    output: &str,
    spotter_id: u16,
    action: CommandAction,
    wait: Duration,
) -> Result<Vec<Ack>, SendError> {
    let ctx = zmq::Context::new();
    let sub = ctx.socket(zmq::SUB).map_err(socket_err("a SUB socket"))?;
    sub.set_subscribe(
        &mimikry_protocol::subscription_prefix(mimikry_protocol::MessageKind::Status, 0)[..8],
    )
    .map_err(socket_err("subscribing to Status"))?;
    sub.connect(output)
        .map_err(socket_err(format!("output {output:?}")))?;
    let push = ctx.socket(zmq::PUSH).map_err(socket_err("a PUSH socket"))?;
    push.set_linger(1000)
        .and_then(|()| push.set_sndtimeo(2000))
        .map_err(socket_err("PUSH socket options"))?;
    push.connect(control)
        .map_err(socket_err(format!("control {control:?}")))?;
    // Let the subscription reach the beholder before the command goes out.
    std::thread::sleep(Duration::from_millis(300));
    let command_id = rand::random::<u32>() | 1;
    let shutdown = matches!(action, CommandAction::Shutdown);
    let env = Envelope {
        spotter_id,
        frame: 0,
        sender_epoch: u64::from(command_id),
        sent_unix_ns: crate::unix_ns(),
        message: Message::Command(Command { command_id, action }),
    };
    push.send(encode(&env)?, 0).map_err(socket_err(format!(
        "no beholder accepts commands at {control}"
    )))?;
    let limits = DecodeLimits::default();
    let until = Instant::now() + wait;
    let mut acks: Vec<Ack> = Vec::new();
    while Instant::now() < until {
        let left = until.saturating_duration_since(Instant::now());
        let ready = sub
            .poll(zmq::POLLIN, left.as_millis().max(1) as i64)
            .map_err(socket_err(format!("waiting on {output}")))?;
        if ready == 0 {
            continue;
        }
        let Ok(bytes) = sub.recv_bytes(0) else {
            continue;
        };
        let Ok(env) = decode(&bytes, &limits) else {
            continue;
        };
        if let Message::Status(s) = env.message
            && s.acked_command_id == Some(command_id)
        {
            let ack = Ack {
                daemon: s.daemon,
                spotter_id: env.spotter_id,
                refused: s.refused(command_id),
                message: s.message,
            };
            if !acks
                .iter()
                .any(|a| a.daemon == ack.daemon && a.spotter_id == ack.spotter_id)
            {
                acks.push(ack);
            }
        }
    }
    // A shutting-down system may be gone before its next Status.
    if acks.is_empty() && !shutdown {
        return Err(SendError::NoAcknowledgement {
            wait_s: wait.as_secs_f64(),
            control: control.to_string(),
            output: output.to_string(),
        });
    }
    Ok(acks)
}
