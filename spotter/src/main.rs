//! `spotter`: parses the command line and config, starts logging, runs.

#![forbid(unsafe_code)]

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use mimikry_geometry::{PoseFile, read_camera_info};
use spotter::calib::BoardSpec;
use spotter::config::SpotterConfig;
use spotter::daemon::{RunParts, run};
use spotter::leds::{Leds, NoLeds, open_bright_pi};
use spotter::offline::{
    EstimatePoseArgs, calibrate_from_images, calibrate_live, detect_images, estimate_pose_file,
    write_intrinsics,
};
use spotter::probe;
use spotter::source::{FrameSource, open_source};

/// The Mimikry camera daemon (one per Raspberry Pi camera): captures on the
/// beholder's trigger, finds the markers, sends world rays.
#[derive(Debug, Parser)]
#[command(name = "spotter", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the daemon (Idle -> EstimatingPose -> Detecting -> Exiting).
    Run {
        /// Configuration file (TOML; see print-default-config).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Load this pose file and start detecting at once.
        #[arg(long)]
        pose: Option<PathBuf>,
        /// The camera's intrinsics (ROS camera_info YAML), overriding the config.
        #[arg(long)]
        intrinsics: Option<PathBuf>,
        /// Frame source, overriding the config: rpicam:[N], v4l2:/dev/videoN,
        /// sim:[CAMERA], sim-rays:[CAMERA], file:PATH.
        #[arg(long)]
        source: Option<String>,
        /// Spotter id, overriding the config (1..=65535).
        #[arg(long)]
        id: Option<u16>,
        /// Camera name, overriding the config (and the sim: camera).
        #[arg(long)]
        name: Option<String>,
        /// LED board, overriding the config: bright-pi or none.
        #[arg(long)]
        leds: Option<String>,
        /// The beholder's host, overriding both endpoints' host (ports 7001/7002 kept).
        #[arg(long)]
        beholder: Option<String>,
    },
    /// Find the markers in image files and write the blobs CSV.
    Detect {
        /// Image files: a directory, a glob pattern or one file (PGM, PNG, JPEG).
        #[arg(long)]
        input: String,
        /// Binarisation threshold (1..=255; default from the config, 160).
        #[arg(long, value_parser = clap::value_parser!(u8).range(1..=255))]
        threshold: Option<u8>,
        /// Blobs CSV to write.
        #[arg(long)]
        out: PathBuf,
        /// Configuration file for the detection settings.
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Calibrate the lens: live from the camera or from image files.
    CalibrateIntrinsics {
        /// Calibrate from these images instead of the camera (directory, glob or file).
        #[arg(long)]
        images: Option<String>,
        /// Inner corners of the chessboard, COLSxROWS.
        #[arg(long, default_value = "8x5")]
        board: String,
        /// Square side, millimetres.
        #[arg(long, default_value_t = 25.0)]
        square_mm: f64,
        /// Refuse (write nothing) when the RMS reprojection error is above
        /// this, pixels: the right board gives well under 1 px.
        #[arg(long, default_value_t = spotter::calib::MAX_INTRINSICS_RMS_PX)]
        max_rms_px: f64,
        /// Views to take live (near-duplicates are skipped).
        #[arg(long, default_value_t = 30)]
        views: usize,
        /// Where to write the ROS camera_info YAML.
        #[arg(long)]
        out: PathBuf,
        /// Camera name written into the YAML (default: the config's name).
        #[arg(long)]
        name: Option<String>,
        /// Configuration file (for the live camera source).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Frame source for live calibration, overriding the config.
        #[arg(long)]
        source: Option<String>,
    },
    /// Estimate the camera pose from an image of the floor target.
    EstimatePose {
        /// The image.
        #[arg(long)]
        image: PathBuf,
        /// The camera's intrinsics (ROS camera_info YAML).
        #[arg(long)]
        intrinsics: PathBuf,
        /// Inner corners, COLSxROWS.
        #[arg(long, default_value = "11x8")]
        board: String,
        /// Square side, millimetres.
        #[arg(long, default_value_t = 121.0)]
        square_mm: f64,
        /// The pose file to write.
        #[arg(long)]
        out: PathBuf,
    },
    /// List the cameras (libcamera and V4L2), say which source is used and
    /// why, and grab a few frames: their rate, jitter, brightness, blobs.
    Probe {
        /// Configuration file (the source and its settings).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Frame source, overriding the config.
        #[arg(long)]
        source: Option<String>,
        /// Frames to grab.
        #[arg(long, default_value_t = 60)]
        frames: u32,
    },
    /// Print the default configuration (every key, documented).
    PrintDefaultConfig,
}

