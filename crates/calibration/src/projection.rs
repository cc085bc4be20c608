//! The solve's camera model: rays of normalised image points, the
//! least-squares point of rays, a wand marker's reprojection residual in
//! distorted pixels (OpenCV's lens model) with its Jacobians (camera pose:
//! left-multiplied rotation and translation of `camera_from_world`; lens:
//! focal scale, principal point, k1, k2; wand: first marker and two tangent
//! directions of its unit direction), and the Huber loss.

use mimikry_geometry::{DistortedPx, Intrinsics};
use nalgebra::{Isometry3, Matrix2, Matrix2x3, Matrix3, Point3, SMatrix, Vector2, Vector3};

use crate::wand_pose::WandPose;

pub(crate) type Mat2x5 = SMatrix<f64, 2, 5>;

/// A ray: the camera centre and a unit direction, world frame.
pub(crate) type Ray = (Point3<f64>, Vector3<f64>);

/// The least-squares point of rays `(centre, unit direction)`.
pub(crate) fn least_squares_point(rays: &[Ray]) -> Option<Point3<f64>> {
    let mut m = Matrix3::zeros();
    let mut v = Vector3::zeros();
    for (o, d) in rays {
        let p = Matrix3::identity() - d * d.transpose();
        m += p;
        v += p * o.coords;
    }
    m.try_inverse().map(|inv| Point3::from(inv * v))
}

/// The world ray of a normalised point seen by a camera: (centre, unit direction).
pub(crate) fn ray(
    camera_from_world: &Isometry3<f64>,
    n: &Vector2<f64>,
) -> (Point3<f64>, Vector3<f64>) {
    let world_from_camera = camera_from_world.inverse();
    let d = world_from_camera.rotation * Vector3::new(n.x, n.y, 1.0).normalize();
    (Point3::from(world_from_camera.translation.vector), d)
}

/// Two unit vectors perpendicular to `d` and to each other.
pub(crate) fn tangent_basis(d: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let helper = if d.x.abs() < 0.6 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let e1 = d.cross(&helper).normalize();
    (e1, d.cross(&e1))
}

/// The cross-product matrix of `v`: `skew(v) * w == v.cross(w)`.
pub(crate) fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// A camera's unknowns in the adjustment: its pose (rotation, translation)
/// and its lens (focal scale, principal point, k1, k2).
pub(crate) const CAMERA_PARAMS: usize = 11;
/// Of a camera's unknowns, the pose's.
pub(crate) const POSE_PARAMS: usize = 6;

pub(crate) type Mat2xC = SMatrix<f64, 2, CAMERA_PARAMS>;
/// A marker's residual (pixels) and Jacobians; `None` behind the camera.
pub(crate) struct Linearised {
    pub(crate) r: Vector2<f64>,
    /// By the camera's unknowns: the rotation (left-multiplied, 3), the
    /// translation (3), then the lens: focal scale (fx and fy times 1 + s),
    /// principal point x and y (pixels), k1, k2.
    pub(crate) jc: Mat2xC,
    pub(crate) js: Mat2x5,
}

/// A lens step: `[focal scale, cx px, cy px, k1, k2]` added to `lens`.
pub(crate) fn step_lens(lens: &Intrinsics, d: &[f64]) -> Intrinsics {
    let mut out = *lens;
    out.fx *= 1.0 + d[0];
    out.fy *= 1.0 + d[0];
    out.cx += d[1];
    out.cy += d[2];
    out.distortion[0] += d[3];
    out.distortion[1] += d[4];
    out
}

/// The wand marker at `offset_m` in the camera's frame.
fn in_camera(
    pose: &Isometry3<f64>,
    wand: &WandPose,
    offset_m: f64,
) -> (Vector3<f64>, Vector3<f64>) {
    let x = wand.first + wand.direction.into_inner() * offset_m;
    let rx = pose.rotation * x.coords;
    (rx, rx + pose.translation.vector)
}

/// The marker's distorted pixel minus the observed one.
pub(crate) fn residual(
    pose: &Isometry3<f64>,
    lens: &Intrinsics,
    wand: &WandPose,
    offset_m: f64,
    observed: &DistortedPx,
) -> Option<Vector2<f64>> {
    let (_, xc) = in_camera(pose, wand, offset_m);
    (xc.z > 1e-6).then(|| {
        let (d, _) = lens.distort_normalized(xc.x / xc.z, xc.y / xc.z);
        Vector2::new(
            lens.fx * d.x + lens.cx - observed.x,
            lens.fy * d.y + lens.cy - observed.y,
        )
    })
}

