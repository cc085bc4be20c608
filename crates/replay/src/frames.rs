//! The frames of a recording, assembled as the beholder assembled them live.

use std::collections::{BTreeMap, VecDeque};
use std::path::Path;
use std::time::Duration;

use mimikry_protocol::{CameraPose, DecodeLimits, Message};
use mimikry_reconstruction::alignment::{AlignMode, Alignment};
use mimikry_reconstruction::assembly::{AssembledFrame, Assembler};
use mimikry_reconstruction::clock::Clocks;
use mimikry_reconstruction::temporal::AlignConfig;
use mimikry_recording::{ReadOptions, Reader, RecordingError, Truncation};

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
