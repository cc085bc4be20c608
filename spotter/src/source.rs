//! Frame sources: one trait, three kinds (`v4l2:`, `sim:`, `file:`). The
//! rest of the spotter sees only [`FrameSource`].

use std::path::{Path, PathBuf};

use mimikry_geometry::{Camera, Intrinsics, Rig};
use mimikry_protocol::{DecodeLimits, Message};
use mimikry_recording::{ReadOptions, Reader};
use mimikry_sim::occlusion::Body;
use mimikry_sim::rays::rng_for;
use mimikry_sim::render::{
    Board, BoardOptions, FrameOptions, GreyImage, random_board_view, render_board, render_frame,
};
use mimikry_sim::{Motion, MotionOptions};

use crate::leds::Lighting;

/// Why a frame could not be had.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    /// The source spec is not `v4l2:DEVICE`, `sim:` or `file:PATH`.
    #[error("source {spec:?}: expected v4l2:/dev/videoN, sim: or file:FRAMES.mrec|DIR|GLOB")]
    Spec {
        /// What was given.
        spec: String,
    },
    /// The device cannot be used.
    #[error("camera {device}: {reason}")]
    Device {
        /// Device path.
        device: String,
        /// What went wrong.
        reason: String,
    },
    /// The virtual studio could not be set up or render.
    #[error("sim source: {reason}")]
    Sim {
        /// What went wrong.
        reason: String,
    },
    /// A recorded frame or image file is unusable.
    #[error("{path}: {reason}")]
    File {
        /// The file.
        path: String,
        /// What is wrong.
        reason: String,
    },
}

/// What a capture is for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CaptureRequest {
    /// The beholder's frame number (from the trigger).
    pub frame: u64,
    /// The lights that are on: white while estimating the pose (the floor
    /// target is what the camera should see), IR while detecting.
    pub lighting: Lighting,
}

/// A captured grey frame.
#[derive(Debug, Clone, Copy)]
pub struct Captured<'a> {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Row-major grey levels.
    pub data: &'a [u8],
}

/// A camera, real or not.
pub trait FrameSource: Send {
    /// For logs and errors.
    fn describe(&self) -> String;
    /// Frame size, pixels.
    fn size(&self) -> (u32, u32);
    /// Captures one frame.
    fn capture(&mut self, request: &CaptureRequest) -> Result<Captured<'_>, SourceError>;
    /// The blobs of the frame `request` asks for, without a frame: only the
    /// ray-level virtual studio (`sim-rays:`) knows them; every other source
    /// returns `None` and is captured and detected.
    fn detections(
        &mut self,
        _request: &CaptureRequest,
    ) -> Option<Result<Vec<mimikry_detection::Blob>, SourceError>> {
        None
    }
    /// Intrinsics the source knows by itself (the virtual camera's), if any.
    fn known_intrinsics(&self) -> Option<Intrinsics> {
        None
    }
    /// For live intrinsic calibration: the virtual studio moves a board of
    /// `cols` x `rows` inner corners in front of the camera in white-lit
    /// frames. Real cameras see whatever the user holds up; they return false.
    fn show_calibration_board(&mut self, _cols: u32, _rows: u32, _square_mm: f64) -> bool {
        false
    }
}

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

    fn capture(&mut self, request: &CaptureRequest) -> Result<Captured<'_>, SourceError> {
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
        Ok(Captured {
            width: image.width,
            height: image.height,
            data: &image.data,
        })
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

/// Reads an image file (PGM, PNG or JPEG) as 8-bit grey.
pub fn read_grey_image(path: &Path) -> Result<GreyImage, SourceError> {
    let bad = |reason: String| SourceError::File {
        path: path.display().to_string(),
        reason,
    };
    if !path.is_file() {
        return Err(bad("no such file".into()));
    }
    let image = image::ImageReader::open(path)
        .and_then(|r| r.with_guessed_format())
        .map_err(|e| bad(e.to_string()))?
        .decode()
        .map_err(|e| bad(format!("not an image it can read: {e}")))?
        .into_luma8();
    Ok(GreyImage {
        width: image.width(),
        height: image.height(),
        data: image.into_raw(),
    })
}

