//! The world frame: from an L-frame of three markers on the floor, or from
//! the poses the floor target gave the cameras that see it.

use mimikry_geometry::DistortedPx;
use nalgebra::{
    Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector2, Vector3,
};

use crate::CalibrationError;
use crate::projection::{Ray, least_squares_point, ray};

/// The L-frame: three markers on the floor, the corner above the world's
/// origin, one along +x, one along +y (marker centres; the docs' default
/// 1000 mm and 500 mm), their centres `height_m` above the floor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LFrame {
    /// The corner to the marker on +x, metres.
    pub long_arm_m: f64,
    /// The corner to the marker on +y, metres.
    pub short_arm_m: f64,
    /// The markers' centres above the floor, metres: a marker's radius
    /// plus the frame's own thickness under it. The world's z = 0 is the
    /// floor, so the markers come out at z = `height_m`; 0 (the default)
    /// takes the centres' plane as the floor.
    pub height_m: f64,
}

impl Default for LFrame {
    /// 1000 mm and 500 mm arms, the centres taken as the floor's plane.
    fn default() -> Self {
        LFrame {
            long_arm_m: 1.0,
            short_arm_m: 0.5,
            height_m: 0.0,
        }
    }
}

/// The highest marker-centre height an L-frame is taken with, metres
/// (more is a mistake: millimetres given as metres, or a frame on a table).
pub const MAX_L_FRAME_HEIGHT_M: f64 = 0.5;

/// Whether `height_m` can be an L-frame's marker-centre height (0 to
/// [`MAX_L_FRAME_HEIGHT_M`]); the reason, in millimetres, if not. Callers
/// put the key or flag in front.
pub fn check_l_frame_height_m(height_m: f64) -> Result<(), String> {
    if height_m.is_finite() && (0.0..=MAX_L_FRAME_HEIGHT_M).contains(&height_m) {
        Ok(())
    } else {
        Err(format!(
            "the L-frame's marker centres must be 0 to {} mm above the floor \
             (a marker's radius plus the frame's thickness), got {} mm",
            MAX_L_FRAME_HEIGHT_M * 1000.0,
            height_m * 1000.0
        ))
    }
}

/// One camera's view of the L-frame: its blobs, any order.
#[derive(Debug, Clone, PartialEq)]
pub struct LFrameView {
    /// The camera's index.
    pub camera: usize,
    /// The blobs' distorted pixels (as the spotter detected them).
    pub pixels: Vec<DistortedPx>,
    /// The same blobs undistorted with the camera's intrinsics, on the z = 1 plane.
    pub normalized: Vec<Vector2<f64>>,
}

/// The L-frame's markers found in the solve's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LFrameFound {
    /// The corner, the +x marker and the +y marker, metres.
    pub markers: [Point3<f64>; 3],
    /// How many cameras' rays each was triangulated from.
    pub rays: [usize; 3],
}

/// Two rays closer than this meet at a marker, metres.
const MEET_M: f64 = 0.01;

/// The L-frame's three markers from the cameras' views (poses
/// `camera_from_world` in the solve's frame): rays of different cameras
/// that meet within 10 mm vote for a point, the three points with most votes
/// are refined from every camera's nearest ray, and told apart by the arms'
/// lengths.
pub fn find_l_frame(
    poses: &[Isometry3<f64>],
    views: &[LFrameView],
    frame: &LFrame,
) -> Result<LFrameFound, CalibrationError> {
    let found = l_frame_points(poses, views)?;
    // Which is the corner: the arms' lengths tell.
    let mut best: Option<(f64, [usize; 3])> = None;
    for [corner, long, short] in [
        [0, 1, 2],
        [0, 2, 1],
        [1, 0, 2],
        [1, 2, 0],
        [2, 0, 1],
        [2, 1, 0],
    ] {
        let err = ((found[long].0 - found[corner].0).norm() - frame.long_arm_m).abs()
            + ((found[short].0 - found[corner].0).norm() - frame.short_arm_m).abs();
        if best.is_none_or(|(e, _)| err < e) {
            best = Some((err, [corner, long, short]));
        }
    }
    let Some((err, [corner, long, short])) = best else {
        return Err(CalibrationError::World {
            reason: "internal: no labelling of the L-frame".into(),
        });
    };
    if err > 0.03 {
        return Err(CalibrationError::World {
            reason: format!(
                "the three markers found are not the L-frame's ({} mm and {} mm arms): off by {:.1} mm",
                frame.long_arm_m * 1000.0,
                frame.short_arm_m * 1000.0,
                err * 1000.0
            ),
        });
    }
    Ok(LFrameFound {
        markers: [found[corner].0, found[long].0, found[short].0],
        rays: [found[corner].1, found[long].1, found[short].1],
    })
}

