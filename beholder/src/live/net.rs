//! The `beholder-net` thread: sends the frame trigger at the configured
//! rate, receives from the spotters and the control socket, forwards the
//! spotters' commands, and hands everything else to the core's thread.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use mimikry_protocol::{BadMessageLog, DecodeLimits, Envelope, Message, Trigger, decode, encode};

use super::{Shared, ToCore};
use crate::core::routing;
use crate::unix_ns;

pub(super) struct Net {
    pub(super) trigger_rate_hz: f64,
    pub(super) spotters: Option<zmq::Socket>,
    pub(super) commands: Option<zmq::Socket>,
    pub(super) control: zmq::Socket,
    pub(super) to_core: SyncSender<ToCore>,
    /// The core's own commands to the spotters, encoded.
    pub(super) from_core: Receiver<Vec<u8>>,
    pub(super) shared: Arc<Shared>,
    pub(super) epoch: u64,
    pub(super) start: Instant,
    pub(super) bad_log: BadMessageLog,
    pub(super) limits: DecodeLimits,
}

impl Net {
    fn bad(&mut self, socket: &str, e: &mimikry_protocol::DecodeError) {
        self.shared.bad_messages.fetch_add(1, Ordering::Relaxed);
        if let Some(line) = self.bad_log.record(e, self.start.elapsed()) {
            tracing::warn!(socket, error = %line.error, suppressed = line.suppressed_since_last, "dropped a bad message");
        }
    }

    fn hand_over(&self, msg: ToCore) {
        // Never block the socket thread: a full queue drops and counts.
        if let Err(TrySendError::Full(_)) = self.to_core.try_send(msg) {
            self.shared.dropped_to_core.fetch_add(1, Ordering::Relaxed);
        }
    }

    pub(super) fn run(
        &mut self,
        stop: &AtomicBool,
        deadline_at: Option<Instant>,
        live: bool,
    ) -> Result<()> {
        let period = Duration::from_secs_f64(1.0 / self.trigger_rate_hz);
        let mut next_trigger = Instant::now() + period;
        let mut frame: u64 = 0;
        loop {
            if self.shared.should_stop(stop, deadline_at) {
                break;
            }
            let now = Instant::now();
            if live && now >= next_trigger {
                frame += 1;
                self.send_trigger(frame)?;
                next_trigger += period;
                // After a stall, skip the missed triggers instead of bursting.
                if next_trigger < now {
                    next_trigger = now + period;
                }
            }
            let wait = if live {
                next_trigger.saturating_duration_since(Instant::now())
            } else {
                Duration::from_millis(50)
            };
            let timeout_ms = (wait.as_micros().div_ceil(1000)).min(50) as i64;
            let mut items = Vec::with_capacity(2);
            items.push(self.control.as_poll_item(zmq::POLLIN));
            if let Some(s) = &self.spotters {
                items.push(s.as_poll_item(zmq::POLLIN));
            }
            zmq::poll(&mut items, timeout_ms).context("polling sockets")?;
            let control_ready = items[0].is_readable();
            let spotters_ready = items.get(1).is_some_and(|i| i.is_readable());
            drop(items);
            if spotters_ready {
                self.drain_spotters()?;
            }
            if control_ready {
                self.drain_control()?;
            }
            while let Ok(bytes) = self.from_core.try_recv() {
                if let Some(c) = &self.commands {
                    self.shared.send(c, &bytes);
                }
            }
        }
        Ok(())
    }

    fn send_trigger(&mut self, frame: u64) -> Result<()> {
        let trigger_unix_ns = unix_ns();
        let env = Envelope {
            spotter_id: 0,
            frame,
            sender_epoch: self.epoch,
            sent_unix_ns: trigger_unix_ns,
            message: Message::Trigger(Trigger { trigger_unix_ns }),
        };
        let bytes = encode(&env)?;
        if let Some(c) = &self.commands {
            self.shared.send(c, &bytes);
        }
        self.shared.triggers.fetch_add(1, Ordering::Relaxed);
        tracing::trace!(frame, "trigger");
        self.hand_over(ToCore::TriggerSent {
            frame,
            at: self.start.elapsed(),
            trigger_unix_ns,
            raw: bytes,
        });
        Ok(())
    }

    fn drain_spotters(&mut self) -> Result<()> {
        loop {
            let Some(s) = &self.spotters else {
                return Ok(());
            };
            let bytes = match s.recv_bytes(zmq::DONTWAIT) {
                Ok(b) => b,
                Err(zmq::Error::EAGAIN) => return Ok(()),
                Err(e) => return Err(e).context("receiving from spotters"),
            };
            match decode(&bytes, &self.limits) {
                Ok(env) => match routing::accept_from_spotter(&env) {
                    Ok(()) => {
                        let at = self.start.elapsed();
                        self.hand_over(ToCore::Spotter {
                            env: Box::new(env),
                            raw: bytes,
                            at,
                            received_unix_ns: unix_ns(),
                        });
                    }
                    Err(e) => self.bad("spotters", &e),
                },
                Err(e) => self.bad("spotters", &e),
            }
        }
    }

    fn drain_control(&mut self) -> Result<()> {
        loop {
            let bytes = match self.control.recv_bytes(zmq::DONTWAIT) {
                Ok(b) => b,
                Err(zmq::Error::EAGAIN) => return Ok(()),
                Err(e) => return Err(e).context("receiving commands"),
            };
            let (spotter_id, command) =
                match decode(&bytes, &self.limits).and_then(routing::accept_command) {
                    Ok(c) => c,
                    Err(e) => {
                        self.bad("control", &e);
                        continue;
                    }
                };
            tracing::info!(id = command.command_id, action = ?command.action, spotter = spotter_id, "command");
            if let Some(fwd) = routing::forward(spotter_id, &command, self.epoch, unix_ns()) {
                if let Some(c) = &self.commands {
                    self.shared.send(c, &encode(&fwd)?);
                }
                self.shared
                    .commands_forwarded
                    .fetch_add(1, Ordering::Relaxed);
            }
            let at = self.start.elapsed();
            self.hand_over(ToCore::Command { command, at });
        }
    }
}
