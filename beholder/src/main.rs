//! `beholder`: parses the command line and config, starts logging, runs.

#![forbid(unsafe_code)]

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use anyhow::{Context, Result};
use beholder::BeholderConfig;
use beholder::live::{RunOptions, run};
use beholder::offline::{rays_csv, replay};
use clap::{Parser, Subcommand};
use mimikry_recording::ReadOptions;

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
        /// Configuration file for the processing thresholds.
        #[arg(long)]
        config: Option<PathBuf>,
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

fn main() {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("MIMIKRY_LOG")
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    if let Err(e) = real_main(Cli::parse()) {
        eprintln!("beholder: {e:#}");
        std::process::exit(1);
    }
}

fn real_main(cli: Cli) -> Result<()> {
    match cli.command {
        Command::PrintDefaultConfig => {
            print!("{}", BeholderConfig::default_toml());
            Ok(())
        }
        Command::Replay {
            recording,
            joints,
            debug,
            config,
            skip_corrupt,
        } => {
            let cfg = load_config(config.as_ref())?;
            let s = replay(
                &recording,
                &joints,
                debug.as_deref(),
                &cfg.processing,
                read_options(skip_corrupt),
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
            let stop = Arc::new(AtomicBool::new(false));
            // Ctrl-C and SIGTERM end the loops; the threads then close cleanly.
            for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
                signal_hook::flag::register(signal, stop.clone())
                    .context("installing a signal handler")?;
            }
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
