//! The calibration report: the figures professionals grade a calibration by.
//!
//! Per camera: the samples it kept, how much of its image they cover, its
//! reprojection RMS, and how far it moved from the previous calibration.
//! Overall: the mean ray error (each marker triangulated from the kept rays
//! alone, the mean distance of those rays from it) and the wand-length
//! error (the first and last markers so triangulated, their distance against
//! the wand's, RMS): both measured without the rigid-wand model the solve
//! used, so they are checks, not the solve's own residuals. The grade is the
//! lower of the two figures' grades ([`Grade::THRESHOLDS`]).

use mimikry_geometry::Intrinsics;
use nalgebra::{Isometry3, Point3};
use serde::{Deserialize, Serialize};

use crate::Wand;
use crate::WandSample;
use crate::bundle::Bundle;
use crate::projection::{least_squares_point, ray};

/// Columns and rows of the coverage grid over each image.
pub const COVERAGE_GRID: (usize, usize) = (8, 6);

/// A calibration's grade, from the mean ray error and the wand-length error.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Grade {
    /// Re-calibrate: something is wrong (a moved camera, a bad lens file).
    Poor,
    /// Usable for rough work.
    Fair,
    /// Fine for animation.
    Good,
    /// Fine for most measurement.
    Great,
    /// As good as the cameras' noise allows at usual distances.
    Excellent,
    /// Sub-0.3 mm wand error at studio distances.
    Exceptional,
}

impl Grade {
    /// `(grade, mean ray error at most mm, wand-length RMS at most mm)`,
    /// best first; below the last, Poor.
    pub const THRESHOLDS: [(Grade, f64, f64); 5] = [
        (Grade::Exceptional, 0.5, 0.3),
        (Grade::Excellent, 0.8, 0.5),
        (Grade::Great, 1.2, 0.8),
        (Grade::Good, 2.0, 1.5),
        (Grade::Fair, 3.5, 3.0),
    ];

    /// The grade of these figures (the lower of the two).
    pub fn of(mean_ray_error_mm: f64, wand_length_rms_mm: f64) -> Grade {
        Grade::THRESHOLDS
            .iter()
            .find(|(_, ray, wand)| mean_ray_error_mm <= *ray && wand_length_rms_mm <= *wand)
            .map_or(Grade::Poor, |(g, _, _)| *g)
    }
}

/// One camera's figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraReport {
    /// The camera (spotter) name.
    pub name: String,
    /// Wand samples whose view from this camera the solve kept.
    pub samples_used: usize,
    /// Views of this camera dropped: outliers, and views of samples left
    /// with fewer than two cameras.
    pub views_dropped: usize,
    /// Share of the image's 8 x 6 grid cells with a kept marker, 0 to 1.
    pub coverage: f64,
    /// RMS of the kept markers' reprojection errors, pixels.
    pub reprojection_rms_px: f64,
    /// Distance of the camera centre from the previous calibration's, mm
    /// (absent without one).
    pub moved_from_previous_mm: Option<f64>,
    /// Rotation from the previous calibration's orientation, degrees.
    pub turned_from_previous_deg: Option<f64>,
    /// How far the adjustment moved the lens's focal length from the
    /// given lens's, percent (absent when the lenses were held).
    pub focal_change_percent: Option<f64>,
    /// How far it moved the principal point, pixels (absent likewise).
    pub principal_point_change_px: Option<f64>,
}

/// The calibration's figures (`report.toml`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Report {
    /// The wand's marker offsets, mm.
    pub wand_mm: Vec<f64>,
    /// Wand samples given.
    pub samples: usize,
    /// Wand samples the solve kept (seen by at least two cameras).
    pub samples_used: usize,
    /// Mean distance of the kept rays from their marker, mm.
    pub mean_ray_error_mm: f64,
    /// RMS of the triangulated first-to-last marker distance minus the wand's, mm.
    pub wand_length_rms_mm: f64,
    /// Mean of the same differences, mm (a scale error).
    pub wand_length_mean_error_mm: f64,
    /// RMS of every kept marker's reprojection error, pixels.
    pub reprojection_rms_px: f64,
    /// The grade.
    pub grade: Grade,
    /// Levenberg-Marquardt iterations.
    pub iterations: usize,
    /// Solves (each after dropping outlier views).
    pub rounds: usize,
    /// How the world frame was set: `l_frame`, `floor_target` or `first_camera`.
    pub world_frame: String,
    /// The L-frame's arms as measured after the solve, mm (long, short).
    pub l_frame_arms_mm: Option<[f64; 2]>,
    /// The L-frame's marker centres above the floor the world frame was
    /// set with, mm (its z = 0 that far below them; absent without an
    /// L-frame, and in reports written before it was given).
    pub l_frame_height_mm: Option<f64>,
    /// Per camera.
    pub cameras: Vec<CameraReport>,
}

