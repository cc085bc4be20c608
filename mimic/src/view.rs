//! What the mimic knows about the system: the latest joints, debug data,
//! cameras, every daemon's status and the plot history, built from the
//! messages that arrive (live or from a replay). Plain data; the plugins
//! read it.

use std::collections::{BTreeMap, VecDeque};

use bevy::math::{Quat, Vec3};
use bevy::prelude::Resource;
use mimikry_protocol::{
    CameraPose, CounterName, DaemonKind, Debug, Envelope, ImageMode, Joints, Message, Status,
    TrackingState,
};

/// A decoded camera preview.
#[derive(Debug, Clone, PartialEq)]
pub struct Preview {
    /// Width, pixels.
    pub width_px: u32,
    /// Height, pixels.
    pub height_px: u32,
    /// Grey levels, row-major.
    pub grey: Vec<u8>,
    /// Grey or binarised.
    pub mode: ImageMode,
    /// Blob centres, distorted pixels of the full-size camera image.
    pub blobs_px: Vec<[f32; 2]>,
}

/// A camera as the view draws it.
#[derive(Debug, Clone, PartialEq)]
pub struct Frustum {
    /// Camera name.
    pub name: String,
    /// Camera centre, world metres.
    pub centre_m: Vec3,
    /// `world_from_camera` rotation (OpenCV camera frame).
    pub world_from_camera: Quat,
    /// Image size, pixels.
    pub size_px: [u32; 2],
    /// Focal lengths, pixels.
    pub focal_px: [f32; 2],
    /// Principal point, pixels.
    pub principal_px: [f32; 2],
    /// Reprojection RMS of the pose, pixels (if known).
    pub reprojection_rms_px: Option<f32>,
}

impl Frustum {
    /// From the spotter's message.
    pub fn from_pose(p: &CameraPose) -> Frustum {
        let [x, y, z, w] = p.world_from_camera_rotation_xyzw;
        Frustum {
            name: p.name.clone(),
            centre_m: Vec3::new(
                p.centre_m[0] as f32,
                p.centre_m[1] as f32,
                p.centre_m[2] as f32,
            ),
            world_from_camera: Quat::from_xyzw(x as f32, y as f32, z as f32, w as f32).normalize(),
            size_px: [p.width_px, p.height_px],
            focal_px: [p.focal_px[0] as f32, p.focal_px[1] as f32],
            principal_px: [
                p.principal_point_px[0] as f32,
                p.principal_point_px[1] as f32,
            ],
            reprojection_rms_px: Some(p.reprojection_rms_px),
        }
    }

    /// From a rig camera (replays of simulated recordings).
    pub fn from_camera(c: &mimikry_geometry::Camera) -> Frustum {
        let iso = c.world_from_camera();
        let q = iso.rotation.coords;
        let t = iso.translation.vector;
        let i = &c.intrinsics;
        Frustum {
            name: c.name.clone(),
            centre_m: Vec3::new(t.x as f32, t.y as f32, t.z as f32),
            world_from_camera: Quat::from_xyzw(q.x as f32, q.y as f32, q.z as f32, q.w as f32)
                .normalize(),
            size_px: [i.width_px, i.height_px],
            focal_px: [i.fx as f32, i.fy as f32],
            principal_px: [i.cx as f32, i.cy as f32],
            reprojection_rms_px: None,
        }
    }

    /// The image corners seen `depth_m` in front of the camera, world metres
    /// (top left, top right, bottom right, bottom left).
    pub fn corners(&self, depth_m: f32) -> [Vec3; 4] {
        let [w, h] = [self.size_px[0] as f32, self.size_px[1] as f32];
        [[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]].map(|[u, v]| {
            let d = Vec3::new(
                (u - self.principal_px[0]) / self.focal_px[0],
                (v - self.principal_px[1]) / self.focal_px[1],
                1.0,
            );
            self.centre_m + self.world_from_camera * (d * depth_m)
        })
    }
}

