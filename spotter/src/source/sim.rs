//! The virtual studio as a camera: `sim:` renders the frame each trigger
//! asks for (the floor target under white light, a calibration board when
//! asked), `sim-rays:` gives the markers' blobs without a frame.
//!
//! With `timing = "pi-v2"` or `"global-shutter"` the camera runs free
//! ([`mimikry_sim::timing`]): at its own rate (`camera_fps`) and phase (from
//! the seed and the camera), each trigger gets its newest frame complete
//! 2 ms before it, each marker where it was at its row's mid-exposure, and
//! the frame's exposure stamped on the trigger's clock (the Rays'
//! exposure), as a Pi camera's would be. The studio's time is the
//! trigger's frame number over `fps`; the trigger's send time ties it to
//! the wall clock. `triggered` (the default) shows every camera the
//! trigger's instant.

use mimikry_geometry::{Camera, Intrinsics, Rig};
use mimikry_sim::occlusion::Body;
use mimikry_sim::rays::rng_for;
use mimikry_sim::render::{
    Board, BoardOptions, FrameOptions, GreyImage, random_board_view, render_board, render_frame,
};
use mimikry_sim::{Motion, MotionOptions};

use mimikry_sim::rays::DETECTION_S;
use mimikry_sim::timing::{CameraTiming, detect_timed, free_running, markers_as_exposed};

use super::{CaptureRequest, FrameSource, FrameTime, GreyView, SourceError};
use crate::leds::Lighting;

/// Settings of the `sim:` source.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimSettings {
    /// Rig file or `builtin:ring4|ring6|ring8`.
    pub rig: String,
    /// Which camera of the rig this spotter is.
    pub camera: String,
    /// `builtin:NAME`, a BVH clip or a joints CSV.
    pub motion: String,
    /// Motion frames per second (the beholder's trigger rate, so frame N is
    /// at N / fps seconds).
    pub fps: f64,
    /// Frames of T-pose before the motion.
    pub tpose_frames: u32,
    /// Seed of the sensor noise.
    pub seed: u64,
    /// Sensor noise, grey levels (standard deviation).
    pub sensor_noise: f64,
    /// Start the take again (with its T-pose) after its last frame, so a
    /// live studio always comes back to a T-pose to match.
    pub loop_motion: bool,
    /// Ray level: the markers' pixels come from the simulation, not from a
    /// rendered frame (`sim-rays:`; the floor target is still rendered for
    /// the pose).
    pub rays_only: bool,
    /// Blob-centre noise of the ray level, pixels (standard deviation).
    pub noise_px: f64,
    /// Camera timing: `triggered` (every frame at the trigger's instant),
    /// `pi-v2` (free-running, 23.3 ms rolling-shutter readout, 1 ms
    /// exposure: at most 41 frames a second) or `global-shutter`
    /// (free-running, 1 ms exposure).
    pub timing: String,
    /// A free-running camera's frames per second (0: `fps`).
    pub camera_fps: f64,
    /// The take's start on the trigger's clock, Unix nanoseconds: each
    /// trigger shows the take at its own instant since then, so a restarted
    /// beholder, whose frame numbers start again, does not send the actor
    /// back to its T-pose (as a real actor does not go back). 0: the take
    /// follows the trigger's frame number.
    pub take_start_unix_ns: u64,
    /// A camera knocked or drifting after its pose was taken (`[sim.bump]`:
    /// `camera`, `at_s` of the take, `over_s`, `tilt_deg`, `shift_mm`):
    /// from then on the named camera sees from the moved pose while the
    /// spotter keeps the pose it estimated.
    pub bump: mimikry_sim::bump::Bump,
}

impl Default for SimSettings {
    /// ring6 camera `cam1`, the walk, 60 fps, two seconds of T-pose, noise 2,
    /// looped.
    fn default() -> Self {
        SimSettings {
            rig: "builtin:ring6".into(),
            camera: "cam1".into(),
            motion: "builtin:walk".into(),
            fps: 60.0,
            tpose_frames: 120,
            seed: 1,
            sensor_noise: 2.0,
            loop_motion: true,
            rays_only: false,
            noise_px: 0.2,
            timing: "triggered".into(),
            camera_fps: 0.0,
            take_start_unix_ns: 0,
            bump: mimikry_sim::bump::Bump::default(),
        }
    }
}

/// The virtual studio as a camera: renders the frame each trigger asks for.
#[derive(Debug)]
pub struct SimSource {
    camera: Camera,
    camera_index: usize,
    motion: Motion,
    settings: SimSettings,
    /// The floor target as rendered, and how much of the bump had happened.
    board: Option<(f64, GreyImage)>,
    calibration_board: Option<Board>,
    frame: GreyImage,
    /// A free-running camera's timing.
    timing: Option<CameraTiming>,
    /// When the last frame given was exposed (free-running cameras).
    time: Option<FrameTime>,
}

