//! Recordings in, frames and files out: the pipeline behind `beholder
//! replay` and `beholder rays-csv`, the frame source of `beholder run
//! --replay`, and the mimic's replays and exports (so no application
//! depends on another); the blobs a wand calibration reads ([`blobs`]).
//! No sockets, threads or clocks: files in, files and frames out.

#![forbid(unsafe_code)]

pub mod blobs;
mod frames;
mod joints_csv;

pub use frames::{RecordedFrame, RecordingFrames};
pub use joints_csv::JointsCsvWriter;

use std::io::Write;
use std::path::{Path, PathBuf};

#[cfg(test)]
use mimikry_body::Joint;
use mimikry_body::{JointMap, Observed};
use mimikry_protocol::{DebugPoint, DebugRay, DecodeLimits, JOINT_NAMES, Message, TrackingState};
use mimikry_reconstruction::alignment::AlignMode;
use mimikry_reconstruction::assembly::AssembledFrame;
use mimikry_reconstruction::{FrameOutput, Method, Processor, ProcessorConfig};
use mimikry_recording::{ReadOptions, Reader, RecordingError, Truncation};

/// Errors of the offline commands.
#[derive(Debug, thiserror::Error)]
pub enum OfflineError {
    /// The recording could not be read.
    #[error(transparent)]
    Recording(#[from] RecordingError),
    /// An output file could not be written.
    #[error("{path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The take cannot be exported.
    #[error("{path}: {source}")]
    Export {
        /// The file that was not written.
        path: PathBuf,
        /// Why.
        source: mimikry_export::ExportError,
    },
}

/// Files `replay` writes besides the joints CSV.
#[derive(Debug, Clone, Copy, Default)]
pub struct Exports<'a> {
    /// BVH of the solved skeleton (centimetres, the capture's frame rate).
    pub bvh: Option<&'a Path>,
    /// C3D of the 13 labelled points (millimetres; unmeasured = invalid).
    pub c3d: Option<&'a Path>,
}

/// What a replay did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReplaySummary {
    /// Frames processed.
    pub frames: u64,
    /// Frames in the Tracking state.
    pub tracked_frames: u64,
    /// First frame in the Tracking state.
    pub first_tracked_frame: Option<u64>,
    /// Messages that did not decode (skipped).
    pub bad_messages: u64,
    /// Where the recording was cut off, if it was.
    pub truncation: Option<Truncation>,
}

fn write_err(path: &Path) -> impl Fn(std::io::Error) -> OfflineError + '_ {
    move |source| OfflineError::Write {
        path: path.to_path_buf(),
        source,
    }
}

