//! `rpicam:` (camera 0) or `rpicam:N`: a Raspberry Pi camera through
//! libcamera, by way of the `rpicam-vid` tool Raspberry Pi OS ships
//! (Bookworm and Trixie; `rpicam-apps` or `rpicam-apps-lite`).
//!
//! Why the tool and not the `libcamera` crate: the crate binds the system's
//! libcamera C++ ABI, which changes between the releases Raspberry Pi OS
//! ships (0.1 in early Bookworm, 0.3 to 0.5 since), so one binary would not
//! run on both; `rpicam-vid`'s options and its raw output (I420 frames on
//! stdout, each followed by its metadata as text, [`stream`]) have stayed
//! the same since its `libcamera-vid` days, and it applies the Pi's tuning
//! files for each sensor (IMX219, IMX708, IMX296) itself.
//!
//! The source runs the tool with a fixed exposure, analogue gain, frame rate
//! and sensor mode, auto white balance and denoise off, and reads its stream
//! on a thread of its own (`spotter-rpicam`). A capture takes the newest
//! frame it has not taken yet, waiting a quarter of a frame period for one
//! due any moment, else the last frame again (counted: the trigger wants
//! what the camera saw last, not a frame a period later). No new frame for
//! two frame periods and 100 ms is a stall. A stall or the tool exiting (an
//! unplugged cable, a crash) is a capture error that names it; the tool is
//! then stopped and started again, at once the first time and with a
//! growing pause (up to 5 s) while it keeps failing, so a camera plugged in
//! again comes back by itself.

mod settings;
pub mod stream;

pub use settings::RpicamSettings;

use std::collections::VecDeque;
use std::io::{BufRead, BufReader};
use std::os::unix::process::CommandExt;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use stream::{FrameMetadata, FrameReader, Yuv420Layout, detect_stride, frames_missing_between};

use super::freshness::{self, Backoff, Freshness};
use super::{CaptureRequest, FrameSource, FrameTime, GreyView, SourceError};

/// The newest frame the reader thread has, and what it counted.
#[derive(Debug, Default)]
struct Latest {
    /// Frames read in this run.
    seq: u64,
    luma: Vec<u8>,
    time: Option<FrameTime>,
    /// Why the stream ended, when it did.
    ended: Option<String>,
    /// The stride found or set.
    stride: Option<usize>,
    /// Frames the camera made that the stream lacks.
    missed: u64,
    /// Frames read but never captured (replaced by a newer one).
    replaced: u64,
    taken: u64,
}

