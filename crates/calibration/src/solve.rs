//! The whole calibration: initial poses, bundle adjustment, world frame, report.

use mimikry_geometry::{DistortedPx, Intrinsics};
use nalgebra::{Isometry3, Point3, Vector2};

use crate::bundle::{BundleOptions, adjust};
use crate::initial::chain_poses;
use crate::report::report;
use crate::world::{
    LFrame, LFrameView, check_l_frame_height_m, find_l_frame, l_frame_scale, world_from_centres,
    world_from_l_frame,
};
use crate::{CalibrationError, Report, Wand, WandSample};

/// One camera to calibrate.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraInput {
    /// The spotter's name.
    pub name: String,
    /// Its intrinsics (the samples' views are undistorted with them).
    pub intrinsics: Intrinsics,
    /// Its pose from the floor target, where it has one.
    pub floor_target_world_from_camera: Option<Isometry3<f64>>,
    /// Its pose before this calibration, for the report's comparison.
    pub previous_world_from_camera: Option<Isometry3<f64>>,
}

impl CameraInput {
    /// A camera with only its intrinsics (no floor-target or previous pose).
    pub fn new(name: impl Into<String>, intrinsics: Intrinsics) -> CameraInput {
        CameraInput {
            name: name.into(),
            intrinsics,
            floor_target_world_from_camera: None,
            previous_world_from_camera: None,
        }
    }
}

/// How the world frame is set.
#[derive(Debug, Clone, PartialEq)]
pub enum WorldFrame {
    /// From an L-frame of three markers on the floor: the floor (z = 0)
    /// its markers' height below their centres.
    LFrame {
        /// Its arms and its markers' height.
        frame: LFrame,
        /// The cameras' views of it.
        views: Vec<LFrameView>,
    },
    /// From the floor target's poses (at least three cameras must have one).
    FloorTarget,
    /// The first camera at the origin (tests and debugging).
    FirstCamera,
}

/// The calibration's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveOptions {
    /// Samples two cameras must share for one to be placed from the other.
    pub min_shared_samples: usize,
    /// The bundle adjustment's settings.
    pub bundle: BundleOptions,
}

impl Default for SolveOptions {
    fn default() -> Self {
        SolveOptions {
            min_shared_samples: 30,
            bundle: BundleOptions::default(),
        }
    }
}

/// A solved calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// Each camera's pose in the world frame (the order of the inputs).
    pub world_from_camera: Vec<Isometry3<f64>>,
    /// Each camera's lens: refined by the adjustment
    /// ([`BundleOptions::refine_lens`]), or as given.
    pub intrinsics: Vec<Intrinsics>,
    /// The figures.
    pub report: Report,
    /// Per sample, per view: whether the solve kept it (false: an outlier,
    /// or its sample had fewer than two views left).
    pub kept: Vec<Vec<bool>>,
}

