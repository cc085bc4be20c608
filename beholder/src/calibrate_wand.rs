//! `beholder calibrate-wand`: a recorded wand calibration solved offline.
//!
//! Reads the spotters' 2D detections from a ray recording (the L-frame
//! lying still first, then the wave), each spotter's intrinsics from
//! `DIR/<name>.yaml`, solves every camera together
//! (`mimikry-calibration`, each lens refined in the adjustment unless
//! held) and writes `<name>.pose.toml` per spotter, `<name>.yaml` (the
//! refined lens, camera_info) where the lens was refined, and
//! `report.toml` into the output directory. Files already there are moved
//! to `previous/` first (the report compares against them; copying them
//! back rolls the calibration back).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use mimikry_calibration::recorded::{Instant, l_frame_views, split_l_frame};
use mimikry_calibration::world::LFrame;
use mimikry_calibration::{
    CameraInput, IdentifyOptions, Report, SolveOptions, TimedBlobs, Wand, WorldFrame,
    aligned_samples, samples_from_blobs, solve,
};
use mimikry_geometry::{DistortedPx, PoseFile, read_camera_info, write_camera_info};
use mimikry_recording::ReadOptions;
use mimikry_replay::blobs::{BlobFrame, recorded_blobs};

/// What `calibrate-wand` is given.
#[derive(Debug, Clone)]
pub struct CalibrateWand {
    /// The ray recording.
    pub recording: PathBuf,
    /// The directory of the spotters' camera_info YAML files.
    pub intrinsics_dir: PathBuf,
    /// The wand.
    pub wand: Wand,
    /// Where the pose files and the report go.
    pub out_dir: PathBuf,
    /// How the recording is read.
    pub read: ReadOptions,
    /// Refine each lens in the adjustment (else the lenses are taken as given).
    pub refine_lens: bool,
    /// The L-frame, its markers' height above the floor among it.
    pub l_frame: LFrame,
}

/// What it did.
#[derive(Debug, Clone)]
pub struct CalibrateWandSummary {
    /// The report (also written as `report.toml`).
    pub report: Report,
    /// Instants of the L-frame stretch.
    pub l_frame_instants: usize,
    /// Wand samples found in the wave.
    pub samples: usize,
    /// Whether the samples were brought to common instants by the
    /// cameras' exposure times (free-running cameras).
    pub aligned: bool,
    /// The files written.
    pub written: Vec<PathBuf>,
}

pub use crate::core::WandSolution;

/// Runs the calibration.
pub fn calibrate_wand(args: &CalibrateWand) -> Result<CalibrateWandSummary> {
    let blobs = recorded_blobs(&args.recording, args.read)
        .with_context(|| format!("reading {}", args.recording.display()))?;
    if let Some(t) = &blobs.truncation {
        tracing::warn!(recording = %args.recording.display(), "{t}");
    }
    let solution = solve_frames(
        &blobs.names,
        &blobs.frames,
        &args.intrinsics_dir,
        &args.out_dir,
        &args.wand,
        args.refine_lens,
        &args.l_frame,
    )
    .with_context(|| format!("calibrating from {}", args.recording.display()))?;
    let written = write_solution(&args.out_dir, &solution)?;
    Ok(CalibrateWandSummary {
        l_frame_instants: solution.l_frame_instants,
        samples: solution.samples,
        aligned: solution.aligned,
        report: solution.calibration.report,
        written,
    })
}

