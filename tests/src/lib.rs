//! Helpers for the system tests: the workspace's binaries, built by the
//! same `cargo test --workspace` run.

#![forbid(unsafe_code)]

use std::path::PathBuf;

/// The path of workspace binary `name` (`mimikry-sim`, `beholder`, ...),
/// next to this test executable's `deps` directory.
pub fn binary(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("the test executable has a path");
    let dir = exe
        .parent()
        .and_then(|deps| deps.parent())
        .expect("target/<profile>/deps");
    let path = dir.join(name);
    assert!(
        path.exists(),
        "{} is not built: run `cargo test --workspace` (it builds every binary of the workspace)",
        path.display()
    );
    path
}

/// Which build the studio's processes come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Binaries {
    /// The profile of this test run (`target/debug` under `cargo test`).
    #[default]
    Test,
    /// The release build users run (`target/release`), for the tests that
    /// measure timing: built by [`release_binary`] once.
    Release,
}

impl Binaries {
    /// The path of workspace binary `name` in this build.
    pub fn path(self, name: &str) -> PathBuf {
        match self {
            Binaries::Test => binary(name),
            Binaries::Release => release_binary(name),
        }
    }
}

/// The path of workspace binary `name` built in release mode. The first
/// call runs the README demo's own build (`cargo build --release -p
/// beholder -p spotter -p mimikry-demo`, about 4 minutes from clean on two
/// cores; nothing to do when the demo's test ran first); panics with
/// cargo's output when that build fails. `MIMIKRY_RELEASE_BINARIES=DIR`
/// takes the binaries in `DIR` instead, unbuilt (another commit's, to
/// compare).
pub fn release_binary(name: &str) -> PathBuf {
    static BUILT: std::sync::OnceLock<Result<PathBuf, String>> = std::sync::OnceLock::new();
    let dir = BUILT.get_or_init(|| {
        if let Some(dir) = std::env::var_os("MIMIKRY_RELEASE_BINARIES") {
            return Ok(PathBuf::from(dir));
        }
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .parent()
            .expect("the workspace root")
            .to_path_buf();
        let out = std::process::Command::new(env!("CARGO"))
            .current_dir(&root)
            .args(["build", "--release", "--locked"])
            .args(["-p", "beholder", "-p", "spotter", "-p", "mimikry-demo"])
            .output()
            .map_err(|e| format!("cargo does not run: {e}"))?;
        if !out.status.success() {
            return Err(format!(
                "the release build failed: {}",
                String::from_utf8_lossy(&out.stderr)
            ));
        }
        let target = std::env::var_os("CARGO_TARGET_DIR")
            .map(PathBuf::from)
            .unwrap_or_else(|| root.join("target"));
        Ok(target.join("release"))
    });
    let path = match dir {
        Ok(dir) => dir.join(name),
        Err(why) => panic!("{name} in release mode: {why}"),
    };
    assert!(path.exists(), "{} is not built", path.display());
    path
}

/// A child process killed and reaped when dropped (also when a test fails),
/// unless taken back with [`KillOnDrop::take`].
#[derive(Debug)]
pub struct KillOnDrop(Option<std::process::Child>);

impl KillOnDrop {
    /// Guards `child`.
    pub fn new(child: std::process::Child) -> KillOnDrop {
        KillOnDrop(Some(child))
    }

    /// The guarded child.
    pub fn child(&mut self) -> &mut std::process::Child {
        self.0.as_mut().expect("a child not taken yet")
    }

    /// Takes the child back (it is no longer killed on drop).
    pub fn take(&mut self) -> std::process::Child {
        self.0.take().expect("a child not taken yet")
    }
}

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        if let Some(c) = &mut self.0 {
            c.kill().ok();
            c.wait().ok();
        }
    }
}

/// The Python with the independent checkers: `MIMIKRY_PYTHON` (set by
/// `.ci/run` and `.ci/test`), else `python3`.
pub fn python() -> String {
    std::env::var("MIMIKRY_PYTHON").unwrap_or_else(|_| "python3".into())
}

