//! The joints CSV a replay writes (the file contract in docs/design.md).

use std::io::Write;
use std::path::{Path, PathBuf};

use mimikry_protocol::JOINT_NAMES;
use mimikry_reconstruction::FrameOutput;

use crate::OfflineError;

/// Writes the beholder's joints CSV (docs/design.md's layout: millimetres,
/// `state` and `measured` columns, empty cells for unknown joints).
#[derive(Debug)]
pub struct JointsCsvWriter {
    path: PathBuf,
    out: std::io::BufWriter<std::fs::File>,
}

impl JointsCsvWriter {
    /// Creates the file and writes the header.
    pub fn create(path: &Path) -> Result<Self, OfflineError> {
        let err = |source| OfflineError::Write {
            path: path.to_path_buf(),
            source,
        };
        let file = std::fs::File::create(path).map_err(err)?;
        let mut w = JointsCsvWriter {
            path: path.to_path_buf(),
            out: std::io::BufWriter::new(file),
        };
        let mut header = String::from("frame,time_s,state,measured");
        for name in JOINT_NAMES {
            header.push_str(&format!(",{name}_x,{name}_y,{name}_z"));
        }
        writeln!(w.out, "{header}").map_err(err)?;
        Ok(w)
    }

    /// Appends one frame.
    pub fn write(&mut self, out: &FrameOutput, time_s: f64) -> Result<(), OfflineError> {
        let measured: String = out
            .joints
            .iter()
            .map(|j| if j.measured { '1' } else { '0' })
            .collect();
        let mut line = format!("{},{time_s:.6},{},{measured}", out.frame, out.state.name());
        for j in &out.joints {
            if j.known {
                let p = j.position_m;
                line.push_str(&format!(
                    ",{:.4},{:.4},{:.4}",
                    p[0] * 1e3,
                    p[1] * 1e3,
                    p[2] * 1e3
                ));
            } else {
                line.push_str(",,,");
            }
        }
        writeln!(self.out, "{line}").map_err(|source| OfflineError::Write {
            path: self.path.clone(),
            source,
        })
    }

    /// Flushes.
    pub fn finish(mut self) -> Result<(), OfflineError> {
        self.out.flush().map_err(|source| OfflineError::Write {
            path: self.path.clone(),
            source,
        })
    }
}
