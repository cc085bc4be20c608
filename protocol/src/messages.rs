//! Payload types. Units: metres and unit vectors in the world frame (Z up),
//! distorted pixels with the origin at the centre of the top-left pixel,
//! nanoseconds since the Unix epoch for wall-clock times.

use serde::{Deserialize, Serialize};

#[cfg(test)]
use proptest_derive::Arbitrary;

use crate::MessageKind;

/// Number of joints of the humanoid model.
pub const JOINT_COUNT: usize = 13;

/// The joint names, in the fixed order every message and file uses
/// (`mimikry_body::Joint` is the typed joint; its index is its place here).
pub const JOINT_NAMES: [&str; JOINT_COUNT] = [
    "head",
    "chest",
    "hip",
    "left_shoulder",
    "left_elbow",
    "left_hand",
    "right_shoulder",
    "right_elbow",
    "right_hand",
    "left_knee",
    "left_foot",
    "right_knee",
    "right_foot",
];

/// A spotter registers (sent at start and whenever the beholder's epoch changes).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(Arbitrary))]
pub struct Hello {
    /// Human-readable camera name, e.g. `cam1`.
    pub name: String,
    /// Image width in pixels.
    pub width_px: u32,
    /// Image height in pixels.
    pub height_px: u32,
    /// The spotter's software version (semver text).
    pub software_version: String,
    /// Whether the spotter has a pose and therefore sends world rays.
    pub calibrated: bool,
}

/// One ray from a detected blob.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(Arbitrary))]
pub struct Ray {
    /// Camera centre in the world frame, metres.
    pub origin_m: [f64; 3],
    /// Unit direction in the world frame.
    pub direction: [f64; 3],
    /// Blob centre in the distorted image, pixels.
    pub distorted_px: [f32; 2],
    /// Blob area, pixels.
    pub area_px: u32,
    /// Mean brightness of the blob's pixels, 0..255.
    pub mean_intensity: f32,
}

/// All rays one spotter found in one frame (the frame number is in the header).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(Arbitrary))]
pub struct Rays {
    /// When the spotter took the trigger up and started its capture, on
    /// its clock, nanoseconds since the Unix epoch (the beholder's clock
    /// offset estimate uses it with the trigger's and the header's times).
    pub captured_unix_ns: u64,
    /// The rays, in no particular order.
    pub rays: Vec<Ray>,
    /// When the frame was exposed, where the camera says (`None`: it does
    /// not, and the frame counts as exposed at the trigger's instant).
    pub exposure: Option<Exposure>,
}

/// When a camera frame was exposed, row by row: row `r` of `rows_px`
/// starts exposing at `start_unix_ns + r / rows_px * readout_ns` and is
/// exposed for `exposure_ns`, so a blob on row `r` shows where its marker
/// was at that row's mid-exposure.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(test, derive(Arbitrary))]
pub struct Exposure {
    /// The first row's exposure start on the spotter's clock, nanoseconds
    /// since the Unix epoch.
    pub start_unix_ns: u64,
    /// Each row's exposure time, nanoseconds.
    pub exposure_ns: u32,
    /// Rolling-shutter readout: the last row starts this long after the
    /// first, nanoseconds (0: a global shutter).
    pub readout_ns: u32,
    /// Rows of the frame, pixels (the rows the readout spans).
    pub rows_px: u32,
    /// The camera's own frame counter (sequence number), for telling a new
    /// frame from one given again.
    pub camera_frame: u64,
}

/// Protocol version 1's Rays (old recordings): no exposure.
#[derive(Debug, Clone, Deserialize)]
pub(crate) struct RaysV1 {
    captured_unix_ns: u64,
    rays: Vec<Ray>,
}

impl From<RaysV1> for Rays {
    fn from(v1: RaysV1) -> Rays {
        Rays {
            captured_unix_ns: v1.captured_unix_ns,
            rays: v1.rays,
            exposure: None,
        }
    }
}

/// Beholder -> spotters: capture the frame in the header now.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(test, derive(Arbitrary))]
pub struct Trigger {
    /// When the beholder issued the trigger, nanoseconds since the Unix epoch.
    /// Carried through to the Joints message so latency can be measured.
    pub trigger_unix_ns: u64,
}

