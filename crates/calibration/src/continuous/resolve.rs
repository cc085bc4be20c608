//! A moved camera's correction from the tracked markers: the rigid
//! motion that brings the rays it sends (from the pose it still believes)
//! onto the markers the other cameras put in the world, by iteratively
//! reweighted Gauss-Newton (Huber loss, a little Levenberg-Marquardt
//! damping) over six parameters: a rotation about the camera's centre and
//! a shift of that centre.

use nalgebra::{
    Isometry3, Matrix3, Matrix6, Point3, Translation3, UnitQuaternion, Vector3, Vector6,
};

use crate::CalibrationError;
use crate::projection::{huber, skew};

/// One ray as the spotter sent it, matched to a tracked marker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct View {
    /// The tracked marker, world metres.
    pub(crate) marker_m: Point3<f64>,
    /// The ray's origin as sent (the camera centre of the spotter's pose).
    pub(crate) origin_m: Point3<f64>,
    /// The ray's unit direction as sent.
    pub(crate) direction: Vector3<f64>,
}

/// The solved correction and each view's residual under it.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Solved {
    /// Maps the rays as sent onto the world.
    pub(crate) correction: Isometry3<f64>,
    /// Each view's distance from its marker to its corrected ray, metres.
    pub(crate) residuals_m: Vec<f64>,
}

/// The marker's offset from the corrected ray (perpendicular, metres).
pub(crate) fn offset(correction: &Isometry3<f64>, view: &View) -> Vector3<f64> {
    let o = correction * view.origin_m;
    let d = correction.rotation * view.direction;
    let v = view.marker_m - o;
    v - d * d.dot(&v)
}

/// The offset and its Jacobian for the update (rotation `omega` about
/// `pivot` applied after `correction`, then the shift `delta`).
pub(crate) fn linearise(
    correction: &Isometry3<f64>,
    pivot: &Point3<f64>,
    view: &View,
) -> (Vector3<f64>, nalgebra::Matrix3x6<f64>) {
    let o = correction * view.origin_m;
    let d = correction.rotation * view.direction;
    let v = view.marker_m - o;
    let r = v - d * d.dot(&v);
    let across = Matrix3::identity() - d * d.transpose();
    // d' = d + omega x d; o' = o + omega x (o - pivot) + delta.
    let j_omega = skew(&d) * d.dot(&v) - d * d.cross(&v).transpose() + across * skew(&(o - pivot));
    let j_delta = -across;
    let mut j = nalgebra::Matrix3x6::zeros();
    j.fixed_view_mut::<3, 3>(0, 0).copy_from(&j_omega);
    j.fixed_view_mut::<3, 3>(0, 3).copy_from(&j_delta);
    (r, j)
}

/// The update `step` (rotation vector, then shift) applied to `correction`
/// about `pivot`.
pub(crate) fn updated(
    correction: &Isometry3<f64>,
    pivot: &Point3<f64>,
    step: &Vector6<f64>,
) -> Isometry3<f64> {
    let omega = Vector3::new(step[0], step[1], step[2]);
    let delta = Vector3::new(step[3], step[4], step[5]);
    let about_pivot =
        Isometry3::from_parts(Translation3::from(pivot.coords), UnitQuaternion::identity())
            * Isometry3::from_parts(Translation3::identity(), UnitQuaternion::new(omega))
            * Isometry3::from_parts(
                Translation3::from(-pivot.coords),
                UnitQuaternion::identity(),
            );
    Isometry3::from_parts(Translation3::from(delta), UnitQuaternion::identity())
        * about_pivot
        * correction
}

