//! The live wand calibration in the core. While it collects, every
//! spotter's blobs are kept by frame (their distorted pixels, as the Rays
//! carry them), with each camera's views (frames with as many blobs as
//! the wand has markers) and their coverage of its image for the mimic's
//! heat maps. At stop the shell solves them ([`Effect::SolveWand`], the
//! same solve as `beholder calibrate-wand`); an accepted solution is saved
//! by the shell ([`Effect::SaveWand`]) and then its poses go to the
//! spotters as SetPose commands.

use std::collections::BTreeMap;
use std::time::Duration;

use mimikry_calibration::Calibration;
use mimikry_protocol::{
    Command, CommandAction, Envelope, Exposure, Message, Ray, SpotterLens, SpotterPose, WandCamera,
    WandPhase, WandProgress, WandStep,
};
use mimikry_replay::blobs::{BlobFrame, Exposed};

use super::{Core, Effect};

/// Columns of each camera's coverage grid.
pub const COVERAGE_COLS: u8 = 16;
/// Rows of each camera's coverage grid.
pub const COVERAGE_ROWS: u8 = 12;
/// How often the progress goes out while collecting.
const PROGRESS_EVERY: Duration = Duration::from_millis(500);

/// A stopped collection, for the shell to solve.
#[derive(Debug, Clone, PartialEq)]
pub struct WandJob {
    /// Spotter names by id.
    pub names: BTreeMap<u16, String>,
    /// The frames in frame order.
    pub frames: Vec<BlobFrame>,
}

/// A solved wand calibration, not yet written.
#[derive(Debug, Clone, PartialEq)]
pub struct WandSolution {
    /// The spotters, in the order of the solve.
    pub spotter_ids: Vec<u16>,
    /// Their names.
    pub names: Vec<String>,
    /// The poses and the report.
    pub calibration: Calibration,
    /// The pose files' `board` (`wand 0,150,500`).
    pub source: String,
    /// Instants of the L-frame stretch.
    pub l_frame_instants: usize,
    /// Wand samples found in the wave.
    pub samples: usize,
    /// Whether they were brought to common instants by the cameras'
    /// exposure times (free-running cameras) rather than grouped by frame.
    pub aligned: bool,
}

/// One camera's views and coverage so far.
#[derive(Debug, Clone, PartialEq)]
struct Cover {
    views: u32,
    cells: Vec<u32>,
}

/// A live wand calibration.
#[derive(Debug)]
pub(super) struct WandSession {
    started: Duration,
    /// When collecting ended (stop, or the most collected).
    ended: Option<Duration>,
    phase: WandPhase,
    frames: BTreeMap<u64, BlobFrame>,
    cameras: BTreeMap<u16, Cover>,
    solution: Option<WandSolution>,
    message: Option<String>,
    last_progress: Duration,
}

impl WandSession {
    fn collecting(&self) -> bool {
        self.phase == WandPhase::Collecting && self.ended.is_none()
    }
}

impl Core {
    /// A step of the live wand calibration (the mimic's window, or
    /// `beholder send wand-calibration`).
    pub(super) fn wand_step(
        &mut self,
        step: WandStep,
        at: Duration,
        now_unix_ns: u64,
        out: &mut Vec<Effect>,
    ) {
        match step {
            WandStep::Start => {
                tracing::info!("wand calibration: collecting");
                self.wand = Some(WandSession {
                    started: at,
                    ended: None,
                    phase: WandPhase::Collecting,
                    frames: BTreeMap::new(),
                    cameras: BTreeMap::new(),
                    solution: None,
                    message: Some(format!(
                        "lay the L-frame on the floor and keep it still, then take it away and wave the wand \
                         (the floor taken {} mm below its marker centres, [wand] l_frame_height_mm)",
                        self.cfg.wand.l_frame_height_mm
                    )),
                    last_progress: at,
                });
            }
            WandStep::Stop => match &mut self.wand {
                Some(w) if w.phase == WandPhase::Collecting => {
                    w.ended.get_or_insert(at);
                    let frames = std::mem::take(&mut w.frames).into_values().collect();
                    let names = self
                        .spotters
                        .iter()
                        .map(|(id, s)| (id, s.name.clone()))
                        .collect();
                    tracing::info!("wand calibration: solving");
                    out.push(Effect::SolveWand(Box::new(WandJob { names, frames })));
                    // The shell answers with wand_solved, which publishes.
                    return;
                }
                _ => self.wand_refused("stop", "no wand calibration is collecting"),
            },
            WandStep::Accept => match &mut self.wand {
                Some(w) if w.phase == WandPhase::Solved => {
                    if let Some(solution) = w.solution.clone() {
                        out.push(Effect::SaveWand(Box::new(solution)));
                        return;
                    }
                }
                _ => self.wand_refused("accept", "no solved wand calibration to accept"),
            },
            WandStep::Discard => {
                if let Some(w) = &mut self.wand {
                    tracing::info!("wand calibration: discarded");
                    w.ended.get_or_insert(at);
                    w.phase = WandPhase::Discarded;
                    w.frames.clear();
                    w.solution = None;
                    w.message = Some("discarded; the cameras keep their poses".into());
                }
            }
        }
        self.publish_wand(at, now_unix_ns, out);
    }