/// What a camera preview stream shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(test, derive(Arbitrary))]
pub enum ImageMode {
    /// No stream (the default; costs nothing).
    Off,
    /// The grey camera frame.
    Grey,
    /// The frame after binarisation at the current threshold.
    Binarised,
}

/// What a recording holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(test, derive(Arbitrary))]
pub enum RecordingKind {
    /// Ray messages (beholder).
    Rays,
    /// Raw camera frames (spotters).
    Frames,
}

/// The actions a command can ask for.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(Arbitrary))]
pub enum CommandAction {
    /// Estimate the camera pose from the floor target.
    EstimatePose,
    /// Start model matching (the actor stands in a T-pose).
    MatchModel,
    /// Set the binarisation threshold, within [`crate::THRESHOLD_RANGE`]
    /// (1..=255; a spotter refuses 0, which makes every pixel bright).
    SetThreshold {
        /// Grey level; pixels at or above it are bright.
        threshold: u8,
    },
    /// Configure the JPEG preview stream.
    ImageStream {
        /// What to stream.
        mode: ImageMode,
        /// JPEG quality, 1..100.
        jpeg_quality: u8,
        /// Most previews per second.
        max_rate_hz: f32,
        /// Downscale factor (1 = full size, 4 = a quarter of each side).
        downscale: u8,
    },
    /// Switch the debug data on or off (nothing is sent for a layer that is off).
    DebugData {
        /// Send the frame's rays.
        rays: bool,
        /// Send threeway and twoway intersections.
        intersections: bool,
        /// Send camera poses.
        cameras: bool,
    },
    /// Start recording into the receiver's configured directory.
    StartRecording {
        /// What to record.
        what: RecordingKind,
    },
    /// Stop a recording.
    StopRecording {
        /// Which recording.
        what: RecordingKind,
    },
    /// Shut the whole system down.
    Shutdown,
    /// Beholder: bring the cameras' rays to one instant this way from now on.
    SetAlignment {
        /// The mode.
        mode: AlignMode,
    },
    /// Spotters: a wand calibration starts (`on`) or ends. A spotter
    /// without a pose then detects and sends its blobs (IR LEDs on, state
    /// `wanding`): each Ray's `distorted_px` is the blob, its `origin_m`
    /// zero and its `direction` in the camera frame (the spotter has no
    /// world frame yet), and the beholder records them without
    /// triangulating them. Spotters with a pose go on detecting as before.
    Wand {
        /// Start (true) or end (false).
        on: bool,
    },
    /// Beholder: a step of the live wand calibration (the mimic's "Wand
    /// calibration" window). The beholder forwards `Start` to the spotters
    /// as `Wand { on: true }` and the other steps as `Wand { on: false }`,
    /// and tells how it goes in [`WandProgress`] messages.
    WandCalibration {
        /// The step.
        step: WandStep,
    },
    /// A spotter: take this pose (an accepted wand calibration), save it
    /// to its pose file and send world rays from now on.
    SetPose {
        /// The pose.
        pose: SpotterPose,
    },
}

/// The steps of a live wand calibration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(test, derive(Arbitrary))]
pub enum WandStep {
    /// Start collecting: the L-frame lies still on the floor first, then
    /// the wand is waved through the volume.
    Start,
    /// Stop collecting and solve.
    Stop,
    /// Keep the solved calibration: pose files saved, poses sent to the spotters.
    Accept,
    /// Throw the solved (or running) calibration away.
    Discard,
}

/// A camera pose sent to a spotter ([`CommandAction::SetPose`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(Arbitrary))]
pub struct SpotterPose {
    /// Rotation of `world_from_camera` as a unit quaternion `[x, y, z, w]`
    /// (OpenCV's camera frame).
    pub world_from_camera_rotation_xyzw: [f64; 4],
    /// Camera centre in the world frame, metres.
    pub centre_m: [f64; 3],
    /// The calibration's reprojection RMS for this camera, pixels.
    pub reprojection_rms_px: f32,
    /// What the pose came from, for the pose file's `board` (e.g. `wand 0,150,500`).
    pub source: String,
    /// The lens the pose was solved for, where the calibration refined it
    /// (the spotter saves it as its camera_info and uses it with the
    /// pose); `None`: the spotter keeps its own.
    pub lens: Option<SpotterLens>,
}

