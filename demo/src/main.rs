//! `mimikry-demo`: runs the whole studio on this machine (one simulated
//! spotter process per camera, the beholder and, with a display, the
//! mimic, over ZeroMQ on loopback), does what a user does (pose estimation
//! on the rendered floor target, model matching from the T-pose), prints a
//! status line per second and at the end the accuracy against the
//! simulation's truth. Ctrl-C stops every process. `./mimikry demo` builds
//! and starts it.

#![forbid(unsafe_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Parser;
use mimikry_demo::{Score, Second};
use mimikry_protocol::{CommandAction, CounterName, DaemonKind, DecodeLimits, Message, decode};
use mimikry_sim::{Motion, MotionOptions};

/// Runs a simulated Mimikry studio and reports its speed and accuracy.
#[derive(Debug, Parser)]
#[command(name = "mimikry-demo", version, about, long_about = None)]
struct Cli {
    /// Cameras (spotter processes), on a ring around the volume (3..32).
    #[arg(long, default_value_t = 6)]
    cameras: u32,
    /// The actor's motion: builtin:walk|wave|squat|turn|tpose, a BVH clip or a joints CSV.
    #[arg(long, default_value = "builtin:walk")]
    motion: String,
    /// No mimic window (the default without a display).
    #[arg(long)]
    headless: bool,
    /// Stop after this many seconds of tracking time (default: until Ctrl-C
    /// or the mimic's window closes; headless: 60).
    #[arg(long)]
    seconds: Option<f64>,
    /// Trigger rate, hertz (default: 30 for rendering spotters, which is
    /// what six of them keep up with on two cores; 60 with --rays).
    #[arg(long)]
    rate: Option<f64>,
    /// Ray-level spotters (the simulation gives them the markers' pixels)
    /// instead of spotters that render and detect every frame.
    #[arg(long)]
    rays: bool,
    /// The virtual cameras' timing: pi-v2 (free-running Raspberry Pi
    /// cameras v2: 23.3 ms rolling-shutter readout, 1 ms exposure, their
    /// own phases; the beholder aligns them), global-shutter (free-running)
    /// or triggered (the ideal: every camera sees the trigger's instant).
    #[arg(long, default_value = "pi-v2", value_parser = mimikry_sim::timing::PRESETS)]
    timing: String,
    /// Free-running cameras' frame rate (default: the trigger rate, at most
    /// 40 for the Pi v2).
    #[arg(long)]
    camera_fps: Option<f64>,
    /// First of the beholder's four ports.
    #[arg(long, default_value_t = 7001)]
    base_port: u16,
    /// Where `beholder` and `spotter` are (default: next to this program).
    #[arg(long)]
    bin_dir: Option<PathBuf>,
    /// The mimic binary (default: `mimic` in --bin-dir).
    #[arg(long)]
    mimic: Option<PathBuf>,
    /// Working directory for configs, logs and pose files.
    #[arg(long, default_value = "target/demo")]
    run_dir: PathBuf,
}

/// A started process, killed when dropped.
struct Proc {
    name: String,
    child: Child,
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            self.child.kill().ok();
        }
        self.child.wait().ok();
    }
}

use mimikry_daemon::unix_ns;

fn main() {
    if let Err(e) = run(Cli::parse()) {
        eprintln!("mimikry-demo: {e:#}");
        std::process::exit(1);
    }
}

fn spawn(name: &str, program: &Path, args: &[String], dir: &Path) -> Result<Proc> {
    let log = std::fs::File::create(dir.join(format!("{name}.log")))
        .with_context(|| format!("{}: cannot write its log", dir.display()))?;
    let child = Command::new(program)
        .args(args)
        .current_dir(dir)
        .stdin(Stdio::null())
        .stdout(log.try_clone()?)
        .stderr(log)
        .spawn()
        .with_context(|| format!("cannot start {} ({})", name, program.display()))?;
    Ok(Proc {
        name: name.to_string(),
        child,
    })
}