/// `beholder replay`: processes a recording as fast as possible, starting
/// model matching at the first frame, and writes the joints CSV (and, with
/// `debug_dir`, every frame's intersections); free-running cameras' rays
/// are brought to each frame's instant in `alignment`'s mode.
pub fn replay(
    recording: &Path,
    joints_csv: &Path,
    debug_dir: Option<&Path>,
    processing: &ProcessorConfig,
    (read, alignment): (ReadOptions, AlignMode),
    exports: Exports<'_>,
) -> Result<ReplaySummary, OfflineError> {
    let mut frames = RecordingFrames::open(recording, read)?.with_alignment(alignment);
    // The joints of each frame for the exports: the C3D takes the measured
    // ones, the BVH those and the placed ones.
    let mut take: Vec<Observed> = Vec::new();
    let mut triggers: Vec<u64> = Vec::new();
    let mut processor = Processor::new(*processing, Method::Production);
    processor.start_matching();
    let mut csv = JointsCsvWriter::create(joints_csv)?;
    let mut debug = match debug_dir {
        Some(dir) => {
            std::fs::create_dir_all(dir).map_err(write_err(dir))?;
            let path = dir.join("intersections.csv");
            let mut f =
                std::io::BufWriter::new(std::fs::File::create(&path).map_err(write_err(&path))?);
            writeln!(f, "frame,kind,x_mm,y_mm,z_mm,rays").map_err(write_err(&path))?;
            Some((path, f))
        }
        None => None,
    };
    let mut summary = ReplaySummary {
        frames: 0,
        tracked_frames: 0,
        first_tracked_frame: None,
        bad_messages: 0,
        truncation: None,
    };
    let mut first_trigger = None;
    while let Some(rf) = frames.next_frame()? {
        let out = processor.process(rf.frame.frame, &rf.frame.rays);
        // The instant the joints describe, after the first frame's.
        let t0 = *first_trigger.get_or_insert(rf.instant_unix_ns);
        let time_s = rf.instant_unix_ns.saturating_sub(t0) as f64 * 1e-9;
        csv.write(&out, time_s)?;
        if exports.bvh.is_some() || exports.c3d.is_some() {
            take.push(observed(&out));
            triggers.push(rf.trigger_unix_ns);
        }
        summary.frames += 1;
        if out.state == TrackingState::Tracking {
            summary.tracked_frames += 1;
            summary.first_tracked_frame.get_or_insert(out.frame);
        }
        if let Some((path, f)) = &mut debug {
            for (kind, points) in [
                ("threeway", &out.intersections.threeway),
                ("twoway", &out.intersections.twoway),
            ] {
                for p in points {
                    let x = p.position_m * 1e3;
                    writeln!(
                        f,
                        "{},{kind},{:.4},{:.4},{:.4},{}",
                        out.frame,
                        x.x,
                        x.y,
                        x.z,
                        p.rays.len()
                    )
                    .map_err(write_err(path))?;
                }
            }
        }
    }
    csv.finish()?;
    let fps = frame_rate_hz(&triggers);
    let export_err = |path: &Path| {
        let path = path.to_path_buf();
        move |source| OfflineError::Export { path, source }
    };
    if let Some(path) = exports.c3d {
        let measured: Vec<mimikry_body::Partial> = take.iter().map(|o| o.measured).collect();
        let bytes = mimikry_export::c3d::write_c3d(&JOINT_NAMES, &measured, fps)
            .map_err(export_err(path))?;
        std::fs::write(path, bytes).map_err(write_err(path))?;
    }
    if let Some(path) = exports.bvh {
        let (text, _first) =
            mimikry_export::bvh::write_bvh(&take, fps).map_err(export_err(path))?;
        std::fs::write(path, text).map_err(write_err(path))?;
    }
    if let Some((path, mut f)) = debug {
        f.flush().map_err(write_err(&path))?;
    }
    summary.bad_messages = frames.bad_messages();
    summary.truncation = frames.truncation();
    Ok(summary)
}

/// The capture's frame rate from its trigger times: the median interval
/// (60 Hz when there are too few frames to tell).
pub fn frame_rate_hz(trigger_unix_ns: &[u64]) -> f64 {
    let mut dt: Vec<u64> = trigger_unix_ns
        .windows(2)
        .filter_map(|w| w[1].checked_sub(w[0]))
        .filter(|&d| d > 0)
        .collect();
    if dt.is_empty() {
        return 60.0;
    }
    dt.sort_unstable();
    1e9 / dt[dt.len() / 2] as f64
}