/// What one spotter last said.
#[derive(Debug, Clone, Default)]
pub struct SpotterView {
    /// Its camera name (from its pose), if known.
    pub name: Option<String>,
    /// Its last Status.
    pub status: Option<Status>,
    /// When it was last heard of, seconds of the view's clock.
    pub last_seen_s: f64,
    /// Its last preview.
    pub preview: Option<Preview>,
    /// Counts previews, so the panel re-uploads a texture only when it changed.
    pub preview_generation: u64,
}

impl SpotterView {
    /// A named counter of its Status.
    pub fn counter(&self, name: CounterName) -> Option<u64> {
        self.status.as_ref()?.counter(name)
    }
}

/// One point of the plots.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Seconds of the view's clock.
    pub t_s: f64,
    /// Value.
    pub value: f64,
}

/// The plots' history over the last seconds.
#[derive(Debug, Clone, Default)]
pub struct History {
    /// Frames processed per second (the beholder's Status).
    pub frame_rate_hz: VecDeque<Sample>,
    /// Trigger -> joints received, milliseconds.
    pub latency_ms: VecDeque<Sample>,
    /// Joints measured in the frame.
    pub markers: VecDeque<Sample>,
}

impl History {
    fn push(series: &mut VecDeque<Sample>, t_s: f64, value: f64, keep_s: f64) {
        series.push_back(Sample { t_s, value });
        while series.front().is_some_and(|s| s.t_s < t_s - keep_s) {
            series.pop_front();
        }
    }
}

/// A received message with what the receiver adds.
#[derive(Debug, Clone)]
pub enum Inbound {
    /// A message of the beholder's output stream.
    Message {
        /// The message.
        envelope: Box<Envelope>,
        /// Wall clock at receipt, nanoseconds since the Unix epoch.
        received_unix_ns: u64,
    },
    /// A preview, decoded off the render thread.
    Preview {
        /// The spotter.
        spotter_id: u16,
        /// The image.
        preview: Preview,
    },
    /// A command could not be sent.
    SendFailed {
        /// Its id.
        command_id: u32,
        /// Why.
        reason: String,
    },
}

/// Everything the view shows, as of the last message.
#[derive(Debug, Clone, Resource)]
pub struct SystemView {
    /// The beholder's last Status.
    pub beholder: Option<Status>,
    /// Spotters by id.
    pub spotters: BTreeMap<u16, SpotterView>,
    /// The last frame's number and joints.
    pub joints: Option<(u64, Joints)>,
    /// The last Debug message.
    pub debug: Option<Debug>,
    /// Cameras by spotter id.
    pub cameras: BTreeMap<u16, Frustum>,
    /// Plot history.
    pub history: History,
    /// When anything was last received, seconds of the view's clock.
    pub last_message_s: Option<f64>,
    /// Seconds of history the plots keep.
    pub keep_s: f64,
    /// Previews that did not decode.
    pub bad_previews: u64,
    /// Messages the network thread dropped because drawing fell behind.
    pub link_dropped: u64,
    /// Messages the network thread could not decode.
    pub link_bad: u64,
    /// The beholder's start-up epoch (changes when it restarts).
    pub beholder_epoch: Option<u64>,
    /// The epoch and tracking state of the last Joints.
    pub tracking_of_epoch: Option<(u64, TrackingState)>,
    /// The beholder's live wand calibration, as last told.
    pub wand: Option<mimikry_protocol::WandProgress>,
}

impl Default for SystemView {
    fn default() -> Self {
        SystemView {
            beholder: None,
            spotters: BTreeMap::new(),
            joints: None,
            debug: None,
            cameras: BTreeMap::new(),
            history: History::default(),
            last_message_s: None,
            keep_s: 10.0,
            bad_previews: 0,
            link_dropped: 0,
            link_bad: 0,
            beholder_epoch: None,
            tracking_of_epoch: None,
            wand: None,
        }
    }
}

