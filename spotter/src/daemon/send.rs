//! What the spotter sends the beholder: rays, Hello, Status with its
//! counters and the camera's pose; never blocking on a slow or absent
//! beholder.

use std::time::Instant;

use mimikry_geometry::Camera;
use mimikry_protocol::{
    Counter, CounterName, DaemonKind, Envelope, Hello, Message, Rays, Status, encode,
};

use super::{Daemon, unix_ns};
use crate::state::State;

impl Daemon {
    /// Sends the rays of `blobs` (world rays with a pose; without one, in a
    /// wand calibration, the pixels with camera-frame directions) and
    /// returns the blob centres for the preview.
    pub(super) fn send_rays(
        &mut self,
        frame: u64,
        captured_unix_ns: u64,
        blobs: &[mimikry_detection::Blob],
    ) -> Option<Vec<[f32; 2]>> {
        self.counters.blobs_since_status += blobs.len() as u64;
        let rays = match (&self.camera, self.machine.state()) {
            (Some(camera), _) => crate::rays::rays(camera, blobs),
            (None, State::Wanding) => crate::rays::camera_frame_rays(&self.intrinsics, blobs),
            (None, _) => return None,
        };
        tracing::trace!(frame, rays = rays.len(), "rays");
        let blob_px: Vec<[f32; 2]> = rays.iter().map(|r| r.distorted_px).collect();
        let env = Envelope {
            spotter_id: self.cfg.id,
            frame,
            sender_epoch: self.epoch,
            sent_unix_ns: unix_ns(),
            message: Message::Rays(Rays {
                captured_unix_ns,
                rays,
                exposure: self
                    .source
                    .frame_time()
                    .and_then(|t| t.exposure(self.source.size().1)),
            }),
        };
        if self.send(&env) {
            self.counters.rays_sent += 1;
        }
        Some(blob_px)
    }

    pub(super) fn send(&mut self, env: &Envelope) -> bool {
        let bytes = match encode(env) {
            Ok(b) => b,
            Err(e) => {
                tracing::error!(error = %e, "cannot encode");
                return false;
            }
        };
        // Never block the trigger loop on a slow or absent beholder.
        match self.push.send(bytes, zmq::DONTWAIT) {
            Ok(()) => true,
            Err(_) => {
                self.counters.send_dropped += 1;
                false
            }
        }
    }

    pub(super) fn send_hello(&mut self) {
        let (w, h) = self.source.size();
        let env = Envelope {
            spotter_id: self.cfg.id,
            frame: 0,
            sender_epoch: self.epoch,
            sent_unix_ns: unix_ns(),
            message: Message::Hello(Hello {
                name: self.cfg.name.clone(),
                width_px: w,
                height_px: h,
                software_version: env!("CARGO_PKG_VERSION").into(),
                calibrated: self.machine.calibrated(),
            }),
        };
        self.send(&env);
    }

    pub(super) fn send_status(&mut self) {
        self.status(false);
    }

    /// The Status that acknowledges the command just handled: its message
    /// is what became of the command (not a frame recording's progress).
    pub(super) fn send_ack(&mut self) {
        self.status(true);
    }

    fn status(&mut self, ack: bool) {
        let elapsed = self.last_status.elapsed().as_secs_f64().max(1e-3);
        self.last_status = Instant::now();
        let c = &mut self.counters;
        let fps = c.frames_since_status as f64 / elapsed;
        let blobs = if c.frames_since_status > 0 {
            c.blobs_since_status as f64 / c.frames_since_status as f64
        } else {
            0.0
        };
        c.frames_since_status = 0;
        c.blobs_since_status = 0;
        let camera = self.source.camera_counters();
        let counter = Counter::new;
        let mut counters = vec![
            counter(CounterName::Triggers, c.triggers),
            counter(CounterName::Frames, c.frames),
            counter(CounterName::DroppedFrames, c.dropped_frames),
            counter(CounterName::CaptureErrors, c.capture_errors),
            counter(CounterName::CameraMissedFrames, camera.missed_frames),
            counter(CounterName::CameraRepeatedFrames, camera.repeated_frames),
            counter(CounterName::CameraRestarts, camera.restarts),
            counter(CounterName::CameraFailing, u64::from(self.capture_failing)),
            counter(CounterName::RaysMessages, c.rays_sent),
            counter(CounterName::SendDropped, c.send_dropped),
            counter(CounterName::Previews, c.previews),
            counter(CounterName::BadMessages, self.bad_log.total()),
            counter(CounterName::Threshold, u64::from(self.machine.threshold())),
        ];
        let mut message = self.machine.message().map(str::to_string);
        if let Some(r) = &self.recording {
            counters.push(counter(CounterName::RecordedFrames, r.frames));
            counters.push(counter(CounterName::RecordingDropped, r.dropped));
            if !ack {
                message = Some(r.summary());
            }
        }
        if let Some(id) = self.machine.refused() {
            counters.push(counter(CounterName::RefusedCommand, u64::from(id)));
        }
        tracing::debug!(state = self.machine.state().name(), fps, blobs, "status");
        let env = Envelope {
            spotter_id: self.cfg.id,
            frame: self.last_frame.unwrap_or(0),
            sender_epoch: self.epoch,
            sent_unix_ns: unix_ns(),
            message: Message::Status(Status {
                daemon: DaemonKind::Spotter,
                state: self.machine.state().name().into(),
                frame_rate_hz: fps as f32,
                calibrated: self.machine.calibrated(),
                reprojection_rms_px: self.pose_rms_px.map(|v| v as f32),
                blobs_per_frame: blobs as f32,
                acked_command_id: self.machine.acked(),
                message,
                counters,
            }),
        };
        self.send(&env);
        if let Some(camera) = &self.camera {
            let pose = camera_pose(camera, self.pose_rms_px.unwrap_or(0.0));
            self.send(&Envelope {
                message: Message::CameraPose(pose),
                ..env
            });
        }
    }
}

/// The wire form of a camera's intrinsics and pose.
fn camera_pose(camera: &Camera, rms_px: f64) -> mimikry_protocol::CameraPose {
    let iso = camera.world_from_camera();
    let q = iso.rotation.coords;
    let i = &camera.intrinsics;
    mimikry_protocol::CameraPose {
        name: camera.name.clone(),
        width_px: i.width_px,
        height_px: i.height_px,
        focal_px: [i.fx, i.fy],
        principal_point_px: [i.cx, i.cy],
        world_from_camera_rotation_xyzw: [q.x, q.y, q.z, q.w],
        centre_m: iso.translation.vector.into(),
        reprojection_rms_px: rms_px as f32,
    }
}