pub(crate) fn linearise(
    pose: &Isometry3<f64>,
    lens: &Intrinsics,
    wand: &WandPose,
    basis: &(Vector3<f64>, Vector3<f64>),
    offset_m: f64,
    observed: &DistortedPx,
) -> Option<Linearised> {
    let (rx, xc) = in_camera(pose, wand, offset_m);
    if xc.z <= 1e-6 {
        return None;
    }
    let iz = 1.0 / xc.z;
    let (xn, yn) = (xc.x * iz, xc.y * iz);
    let (d, jd) = lens.distort_normalized(xn, yn);
    let r = Vector2::new(
        lens.fx * d.x + lens.cx - observed.x,
        lens.fy * d.y + lens.cy - observed.y,
    );
    let jn = Matrix2x3::new(iz, 0.0, -xn * iz, 0.0, iz, -yn * iz);
    let jp = Matrix2::new(lens.fx, 0.0, 0.0, lens.fy) * jd * jn;
    let mut jc = Mat2xC::zeros();
    jc.fixed_view_mut::<2, 3>(0, 0)
        .copy_from(&(jp * -skew(&rx)));
    jc.fixed_view_mut::<2, 3>(0, 3).copy_from(&jp);
    let r2 = xn * xn + yn * yn;
    jc.set_column(6, &Vector2::new(lens.fx * d.x, lens.fy * d.y));
    jc[(0, 7)] = 1.0;
    jc[(1, 8)] = 1.0;
    jc.set_column(9, &Vector2::new(lens.fx * xn * r2, lens.fy * yn * r2));
    jc.set_column(
        10,
        &Vector2::new(lens.fx * xn * r2 * r2, lens.fy * yn * r2 * r2),
    );
    let jpr = jp * pose.rotation.to_rotation_matrix().into_inner();
    let mut js = Mat2x5::zeros();
    js.fixed_view_mut::<2, 3>(0, 0).copy_from(&jpr);
    js.set_column(3, &(jpr * (basis.0 * offset_m)));
    js.set_column(4, &(jpr * (basis.1 * offset_m)));
    Some(Linearised { r, jc, js })
}

/// The Huber cost of a residual of norm `e` and its IRLS weight.
pub(crate) fn huber(e: f64, delta: f64) -> (f64, f64) {
    if e <= delta {
        (e * e, 1.0)
    } else {
        (2.0 * delta * e - delta * delta, delta / e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, Unit, UnitQuaternion};
    use proptest::prelude::*;

    fn lens(k1: f64, k2: f64) -> Intrinsics {
        Intrinsics {
            width_px: 1640,
            height_px: 1232,
            fx: 1355.0,
            fy: 1350.0,
            cx: 820.3,
            cy: 615.8,
            distortion: [k1, k2, 0.0004, -0.0003, 0.01],
        }
    }

    proptest! {
        #[test]
        fn the_jacobians_match_finite_differences(
            roll in -0.5f64..0.5, pitch in -0.5f64..0.5, yaw in -3.0f64..3.0,
            px in -1.0f64..1.0, py in -1.0f64..1.0, pz in 3.0f64..5.0,
            theta in 0.0f64..3.1, phi in -3.1f64..3.1, offset in 0.0f64..0.5,
            k1 in -0.3f64..0.3, k2 in -0.5f64..0.5,
        ) {
            let pose = Isometry3::from_parts(
                Translation3::new(0.1, -0.2, 0.3),
                UnitQuaternion::from_euler_angles(roll, pitch, yaw),
            );
            // A wand in front of the camera.
            let first = pose.inverse() * Point3::new(px, py, pz);
            let direction = Unit::new_normalize(Vector3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos()));
            let wand = WandPose { first, direction };
            let lens = lens(k1, k2);
            let observed = DistortedPx { x: 830.0, y: 600.0 };
            let basis = tangent_basis(&direction);
            let l = linearise(&pose, &lens, &wand, &basis, offset, &observed).expect("in front");
            let h = 1e-7;
            for k in 0..CAMERA_PARAMS {
                let mut d = [0.0; CAMERA_PARAMS];
                d[k] = h;
                let rotation = UnitQuaternion::from_scaled_axis(Vector3::new(d[0], d[1], d[2])) * pose.rotation;
                let moved = Isometry3::from_parts(
                    Translation3::from(pose.translation.vector + Vector3::new(d[3], d[4], d[5])),
                    rotation,
                );
                let moved_lens = step_lens(&lens, &d[POSE_PARAMS..]);
                let r = residual(&moved, &moved_lens, &wand, offset, &observed).expect("in front");
                let numeric = (r - l.r) / h;
                prop_assert!((numeric - l.jc.column(k)).norm() < 1e-3 * (1.0 + numeric.norm()), "camera {k}: {numeric} vs {}", l.jc.column(k));
            }
            for k in 0..5 {
                let mut moved = wand;
                match k {
                    0..=2 => moved.first[k] += h,
                    3 => moved.direction = Unit::new_normalize(direction.into_inner() + basis.0 * h),
                    _ => moved.direction = Unit::new_normalize(direction.into_inner() + basis.1 * h),
                }
                let r = residual(&pose, &lens, &moved, offset, &observed).expect("in front");
                let numeric = (r - l.r) / h;
                prop_assert!((numeric - l.js.column(k)).norm() < 1e-3 * (1.0 + numeric.norm()), "wand {k}: {numeric} vs {}", l.js.column(k));
            }
        }
    }
}