/// How many times the L-frame's arms are longer than they are in a
/// solve of unknown scale (a single waved marker's): the three markers
/// found as [`find_l_frame`] finds them, the corner the one off the longest
/// side, the scale the known arms' sum over the found ones'.
pub fn l_frame_scale(
    poses: &[Isometry3<f64>],
    views: &[LFrameView],
    frame: &LFrame,
) -> Result<f64, CalibrationError> {
    let found = l_frame_points(poses, views)?;
    let d = |a: usize, b: usize| (found[a].0 - found[b].0).norm();
    // The side between the arms' ends is the longest; the corner is off it.
    let corner = [(0, d(1, 2)), (1, d(0, 2)), (2, d(0, 1))]
        .into_iter()
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map_or(0, |(c, _)| c);
    let arms: f64 = (0..3).filter(|&i| i != corner).map(|i| d(corner, i)).sum();
    let scale = (frame.long_arm_m + frame.short_arm_m) / arms;
    if scale.is_finite() && scale > 0.0 {
        Ok(scale)
    } else {
        Err(CalibrationError::World {
            reason: format!("the L-frame's markers coincide (arms {arms})"),
        })
    }
}

/// The L-frame's three markers in the solve's frame, each with the number
/// of cameras' rays it was refined from.
fn l_frame_points(
    poses: &[Isometry3<f64>],
    views: &[LFrameView],
) -> Result<[(Point3<f64>, usize); 3], CalibrationError> {
    let rays: Vec<(usize, Ray)> = views
        .iter()
        .filter(|v| v.camera < poses.len())
        .flat_map(|v| {
            v.normalized
                .iter()
                .map(|n| (v.camera, ray(&poses[v.camera], n)))
        })
        .collect();
    let mut clusters: Vec<(Point3<f64>, usize)> = Vec::new();
    for (i, (ca, (oa, da))) in rays.iter().enumerate() {
        for (cb, (ob, db)) in &rays[i + 1..] {
            if ca == cb {
                continue;
            }
            let Some(p) = least_squares_point(&[(*oa, *da), (*ob, *db)]) else {
                continue;
            };
            let off = |o: &Point3<f64>, d: &Vector3<f64>| {
                let v = p - o;
                (v - d * v.dot(d)).norm()
            };
            if off(oa, da) + off(ob, db) > MEET_M {
                continue;
            }
            match clusters
                .iter_mut()
                .find(|(c, _)| (c - p).norm() < 3.0 * MEET_M)
            {
                Some((_, votes)) => *votes += 1,
                None => clusters.push((p, 1)),
            }
        }
    }
    clusters.sort_by_key(|c| std::cmp::Reverse(c.1));
    if clusters.len() < 3 {
        return Err(CalibrationError::World {
            reason: format!(
                "the L-frame needs three markers seen by two cameras each; {} found",
                clusters.len()
            ),
        });
    }
    let mut found = [(Point3::origin(), 0usize); 3];
    for (slot, (guess, _)) in found.iter_mut().zip(&clusters) {
        // Each camera's ray nearest the point, if near enough.
        let mut nearest: Vec<(usize, f64, Ray)> = Vec::new();
        for (c, (o, d)) in &rays {
            let v = guess - o;
            let off = (v - d * v.dot(d)).norm();
            if off > 2.0 * MEET_M {
                continue;
            }
            match nearest.iter_mut().find(|(cam, _, _)| cam == c) {
                Some(entry) if entry.1 > off => *entry = (*c, off, (*o, *d)),
                Some(_) => {}
                None => nearest.push((*c, off, (*o, *d))),
            }
        }
        let used: Vec<_> = nearest.iter().map(|(_, _, r)| *r).collect();
        let p = least_squares_point(&used).unwrap_or(*guess);
        *slot = (p, used.len());
    }
    Ok(found)
}

/// `world_from_solve` that puts the L-frame's corner `frame.height_m`
/// above the origin, its long arm along +x and its markers on the
/// z = `frame.height_m` plane (z up), so that z = 0 is the floor they lie
/// on.
pub fn world_from_l_frame(
    found: &LFrameFound,
    frame: &LFrame,
) -> Result<Isometry3<f64>, CalibrationError> {
    check_l_frame_height_m(frame.height_m).map_err(|reason| CalibrationError::World { reason })?;
    let [corner, long, short] = found.markers;
    let x = long - corner;
    let y_ish = short - corner;
    let z = x.cross(&y_ish);
    if x.norm() < 1e-6 || z.norm() < 1e-9 {
        return Err(CalibrationError::World {
            reason: "the L-frame's markers lie on one line".into(),
        });
    }
    let x = x.normalize();
    let z = z.normalize();
    let y = z.cross(&x);
    let solve_from_world_rotation = Matrix3::from_columns(&[x, y, z]);
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
        solve_from_world_rotation.transpose(),
    ));
    let translation = Vector3::z() * frame.height_m - rotation * corner.coords;
    Ok(Isometry3::from_parts(
        Translation3::from(translation),
        rotation,
    ))
}