/// Runs the checker `tests/python/<script>` with `args`; panics naming the
/// script when Python cannot run. Returns its output.
pub fn run_checker<I, S>(script: &str, args: I) -> std::process::Output
where
    I: IntoIterator<Item = S>,
    S: AsRef<std::ffi::OsStr>,
{
    std::process::Command::new(python())
        .arg(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("python")
                .join(script),
        )
        .args(args)
        .output()
        .unwrap_or_else(|e| {
            panic!("{script}: Python does not run ({e}); set MIMIKRY_PYTHON or run .ci/run")
        })
}

/// Runs `command` to its end and returns its output; panics with the
/// command line, its exit status and its stderr when it fails or cannot run.
pub fn run_ok(command: &mut std::process::Command) -> std::process::Output {
    let line = format!("{command:?}");
    let out = command
        .output()
        .unwrap_or_else(|e| panic!("{line}: cannot run: {e}"));
    assert!(
        out.status.success(),
        "{line}: {}: {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// A child started in a process group of its own, the whole group killed
/// and the child reaped when dropped: for `xvfb-run`, whose X server and
/// program would outlive a kill of the script alone.
#[derive(Debug)]
pub struct GroupKillOnDrop(std::process::Child);

impl GroupKillOnDrop {
    /// Spawns `command` as the leader of a new process group.
    pub fn spawn(command: &mut std::process::Command) -> std::io::Result<GroupKillOnDrop> {
        use std::os::unix::process::CommandExt;
        command.process_group(0).spawn().map(GroupKillOnDrop)
    }

    /// Waits up to `timeout` for the child to exit; `None` if it is still running.
    pub fn wait_for(
        &mut self,
        timeout: std::time::Duration,
    ) -> std::io::Result<Option<std::process::ExitStatus>> {
        let until = std::time::Instant::now() + timeout;
        loop {
            if let Some(s) = self.0.try_wait()? {
                return Ok(Some(s));
            }
            if std::time::Instant::now() > until {
                return Ok(None);
            }
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
    }
}

impl Drop for GroupKillOnDrop {
    fn drop(&mut self) {
        // The group's id is the leader's pid.
        std::process::Command::new("kill")
            .args(["-KILL", "--", &format!("-{}", self.0.id())])
            .stderr(std::process::Stdio::null())
            .status()
            .ok();
        self.0.wait().ok();
    }
}

/// Tests of one file that must not run beside each other (they measure
/// timing): `static SERIAL: Serial = Serial::new();`, then
/// `let _one = SERIAL.lock();` in each. A test that failed while holding
/// it does not fail the ones after it.
#[derive(Debug)]
pub struct Serial(std::sync::Mutex<()>);

impl Serial {
    /// An unlocked one.
    pub const fn new() -> Serial {
        Serial(std::sync::Mutex::new(()))
    }

    /// Waits for the tests before to finish; held until dropped.
    pub fn lock(&self) -> std::sync::MutexGuard<'_, ()> {
        self.0
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }
}

impl Default for Serial {
    fn default() -> Serial {
        Serial::new()
    }
}

/// The beholder's `[network]` table on loopback ports `base..base + 4`
/// (spotters, commands, control, output).
pub fn beholder_network_toml(base: u16) -> String {
    format!(
        "[network]\nspotters_bind = \"tcp://127.0.0.1:{}\"\ncommands_bind = \"tcp://127.0.0.1:{}\"\n\
         control_bind = \"tcp://127.0.0.1:{}\"\noutput_bind = \"tcp://127.0.0.1:{}\"\n",
        base,
        base + 1,
        base + 2,
        base + 3
    )
}

/// A live studio on loopback for the system tests: `beholder run` and one
/// ray-level simulated spotter process (`--source sim-rays:`) per camera of
/// `builtin:ringN`, every process the real binary, all killed when dropped.
pub struct Studio {
    /// Configs, logs and the spotters' pose files.
    pub dir: tempfile::TempDir,
    /// First of the beholder's four ports.
    pub base: u16,
    /// Cameras.
    pub cameras: u16,
    /// The beholder.
    pub beholder: Option<KillOnDrop>,
    /// Spotter `i` is `spotters[i - 1]`.
    pub spotters: Vec<Option<KillOnDrop>>,
    /// Subscribed to everything the beholder publishes.
    pub output: zmq::Socket,
    /// The build the beholder and the spotters come from.
    pub binaries: Binaries,
    _ctx: zmq::Context,
}

impl std::fmt::Debug for Studio {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Studio")
            .field("dir", &self.dir.path())
            .field("base", &self.base)
            .field("cameras", &self.cameras)
            .finish_non_exhaustive()
    }
}

/// A message of the beholder's output with its receive time.
#[derive(Debug)]
pub struct Received {
    /// The message.
    pub envelope: mimikry_protocol::Envelope,
    /// Wall clock at receipt, nanoseconds since the Unix epoch.
    pub received_unix_ns: u64,
}

pub use mimikry_daemon::unix_ns;

impl Studio {
    /// Writes the configs (`extra_beholder` is appended to the beholder's)
    /// and starts the beholder and every spotter.
    pub fn start(base: u16, cameras: u16, rate_hz: f64, extra_beholder: &str) -> Studio {
        let mut s = Studio::start_beholder_only(base, cameras, rate_hz, extra_beholder);
        for i in 1..=cameras {
            s.start_spotter(i, false);
        }
        s
    }

    /// As [`Studio::start`], but only the beholder: the test starts its
    /// `cameras` spotters itself ([`Studio::spawn_spotter`]).
    pub fn start_beholder_only(
        base: u16,
        cameras: u16,
        rate_hz: f64,
        extra_beholder: &str,
    ) -> Studio {
        Studio::start_beholder_only_from(base, cameras, rate_hz, extra_beholder, Binaries::Test)
    }

    /// As [`Studio::start_beholder_only`], the beholder and later the
    /// spotters from `binaries`.
    pub fn start_beholder_only_from(
        base: u16,
        cameras: u16,
        rate_hz: f64,
        extra_beholder: &str,
        binaries: Binaries,
    ) -> Studio {
        let dir = tempfile::tempdir().expect("a temporary directory");
        let port = |i: u16| format!("tcp://127.0.0.1:{}", base + i);
        std::fs::write(
            dir.path().join("beholder.toml"),
            format!(
                "{}[timing]\ntrigger_rate_hz = {rate_hz}\n{extra_beholder}",
                beholder_network_toml(base)
            ),
        )
        .expect("beholder config");
        std::fs::write(
            dir.path().join("spotter.toml"),
            format!(
                "source = \"sim-rays:\"\n[network]\nrays_connect = \"{}\"\ncommands_connect = \"{}\"\n\
                 [leds]\nkind = \"none\"\n[sim]\nrig = \"builtin:ring{cameras}\"\nmotion = \"builtin:walk\"\n\
                 fps = {rate_hz}\ntpose_frames = {}\n",
                port(0),
                port(1),
                (rate_hz * 3.0) as u32
            ),
        )
        .expect("spotter config");
        let ctx = zmq::Context::new();
        let output = ctx.socket(zmq::SUB).expect("a SUB socket");
        output.set_subscribe(b"").expect("subscribe");
        output.set_rcvhwm(100_000).expect("high-water mark");
        // After a beholder's restart this observer is back within about
        // 10 ms, not ZeroMQ's 100-200 ms: the restarted beholder's first
        // Statuses (its spotters registering again, 0.14 s after it binds)
        // went to no one when it reconnected later, and the next came a
        // second later (a test failure, not the beholder's).
        output.set_reconnect_ivl(10).expect("reconnect interval");
        output.connect(&port(3)).expect("connect");
        let mut s = Studio {
            dir,
            base,
            cameras,
            beholder: None,
            spotters: (0..cameras).map(|_| None).collect(),
            output,
            binaries,
            _ctx: ctx,
        };
        s.start_beholder(&[]);
        s
    }

    /// Adds `lines` to the spotters' `[sim]` table (before they start).
    pub fn add_to_spotters_sim(&self, lines: &str) {
        use std::io::Write;
        let mut f = std::fs::OpenOptions::new()
            .append(true)
            .open(self.dir.path().join("spotter.toml"))
            .expect("the spotters' config");
        writeln!(f, "{lines}").expect("the spotters' config written");
    }

    /// The endpoint of the beholder's port `i` (0 spotters, 1 commands, 2
    /// control, 3 output).
    pub fn port(&self, i: u16) -> String {
        format!("tcp://127.0.0.1:{}", self.base + i)
    }

    /// Starts (or restarts) the beholder with extra arguments.
    pub fn start_beholder(&mut self, extra: &[&str]) {
        let log = std::fs::File::create(self.dir.path().join("beholder.log")).expect("a log");
        let child = std::process::Command::new(self.binaries.path("beholder"))
            .current_dir(self.dir.path())
            .args(["run", "--config", "beholder.toml"])
            .args(extra)
            .stdout(std::process::Stdio::null())
            .stderr(log)
            .spawn()
            .expect("beholder starts");
        self.beholder = Some(KillOnDrop::new(child));
    }

    /// Starts (or restarts) spotter `i` (`cam{i}`), with its saved pose if
    /// `with_pose`.
    pub fn start_spotter(&mut self, i: u16, with_pose: bool) {
        let log =
            std::fs::File::create(self.dir.path().join(format!("spotter{i}.log"))).expect("a log");
        let mut c = std::process::Command::new(self.binaries.path("spotter"));
        c.current_dir(self.dir.path())
            .args(["run", "--config", "spotter.toml", "--id", &i.to_string()])
            .args(["--name", &format!("cam{i}")]);
        if with_pose {
            c.args(["--pose", &format!("cam{i}.pose.toml")]);
        }
        let child = c
            .stdout(std::process::Stdio::null())
            .stderr(log)
            .spawn()
            .expect("spotter starts");
        self.spotters[usize::from(i) - 1] = Some(KillOnDrop::new(child));
    }

    /// Starts spotter `i` as `command` says (its log `spotter{i}.log`).
    pub fn spawn_spotter(&mut self, i: u16, command: &mut std::process::Command) {
        let log =
            std::fs::File::create(self.dir.path().join(format!("spotter{i}.log"))).expect("a log");
        let child = command
            .current_dir(self.dir.path())
            .stdout(std::process::Stdio::null())
            .stderr(log)
            .spawn()
            .expect("spotter starts");
        self.spotters[usize::from(i) - 1] = Some(KillOnDrop::new(child));
    }

    /// Resident memory of the beholder and every spotter, kibibytes
    /// (`/proc/PID/status`), by name.
    pub fn resident_kib(&mut self) -> Vec<(String, u64)> {
        let mut out = Vec::new();
        let mut named: Vec<(String, &mut Option<KillOnDrop>)> =
            vec![("beholder".into(), &mut self.beholder)];
        for (i, s) in self.spotters.iter_mut().enumerate() {
            named.push((format!("spotter{}", i + 1), s));
        }
        for (name, p) in named {
            let Some(p) = p.as_mut() else { continue };
            let status = std::fs::read_to_string(format!("/proc/{}/status", p.child().id()))
                .unwrap_or_default();
            let kib = status
                .lines()
                .find_map(|l| l.strip_prefix("VmRSS:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
                .unwrap_or(0);
            out.push((name, kib));
        }
        out
    }

    /// Kills a process with SIGKILL (no chance to clean up) and reaps it.
    pub fn kill(process: &mut Option<KillOnDrop>) {
        if let Some(mut p) = process.take() {
            let mut child = p.take();
            child.kill().ok();
            child.wait().ok();
        }
    }

    /// Kills the beholder (SIGKILL) and keeps it down for `down`, reading
    /// and dropping what it sent before it died and was not read yet, so
    /// that what is read next is a restarted beholder's alone (CI runs
    /// took such leftovers, a Status and a tracked frame, for the new
    /// process's). Returns how many there were.
    pub fn kill_beholder_for(&mut self, down: std::time::Duration) -> usize {
        Studio::kill(&mut self.beholder);
        let killed = std::time::Instant::now();
        let mut leftover = 0;
        while let Some(wait) = down.checked_sub(killed.elapsed()) {
            if self.next(wait).is_some() {
                leftover += 1;
            }
        }
        leftover
    }

    /// The next output message within `timeout`, if it decodes.
    pub fn next(&self, timeout: std::time::Duration) -> Option<Received> {
        let ms = timeout.as_millis().max(1) as i64;
        if self.output.poll(zmq::POLLIN, ms).ok()? == 0 {
            return None;
        }
        let bytes = self.output.recv_bytes(0).ok()?;
        let received_unix_ns = unix_ns();
        let envelope =
            mimikry_protocol::decode(&bytes, &mimikry_protocol::DecodeLimits::default()).ok()?;
        Some(Received {
            envelope,
            received_unix_ns,
        })
    }

    /// Reads the output until `done` says so; panics naming `what` after
    /// `timeout`. Returns how long it took.
    pub fn wait_for(
        &self,
        what: &str,
        timeout: std::time::Duration,
        mut done: impl FnMut(&Received) -> bool,
    ) -> std::time::Duration {
        let start = std::time::Instant::now();
        loop {
            let left = timeout.saturating_sub(start.elapsed());
            assert!(
                !left.is_zero(),
                "{what}: not within {timeout:?} (logs in {})",
                self.dir.path().display()
            );
            if let Some(r) = self.next(left.min(std::time::Duration::from_millis(100)))
                && done(&r)
            {
                return start.elapsed();
            }
        }
    }

    /// Sends a command through the control socket and returns who acknowledged it.
    pub fn send(&self, action: mimikry_protocol::CommandAction) -> Vec<mimikry_daemon::send::Ack> {
        mimikry_daemon::send::send_command(
            &self.port(2),
            &self.port(3),
            0,
            action,
            std::time::Duration::from_millis(1500),
        )
        .unwrap_or_else(|e| panic!("command: {e:#}"))
    }

    /// Every spotter registered, poses estimated from the rendered floor
    /// target, the model matched: the studio is tracking.
    pub fn calibrate_and_track(&self) {
        use mimikry_protocol::{CommandAction, DaemonKind, Message, TrackingState};
        let n = usize::from(self.cameras);
        let mut seen = std::collections::BTreeSet::new();
        self.wait_for(
            "every spotter's Status",
            std::time::Duration::from_secs(60),
            |r| {
                if let Message::Status(s) = &r.envelope.message
                    && s.daemon == DaemonKind::Spotter
                {
                    seen.insert(r.envelope.spotter_id);
                }
                seen.len() >= n
            },
        );
        self.send(CommandAction::EstimatePose);
        let mut calibrated = std::collections::BTreeSet::new();
        self.wait_for(
            "every spotter calibrated",
            std::time::Duration::from_secs(120),
            |r| {
                if let Message::Status(s) = &r.envelope.message
                    && s.daemon == DaemonKind::Spotter
                    && s.calibrated
                {
                    calibrated.insert(r.envelope.spotter_id);
                }
                calibrated.len() >= n
            },
        );
        self.send(CommandAction::MatchModel);
        self.wait_for("tracking", std::time::Duration::from_secs(60), |r| {
            matches!(&r.envelope.message, Message::Joints(j) if j.state == TrackingState::Tracking)
        });
    }
}

/// A named counter of a Status.
pub fn counter(
    status: &mimikry_protocol::Status,
    name: mimikry_protocol::CounterName,
) -> Option<u64> {
    status.counter(name)
}