/// The report of a solved calibration. `camera_from_world` are the final
/// poses (the frame does not change the figures), `previous_world_from_camera`
/// the cameras' poses before, where known; `given_intrinsics` the lenses
/// the solve was given, `intrinsics` those it ended with (the samples'
/// normalised points undistorted with them): where they differ, the report
/// says how much each lens moved. `l_frame`: the L-frame's arms as
/// measured and its marker height as given, mm, where it set the world.
#[expect(
    clippy::too_many_arguments,
    reason = "every figure needs its inputs; one call site"
)]
pub(crate) fn report(
    names: &[String],
    given_intrinsics: &[Intrinsics],
    intrinsics: &[Intrinsics],
    camera_from_world: &[Isometry3<f64>],
    previous_world_from_camera: &[Option<Isometry3<f64>>],
    samples: &[WandSample],
    wand: &Wand,
    bundle: &Bundle,
    world_frame: &str,
    l_frame: Option<([f64; 2], f64)>,
) -> Report {
    let n = names.len();
    let (gw, gh) = COVERAGE_GRID;
    let mut cells = vec![vec![false; gw * gh]; n];
    let mut used = vec![0usize; n];
    let mut dropped = vec![0usize; n];
    let mut sq_px = vec![0.0f64; n];
    let mut markers_seen = vec![0usize; n];
    for (s, sample) in samples.iter().enumerate() {
        let kept: Vec<_> = sample
            .views
            .iter()
            .zip(&bundle.kept[s])
            .filter(|(_, k)| **k)
            .map(|(v, _)| v)
            .collect();
        for (view, k) in sample.views.iter().zip(&bundle.kept[s]) {
            if !k {
                dropped[view.camera] += 1;
            }
        }
        let Some(pose) = bundle.wands[s] else {
            continue;
        };
        for view in &kept {
            let c = view.camera;
            used[c] += 1;
            for ((px, n), offset) in view
                .pixels
                .iter()
                .zip(&view.normalized)
                .zip(wand.offsets_m())
            {
                let x = camera_from_world[c] * (pose.first + pose.direction.into_inner() * *offset);
                let e_x = intrinsics[c].fx * (x.x / x.z - n.x);
                let e_y = intrinsics[c].fy * (x.y / x.z - n.y);
                sq_px[c] += e_x * e_x + e_y * e_y;
                markers_seen[c] += 1;
                let k = &intrinsics[c];
                let col = ((px.x / f64::from(k.width_px)) * gw as f64).clamp(0.0, gw as f64 - 1.0)
                    as usize;
                let row = ((px.y / f64::from(k.height_px)) * gh as f64).clamp(0.0, gh as f64 - 1.0)
                    as usize;
                cells[c][row * gw + col] = true;
            }
        }
    }
    let rms = |sq: f64, count: usize| {
        if count == 0 {
            f64::NAN
        } else {
            (sq / count as f64).sqrt()
        }
    };
    let figures = triangulation_figures(camera_from_world, samples, Some(&bundle.kept), wand);
    let refined = given_intrinsics != intrinsics;
    let cameras = (0..n)
        .map(|c| {
            let world_from_camera = camera_from_world[c].inverse();
            let previous = previous_world_from_camera[c];
            CameraReport {
                name: names[c].clone(),
                samples_used: used[c],
                views_dropped: dropped[c],
                coverage: cells[c].iter().filter(|x| **x).count() as f64 / (gw * gh) as f64,
                reprojection_rms_px: rms(sq_px[c], markers_seen[c]),
                moved_from_previous_mm: previous.map(|p| {
                    1000.0 * (p.translation.vector - world_from_camera.translation.vector).norm()
                }),
                turned_from_previous_deg: previous.map(|p| {
                    p.rotation
                        .angle_to(&world_from_camera.rotation)
                        .to_degrees()
                }),
                focal_change_percent: refined
                    .then(|| 100.0 * (intrinsics[c].fx / given_intrinsics[c].fx - 1.0)),
                principal_point_change_px: refined.then(|| {
                    (intrinsics[c].cx - given_intrinsics[c].cx)
                        .hypot(intrinsics[c].cy - given_intrinsics[c].cy)
                }),
            }
        })
        .collect();
    Report {
        wand_mm: wand.offsets_mm(),
        samples: samples.len(),
        samples_used: bundle.wands.iter().filter(|w| w.is_some()).count(),
        mean_ray_error_mm: figures.mean_ray_error_mm,
        wand_length_rms_mm: figures.wand_length_rms_mm,
        wand_length_mean_error_mm: figures.wand_length_mean_error_mm,
        reprojection_rms_px: rms(sq_px.iter().sum(), markers_seen.iter().sum()),
        grade: Grade::of(figures.mean_ray_error_mm, figures.wand_length_rms_mm),
        iterations: bundle.iterations,
        rounds: bundle.rounds,
        world_frame: world_frame.to_string(),
        l_frame_arms_mm: l_frame.map(|(arms, _)| arms),
        l_frame_height_mm: l_frame.map(|(_, height)| height),
        cameras,
    }
}