/// A camera's lens as OpenCV models it (camera_info's plumb_bob).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(Arbitrary))]
pub struct SpotterLens {
    /// Image width, pixels.
    pub width_px: u32,
    /// Image height, pixels.
    pub height_px: u32,
    /// Focal lengths `[fx, fy]`, pixels.
    pub focal_px: [f64; 2],
    /// Principal point `[cx, cy]`, pixels.
    pub principal_point_px: [f64; 2],
    /// Distortion `[k1, k2, p1, p2, k3]` (OpenCV's order).
    pub distortion: [f64; 5],
}

/// Where a live wand calibration stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(test, derive(Arbitrary))]
pub enum WandPhase {
    /// Collecting the spotters' blobs.
    Collecting,
    /// Solved; waiting for accept or discard.
    Solved,
    /// The solve failed (the message says why).
    Failed,
    /// Accepted: saved and sent to the spotters.
    Accepted,
    /// Discarded.
    Discarded,
}

/// One camera in a [`WandProgress`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(Arbitrary))]
pub struct WandCamera {
    /// The spotter's id.
    pub spotter_id: u16,
    /// Its name.
    pub name: String,
    /// Frames in which it saw as many blobs as the wand has markers.
    pub views: u32,
    /// Columns of the coverage grid over its image.
    pub coverage_cols: u8,
    /// Rows of the coverage grid.
    pub coverage_rows: u8,
    /// Blobs of those views per grid cell, row-major (`cols x rows`
    /// entries), cell `(c, r)` covering pixels `[c, c + 1) * width / cols`
    /// by `[r, r + 1) * height / rows` of the distorted image.
    pub coverage: Vec<u32>,
    /// Image width, pixels.
    pub width_px: u32,
    /// Image height, pixels.
    pub height_px: u32,
    /// After the solve: samples it contributed to.
    pub samples_used: Option<u32>,
    /// After the solve: its reprojection RMS, pixels.
    pub reprojection_rms_px: Option<f32>,
    /// After the solve: how far its centre moved from the previous
    /// calibration, millimetres.
    pub moved_mm: Option<f32>,
}

/// The beholder's live wand calibration, published on its output about
/// twice a second while collecting and once at each change of phase.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(Arbitrary))]
pub struct WandProgress {
    /// Where it stands.
    pub phase: WandPhase,
    /// Seconds collected.
    pub collected_s: f32,
    /// Per camera, by spotter id.
    pub cameras: Vec<WandCamera>,
    /// After the solve: the grade (`Poor` .. `Exceptional`).
    pub grade: Option<String>,
    /// After the solve: mean distance of the rays from their markers, millimetres.
    pub mean_ray_error_mm: Option<f32>,
    /// After the solve: RMS of the wand's length error, millimetres
    /// (`None` for a single waved marker, which has no length).
    pub wand_length_rms_mm: Option<f32>,
    /// After the solve: wand samples used.
    pub samples_used: Option<u32>,
    /// What the user should read (a failure's reason, where files went).
    pub message: Option<String>,
}

/// How the beholder brings free-running cameras' rays to one instant (its
/// `[timing] alignment`, and the mimic's choice).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[cfg_attr(test, derive(Arbitrary))]
#[serde(rename_all = "kebab-case")]
pub enum AlignMode {
    /// Every ray interpolated between two frames of its camera (adds up to
    /// one camera frame of latency).
    #[default]
    Accurate,
    /// The freshest camera's instant, the others' rays extrapolated to it
    /// (no wait for the slower cameras).
    LowLatency,
    /// No alignment: the rays as they came.
    Off,
}

impl AlignMode {
    /// Its number in the beholder's Status (`alignment_mode`).
    pub fn code(self) -> u64 {
        match self {
            AlignMode::Accurate => 0,
            AlignMode::LowLatency => 1,
            AlignMode::Off => 2,
        }
    }

    /// The mode of a Status's `alignment_mode`.
    pub fn from_code(code: u64) -> Option<AlignMode> {
        [AlignMode::Accurate, AlignMode::LowLatency, AlignMode::Off]
            .into_iter()
            .find(|m| m.code() == code)
    }

    /// The config's name.
    pub fn name(self) -> &'static str {
        match self {
            AlignMode::Accurate => "accurate",
            AlignMode::LowLatency => "low-latency",
            AlignMode::Off => "off",
        }
    }
}

