//! `spotter`: thin binary over the spotter library.

#![forbid(unsafe_code)]

use clap::Parser;

/// The Mimikry camera daemon (one per Raspberry Pi camera).
#[derive(Debug, Parser)]
#[command(name = "spotter", version, about, long_about = None)]
struct Cli {}

fn main() -> anyhow::Result<()> {
    let _cli = Cli::parse();
    anyhow::bail!(spotter::NOT_YET)
}
