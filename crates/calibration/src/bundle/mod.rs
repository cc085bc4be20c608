//! Sparse bundle adjustment of every camera pose and every wand sample,
//! and optionally every camera's lens.
//!
//! Unknowns: each camera's `camera_from_world` (6 each; one camera held
//! fixed, which fixes the gauge; the wand's lengths fix the scale), when
//! asked its lens (focal scale, principal point, k1, k2: 5 more, held near
//! the lens as given by a weak prior) and each sample's wand (its first
//! marker, 3, and its direction, 2). Residuals: each marker's reprojection
//! in distorted pixels (the spotter's detection, OpenCV's lens model).
//! Levenberg-Marquardt on the reduced camera system: the samples' 5x5
//! blocks are eliminated (Schur complement), the dense system of the
//! cameras' unknowns solved by Cholesky, the samples back-substituted.
//! Huber loss; after convergence, views whose worst marker is off by more
//! than the outlier limit are dropped and the solve repeated.

mod options;
mod state;

use mimikry_geometry::Intrinsics;
use nalgebra::{Isometry3, Unit, Vector3};

use crate::projection::{least_squares_point, ray, residual};
use crate::{CalibrationError, Wand, WandSample};
use state::State;

pub use crate::wand_pose::WandPose;
pub use options::{BundleOptions, LensPrior};

/// What the bundle adjustment found.
#[derive(Debug, Clone)]
pub struct Bundle {
    /// Each camera's pose, in the frame of the initial poses (the camera
    /// held fixed stays where it was).
    pub camera_from_world: Vec<Isometry3<f64>>,
    /// Each camera's lens: refined, or as given.
    pub lenses: Vec<Intrinsics>,
    /// Each sample's wand; `None` for a sample fewer than two cameras kept.
    pub wands: Vec<Option<WandPose>>,
    /// Per sample, per view: whether the view was kept (false: an outlier,
    /// or its sample was left with fewer than two views).
    pub kept: Vec<Vec<bool>>,
    /// Levenberg-Marquardt iterations, all solves together.
    pub iterations: usize,
    /// Solves (rounds of outlier rejection).
    pub rounds: usize,
}

/// The camera translation to hold for the scale of a single marker's
/// solve: the component that a scaling about the fixed camera's centre
/// moves most (camera, axis).
fn scale_hold(camera_from_world: &[Isometry3<f64>], fixed: usize) -> Option<(usize, usize)> {
    let centre = |p: &Isometry3<f64>| p.inverse().translation.vector;
    let fixed_centre = centre(camera_from_world.get(fixed)?);
    let mut best = None;
    let mut largest = 0.0;
    for (c, pose) in camera_from_world.iter().enumerate() {
        if c == fixed {
            continue;
        }
        let moved = pose.rotation * (centre(pose) - fixed_centre);
        for axis in 0..3 {
            if moved[axis].abs() > largest {
                largest = moved[axis].abs();
                best = Some((c, axis));
            }
        }
    }
    best
}

/// Each sample's wand triangulated with `poses` from the kept views;
/// `None` where fewer than two views are kept.
pub fn triangulate_wands(
    poses: &[Isometry3<f64>],
    samples: &[WandSample],
    kept: &[Vec<bool>],
    wand: &Wand,
) -> Vec<Option<WandPose>> {
    let last = wand.len() - 1;
    samples
        .iter()
        .zip(kept)
        .map(|(sample, kept)| {
            let views: Vec<_> = sample
                .views
                .iter()
                .zip(kept)
                .filter(|(_, k)| **k)
                .map(|(v, _)| v)
                .collect();
            if views.len() < 2 {
                return None;
            }
            let point = |k: usize| {
                let rays: Vec<_> = views
                    .iter()
                    .map(|v| ray(&poses[v.camera], &v.normalized[k]))
                    .collect();
                least_squares_point(&rays)
            };
            let first = point(0)?;
            if wand.is_single() {
                // A single marker has no direction; any keeps the solve's shape.
                return Some(WandPose {
                    first,
                    direction: Vector3::z_axis(),
                });
            }
            let direction = Unit::try_new(point(last)? - first, 1e-9)?;
            Some(WandPose { first, direction })
        })
        .collect()
}

/// Refines `initial` (`camera_from_world` per camera), every sample's wand
/// and, if the options ask, every lens by bundle adjustment, camera
/// `fixed`'s pose held where it is.
pub fn adjust(
    initial: &[Isometry3<f64>],
    lenses: &[Intrinsics],
    samples: &[WandSample],
    wand: &Wand,
    fixed: usize,
    options: &BundleOptions,
) -> Result<Bundle, CalibrationError> {
    if initial.len() != lenses.len() || fixed >= initial.len() {
        return Err(CalibrationError::Input {
            reason: format!(
                "{} poses, {} lenses, fixed camera {fixed}",
                initial.len(),
                lenses.len()
            ),
        });
    }
    if let Some(v) = samples.iter().flat_map(|s| &s.views).find(|v| {
        v.camera >= initial.len()
            || v.normalized.len() != wand.len()
            || v.pixels.len() != wand.len()
    }) {
        return Err(CalibrationError::Input {
            reason: format!(
                "a view of camera {} with {} markers ({} pixels; there are {} cameras and {} markers)",
                v.camera,
                v.normalized.len(),
                v.pixels.len(),
                initial.len(),
                wand.len()
            ),
        });
    }
    let mut kept: Vec<Vec<bool>> = samples.iter().map(|s| vec![true; s.views.len()]).collect();
    let mut wands = triangulate_wands(initial, samples, &kept, wand);
    // Views where the initial wand lies behind the camera cannot be linearised.
    for (s, sample) in samples.iter().enumerate() {
        let Some(w) = wands[s] else { continue };
        for (v, view) in sample.views.iter().enumerate() {
            let behind = wand.offsets_m().iter().zip(&view.pixels).any(|(o, px)| {
                residual(&initial[view.camera], &lenses[view.camera], &w, *o, px).is_none()
            });
            if behind {
                kept[s][v] = false;
            }
        }
        if kept[s].iter().filter(|k| **k).count() < 2 {
            wands[s] = None;
            kept[s].fill(false);
        }
    }
    let mut state = State {
        given_lenses: lenses,
        samples,
        wand,
        fixed,
        scale_held: wand
            .is_single()
            .then(|| scale_hold(initial, fixed))
            .flatten(),
        poses: initial.to_vec(),
        lenses: lenses.to_vec(),
        wands,
        kept,
        huber_px: options.huber_px,
        refine_lens: options.refine_lens,
    };
    let mut iterations = 0;
    let mut rounds = 0;
    while rounds < options.max_rounds {
        iterations += state.solve(options.max_iterations)?;
        rounds += 1;
        if state.reject(options.outlier_px) == 0 {
            break;
        }
    }
    Ok(Bundle {
        camera_from_world: state.poses,
        lenses: state.lenses,
        wands: state.wands,
        kept: state.kept,
        iterations,
        rounds,
    })
}