/// Solves the spotters' blobs of `frames` (the L-frame lying still
/// first, then the wave): each spotter's intrinsics from
/// `intrinsics_dir/<name>.yaml`, its previous pose (for the report) from
/// `out_dir/<name>.pose.toml` where there is one; the lenses refined in
/// the adjustment if `refine_lens`; the world's floor `l_frame.height_m`
/// below the L-frame's marker centres. The beholder's live wand
/// calibration calls it too (`[wand] refine_lens`, `l_frame_height_mm`).
pub fn solve_frames(
    names: &BTreeMap<u16, String>,
    frames: &[BlobFrame],
    intrinsics_dir: &Path,
    out_dir: &Path,
    wand: &Wand,
    refine_lens: bool,
    l_frame: &LFrame,
) -> Result<WandSolution> {
    let mut ids: Vec<u16> = frames
        .iter()
        .flat_map(|f| f.blobs_px.keys().copied())
        .collect();
    ids.sort_unstable();
    ids.dedup();
    let mut cameras = Vec::with_capacity(ids.len());
    for id in &ids {
        let Some(name) = names.get(id) else {
            bail!(
                "spotter {id} sent rays but no Hello, so its name (and intrinsics file) is unknown"
            );
        };
        let yaml = intrinsics_dir.join(format!("{name}.yaml"));
        let (_, intrinsics) =
            read_camera_info(&yaml).with_context(|| format!("spotter {id} ({name})"))?;
        let pose_path = out_dir.join(format!("{name}.pose.toml"));
        let previous = if pose_path.exists() {
            let pose = PoseFile::read(&pose_path)?;
            Some(
                pose.world_from_camera()
                    .map_err(|reason| anyhow::anyhow!("{}: {reason}", pose_path.display()))?,
            )
        } else {
            None
        };
        cameras.push(CameraInput {
            name: name.clone(),
            intrinsics,
            floor_target_world_from_camera: None,
            previous_world_from_camera: previous,
        });
    }
    if cameras.len() < 2 {
        bail!(
            "rays of {} spotter(s); a wand calibration needs two or more",
            cameras.len()
        );
    }
    let instants: Vec<Instant> = frames
        .iter()
        .map(|f| {
            ids.iter()
                .map(|id| {
                    f.blobs_px.get(id).map(|px| {
                        px.iter()
                            .map(|p| DistortedPx { x: p[0], y: p[1] })
                            .collect()
                    })
                })
                .collect()
        })
        .collect();
    let split = split_l_frame(instants);
    let intrinsics: Vec<_> = cameras.iter().map(|c| c.intrinsics).collect();
    let views = l_frame_views(&intrinsics, &split.l_frame_px);
    if views.len() < 2 {
        bail!(
            "the take does not start with the L-frame seen still by two cameras ({} did); \
             lay it on the floor and start before waving",
            views.len()
        );
    }
    let wave_frames = &frames[split.l_frame_instants.min(frames.len())..];
    let (samples, rejections, aligned) = if let Some(timed) = timed_wave(&ids, wave_frames) {
        let (samples, rejections) = aligned_samples(
            &intrinsics,
            &timed.blobs,
            wand,
            &IdentifyOptions::default(),
            timed.rate_hz,
        )?;
        (samples, rejections, true)
    } else {
        let (samples, rejections) =
            samples_from_blobs(&intrinsics, split.wave, wand, &IdentifyOptions::default());
        (samples, rejections, false)
    };
    tracing::info!(
        samples = samples.len(),
        ?rejections,
        aligned,
        "wand samples"
    );
    let world = WorldFrame::LFrame {
        frame: *l_frame,
        views,
    };
    let mut options = SolveOptions::default();
    if !refine_lens {
        options.bundle.refine_lens = None;
    }
    let calibration = solve(&cameras, &samples, wand, &world, &options)?;
    let source = if wand.is_single() {
        "single marker".to_string()
    } else {
        format!(
            "wand {}",
            wand.offsets_mm()
                .iter()
                .map(|v| format!("{v}"))
                .collect::<Vec<_>>()
                .join(",")
        )
    };
    Ok(WandSolution {
        spotter_ids: ids,
        names: cameras.into_iter().map(|c| c.name).collect(),
        calibration,
        source,
        l_frame_instants: split.l_frame_instants,
        samples: samples.len(),
        aligned,
    })
}

/// A wave's frames with when each camera exposed them.
struct TimedWave {
    /// Each camera frame once (a frame given again for a second trigger
    /// is left out), seconds from the first.
    blobs: Vec<TimedBlobs>,
    /// The cameras' frame rate: the median of their frames' spacings, Hz.
    rate_hz: f64,
}

