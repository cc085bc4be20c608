//! The virtual studio as a camera: `sim:` renders the frame each trigger
//! asks for (the floor target under white light, a calibration board when
//! asked), `sim-rays:` gives the markers' blobs without a frame.

use mimikry_geometry::{Camera, Intrinsics, Rig};
use mimikry_sim::occlusion::Body;
use mimikry_sim::rays::rng_for;
use mimikry_sim::render::{
    Board, BoardOptions, FrameOptions, GreyImage, random_board_view, render_board, render_frame,
};
use mimikry_sim::{Motion, MotionOptions};

use super::{CaptureRequest, FrameSource, GreyView, SourceError};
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
    board: Option<GreyImage>,
    calibration_board: Option<Board>,
    frame: GreyImage,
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
        })
    }

    /// The true camera (for tests that compare an estimated pose).
    pub fn camera(&self) -> &Camera {
        &self.camera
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
                // The floor target does not move: render it once.
                if self.board.is_none() {
                    let mut rng = rng_for(self.settings.seed, 0, self.camera_index);
                    let img = render_board(
                        &self.camera,
                        &Board::FLOOR,
                        &BoardOptions::default(),
                        &mut rng,
                    )
                    .map_err(sim_err)?;
                    self.board = Some(img);
                }
                self.board.as_ref()
            }
            Lighting::Ir | Lighting::Off => {
                let markers = self
                    .motion
                    .markers_at_frame(self.motion_frame(request.frame));
                let body = Body::from_markers(&markers);
                let mut rng = rng_for(self.settings.seed, request.frame, self.camera_index);
                let options = FrameOptions {
                    sensor_noise: self.settings.sensor_noise,
                    ..FrameOptions::default()
                };
                let (img, _) = render_frame(&self.camera, &markers, &body, &options, &mut rng);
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
        let markers = self
            .motion
            .markers_at_frame(self.motion_frame(request.frame));
        let body = Body::from_markers(&markers);
        let mut rng = rng_for(self.settings.seed, request.frame, self.camera_index);
        let options = mimikry_sim::rays::RayOptions {
            noise_px: self.settings.noise_px,
            seed: self.settings.seed,
            ..Default::default()
        };
        Some(
            mimikry_sim::rays::detect(&self.camera, &markers, &body, &options, &mut rng)
                .map(|found| {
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
    fn the_sim_source_renders_markers_and_the_board() {
        let mut s = SimSource::new(&SimSettings::default()).unwrap();
        assert_eq!(s.size(), (1640, 1232));
        let markers = s.capture(&ir(5)).unwrap();
        let bright = markers.data.iter().filter(|&&v| v > 200).count();
        assert!(bright > 50, "{bright} bright pixels");
        let board = s
            .capture(&CaptureRequest {
                frame: 6,
                lighting: Lighting::White,
            })
            .unwrap();
        let white = board.data.iter().filter(|&&v| v > 180).count();
        assert!(white > 50_000, "{white} white pixels");
    }
}
