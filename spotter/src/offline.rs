//! The offline commands: `spotter detect`, `calibrate-intrinsics` and
//! `estimate-pose`.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use mimikry_detection::{DetectConfig, Detector, GreyView};
use mimikry_geometry::{Intrinsics, PoseFile, read_camera_info, write_camera_info};

use crate::calib::{BoardSpec, Calibration, calibrate, estimate_pose, find_corners};
use crate::leds::Lighting;
use crate::source::{CaptureRequest, FrameSource, image_paths, read_grey_image};

/// What `detect` found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DetectSummary {
    /// Images read.
    pub images: usize,
    /// Blobs written.
    pub blobs: usize,
}

/// Finds the markers in every image `input` names and writes the blobs CSV
/// of docs/design.md (`file,x_px,y_px,area_px,mean_intensity`, distorted pixels,
/// origin at the centre of the top-left pixel; `file` is the image's name).
pub fn detect_images(input: &str, cfg: &DetectConfig, out: &Path) -> Result<DetectSummary> {
    let paths = image_paths(input)?;
    let file = std::fs::File::create(out).with_context(|| format!("creating {}", out.display()))?;
    let mut w = std::io::BufWriter::new(file);
    writeln!(w, "file,x_px,y_px,area_px,mean_intensity")?;
    let mut detector = Detector::new();
    let mut blobs = 0;
    for path in &paths {
        let image = read_grey_image(path)?;
        let found = detector
            .detect(&image.view(), cfg)
            .with_context(|| path.display().to_string())?;
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        for b in found {
            writeln!(
                w,
                "{name},{:.4},{:.4},{},{:.1}",
                b.centre.x, b.centre.y, b.area_px, b.mean_intensity
            )?;
        }
        blobs += found.len();
    }
    w.flush()
        .with_context(|| format!("writing {}", out.display()))?;
    Ok(DetectSummary {
        images: paths.len(),
        blobs,
    })
}

/// One view of the calibration board.
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    /// Where it came from (file name or `frame N`).
    pub name: String,
    /// Its corners, OpenCV's order.
    pub corners: Vec<[f32; 2]>,
}

impl AsRef<[[f32; 2]]> for View {
    fn as_ref(&self) -> &[[f32; 2]] {
        &self.corners
    }
}

/// Whether `corners` is nearly the same view as one already taken: every
/// corner within `min_shift_px` on average of an accepted view's.
pub fn is_near_duplicate(accepted: &[View], corners: &[[f32; 2]], min_shift_px: f64) -> bool {
    accepted.iter().any(|v| {
        let shift: f64 = v
            .corners
            .iter()
            .zip(corners)
            .map(|(a, b)| f64::from((a[0] - b[0]).hypot(a[1] - b[1])))
            .sum::<f64>()
            / corners.len().max(1) as f64;
        shift < min_shift_px
    })
}

/// A finished calibration with the views it used.
#[derive(Debug, Clone)]
pub struct CalibrationReport {
    /// The result.
    pub calibration: Calibration,
    /// The views, in the order of `calibration.per_view_rms_px`.
    pub views: Vec<View>,
    /// Images where the board was not found.
    pub rejected: Vec<String>,
}

impl CalibrationReport {
    /// The report printed by `calibrate-intrinsics`: RMS and the worst views.
    pub fn text(&self) -> String {
        let c = &self.calibration;
        let i = &c.intrinsics;
        let mut s = format!(
            "{} views, RMS reprojection error {:.3} px\n\
             fx {:.2} fy {:.2} cx {:.2} cy {:.2} px; k1 {:.5} k2 {:.5} p1 {:.5} p2 {:.5} k3 {:.5}\n",
            self.views.len(),
            c.rms_px,
            i.fx,
            i.fy,
            i.cx,
            i.cy,
            i.distortion[0],
            i.distortion[1],
            i.distortion[2],
            i.distortion[3],
            i.distortion[4]
        );
        let mut order: Vec<usize> = (0..c.per_view_rms_px.len()).collect();
        order.sort_by(|&a, &b| c.per_view_rms_px[b].total_cmp(&c.per_view_rms_px[a]));
        s.push_str("worst views:");
        for &k in order.iter().take(3) {
            s.push_str(&format!(
                " {} {:.3} px;",
                self.views[k].name, c.per_view_rms_px[k]
            ));
        }
        s.pop();
        s.push('\n');
        if !self.rejected.is_empty() {
            s.push_str(&format!(
                "not used: {} image(s): {}\n",
                self.rejected.len(),
                self.rejected.join(", ")
            ));
        }
        s
    }
}

