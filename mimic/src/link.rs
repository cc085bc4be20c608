//! The connection to a live beholder: one named network thread owns the
//! ZeroMQ sockets (SUB on the beholder's output, PUSH to its control
//! socket) and talks to the render thread over bounded channels only, so
//! drawing never waits for the network and a slow frame never blocks a
//! socket (a full queue drops and counts).

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TryRecvError, TrySendError, sync_channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use bevy::prelude::*;
use mimikry_protocol::{BadMessageLog, Command, DecodeLimits, Envelope, Message, decode, encode};

use crate::commands::{CommandLog, CommandRequests, SendCommand};
use crate::layers::DebugLayers;
use crate::view::{Inbound, Preview, SystemView};
use crate::{AppMode, Connection};

/// A command on its way to the network thread.
#[derive(Debug, Clone)]
pub struct Outbound {
    /// Addressed spotter (0 = all).
    pub spotter_id: u16,
    /// The command.
    pub command: Command,
}

pub use mimikry_daemon::unix_ns;

/// The render thread's end of the network thread.
#[derive(Debug)]
pub struct LinkChannels {
    /// Commands to send.
    pub to_net: SyncSender<Outbound>,
    /// What arrived.
    pub from_net: Receiver<Inbound>,
}

/// The network thread and its channels (a resource of live mode).
#[derive(Debug, Resource)]
pub struct Link {
    channels: Mutex<LinkChannels>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    /// Messages dropped because the render thread fell behind.
    pub dropped: Arc<AtomicU64>,
    /// Messages that did not decode.
    pub bad: Arc<AtomicU64>,
}

impl Link {
    /// Starts the network thread.
    pub fn start(control: &str, output: &str) -> std::io::Result<Link> {
        let (to_net, net_rx) = sync_channel::<Outbound>(64);
        let (net_tx, from_net) = sync_channel::<Inbound>(8192);
        let stop = Arc::new(AtomicBool::new(false));
        let dropped = Arc::new(AtomicU64::new(0));
        let bad = Arc::new(AtomicU64::new(0));
        let net = Net {
            control: control.to_string(),
            output: output.to_string(),
            commands: net_rx,
            inbound: net_tx,
            stop: stop.clone(),
            dropped: dropped.clone(),
            bad: bad.clone(),
        };
        let thread = std::thread::Builder::new()
            .name("mimic-net".into())
            .spawn(move || {
                if let Err(e) = net.run() {
                    tracing::error!(error = %e, "network thread stopped");
                }
            })?;
        Ok(Link {
            channels: Mutex::new(LinkChannels { to_net, from_net }),
            stop,
            thread: Some(thread),
            dropped,
            bad,
        })
    }

    /// The next thing the network thread received, if one is waiting (what
    /// live mode's `receive` system drains every frame).
    pub fn try_recv(&self) -> Option<Inbound> {
        self.channels.lock().ok()?.from_net.try_recv().ok()
    }

    /// A link whose far end is the caller (tests: no thread, no sockets).
    pub fn detached() -> (Link, SyncSender<Inbound>, Receiver<Outbound>) {
        let (to_net, net_rx) = sync_channel::<Outbound>(64);
        let (net_tx, from_net) = sync_channel::<Inbound>(8192);
        (
            Link {
                channels: Mutex::new(LinkChannels { to_net, from_net }),
                stop: Arc::new(AtomicBool::new(false)),
                thread: None,
                dropped: Arc::new(AtomicU64::new(0)),
                bad: Arc::new(AtomicU64::new(0)),
            },
            net_tx,
            net_rx,
        )
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            t.join().ok();
        }
    }
}

struct Net {
    control: String,
    output: String,
    commands: Receiver<Outbound>,
    inbound: SyncSender<Inbound>,
    stop: Arc<AtomicBool>,
    dropped: Arc<AtomicU64>,
    bad: Arc<AtomicU64>,
}