impl SystemView {
    /// Takes in one message received at `now_s` (the view's clock).
    pub fn ingest(&mut self, inbound: Inbound, now_s: f64) -> Option<Ack> {
        self.last_message_s = Some(now_s);
        match inbound {
            Inbound::Message {
                envelope,
                received_unix_ns,
            } => {
                let Envelope {
                    spotter_id,
                    frame,
                    message,
                    sender_epoch,
                    ..
                } = *envelope;
                match message {
                    Message::Joints(j) => {
                        self.beholder_epoch = Some(sender_epoch);
                        self.tracking_of_epoch = Some((sender_epoch, j.state));
                        // From the instant the joints describe (the
                        // trigger's, or the aligned output instant), as
                        // the field counts latency.
                        let described = if j.instant_unix_ns > 0 {
                            j.instant_unix_ns
                        } else {
                            j.trigger_unix_ns
                        };
                        let latency_ms = received_unix_ns.saturating_sub(described) as f64 * 1e-6;
                        // A replay's frames are old; only live latency is plotted.
                        if j.trigger_unix_ns > 0 && latency_ms < 10_000.0 {
                            History::push(
                                &mut self.history.latency_ms,
                                now_s,
                                latency_ms,
                                self.keep_s,
                            );
                        }
                        let measured = j.joints.iter().filter(|s| s.measured).count();
                        History::push(
                            &mut self.history.markers,
                            now_s,
                            measured as f64,
                            self.keep_s,
                        );
                        self.joints = Some((frame, j));
                    }
                    Message::Debug(d) => self.debug = Some(d),
                    Message::WandProgress(p) => self.wand = Some(p),
                    Message::CameraPose(p) => {
                        let s = self.spotters.entry(spotter_id).or_default();
                        s.name = Some(p.name.clone());
                        s.last_seen_s = now_s;
                        self.cameras.insert(spotter_id, Frustum::from_pose(&p));
                    }
                    Message::Status(st) => {
                        let ack = st.acked_command_id.map(|command_id| Ack {
                            command_id,
                            daemon: st.daemon,
                            spotter_id,
                        });
                        match st.daemon {
                            DaemonKind::Beholder => {
                                self.beholder_epoch = Some(sender_epoch);
                                History::push(
                                    &mut self.history.frame_rate_hz,
                                    now_s,
                                    f64::from(st.frame_rate_hz),
                                    self.keep_s,
                                );
                                self.beholder = Some(st);
                            }
                            DaemonKind::Spotter => {
                                let s = self.spotters.entry(spotter_id).or_default();
                                s.status = Some(st);
                                s.last_seen_s = now_s;
                            }
                            DaemonKind::Mimic => {}
                        }
                        return ack;
                    }
                    _ => {}
                }
                None
            }
            Inbound::Preview {
                spotter_id,
                preview,
            } => {
                let s = self.spotters.entry(spotter_id).or_default();
                s.preview = Some(preview);
                s.preview_generation += 1;
                s.last_seen_s = now_s;
                None
            }
            Inbound::SendFailed { .. } => None,
        }
    }

    /// The tracking state of the last frame (Idle before any).
    pub fn tracking_state(&self) -> TrackingState {
        self.joints
            .as_ref()
            .map_or(TrackingState::Idle, |(_, j)| j.state)
    }

    /// Whether a spotter is online as the beholder sees it (the beholder's
    /// `spotter_N_online` counter), or, before the beholder says, whether it
    /// was heard of within `timeout_s`.
    pub fn spotter_online(&self, id: u16, now_s: f64, timeout_s: f64) -> bool {
        if let Some(b) = &self.beholder
            && let Some(v) = b.counter(CounterName::SpotterOnline(id))
        {
            return v == 1;
        }
        self.spotters
            .get(&id)
            .is_some_and(|s| now_s - s.last_seen_s <= timeout_s)
    }
}

/// An acknowledgement seen in a Status.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ack {
    /// The command acknowledged.
    pub command_id: u32,
    /// Who acknowledged it.
    pub daemon: DaemonKind,
    /// The spotter's id (0 for the beholder).
    pub spotter_id: u16,
}