/// A command, addressed by the header's spotter id (0 = all).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(Arbitrary))]
pub struct Command {
    /// Chosen by the sender; the receiver acknowledges it in its Status.
    pub command_id: u32,
    /// What to do.
    pub action: CommandAction,
}

/// Which daemon sent a Status.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(test, derive(Arbitrary))]
pub enum DaemonKind {
    /// A camera.
    Spotter,
    /// The server.
    Beholder,
    /// The visualiser.
    Mimic,
}

/// A named counter in a Status.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(test, derive(Arbitrary))]
pub struct Counter {
    /// e.g. `dropped_frames`, `bad_messages`.
    pub name: String,
    /// Count since the sender started.
    pub value: u64,
}

/// A daemon's state, sent about once a second.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(Arbitrary))]
pub struct Status {
    /// Who sends it.
    pub daemon: DaemonKind,
    /// State-machine state, e.g. `Detecting`, `ModelTracking`.
    pub state: String,
    /// Frames processed per second over the last second.
    pub frame_rate_hz: f32,
    /// Whether the sender has a valid pose (spotters) or all spotters do (beholder).
    pub calibrated: bool,
    /// Reprojection RMS of the current pose, pixels (spotters).
    pub reprojection_rms_px: Option<f32>,
    /// Mean blobs per frame over the last second (spotters).
    pub blobs_per_frame: f32,
    /// The last command this daemon acknowledged.
    pub acked_command_id: Option<u32>,
    /// A human-readable problem, e.g. "floor target not found".
    pub message: Option<String>,
    /// Counters such as dropped frames and bad messages.
    pub counters: Vec<Counter>,
}

/// A JPEG preview of one camera frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(Arbitrary))]
pub struct Image {
    /// Width of the JPEG in pixels.
    pub width_px: u32,
    /// Height of the JPEG in pixels.
    pub height_px: u32,
    /// Grey or binarised.
    pub mode: ImageMode,
    /// The JPEG file bytes.
    #[serde(with = "serde_bytes")]
    pub jpeg: Vec<u8>,
    /// The blobs found in this frame, distorted pixels of the full-size image.
    pub blobs_px: Vec<[f32; 2]>,
}

/// One raw grey camera frame, as captured (frame recordings of a spotter;
/// `spotter --source file:FRAMES.mrec` replays them). The header's frame
/// number is the trigger's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(Arbitrary))]
pub struct Frame {
    /// Width, pixels.
    pub width_px: u32,
    /// Height, pixels.
    pub height_px: u32,
    /// Capture time, nanoseconds since the Unix epoch.
    pub captured_unix_ns: u64,
    /// Grey levels, row-major, width x height bytes (8 bits a pixel).
    #[serde(with = "serde_bytes")]
    pub pixels: Vec<u8>,
}

/// A spotter's camera: intrinsics and pose in the world frame. Spotters send
/// it with every Status while they have a pose; the beholder passes it on to
/// its output only while the cameras debug layer is on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(Arbitrary))]
pub struct CameraPose {
    /// Camera name.
    pub name: String,
    /// Image width, pixels.
    pub width_px: u32,
    /// Image height, pixels.
    pub height_px: u32,
    /// Focal lengths x and y, pixels.
    pub focal_px: [f64; 2],
    /// Principal point x and y, pixels.
    pub principal_point_px: [f64; 2],
    /// Rotation of `world_from_camera` as a unit quaternion `[x, y, z, w]`;
    /// the camera frame is OpenCV's (x right, y down, z along the view).
    pub world_from_camera_rotation_xyzw: [f64; 4],
    /// Camera centre in the world frame, metres.
    pub centre_m: [f64; 3],
    /// Reprojection RMS of the pose, pixels.
    pub reprojection_rms_px: f32,
}

/// The beholder's processing state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(test, derive(Arbitrary))]
pub enum TrackingState {
    /// Waiting for every spotter to be calibrated.
    Idle,
    /// Looking for the T-pose.
    Matching,
    /// All 13 joints are assigned and tracked.
    Tracking,
    /// Tracking failed; re-acquiring.
    Lost,
}

impl TrackingState {
    /// The lower-case name used in CSV files.
    pub fn name(self) -> &'static str {
        match self {
            TrackingState::Idle => "idle",
            TrackingState::Matching => "matching",
            TrackingState::Tracking => "tracking",
            TrackingState::Lost => "lost",
        }
    }
}