/// Calibrates from image files.
pub fn calibrate_from_images(images: &str, board: &BoardSpec) -> Result<CalibrationReport> {
    let paths = image_paths(images)?;
    let mut loaded = Vec::with_capacity(paths.len());
    for path in &paths {
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        loaded.push((name, read_grey_image(path)?));
    }
    // The camera's size is the one most images have; others are set aside.
    let mut sizes: Vec<(u32, u32)> = loaded.iter().map(|(_, i)| (i.width, i.height)).collect();
    sizes.sort_unstable();
    let size = sizes
        .chunk_by(|a, b| a == b)
        .max_by_key(|run| run.len())
        .map(|run| run[0]);
    let mut views = Vec::new();
    let mut rejected = Vec::new();
    for (name, image) in &loaded {
        if Some((image.width, image.height)) != size {
            rejected.push(format!(
                "{name} ({}x{}, not the camera's size)",
                image.width, image.height
            ));
            continue;
        }
        let view = image.view();
        match find_corners(&view, board)? {
            Some(corners) => views.push(View {
                name: name.clone(),
                corners,
            }),
            None => rejected.push(name.clone()),
        }
    }
    let (w, h) = size.unwrap_or((0, 0));
    let calibration = calibrate(&views, board, w, h).with_context(|| {
        format!(
            "calibrating from {images} (board {} with {} mm squares)",
            board.name(),
            board.square_mm
        )
    })?;
    Ok(CalibrationReport {
        calibration,
        views,
        rejected,
    })
}

/// Calibrates live from a camera: takes views until `wanted` distinct ones
/// are found (near-duplicates skipped), printing "n/wanted views".
pub fn calibrate_live(
    source: &mut dyn FrameSource,
    board: &BoardSpec,
    wanted: usize,
    max_frames: u64,
    progress: &mut dyn FnMut(&str),
) -> Result<CalibrationReport> {
    let (w, h) = source.size();
    source.show_calibration_board(board.cols, board.rows, board.square_mm);
    // A view must move the board by 2 % of the image diagonal on average.
    let min_shift = 0.02 * f64::from(w).hypot(f64::from(h));
    let mut views: Vec<View> = Vec::new();
    let mut frame = 0u64;
    while views.len() < wanted {
        frame += 1;
        if frame > max_frames {
            bail!(
                "only {} of {wanted} views after {max_frames} frames; move the board through the whole image",
                views.len()
            );
        }
        let captured = source.capture(&CaptureRequest {
            frame,
            trigger_unix_ns: 0,
            lighting: Lighting::White,
        })?;
        let view = GreyView {
            width: captured.width,
            height: captured.height,
            data: captured.data,
        };
        let Some(corners) = find_corners(&view, board)? else {
            continue;
        };
        if is_near_duplicate(&views, &corners, min_shift) {
            continue;
        }
        views.push(View {
            name: format!("frame {frame}"),
            corners,
        });
        progress(&format!("{}/{wanted} views", views.len()));
    }
    let calibration = calibrate(&views, board, w, h)?;
    Ok(CalibrationReport {
        calibration,
        views,
        rejected: Vec::new(),
    })
}

/// Writes the intrinsics as ROS camera_info YAML.
pub fn write_intrinsics(path: &Path, name: &str, intrinsics: &Intrinsics) -> Result<()> {
    write_camera_info(path, name, intrinsics).with_context(|| format!("writing {}", path.display()))
}

/// Arguments of `estimate-pose`.
#[derive(Debug, Clone)]
pub struct EstimatePoseArgs {
    /// The board image.
    pub image: PathBuf,
    /// camera_info YAML.
    pub intrinsics: PathBuf,
    /// The board.
    pub board: BoardSpec,
    /// Where to write the pose file.
    pub out: PathBuf,
}

/// Estimates the pose from one image and writes the pose file.
pub fn estimate_pose_file(args: &EstimatePoseArgs) -> Result<PoseFile> {
    let (_, intrinsics) = read_camera_info(&args.intrinsics)?;
    let image = read_grey_image(&args.image)?;
    let view = image.view();
    let estimate = estimate_pose(&view, &intrinsics, &args.board)
        .with_context(|| format!("estimating the pose from {}", args.image.display()))?;
    let file = PoseFile::new(
        &estimate.world_from_camera,
        estimate.rms_px,
        &args.board.name(),
        args.board.square_mm,
    );
    file.write(&args.out)?;
    Ok(file)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn near_duplicates_are_skipped() {
        let a = View {
            name: "a".into(),
            corners: vec![[10.0, 10.0], [20.0, 10.0]],
        };
        assert!(is_near_duplicate(
            std::slice::from_ref(&a),
            &[[11.0, 10.0], [21.0, 10.0]],
            5.0
        ));
        assert!(!is_near_duplicate(&[a], &[[30.0, 10.0], [40.0, 10.0]], 5.0));
    }
}
