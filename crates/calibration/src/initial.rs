//! Initial camera poses from the wand samples alone: each camera's pose
//! relative to a placed camera from their essential matrix (Hartley's
//! normalised eight-point algorithm, the decomposition whose points lie in
//! front of both cameras, one pass dropping correspondences far off their
//! epipolar lines), scaled by the wand's length, chained through the camera
//! graph in the order of most shared samples (a maximum spanning tree).
//! A single marker has no length: the first pair's baseline is the unit,
//! and each camera placed after it takes the scale at which its depths
//! agree with the points the placed cameras triangulate.
//! The bundle adjustment refines them; they only need to be near.

use nalgebra::{
    Isometry3, Matrix3, Rotation3, SMatrix, Translation3, UnitQuaternion, Vector2, Vector3,
};

use crate::{CalibrationError, Wand, WandSample, WandView};

/// The relative pose `b_from_a` (unit-length translation) of two cameras
/// from normalised correspondences `(in a, in b)`, or why not.
pub fn relative_pose(pairs: &[(Vector2<f64>, Vector2<f64>)]) -> Result<Isometry3<f64>, String> {
    if pairs.len() < 8 {
        return Err(format!("{} correspondences, needs 8", pairs.len()));
    }
    let e = essential(pairs).ok_or("the eight-point system is degenerate")?;
    // Drop what lies far off its epipolar line (wrongly ordered wands), once.
    let mut errors: Vec<f64> = pairs.iter().map(|(a, b)| sampson(&e, a, b)).collect();
    let mut sorted = errors.clone();
    sorted.sort_by(f64::total_cmp);
    let limit = (9.0 * sorted[sorted.len() / 2]).max(1e-12);
    let inliers: Vec<_> = pairs
        .iter()
        .zip(errors.drain(..))
        .filter(|(_, err)| *err <= limit)
        .map(|(p, _)| *p)
        .collect();
    let (e, used) = if inliers.len() >= 8 {
        let e = essential(&inliers).ok_or("the eight-point system is degenerate")?;
        (e, inliers.as_slice())
    } else {
        (e, pairs)
    };
    decompose(&e, used).ok_or_else(|| "no decomposition puts the points in front".to_string())
}

/// Hartley's normalisation: the points moved to their centroid and scaled
/// to an RMS distance of sqrt(2); returns the 3x3 transform.
fn normaliser(points: impl Iterator<Item = Vector2<f64>> + Clone) -> Matrix3<f64> {
    let n = points.clone().count() as f64;
    let mean = points.clone().fold(Vector2::zeros(), |s, p| s + p) / n;
    let rms = (points.map(|p| (p - mean).norm_squared()).sum::<f64>() / n).sqrt();
    let s = if rms > 0.0 {
        std::f64::consts::SQRT_2 / rms
    } else {
        1.0
    };
    Matrix3::new(s, 0.0, -s * mean.x, 0.0, s, -s * mean.y, 0.0, 0.0, 1.0)
}

fn homogeneous(t: &Matrix3<f64>, p: &Vector2<f64>) -> Vector3<f64> {
    t * Vector3::new(p.x, p.y, 1.0)
}

/// The essential matrix (x_b' E x_a = 0) with its two equal singular values.
fn essential(pairs: &[(Vector2<f64>, Vector2<f64>)]) -> Option<Matrix3<f64>> {
    let ta = normaliser(pairs.iter().map(|p| p.0));
    let tb = normaliser(pairs.iter().map(|p| p.1));
    let mut ata = SMatrix::<f64, 9, 9>::zeros();
    for (a, b) in pairs {
        let xa = homogeneous(&ta, a);
        let xb = homogeneous(&tb, b);
        let mut row = SMatrix::<f64, 9, 1>::zeros();
        for i in 0..3 {
            for j in 0..3 {
                row[3 * i + j] = xb[i] * xa[j];
            }
        }
        ata += row * row.transpose();
    }
    let eigen = ata.symmetric_eigen();
    let smallest = eigen.eigenvalues.imin();
    let v = eigen.eigenvectors.column(smallest);
    let en = Matrix3::from_fn(|i, j| v[3 * i + j]);
    let e = tb.transpose() * en * ta;
    let svd = e.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let s = (svd.singular_values[0] + svd.singular_values[1]) / 2.0;
    if !(s.is_finite() && s > 0.0) {
        return None;
    }
    Some(u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 0.0)) * vt)
}

/// The Sampson distance of a correspondence from `e` (normalised units).
fn sampson(e: &Matrix3<f64>, a: &Vector2<f64>, b: &Vector2<f64>) -> f64 {
    let xa = Vector3::new(a.x, a.y, 1.0);
    let xb = Vector3::new(b.x, b.y, 1.0);
    let ea = e * xa;
    let etb = e.transpose() * xb;
    let num = xb.dot(&ea);
    let den = ea.x * ea.x + ea.y * ea.y + etb.x * etb.x + etb.y * etb.y;
    if den > 0.0 {
        num.abs() / den.sqrt()
    } else {
        f64::INFINITY
    }
}