/// Calibrates `cameras` from the wand `samples`: initial poses from the
/// floor target if every camera has one, else chained from essential
/// matrices (rooted at the camera with most samples); bundle adjustment;
/// the world frame; the report.
pub fn solve(
    cameras: &[CameraInput],
    samples: &[WandSample],
    wand: &Wand,
    world: &WorldFrame,
    options: &SolveOptions,
) -> Result<Calibration, CalibrationError> {
    if cameras.len() < 2 {
        return Err(CalibrationError::Input {
            reason: format!(
                "a wand calibration needs two cameras, got {}",
                cameras.len()
            ),
        });
    }
    if let WorldFrame::LFrame { frame, .. } = world {
        check_l_frame_height_m(frame.height_m)
            .map_err(|reason| CalibrationError::Input { reason })?;
    }
    let names: Vec<String> = cameras.iter().map(|c| c.name.clone()).collect();
    let mut per_camera = vec![0usize; cameras.len()];
    for v in samples.iter().flat_map(|s| &s.views) {
        match per_camera.get_mut(v.camera) {
            Some(count) => *count += 1,
            None => {
                return Err(CalibrationError::Input {
                    reason: format!("a view of camera {} of {}", v.camera, cameras.len()),
                });
            }
        }
    }
    let (initial, fixed) = if let Some(poses) = cameras
        .iter()
        .map(|c| c.floor_target_world_from_camera.map(|p| p.inverse()))
        .collect::<Option<Vec<_>>>()
    {
        (poses, 0)
    } else {
        let root = (0..cameras.len())
            .max_by_key(|&c| per_camera[c])
            .unwrap_or(0);
        (
            chain_poses(&names, samples, wand, root, options.min_shared_samples)?,
            root,
        )
    };
    let given: Vec<Intrinsics> = cameras.iter().map(|c| c.intrinsics).collect();
    let mut bundle = adjust(&initial, &given, samples, wand, fixed, &options.bundle)?;
    if wand.is_single() {
        let scale = single_marker_scale(cameras, &bundle, world)?;
        bundle = scaled(bundle, scale);
    }
    // With refined lenses every normalised point is undistorted again.
    let refined_samples;
    let samples = if bundle.lenses == given {
        samples
    } else {
        refined_samples = undistort_samples(samples, &bundle.lenses)?;
        &refined_samples
    };
    let (world_from_solve, frame_name, l_frame) = match world {
        WorldFrame::LFrame { frame, views } => {
            let views = undistort_l_frame(views, &bundle.lenses)?;
            let found = find_l_frame(&bundle.camera_from_world, &views, frame)?;
            let [corner, long, short] = found.markers;
            let arms = [
                1000.0 * (long - corner).norm(),
                1000.0 * (short - corner).norm(),
            ];
            (
                world_from_l_frame(&found, frame)?,
                "l_frame",
                Some((arms, 1000.0 * frame.height_m)),
            )
        }
        WorldFrame::FloorTarget => {
            let (solved, target) = floor_target_centres(cameras, &bundle.camera_from_world);
            (world_from_centres(&solved, &target)?, "floor_target", None)
        }
        // The world is camera 0's frame: world_from_solve = camera0_from_solve.
        WorldFrame::FirstCamera => (bundle.camera_from_world[0], "first_camera", None),
    };
    let previous: Vec<Option<Isometry3<f64>>> = cameras
        .iter()
        .map(|c| c.previous_world_from_camera)
        .collect();
    let bundle = bundle_in_world(bundle, &world_from_solve);
    let report = report(
        &names,
        &given,
        &bundle.lenses,
        &bundle.camera_from_world,
        &previous,
        samples,
        wand,
        &bundle,
        frame_name,
        l_frame,
    );
    Ok(Calibration {
        world_from_camera: bundle
            .camera_from_world
            .iter()
            .map(|c| c.inverse())
            .collect(),
        intrinsics: bundle.lenses,
        report,
        kept: bundle.kept,
    })
}

/// A normalised point of a distorted pixel, or the error naming it.
fn normalized(
    lens: &Intrinsics,
    camera: usize,
    px: &DistortedPx,
) -> Result<Vector2<f64>, CalibrationError> {
    lens.undistort(*px)
        .map(|n| Vector2::new(n.x, n.y))
        .map_err(|e| CalibrationError::Solve {
            reason: format!("camera {camera}'s refined lens cannot undistort a wand pixel: {e}"),
        })
}

/// The samples' points undistorted with `lenses`.
fn undistort_samples(
    samples: &[WandSample],
    lenses: &[Intrinsics],
) -> Result<Vec<WandSample>, CalibrationError> {
    let mut out = samples.to_vec();
    for view in out.iter_mut().flat_map(|s| &mut s.views) {
        view.normalized = view
            .pixels
            .iter()
            .map(|px| normalized(&lenses[view.camera], view.camera, px))
            .collect::<Result<_, _>>()?;
    }
    Ok(out)
}

