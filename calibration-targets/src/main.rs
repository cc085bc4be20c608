//! `mimikry-targets`: writes the print-ready calibration targets.

#![forbid(unsafe_code)]

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};

/// Print-ready calibration targets (SVG, exact millimetres; print at 100 %).
#[derive(Debug, Parser)]
#[command(name = "mimikry-targets", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The floor target: 11 x 8 inner corners of 121 mm on two A0 sheets.
    Floor {
        /// Directory for floor-target-sheet1.svg and floor-target-sheet2.svg.
        #[arg(long, default_value = ".")]
        out: PathBuf,
    },
    /// The intrinsic chessboard.
    Intrinsic {
        /// Inner corners, COLSxROWS.
        #[arg(long, default_value = "8x5")]
        board: String,
        /// Square side, millimetres.
        #[arg(long, default_value_t = 25.0)]
        square_mm: f64,
        /// A0, A1, A2, A3, A4 or Letter.
        #[arg(long, default_value = "A4")]
        paper: String,
        /// Directory for the SVG.
        #[arg(long, default_value = ".")]
        out: PathBuf,
    },
}

fn write(dir: &std::path::Path, sheet: &mimikry_targets::Sheet) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let path = dir.join(&sheet.file_name);
    std::fs::write(&path, &sheet.svg).with_context(|| format!("writing {}", path.display()))?;
    println!("wrote {}", path.display());
    Ok(())
}

fn main() {
    if let Err(e) = real_main(Cli::parse()) {
        eprintln!("mimikry-targets: {e:#}");
        std::process::exit(1);
    }
}

fn real_main(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Floor { out } => {
            for sheet in mimikry_targets::floor_target() {
                write(&out, &sheet)?;
            }
            Ok(())
        }
        Command::Intrinsic {
            board,
            square_mm,
            paper,
            out,
        } => {
            let (c, r) = board
                .split_once(['x', 'X'])
                .and_then(|(c, r)| Some((c.trim().parse().ok()?, r.trim().parse().ok()?)))
                .with_context(|| {
                    format!("--board: expected COLSxROWS inner corners, got {board:?}")
                })?;
            let sheet = mimikry_targets::intrinsic_board(c, r, square_mm, &paper)?;
            write(&out, &sheet)
        }
    }
}