impl SimSource {
    /// Loads the rig and the motion.
    pub fn new(settings: &SimSettings) -> Result<SimSource, SourceError> {
        let sim = |reason: String| SourceError::Sim { reason };
        let rig = Rig::load(&settings.rig).map_err(|e| sim(e.to_string()))?;
        let camera_index = rig
            .cameras()
            .iter()
            .position(|c| c.name == settings.camera)
            .ok_or_else(|| {
                sim(format!(
                    "rig {} has no camera {:?} (it has {})",
                    rig.source_name,
                    settings.camera,
                    rig.cameras()
                        .iter()
                        .map(|c| c.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ))
            })?;
        let camera = rig.cameras()[camera_index].clone();
        let options = MotionOptions {
            fps: settings.fps,
            tpose_frames: settings.tpose_frames,
            ..MotionOptions::default()
        };
        let motion =
            Motion::load(&settings.motion, None, options).map_err(|e| sim(e.to_string()))?;
        let rate_hz = if settings.camera_fps > 0.0 {
            settings.camera_fps
        } else {
            settings.fps
        };
        let timing = free_running(
            &settings.timing,
            1,
            rate_hz,
            0.0,
            0.0,
            settings.seed.wrapping_add(camera_index as u64),
        )
        .map_err(|e| sim(format!("sim.timing: {e}")))?
        .into_iter()
        .next()
        .filter(|_| settings.timing != "triggered");
        Ok(SimSource {
            camera,
            camera_index,
            motion,
            settings: settings.clone(),
            board: None,
            calibration_board: None,
            frame: GreyImage {
                width: 0,
                height: 0,
                data: Vec::new(),
            },
            timing,
            time: None,
        })
    }

    /// A free-running camera's newest frame for `request`: its number, its
    /// timing in the motion's time (the loop taken out), and when it was
    /// exposed on the trigger's clock. `None`: triggered, or no trigger.
    fn free_frame(&self, request: &CaptureRequest) -> Option<(u64, CameraTiming, FrameTime)> {
        let timing = self.timing?;
        if request.trigger_unix_ns == 0 {
            return None;
        }
        let fps = self.settings.fps;
        let t_s = self.take_time_s(request);
        let done_s = timing.readout_s + timing.exposure_s + DETECTION_S;
        let k = ((t_s - done_s - timing.phase_s) * timing.rate_hz)
            .floor()
            .max(0.0) as u64;
        let start_s = timing.frame_start_s(k);
        let take_frame = (t_s * fps).round() as u64;
        let loops = (take_frame - self.motion_frame(take_frame)) as f64 / fps;
        let in_motion = CameraTiming {
            phase_s: timing.phase_s - loops,
            ..timing
        };
        let start_of_frame_ns = request.trigger_unix_ns as i128
            - ((t_s - start_s - timing.exposure_s) * 1e9).round() as i128;
        let time = FrameTime {
            sensor_unix_ns: u64::try_from(start_of_frame_ns).ok(),
            exposure_us: Some((timing.exposure_s * 1e6).round() as u32),
            readout_us: Some((timing.readout_s * 1e6).round() as u32),
            sequence: Some(k),
            ..FrameTime::default()
        };
        Some((k, in_motion, time))
    }

    /// The take's time trigger `request` shows, seconds: its frame number
    /// over `fps`, or with `take_start_unix_ns` its instant since then.
    fn take_time_s(&self, request: &CaptureRequest) -> f64 {
        let start = self.settings.take_start_unix_ns;
        if start > 0 && request.trigger_unix_ns > 0 {
            request.trigger_unix_ns.saturating_sub(start) as f64 * 1e-9
        } else {
            request.frame as f64 / self.settings.fps
        }
    }

    /// The take's frame trigger `request` shows.
    fn take_frame(&self, request: &CaptureRequest) -> u64 {
        (self.take_time_s(request) * self.settings.fps).round() as u64
    }

    /// The true camera (for tests that compare an estimated pose).
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// The camera as it truly is for `request` (moved by the bump).
    fn camera_for(&self, request: &CaptureRequest) -> Camera {
        self.settings
            .bump
            .camera_at(&self.camera, self.take_time_s(request))
    }

    /// The motion's frame shown at trigger `frame`.
    pub fn motion_frame(&self, frame: u64) -> u64 {
        if self.settings.loop_motion {
            frame % self.motion.natural_frames().max(1)
        } else {
            frame
        }
    }
}

impl FrameSource for SimSource {
    fn describe(&self) -> String {
        format!(
            "{} camera {} of {}, motion {}",
            if self.settings.rays_only {
                "sim-rays:"
            } else {
                "sim:"
            },
            self.settings.camera,
            self.settings.rig,
            self.settings.motion
        )
    }

