//! Print-ready calibration targets as SVG at exact physical size (every
//! length in millimetres; print at 100 %, no "fit to page").
//!
//! - The floor target (docs/design.md): 12 x 9 squares of 121 mm (11 x 8 inner
//!   corners), split across two A0 portrait sheets of 6 x 9 squares each,
//!   as the thesis glued it. Inner corner (i, j) is world (121 i, 121 j);
//!   the square between corners (0,0) and (1,1) is black; world X runs to
//!   the right and Y up the sheet (seen from above, Z towards the viewer).
//!   The join edge carries alignment ticks at every square boundary and a
//!   trim line; the origin corner is marked.
//! - The intrinsic chessboard: COLS x ROWS inner corners, square size and
//!   paper as options, centred on the sheet.
//!
//! Each sheet prints its parameters and the matching spotter command line
//! in the margin.

#![forbid(unsafe_code)]

use std::fmt::Write;

/// Paper sizes, portrait, millimetres.
pub const PAPERS: [(&str, f64, f64); 6] = [
    ("A0", 841.0, 1189.0),
    ("A1", 594.0, 841.0),
    ("A2", 420.0, 594.0),
    ("A3", 297.0, 420.0),
    ("A4", 210.0, 297.0),
    ("Letter", 215.9, 279.4),
];

/// Why a target cannot be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TargetError {
    /// Unknown paper name.
    #[error("--paper: unknown paper {name:?} (known: A0, A1, A2, A3, A4, Letter)")]
    Paper {
        /// What was given.
        name: String,
    },
    /// The board does not fit on the paper with a printable margin.
    #[error(
        "a board of {width_mm:.1} x {height_mm:.1} mm does not fit on {paper} ({paper_w} x {paper_h} mm) with room for its margins"
    )]
    TooBig {
        /// Board width.
        width_mm: f64,
        /// Board height.
        height_mm: f64,
        /// Paper name.
        paper: String,
        /// Paper width.
        paper_w: f64,
        /// Paper height.
        paper_h: f64,
    },
    /// Corners or square size out of range.
    #[error("{what}: {reason}")]
    Value {
        /// The option.
        what: &'static str,
        /// What is wrong.
        reason: String,
    },
}

/// One generated sheet.
#[derive(Debug, Clone, PartialEq)]
pub struct Sheet {
    /// Suggested file name.
    pub file_name: String,
    /// The SVG document.
    pub svg: String,
}

fn paper(name: &str) -> Result<(f64, f64), TargetError> {
    PAPERS
        .iter()
        .find(|p| p.0.eq_ignore_ascii_case(name))
        .map(|p| (p.1, p.2))
        .ok_or_else(|| TargetError::Paper {
            name: name.to_string(),
        })
}

fn svg_open(w: f64, h: f64, title: &str) -> String {
    format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n\
         <svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}mm\" height=\"{h}mm\" viewBox=\"0 0 {w} {h}\">\n\
         <title>{title}</title>\n\
         <rect class=\"paper\" x=\"0\" y=\"0\" width=\"{w}\" height=\"{h}\" fill=\"#ffffff\"/>\n"
    )
}

fn text(out: &mut String, x: f64, y: f64, size: f64, s: &str) {
    let _ = writeln!(
        out,
        "<text x=\"{x:.2}\" y=\"{y:.2}\" font-family=\"sans-serif\" font-size=\"{size}\" fill=\"#000000\">{s}</text>"
    );
}

fn square(out: &mut String, x: f64, y: f64, s: f64) {
    let _ = writeln!(
        out,
        "<rect class=\"black\" x=\"{x:.3}\" y=\"{y:.3}\" width=\"{s:.3}\" height=\"{s:.3}\" fill=\"#000000\"/>"
    );
}

/// The floor target's square size, millimetres.
pub const FLOOR_SQUARE_MM: f64 = 121.0;