/// Solves the correction from `start` (Huber loss beyond `huber_m`).
pub(crate) fn solve_correction(
    views: &[View],
    start: &Isometry3<f64>,
    huber_m: f64,
) -> Result<Solved, CalibrationError> {
    if views.len() < 6 {
        return Err(CalibrationError::Solve {
            reason: format!(
                "{} matched rays; a camera's correction needs at least 6",
                views.len()
            ),
        });
    }
    let mean_origin = views
        .iter()
        .map(|v| v.origin_m.coords)
        .sum::<Vector3<f64>>()
        / views.len() as f64;
    let mut correction = *start;
    for _ in 0..20 {
        let pivot = correction * Point3::from(mean_origin);
        let mut h = Matrix6::zeros();
        let mut g = Vector6::zeros();
        for view in views {
            let (r, j) = linearise(&correction, &pivot, view);
            let (_, w) = huber(r.norm(), huber_m);
            h += w * j.transpose() * j;
            g += w * j.transpose() * r;
        }
        let eigen = h.symmetric_eigenvalues();
        let (least, most) = (eigen.min(), eigen.max());
        let degenerate = || CalibrationError::Solve {
            reason: "the matched rays do not fix the camera's pose (their markers in a line?)"
                .into(),
        };
        if least.is_nan() || least <= 1e-10 * most {
            return Err(degenerate());
        }
        let step = (h + Matrix6::identity() * (1e-9 * most))
            .cholesky()
            .ok_or_else(degenerate)?
            .solve(&-g);
        correction = updated(&correction, &pivot, &step);
        let rotation_step = step.fixed_rows::<3>(0).norm();
        let shift_step = step.fixed_rows::<3>(3).norm();
        if rotation_step < 1e-9 && shift_step < 1e-9 {
            break;
        }
    }
    let residuals_m = views
        .iter()
        .map(|v| offset(&correction, v).norm())
        .collect();
    Ok(Solved {
        correction,
        residuals_m,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn view(marker: [f64; 3], origin: [f64; 3], towards: [f64; 3]) -> View {
        View {
            marker_m: Point3::from(marker),
            origin_m: Point3::from(origin),
            direction: (Point3::from(towards) - Point3::from(origin)).normalize(),
        }
    }

    proptest! {
        #[test]
        fn the_jacobian_matches_finite_differences(
            rx in -0.02f64..0.02, ry in -0.02f64..0.02, rz in -0.02f64..0.02,
            tx in -0.02f64..0.02, ty in -0.02f64..0.02, tz in -0.02f64..0.02,
            mx in -1.0f64..1.0, my in -1.0f64..1.0, mz in 0.0f64..2.0,
            ax in -1.0f64..1.0, ay in -1.0f64..1.0,
        ) {
            let correction = Isometry3::from_parts(
                Translation3::new(tx, ty, tz),
                UnitQuaternion::new(Vector3::new(rx, ry, rz)),
            );
            let v = view([mx, my, mz], [3.0, 0.5, 2.5], [mx + 0.1 * ax, my + 0.1 * ay, mz]);
            let pivot = correction * Point3::new(3.0, 0.5, 2.5);
            let (_, j) = linearise(&correction, &pivot, &v);
            for k in 0..6 {
                let h = 1e-6;
                let mut step = Vector6::zeros();
                step[k] = h;
                let plus = offset(&updated(&correction, &pivot, &step), &v);
                step[k] = -h;
                let minus = offset(&updated(&correction, &pivot, &step), &v);
                let numeric = (plus - minus) / (2.0 * h);
                prop_assert!(
                    (numeric - j.column(k)).norm() < 1e-5,
                    "column {k}: numeric {numeric:?}, analytic {:?}", j.column(k)
                );
            }
        }
    }

    #[test]
    fn a_known_correction_is_found_again_from_rays_and_markers() {
        // A camera 3 m out, 2.5 m up, looking at markers spread over the
        // volume; it turned by 0.5 deg and moved 10 mm after its pose was
        // taken, so its rays (from the old pose) miss the markers.
        let truth = Isometry3::from_parts(
            Translation3::new(0.004, -0.009, 0.002),
            UnitQuaternion::new(Vector3::new(0.3, -0.8, 0.5).normalize() * 0.5f64.to_radians()),
        );
        let origin = Point3::new(3.0, 0.0, 2.5);
        let mut views = Vec::new();
        for i in 0..200 {
            let f = f64::from(i);
            let marker = Point3::new(
                (f * 0.37).sin(),
                (f * 0.71).cos(),
                0.1 + 1.8 * (f * 0.13).sin().abs(),
            );
            // The ray the camera sends: truth maps the old pose's rays on
            // the world, so the old pose's ray is truth's inverse of the
            // true ray.
            let true_origin = truth * origin;
            let true_direction = (marker - true_origin).normalize();
            views.push(View {
                marker_m: marker,
                origin_m: origin,
                direction: truth.rotation.inverse() * true_direction,
            });
        }
        let before: f64 = views
            .iter()
            .map(|v| offset(&Isometry3::identity(), v).norm())
            .sum::<f64>()
            / views.len() as f64;
        assert!(before > 0.01, "the move is visible: {before} m");
        let solved = solve_correction(&views, &Isometry3::identity(), 0.002).expect("solved");
        let angle = (solved.correction.rotation.inverse() * truth.rotation)
            .angle()
            .to_degrees();
        let shift = ((solved.correction * origin) - (truth * origin)).norm();
        assert!(
            angle < 1e-6 && shift < 1e-7,
            "off by {angle} deg, {shift} m"
        );
        assert!(solved.residuals_m.iter().all(|r| *r < 1e-7));
    }

    #[test]
    fn too_few_or_degenerate_rays_are_an_error() {
        let v = view([0.0, 0.0, 1.0], [3.0, 0.0, 2.5], [0.0, 0.0, 1.0]);
        assert!(solve_correction(&[v; 3], &Isometry3::identity(), 0.002).is_err());
        assert!(matches!(
            solve_correction(&[v; 10], &Isometry3::identity(), 0.002),
            Err(CalibrationError::Solve { .. })
        ));
    }
}