    fn size(&self) -> (u32, u32) {
        (
            self.camera.intrinsics.width_px,
            self.camera.intrinsics.height_px,
        )
    }

    fn capture(&mut self, request: &CaptureRequest) -> Result<GreyView<'_>, SourceError> {
        let sim_err = |e: mimikry_geometry::GeometryError| SourceError::Sim {
            reason: e.to_string(),
        };
        let image = match request.lighting {
            Lighting::White if self.calibration_board.is_some() => {
                let board = self.calibration_board.unwrap_or(Board::FLOOR);
                let mut rng = rng_for(self.settings.seed, request.frame, self.camera_index);
                let view = random_board_view(&self.camera, &board, &mut rng).ok_or_else(|| {
                    SourceError::Sim {
                        reason: "the calibration board does not fit into the image".into(),
                    }
                })?;
                self.frame = render_board(&view, &board, &BoardOptions::default(), &mut rng)
                    .map_err(sim_err)?;
                Some(&self.frame)
            }
            Lighting::White => {
                // The floor target does not move: render it once, and
                // again when the camera has moved since.
                let share = self.settings.bump.share_at(self.take_time_s(request));
                if self.board.as_ref().is_none_or(|(s, _)| *s != share) {
                    let mut rng = rng_for(self.settings.seed, 0, self.camera_index);
                    let img = render_board(
                        &self.camera_for(request),
                        &Board::FLOOR,
                        &BoardOptions::default(),
                        &mut rng,
                    )
                    .map_err(sim_err)?;
                    self.board = Some((share, img));
                }
                self.board.as_ref().map(|(_, img)| img)
            }
            Lighting::Ir | Lighting::Off => {
                let camera = self.camera_for(request);
                let (markers, body, key) = match self.free_frame(request) {
                    Some((k, timing, time)) => {
                        let (markers, body) = markers_as_exposed(&camera, &self.motion, &timing, k)
                            .map_err(|e| SourceError::Sim {
                                reason: e.to_string(),
                            })?;
                        self.time = Some(time);
                        (markers, body, k)
                    }
                    None => {
                        let markers = self
                            .motion
                            .markers_at_frame(self.motion_frame(self.take_frame(request)));
                        (markers, Body::from_markers(&markers), request.frame)
                    }
                };
                let mut rng = rng_for(self.settings.seed, key, self.camera_index);
                let options = FrameOptions {
                    sensor_noise: self.settings.sensor_noise,
                    ..FrameOptions::default()
                };
                let (img, _) = render_frame(&camera, &markers, &body, &options, &mut rng);
                self.frame = img;
                Some(&self.frame)
            }
        };
        let image = image.ok_or_else(|| SourceError::Sim {
            reason: "no frame rendered".into(),
        })?;
        Ok(image.view())
    }

    fn detections(
        &mut self,
        request: &CaptureRequest,
    ) -> Option<Result<Vec<mimikry_detection::Blob>, SourceError>> {
        if !self.settings.rays_only || request.lighting == Lighting::White {
            return None;
        }
        let options = mimikry_sim::rays::RayOptions {
            noise_px: self.settings.noise_px,
            seed: self.settings.seed,
            ..Default::default()
        };
        let camera = self.camera_for(request);
        let found = match self.free_frame(request) {
            Some((k, timing, time)) => {
                self.time = Some(time);
                let mut rng = rng_for(self.settings.seed, k, self.camera_index);
                detect_timed(&camera, &self.motion, &timing, k, &options, &mut rng)
                    .map(|f| f.detections.into_iter().map(|d| d.detection).collect())
            }
            None => {
                let markers = self
                    .motion
                    .markers_at_frame(self.motion_frame(self.take_frame(request)));
                let body = Body::from_markers(&markers);
                let mut rng = rng_for(self.settings.seed, request.frame, self.camera_index);
                mimikry_sim::rays::detect(&camera, &markers, &body, &options, &mut rng)
            }
        };
        Some(
            found
                .map(|found: Vec<mimikry_sim::rays::Detection>| {
                    found
                        .iter()
                        .map(|d| mimikry_detection::Blob {
                            centre: d.distorted_px,
                            area_px: (std::f64::consts::PI * d.radius_px * d.radius_px).max(1.0)
                                as u32,
                            mean_intensity: 255.0,
                        })
                        .collect()
                })
                .map_err(|e| SourceError::Sim {
                    reason: e.to_string(),
                }),
        )
    }

    fn known_intrinsics(&self) -> Option<Intrinsics> {
        Some(self.camera.intrinsics)
    }

    fn frame_time(&self) -> Option<FrameTime> {
        self.time.clone()
    }

