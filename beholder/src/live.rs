//! `beholder run`: the shell around the pure [`Core`]. Two named threads
//! joined by a bounded channel, as in the thesis:
//!
//! - `beholder-net` ([`net`]) owns the spotter and control sockets: it
//!   sends the frame trigger at the configured rate, receives rays, Hello
//!   and Status from the spotters and commands from the mimic, forwards
//!   spotter commands, and hands everything else on.
//! - `beholder-core` feeds the core with messages and the time and carries
//!   out its effects: publishing on the output socket, writing the ray
//!   recording ([`recorder`]), streaming VMC ([`vmc`]), stopping.
//!
//! Bad messages on any socket are counted, logged at most once a second and
//! dropped; a send a socket refuses is counted.

mod net;
mod recorder;
mod skeleton_file;
mod vmc;

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, sync_channel};
use std::thread;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use mimikry_protocol::{BadMessageLog, Command, DecodeLimits, Envelope, encode};
use mimikry_recording::ReadOptions;
use mimikry_replay::RecordingFrames;

use crate::config::BeholderConfig;
use crate::core::{Core, Effect, Notice, ShellCounters};
use crate::unix_ns;
use recorder::Recorder;
use vmc::Vmc;

/// The longest the core's thread sleeps with nothing to do, so it sees a
/// stop (Ctrl-C, `--seconds`) soon.
const MAX_SLEEP: Duration = Duration::from_millis(20);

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

/// What the net thread hands to the core's thread.
#[derive(Debug)]
enum ToCore {
    /// A trigger went out for `frame` at monotonic time `at`.
    TriggerSent {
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
        /// The wall clock when it was received (the clock offsets need
        /// it before it waits in the channel).
        received_unix_ns: u64,
    },
    /// A command for the beholder itself.
    Command { command: Command, at: Duration },
}

/// Counters and flags shared between the threads.
#[derive(Debug, Default)]
struct Shared {
    bad_messages: AtomicU64,
    dropped_to_core: AtomicU64,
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
    // The core's thread owns the output socket; bind everything here so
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
    let vmc = Vmc::open(&cfg.streaming.vmc_target)?;
    tracing::info!(
        spotters = %cfg.network.spotters_bind,
        commands = %cfg.network.commands_bind,
        control = %cfg.network.control_bind,
        output = %cfg.network.output_bind,
        epoch,
        "beholder listening"
    );
    let shared = Arc::new(Shared::default());
    let (to_core, from_net) = sync_channel::<ToCore>(4096);
    // The core's own commands to the spotters (an accepted wand
    // calibration's poses), sent by the net thread, which owns the socket.
    let (to_net, from_core) = sync_channel::<Vec<u8>>(256);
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
        let mut net = net::Net {
            trigger_rate_hz: cfg.timing.trigger_rate_hz,
            spotters,
            commands,
            control,
            to_core,
            from_core,
            shared: shared.clone(),
            epoch,
            start,
            bad_log: BadMessageLog::new(Duration::from_secs(1)),
            limits: DecodeLimits {
                max_payload_bytes: cfg.network.max_payload_bytes,
            },
        };
        let stop = stop.clone();
        let live = replay.is_none();
        thread::Builder::new()
            .name("beholder-net".into())
            .spawn(move || net.run(&stop, deadline_at, live))?
    };
    let core = {
        let stop = stop.clone();
        thread::Builder::new()
            .name("beholder-core".into())
            .spawn(move || {
                let mut core = Core::new(cfg.clone(), epoch, options.match_on_start);
                // Live, the skeleton learned before a restart is kept.
                let skeleton_file = (options.replay.is_none()
                    && !cfg.skeleton.file.as_os_str().is_empty())
                .then(|| cfg.skeleton.file.clone());
                if let Some(path) = &skeleton_file {
                    match skeleton_file::load(path) {
                        Ok(Some(skeleton)) => {
                            tracing::info!(path = %path.display(), "resuming with the saved skeleton");
                            core.resume_with_skeleton(skeleton, Duration::ZERO);
                        }
                        Ok(None) => {}
                        Err(text) => {
                            tracing::error!(%text, "the saved skeleton is not used");
                            core.set_notice(Notice::Skeleton(format!(
                                "the saved skeleton is not used: {text}"
                            )));
                        }
                    }
                }
                let mut shell = CoreShell {
                    core,
                    skeleton_file,
                    recordings: cfg.recording.directory.clone(),
                    output,
                    to_net,
                    wand: cfg.wand.clone(),
                    shared,
                    start,
                    recorder: None,
                    vmc,
                    effects: Vec::new(),
                };
                match (replay, options.replay) {
                    (Some(frames), Some(path)) => shell.run_replay(
                        frames,
                        &path,
                        options.replay_loop,
                        &from_net,
                        &stop,
                        deadline_at,
                    ),
                    _ => shell.run_live(&from_net, &stop, deadline_at),
                }
            })?
    };
    let core_result = core
        .join()
        .map_err(|_| anyhow::anyhow!("the core's thread panicked"))?;
    stop.store(true, Ordering::SeqCst);
    let net_result = net
        .join()
        .map_err(|_| anyhow::anyhow!("the network thread panicked"))?;
    core_result.and(net_result)
}

