//! `beholder send`: one command to a running beholder (and through it to
//! the spotters), waiting for the acknowledgements in the Status messages
//! of its output stream. What the mimic's buttons do, for scripts and
//! headless setups.

use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use mimikry_protocol::{
    Command, CommandAction, DaemonKind, DecodeLimits, Envelope, Message, decode, encode,
};

/// Who acknowledged a command.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Ack {
    /// Beholder or spotter.
    pub daemon: DaemonKind,
    /// The spotter's id (0 for the beholder).
    pub spotter_id: u16,
    /// The Status message's text, if any.
    pub message: Option<String>,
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
) -> Result<Vec<Ack>> {
    let ctx = zmq::Context::new();
    let sub = ctx.socket(zmq::SUB)?;
    sub.set_subscribe(
        &mimikry_protocol::subscription_prefix(mimikry_protocol::MessageKind::Status, 0)[..8],
    )?;
    sub.connect(output)
        .with_context(|| format!("--output {output:?}"))?;
    let push = ctx.socket(zmq::PUSH)?;
    push.set_linger(1000)?;
    push.set_sndtimeo(2000)?;
    push.connect(control)
        .with_context(|| format!("--control {control:?}"))?;
    // Let the subscription reach the beholder before the command goes out.
    std::thread::sleep(Duration::from_millis(300));
    let command_id = rand::random::<u32>() | 1;
    let shutdown = matches!(action, CommandAction::Shutdown);
    let env = Envelope {
        spotter_id,
        frame: 0,
        sender_epoch: u64::from(command_id),
        sent_unix_ns: crate::live::unix_ns(),
        message: Message::Command(Command { command_id, action }),
    };
    push.send(encode(&env)?, 0)
        .with_context(|| format!("no beholder accepts commands at {control}"))?;
    let limits = DecodeLimits::default();
    let until = Instant::now() + wait;
    let mut acks: Vec<Ack> = Vec::new();
    while Instant::now() < until {
        let left = until.saturating_duration_since(Instant::now());
        if sub.poll(zmq::POLLIN, left.as_millis().max(1) as i64)? == 0 {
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
        bail!(
            "no acknowledgement within {:.1} s (is a beholder running at {control} / {output}?)",
            wait.as_secs_f64()
        );
    }
    Ok(acks)
}