/// The floor target: two A0 sheets.
pub fn floor_target() -> Vec<Sheet> {
    let (pw, ph) = (841.0, 1189.0);
    let s = FLOOR_SQUARE_MM;
    // Squares: columns c = -1..=10, rows r = -1..=7 around the inner corners;
    // sheet 1 holds columns -1..=4, sheet 2 columns 5..=10.
    let board_h = 9.0 * s;
    let top = (ph - board_h) / 2.0;
    let mut sheets = Vec::new();
    for sheet in 0..2i32 {
        let mut out = svg_open(
            pw,
            ph,
            &format!("Mimikry floor target, sheet {} of 2", sheet + 1),
        );
        // Sheet 1's squares end at its right edge's join line; sheet 2's
        // start at its left one; both 57.5 mm from the paper's edge.
        let left = (pw - 6.0 * s) / 2.0;
        let first_col = -1 + 6 * sheet;
        for k in 0..6 {
            let c = first_col + k;
            for r in -1..=7 {
                if (c + r).rem_euclid(2) == 0 {
                    let x = left + f64::from(k) * s;
                    // World Y up the sheet: row r's top edge at y of row r + 1.
                    let y = top + (7.0 - f64::from(r)) * s;
                    square(&mut out, x, y, s);
                }
            }
        }
        // Join edge: trim line and ticks at every square boundary.
        let join_x = if sheet == 0 { left + 6.0 * s } else { left };
        let _ = writeln!(
            out,
            "<line class=\"trim\" x1=\"{join_x:.3}\" y1=\"{:.3}\" x2=\"{join_x:.3}\" y2=\"{:.3}\" stroke=\"#000000\" stroke-width=\"0.2\" stroke-dasharray=\"4 3\"/>",
            top - 30.0,
            top + board_h + 30.0
        );
        for r in 0..=9 {
            let y = top + f64::from(r) * s;
            let (x1, x2) = if sheet == 0 {
                (join_x, join_x + 15.0)
            } else {
                (join_x - 15.0, join_x)
            };
            let _ = writeln!(
                out,
                "<line class=\"tick\" x1=\"{x1:.3}\" y1=\"{y:.3}\" x2=\"{x2:.3}\" y2=\"{y:.3}\" stroke=\"#000000\" stroke-width=\"0.3\"/>"
            );
        }
        if sheet == 0 {
            // The origin: inner corner (0, 0), one square in from the lower left.
            let (ox, oy) = (left + s, top + 8.0 * s);
            let _ = writeln!(
                out,
                "<circle class=\"origin\" cx=\"{ox:.3}\" cy=\"{oy:.3}\" r=\"6\" fill=\"none\" stroke=\"#d00000\" stroke-width=\"1\"/>"
            );
            text(
                &mut out,
                ox - 40.0,
                oy + s + 12.0,
                7.0,
                "origin (0, 0): X to the right, Y up the sheet",
            );
        }
        let lines = [
            format!(
                "Mimikry floor target, sheet {} of 2 ({}): 12 x 9 squares of {s:.1} mm = 11 x 8 inner corners; print on A0 portrait at 100 %.",
                sheet + 1,
                if sheet == 0 { "origin side, glue its right edge to sheet 2" } else { "glue its left edge to sheet 1" }
            ),
            format!("Check: the ruler below is exactly 100 mm; a square is {s:.1} mm. Trim along the dashed line, match the ticks, tape from behind."),
            "spotter estimate-pose --image board.png --intrinsics cam.yaml --board 11x8 --square-mm 121 --out pose.toml".into(),
        ];
        // Three lines of 7 mm type in the 50 mm above the squares.
        for (i, l) in lines.iter().enumerate() {
            text(&mut out, 20.0, 14.0 + 10.0 * i as f64, 7.0, l);
        }
        ruler(&mut out, 20.0, ph - 12.0);
        out.push_str("</svg>\n");
        sheets.push(Sheet {
            file_name: format!("floor-target-sheet{}.svg", sheet + 1),
            svg: out,
        });
    }
    sheets
}

/// A 100 mm check ruler with 10 mm ticks.
fn ruler(out: &mut String, x: f64, y: f64) {
    let _ = writeln!(
        out,
        "<line class=\"ruler\" x1=\"{x:.3}\" y1=\"{y:.3}\" x2=\"{:.3}\" y2=\"{y:.3}\" stroke=\"#000000\" stroke-width=\"0.3\"/>",
        x + 100.0
    );
    for k in 0..=10 {
        let tx = x + 10.0 * f64::from(k);
        let _ = writeln!(
            out,
            "<line class=\"ruler-tick\" x1=\"{tx:.3}\" y1=\"{y:.3}\" x2=\"{tx:.3}\" y2=\"{:.3}\" stroke=\"#000000\" stroke-width=\"0.3\"/>",
            y - if k % 5 == 0 { 5.0 } else { 3.0 }
        );
    }
    text(out, x + 105.0, y, 6.0, "100 mm");
}

/// The intrinsic chessboard: `cols` x `rows` inner corners of `square_mm`
/// on `paper`, centred.
pub fn intrinsic_board(
    cols: u32,
    rows: u32,
    square_mm: f64,
    paper_name: &str,
) -> Result<Sheet, TargetError> {
    if !(2..=64).contains(&cols) || !(2..=64).contains(&rows) {
        return Err(TargetError::Value {
            what: "--board",
            reason: format!("inner corners must be 2..=64 each, got {cols}x{rows}"),
        });
    }
    if !(square_mm.is_finite() && square_mm > 0.0) {
        return Err(TargetError::Value {
            what: "--square-mm",
            reason: format!("must be a positive length, got {square_mm}"),
        });
    }
    let (pw, ph) = paper(paper_name)?;
    let (bw, bh) = (
        f64::from(cols + 1) * square_mm,
        f64::from(rows + 1) * square_mm,
    );
    // Landscape when the board is wider than tall.
    let (pw, ph) = if bw > bh { (ph, pw) } else { (pw, ph) };
    // 10 mm side margins; 28 mm above for the text, 18 mm below for the ruler.
    if bw > pw - 20.0 || bh > ph - 46.0 {
        return Err(TargetError::TooBig {
            width_mm: bw,
            height_mm: bh,
            paper: paper_name.to_string(),
            paper_w: pw.min(ph),
            paper_h: pw.max(ph),
        });
    }
    let mut out = svg_open(pw, ph, "Mimikry intrinsic calibration board");
    let (left, top) = ((pw - bw) / 2.0, ((ph - bh) / 2.0).max(28.0));
    for c in 0..=cols {
        for r in 0..=rows {
            if (c + r) % 2 == 0 {
                square(
                    &mut out,
                    left + f64::from(c) * square_mm,
                    top + f64::from(r) * square_mm,
                    square_mm,
                );
            }
        }
    }
    let lines = [
        format!(
            "Mimikry intrinsic calibration board: {} x {} squares of {square_mm:.1} mm = {cols} x {rows} inner corners; print at 100 % on {paper_name}, glue flat.",
            cols + 1,
            rows + 1
        ),
        format!(
            "spotter calibrate-intrinsics --board {cols}x{rows} --square-mm {square_mm} --out cam.yaml"
        ),
    ];
    for (i, l) in lines.iter().enumerate() {
        text(&mut out, 10.0, 12.0 + 7.0 * i as f64, 4.0, l);
    }
    ruler(&mut out, 10.0, ph - 12.0);
    out.push_str("</svg>\n");
    Ok(Sheet {
        file_name: format!("intrinsic-board-{cols}x{rows}-{square_mm}mm-{paper_name}.svg"),
        svg: out,
    })
}
