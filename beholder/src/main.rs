//! `beholder`: parses the command line and config, starts logging, runs.

#![forbid(unsafe_code)]

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result};
use beholder::BeholderConfig;
use beholder::live::{RunOptions, run};
use clap::{Parser, Subcommand};
use mimikry_recording::ReadOptions;
use mimikry_replay::{rays_csv, replay};

mod keys;
mod send;
use send::{Action, acknowledgements};

/// The Mimikry server: triggers the spotters, triangulates their rays,
/// labels and tracks the 13 joints.
#[derive(Debug, Parser)]
#[command(name = "beholder", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the daemon (live spotters, or a recording with --replay).
    Run {
        /// Configuration file (TOML; see print-default-config).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Serve this ray recording as if the spotters were live, at recorded speed.
        #[arg(long)]
        replay: Option<PathBuf>,
        /// With --replay: start again at the end.
        #[arg(long = "loop")]
        replay_loop: bool,
        /// Start model matching at once instead of waiting for the mimic.
        #[arg(long)]
        match_on_start: bool,
        /// Stop after this many seconds.
        #[arg(long)]
        seconds: Option<f64>,
    },
    /// Process a ray recording as fast as possible into a joints CSV.
    Replay {
        /// The ray recording (.mrec).
        recording: PathBuf,
        /// Joints CSV to write (millimetres, with state and measured columns).
        #[arg(long)]
        joints: PathBuf,
        /// Directory for per-frame debug data (intersections.csv).
        #[arg(long)]
        debug: Option<PathBuf>,
        /// Also write the take as BVH (skeleton from the matched T-pose, centimetres).
        #[arg(long)]
        bvh: Option<PathBuf>,
        /// Also write the take as C3D (13 labelled points, millimetres).
        #[arg(long)]
        c3d: Option<PathBuf>,
        /// Configuration file for the processing thresholds.
        #[arg(long)]
        config: Option<PathBuf>,
        /// The labeller, over the config's `[processing.tracking] labeller`:
        /// predictive (the default) or nearest (the thesis's nearest neighbour).
        #[arg(long)]
        labeller: Option<mimikry_reconstruction::LabellerKind>,
        /// Skip corrupt records instead of stopping at the first.
        #[arg(long)]
        skip_corrupt: bool,
    },
    /// Write the rays of a recording as the rays CSV (millimetres, unit directions).
    RaysCsv {
        /// The ray recording (.mrec).
        recording: PathBuf,
        /// The CSV to write.
        out: PathBuf,
        /// Skip corrupt records instead of stopping at the first.
        #[arg(long)]
        skip_corrupt: bool,
    },
    /// Send one command to a running beholder (and through it to the
    /// spotters); prints who acknowledged it.
    Send {
        /// What to do.
        #[command(subcommand)]
        action: Action,
        /// Address only this spotter (0 = all).
        #[arg(long, global = true, default_value_t = 0)]
        spotter: u16,
        /// The beholder's control socket.
        #[arg(long, global = true, default_value = "tcp://127.0.0.1:7003")]
        control: String,
        /// The beholder's output socket (where the acknowledgements come).
        #[arg(long, global = true, default_value = "tcp://127.0.0.1:7004")]
        output: String,
        /// Seconds to collect acknowledgements.
        #[arg(long, global = true, default_value_t = 2.0)]
        wait: f64,
    },
    /// Calibrate every camera together from a recorded wand wave: the
    /// L-frame lying still first (its markers set the world frame), then the
    /// wand waved through the volume. Each lens is refined in the
    /// adjustment (focal length, principal point, k1, k2; --hold-lens keeps
    /// them as given). Writes NAME.pose.toml and the refined lens NAME.yaml
    /// (camera_info) per spotter and report.toml (grade, ray and wand-length
    /// errors, per-camera figures) into --out; files already there move to
    /// --out/previous/.
    CalibrateWand {
        /// The ray recording (.mrec).
        recording: PathBuf,
        /// Directory of the spotters' camera_info YAML files, NAME.yaml.
        #[arg(long)]
        intrinsics: PathBuf,
        /// The wand's markers along it, millimetres from the first (`0`: a
        /// single waved marker, the scale then from the L-frame).
        #[arg(long, default_value = "0,150,500")]
        wand_mm: String,
        /// Where the pose files and the report go.
        #[arg(long)]
        out: PathBuf,
        /// Skip corrupt records instead of stopping at the first.
        #[arg(long)]
        skip_corrupt: bool,
        /// Take the lenses as given instead of refining them.
        #[arg(long)]
        hold_lens: bool,
        /// The L-frame's marker centres above the floor, millimetres (a
        /// marker's radius plus the frame's thickness under it, 0 to 500):
        /// the world's z = 0 is then the floor under them; 0 takes their
        /// plane as the floor. As `[wand] l_frame_height_mm`.
        #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
        l_frame_height_mm: f64,
    },
    /// The studio's CURVE keys: the beholder's pair, a pair per client and
    /// the allow list with their roles (not yet used by the sockets).
    Keys {
        /// What to do.
        #[command(subcommand)]
        action: keys::KeysAction,
        /// The keys directory.
        #[arg(long, global = true, default_value = "keys")]
        dir: PathBuf,
    },
    /// Print the default configuration (every key, documented).
    PrintDefaultConfig,
}