/// The L-frame's views undistorted with `lenses`.
fn undistort_l_frame(
    views: &[LFrameView],
    lenses: &[Intrinsics],
) -> Result<Vec<LFrameView>, CalibrationError> {
    let mut out = views.to_vec();
    for view in &mut out {
        let Some(lens) = lenses.get(view.camera) else {
            return Err(CalibrationError::Input {
                reason: format!(
                    "an L-frame view of camera {} of {}",
                    view.camera,
                    lenses.len()
                ),
            });
        };
        view.normalized = view
            .pixels
            .iter()
            .map(|px| normalized(lens, view.camera, px))
            .collect::<Result<_, _>>()?;
    }
    Ok(out)
}

/// The bundle's cameras and wands moved into the world frame.
fn bundle_in_world(
    mut bundle: crate::bundle::Bundle,
    world_from_solve: &Isometry3<f64>,
) -> crate::bundle::Bundle {
    let solve_from_world = world_from_solve.inverse();
    for c in &mut bundle.camera_from_world {
        *c *= solve_from_world;
    }
    for w in bundle.wands.iter_mut().flatten() {
        w.first = world_from_solve * w.first;
        w.direction = world_from_solve.rotation * w.direction;
    }
    bundle
}

/// A single marker's solve has the initial poses' scale: the factor that
/// brings it to metres, from the L-frame's arms as the solved cameras
/// triangulate them, or from the spread of the floor-target poses' centres
/// against the solved ones (a similarity's scale).
fn single_marker_scale(
    cameras: &[CameraInput],
    bundle: &crate::bundle::Bundle,
    world: &WorldFrame,
) -> Result<f64, CalibrationError> {
    let scale = match world {
        WorldFrame::LFrame { frame, views } => {
            let views = undistort_l_frame(views, &bundle.lenses)?;
            l_frame_scale(&bundle.camera_from_world, &views, frame)?
        }
        WorldFrame::FloorTarget => {
            let (solved, target) = floor_target_centres(cameras, &bundle.camera_from_world);
            let spread = |points: &[Point3<f64>]| {
                let mean = points
                    .iter()
                    .map(|p| p.coords)
                    .sum::<nalgebra::Vector3<f64>>()
                    / points.len().max(1) as f64;
                points
                    .iter()
                    .map(|p| (p.coords - mean).norm_squared())
                    .sum::<f64>()
            };
            if solved.len() < 2 {
                return Err(CalibrationError::World {
                    reason: format!(
                        "a single marker takes its scale from the floor target's poses, and {} camera(s) have one (needs 2)",
                        solved.len()
                    ),
                });
            }
            (spread(&target) / spread(&solved)).sqrt()
        }
        WorldFrame::FirstCamera => {
            return Err(CalibrationError::World {
                reason: "a single marker has no length to set the scale: lay the L-frame, or give the floor target's poses".into(),
            });
        }
    };
    if !(scale.is_finite() && scale > 0.0) {
        return Err(CalibrationError::World {
            reason: format!("the single marker's scale came out {scale}"),
        });
    }
    Ok(scale)
}

/// The bundle with every length times `scale` (about the solve's origin).
fn scaled(mut bundle: crate::bundle::Bundle, scale: f64) -> crate::bundle::Bundle {
    for c in &mut bundle.camera_from_world {
        c.translation.vector *= scale;
    }
    for w in bundle.wands.iter_mut().flatten() {
        w.first.coords *= scale;
    }
    bundle
}

/// The solved and the floor-target camera centres of every camera that has
/// a floor-target pose.
fn floor_target_centres(
    cameras: &[CameraInput],
    camera_from_world: &[Isometry3<f64>],
) -> (Vec<Point3<f64>>, Vec<Point3<f64>>) {
    cameras
        .iter()
        .zip(camera_from_world)
        .filter_map(|(c, solved)| {
            let target = c.floor_target_world_from_camera?;
            Some((
                Point3::from(solved.inverse().translation.vector),
                Point3::from(target.translation.vector),
            ))
        })
        .unzip()
}