    /// A wand step that cannot be carried out: said in the wand's progress
    /// and, as the command's refusal, in the acknowledging Status.
    fn wand_refused(&mut self, step: &str, reason: &str) {
        tracing::warn!(step, reason, "wand calibration");
        if let Some(w) = &mut self.wand {
            w.message = Some(format!("{step}: {reason}"));
        }
        self.acks
            .refuse(format!("wand calibration {step} refused: {reason}"));
    }

    /// A spotter's rays for `frame`: while collecting, their pixels are kept.
    pub(super) fn wand_rays(
        &mut self,
        id: u16,
        frame: u64,
        rays: &[Ray],
        exposure: Option<Exposure>,
        trigger_unix_ns: Option<u64>,
        at: Duration,
    ) {
        // Every Rays message comes here: nothing more unless collecting.
        let Some(w) = self.wand.as_mut().filter(|w| w.collecting()) else {
            return;
        };
        let max = Duration::from_secs_f64(self.cfg.wand.max_seconds);
        let markers = self.cfg.wand.markers_mm.len();
        let size = self.spotters.get(id).map_or([0, 0], |s| s.size_px);
        if at.saturating_sub(w.started) > max {
            w.ended = Some(at);
            w.message = Some(format!(
                "collected the most ({} s): stop to solve",
                max.as_secs_f64()
            ));
            return;
        }
        let px: Vec<[f64; 2]> = rays
            .iter()
            .map(|r| [f64::from(r.distorted_px[0]), f64::from(r.distorted_px[1])])
            .collect();
        let cells = usize::from(COVERAGE_COLS) * usize::from(COVERAGE_ROWS);
        let cover = w.cameras.entry(id).or_insert_with(|| Cover {
            views: 0,
            cells: vec![0; cells],
        });
        if px.len() == markers && size[0] > 0 && size[1] > 0 {
            cover.views += 1;
            for p in &px {
                let c = cell(p[0], size[0], COVERAGE_COLS);
                let r = cell(p[1], size[1], COVERAGE_ROWS);
                let i = r * usize::from(COVERAGE_COLS) + c;
                cover.cells[i] = cover.cells[i].saturating_add(1);
            }
        }
        // When the camera exposed them, on the beholder's clock (the
        // clock offset at the frame's trigger).
        let exposed = exposure.zip(trigger_unix_ns).and_then(|(e, t)| {
            let offset_s = self.frames.clocks.offset_s(id, t)?;
            Some(Exposed::from_exposure(&e, offset_s))
        });
        // A second Rays message of a spotter for a frame: the first is kept.
        let f = w.frames.entry(frame).or_insert_with(|| BlobFrame {
            frame,
            ..BlobFrame::default()
        });
        if let std::collections::btree_map::Entry::Vacant(slot) = f.blobs_px.entry(id) {
            slot.insert(px);
            if let Some(e) = exposed {
                f.exposed.insert(id, e);
            }
        }
    }

    /// The shell's answer to [`Effect::SolveWand`].
    pub fn wand_solved(
        &mut self,
        result: Result<WandSolution, String>,
        at: Duration,
        now_unix_ns: u64,
        out: &mut Vec<Effect>,
    ) {
        let Some(w) = &mut self.wand else {
            return;
        };
        match result {
            Ok(solution) => {
                let r = &solution.calibration.report;
                tracing::info!(
                    grade = ?r.grade,
                    mean_ray_error_mm = r.mean_ray_error_mm,
                    wand_length_rms_mm = r.wand_length_rms_mm,
                    "wand calibration solved"
                );
                w.phase = WandPhase::Solved;
                w.message = Some(format!(
                    "solved from {} samples: accept to save the poses and send them to the spotters, or discard",
                    r.samples_used
                ));
                w.solution = Some(solution);
            }
            Err(reason) => {
                tracing::warn!(%reason, "wand calibration failed");
                w.phase = WandPhase::Failed;
                w.message = Some(reason);
            }
        }
        self.publish_wand(at, now_unix_ns, out);
    }