/// One joint of one frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(Arbitrary))]
pub struct JointSample {
    /// Position in the world frame, metres (meaningless while `known` is false).
    pub position_m: [f64; 3],
    /// Measured this frame (true), or placed without a measurement (false):
    /// where the body around it puts it (the predictive labeller) or its
    /// last known position (the nearest neighbour).
    pub measured: bool,
    /// Whether the joint has ever been assigned.
    pub known: bool,
}

/// The 13 labelled joints of one frame (frame number in the header).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(Arbitrary))]
pub struct Joints {
    /// The frame's trigger time, nanoseconds since the Unix epoch.
    pub trigger_unix_ns: u64,
    /// Tracking state.
    pub state: TrackingState,
    /// The joints, in the order of [`JOINT_NAMES`].
    pub joints: [JointSample; JOINT_COUNT],
    /// The instant the joints describe, on the beholder's clock,
    /// nanoseconds since the Unix epoch: the trigger's, or with temporal
    /// alignment the output instant every camera's rays were brought to.
    pub instant_unix_ns: u64,
}

/// Protocol version 1's Joints (old recordings): the trigger's instant.
#[derive(Debug, Clone, Deserialize)]
pub(crate) struct JointsV1 {
    trigger_unix_ns: u64,
    state: TrackingState,
    joints: [JointSample; JOINT_COUNT],
}

impl From<JointsV1> for Joints {
    fn from(v1: JointsV1) -> Joints {
        Joints {
            trigger_unix_ns: v1.trigger_unix_ns,
            state: v1.state,
            joints: v1.joints,
            instant_unix_ns: v1.trigger_unix_ns,
        }
    }
}

/// A reconstructed point of a Debug message.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(Arbitrary))]
pub struct DebugPoint {
    /// Position in the world frame, metres.
    pub position_m: [f64; 3],
    /// How many rays made it.
    pub ray_count: u16,
}

/// A ray as used by the beholder, with the spotter it came from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(Arbitrary))]
pub struct DebugRay {
    /// The spotter.
    pub spotter_id: u16,
    /// The ray.
    pub ray: Ray,
}

/// A frame's intersections and rays (sent only while debug data is on).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(Arbitrary))]
pub struct Debug {
    /// Points where three or more spotters agree.
    pub threeway: Vec<DebugPoint>,
    /// Points where exactly two spotters agree.
    pub twoway: Vec<DebugPoint>,
    /// The rays of the frame (empty unless the rays layer is on).
    pub rays: Vec<DebugRay>,
}

/// Every message the system exchanges.
#[derive(Debug, Clone, PartialEq)]
#[expect(
    clippy::large_enum_variant,
    reason = "Joints (about 350 bytes) is the hot message; boxing it would allocate every frame"
)]
#[cfg_attr(test, derive(Arbitrary))]
pub enum Message {
    /// See [`Hello`].
    Hello(Hello),
    /// See [`Rays`].
    Rays(Rays),
    /// See [`Trigger`].
    Trigger(Trigger),
    /// See [`Command`].
    Command(Command),
    /// See [`Status`].
    Status(Status),
    /// See [`Image`].
    Image(Image),
    /// See [`Joints`].
    Joints(Joints),
    /// See [`Debug`].
    Debug(Debug),
    /// See [`Frame`].
    Frame(Frame),
    /// See [`CameraPose`].
    CameraPose(CameraPose),
    /// See [`WandProgress`].
    WandProgress(WandProgress),
}

impl Message {
    /// The header kind of this message.
    pub fn kind(&self) -> MessageKind {
        match self {
            Message::Hello(_) => MessageKind::Hello,
            Message::Rays(_) => MessageKind::Rays,
            Message::Trigger(_) => MessageKind::Trigger,
            Message::Command(_) => MessageKind::Command,
            Message::Status(_) => MessageKind::Status,
            Message::Image(_) => MessageKind::Image,
            Message::Joints(_) => MessageKind::Joints,
            Message::Debug(_) => MessageKind::Debug,
            Message::Frame(_) => MessageKind::Frame,
            Message::CameraPose(_) => MessageKind::CameraPose,
            Message::WandProgress(_) => MessageKind::WandProgress,
        }
    }
}
