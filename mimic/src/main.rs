//! `mimic`: thin binary over the mimic library.

#![forbid(unsafe_code)]

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use mimic::config::{MimicConfig, beholder_endpoints};

/// The Mimikry visualiser and control panel.
#[derive(Debug, Parser)]
#[command(name = "mimic", version, about, long_about = None)]
struct Cli {
    /// Configuration file (TOML; `mimic print-default-config` shows every key).
    #[arg(long, global = true)]
    config: Option<PathBuf>,
    /// The beholder: tcp://HOST (the configured ports) or tcp://HOST:PORT
    /// (its control socket; the output is the next port).
    #[arg(long)]
    beholder: Option<String>,
    /// Play a ray recording (.mrec) instead of connecting to a beholder.
    #[arg(long, value_name = "REC.mrec", conflicts_with = "beholder")]
    replay: Option<PathBuf>,
    /// Save a screenshot (PNG) after --exit-after-frames frames, then exit.
    #[arg(long, value_name = "FILE.png")]
    screenshot: Option<PathBuf>,
    /// Exit after this many frames (in replay mode: counted once the
    /// recording is loaded). Default with --screenshot: 60.
    #[arg(long, value_name = "N")]
    exit_after_frames: Option<u32>,
    #[command(subcommand)]
    command: Option<Cmd>,
}

#[derive(Debug, Subcommand)]
enum Cmd {
    /// Print the default configuration (commented TOML) and exit.
    PrintDefaultConfig,
}

fn main() {
    mimikry_daemon::init_logging("info,wgpu=error,naga=warn,bevy_render=warn");
    if let Err(e) = run(Cli::parse()) {
        eprintln!("mimic: {e:#}");
        std::process::exit(1);
    }
}

fn run(cli: Cli) -> Result<()> {
    if let Some(Cmd::PrintDefaultConfig) = cli.command {
        print!("{}", MimicConfig::default_toml());
        return Ok(());
    }
    let mut config = match &cli.config {
        Some(path) => MimicConfig::load(path)?,
        None => MimicConfig::default(),
    };
    if let Some(b) = &cli.beholder {
        let (control, output) =
            beholder_endpoints(b, &config.network).map_err(anyhow::Error::msg)?;
        config.network.control = control;
        config.network.output = output;
    }
    if let Some(r) = &cli.replay {
        std::fs::metadata(r).with_context(|| format!("--replay {}", r.display()))?;
    }
    if !config.model.gltf.is_empty() {
        std::fs::metadata(&config.model.gltf)
            .with_context(|| format!("[model] gltf = {:?}", config.model.gltf))?;
    }
    if let Some(s) = &cli.screenshot
        && s.extension().and_then(|e| e.to_str()) != Some("png")
    {
        bail!("--screenshot {}: the file must end in .png", s.display());
    }
    let options = mimic::Options {
        config,
        replay: cli.replay,
        screenshot: cli.screenshot,
        exit_after_frames: cli.exit_after_frames,
    };
    match mimic::app(options).run() {
        bevy::app::AppExit::Success => Ok(()),
        bevy::app::AppExit::Error(code) => bail!("exited with error {code}"),
    }
}