fn run(cli: Cli) -> Result<()> {
    let rate = cli.rate.unwrap_or(if cli.rays { 60.0 } else { 30.0 });
    if !(3..=32).contains(&cli.cameras) {
        bail!("--cameras {}: 3 to 32 cameras", cli.cameras);
    }
    if !(rate.is_finite() && rate > 0.0 && rate <= 1000.0) {
        bail!("--rate {}: 0 to 1000 Hz", rate);
    }
    let display = ["DISPLAY", "WAYLAND_DISPLAY"]
        .iter()
        .any(|v| std::env::var_os(v).is_some_and(|s| !s.is_empty()));
    let headless = cli.headless || !display;
    let seconds = cli.seconds.or(headless.then_some(60.0));
    // Absolute: the processes start in the run directory.
    let bin_dir = match &cli.bin_dir {
        Some(d) => std::path::absolute(d)?,
        None => std::env::current_exe()?
            .parent()
            .map(Path::to_path_buf)
            .context("this program's directory")?,
    };
    for b in ["beholder", "spotter"] {
        if !bin_dir.join(b).exists() {
            bail!(
                "{} is missing: build it (./mimikry demo does)",
                bin_dir.join(b).display()
            );
        }
    }
    let tpose_frames = (rate * 3.0) as u32;
    let camera_fps = cli.camera_fps.unwrap_or(if cli.timing == "pi-v2" {
        rate.min(40.0)
    } else {
        rate
    });
    if !(camera_fps.is_finite() && camera_fps > 0.0) {
        bail!("--camera-fps {camera_fps}: a frame rate");
    }
    let motion = Motion::load(
        &cli.motion,
        None,
        MotionOptions {
            fps: rate,
            tpose_frames,
            ..MotionOptions::default()
        },
    )
    .with_context(|| format!("--motion {}", cli.motion))?;

    let dir = std::path::absolute(&cli.run_dir)?;
    std::fs::create_dir_all(&dir).with_context(|| format!("{}", dir.display()))?;
    let port = |i: u16| format!("tcp://127.0.0.1:{}", cli.base_port + i);
    let beholder_cfg = dir.join("beholder.toml");
    std::fs::write(
        &beholder_cfg,
        format!(
            "# Written by mimikry-demo. On a LAN: bind tcp://*:PORT here and point the\n\
             # spotters and the mimic at this machine's address.\n\
             [network]\nspotters_bind = \"{}\"\ncommands_bind = \"{}\"\ncontrol_bind = \"{}\"\noutput_bind = \"{}\"\n\
             [timing]\ntrigger_rate_hz = {}\n",
            port(0),
            port(1),
            port(2),
            port(3),
            rate
        ),
    )?;
    let spotter_cfg = dir.join("spotter.toml");
    std::fs::write(
        &spotter_cfg,
        format!(
            "# Written by mimikry-demo; every spotter uses it with its own --id and --name.\n\
             # On a Pi: source = \"v4l2:/dev/video0\", [leds] kind = \"bright-pi\" and the\n\
             # beholder's address in [network].\n\
             source = \"{}\"\n[network]\nrays_connect = \"{}\"\ncommands_connect = \"{}\"\n\
             [leds]\nkind = \"none\"\n[sim]\nrig = \"builtin:ring{}\"\nmotion = {:?}\nfps = {}\ntpose_frames = {}\n\
             timing = {:?}\ncamera_fps = {}\n",
            if cli.rays { "sim-rays:" } else { "sim:" },
            port(0),
            port(1),
            cli.cameras,
            cli.motion,
            rate,
            tpose_frames,
            cli.timing,
            camera_fps,
        ),
    )?;
    // Pose files of an earlier run would let the spotters skip the floor
    // target; the demo shows the pose estimation.
    for i in 1..=cli.cameras {
        std::fs::remove_file(dir.join(format!("cam{i}.pose.toml"))).ok();
    }

    let stop = mimikry_daemon::stop_on_signals().context("installing the signal handlers")?;
    println!(
        "mimikry demo: {} {} spotters at {} Hz, cameras {}, motion {}, {} (logs and configs in {})",
        cli.cameras,
        if cli.rays { "ray-level" } else { "rendering" },
        rate,
        if cli.timing == "triggered" {
            "triggered".to_string()
        } else {
            format!("{} free-running at {camera_fps} fps", cli.timing)
        },
        cli.motion,
        if headless {
            "headless"
        } else {
            "with the mimic"
        },
        dir.display()
    );
    let mut procs = vec![spawn(
        "beholder",
        &bin_dir.join("beholder"),
        &[
            "run".into(),
            "--config".into(),
            beholder_cfg.display().to_string(),
        ],
        &dir,
    )?];
    for i in 1..=cli.cameras {
        procs.push(spawn(
            &format!("spotter{i}"),
            &bin_dir.join("spotter"),
            &[
                "run".into(),
                "--config".into(),
                spotter_cfg.display().to_string(),
                "--id".into(),
                i.to_string(),
                "--name".into(),
                format!("cam{i}"),
            ],
            &dir,
        )?);
    }
    if !headless {
        let mimic = match &cli.mimic {
            Some(m) => std::path::absolute(m)?,
            None => bin_dir.join("mimic"),
        };
        procs.push(spawn(
            "mimic",
            &mimic,
            &["--beholder".into(), port(2)],
            &dir,
        )?);
    }
    let result = drive(&cli, &mut procs, &stop, seconds, motion);
    // Shut down: the command first, then whatever is left is killed.
    mimikry_daemon::send::send_command(
        &port(2),
        &port(3),
        0,
        CommandAction::Shutdown,
        Duration::from_millis(500),
    )
    .ok();
    let until = Instant::now() + Duration::from_secs(5);
    for p in &mut procs {
        while matches!(p.child.try_wait(), Ok(None)) && Instant::now() < until {
            std::thread::sleep(Duration::from_millis(50));
        }
    }
    drop(procs);
    println!("every process stopped");
    result
}