fn load_config(path: Option<&PathBuf>) -> Result<BeholderConfig> {
    match path {
        Some(p) => Ok(BeholderConfig::load(p)?),
        None => Ok(BeholderConfig::default()),
    }
}

fn read_options(skip_corrupt: bool) -> ReadOptions {
    ReadOptions {
        skip_corrupt,
        ..ReadOptions::default()
    }
}

/// An error and its causes on one line, each said once: a cause whose
/// text the error above it already ends with (`{path}: {source}`) is
/// not repeated.
fn one_line(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let part = cause.to_string();
        if text == part || text.ends_with(&format!(": {part}")) {
            continue;
        }
        if !text.is_empty() {
            text.push_str(": ");
        }
        text.push_str(&part);
    }
    text
}

fn main() {
    mimikry_daemon::init_logging("info");
    if let Err(e) = real_main(Cli::parse()) {
        eprintln!("beholder: {}", one_line(&e));
        std::process::exit(1);
    }
}

fn real_main(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Keys { action, dir } => {
            for line in keys::run(&action, &dir)? {
                println!("{line}");
            }
            Ok(())
        }
        Command::PrintDefaultConfig => {
            print!("{}", BeholderConfig::default_toml());
            Ok(())
        }
        Command::Send {
            action,
            spotter,
            control,
            output,
            wait,
        } => {
            if !(wait.is_finite() && wait > 0.0) {
                anyhow::bail!("--wait must be positive, got {wait}");
            }
            let acks = mimikry_daemon::send::send_command(
                &control,
                &output,
                spotter,
                action.to_wire(),
                Duration::from_secs_f64(wait),
            )?;
            let (said, refusals) = acknowledgements(&action, &acks);
            for line in said {
                println!("{line}");
            }
            if !refusals.is_empty() {
                anyhow::bail!("{}", refusals.join("; "));
            }
            Ok(())
        }
        Command::Replay {
            recording,
            joints,
            debug,
            bvh,
            c3d,
            config,
            labeller,
            skip_corrupt,
        } => {
            let mut cfg = load_config(config.as_ref())?;
            if let Some(l) = labeller {
                cfg.processing.tracking.labeller = l;
            }
            let s = replay(
                &recording,
                &joints,
                debug.as_deref(),
                &cfg.processing,
                (read_options(skip_corrupt), cfg.timing.alignment),
                mimikry_replay::Exports {
                    bvh: bvh.as_deref(),
                    c3d: c3d.as_deref(),
                },
            )?;
            if let Some(t) = s.truncation {
                eprintln!("beholder: {}: {t}", recording.display());
            }
            println!(
                "{} frames, {} tracked (from frame {}), {} bad messages skipped; joints written to {}",
                s.frames,
                s.tracked_frames,
                s.first_tracked_frame
                    .map_or("-".to_string(), |f| f.to_string()),
                s.bad_messages,
                joints.display()
            );
            Ok(())
        }
        Command::CalibrateWand {
            recording,
            intrinsics,
            wand_mm,
            out,
            skip_corrupt,
            hold_lens,
            l_frame_height_mm,
        } => {
            let wand = mimikry_calibration::Wand::from_mm_list(&wand_mm).context("--wand-mm")?;
            let l_frame = mimikry_calibration::world::LFrame {
                height_m: l_frame_height_mm / 1000.0,
                ..Default::default()
            };
            mimikry_calibration::world::check_l_frame_height_m(l_frame.height_m)
                .map_err(|reason| anyhow::anyhow!("--l-frame-height-mm: {reason}"))?;
            let single = wand.is_single();
            let s = beholder::calibrate_wand::calibrate_wand(
                &beholder::calibrate_wand::CalibrateWand {
                    recording,
                    intrinsics_dir: intrinsics,
                    wand,
                    out_dir: out,
                    read: read_options(skip_corrupt),
                    refine_lens: !hold_lens,
                    l_frame,
                },
            )?;
            let r = &s.report;
            let length = if single {
                "a single marker (no length)".to_string()
            } else {
                format!("wand length {:.3} mm RMS", r.wand_length_rms_mm)
            };
            println!(
                "{:?}: mean ray error {:.3} mm, {length}, reprojection {:.3} px RMS; \
                 {} wand samples ({} used{}), L-frame still for {} frames, arms {}, \
                 the floor {} mm below its marker centres",
                r.grade,
                r.mean_ray_error_mm,
                r.reprojection_rms_px,
                s.samples,
                r.samples_used,
                if s.aligned {
                    ", brought to common instants by the cameras' exposure times"
                } else {
                    ""
                },
                s.l_frame_instants,
                r.l_frame_arms_mm
                    .map_or("-".to_string(), |[a, b]| format!("{a:.2} and {b:.2} mm")),
                r.l_frame_height_mm.unwrap_or(0.0),
            );
            for c in &r.cameras {
                println!(
                    "  {}: {} samples, {:.0} % of the image covered, {:.3} px RMS{}",
                    c.name,
                    c.samples_used,
                    100.0 * c.coverage,
                    c.reprojection_rms_px,
                    c.moved_from_previous_mm
                        .zip(c.turned_from_previous_deg)
                        .map_or(String::new(), |(mm, deg)| format!(
                            ", moved {mm:.2} mm and {deg:.3} deg since the previous"
                        ))
                );
            }
            for path in &s.written {
                println!("wrote {}", path.display());
            }
            Ok(())
        }
        Command::RaysCsv {
            recording,
            out,
            skip_corrupt,
        } => {
            let (n, truncation) = rays_csv(&recording, &out, read_options(skip_corrupt))?;
            if let Some(t) = truncation {
                eprintln!("beholder: {}: {t}", recording.display());
            }
            println!("{n} rays written to {}", out.display());
            Ok(())
        }
        Command::Run {
            config,
            replay,
            replay_loop,
            match_on_start,
            seconds,
        } => {
            let cfg = load_config(config.as_ref())?;
            // Ctrl-C and SIGTERM end the loops; the threads then close cleanly.
            let stop =
                mimikry_daemon::stop_on_signals().context("installing the signal handlers")?;
            let run_for = match seconds {
                Some(s) if s.is_finite() && s > 0.0 => Some(Duration::from_secs_f64(s)),
                Some(s) => anyhow::bail!("--seconds must be positive, got {s}"),
                None => None,
            };
            run(
                RunOptions {
                    config: cfg,
                    replay,
                    replay_loop,
                    match_on_start,
                    run_for,
                },
                stop,
            )
            .context("beholder run")
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_threshold_of_zero_is_refused_on_the_command_line() {
        let e = Cli::try_parse_from(["beholder", "send", "set-threshold", "0"])
            .unwrap_err()
            .to_string();
        assert!(e.contains("1..=255"), "{e}");
        assert!(Cli::try_parse_from(["beholder", "send", "set-threshold", "1"]).is_ok());
        assert_eq!(
            mimikry_protocol::THRESHOLD_RANGE,
            1..=255,
            "the range above"
        );
    }

    #[test]
    fn an_error_and_its_cause_are_said_once() {
        let io = std::io::Error::from(std::io::ErrorKind::NotFound);
        #[derive(Debug, thiserror::Error)]
        #[error("{path}: {source}")]
        struct Io {
            path: String,
            source: std::io::Error,
        }
        let e = anyhow::Error::new(Io {
            path: "take.mrec".into(),
            source: io,
        });
        assert_eq!(one_line(&e), "take.mrec: entity not found");
        let e = e.context("replay");
        assert_eq!(one_line(&e), "replay: take.mrec: entity not found");
        // Causes that are not repeated are all said.
        let e = anyhow::anyhow!("inner").context("outer");
        assert_eq!(one_line(&e), "outer: inner");
    }
}