fn load_config(path: Option<&PathBuf>) -> Result<SpotterConfig> {
    match path {
        Some(p) => Ok(SpotterConfig::load(p)?),
        None => Ok(SpotterConfig::default()),
    }
}

fn main() {
    mimikry_daemon::init_logging("info");
    if let Err(e) = real_main(Cli::parse()) {
        eprintln!("spotter: {e:#}");
        std::process::exit(1);
    }
}

/// Replaces the host of a `tcp://HOST:PORT` endpoint.
fn with_host(endpoint: &str, host: &str) -> Result<String> {
    let port = endpoint
        .rsplit_once(':')
        .map(|(_, p)| p)
        .filter(|p| p.parse::<u16>().is_ok())
        .with_context(|| format!("endpoint {endpoint:?} has no port"))?;
    Ok(format!("tcp://{host}:{port}"))
}

fn open_leds(cfg: &SpotterConfig) -> Result<Box<dyn Leds>> {
    match cfg.leds.kind.as_str() {
        "none" => Ok(Box::new(NoLeds)),
        "bright-pi" => Ok(Box::new(
            open_bright_pi(&cfg.leds.i2c_bus, cfg.leds.dim, cfg.leds.gain)
                .context("LEDs (use --leds none for a camera without the Bright Pi)")?,
        )),
        other => bail!("--leds: expected bright-pi or none, got {other:?}"),
    }
}

fn open(cfg: &SpotterConfig) -> Result<Box<dyn FrameSource>> {
    open_source(&cfg.source, &cfg.sim, &cfg.v4l2, &cfg.rpicam)
        .with_context(|| "opening the frame source")
}