/// The image files a `--input` / `--images` argument names: a directory
/// (its `.pgm`, `.png`, `.jpg` files), a glob pattern, or one file; sorted.
pub fn image_paths(spec: &str) -> Result<Vec<PathBuf>, SourceError> {
    let bad = |reason: String| SourceError::File {
        path: spec.to_string(),
        reason,
    };
    let p = Path::new(spec);
    let mut paths: Vec<PathBuf> = if p.is_dir() {
        let entries = std::fs::read_dir(p).map_err(|e| bad(e.to_string()))?;
        entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                    ["pgm", "png", "jpg", "jpeg"].contains(&e.to_ascii_lowercase().as_str())
                })
            })
            .collect()
    } else if p.is_file() {
        vec![p.to_path_buf()]
    } else {
        glob::glob(spec)
            .map_err(|e| bad(format!("not a file, directory or glob pattern: {e}")))?
            .filter_map(Result::ok)
            .filter(|p| p.is_file())
            .collect()
    };
    paths.sort();
    if paths.is_empty() {
        return Err(bad("no image files found".into()));
    }
    Ok(paths)
}

enum FileKind {
    Recording {
        path: PathBuf,
        reader: Box<Reader<std::io::BufReader<std::fs::File>>>,
    },
    Images {
        paths: Vec<PathBuf>,
        next: usize,
    },
}

/// Recorded frames (`file:FRAMES.mrec`) or image files (`file:DIR` or
/// `file:GLOB`), played in order and from the start again at the end.
pub struct FileSource {
    spec: String,
    kind: FileKind,
    frame: GreyImage,
    size: (u32, u32),
    /// The frame read at opening has not been served yet.
    first_pending: bool,
}

impl std::fmt::Debug for FileSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FileSource")
            .field("spec", &self.spec)
            .field("size", &self.size)
            .finish_non_exhaustive()
    }
}

fn open_frames(path: &Path) -> Result<Box<Reader<std::io::BufReader<std::fs::File>>>, SourceError> {
    Reader::open(path, ReadOptions::default())
        .map(Box::new)
        .map_err(|e| SourceError::File {
            path: path.display().to_string(),
            reason: e.to_string(),
        })
}

impl FileSource {
    /// Opens `spec` (the part after `file:`) and reads its first frame, so
    /// the size is known and a bad file fails at start-up.
    pub fn open(spec: &str) -> Result<FileSource, SourceError> {
        let is_recording = spec.to_ascii_lowercase().ends_with(".mrec");
        let kind = if is_recording {
            let path = PathBuf::from(spec);
            let reader = open_frames(&path)?;
            FileKind::Recording { path, reader }
        } else {
            FileKind::Images {
                paths: image_paths(spec)?,
                next: 0,
            }
        };
        let mut source = FileSource {
            spec: spec.to_string(),
            kind,
            frame: GreyImage {
                width: 0,
                height: 0,
                data: Vec::new(),
            },
            size: (0, 0),
            first_pending: false,
        };
        source.advance()?;
        source.size = (source.frame.width, source.frame.height);
        // The first capture serves the frame just read.
        source.first_pending = true;
        Ok(source)
    }

    fn advance(&mut self) -> Result<(), SourceError> {
        match &mut self.kind {
            FileKind::Images { paths, next } => {
                let path = &paths[*next % paths.len()];
                *next += 1;
                self.frame = read_grey_image(path)?;
            }
            FileKind::Recording { path, reader } => {
                let bad = |reason: String| SourceError::File {
                    path: path.display().to_string(),
                    reason,
                };
                let mut restarted = false;
                loop {
                    let record = reader.next_record().map_err(|e| bad(e.to_string()))?;
                    let Some(record) = record else {
                        if restarted {
                            return Err(bad("holds no Frame records".into()));
                        }
                        restarted = true;
                        *reader = open_frames(path)?;
                        continue;
                    };
                    let limits = DecodeLimits {
                        max_payload_bytes: mimikry_protocol::HARD_MAX_PAYLOAD_BYTES,
                    };
                    let env = record.decode(&limits).map_err(|e| {
                        bad(format!(
                            "record {} at byte {}: {e}",
                            record.index + 1,
                            record.offset
                        ))
                    })?;
                    if let Message::Frame(f) = env.message {
                        if f.pixels.len() as u64 != u64::from(f.width_px) * u64::from(f.height_px) {
                            return Err(bad(format!(
                                "record {}: frame of {}x{} holds {} bytes",
                                record.index + 1,
                                f.width_px,
                                f.height_px,
                                f.pixels.len()
                            )));
                        }
                        self.frame = GreyImage {
                            width: f.width_px,
                            height: f.height_px,
                            data: f.pixels,
                        };
                        break;
                    }
                }
            }
        }
        if self.size != (0, 0) && (self.frame.width, self.frame.height) != self.size {
            return Err(SourceError::File {
                path: self.spec.clone(),
                reason: format!(
                    "frame of {}x{} among frames of {}x{}",
                    self.frame.width, self.frame.height, self.size.0, self.size.1
                ),
            });
        }
        Ok(())
    }
}

