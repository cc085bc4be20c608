//! The torso's frames (pelvis and thorax) and the joint centres fitted in
//! them: the point a joint keeps a constant distance from (a least-squares
//! sphere fit, the functional joint centre of gait labs).

use nalgebra::{Matrix3, Matrix4, Point3, Vector3, Vector4};

use super::Partial;
use crate::Joint;

/// An orthonormal frame with Z along `up` and X along `across` made
/// perpendicular to it; None when they are parallel or zero.
fn frame(up: Vector3<f64>, across: Vector3<f64>) -> Option<Matrix3<f64>> {
    let z = up.try_normalize(1e-9)?;
    let x = (across - z * across.dot(&z)).try_normalize(1e-9)?;
    let y = z.cross(&x);
    Some(Matrix3::from_columns(&[x, y, z]))
}

/// The pelvis's frame: upright, X across the shoulders (right to left).
pub(super) fn pelvis_frame(p: &Partial) -> Option<Matrix3<f64>> {
    frame(
        Vector3::z(),
        p[Joint::LeftShoulder]? - p[Joint::RightShoulder]?,
    )
}

/// The thorax's frame: Z up to the head, X across the shoulders.
pub(super) fn thorax_frame(p: &Partial) -> Option<Matrix3<f64>> {
    frame(
        p[Joint::Head]? - p[Joint::Chest]?,
        p[Joint::LeftShoulder]? - p[Joint::RightShoulder]?,
    )
}

/// The frame of node `frame_node` (0 pelvis, 2 thorax) and its origin.
pub(super) fn segment_frame(frame_node: usize, p: &Partial) -> Option<(Matrix3<f64>, Point3<f64>)> {
    if frame_node == 0 {
        Some((pelvis_frame(p)?, p[Joint::Hip]?))
    } else {
        Some((thorax_frame(p)?, p[Joint::Chest]?))
    }
}

/// How far a joint must swing for its centre to be fitted (10 degrees from
/// its mean direction).
const MIN_SWING_RAD: f64 = 10.0 * std::f64::consts::PI / 180.0;

/// The centre a joint swings about, from its places `points` in the
/// parent's frame; `near` (the marker the centre replaces) decides where
/// along the axis a swing in one plane leaves it (any point of that axis
/// keeps the same distance from the whole arc). None when the points do not
/// pin a centre down: too few, too little swing, not a sphere.
pub(super) fn fit_centre(points: &[Vector3<f64>], near: &Vector3<f64>) -> Option<Vector3<f64>> {
    if points.len() < 30 {
        return None;
    }
    let n = points.len() as f64;
    let mean = points.iter().fold(Vector3::zeros(), |a, q| a + q) / n;
    let cov = points.iter().fold(Matrix3::zeros(), |a, q| {
        a + (q - mean) * (q - mean).transpose()
    }) / n;
    let eig = cov.symmetric_eigen();
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let (low, high) = (eig.eigenvalues[order[0]], eig.eigenvalues[order[2]]);
    if high.max(0.0).sqrt() < 0.02 {
        return None; // it hardly moved
    }
    let centre = if low.max(0.0).sqrt() < 0.005 {
        // A swing in one plane: a circle in that plane, then along its axis
        // to the point nearest `near`.
        let normal: Vector3<f64> = eig.eigenvectors.column(order[0]).into();
        let e1: Vector3<f64> = eig.eigenvectors.column(order[2]).into();
        let e2 = normal.cross(&e1);
        let mut ata = Matrix3::zeros();
        let mut atb = Vector3::zeros();
        for q in points {
            let (x, y) = ((q - mean).dot(&e1), (q - mean).dot(&e2));
            let row = Vector3::new(2.0 * x, 2.0 * y, 1.0);
            ata += row * row.transpose();
            atb += row * (x * x + y * y);
        }
        let sol = ata.try_inverse()? * atb;
        let in_plane = mean + e1 * sol[0] + e2 * sol[1];
        in_plane + normal * (near - in_plane).dot(&normal)
    } else {
        // |q - c|^2 = r^2  <=>  2 q.c + (r^2 - |c|^2) = |q|^2, linear in (c, k).
        let mut ata = Matrix4::zeros();
        let mut atb = Vector4::zeros();
        for q in points {
            let row = Vector4::new(2.0 * q.x, 2.0 * q.y, 2.0 * q.z, 1.0);
            ata += row * row.transpose();
            atb += row * q.norm_squared();
        }
        let x = ata.try_inverse()? * atb;
        Vector3::new(x[0], x[1], x[2])
    };
    let radii: Vec<f64> = points.iter().map(|q| (q - centre).norm()).collect();
    let r = radii.iter().sum::<f64>() / n;
    let rms = (radii.iter().map(|d| (d - r).powi(2)).sum::<f64>() / n).sqrt();
    let dir_mean = points
        .iter()
        .filter_map(|q| (q - centre).try_normalize(1e-9))
        .fold(Vector3::zeros(), |a, d| a + d)
        .try_normalize(1e-9)?;
    let spread = points
        .iter()
        .filter_map(|q| (q - centre).try_normalize(1e-9))
        .map(|d| d.dot(&dir_mean).clamp(-1.0, 1.0).acos())
        .fold(0.0, f64::max);
    let ok = centre.iter().all(|v| v.is_finite())
        && (0.1..1.0).contains(&r)
        && rms < 0.01
        && spread > MIN_SWING_RAD;
    ok.then_some(centre)
}