fn real_main(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Probe {
            config,
            source,
            frames,
        } => {
            let started = std::time::Instant::now();
            let mut cfg = load_config(config.as_ref())?;
            let why = match (&source, &config) {
                (Some(_), _) => "from --source",
                (None, Some(_)) => "from the config",
                (None, None) => "the default configuration's",
            };
            if let Some(s) = source {
                cfg.source = s;
            }
            // The real tool, even when the config runs a stand-in.
            let tool = cfg
                .rpicam
                .program
                .first()
                .filter(|p| p.ends_with("rpicam-vid"))
                .map_or("rpicam-vid", String::as_str);
            let libcamera = probe::list_libcamera(tool);
            let devices = probe::list_v4l2(std::path::Path::new("/dev"));
            let (text, frames_got) = match open(&cfg) {
                Ok(mut src) => {
                    let described = src.describe();
                    let s = probe::sample(
                        src.as_mut(),
                        started,
                        frames,
                        std::time::Duration::from_secs(10),
                        &cfg.detect,
                    );
                    let text = probe::report(
                        libcamera.as_deref(),
                        &devices,
                        &cfg.source,
                        why,
                        Ok((&described, &s)),
                    );
                    (text, s.frames)
                }
                Err(e) => (
                    probe::report(
                        libcamera.as_deref(),
                        &devices,
                        &cfg.source,
                        why,
                        Err(&format!("{e:#}")),
                    ),
                    0,
                ),
            };
            print!("{text}");
            if frames_got == 0 {
                bail!("no frame from {}", cfg.source);
            }
            Ok(())
        }
        Command::PrintDefaultConfig => {
            print!("{}", SpotterConfig::default_toml());
            Ok(())
        }
        Command::Detect {
            input,
            threshold,
            out,
            config,
        } => {
            let cfg = load_config(config.as_ref())?;
            let mut detect = cfg.detect;
            if let Some(t) = threshold {
                detect.threshold = t;
            }
            let s = detect_images(&input, &detect, &out)?;
            println!(
                "{} blobs in {} images written to {}",
                s.blobs,
                s.images,
                out.display()
            );
            Ok(())
        }
        Command::CalibrateIntrinsics {
            images,
            board,
            square_mm,
            max_rms_px,
            views,
            out,
            name,
            config,
            source,
        } => {
            let mut cfg = load_config(config.as_ref())?;
            if let Some(s) = source {
                cfg.source = s;
            }
            let board = BoardSpec::parse(&board, square_mm)?;
            if !(max_rms_px.is_finite() && max_rms_px > 0.0) {
                return Err(spotter::calib::CalibError::RmsLimit { value: max_rms_px }.into());
            }
            let report = match images {
                Some(glob) => calibrate_from_images(&glob, &board)?,
                None => {
                    let mut src = open(&cfg)?;
                    eprintln!(
                        "calibrating {} live: show the {} board in {views} different places",
                        src.describe(),
                        board.name()
                    );
                    calibrate_live(
                        src.as_mut(),
                        &board,
                        views,
                        100 * views as u64,
                        &mut |line| {
                            eprintln!("{line}");
                        },
                    )?
                }
            };
            // The wrong board's corners fit no lens: nothing is written.
            let report = spotter::offline::CalibrationReport {
                calibration: report.calibration.within(&board, max_rms_px)?,
                ..report
            };
            let name = name.unwrap_or(cfg.name);
            write_intrinsics(&out, &name, &report.calibration.intrinsics)?;
            print!("{}", report.text());
            println!("intrinsics written to {}", out.display());
            Ok(())
        }
        Command::EstimatePose {
            image,
            intrinsics,
            board,
            square_mm,
            out,
        } => {
            let board = BoardSpec::parse(&board, square_mm)?;
            let pose = estimate_pose_file(&EstimatePoseArgs {
                image,
                intrinsics,
                board,
                out: out.clone(),
            })?;
            let c = pose.camera_centre_mm;
            println!(
                "camera centre [{:.1}, {:.1}, {:.1}] mm, reprojection RMS {:.3} px; pose written to {}",
                c[0],
                c[1],
                c[2],
                pose.reprojection_rms_px,
                out.display()
            );
            Ok(())
        }
        Command::Run {
            config,
            pose,
            intrinsics,
            source,
            id,
            name,
            leds,
            beholder,
        } => {
            let mut cfg = load_config(config.as_ref())?;
            if let Some(s) = source {
                cfg.source = s;
            }
            if let Some(i) = intrinsics {
                cfg.intrinsics = i;
            }
            if let Some(i) = id {
                if i == 0 {
                    bail!("--id: 0 means \"all spotters\"; use 1..=65535");
                }
                cfg.id = i;
            }
            if let Some(n) = name {
                cfg.sim.camera = n.clone();
                cfg.name = n;
            }
            if let Some(l) = leds {
                cfg.leds.kind = l;
            }
            if let Some(host) = beholder {
                cfg.network.rays_connect = with_host(&cfg.network.rays_connect, &host)?;
                cfg.network.commands_connect = with_host(&cfg.network.commands_connect, &host)?;
            }
            let source = open(&cfg)?;
            let intrinsics = if cfg.intrinsics.as_os_str().is_empty() {
                source.known_intrinsics().with_context(|| {
                    format!(
                        "no intrinsics: set `intrinsics` in the config to the camera's camera_info \
                         YAML (make one with `spotter calibrate-intrinsics`); {} has none of its own",
                        source.describe()
                    )
                })?
            } else {
                read_camera_info(&cfg.intrinsics)?.1
            };
            if source.size() != (intrinsics.width_px, intrinsics.height_px) {
                bail!(
                    "the camera delivers {}x{} frames but the intrinsics are for {}x{}",
                    source.size().0,
                    source.size().1,
                    intrinsics.width_px,
                    intrinsics.height_px
                );
            }
            let pose = pose.as_deref().map(PoseFile::read).transpose()?;
            let leds = open_leds(&cfg)?;
            // Ctrl-C and SIGTERM end the loop; the LEDs go off on the way out.
            let stop =
                mimikry_daemon::stop_on_signals().context("installing the signal handlers")?;
            run(
                cfg,
                RunParts {
                    source,
                    leds,
                    intrinsics,
                    pose,
                },
                stop,
            )
            .context("spotter run")
        }
    }
}