    fn show_calibration_board(&mut self, cols: u32, rows: u32, square_mm: f64) -> bool {
        self.calibration_board = Some(Board {
            cols,
            rows,
            square_m: square_mm / 1000.0,
        });
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::source::ir;

    #[test]
    fn a_free_running_sim_camera_stamps_its_newest_frame() {
        let settings = SimSettings {
            rays_only: true,
            timing: "pi-v2".into(),
            camera_fps: 40.0,
            ..SimSettings::default()
        };
        let mut s = SimSource::new(&settings).unwrap();
        let trigger_ns = |frame: u64| 1_800_000_000_000_000_000 + frame * 16_666_667;
        let mut seen = Vec::new();
        for frame in 300..306 {
            let request = CaptureRequest {
                trigger_unix_ns: trigger_ns(frame),
                ..ir(frame)
            };
            let blobs = s.detections(&request).unwrap().unwrap();
            assert!(blobs.len() >= 5, "{}", blobs.len());
            let e = s.frame_time().unwrap().exposure(1232).unwrap();
            // Complete (readout, exposure, 2 ms of detection) before the
            // trigger, and at most a camera period earlier than that.
            let lag_s = (trigger_ns(frame) - e.start_unix_ns) as f64 * 1e-9;
            let done_s = 0.02329 + 0.001 + 0.002;
            assert!((done_s..done_s + 0.025 + 1e-6).contains(&lag_s), "{lag_s}");
            assert_eq!((e.exposure_ns, e.readout_ns), (1_000_000, 23_289_000));
            seen.push(e.camera_frame);
        }
        // 40 camera frames a second against 60 triggers: some come twice.
        assert!(seen.windows(2).all(|w| w[1] == w[0] || w[1] == w[0] + 1));
        assert!(seen.windows(2).any(|w| w[1] == w[0]), "{seen:?}");
        // A bad timing is named.
        let bad = SimSettings {
            timing: "pi-v3".into(),
            ..SimSettings::default()
        };
        let e = SimSource::new(&bad).unwrap_err().to_string();
        assert!(e.contains("sim.timing") && e.contains("pi-v3"), "{e}");
        let fast = SimSettings {
            timing: "pi-v2".into(),
            camera_fps: 60.0,
            ..SimSettings::default()
        };
        let e = SimSource::new(&fast).unwrap_err().to_string();
        assert!(e.contains("at most 41"), "{e}");
    }

    #[test]
    fn on_the_take_clock_a_trigger_shows_its_instant_not_its_number() {
        let start_ns = 1_800_000_000_000_000_000;
        let settings = SimSettings {
            rays_only: true,
            take_start_unix_ns: start_ns,
            ..SimSettings::default()
        };
        let mut on_clock = SimSource::new(&settings).unwrap();
        let mut by_number = SimSource::new(&SimSettings {
            rays_only: true,
            ..SimSettings::default()
        })
        .unwrap();
        // A restarted beholder's trigger 3, sent 5 s into the take, shows
        // what trigger 300 (5 s at 60 fps) shows by number.
        let late = CaptureRequest {
            trigger_unix_ns: start_ns + 5_000_000_000,
            ..ir(3)
        };
        let centres = |blobs: Vec<mimikry_detection::Blob>| {
            let mut c: Vec<(i64, i64)> = blobs
                .iter()
                .map(|b| {
                    (
                        (b.centre.x * 10.0).round() as i64,
                        (b.centre.y * 10.0).round() as i64,
                    )
                })
                .collect();
            c.sort_unstable();
            c
        };
        let seen = centres(on_clock.detections(&late).unwrap().unwrap());
        let at_300 = centres(by_number.detections(&ir(300)).unwrap().unwrap());
        let at_3 = centres(by_number.detections(&ir(3)).unwrap().unwrap());
        assert_eq!(seen.len(), at_300.len());
        assert_ne!(seen, at_3, "the take did not start again");
        // The same markers, up to the pixel noise (its seed is the trigger).
        for (a, b) in seen.iter().zip(&at_300) {
            assert!(
                (a.0 - b.0).abs() <= 20 && (a.1 - b.1).abs() <= 20,
                "{a:?} {b:?}"
            );
        }
    }

    #[test]
    fn the_sim_source_renders_markers_and_the_board() {
        let mut s = SimSource::new(&SimSettings::default()).unwrap();
        assert_eq!(s.size(), (1640, 1232));
        let markers = s.capture(&ir(5)).unwrap();
        let bright = markers.data.iter().filter(|&&v| v > 200).count();
        assert!(bright > 50, "{bright} bright pixels");
        let board = s
            .capture(&CaptureRequest {
                frame: 6,
                trigger_unix_ns: 0,
                lighting: Lighting::White,
            })
            .unwrap();
        let white = board.data.iter().filter(|&&v| v > 180).count();
        assert!(white > 50_000, "{white} white pixels");
    }
}