impl Net {
    fn run(self) -> Result<(), zmq::Error> {
        let ctx = zmq::Context::new();
        let sub = ctx.socket(zmq::SUB)?;
        sub.set_subscribe(b"")?;
        sub.set_rcvhwm(10_000)?;
        sub.set_linger(0)?;
        sub.connect(&self.output)?;
        let push = ctx.socket(zmq::PUSH)?;
        // Commands only go to a beholder that is there: nothing is queued
        // for a dead one and delivered, stale, when it comes back.
        push.set_immediate(true)?;
        push.set_linger(0)?;
        push.connect(&self.control)?;
        tracing::info!(control = %self.control, output = %self.output, "connecting to the beholder");
        let limits = DecodeLimits::default();
        let mut bad_log = BadMessageLog::new(Duration::from_secs(1));
        let start = Instant::now();
        while !self.stop.load(Ordering::Relaxed) {
            if sub.poll(zmq::POLLIN, 20)? > 0 {
                // Everything that is there, then the commands again.
                for _ in 0..4096 {
                    let bytes = match sub.recv_bytes(zmq::DONTWAIT) {
                        Ok(b) => b,
                        Err(zmq::Error::EAGAIN) => break,
                        Err(e) => return Err(e),
                    };
                    let received_unix_ns = unix_ns();
                    let inbound = match decode(&bytes, &limits) {
                        Ok(env) => self.inbound_of(env, received_unix_ns),
                        Err(e) => {
                            self.bad.fetch_add(1, Ordering::Relaxed);
                            if let Some(line) = bad_log.record(&e, start.elapsed()) {
                                tracing::warn!(error = %line.error, suppressed = line.suppressed_since_last, "dropped a bad message from the beholder");
                            }
                            continue;
                        }
                    };
                    if let Err(TrySendError::Full(_)) = self.inbound.try_send(inbound) {
                        self.dropped.fetch_add(1, Ordering::Relaxed);
                    }
                }
            }
            loop {
                let out = match self.commands.try_recv() {
                    Ok(o) => o,
                    Err(TryRecvError::Empty) => break,
                    Err(TryRecvError::Disconnected) => return Ok(()),
                };
                let id = out.command.command_id;
                let env = Envelope {
                    spotter_id: out.spotter_id,
                    frame: 0,
                    sender_epoch: 0,
                    sent_unix_ns: unix_ns(),
                    message: Message::Command(out.command),
                };
                let result = encode(&env)
                    .map_err(|e| e.to_string())
                    .and_then(|b| push.send(b, zmq::DONTWAIT).map_err(|e| e.to_string()));
                if let Err(e) = result {
                    let reason = if e.contains("Resource temporarily unavailable") {
                        format!("no beholder at {}", self.control)
                    } else {
                        e
                    };
                    self.inbound
                        .try_send(Inbound::SendFailed {
                            command_id: id,
                            reason,
                        })
                        .ok();
                }
            }
        }
        Ok(())
    }

    /// Images are decoded here, off the render thread.
    fn inbound_of(&self, env: Envelope, received_unix_ns: u64) -> Inbound {
        if let Message::Image(img) = &env.message {
            match image::load_from_memory_with_format(&img.jpeg, image::ImageFormat::Jpeg) {
                Ok(decoded) => {
                    let grey = decoded.to_luma8();
                    return Inbound::Preview {
                        spotter_id: env.spotter_id,
                        preview: Preview {
                            width_px: grey.width(),
                            height_px: grey.height(),
                            grey: grey.into_raw(),
                            mode: img.mode,
                            blobs_px: img.blobs_px.clone(),
                        },
                    };
                }
                Err(e) => {
                    self.bad.fetch_add(1, Ordering::Relaxed);
                    tracing::debug!(spotter = env.spotter_id, error = %e, "preview does not decode");
                }
            }
        }
        Inbound::Message {
            envelope: Box::new(env),
            received_unix_ns,
        }
    }
}

/// Live mode: the network thread, the commands and the connection state.
#[derive(Debug)]
pub struct LinkPlugin {
    /// The beholder's control socket.
    pub control: String,
    /// The beholder's output socket.
    pub output: String,
    /// Nothing received for this long: disconnected, seconds.
    pub disconnected_after_s: f64,
}

/// How long silence means "disconnected", seconds.
#[derive(Debug, Clone, Copy, Resource)]
pub struct DisconnectAfter(pub f64);

impl Plugin for LinkPlugin {
    fn build(&self, app: &mut App) {
        match Link::start(&self.control, &self.output) {
            Ok(link) => {
                app.insert_resource(link);
            }
            Err(e) => tracing::error!(error = %e, "cannot start the network thread"),
        }
        add_link_systems(app, self.disconnected_after_s);
    }
}

/// The live mode's systems (without starting the network thread: tests
/// insert [`Link::detached`] instead).
pub fn add_link_systems(app: &mut App, disconnected_after_s: f64) {
    app.insert_resource(DisconnectAfter(disconnected_after_s))
        .init_resource::<BeforeDisconnect>()
        .init_resource::<RestartedWhileCapturing>()
        .add_systems(
            PreUpdate,
            (
                receive,
                match_a_restarted_idle_beholder,
                send_commands,
                watch_connection,
            )
                .chain()
                .run_if(in_state(AppMode::Live)),
        )
        .add_systems(OnEnter(Connection::Connected), resend_settings);
}