/// The figures of triangulating each sample's markers one by one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TriangulationFigures {
    /// Mean distance of the rays from their marker, mm.
    pub mean_ray_error_mm: f64,
    /// RMS of the first-to-last marker distance minus the wand's, mm.
    pub wand_length_rms_mm: f64,
    /// Mean of the same differences, mm.
    pub wand_length_mean_error_mm: f64,
    /// Samples measured.
    pub samples: usize,
}

/// Each sample's markers triangulated alone (least squares) with the poses
/// `camera_from_world`, from every view or the `kept` ones: how far the
/// rays pass from their marker and how long the wand comes out. With the
/// true poses these are the noise floor a calibration is measured against.
pub fn triangulation_figures(
    camera_from_world: &[Isometry3<f64>],
    samples: &[WandSample],
    kept: Option<&[Vec<bool>]>,
    wand: &Wand,
) -> TriangulationFigures {
    let mut ray_errors = (0.0f64, 0usize);
    let mut lengths = (0.0f64, 0.0f64, 0usize);
    let last = wand.len() - 1;
    for (s, sample) in samples.iter().enumerate() {
        let views: Vec<_> = sample
            .views
            .iter()
            .enumerate()
            .filter(|(v, view)| {
                view.camera < camera_from_world.len()
                    && kept
                        .is_none_or(|k| k.get(s).and_then(|k| k.get(*v)).copied().unwrap_or(false))
            })
            .map(|(_, view)| view)
            .collect();
        if views.len() < 2 {
            continue;
        }
        let mut points: Vec<Point3<f64>> = Vec::with_capacity(wand.len());
        for k in 0..wand.len() {
            let rays: Vec<_> = views
                .iter()
                .map(|v| ray(&camera_from_world[v.camera], &v.normalized[k]))
                .collect();
            let Some(p) = least_squares_point(&rays) else {
                break;
            };
            for (o, d) in &rays {
                let v = p - o;
                ray_errors.0 += (v - d * v.dot(d)).norm();
                ray_errors.1 += 1;
            }
            points.push(p);
        }
        if points.len() == wand.len() {
            let e = (points[last] - points[0]).norm() - wand.length_m();
            lengths.0 += e;
            lengths.1 += e * e;
            lengths.2 += 1;
        }
    }
    let count = lengths.2.max(1) as f64;
    TriangulationFigures {
        mean_ray_error_mm: 1000.0 * ray_errors.0 / ray_errors.1.max(1) as f64,
        wand_length_rms_mm: 1000.0 * (lengths.1 / count).sqrt(),
        wand_length_mean_error_mm: 1000.0 * lengths.0 / count,
        samples: lengths.2,
    }
}

impl Report {
    /// The report as TOML (`report.toml`).
    pub fn to_toml(&self) -> Result<String, toml::ser::Error> {
        toml::to_string_pretty(self)
    }

    /// A report read back from TOML; `source` names it in the error.
    pub fn from_toml(source: &str, text: &str) -> Result<Report, String> {
        toml::from_str(text).map_err(|e| format!("{source}: {e}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grade_is_the_lower_of_the_two_figures() {
        assert_eq!(Grade::of(0.3, 0.2), Grade::Exceptional);
        assert_eq!(Grade::of(0.3, 0.4), Grade::Excellent);
        assert_eq!(Grade::of(1.0, 0.2), Grade::Great);
        assert_eq!(Grade::of(2.0, 1.5), Grade::Good);
        assert_eq!(Grade::of(3.0, 0.1), Grade::Fair);
        assert_eq!(Grade::of(0.1, 4.0), Grade::Poor);
        assert_eq!(Grade::of(f64::NAN, 0.1), Grade::Poor);
    }
}
