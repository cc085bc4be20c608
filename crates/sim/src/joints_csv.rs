//! The joints CSV of docs/design.md's file contracts: `frame,time_s,head_x,...`,
//! millimetres, world frame. The beholder's output adds `state` and
//! `measured` after `time_s`; both layouts are read here.

use std::io::Write;
use std::path::Path;

use mimikry_protocol::JOINT_NAMES;
use nalgebra::Point3;

use crate::{Markers, SimError};

/// The truth header: `frame,time_s,head_x,head_y,head_z,...,right_foot_z`.
pub fn truth_header() -> String {
    let mut h = String::from("frame,time_s");
    for name in JOINT_NAMES {
        for axis in ["x", "y", "z"] {
            h.push_str(&format!(",{name}_{axis}"));
        }
    }
    h
}

/// Writes truth rows as they come.
#[derive(Debug)]
pub struct TruthWriter<W: Write> {
    out: W,
    path: String,
}

impl TruthWriter<std::io::BufWriter<std::fs::File>> {
    /// Creates `path` and writes the header.
    pub fn create(path: &Path) -> Result<Self, SimError> {
        let err = |e: std::io::Error| SimError::Output {
            path: path.display().to_string(),
            reason: e.to_string(),
        };
        let file = std::fs::File::create(path).map_err(err)?;
        let mut w = TruthWriter {
            out: std::io::BufWriter::new(file),
            path: path.display().to_string(),
        };
        writeln!(w.out, "{}", truth_header()).map_err(err)?;
        Ok(w)
    }
}

impl<W: Write> TruthWriter<W> {
    /// Appends one frame (positions in metres, written in millimetres).
    pub fn write(&mut self, frame: u64, time_s: f64, markers: &Markers) -> Result<(), SimError> {
        let mut line = format!("{frame},{time_s:.6}");
        for p in markers {
            for v in [p.x, p.y, p.z] {
                line.push_str(&format!(",{:.4}", v * 1000.0));
            }
        }
        writeln!(self.out, "{line}").map_err(|e| SimError::Output {
            path: self.path.clone(),
            reason: e.to_string(),
        })
    }

    /// Flushes the output.
    pub fn finish(mut self) -> Result<(), SimError> {
        self.out.flush().map_err(|e| SimError::Output {
            path: self.path.clone(),
            reason: e.to_string(),
        })
    }
}

/// One row of a joints CSV.
#[derive(Debug, Clone, PartialEq)]
pub struct JointsRow {
    /// Frame number.
    pub frame: u64,
    /// Time, seconds.
    pub time_s: f64,
    /// Tracking state (beholder output only).
    pub state: Option<String>,
    /// Per joint: measured this frame (beholder output only).
    pub measured: Option<[bool; 13]>,
    /// Per joint position in metres, `None` where the cells are empty.
    pub joints: [Option<Point3<f64>>; 13],
}

/// Reads a joints CSV (truth or beholder layout).
pub fn read_joints_csv(path: &Path) -> Result<Vec<JointsRow>, SimError> {
    let what = format!("joints CSV {}", path.display());
    let bad = |reason: String| SimError::Input {
        what: what.clone(),
        reason,
    };
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .from_path(path)
        .map_err(|e| bad(e.to_string()))?;
    let headers = reader.headers().map_err(|e| bad(e.to_string()))?.clone();
    let names: Vec<&str> = headers.iter().collect();
    let truth = truth_header();
    let truth_cols: Vec<&str> = truth.split(',').collect();
    let with_state = names.len() == truth_cols.len() + 2
        && names.get(2) == Some(&"state")
        && names.get(3) == Some(&"measured");
    let expected: Vec<&str> = if with_state {
        let mut v = vec!["frame", "time_s", "state", "measured"];
        v.extend_from_slice(&truth_cols[2..]);
        v
    } else {
        truth_cols.clone()
    };
    if names != expected {
        return Err(bad(format!(
            "header must be `{}` (optionally with `state,measured` after `time_s`)",
            truth
        )));
    }
    let first_joint_col = if with_state { 4 } else { 2 };
    let mut rows = Vec::new();
    for (i, record) in reader.records().enumerate() {
        let line = i + 2;
        let record = record.map_err(|e| bad(format!("line {line}: {e}")))?;
        let num = |col: usize| -> Result<Option<f64>, SimError> {
            let cell = record.get(col).unwrap_or("").trim();
            if cell.is_empty() {
                return Ok(None);
            }
            cell.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .map(Some)
                .ok_or_else(|| {
                    bad(format!(
                        "line {line}, column `{}`: not a number: {cell:?}",
                        names[col]
                    ))
                })
        };
        let frame = record
            .get(0)
            .and_then(|c| c.trim().parse::<u64>().ok())
            .ok_or_else(|| bad(format!("line {line}, column `frame`: not a frame number")))?;
        let time_s = num(1)?.ok_or_else(|| bad(format!("line {line}, column `time_s`: empty")))?;
        let (state, measured) = if with_state {
            let m = record.get(3).unwrap_or("");
            let flags: Vec<bool> = m.chars().map(|c| c == '1').collect();
            if flags.len() != 13 || !m.chars().all(|c| c == '0' || c == '1') {
                return Err(bad(format!(
                    "line {line}, column `measured`: must be 13 characters of 0/1"
                )));
            }
            let mut arr = [false; 13];
            arr.copy_from_slice(&flags);
            (Some(record.get(2).unwrap_or("").to_string()), Some(arr))
        } else {
            (None, None)
        };
        let mut joints = [None; 13];
        for (j, slot) in joints.iter_mut().enumerate() {
            let c = first_joint_col + 3 * j;
            match (num(c)?, num(c + 1)?, num(c + 2)?) {
                (Some(x), Some(y), Some(z)) => *slot = Some(Point3::new(x, y, z) / 1000.0),
                (None, None, None) => {}
                _ => {
                    return Err(bad(format!(
                        "line {line}: joint `{}` has some cells empty and some not",
                        JOINT_NAMES[j]
                    )));
                }
            }
        }
        rows.push(JointsRow {
            frame,
            time_s,
            state,
            measured,
            joints,
        });
    }
    if rows.is_empty() {
        return Err(bad("no data rows".into()));
    }
    Ok(rows)
}