/// The depths along `a`'s and `b`'s rays of the point both see, for
/// `b_from_a = (r, t)`.
fn depths(
    r: &Matrix3<f64>,
    t: &Vector3<f64>,
    a: &Vector2<f64>,
    b: &Vector2<f64>,
) -> Option<(f64, f64)> {
    // depth_b * xb = depth_a * R xa + t, least squares in the two depths.
    let ra = r * Vector3::new(a.x, a.y, 1.0);
    let xb = Vector3::new(b.x, b.y, 1.0);
    let m = nalgebra::Matrix3x2::from_columns(&[ra, -xb]);
    let mtm = m.transpose() * m;
    let d = mtm.try_inverse()? * (m.transpose() * -t);
    Some((d.x, d.y))
}

/// Of the four poses an essential matrix allows, the one with most points
/// in front of both cameras.
fn decompose(e: &Matrix3<f64>, pairs: &[(Vector2<f64>, Vector2<f64>)]) -> Option<Isometry3<f64>> {
    let svd = e.svd(true, true);
    let mut u = svd.u?;
    let mut vt = svd.v_t?;
    if u.determinant() < 0.0 {
        u = -u;
    }
    if vt.determinant() < 0.0 {
        vt = -vt;
    }
    let w = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
    let t: Vector3<f64> = u.column(2).into();
    let step = (pairs.len() / 500).max(1);
    let mut best: Option<(usize, Matrix3<f64>, Vector3<f64>)> = None;
    for r in [u * w * vt, u * w.transpose() * vt] {
        for t in [t, -t] {
            let in_front = pairs
                .iter()
                .step_by(step)
                .filter(|(a, b)| depths(&r, &t, a, b).is_some_and(|(da, db)| da > 0.0 && db > 0.0))
                .count();
            if best.as_ref().is_none_or(|(n, _, _)| in_front > *n) {
                best = Some((in_front, r, t));
            }
        }
    }
    let (in_front, r, t) = best?;
    if in_front * step * 2 < pairs.len() {
        return None;
    }
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    Some(Isometry3::from_parts(Translation3::from(t), rotation))
}

/// The number of samples each pair of cameras shares (`counts[a][b]`).
fn shared_counts(cameras: usize, samples: &[WandSample]) -> Vec<Vec<usize>> {
    let mut counts = vec![vec![0; cameras]; cameras];
    for s in samples {
        for (i, va) in s.views.iter().enumerate() {
            for vb in &s.views[i + 1..] {
                counts[va.camera][vb.camera] += 1;
                counts[vb.camera][va.camera] += 1;
            }
        }
    }
    counts
}

/// `b_from_a` of two cameras at the wand's scale.
fn scaled_relative_pose(
    a: usize,
    b: usize,
    samples: &[WandSample],
    wand: &Wand,
) -> Result<Isometry3<f64>, String> {
    fn views(s: &WandSample, a: usize, b: usize) -> Option<(&WandView, &WandView)> {
        let va = s.views.iter().find(|v| v.camera == a)?;
        let vb = s.views.iter().find(|v| v.camera == b)?;
        Some((va, vb))
    }
    let pairs: Vec<_> = samples
        .iter()
        .filter_map(|s| views(s, a, b))
        .flat_map(|(va, vb)| {
            va.normalized
                .iter()
                .copied()
                .zip(vb.normalized.iter().copied())
        })
        .collect();
    let mut pose = relative_pose(&pairs)?;
    let r = pose.rotation.to_rotation_matrix().into_inner();
    let t = pose.translation.vector;
    let last = wand.len() - 1;
    let mut lengths: Vec<f64> = samples
        .iter()
        .filter_map(|s| views(s, a, b))
        .filter_map(|(va, vb)| {
            let point = |k: usize| {
                let (da, _) = depths(&r, &t, &va.normalized[k], &vb.normalized[k])?;
                let n = va.normalized[k];
                Some(Vector3::new(n.x, n.y, 1.0) * da)
            };
            Some((point(last)? - point(0)?).norm())
        })
        .filter(|l| l.is_finite() && *l > 0.0)
        .collect();
    if lengths.is_empty() {
        return Err("no wand sample could be triangulated".into());
    }
    lengths.sort_by(f64::total_cmp);
    let scale = wand.length_m() / lengths[lengths.len() / 2];
    pose.translation.vector *= scale;
    Ok(pose)
}

