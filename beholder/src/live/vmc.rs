//! The VMC stream: a UDP socket and, once the T-pose is matched, the
//! skeleton solved from it.

use mimikry_protocol::TrackingState;
use mimikry_reconstruction::FrameOutput;

/// The VMC sender.
pub(super) struct Vmc {
    socket: std::net::UdpSocket,
    target: String,
    stream: Option<mimikry_export::vmc::VmcStream>,
    pub(super) sent: u64,
    pub(super) errors: u64,
}

impl Vmc {
    /// A sender to `target` (`host:port`), or `None` when streaming is off.
    /// A socket that cannot be opened is an error: the user asked for it.
    pub(super) fn open(target: &str) -> anyhow::Result<Option<Vmc>> {
        if target.is_empty() {
            return Ok(None);
        }
        let socket = std::net::UdpSocket::bind("0.0.0.0:0")
            .and_then(|s| {
                s.set_nonblocking(true)?;
                Ok(s)
            })
            .map_err(|e| anyhow::anyhow!("no UDP socket for VMC streaming to {target}: {e}"))?;
        tracing::info!(target, "streaming VMC");
        Ok(Some(Vmc {
            socket,
            target: target.to_string(),
            stream: None,
            sent: 0,
            errors: 0,
        }))
    }

    /// Streams one processed frame.
    pub(super) fn frame(&mut self, out: &FrameOutput, time_s: f64) {
        if out.state != TrackingState::Tracking {
            // A new match gives a new rest pose.
            self.stream = None;
            return;
        }
        let measured: mimikry_body::Partial = mimikry_body::JointMap::from(out.joints)
            .map(|j| j.measured.then(|| j.position_m.into()));
        if self.stream.is_none()
            && let Some(rest) = measured.complete()
        {
            match mimikry_export::vmc::VmcStream::new(&rest) {
                Ok(stream) => self.stream = Some(stream),
                Err(e) => {
                    // Counted with the send errors; tried again next frame.
                    self.errors += 1;
                    if self.errors.is_power_of_two() {
                        tracing::warn!(error = %e, errors = self.errors, "VMC skeleton not solved");
                    }
                }
            }
        }
        let Some(stream) = &mut self.stream else {
            return;
        };
        let bytes = stream.frame(&mimikry_replay::observed(out), time_s);
        // Never wait for a receiver: UDP, non-blocking, errors counted.
        match self.socket.send_to(&bytes, self.target.as_str()) {
            Ok(_) => self.sent += 1,
            Err(e) => {
                self.errors += 1;
                if self.errors.is_power_of_two() {
                    tracing::warn!(error = %e, errors = self.errors, "VMC send failed");
                }
            }
        }
    }
}