/// The user's part: pose estimation, matching, then watching.
fn drive(
    cli: &Cli,
    procs: &mut [Proc],
    stop: &AtomicBool,
    seconds: Option<f64>,
    motion: Motion,
) -> Result<()> {
    let port = |i: u16| format!("tcp://127.0.0.1:{}", cli.base_port + i);
    let ctx = zmq::Context::new();
    let sub = ctx.socket(zmq::SUB)?;
    sub.set_subscribe(b"")?;
    sub.connect(&port(3))?;
    let limits = DecodeLimits::default();
    let n = u64::from(cli.cameras);

    // Every spotter says it is there.
    let mut seen = std::collections::BTreeSet::new();
    let mut calibrated = std::collections::BTreeSet::new();
    let mut watch =
        |what: &str, secs: u64, done: &mut dyn FnMut(&Message, u16) -> bool| -> Result<()> {
            let until = Instant::now() + Duration::from_secs(secs);
            loop {
                if stop.load(Ordering::Relaxed) || !check_alive(procs)? {
                    bail!("stopped before the studio was ready");
                }
                if Instant::now() > until {
                    bail!(
                        "{what} took longer than {secs} s (logs in {})",
                        cli.run_dir.display()
                    );
                }
                if sub.poll(zmq::POLLIN, 100)? == 0 {
                    continue;
                }
                if let Ok(env) = decode(&sub.recv_bytes(0)?, &limits)
                    && done(&env.message, env.spotter_id)
                {
                    return Ok(());
                }
            }
        };
    watch("waiting for the spotters", 60, &mut |m, id| {
        if let Message::Status(s) = m
            && s.daemon == DaemonKind::Spotter
        {
            seen.insert(id);
        }
        seen.len() as u64 >= n
    })?;
    println!("{n} spotters online; estimating their poses from the floor target");
    let acks = mimikry_daemon::send::send_command(
        &port(2),
        &port(3),
        0,
        CommandAction::EstimatePose,
        Duration::from_secs(2),
    )?;
    println!("  estimate pose acknowledged by {} daemons", acks.len());
    watch("pose estimation", 120, &mut |m, id| {
        if let Message::Status(s) = m
            && s.daemon == DaemonKind::Spotter
            && s.calibrated
            && calibrated.insert(id)
        {
            println!(
                "  cam{id}: {}",
                s.message.as_deref().unwrap_or("pose estimated")
            );
        }
        calibrated.len() as u64 >= n
    })?;
    mimikry_daemon::send::send_command(
        &port(2),
        &port(3),
        0,
        CommandAction::MatchModel,
        Duration::from_secs(2),
    )?;
    println!("model matching: the actor stands in a T-pose at the start of every loop of the take");
    // What queued up while the commands were acknowledged is old news.
    while sub.poll(zmq::POLLIN, 0)? > 0 {
        sub.recv_bytes(0)?;
    }

    let mut score = Score::new(motion, 30);
    let mut second = Second::default();
    let mut spotters = (0, n);
    let mut deadline_us = 0;
    // The spotters' clock offsets in the beholder's last Status, µs.
    let mut offsets_us: Vec<i64> = Vec::new();
    let start = Instant::now();
    let mut tracking_since: Option<Instant> = None;
    let mut last_line = Instant::now();
    let mut t = 0;
    while !stop.load(Ordering::Relaxed) && check_alive(procs)? {
        if let (Some(limit), Some(since)) = (seconds, tracking_since)
            && since.elapsed().as_secs_f64() >= limit
        {
            break;
        }
        if start.elapsed() > Duration::from_secs(300) && tracking_since.is_none() {
            bail!(
                "no tracking after 5 minutes (logs in {})",
                cli.run_dir.display()
            );
        }
        if last_line.elapsed() >= Duration::from_secs(1) {
            t += 1;
            println!(
                "{}",
                second.line(t, last_line.elapsed().as_secs_f64(), deadline_us, spotters)
            );
            second = Second::default();
            last_line = Instant::now();
        }
        if sub.poll(zmq::POLLIN, 20)? == 0 {
            continue;
        }
        let bytes = sub.recv_bytes(0)?;
        let received = unix_ns();
        let Ok(env) = decode(&bytes, &limits) else {
            continue;
        };
        match &env.message {
            Message::Joints(j) => {
                second.add(j, received);
                if score.add(env.frame, j) {
                    tracking_since.get_or_insert_with(Instant::now);
                }
            }
            Message::Status(s) if s.daemon == DaemonKind::Beholder => {
                let get = |name| s.counter(name).unwrap_or(0);
                deadline_us = get(CounterName::FrameDeadlineUs);
                offsets_us = (1..=u16::try_from(cli.cameras).unwrap_or(u16::MAX))
                    .filter_map(|id| s.signed_counter(CounterName::SpotterClockOffsetUs(id)))
                    .collect();
                spotters = (
                    get(CounterName::SpottersOnline),
                    get(CounterName::SpottersKnown),
                );
            }
            _ => {}
        }
    }
    let s = score.summary();
    println!(
        "accuracy against the simulation's truth over {} tracked frames: RMS {:.2} mm, 99th percentile {:.2} mm, max {:.2} mm, labels right in {:.2} % of frames",
        s.tracked_frames,
        s.rms_mm,
        s.p99_mm,
        s.max_mm,
        s.labels_right * 100.0
    );
    if let Some(worst) = offsets_us.iter().map(|o| o.unsigned_abs()).max() {
        println!(
            "clock offsets: every process runs on this machine's one clock, so each spotter's is 0; estimated within {:.3} ms",
            worst as f64 / 1000.0
        );
    }
    Ok(())
}

/// Why the demo stops early: a process exited (the mimic's window closed
/// is a normal end).
fn check_alive(procs: &mut [Proc]) -> Result<bool> {
    for p in procs.iter_mut() {
        if let Ok(Some(status)) = p.child.try_wait() {
            if p.name == "mimic" {
                println!("the mimic's window was closed");
                return Ok(false);
            }
            bail!("{} exited ({status}; see {}.log)", p.name, p.name);
        }
    }
    Ok(true)
}