/// Takes in what the network thread received.
pub fn receive(
    link: Option<Res<Link>>,
    time: Res<Time<Real>>,
    mut view: ResMut<SystemView>,
    mut log: ResMut<CommandLog>,
) {
    let Some(link) = link else { return };
    view.link_dropped = link.dropped.load(Ordering::Relaxed);
    view.link_bad = link.bad.load(Ordering::Relaxed);
    let Ok(ch) = link.channels.lock() else { return };
    let now = time.elapsed_secs_f64();
    // Bounded per frame so a flood cannot stall drawing.
    for _ in 0..20_000 {
        match ch.from_net.try_recv() {
            Ok(Inbound::SendFailed { command_id, reason }) => log.fail(command_id, reason),
            Ok(inbound) => {
                if let Some(ack) = view.ingest(inbound, now) {
                    log.ack(ack);
                }
            }
            Err(_) => break,
        }
    }
    log.expire(now);
}

/// Hands the panel's commands to the network thread.
pub fn send_commands(link: Option<Res<Link>>, mut requests: CommandRequests) {
    requests.issue_each(|log, id, r| {
        let Some(link) = &link else {
            log.fail(id, "no network thread".into());
            return;
        };
        let sent = link.channels.lock().map(|ch| {
            // The command is dropped with the error: the log says it failed.
            ch.to_net
                .try_send(Outbound {
                    spotter_id: r.spotter_id,
                    command: Command {
                        command_id: id,
                        action: r.action.clone(),
                    },
                })
                .map_err(|_| ())
        });
        if !matches!(sent, Ok(Ok(()))) {
            log.fail(id, "too many commands at once".into());
        }
    });
}

/// What the mimic knew when the beholder went silent.
#[derive(Debug, Clone, Copy, Default, Resource)]
pub struct BeforeDisconnect {
    /// The beholder's epoch then.
    pub epoch: Option<u64>,
    /// Whether it was matching or tracking.
    pub active: bool,
}

/// A beholder that restarted while capturing, until its first Joints say
/// whether it resumed by itself.
#[derive(Debug, Clone, Copy, Default, Resource)]
pub struct RestartedWhileCapturing {
    /// The epoch of the beholder that went away.
    pub gone_epoch: Option<u64>,
}

/// A beholder that (re)appears has its debug layers off, and new spotters
/// send no previews: ask again. A restarted beholder (a new epoch) that was
/// matching or tracking is watched ([`match_a_restarted_idle_beholder`]).
pub fn resend_settings(
    layers: Res<DebugLayers>,
    preview: Res<crate::PreviewRequest>,
    view: Res<SystemView>,
    mut before: ResMut<BeforeDisconnect>,
    mut restarted: ResMut<RestartedWhileCapturing>,
    mut send: MessageWriter<SendCommand>,
) {
    send.write(SendCommand {
        spotter_id: 0,
        action: layers.command(),
    });
    if before.active && before.epoch.is_some() && view.beholder_epoch != before.epoch {
        restarted.gone_epoch = before.epoch;
    }
    *before = BeforeDisconnect::default();
    if preview.mode != mimikry_protocol::ImageMode::Off {
        send.write(SendCommand {
            spotter_id: preview.spotter_id,
            action: preview.command(),
        });
    }
}

/// A beholder restarted while capturing whose first Joints say it is idle
/// (it kept no skeleton) is asked to match again, so capture goes on without
/// anyone pressing a button; one that resumed with its saved skeleton
/// (re-acquiring or tracking) is left alone.
pub fn match_a_restarted_idle_beholder(
    view: Res<SystemView>,
    mut restarted: ResMut<RestartedWhileCapturing>,
    mut send: MessageWriter<SendCommand>,
) {
    let Some(gone) = restarted.gone_epoch else {
        return;
    };
    let Some((epoch, state)) = view.tracking_of_epoch else {
        return;
    };
    if epoch == gone {
        return;
    }
    restarted.gone_epoch = None;
    if state == mimikry_protocol::TrackingState::Idle {
        tracing::info!("the beholder restarted while capturing: matching again");
        send.write(SendCommand {
            spotter_id: 0,
            action: mimikry_protocol::CommandAction::MatchModel,
        });
    } else {
        tracing::info!(
            ?state,
            "the restarted beholder resumed with its saved skeleton"
        );
    }
}

/// Connected while messages arrive.
pub fn watch_connection(
    time: Res<Time<Real>>,
    after: Res<DisconnectAfter>,
    view: Res<SystemView>,
    state: Res<State<Connection>>,
    mut next: ResMut<NextState<Connection>>,
    mut before: ResMut<BeforeDisconnect>,
) {
    let now = time.elapsed_secs_f64();
    let connected = view.last_message_s.is_some_and(|t| now - t <= after.0);
    let want = if connected {
        Connection::Connected
    } else {
        Connection::Disconnected
    };
    if *state.get() != want {
        tracing::info!(state = ?want, "beholder connection");
        if want == Connection::Disconnected {
            *before = BeforeDisconnect {
                epoch: view.beholder_epoch,
                active: view.tracking_state() != mimikry_protocol::TrackingState::Idle,
            };
        }
        next.set(want);
    }
}