impl FrameSource for FileSource {
    fn describe(&self) -> String {
        format!("file:{}", self.spec)
    }

    fn size(&self) -> (u32, u32) {
        self.size
    }

    fn capture(&mut self, _request: &CaptureRequest) -> Result<Captured<'_>, SourceError> {
        if !std::mem::take(&mut self.first_pending) {
            self.advance()?;
        }
        Ok(Captured {
            width: self.frame.width,
            height: self.frame.height,
            data: &self.frame.data,
        })
    }
}

/// Opens the source `spec` names.
pub fn open_source(
    spec: &str,
    sim: &SimSettings,
    v4l2: &crate::v4l2::V4l2Settings,
) -> Result<Box<dyn FrameSource>, SourceError> {
    if let Some(device) = spec.strip_prefix("v4l2:") {
        Ok(Box::new(crate::v4l2::V4l2Source::open(device, v4l2)?))
    } else if let Some(camera) = spec.strip_prefix("sim-rays:") {
        let camera = if camera.is_empty() {
            sim.camera.clone()
        } else {
            camera.to_string()
        };
        Ok(Box::new(SimSource::new(&SimSettings {
            camera,
            rays_only: true,
            ..sim.clone()
        })?))
    } else if spec == "sim:" || spec == "sim" {
        Ok(Box::new(SimSource::new(sim)?))
    } else if let Some(camera) = spec.strip_prefix("sim:") {
        Ok(Box::new(SimSource::new(&SimSettings {
            camera: camera.to_string(),
            ..sim.clone()
        })?))
    } else if let Some(path) = spec.strip_prefix("file:") {
        Ok(Box::new(FileSource::open(path)?))
    } else {
        Err(SourceError::Spec {
            spec: spec.to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ir(frame: u64) -> CaptureRequest {
        CaptureRequest {
            frame,
            lighting: Lighting::Ir,
        }
    }

    fn open_err(spec: &str) -> SourceError {
        match open_source(
            spec,
            &SimSettings::default(),
            &crate::v4l2::V4l2Settings::default(),
        ) {
            Ok(s) => panic!("{spec} opened as {}", s.describe()),
            Err(e) => e,
        }
    }

    #[test]
    fn bad_specs_are_named() {
        let e = open_err("camera0");
        assert!(e.to_string().contains("\"camera0\""), "{e}");
        let e = open_err("sim:nosuchcam");
        assert!(e.to_string().contains("no camera \"nosuchcam\""), "{e}");
        let e = open_err("file:/nonexistent/*.pgm");
        assert!(e.to_string().contains("no image files"), "{e}");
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
                lighting: Lighting::White,
            })
            .unwrap();
        let white = board.data.iter().filter(|&&v| v > 180).count();
        assert!(white > 50_000, "{white} white pixels");
    }

    #[test]
    fn recorded_frames_play_in_order_and_loop() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("frames.mrec");
        let mut w = mimikry_recording::Writer::create(
            &path,
            &mimikry_recording::FileHeader {
                content: mimikry_recording::Content::Frames,
                metadata: String::new(),
            },
        )
        .unwrap();
        for k in 0..3u8 {
            let env = mimikry_protocol::Envelope {
                spotter_id: 1,
                frame: u64::from(k),
                sender_epoch: 1,
                sent_unix_ns: 0,
                message: Message::Frame(mimikry_protocol::Frame {
                    width_px: 4,
                    height_px: 2,
                    captured_unix_ns: 0,
                    pixels: vec![k; 8],
                }),
            };
            w.append(0, &mimikry_protocol::encode(&env).unwrap())
                .unwrap();
        }
        drop(w);
        let mut s = FileSource::open(path.to_str().unwrap()).unwrap();
        assert_eq!(s.size(), (4, 2));
        let seen: Vec<u8> = (0..5).map(|k| s.capture(&ir(k)).unwrap().data[0]).collect();
        assert_eq!(seen, [0, 1, 2, 0, 1]);
    }

    #[test]
    fn an_unreadable_image_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("broken.png");
        std::fs::write(&path, b"not a png").unwrap();
        let e = read_grey_image(&path).unwrap_err();
        assert!(e.to_string().contains("broken.png"), "{e}");
    }
}
