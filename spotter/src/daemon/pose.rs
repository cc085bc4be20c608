//! Pose estimation off the trigger loop: the `spotter-pose` thread solves
//! the floor target's pose from a captured frame; the pose it finds, or the
//! one (and the lens) a wand calibration sends, is taken and saved.

use std::sync::mpsc::{Receiver, SyncSender, TryRecvError, sync_channel};

use anyhow::{Context, Result};
use mimikry_detection::GreyView;
use mimikry_geometry::{Camera, Intrinsics, PoseFile};
use nalgebra::Isometry3;

use super::Daemon;
use crate::calib::{BoardSpec, PoseEstimate, estimate_pose};
use crate::source::CaptureRequest;
use crate::state::State;

pub(super) struct PoseJob {
    width: u32,
    height: u32,
    data: Vec<u8>,
    /// The lens at the time (a wand calibration may have replaced it).
    intrinsics: Intrinsics,
}

/// What the pose thread answers.
pub(super) type PoseResult = Result<PoseEstimate, String>;

pub(super) fn spawn_pose_worker(
    board: BoardSpec,
) -> Result<(SyncSender<PoseJob>, Receiver<PoseResult>)> {
    let (job_tx, job_rx) = sync_channel::<PoseJob>(1);
    let (res_tx, res_rx) = sync_channel(1);
    std::thread::Builder::new()
        .name("spotter-pose".into())
        .spawn(move || {
            for job in job_rx {
                let _span = tracing::info_span!("estimate_pose").entered();
                let view = GreyView {
                    width: job.width,
                    height: job.height,
                    data: &job.data,
                };
                let result =
                    estimate_pose(&view, &job.intrinsics, &board).map_err(|e| e.to_string());
                if res_tx.send(result).is_err() {
                    break;
                }
            }
        })
        .context("starting the pose thread")?;
    Ok((job_tx, res_rx))
}

impl Daemon {
    pub(super) fn capture_for_pose(&mut self, frame: u64, trigger_unix_ns: u64) {
        let request = CaptureRequest {
            frame,
            trigger_unix_ns,
            lighting: self.machine.state().lighting(),
        };
        let job = match self.source.capture(&request) {
            Ok(c) => PoseJob {
                width: c.width,
                height: c.height,
                data: c.data.to_vec(),
                intrinsics: self.intrinsics,
            },
            Err(e) => {
                self.counters.capture_errors += 1;
                let effects = self
                    .machine
                    .on_pose_result(Err(e.to_string()), self.now_s());
                self.apply(effects);
                return;
            }
        };
        if self.pose_tx.try_send(job).is_err() {
            let effects = self
                .machine
                .on_pose_result(Err("pose worker busy".into()), self.now_s());
            self.apply(effects);
        }
    }

    pub(super) fn poll_pose(&mut self) {
        let result = match self.pose_rx.try_recv() {
            Ok(r) => r,
            Err(TryRecvError::Empty) => return,
            Err(TryRecvError::Disconnected) => Err("pose worker stopped".into()),
        };
        let now = self.now_s();
        match result {
            Ok(estimate) => {
                let effects = self.machine.on_pose_result(Ok(estimate.rms_px), now);
                if self.machine.state() == State::Detecting {
                    let (board, square_mm) = (self.cfg.pose.board.clone(), self.cfg.pose.square_mm);
                    self.adopt_pose(
                        &estimate.world_from_camera,
                        estimate.rms_px,
                        &board,
                        square_mm,
                    );
                }
                self.apply(effects);
            }
            Err(reason) => {
                tracing::warn!(%reason, "pose estimation failed; still looking for the floor target");
                let effects = self.machine.on_pose_result(Err(reason), now);
                self.apply(effects);
            }
        }
        // Hello first: the beholder learns the new calibration before the Status.
        self.send_hello();
        self.send_status();
    }

    /// Takes a pose (estimated from `board`, or set by the beholder) and saves it.
    /// Takes the lens a wand calibration solved the pose for: saves it as
    /// the camera_info file ([`SpotterConfig::lens_path`]; the one before
    /// kept as `<stem>.previous.yaml`) and uses it from now on; a lens of
    /// another image size is refused (the pose is still taken) and said.
    pub(super) fn adopt_lens(&mut self, lens: &Intrinsics) -> Result<String, String> {
        let own = (self.intrinsics.width_px, self.intrinsics.height_px);
        if (lens.width_px, lens.height_px) != own {
            return Err(format!(
                "lens for {}x{} px refused: this camera's images are {}x{} px",
                lens.width_px, lens.height_px, own.0, own.1
            ));
        }
        let path = self.cfg.lens_path();
        if path.exists() {
            let previous = path.with_extension("previous.yaml");
            std::fs::copy(&path, &previous)
                .map_err(|e| format!("cannot keep {}: {e}", path.display()))?;
        }
        self.intrinsics = *lens;
        let hint = if self.cfg.intrinsics.as_os_str().is_empty() {
            " (set intrinsics to it to start with it)"
        } else {
            ""
        };
        mimikry_geometry::write_camera_info(&path, &self.cfg.name, lens)
            .map(|()| format!("lens saved to {}{hint}", path.display()))
            .map_err(|e| format!("lens taken but not saved: {e}"))
    }

    pub(super) fn adopt_pose(
        &mut self,
        world_from_camera: &Isometry3<f64>,
        rms_px: f64,
        board: &str,
        square_mm: f64,
    ) {
        self.camera = Some(Camera::new(
            self.cfg.name.clone(),
            self.intrinsics,
            *world_from_camera,
        ));
        self.pose_rms_px = Some(rms_px);
        let c = world_from_camera.translation.vector * 1000.0;
        tracing::info!(
            centre_mm = %format!("[{:.1}, {:.1}, {:.1}]", c.x, c.y, c.z),
            rms_px,
            board,
            "pose adopted"
        );
        let file = PoseFile::new(world_from_camera, rms_px, board, square_mm);
        let path = &self.cfg.pose_path();
        match file.write(path) {
            Ok(()) => self.machine.set_message(format!(
                "pose from {board} (reprojection RMS {rms_px:.3} px), saved to {}",
                path.display()
            )),
            Err(e) => {
                tracing::error!(error = %e, "cannot save the pose");
                self.machine
                    .set_message(format!("pose estimated but not saved: {e}"));
            }
        }
    }
}