/// `beholder rays-csv`: every ray of a recording as the rays CSV of
/// docs/design.md (`frame,spotter_id,ox_mm,oy_mm,oz_mm,dx,dy,dz`). Returns the
/// number of rays written.
pub fn rays_csv(
    recording: &Path,
    out_path: &Path,
    read: ReadOptions,
) -> Result<(u64, Option<Truncation>), OfflineError> {
    let mut reader = Reader::open(recording, read)?;
    let file = std::fs::File::create(out_path).map_err(write_err(out_path))?;
    let mut out = std::io::BufWriter::new(file);
    writeln!(out, "frame,spotter_id,ox_mm,oy_mm,oz_mm,dx,dy,dz").map_err(write_err(out_path))?;
    let limits = DecodeLimits::default();
    let mut n = 0;
    while let Some(record) = reader.next_record()? {
        let Ok(env) = record.decode(&limits) else {
            continue;
        };
        if let Message::Rays(r) = env.message {
            for ray in &r.rays {
                let o = ray.origin_m;
                let d = ray.direction;
                writeln!(
                    out,
                    "{},{},{:.4},{:.4},{:.4},{:.9},{:.9},{:.9}",
                    env.frame,
                    env.spotter_id,
                    o[0] * 1e3,
                    o[1] * 1e3,
                    o[2] * 1e3,
                    d[0],
                    d[1],
                    d[2]
                )
                .map_err(write_err(out_path))?;
                n += 1;
            }
        }
    }
    out.flush().map_err(write_err(out_path))?;
    Ok((n, reader.truncation()))
}

/// The Debug message of a processed frame: its intersections and the rays it
/// used, each only when asked for.
pub fn debug_message(
    out: &FrameOutput,
    frame: &AssembledFrame,
    rays: bool,
    intersections: bool,
) -> mimikry_protocol::Debug {
    let point = |p: &mimikry_reconstruction::Point| DebugPoint {
        position_m: [p.position_m.x, p.position_m.y, p.position_m.z],
        ray_count: p.rays.len() as u16,
    };
    mimikry_protocol::Debug {
        threeway: if intersections {
            out.intersections.threeway.iter().map(point).collect()
        } else {
            Vec::new()
        },
        twoway: if intersections {
            out.intersections.twoway.iter().map(point).collect()
        } else {
            Vec::new()
        },
        rays: if rays {
            frame
                .rays
                .iter()
                .map(|r| DebugRay {
                    spotter_id: r.spotter_id,
                    ray: mimikry_protocol::Ray {
                        origin_m: [r.origin_m.x, r.origin_m.y, r.origin_m.z],
                        direction: [r.direction.x, r.direction.y, r.direction.z],
                        distorted_px: [0.0, 0.0],
                        area_px: 0,
                        mean_intensity: 0.0,
                    },
                })
                .collect()
        } else {
            Vec::new()
        },
    }
}

/// A frame's joints for the skeleton (the BVH, VMC): the measured ones
/// and, while tracking, where the labeller placed the others
/// ([`mimikry_body::Observed::aimed_at`] says which of those it aims at).
pub fn observed(out: &FrameOutput) -> Observed {
    let joints = JointMap::from(out.joints);
    let tracking = out.state == TrackingState::Tracking;
    Observed {
        measured: joints.map(|j| j.measured.then(|| j.position_m.into())),
        placed: joints.map(|j| (tracking && j.known && !j.measured).then(|| j.position_m.into())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mimikry_protocol::JointSample;

    fn frame(state: TrackingState, hidden: &[Joint]) -> FrameOutput {
        FrameOutput {
            frame: 1,
            state,
            joints: std::array::from_fn(|i| JointSample {
                position_m: [i as f64, 0.0, 1.0],
                measured: Joint::from_index(i).is_some_and(|j| !hidden.contains(&j)),
                known: true,
            }),
            intersections: Default::default(),
            match_failure: None,
        }
    }

    #[test]
    fn placed_joints_go_to_the_skeleton_only_while_tracking() {
        let hidden = [Joint::Hip, Joint::LeftKnee];
        let o = observed(&frame(TrackingState::Tracking, &hidden));
        for j in Joint::ALL {
            let at = Some(nalgebra::Point3::new(j.index() as f64, 0.0, 1.0));
            let (measured, placed) = if hidden.contains(&j) {
                (None, at)
            } else {
                (at, None)
            };
            assert_eq!((o.measured[j], o.placed[j]), (measured, placed), "{j}");
        }
        let lost = observed(&frame(TrackingState::Lost, &hidden));
        assert!(Joint::ALL.iter().all(|j| lost.placed[*j].is_none()));
        assert_eq!(lost.measured, o.measured);
    }
}