#[derive(Debug, Default)]
struct Shared {
    latest: Mutex<Latest>,
    ready: Condvar,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, Latest> {
        // A poisoned lock only means the reader panicked mid-update; the
        // counters are still worth reading.
        self.latest.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// One run of the tool.
#[derive(Debug)]
struct Run {
    child: Child,
    shared: Arc<Shared>,
    stderr: Arc<Mutex<VecDeque<String>>>,
    stderr_reader: Option<std::thread::JoinHandle<()>>,
    started: Instant,
    /// Killed and reaped: its pid may belong to another process now.
    killed: bool,
}

impl Run {
    fn stderr_tail(&self) -> String {
        let lines = self.stderr.lock().unwrap_or_else(|e| e.into_inner());
        lines.iter().cloned().collect::<Vec<_>>().join(" | ")
    }

    /// Kills the tool and whatever it started (its process group). The
    /// reader thread ends on its own when the pipe closes.
    fn kill(&mut self) {
        if std::mem::replace(&mut self.killed, true) {
            return;
        }
        if let Ok(pid) = i32::try_from(self.child.id()) {
            let _ = nix::sys::signal::killpg(
                nix::unistd::Pid::from_raw(pid),
                nix::sys::signal::Signal::SIGKILL,
            );
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    fn stop(mut self) -> (String, u64, u64) {
        self.kill();
        // The tool's last words (why it exited) are read once its pipe
        // closes; wait a little for them.
        if let Some(r) = self.stderr_reader.take() {
            let until = Instant::now() + Duration::from_millis(300);
            while !r.is_finished() && Instant::now() < until {
                std::thread::sleep(Duration::from_millis(5));
            }
        }
        let l = self.shared.lock();
        (self.stderr_tail(), l.missed, l.replaced)
    }
}

impl Drop for Run {
    fn drop(&mut self) {
        self.kill();
    }
}

/// A Raspberry Pi camera run by rpicam-vid.
#[derive(Debug)]
pub struct RpicamSource {
    camera: u32,
    settings: RpicamSettings,
    run: Option<Run>,
    /// No frame since the tool last (re)started: the pause before the next
    /// start grows.
    backoff: Backoff,
    frame: Vec<u8>,
    time: Option<FrameTime>,
    missed_before: u64,
    replaced_before: u64,
    restarts: u64,
    /// When the last new frame was taken (this run).
    freshness: Freshness,
    /// Captures that got the last frame again.
    repeated: u64,
}

/// Nanoseconds of `CLOCK_BOOTTIME` (libcamera's sensor timestamps) and of
/// the Unix epoch, read together.
fn boottime_and_unix_ns() -> Option<(u64, u64)> {
    let boot = nix::time::clock_gettime(nix::time::ClockId::CLOCK_BOOTTIME).ok()?;
    let unix = mimikry_daemon::unix_ns();
    let boot_ns =
        u64::try_from(boot.tv_sec()).ok()? * 1_000_000_000 + u64::try_from(boot.tv_nsec()).ok()?;
    Some((boot_ns, unix))
}

fn frame_time(m: &FrameMetadata) -> FrameTime {
    let sensor_unix_ns = m.sensor_timestamp_ns.and_then(|ts| {
        let (boot, unix) = boottime_and_unix_ns()?;
        Some((unix as i128 - boot as i128 + ts as i128).max(0) as u64)
    });
    FrameTime {
        sensor_unix_ns,
        exposure_us: m.exposure_us,
        analogue_gain: m.analogue_gain,
        frame_duration_us: m.frame_duration_us,
        readout_us: None,
        sequence: None,
    }
}

/// The reader thread: frames from `stdout` into `shared` until the stream
/// ends or breaks.
fn read_frames(
    stdout: std::process::ChildStdout,
    width: usize,
    height: usize,
    stride: usize,
    shared: &Shared,
) {
    let mut input = BufReader::with_capacity(1 << 16, stdout);
    let mut pending = Vec::new();
    let stride = if stride == 0 {
        match detect_stride(&mut input, width, height, &mut pending) {
            Ok(Some(s)) => s,
            Ok(None) => {
                shared.lock().ended = Some("the stream ended before the first frame".into());
                shared.ready.notify_all();
                return;
            }
            Err(e) => {
                shared.lock().ended = Some(e.to_string());
                shared.ready.notify_all();
                return;
            }
        }
    } else {
        stride
    };
    shared.lock().stride = Some(stride);
    let mut reader = FrameReader::new(
        input,
        Yuv420Layout {
            width,
            height,
            stride,
        },
        pending,
    );
    let mut luma = Vec::new();
    let mut previous: Option<FrameMetadata> = None;
    loop {
        let why = match reader.next_frame(&mut luma) {
            Ok(Some(m)) => {
                let missing = previous
                    .as_ref()
                    .map_or(0, |p| frames_missing_between(p, &m));
                let time = frame_time(&m);
                previous = Some(m);
                let mut l = shared.lock();
                if l.seq > l.taken {
                    l.replaced += 1;
                }
                l.seq += 1;
                l.missed += missing;
                std::mem::swap(&mut l.luma, &mut luma);
                l.time = Some(FrameTime {
                    sequence: Some(l.seq + l.missed),
                    ..time
                });
                drop(l);
                shared.ready.notify_all();
                tracing::trace!(missing, "rpicam frame");
                continue;
            }
            Ok(None) => "the stream ended".to_string(),
            Err(e) => e.to_string(),
        };
        shared.lock().ended = Some(why);
        shared.ready.notify_all();
        return;
    }
}

impl RpicamSource {
    /// Starts the tool for camera `camera` and waits for its first frame
    /// (up to `start_timeout_s`).
    pub fn open(camera: u32, settings: &RpicamSettings) -> Result<RpicamSource, SourceError> {
        if settings.program.is_empty() {
            return Err(SourceError::Device {
                device: format!("rpicam:{camera}"),
                reason: "rpicam.program is empty".into(),
            });
        }
        let mut source = RpicamSource {
            camera,
            settings: settings.clone(),
            run: None,
            backoff: Backoff::default(),
            frame: Vec::new(),
            time: None,
            missed_before: 0,
            replaced_before: 0,
            restarts: 0,
            freshness: Freshness::default(),
            repeated: 0,
        };
        source.start()?;
        let deadline = Duration::from_secs_f64(settings.start_timeout_s.max(0.1));
        if let Err(e) = source.wait_frame(deadline) {
            let why = e.unwrap_or_else(|| {
                format!("no frame within {} s of starting", settings.start_timeout_s)
            });
            return Err(source.fail(why, true));
        }
        Ok(source)
    }

    fn device(&self) -> String {
        format!("rpicam:{}", self.camera)
    }

    fn err(&self, reason: String) -> SourceError {
        SourceError::Device {
            device: self.device(),
            reason,
        }
    }

    fn start(&mut self) -> Result<(), SourceError> {
        let program = &self.settings.program;
        let mut child = Command::new(&program[0])
            .args(&program[1..])
            // Its own process group, so a stop reaches a stand-in's children.
            .process_group(0)
            .args(self.settings.args(self.camera))
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| {
                self.err(format!(
                    "cannot start {:?}: {e} (on Raspberry Pi OS: sudo apt install rpicam-apps-lite)",
                    program[0]
                ))
            })?;
        let shared = Arc::new(Shared::default());
        let stderr = Arc::new(Mutex::new(VecDeque::new()));
        let (Some(stdout), Some(err_pipe)) = (child.stdout.take(), child.stderr.take()) else {
            let _ = child.kill();
            return Err(self.err("the tool's pipes are missing".into()));
        };
        let (w, h, s) = (
            self.settings.width as usize,
            self.settings.height as usize,
            self.settings.stride as usize,
        );
        let thread_shared = Arc::clone(&shared);
        std::thread::Builder::new()
            .name("spotter-rpicam".into())
            .spawn(move || read_frames(stdout, w, h, s, &thread_shared))
            .map_err(|e| self.err(format!("cannot start the reader thread: {e}")))?;
        let tail = Arc::clone(&stderr);
        let stderr_reader = std::thread::Builder::new()
            .name("spotter-rpicam-log".into())
            .spawn(move || {
                for line in BufReader::new(err_pipe).lines() {
                    let Ok(line) = line else { break };
                    tracing::debug!(target: "rpicam", "{line}");
                    let mut t = tail.lock().unwrap_or_else(|e| e.into_inner());
                    if t.len() == 4 {
                        t.pop_front();
                    }
                    t.push_back(line);
                }
            })
            .map_err(|e| self.err(format!("cannot start the log thread: {e}")))?;
        tracing::info!(command = %self.settings.command_line(self.camera), "camera started");
        self.freshness.restarted();
        self.run = Some(Run {
            child,
            shared,
            stderr,
            stderr_reader: Some(stderr_reader),
            started: Instant::now(),
            killed: false,
        });
        Ok(())
    }

    /// Waits up to `timeout` for a frame not taken yet and takes it.
    /// `Err(Some(why))`: the stream ended; `Err(None)`: no new frame yet.
    fn wait_frame(&mut self, timeout: Duration) -> Result<(), Option<String>> {
        let Some(run) = &self.run else {
            return Err(Some("not running".into()));
        };
        let deadline = Instant::now() + timeout;
        let mut l = run.shared.lock();
        loop {
            if l.seq > l.taken {
                l.taken = l.seq;
                std::mem::swap(&mut self.frame, &mut l.luma);
                self.time = l.time.clone().map(|t| FrameTime {
                    readout_us: Some(self.settings.readout_us),
                    ..t
                });
                self.backoff.succeeded();
                self.freshness.new_frame();
                return Ok(());
            }
            if let Some(why) = &l.ended {
                return Err(Some(why.clone()));
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(None);
            }
            l = run
                .shared
                .ready
                .wait_timeout(l, deadline - now)
                .map(|(g, _)| g)
                .unwrap_or_else(|e| e.into_inner().0);
        }
    }

    /// Stops the tool after `why` and schedules its restart.
    fn fail(&mut self, why: String, opening: bool) -> SourceError {
        let tail = match self.run.take() {
            Some(run) => {
                let (tail, missed, replaced) = run.stop();
                self.missed_before += missed;
                self.replaced_before += replaced;
                tail
            }
            None => String::new(),
        };
        let pause = self.backoff.failed();
        let said = if tail.is_empty() {
            String::new()
        } else {
            format!("; {} said: {tail}", self.settings.program[0])
        };
        let then = if opening {
            String::new()
        } else {
            format!("; restarting in {:.2} s", pause.as_secs_f64())
        };
        self.err(format!("{why}{said}{then}"))
    }

    /// The row stride the stream has, once known.
    pub fn stride(&self) -> Option<usize> {
        self.run.as_ref().and_then(|r| r.shared.lock().stride)
    }

    /// Times the tool was started again after a stall or an exit.
    pub fn restarts(&self) -> u64 {
        self.restarts
    }
}

impl FrameSource for RpicamSource {
    fn describe(&self) -> String {
        format!(
            "rpicam:{} {}x{} at {} fps ({})",
            self.camera,
            self.settings.width,
            self.settings.height,
            self.settings.framerate_hz,
            self.settings.program[0]
        )
    }

    fn size(&self) -> (u32, u32) {
        (self.settings.width, self.settings.height)
    }

    fn capture(&mut self, _request: &CaptureRequest) -> Result<GreyView<'_>, SourceError> {
        if self.run.is_none() {
            if let Some(left) = self.backoff.wait_left() {
                return Err(self.err(format!(
                    "camera stopped; restarting in {:.2} s",
                    left.as_secs_f64()
                )));
            }
            self.restarts += 1;
            if let Err(e) = self.start() {
                self.backoff.failed();
                return Err(e);
            }
        }
        let starting = self.run.as_ref().is_some_and(|r| {
            r.shared.lock().seq == 0
                && r.started.elapsed().as_secs_f64() < self.settings.start_timeout_s
        });
        let rate_hz = self.settings.framerate_hz;
        match self.wait_frame(freshness::short_wait(rate_hz)) {
            Ok(()) => {}
            Err(None) if starting => return Err(self.err("camera starting".into())),
            Err(None) => match self.freshness.no_new_frame(rate_hz) {
                Ok(()) => self.repeated += 1,
                Err(why) => return Err(self.fail(why, false)),
            },
            Err(Some(why)) => return Err(self.fail(why, false)),
        }
        Ok(GreyView {
            width: self.settings.width,
            height: self.settings.height,
            data: &self.frame,
        })
    }

    fn frame_time(&self) -> Option<FrameTime> {
        self.time.clone()
    }

    fn camera_counters(&self) -> super::CameraCounters {
        let (missed, replaced) = self.run.as_ref().map_or((0, 0), |r| {
            let l = r.shared.lock();
            (l.missed, l.replaced)
        });
        super::CameraCounters {
            missed_frames: self.missed_before + missed,
            replaced_frames: self.replaced_before + replaced,
            repeated_frames: self.repeated,
            restarts: self.restarts,
        }
    }
}
