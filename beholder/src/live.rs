//! `beholder run`: the daemon. Two named threads joined by bounded channels,
//! as in the thesis:
//!
//! - `beholder-net` owns the spotter and control sockets: it sends the frame
//!   trigger at the configured rate, receives rays, Hello and Status from the
//!   spotters and commands from the mimic, forwards spotter commands, and
//!   hands everything else to the processing thread.
//! - `beholder-proc` assembles frames (deadline per frame), runs the
//!   [`Processor`], writes ray recordings and publishes Joints, Debug and
//!   Status on the output socket.
//!
//! Bad messages on any socket are counted, logged at most once a second and
//! dropped.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::thread;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use mimikry_protocol::{
    BadMessageLog, Command, CommandAction, Counter, CounterName, DaemonKind, DecodeLimits,
    Envelope, Joints, Message, MessageKind, RecordingKind, Status, Trigger, decode, encode,
};
use mimikry_reconstruction::assembly::{Added, AssembledFrame, Assembler};
use mimikry_reconstruction::{FrameOutput, Method, Processor};
use mimikry_recording::{Content, FileHeader, ReadOptions, Writer};

use crate::config::BeholderConfig;
use mimikry_replay::RecordingFrames;

pub use mimikry_daemon::unix_ns;

/// The status message while matching waits for the actor.
const MATCH_PROMPT: &str = "stand in a T-pose facing any direction";
/// The status message's start while the matcher says what it misses.
const MATCHING_PREFIX: &str = "matching: ";

/// Options of `beholder run`.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// The configuration.
    pub config: BeholderConfig,
    /// Serve this recording instead of live spotters.
    pub replay: Option<PathBuf>,
    /// Loop the replay.
    pub replay_loop: bool,
    /// Start model matching at once (instead of waiting for the mimic).
    pub match_on_start: bool,
    /// Stop after this long (tests and demos).
    pub run_for: Option<Duration>,
}

/// What the net thread hands to the processing thread.
#[derive(Debug)]
enum ToProc {
    /// A trigger went out for `frame` at monotonic time `at`.
    Opened {
        frame: u64,
        at: Duration,
        trigger_unix_ns: u64,
        /// The Trigger message as sent (recorded as it is).
        raw: Vec<u8>,
    },
    /// A decoded message from a spotter, with its raw bytes (for recording).
    Spotter {
        env: Box<Envelope>,
        raw: Vec<u8>,
        at: Duration,
    },
    /// A command for the beholder itself.
    Command { command: Command, at: Duration },
}

/// Counters shared between the threads.
#[derive(Debug, Default)]
struct Shared {
    bad_messages: AtomicU64,
    dropped_to_proc: AtomicU64,
    triggers: AtomicU64,
    commands_forwarded: AtomicU64,
    /// Messages a socket refused to send (no peer, queue full): PUB and
    /// the trigger never wait for a slow receiver, they count.
    send_dropped: AtomicU64,
    shutdown: AtomicBool,
}

