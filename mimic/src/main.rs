//! `mimic`: thin binary over the mimic library.

#![forbid(unsafe_code)]

use clap::Parser;

/// The Mimikry visualiser and control panel.
#[derive(Debug, Parser)]
#[command(name = "mimic", version, about, long_about = None)]
struct Cli {}

fn main() -> anyhow::Result<()> {
    let _cli = Cli::parse();
    anyhow::bail!(mimic::NOT_YET)
}