    /// The shell's answer to [`Effect::SaveWand`]: where the files went,
    /// or why they did not. Saved, the poses go to the spotters.
    pub fn wand_saved(
        &mut self,
        result: Result<String, String>,
        at: Duration,
        now_unix_ns: u64,
        out: &mut Vec<Effect>,
    ) {
        let Some(w) = &mut self.wand else {
            return;
        };
        match (result, &w.solution) {
            (Ok(dir), Some(solution)) => {
                let mut sent = Vec::new();
                for (((id, pose), lens), figures) in solution
                    .spotter_ids
                    .iter()
                    .zip(&solution.calibration.world_from_camera)
                    .zip(&solution.calibration.intrinsics)
                    .zip(&solution.calibration.report.cameras)
                {
                    let q = pose.rotation.coords;
                    // The refined lens goes with the pose solved for it.
                    let lens = figures
                        .focal_change_percent
                        .map(|_| SpotterLens::from(*lens));
                    let action = CommandAction::SetPose {
                        pose: SpotterPose {
                            world_from_camera_rotation_xyzw: [q.x, q.y, q.z, q.w],
                            centre_m: pose.translation.vector.into(),
                            reprojection_rms_px: figures.reprojection_rms_px as f32,
                            source: solution.source.clone(),
                            lens,
                        },
                    };
                    sent.push((*id, action));
                }
                tracing::info!(%dir, spotters = sent.len(), "wand calibration accepted");
                w.phase = WandPhase::Accepted;
                w.message = Some(format!(
                    "saved to {dir}; poses sent to {} spotters",
                    sent.len()
                ));
                for (id, action) in sent {
                    let command = Command {
                        command_id: self.acks.own_command_id(),
                        action,
                    };
                    out.push(Effect::ToSpotters(Box::new(Envelope {
                        spotter_id: id,
                        frame: 0,
                        sender_epoch: self.epoch,
                        sent_unix_ns: now_unix_ns,
                        message: Message::Command(command),
                    })));
                }
            }
            (Err(reason), _) => {
                tracing::error!(%reason, "wand calibration not saved");
                w.message = Some(format!("not saved: {reason}"));
            }
            (Ok(_), None) => {}
        }
        self.publish_wand(at, now_unix_ns, out);
    }

    /// While collecting, the progress every half second.
    pub(super) fn wand_progress_due(
        &mut self,
        at: Duration,
        now_unix_ns: u64,
        out: &mut Vec<Effect>,
    ) {
        if self
            .wand
            .as_ref()
            .is_some_and(|w| w.collecting() && at.saturating_sub(w.last_progress) >= PROGRESS_EVERY)
        {
            self.publish_wand(at, now_unix_ns, out);
        }
    }

    /// When [`Core::wand_progress_due`] next publishes: while collecting,
    /// [`PROGRESS_EVERY`] after the last progress.
    pub(super) fn wand_progress_next(&self) -> Option<Duration> {
        self.wand
            .as_ref()
            .filter(|w| w.collecting())
            .map(|w| w.last_progress + PROGRESS_EVERY)
    }

    /// Publishes where the wand calibration stands.
    fn publish_wand(&mut self, at: Duration, now_unix_ns: u64, out: &mut Vec<Effect>) {
        let Some(w) = &mut self.wand else {
            return;
        };
        w.last_progress = at;
        let report = w.solution.as_ref().map(|s| &s.calibration.report);
        let solved_camera = |id: u16| {
            let s = w.solution.as_ref()?;
            let i = s.spotter_ids.iter().position(|x| *x == id)?;
            s.calibration.report.cameras.get(i)
        };
        let mut ids: Vec<u16> = w.cameras.keys().copied().collect();
        if let Some(s) = &w.solution {
            ids.extend(&s.spotter_ids);
        }
        ids.sort_unstable();
        ids.dedup();
        let cameras = ids
            .into_iter()
            .map(|id| {
                let info = self.spotters.get(id);
                let cover = w.cameras.get(&id);
                let figures = solved_camera(id);
                WandCamera {
                    spotter_id: id,
                    name: info.map(|s| s.name.clone()).unwrap_or_default(),
                    views: cover.map_or(0, |c| c.views),
                    coverage_cols: COVERAGE_COLS,
                    coverage_rows: COVERAGE_ROWS,
                    coverage: cover.map(|c| c.cells.clone()).unwrap_or_default(),
                    width_px: info.map_or(0, |s| s.size_px[0]),
                    height_px: info.map_or(0, |s| s.size_px[1]),
                    samples_used: figures.map(|f| f.samples_used as u32),
                    reprojection_rms_px: figures.map(|f| f.reprojection_rms_px as f32),
                    moved_mm: figures.and_then(|f| f.moved_from_previous_mm.map(|v| v as f32)),
                }
            })
            .collect();
        let progress = WandProgress {
            phase: w.phase,
            collected_s: w
                .ended
                .unwrap_or(at)
                .saturating_sub(w.started)
                .as_secs_f32(),
            cameras,
            grade: report.map(|r| format!("{:?}", r.grade)),
            mean_ray_error_mm: report.map(|r| r.mean_ray_error_mm as f32),
            // A single marker has no length to hold.
            wand_length_rms_mm: report
                .filter(|_| self.cfg.wand.wand().is_ok_and(|w| !w.is_single()))
                .map(|r| r.wand_length_rms_mm as f32),
            samples_used: report.map(|r| r.samples_used as u32),
            message: w.message.clone(),
        };
        out.push(self.envelope(0, 0, now_unix_ns, Message::WandProgress(progress)));
    }
}

/// The grid cell of pixel coordinate `v` in an image `size` pixels across
/// divided into `cells` (pixels outside count in the nearest cell).
fn cell(v: f64, size: u32, cells: u8) -> usize {
    let i = (v / f64::from(size) * f64::from(cells)).floor();
    (i.max(0.0) as usize).min(usize::from(cells) - 1)
}