/// `world_from_solve` that best maps the cameras' centres in the solve's
/// frame onto their centres in the world (Kabsch, no scale: the wand has
/// set it); needs three cameras not on one line.
pub fn world_from_centres(
    solve_centres: &[Point3<f64>],
    world_centres: &[Point3<f64>],
) -> Result<Isometry3<f64>, CalibrationError> {
    if solve_centres.len() < 3 || solve_centres.len() != world_centres.len() {
        return Err(CalibrationError::World {
            reason: format!(
                "aligning to the floor target's poses needs three cameras with them, got {}",
                solve_centres.len().min(world_centres.len())
            ),
        });
    }
    let n = solve_centres.len() as f64;
    let mean = |ps: &[Point3<f64>]| ps.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / n;
    let (ma, mb) = (mean(solve_centres), mean(world_centres));
    let mut h = Matrix3::zeros();
    for (a, b) in solve_centres.iter().zip(world_centres) {
        h += (a.coords - ma) * (b.coords - mb).transpose();
    }
    let svd = h.svd(true, true);
    let (Some(u), Some(vt)) = (svd.u, svd.v_t) else {
        return Err(CalibrationError::World {
            reason: "the cameras' centres are degenerate".into(),
        });
    };
    if svd.singular_values[1] < 1e-9 * svd.singular_values[0].max(1e-300) {
        return Err(CalibrationError::World {
            reason: "the cameras with floor-target poses lie on one line".into(),
        });
    }
    let d = (vt.transpose() * u.transpose()).determinant().signum();
    let r = vt.transpose() * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * u.transpose();
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let translation = mb - rotation * ma;
    Ok(Isometry3::from_parts(
        Translation3::from(translation),
        rotation,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn kabsch_recovers_a_rigid_motion(
            roll in -3.0f64..3.0, pitch in -1.5f64..1.5, yaw in -3.0f64..3.0,
            tx in -5.0f64..5.0, ty in -5.0f64..5.0, tz in -5.0f64..5.0,
        ) {
            let truth = Isometry3::from_parts(
                Translation3::new(tx, ty, tz),
                UnitQuaternion::from_euler_angles(roll, pitch, yaw),
            );
            let a: Vec<Point3<f64>> = (0..6)
                .map(|i| {
                    let t = f64::from(i);
                    Point3::new(3.0 * t.cos(), 3.0 * t.sin(), 2.0 + 0.1 * t)
                })
                .collect();
            let b: Vec<Point3<f64>> = a.iter().map(|p| truth * p).collect();
            let found = world_from_centres(&a, &b).expect("aligned");
            prop_assert!((found.translation.vector - truth.translation.vector).norm() < 1e-9);
            prop_assert!(found.rotation.angle_to(&truth.rotation) < 1e-9);
        }
    }

    #[test]
    fn the_l_frame_defines_origin_axes_and_floor() {
        let found = LFrameFound {
            markers: [
                Point3::new(1.0, 2.0, 3.0),
                Point3::new(1.0, 3.0, 3.0),
                Point3::new(0.5, 2.0, 3.0),
            ],
            rays: [2, 2, 2],
        };
        let world_from_solve = world_from_l_frame(&found, &LFrame::default()).expect("frame");
        let w = |p: &Point3<f64>| world_from_solve * p;
        assert!((w(&found.markers[0]) - Point3::origin()).norm() < 1e-12);
        assert!((w(&found.markers[1]) - Point3::new(1.0, 0.0, 0.0)).norm() < 1e-12);
        assert!((w(&found.markers[2]) - Point3::new(0.0, 0.5, 0.0)).norm() < 1e-12);
        // Marker centres 25 mm up: the same axes, the floor 25 mm below them.
        let raised = LFrame {
            height_m: 0.025,
            ..LFrame::default()
        };
        let up = world_from_l_frame(&found, &raised).expect("frame");
        for m in &found.markers {
            let (a, b) = (up * m, world_from_solve * m);
            assert!(
                (a - b - Vector3::new(0.0, 0.0, 0.025)).norm() < 1e-12,
                "{a} {b}"
            );
        }
        assert!(up.rotation.angle_to(&world_from_solve.rotation) < 1e-12);
    }

    #[test]
    fn a_negative_nan_or_absurd_height_is_refused_in_millimetres() {
        assert_eq!(check_l_frame_height_m(0.0), Ok(()));
        assert_eq!(check_l_frame_height_m(0.5), Ok(()));
        for bad in [-0.001, f64::NAN, f64::INFINITY, 0.51, 25.0] {
            let e = check_l_frame_height_m(bad).expect_err("refused");
            assert!(e.contains("mm above the floor"), "{e}");
        }
        let found = LFrameFound {
            markers: [
                Point3::origin(),
                Point3::new(1.0, 0.0, 0.0),
                Point3::new(0.0, 0.5, 0.0),
            ],
            rays: [2, 2, 2],
        };
        let bad = LFrame {
            height_m: -0.01,
            ..LFrame::default()
        };
        assert!(matches!(
            world_from_l_frame(&found, &bad),
            Err(CalibrationError::World { .. })
        ));
    }
}
