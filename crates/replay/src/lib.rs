//! Recordings in, frames and files out: the pipeline behind `beholder
//! replay` and `beholder rays-csv`, the frame source of `beholder run
//! --replay`, and the mimic's replays and exports (so no application
//! depends on another); the blobs a wand calibration reads ([`blobs`]).
//! No sockets, threads or clocks: files in, files and frames out.

#![forbid(unsafe_code)]

pub mod blobs;

use std::collections::{BTreeMap, VecDeque};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Duration;

use mimikry_body::JointMap;
use mimikry_protocol::{
    CameraPose, DebugPoint, DebugRay, DecodeLimits, JOINT_NAMES, Message, TrackingState,
};
use mimikry_reconstruction::alignment::{AlignMode, Alignment};
use mimikry_reconstruction::assembly::{AssembledFrame, Assembler};
use mimikry_reconstruction::clock::Clocks;
use mimikry_reconstruction::temporal::AlignConfig;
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

/// One assembled frame of a recording, with its trigger time.
#[derive(Debug, Clone)]
pub struct RecordedFrame {
    /// The assembled rays, brought to `instant_unix_ns` (its exposures
    /// are cleared once they are).
    pub frame: AssembledFrame,
    /// The frame's trigger time, nanoseconds since the Unix epoch (the
    /// receive time of its first message where the recording has no trigger).
    pub trigger_unix_ns: u64,
    /// The instant its rays describe (the trigger's, unless the spotters
    /// said when they exposed and alignment is on), nanoseconds since the
    /// Unix epoch on the beholder's clock.
    pub instant_unix_ns: u64,
}

/// Frames of a ray recording, assembled by frame number. Messages that do
/// not decode are counted and skipped.
#[derive(Debug)]
pub struct RecordingFrames {
    reader: Reader<std::io::BufReader<std::fs::File>>,
    assembler: Assembler,
    ready: VecDeque<AssembledFrame>,
    trigger_times: BTreeMap<u64, u64>,
    limits: DecodeLimits,
    bad_messages: u64,
    done: bool,
    camera_poses: BTreeMap<u16, CameraPose>,
    clocks: Clocks,
    alignment: Alignment,
}

impl RecordingFrames {
    /// Opens a recording.
    pub fn open(path: &Path, options: ReadOptions) -> Result<Self, RecordingError> {
        Ok(RecordingFrames {
            reader: Reader::open(path, options)?,
            assembler: Assembler::new(),
            ready: VecDeque::new(),
            trigger_times: BTreeMap::new(),
            limits: DecodeLimits::default(),
            bad_messages: 0,
            done: false,
            camera_poses: BTreeMap::new(),
            clocks: Clocks::default(),
            alignment: Alignment::new(AlignMode::default(), AlignConfig::default()),
        })
    }

    /// Brings the rays of free-running cameras to each frame's output
    /// instant in `mode` (accurate by default), with the spotters' clock
    /// offsets estimated from the recorded triggers, rays and receipt
    /// times as the live beholder does.
    pub fn with_alignment(mut self, mode: AlignMode) -> Self {
        self.alignment.set_mode(mode);
        self
    }

    /// The recording's metadata (TOML text).
    pub fn metadata(&self) -> &str {
        &self.reader.header().metadata
    }

    /// Where the recording is cut off, once the end is reached.
    pub fn truncation(&self) -> Option<Truncation> {
        self.reader.truncation()
    }

    /// The last CameraPose of each spotter read so far (a live beholder
    /// records them; simulator recordings carry their rig instead).
    pub fn camera_poses(&self) -> &BTreeMap<u16, CameraPose> {
        &self.camera_poses
    }

    /// Spotter `spotter_id`'s clock minus the beholder's at `unix_ns`, as
    /// estimated from the messages read so far, seconds.
    pub fn clock_offset_s(&self, spotter_id: u16, unix_ns: u64) -> Option<f64> {
        self.clocks.offset_s(spotter_id, unix_ns)
    }

    /// Messages that did not decode.
    pub fn bad_messages(&self) -> u64 {
        self.bad_messages
    }

    /// Rays ignored because their spotter had not registered calibrated.
    pub fn unregistered_rays(&self) -> u64 {
        self.assembler.counters().unregistered_rays
    }