/// The `beholder-core` thread: the core and what carries out its effects.
struct CoreShell {
    core: Core,
    /// Where a learned skeleton is saved (live only).
    skeleton_file: Option<PathBuf>,
    recordings: PathBuf,
    output: zmq::Socket,
    /// Commands for the spotters, to the net thread.
    to_net: SyncSender<Vec<u8>>,
    /// Where the live wand calibration reads intrinsics and writes poses.
    wand: crate::config::WandConfig,
    shared: Arc<Shared>,
    start: Instant,
    recorder: Option<Recorder>,
    vmc: Option<Vmc>,
    /// The core's effects, carried out after each call.
    effects: Vec<Effect>,
}

impl CoreShell {
    fn run_live(
        &mut self,
        rx: &Receiver<ToCore>,
        stop: &AtomicBool,
        deadline_at: Option<Instant>,
    ) -> Result<()> {
        loop {
            if self.shared.should_stop(stop, deadline_at) {
                break;
            }
            // Asleep until a message comes or the core needs the time;
            // awake at least every MAX_SLEEP to see a stop.
            let sleep = self
                .core
                .poll_timeout()
                .saturating_sub(self.start.elapsed())
                .min(MAX_SLEEP);
            match rx.recv_timeout(sleep) {
                Ok(msg) => {
                    self.handle(msg);
                    // Take whatever else is queued before processing.
                    while let Ok(msg) = rx.try_recv() {
                        self.handle(msg);
                    }
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => break,
            }
            let counters = self.counters();
            self.core.poll(
                self.start.elapsed(),
                unix_ns(),
                &counters,
                &mut self.effects,
            );
            self.carry_out();
        }
        self.finish_recording();
        Ok(())
    }

    fn run_replay(
        &mut self,
        mut frames: RecordingFrames,
        path: &std::path::Path,
        looping: bool,
        rx: &Receiver<ToCore>,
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
                self.handle(msg);
            }
            let Some(rf) = frames.next_frame()? else {
                if looping {
                    frames = RecordingFrames::open(path, ReadOptions::default())
                        .with_context(|| format!("opening {} again", path.display()))?;
                    origin = None;
                    self.core.restart_matching();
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
                    self.handle(msg);
                }
            }
            let counters = self.counters();
            self.core.replay_frame(
                rf.frame,
                self.start.elapsed(),
                unix_ns(),
                &counters,
                &mut self.effects,
            );
            self.carry_out();
        }
        Ok(())
    }

    fn handle(&mut self, msg: ToCore) {
        match msg {
            ToCore::TriggerSent {
                frame,
                at,
                trigger_unix_ns,
                raw,
            } => self
                .core
                .trigger_sent(frame, at, trigger_unix_ns, raw, &mut self.effects),
            ToCore::Spotter {
                env,
                raw,
                at,
                received_unix_ns,
            } => self
                .core
                .spotter_message(*env, raw, at, received_unix_ns, &mut self.effects),
            ToCore::Command { command, at } => {
                self.core.command(command, at, unix_ns(), &mut self.effects);
            }
        }
        self.carry_out();
    }

    /// The counters the core's Status reports from the shell.
    fn counters(&self) -> ShellCounters {
        let s = &self.shared;
        ShellCounters {
            triggers: s.triggers.load(Ordering::Relaxed),
            bad_messages: s.bad_messages.load(Ordering::Relaxed),
            dropped_to_core: s.dropped_to_core.load(Ordering::Relaxed),
            commands_forwarded: s.commands_forwarded.load(Ordering::Relaxed),
            send_dropped: s.send_dropped.load(Ordering::Relaxed),
            vmc_packets: self.vmc.as_ref().map_or(0, |v| v.sent),
            vmc_send_errors: self.vmc.as_ref().map_or(0, |v| v.errors),
            recording_bytes: self.recorder.as_ref().map_or(0, Recorder::bytes),
        }
    }

    /// Carries out the core's effects in order.
    fn carry_out(&mut self) {
        let effects = std::mem::take(&mut self.effects);
        for effect in effects {
            match effect {
                Effect::Publish(env) => match encode(&env) {
                    // PUB never blocks: a slow subscriber loses messages past its HWM.
                    Ok(bytes) => self.shared.send(&self.output, &bytes),
                    Err(e) => tracing::error!(error = %e, "cannot encode an output message"),
                },
                Effect::PassOn(bytes) => self.shared.send(&self.output, &bytes),
                Effect::Record { unix_ns, bytes } => {
                    if let Some(r) = &mut self.recorder
                        && let Err(e) = r.append(unix_ns, &bytes)
                    {
                        tracing::error!(error = %e, path = %r.path().display(), "recording failed; stopping it");
                        self.recorder = None;
                        self.core
                            .recording_failed(format!("recording stopped: {e}"));
                    }
                }
                Effect::StartRecording {
                    command_id,
                    metadata,
                    known,
                } => {
                    match Recorder::start(&self.recordings, unix_ns(), command_id, metadata, &known)
                    {
                        Ok(r) => {
                            self.core.recording_started(&r.path().display().to_string());
                            self.recorder = Some(r);
                        }
                        Err(text) => {
                            tracing::error!(%text, "cannot record");
                            self.core.recording_failed(text);
                        }
                    }
                }
                Effect::StopRecording => self.finish_recording(),
                Effect::Stream { output, time_s } => {
                    if let Some(v) = &mut self.vmc {
                        v.frame(&output, time_s);
                    }
                }
                Effect::SaveSkeleton(skeleton) => {
                    if let Some(path) = &self.skeleton_file {
                        match skeleton_file::save(path, &skeleton) {
                            Ok(()) => tracing::info!(path = %path.display(), "skeleton saved"),
                            Err(text) => {
                                tracing::error!(%text, "skeleton not saved");
                                self.core.set_notice(Notice::Skeleton(text));
                            }
                        }
                    }
                }
                Effect::Shutdown => self.shared.shutdown.store(true, Ordering::SeqCst),
                Effect::ToSpotters(env) => match encode(&env) {
                    Ok(bytes) => {
                        if self.to_net.try_send(bytes).is_err() {
                            self.shared.send_dropped.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                    Err(e) => tracing::error!(error = %e, "cannot encode a command"),
                },
                Effect::SolveWand(job) => {
                    // On this thread: a wand calibration stops tracking
                    // anyway (6 cameras x 3 600 samples: 0.04 s release).
                    let result = self.solve_wand(&job).map_err(|e| format!("{e:#}"));
                    self.core.wand_solved(
                        result,
                        self.start.elapsed(),
                        unix_ns(),
                        &mut self.effects,
                    );
                }
                Effect::SaveWand(solution) => {
                    let out = &self.wand.out_dir;
                    let result = crate::calibrate_wand::write_solution(out, &solution)
                        .map(|_| out.display().to_string())
                        .map_err(|e| format!("{e:#}"));
                    self.core.wand_saved(
                        result,
                        self.start.elapsed(),
                        unix_ns(),
                        &mut self.effects,
                    );
                }
            }
        }
    }

    /// Solves a live wand calibration's frames with the `[wand]` files.
    fn solve_wand(&self, job: &crate::core::WandJob) -> Result<crate::core::WandSolution> {
        let wand = self.wand.wand().context("[wand] markers_mm")?;
        crate::calibrate_wand::solve_frames(
            &job.names,
            &job.frames,
            &self.wand.intrinsics_dir,
            &self.wand.out_dir,
            &wand,
            self.wand.refine_lens,
            &self.wand.l_frame(),
        )
    }

    fn finish_recording(&mut self) {
        if let Some(r) = self.recorder.take()
            && let Err(text) = r.finish()
        {
            self.core.set_notice(Notice::Recording(text));
        }
    }
}

/// Subscription prefixes of a spotter (moved to the protocol crate, which
/// the spotter shares).
pub use mimikry_protocol::spotter_subscriptions;