/// `b_from_a` of two cameras seeing a single marker, at the scale of the
/// cameras `placed` so far (`camera_from_world` each): the median ratio of
/// each shared sample's depth in `a`, as the placed cameras triangulate it,
/// to its depth from this pair's unit baseline; the unit baseline itself
/// while `a` is the only camera placed.
fn placed_relative_pose(
    a: usize,
    b: usize,
    samples: &[WandSample],
    placed: &[Option<Isometry3<f64>>],
) -> Result<Isometry3<f64>, String> {
    let both = |s: &WandSample| -> Option<(Vector2<f64>, Vector2<f64>)> {
        let va = s.views.iter().find(|v| v.camera == a)?;
        let vb = s.views.iter().find(|v| v.camera == b)?;
        Some((*va.normalized.first()?, *vb.normalized.first()?))
    };
    let pairs: Vec<_> = samples.iter().filter_map(both).collect();
    let mut pose = relative_pose(&pairs)?;
    let Some(a_from_world) = placed.get(a).copied().flatten() else {
        return Err("internal: the placed camera has no pose".into());
    };
    if placed.iter().flatten().count() < 2 {
        return Ok(pose);
    }
    let r = pose.rotation.to_rotation_matrix().into_inner();
    let t = pose.translation.vector;
    let mut ratios: Vec<f64> = samples
        .iter()
        .filter_map(|s| {
            let (na, nb) = both(s)?;
            let rays: Vec<_> = s
                .views
                .iter()
                .filter_map(|v| {
                    let pose = placed.get(v.camera).copied().flatten()?;
                    Some(crate::projection::ray(&pose, v.normalized.first()?))
                })
                .collect();
            if rays.len() < 2 {
                return None;
            }
            let point = crate::projection::least_squares_point(&rays)?;
            let placed_depth = (a_from_world * point).z;
            let (pair_depth, _) = depths(&r, &t, &na, &nb)?;
            let ratio = placed_depth / pair_depth;
            (ratio.is_finite() && ratio > 0.0).then_some(ratio)
        })
        .collect();
    if ratios.is_empty() {
        return Err(
            "no sample seen by both and by two cameras placed before, to carry the scale".into(),
        );
    }
    ratios.sort_by(f64::total_cmp);
    pose.translation.vector *= ratios[ratios.len() / 2];
    Ok(pose)
}

/// Every camera's `camera_from_world`, in the frame of camera `root`
/// (`root` at the identity), chained from relative poses; a camera is placed
/// once it shares at least `min_shared` samples with a placed one.
pub fn chain_poses(
    names: &[String],
    samples: &[WandSample],
    wand: &Wand,
    root: usize,
    min_shared: usize,
) -> Result<Vec<Isometry3<f64>>, CalibrationError> {
    let n = names.len();
    let counts = shared_counts(n, samples);
    let mut poses: Vec<Option<Isometry3<f64>>> = vec![None; n];
    poses[root] = Some(Isometry3::identity());
    while let Some(q) = (0..n).find(|&q| poses[q].is_none()) {
        // The placed-unplaced pair sharing most samples.
        let mut best = (0, root, q);
        for (p, placed) in poses.iter().enumerate() {
            if placed.is_none() {
                continue;
            }
            for (u, unplaced) in poses.iter().enumerate() {
                if unplaced.is_none() && counts[p][u] > best.0 {
                    best = (counts[p][u], p, u);
                }
            }
        }
        let (shared, p, u) = best;
        if shared < min_shared {
            let (shared, camera) = (0..n)
                .filter(|&u| poses[u].is_none())
                .map(|u| {
                    let s = (0..n)
                        .filter(|&p| poses[p].is_some())
                        .map(|p| counts[p][u])
                        .max();
                    (s.unwrap_or(0), u)
                })
                .max()
                .unwrap_or((0, q));
            return Err(CalibrationError::Unconnected {
                camera: names[camera].clone(),
                shared,
                needed: min_shared,
            });
        }
        let u_from_p = if wand.is_single() {
            placed_relative_pose(p, u, samples, &poses)
        } else {
            scaled_relative_pose(p, u, samples, wand)
        }
        .map_err(|reason| CalibrationError::RelativePose {
            a: names[p].clone(),
            b: names[u].clone(),
            reason,
        })?;
        let p_from_world = poses[p].ok_or_else(|| CalibrationError::Input {
            reason: "internal: a placed camera has no pose".into(),
        })?;
        poses[u] = Some(u_from_p * p_from_world);
    }
    Ok(poses
        .into_iter()
        .map(|p| p.unwrap_or_else(Isometry3::identity))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn the_relative_pose_of_noiseless_correspondences_is_found(
            yaw in -1.0f64..1.0, pitch in -0.5f64..0.5, tx in -1.0f64..1.0, ty in -0.3f64..0.3,
        ) {
            let b_from_a = Isometry3::from_parts(
                Translation3::new(tx, ty, 0.2),
                UnitQuaternion::from_euler_angles(0.1, pitch, yaw),
            );
            let mut pairs = Vec::new();
            for i in 0..60 {
                let f = f64::from(i);
                let p_a = nalgebra::Point3::new((f * 0.37).sin(), (f * 0.91).cos() * 0.7, 4.0 + (f * 0.13).sin());
                let p_b = b_from_a * p_a;
                prop_assume!(p_b.z > 0.5);
                pairs.push((p_a.coords.xy() / p_a.z, p_b.coords.xy() / p_b.z));
            }
            let found = relative_pose(&pairs).expect("a pose");
            let t = b_from_a.translation.vector.normalize();
            prop_assert!((found.translation.vector - t).norm() < 1e-6, "{found} vs {b_from_a}");
            prop_assert!(found.rotation.angle_to(&b_from_a.rotation) < 1e-6);
        }
    }
}