impl Shared {
    /// Sends without waiting; a refusal is counted, not lost silently.
    fn send(&self, socket: &zmq::Socket, bytes: &[u8]) {
        if socket.send(bytes, zmq::DONTWAIT).is_err() {
            self.send_dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// A signal, a Shutdown command or the end of `--seconds`.
    fn should_stop(&self, stop: &AtomicBool, deadline_at: Option<Instant>) -> bool {
        stop.load(Ordering::SeqCst)
            || self.shutdown.load(Ordering::SeqCst)
            || deadline_at.is_some_and(|d| Instant::now() >= d)
    }
}

fn bind(ctx: &zmq::Context, kind: zmq::SocketType, endpoint: &str) -> Result<zmq::Socket> {
    let s = ctx.socket(kind).context("creating a ZeroMQ socket")?;
    s.set_linger(0)?;
    s.bind(endpoint)
        .with_context(|| format!("binding {endpoint}"))?;
    Ok(s)
}

/// Runs the daemon until shutdown (command, signal flag or `run_for`).
pub fn run(options: RunOptions, stop: Arc<AtomicBool>) -> Result<()> {
    let cfg = options.config.clone();
    let ctx = zmq::Context::new();
    let epoch: u64 = rand::random::<u64>() | 1;
    // The processing thread owns the output socket; bind everything here so
    // a busy port is one clear error before any thread starts.
    let output = bind(&ctx, zmq::PUB, &cfg.network.output_bind)?;
    output.set_sndhwm(cfg.network.output_high_water_mark)?;
    let control = bind(&ctx, zmq::PULL, &cfg.network.control_bind)?;
    let (spotters, commands) = if options.replay.is_none() {
        let spotters = bind(&ctx, zmq::PULL, &cfg.network.spotters_bind)?;
        let commands = bind(&ctx, zmq::PUB, &cfg.network.commands_bind)?;
        (Some(spotters), Some(commands))
    } else {
        (None, None)
    };
    tracing::info!(
        spotters = %cfg.network.spotters_bind,
        commands = %cfg.network.commands_bind,
        control = %cfg.network.control_bind,
        output = %cfg.network.output_bind,
        epoch,
        "beholder listening"
    );
    let shared = Arc::new(Shared::default());
    let (to_proc, from_net) = sync_channel::<ToProc>(4096);
    let start = Instant::now();
    let deadline_at = options.run_for.map(|d| start + d);
    let replay = match &options.replay {
        Some(path) => Some(
            RecordingFrames::open(path, ReadOptions::default())
                .with_context(|| format!("opening {}", path.display()))?,
        ),
        None => None,
    };
    let net = {
        let shared = shared.clone();
        let stop = stop.clone();
        let cfg = cfg.clone();
        let live = replay.is_none();
        thread::Builder::new()
            .name("beholder-net".into())
            .spawn(move || {
                let mut net = Net {
                    cfg,
                    spotters,
                    commands,
                    control,
                    to_proc,
                    shared,
                    epoch,
                    start,
                    bad_log: BadMessageLog::new(Duration::from_secs(1)),
                    limits: DecodeLimits {
                        max_payload_bytes: options.config.network.max_payload_bytes,
                    },
                };
                net.run(&stop, deadline_at, live)
            })?
    };
    let proc = {
        let shared = shared.clone();
        let stop = stop.clone();
        thread::Builder::new()
            .name("beholder-proc".into())
            .spawn(move || {
                let mut p = Proc::new(cfg, output, shared, epoch, start, options.match_on_start);
                match replay {
                    Some(frames) => p.run_replay(
                        frames,
                        options.replay_path_for_loop(),
                        options.replay_loop,
                        &from_net,
                        &stop,
                        deadline_at,
                    ),
                    None => p.run_live(&from_net, &stop, deadline_at),
                }
            })?
    };
    let proc_result = proc
        .join()
        .map_err(|_| anyhow::anyhow!("the processing thread panicked"))?;
    stop.store(true, Ordering::SeqCst);
    let net_result = net
        .join()
        .map_err(|_| anyhow::anyhow!("the network thread panicked"))?;
    proc_result.and(net_result)
}

impl RunOptions {
    fn replay_path_for_loop(&self) -> Option<PathBuf> {
        self.replay.clone()
    }
}

struct Net {
    cfg: BeholderConfig,
    spotters: Option<zmq::Socket>,
    commands: Option<zmq::Socket>,
    control: zmq::Socket,
    to_proc: SyncSender<ToProc>,
    shared: Arc<Shared>,
    epoch: u64,
    start: Instant,
    bad_log: BadMessageLog,
    limits: DecodeLimits,
}

impl Net {
    fn bad(&mut self, socket: &str, e: &mimikry_protocol::DecodeError) {
        self.shared.bad_messages.fetch_add(1, Ordering::Relaxed);
        if let Some(line) = self.bad_log.record(e, self.start.elapsed()) {
            tracing::warn!(socket, error = %line.error, suppressed = line.suppressed_since_last, "dropped a bad message");
        }
    }

    fn hand_over(&self, msg: ToProc) {
        // Never block the socket thread: a full queue drops and counts.
        if let Err(TrySendError::Full(_)) = self.to_proc.try_send(msg) {
            self.shared.dropped_to_proc.fetch_add(1, Ordering::Relaxed);
        }
    }

    fn run(&mut self, stop: &AtomicBool, deadline_at: Option<Instant>, live: bool) -> Result<()> {
        let period = Duration::from_secs_f64(1.0 / self.cfg.timing.trigger_rate_hz);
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
        self.hand_over(ToProc::Opened {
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
                Ok(env) => match env.message.kind() {
                    MessageKind::Hello
                    | MessageKind::Rays
                    | MessageKind::Status
                    | MessageKind::Image
                    | MessageKind::CameraPose => {
                        if env.spotter_id == 0 {
                            self.bad(
                                "spotters",
                                &mimikry_protocol::DecodeError::BadPayload {
                                    kind: env.message.kind(),
                                    reason: "spotter id 0 is not a spotter".into(),
                                },
                            );
                        } else {
                            let at = self.start.elapsed();
                            self.hand_over(ToProc::Spotter {
                                env: Box::new(env),
                                raw: bytes,
                                at,
                            });
                        }
                    }
                    kind => self.bad(
                        "spotters",
                        &mimikry_protocol::DecodeError::BadPayload {
                            kind,
                            reason: "spotters do not send this kind of message".into(),
                        },
                    ),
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
            let env = match decode(&bytes, &self.limits) {
                Ok(env) => env,
                Err(e) => {
                    self.bad("control", &e);
                    continue;
                }
            };
            let Message::Command(command) = env.message else {
                self.bad(
                    "control",
                    &mimikry_protocol::DecodeError::BadPayload {
                        kind: env.message.kind(),
                        reason: "only commands are accepted here".into(),
                    },
                );
                continue;
            };
            tracing::info!(id = command.command_id, action = ?command.action, spotter = env.spotter_id, "command");
            let for_spotters = matches!(
                command.action,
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
            );
            if for_spotters {
                let fwd = Envelope {
                    spotter_id: env.spotter_id,
                    frame: 0,
                    sender_epoch: self.epoch,
                    sent_unix_ns: unix_ns(),
                    message: Message::Command(command.clone()),
                };
                if let Some(c) = &self.commands {
                    self.shared.send(c, &encode(&fwd)?);
                }
                self.shared
                    .commands_forwarded
                    .fetch_add(1, Ordering::Relaxed);
            }
            let at = self.start.elapsed();
            self.hand_over(ToProc::Command { command, at });
        }
    }
}

/// A spotter the processing thread knows of.
#[derive(Debug, Clone)]
struct SpotterInfo {
    name: String,
    epoch: u64,
    calibrated: bool,
    last_seen: Duration,
    online: bool,
    hello: Option<Vec<u8>>,
    /// The spotter's last CameraPose message, as received.
    camera_pose: Option<Vec<u8>>,
}

struct Recording {
    writer: Writer,
    command_id: u32,
    started: Instant,
}

struct Proc {
    cfg: BeholderConfig,
    output: zmq::Socket,
    shared: Arc<Shared>,
    epoch: u64,
    start: Instant,
    processor: Processor,
    assembler: Assembler,
    trigger_times: BTreeMap<u64, u64>,
    spotters: BTreeMap<u16, SpotterInfo>,
    debug: (bool, bool, bool),
    recording: Option<Recording>,
    acked: Option<u32>,
    message: Option<String>,
    frames_done: u64,
    frames_since_status: u64,
    last_status: Duration,
    /// Send a Status at the next housekeeping (a spotter came or went).
    status_now: bool,
    late_or_lost: u64,
    vmc: Option<Vmc>,
}

/// The VMC stream: a UDP socket and, once the T-pose is matched, the
/// skeleton solved from it.
struct Vmc {
    socket: std::net::UdpSocket,
    target: String,
    stream: Option<mimikry_export::vmc::VmcStream>,
    sent: u64,
    errors: u64,
}

impl Vmc {
    fn open(target: &str) -> Option<Vmc> {
        if target.is_empty() {
            return None;
        }
        match std::net::UdpSocket::bind("0.0.0.0:0").and_then(|s| {
            s.set_nonblocking(true)?;
            Ok(s)
        }) {
            Ok(socket) => {
                tracing::info!(target, "streaming VMC");
                Some(Vmc {
                    socket,
                    target: target.to_string(),
                    stream: None,
                    sent: 0,
                    errors: 0,
                })
            }
            Err(e) => {
                tracing::error!(error = %e, "no UDP socket for VMC; not streaming");
                None
            }
        }
    }

    fn frame(&mut self, out: &FrameOutput, time_s: f64) {
        if out.state != mimikry_protocol::TrackingState::Tracking {
            // A new match gives a new rest pose.
            self.stream = None;
            return;
        }
        let measured = mimikry_export::skeleton::measured(&out.joints);
        if self.stream.is_none()
            && let Some(rest) = mimikry_export::skeleton::complete(&measured)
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
        let bytes = stream.frame(&measured, time_s);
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

impl Proc {
    fn new(
        cfg: BeholderConfig,
        output: zmq::Socket,
        shared: Arc<Shared>,
        epoch: u64,
        start: Instant,
        match_now: bool,
    ) -> Proc {
        // The trackers' motion model stays at its 60 Hz default: told the
        // trigger rate of the slow image-level studio (10 Hz), the
        // predictive tracker's process noise opens its gates to half a
        // metre and the labels fail (51 % right); scaling it with the rate
        // is open work.
        let mut processor = Processor::new(cfg.processing, Method::Production);
        if match_now {
            processor.start_matching();
        }
        Proc {
            output,
            shared,
            epoch,
            start,
            processor,
            assembler: Assembler::new(),
            trigger_times: BTreeMap::new(),
            spotters: BTreeMap::new(),
            debug: (false, false, false),
            recording: None,
            acked: None,
            message: None,
            frames_done: 0,
            frames_since_status: 0,
            last_status: Duration::ZERO,
            status_now: false,
            late_or_lost: 0,
            vmc: Vmc::open(&cfg.streaming.vmc_target),
            cfg,
        }
    }

    fn publish(&self, spotter_id: u16, frame: u64, message: Message) {
        let env = Envelope {
            spotter_id,
            frame,
            sender_epoch: self.epoch,
            sent_unix_ns: unix_ns(),
            message,
        };
        match encode(&env) {
            // PUB never blocks: a slow subscriber loses messages past its HWM.
            Ok(bytes) => self.shared.send(&self.output, &bytes),
            Err(e) => tracing::error!(error = %e, "cannot encode an output message"),
        }
    }

    fn run_live(
        &mut self,
        rx: &Receiver<ToProc>,
        stop: &AtomicBool,
        deadline_at: Option<Instant>,
    ) -> Result<()> {
        let deadline = Duration::from_secs_f64(self.cfg.timing.frame_deadline_ms / 1000.0);
        loop {
            if self.shared.should_stop(stop, deadline_at) {
                break;
            }
            match rx.recv_timeout(Duration::from_millis(2)) {
                Ok(msg) => {
                    self.handle(msg)?;
                    // Take whatever else is queued before processing.
                    while let Ok(msg) = rx.try_recv() {
                        self.handle(msg)?;
                    }
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => break,
            }
            let now = self.start.elapsed();
            for frame in self.assembler.poll(now, deadline) {
                self.process(frame);
            }
            self.housekeeping(now);
        }
        self.finish_recording();
        Ok(())
    }

    fn run_replay(
        &mut self,
        mut frames: RecordingFrames,
        path: Option<PathBuf>,
        looping: bool,
        rx: &Receiver<ToProc>,
        stop: &AtomicBool,
        deadline_at: Option<Instant>,
    ) -> Result<()> {
        // Recorded speed: frame k goes out (t_k - t_0) after the first one.
        let mut origin: Option<(Instant, u64)> = None;
        loop {
            if self.shared.should_stop(stop, deadline_at) {
                break;
            }
            while let Ok(msg) = rx.try_recv() {
                self.handle(msg)?;
            }
            let Some(rf) = frames.next_frame()? else {
                if looping && let Some(p) = &path {
                    frames = RecordingFrames::open(p, ReadOptions::default())?;
                    origin = None;
                    self.processor.start_matching();
                    continue;
                }
                break;
            };
            let (t0, ns0) = *origin.get_or_insert((Instant::now(), rf.trigger_unix_ns));
            let due = t0 + Duration::from_nanos(rf.trigger_unix_ns.saturating_sub(ns0));
            while Instant::now() < due {
                if stop.load(Ordering::SeqCst) {
                    return Ok(());
                }
                if let Ok(msg) = rx.recv_timeout(
                    due.saturating_duration_since(Instant::now())
                        .min(Duration::from_millis(20)),
                ) {
                    self.handle(msg)?;
                }
            }
            // In a replay the processor starts matching at once.
            if self.processor.state() == mimikry_protocol::TrackingState::Idle {
                self.processor.start_matching();
            }
            self.trigger_times.insert(rf.frame.frame, unix_ns());
            self.process(rf.frame);
            self.housekeeping(self.start.elapsed());
        }
        Ok(())
    }

    fn handle(&mut self, msg: ToProc) -> Result<()> {
        match msg {
            ToProc::Opened {
                frame,
                at,
                trigger_unix_ns,
                raw,
            } => {
                self.assembler.open(frame, at);
                self.trigger_times.insert(frame, trigger_unix_ns);
                if let Some(r) = &mut self.recording
                    && let Err(e) = r.writer.append(trigger_unix_ns, &raw)
                {
                    self.recording_failed(&e);
                }
            }
            ToProc::Spotter { env, raw, at } => self.spotter_message(*env, raw, at),
            ToProc::Command { command, at } => self.command(command, at),
        }
        Ok(())
    }

    fn spotter_message(&mut self, env: Envelope, raw: Vec<u8>, at: Duration) {
        let id = env.spotter_id;
        let known = self.spotters.get(&id).map(|s| s.epoch);
        if let Message::Hello(h) = &env.message {
            if known != Some(env.sender_epoch) {
                tracing::info!(spotter = id, name = %h.name, calibrated = h.calibrated, "spotter registered");
            }
            self.spotters.insert(
                id,
                SpotterInfo {
                    name: h.name.clone(),
                    epoch: env.sender_epoch,
                    calibrated: h.calibrated,
                    last_seen: at,
                    online: true,
                    hello: Some(raw.clone()),
                    camera_pose: None,
                },
            );
            self.assembler.register(id, h.calibrated);
            self.status_now = true;
            self.update_idle();
        } else if let Some(s) = self.spotters.get_mut(&id) {
            if s.epoch != env.sender_epoch {
                // A restarted spotter that has not said Hello yet: wait for it.
                tracing::debug!(spotter = id, "message from a new epoch before its Hello");
                return;
            }
            s.last_seen = at;
            if !s.online {
                s.online = true;
                tracing::info!(spotter = id, "spotter back online");
                self.assembler.register(id, s.calibrated);
                self.status_now = true;
            }
        }
        if let Message::Rays(r) = &env.message {
            match self.assembler.add(id, env.frame, &r.rays, at) {
                Added::Late | Added::Duplicate => self.late_or_lost += 1,
                Added::Accepted | Added::Unregistered => {}
            }
        }
        if let Message::Status(st) = &env.message {
            if let (Some(s), Some(reason)) = (self.spotters.get_mut(&id), &st.message) {
                tracing::debug!(spotter = id, name = %s.name, %reason, "spotter status");
            }
            if let Some(s) = self.spotters.get_mut(&id) {
                s.calibrated = st.calibrated;
                self.assembler.register(id, st.calibrated && s.online);
            }
            // Spotter status goes on to the mimic as it is.
            self.shared.send(&self.output, &raw);
        }
        if let Message::Image(_) = &env.message {
            self.shared.send(&self.output, &raw);
        }
        if let Message::CameraPose(_) = &env.message {
            if self.debug.2 {
                self.shared.send(&self.output, &raw);
            }
            if let Some(s) = self.spotters.get_mut(&id) {
                s.camera_pose = Some(raw.clone());
            }
        }
        if let Some(r) = &mut self.recording
            && matches!(env.message, Message::Rays(_) | Message::Hello(_))
            && let Err(e) = r.writer.append(unix_ns(), &raw)
        {
            self.recording_failed(&e);
        }
    }

    fn update_idle(&mut self) {
        if !self.assembler.all_calibrated()
            && self.processor.state() != mimikry_protocol::TrackingState::Idle
        {
            self.message = Some("waiting for every spotter to be calibrated".into());
        }
    }

    fn command(&mut self, command: Command, _at: Duration) {
        match &command.action {
            CommandAction::MatchModel => {
                self.processor.start_matching();
                self.message = Some(MATCH_PROMPT.into());
            }
            CommandAction::DebugData {
                rays,
                intersections,
                cameras,
            } => {
                self.debug = (*rays, *intersections, *cameras);
                // The cameras at once, not only with the spotters' next Status.
                if *cameras {
                    for s in self.spotters.values() {
                        if let Some(raw) = &s.camera_pose {
                            self.shared.send(&self.output, raw);
                        }
                    }
                }
            }
            CommandAction::StartRecording {
                what: RecordingKind::Rays,
            } => self.start_recording(command.command_id),
            CommandAction::StopRecording {
                what: RecordingKind::Rays,
            } => self.finish_recording(),
            CommandAction::Shutdown => {
                tracing::info!("shutdown requested");
                self.shared.shutdown.store(true, Ordering::SeqCst);
            }
            _ => {}
        }
        self.acked = Some(command.command_id);
    }

    fn start_recording(&mut self, command_id: u32) {
        if self.recording.is_some() {
            return;
        }
        let dir = &self.cfg.recording.directory;
        if let Err(e) = std::fs::create_dir_all(dir) {
            self.message = Some(format!("cannot create {}: {e}", dir.display()));
            return;
        }
        let path = next_recording_path(dir, unix_ns() / 1_000_000_000);
        let names: Vec<String> = self
            .spotters
            .iter()
            .map(|(id, s)| format!("{id} = {:?}", s.name))
            .collect();
        let metadata = format!(
            "producer = \"beholder {}\"\nfps = {}\n[spotters]\n{}\n",
            env!("CARGO_PKG_VERSION"),
            self.cfg.timing.trigger_rate_hz,
            names.join("\n")
        );
        match Writer::create(
            &path,
            &FileHeader {
                content: Content::Rays,
                metadata,
            },
        ) {
            Ok(mut writer) => {
                // The spotters' Hello messages first, so a replay knows them.
                let hellos = self.spotters.values().filter_map(|s| s.hello.as_ref());
                if let Err(e) = hellos
                    .map(|h| writer.append(unix_ns(), h))
                    .collect::<Result<Vec<()>, _>>()
                {
                    tracing::error!(error = %e, "cannot record");
                    self.message = Some(format!("cannot record: {e}"));
                    return;
                }
                tracing::info!(path = %path.display(), "recording rays");
                self.message = Some(format!("recording rays to {}", path.display()));
                self.recording = Some(Recording {
                    writer,
                    command_id,
                    started: Instant::now(),
                });
            }
            Err(e) => self.message = Some(format!("cannot record: {e}")),
        }
    }

    fn finish_recording(&mut self) {
        if let Some(mut r) = self.recording.take() {
            let path = r.writer.path().display().to_string();
            match r.writer.sync() {
                Ok(()) => {
                    tracing::info!(%path, records = r.writer.records(), bytes = r.writer.bytes(), command = r.command_id, "recording finished");
                }
                Err(e) => {
                    tracing::error!(%path, error = %e, "recording not safely on disk");
                    self.message = Some(format!("recording may be incomplete: {e}"));
                }
            }
        }
    }

    /// A write to the recording failed: it stops, and the status says so.
    fn recording_failed(&mut self, e: &mimikry_recording::RecordingError) {
        tracing::error!(error = %e, "recording failed; stopping it");
        self.message = Some(format!("recording stopped: {e}"));
        self.recording = None;
    }

    fn process(&mut self, frame: AssembledFrame) {
        let trigger_unix_ns = self
            .trigger_times
            .remove(&frame.frame)
            .unwrap_or_else(unix_ns);
        // Forget trigger times of frames that will never come.
        while self.trigger_times.len() > 1000 {
            self.trigger_times.pop_first();
        }
        let out = self.processor.process(frame.frame, &frame.rays);
        self.matching_message(&out);
        self.frames_done += 1;
        self.frames_since_status += 1;
        tracing::trace!(frame = frame.frame, state = ?out.state, rays = frame.rays.len(), "processed");
        if let Some(v) = &mut self.vmc {
            v.frame(&out, self.start.elapsed().as_secs_f64());
        }
        self.publish(
            0,
            out.frame,
            Message::Joints(Joints {
                trigger_unix_ns,
                state: out.state,
                joints: out.joints,
            }),
        );
        let (rays_on, intersections_on, _) = self.debug;
        if rays_on || intersections_on {
            self.publish(
                0,
                out.frame,
                Message::Debug(mimikry_replay::debug_message(
                    &out,
                    &frame,
                    rays_on,
                    intersections_on,
                )),
            );
        }
    }

    /// While the actor stands for matching, the status says what the
    /// matcher misses ("no pair of knees"); once matched, it is cleared.
    fn matching_message(&mut self, out: &FrameOutput) {
        let ours = |m: &Option<String>| {
            m.as_deref()
                .is_some_and(|m| m.starts_with(MATCHING_PREFIX) || m == MATCH_PROMPT)
        };
        // Another message (a recording under way, say) is not overwritten.
        let free = self.message.is_none() || ours(&self.message);
        if let Some(f) = out.match_failure {
            if free {
                self.message = Some(format!("{MATCHING_PREFIX}{}", f.explain()));
            }
        } else if out.state == mimikry_protocol::TrackingState::Tracking && ours(&self.message) {
            self.message = None;
        }
    }

    fn housekeeping(&mut self, now: Duration) {
        let timeout = Duration::from_secs_f64(self.cfg.timing.spotter_timeout_ms / 1000.0);
        // A spotter without a pose sends no rays, only its Status once a
        // second: give it three of those before calling it offline.
        let idle_timeout = timeout.max(Duration::from_secs(3));
        for (id, s) in &mut self.spotters {
            let limit = if s.calibrated { timeout } else { idle_timeout };
            if s.online && now.saturating_sub(s.last_seen) > limit {
                s.online = false;
                self.assembler.unregister(*id);
                self.status_now = true;
                tracing::warn!(spotter = id, name = %s.name, "spotter offline");
            }
        }
        let every = Duration::from_secs_f64(1.0 / self.cfg.timing.status_rate_hz);
        // A spotter that comes or goes is told at once, not with the next
        // regular Status.
        if std::mem::take(&mut self.status_now) || now.saturating_sub(self.last_status) >= every {
            let elapsed = now.saturating_sub(self.last_status).as_secs_f64().max(1e-3);
            let rate = self.frames_since_status as f64 / elapsed;
            self.last_status = now;
            self.frames_since_status = 0;
            self.send_status(rate as f32);
        }
    }

    fn send_status(&mut self, frame_rate_hz: f32) {
        let a = self.assembler.counters();
        let online = self.spotters.values().filter(|s| s.online).count() as u64;
        let mut counters = vec![
            Counter::new(CounterName::Frames, self.frames_done),
            Counter::new(
                CounterName::Triggers,
                self.shared.triggers.load(Ordering::Relaxed),
            ),
            Counter::new(
                CounterName::BadMessages,
                self.shared.bad_messages.load(Ordering::Relaxed),
            ),
            Counter::new(
                CounterName::DroppedMessages,
                self.shared.dropped_to_proc.load(Ordering::Relaxed),
            ),
            Counter::new(CounterName::LateRays, a.late_rays),
            Counter::new(CounterName::UnregisteredRays, a.unregistered_rays),
            Counter::new(CounterName::PartialFrames, a.partial_frames),
            Counter::new(CounterName::CompleteFrames, a.complete_frames),
            Counter::new(
                CounterName::VmcPackets,
                self.vmc.as_ref().map_or(0, |v| v.sent),
            ),
            Counter::new(
                CounterName::VmcSendErrors,
                self.vmc.as_ref().map_or(0, |v| v.errors),
            ),
            Counter::new(CounterName::LateOrDuplicateMessages, self.late_or_lost),
            Counter::new(
                CounterName::CommandsForwarded,
                self.shared.commands_forwarded.load(Ordering::Relaxed),
            ),
            Counter::new(
                CounterName::SendDropped,
                self.shared.send_dropped.load(Ordering::Relaxed),
            ),
            Counter::new(CounterName::SpottersOnline, online),
            Counter::new(CounterName::SpottersKnown, self.spotters.len() as u64),
        ];
        for (id, s) in &self.spotters {
            counters.push(Counter::new(
                CounterName::SpotterOnline(*id),
                u64::from(s.online),
            ));
        }
        if let Some(r) = &self.recording {
            counters.push(Counter::new(CounterName::RecordingBytes, r.writer.bytes()));
            counters.push(Counter::new(
                CounterName::RecordingMs,
                r.started.elapsed().as_millis() as u64,
            ));
        }
        let state = format!("{:?}", self.processor.state());
        self.publish(
            0,
            0,
            Message::Status(Status {
                daemon: DaemonKind::Beholder,
                state,
                frame_rate_hz,
                calibrated: self.assembler.all_calibrated(),
                reprojection_rms_px: None,
                blobs_per_frame: 0.0,
                acked_command_id: self.acked,
                message: self.message.clone(),
                counters,
            }),
        );
    }
}

/// `rays-UNIX_SECONDS.mrec` in `dir`, with a suffix if that exists.
fn next_recording_path(dir: &Path, unix_s: u64) -> PathBuf {
    let mut path = dir.join(format!("rays-{unix_s}.mrec"));
    let mut n = 1;
    while path.exists() {
        path = dir.join(format!("rays-{unix_s}-{n}.mrec"));
        n += 1;
    }
    path
}

/// Subscription prefixes of a spotter (moved to the protocol crate, which
/// the spotter shares).
pub use mimikry_protocol::spotter_subscriptions;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recording_names_do_not_collide() {
        let dir = tempfile::tempdir().unwrap();
        let a = next_recording_path(dir.path(), 7);
        std::fs::write(&a, b"x").unwrap();
        let b = next_recording_path(dir.path(), 7);
        assert_ne!(a, b);
    }
}