/// The wave's frames as free-running cameras exposed them, if every
/// spotter said when (its Rays carried an exposure and its clock offset
/// was known) in every frame it sent; `None` otherwise (triggered cameras,
/// old recordings: the samples are grouped by frame number).
fn timed_wave(ids: &[u16], frames: &[BlobFrame]) -> Option<TimedWave> {
    let origin = frames
        .iter()
        .flat_map(|f| f.exposed.values())
        .map(|e| e.first_row_mid_unix_ns)
        .min()?;
    let mut seen = std::collections::BTreeSet::new();
    let mut blobs = Vec::new();
    let mut starts: Vec<Vec<f64>> = vec![Vec::new(); ids.len()];
    for f in frames {
        for (id, px) in &f.blobs_px {
            let e = f.exposed.get(id)?;
            let camera = ids.iter().position(|i| i == id)?;
            if !seen.insert((*id, e.camera_frame)) {
                continue;
            }
            let first_row_s = (e.first_row_mid_unix_ns - origin) as f64 * 1e-9;
            starts[camera].push(first_row_s);
            blobs.push(TimedBlobs {
                camera,
                blobs_px: px
                    .iter()
                    .map(|p| DistortedPx { x: p[0], y: p[1] })
                    .collect(),
                first_row_s,
                readout_s: f64::from(e.readout_ns) * 1e-9,
                rows_px: e.rows_px,
            });
        }
    }
    let mut spacings: Vec<f64> = starts
        .iter_mut()
        .flat_map(|s| {
            s.sort_by(f64::total_cmp);
            s.windows(2).map(|w| w[1] - w[0]).collect::<Vec<_>>()
        })
        .filter(|d| *d > 0.0)
        .collect();
    spacings.sort_by(f64::total_cmp);
    let median = *spacings.get(spacings.len() / 2)?;
    Some(TimedWave {
        blobs,
        rate_hz: 1.0 / median,
    })
}

/// Writes `<name>.pose.toml` per spotter and `report.toml` into `out_dir`,
/// the files already there moved to `out_dir/previous/` first; returns
/// the files written.
pub fn write_solution(out_dir: &Path, solution: &WandSolution) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    keep_previous(out_dir, &solution.names)?;
    let calibration = &solution.calibration;
    let n = solution.names.len();
    if [
        calibration.world_from_camera.len(),
        calibration.intrinsics.len(),
        calibration.report.cameras.len(),
    ] != [n; 3]
    {
        bail!(
            "a wand solution of {n} spotters with {} poses, {} lenses and {} camera reports",
            calibration.world_from_camera.len(),
            calibration.intrinsics.len(),
            calibration.report.cameras.len()
        );
    }
    let mut written = Vec::new();
    for (((name, pose), lens), figures) in solution
        .names
        .iter()
        .zip(&calibration.world_from_camera)
        .zip(&calibration.intrinsics)
        .zip(&calibration.report.cameras)
    {
        let path = out_dir.join(format!("{name}.pose.toml"));
        PoseFile::new(pose, figures.reprojection_rms_px, &solution.source, 0.0).write(&path)?;
        written.push(path);
        if figures.focal_change_percent.is_some() {
            let path = out_dir.join(format!("{name}.yaml"));
            write_camera_info(&path, name, lens)?;
            written.push(path);
        }
    }
    let report_path = out_dir.join("report.toml");
    let text = calibration
        .report
        .to_toml()
        .context("writing the report as TOML")?;
    std::fs::write(&report_path, text)
        .with_context(|| format!("writing {}", report_path.display()))?;
    written.push(report_path);
    Ok(written)
}

/// Moves the cameras' pose and lens files (and the report) in `dir` to
/// `dir/previous/`.
fn keep_previous(dir: &Path, names: &[String]) -> Result<()> {
    let previous = dir.join("previous");
    let names = names
        .iter()
        .flat_map(|name| [format!("{name}.pose.toml"), format!("{name}.yaml")])
        .chain(std::iter::once("report.toml".to_string()));
    for name in names {
        let from = dir.join(&name);
        if from.exists() {
            std::fs::create_dir_all(&previous)
                .with_context(|| format!("creating {}", previous.display()))?;
            let to = previous.join(&name);
            std::fs::rename(&from, &to)
                .with_context(|| format!("moving {} to {}", from.display(), to.display()))?;
        }
    }
    Ok(())
}