    /// The next frame, in frame order.
    pub fn next_frame(&mut self) -> Result<Option<RecordedFrame>, RecordingError> {
        while self.ready.is_empty() && !self.done {
            let Some(record) = self.reader.next_record()? else {
                self.done = true;
                self.ready.extend(self.assembler.flush_through(u64::MAX));
                break;
            };
            let env = match record.decode(&self.limits) {
                Ok(env) => env,
                Err(e) => {
                    self.bad_messages += 1;
                    tracing::debug!(offset = record.offset, error = %e, "skipping a message that does not decode");
                    continue;
                }
            };
            let now = Duration::from_nanos(record.received_unix_ns);
            match env.message {
                Message::Hello(h) => self.assembler.register(env.spotter_id, h.calibrated),
                Message::CameraPose(p) => {
                    self.camera_poses.insert(env.spotter_id, p);
                }
                Message::Trigger(t) => {
                    // A new trigger closes the frames before it.
                    self.ready
                        .extend(self.assembler.flush_through(env.frame.saturating_sub(1)));
                    self.trigger_times.insert(env.frame, t.trigger_unix_ns);
                    self.assembler.open(env.frame, now);
                }
                Message::Rays(r) => {
                    self.ready
                        .extend(self.assembler.flush_through(env.frame.saturating_sub(1)));
                    let trigger = *self
                        .trigger_times
                        .entry(env.frame)
                        .or_insert(record.received_unix_ns);
                    let added = self.assembler.add_exposed(
                        env.spotter_id,
                        env.frame,
                        &r.rays,
                        r.exposure,
                        now,
                    );
                    if added == mimikry_reconstruction::assembly::Added::Accepted {
                        self.clocks.exchange(
                            env.spotter_id,
                            trigger,
                            r.captured_unix_ns,
                            env.sent_unix_ns,
                            record.received_unix_ns,
                        );
                    }
                }
                _ => {}
            }
        }
        Ok(self.ready.pop_front().map(|mut frame| {
            let trigger_unix_ns = self.trigger_times.remove(&frame.frame).unwrap_or(0);
            let clocks = &self.clocks;
            let aligned = self.alignment.align(&frame, trigger_unix_ns, |id| {
                clocks
                    .offset_s(id, trigger_unix_ns)
                    .map(|s| (s * 1e9).round() as i64)
            });
            frame.rays = aligned.rays;
            frame.exposures.clear();
            RecordedFrame {
                frame,
                trigger_unix_ns,
                instant_unix_ns: aligned.instant_unix_ns,
            }
        }))
    }
}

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
    let mut take: Vec<mimikry_body::Partial> = Vec::new();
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
            take.push(JointMap::from(out.joints).map(|j| j.measured.then(|| j.position_m.into())));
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
        let bytes =
            mimikry_export::c3d::write_c3d(&JOINT_NAMES, &take, fps).map_err(export_err(path))?;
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

#[cfg(test)]
mod tests {
    use mimikry_protocol::{CameraPose, Envelope, Hello, Message, Ray, Rays, Trigger, encode};
    use mimikry_recording::{Content, FileHeader, ReadOptions, Writer};

    use super::RecordingFrames;

    fn record(w: &mut Writer, spotter_id: u16, frame: u64, message: Message) {
        let env = Envelope {
            spotter_id,
            frame,
            sender_epoch: 1,
            sent_unix_ns: 0,
            message,
        };
        w.append(frame * 1_000_000, &encode(&env).unwrap()).unwrap();
    }

    #[test]
    fn a_live_recording_gives_its_frames_and_its_cameras() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("live.mrec");
        let header = FileHeader {
            content: Content::Rays,
            metadata: String::new(),
        };
        let mut w = Writer::create(&path, &header).unwrap();
        let hello = Hello {
            name: "cam7".into(),
            width_px: 640,
            height_px: 480,
            software_version: "0".into(),
            calibrated: true,
        };
        record(&mut w, 7, 0, Message::Hello(hello));
        let pose = CameraPose {
            name: "cam7".into(),
            width_px: 640,
            height_px: 480,
            focal_px: [500.0, 500.0],
            principal_point_px: [320.0, 240.0],
            world_from_camera_rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
            centre_m: [1.0, 2.0, 2.5],
            reprojection_rms_px: 0.2,
        };
        record(&mut w, 7, 0, Message::CameraPose(pose.clone()));
        for frame in 1..=3 {
            record(
                &mut w,
                0,
                frame,
                Message::Trigger(Trigger {
                    trigger_unix_ns: frame * 1_000_000,
                }),
            );
            let ray = Ray {
                origin_m: [1.0, 2.0, 2.5],
                direction: [0.0, 0.0, -1.0],
                distorted_px: [320.0, 240.0],
                area_px: 9,
                mean_intensity: 200.0,
            };
            let rays = Rays {
                captured_unix_ns: 0,
                exposure: None,
                rays: vec![ray],
            };
            record(&mut w, 7, frame, Message::Rays(rays));
        }
        w.sync().unwrap();
        let mut frames = RecordingFrames::open(&path, ReadOptions::default()).unwrap();
        let mut numbers = Vec::new();
        while let Some(f) = frames.next_frame().unwrap() {
            assert_eq!(f.frame.rays.len(), 1);
            numbers.push((f.frame.frame, f.trigger_unix_ns));
        }
        assert_eq!(
            numbers,
            vec![(1, 1_000_000), (2, 2_000_000), (3, 3_000_000)]
        );
        assert_eq!(frames.camera_poses().get(&7), Some(&pose));
        assert_eq!(frames.bad_messages(), 0);
    }
}
