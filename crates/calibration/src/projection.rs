//! The solve's camera model: rays of normalised image points, the
//! least-squares point of rays, a wand marker's reprojection residual in
//! pixels with its Jacobians (camera pose: left-multiplied rotation and
//! translation of `camera_from_world`; wand: first marker and two tangent
//! directions of its unit direction), and the Huber loss.

use nalgebra::{Isometry3, Matrix2x3, Matrix3, Point3, SMatrix, Vector2, Vector3};

use crate::bundle::{Focal, WandPose};

pub(crate) type Mat2x6 = SMatrix<f64, 2, 6>;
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

/// A marker's residual (pixels) and Jacobians; `None` behind the camera.
pub(crate) struct Linearised {
    pub(crate) r: Vector2<f64>,
    pub(crate) jc: Mat2x6,
    pub(crate) js: Mat2x5,
}

pub(crate) fn residual(
    pose: &Isometry3<f64>,
    focal: Focal,
    wand: &WandPose,
    offset_m: f64,
    observed: &Vector2<f64>,
) -> Option<Vector2<f64>> {
    let x = wand.first + wand.direction.into_inner() * offset_m;
    let xc = pose * x;
    (xc.z > 1e-6).then(|| {
        Vector2::new(
            focal.fx * (xc.x / xc.z - observed.x),
            focal.fy * (xc.y / xc.z - observed.y),
        )
    })
}

pub(crate) fn linearise(
    pose: &Isometry3<f64>,
    focal: Focal,
    wand: &WandPose,
    basis: &(Vector3<f64>, Vector3<f64>),
    offset_m: f64,
    observed: &Vector2<f64>,
) -> Option<Linearised> {
    let x = wand.first + wand.direction.into_inner() * offset_m;
    let rx = pose.rotation * x.coords;
    let xc = rx + pose.translation.vector;
    if xc.z <= 1e-6 {
        return None;
    }
    let iz = 1.0 / xc.z;
    let r = Vector2::new(
        focal.fx * (xc.x * iz - observed.x),
        focal.fy * (xc.y * iz - observed.y),
    );
    let jp = Matrix2x3::new(
        focal.fx * iz,
        0.0,
        -focal.fx * xc.x * iz * iz,
        0.0,
        focal.fy * iz,
        -focal.fy * xc.y * iz * iz,
    );
    let mut jc = Mat2x6::zeros();
    jc.fixed_view_mut::<2, 3>(0, 0)
        .copy_from(&(jp * -skew(&rx)));
    jc.fixed_view_mut::<2, 3>(0, 3).copy_from(&jp);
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

    proptest! {
        #[test]
        fn the_jacobians_match_finite_differences(
            roll in -0.5f64..0.5, pitch in -0.5f64..0.5, yaw in -3.0f64..3.0,
            px in -1.0f64..1.0, py in -1.0f64..1.0, pz in 3.0f64..5.0,
            theta in 0.0f64..3.1, phi in -3.1f64..3.1, offset in 0.0f64..0.5,
        ) {
            let pose = Isometry3::from_parts(
                Translation3::new(0.1, -0.2, 0.3),
                UnitQuaternion::from_euler_angles(roll, pitch, yaw),
            );
            // A wand in front of the camera.
            let first = pose.inverse() * Point3::new(px, py, pz);
            let direction = Unit::new_normalize(Vector3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos()));
            let wand = WandPose { first, direction };
            let focal = Focal { fx: 1355.0, fy: 1350.0 };
            let observed = Vector2::new(0.01, -0.02);
            let basis = tangent_basis(&direction);
            let l = linearise(&pose, focal, &wand, &basis, offset, &observed).expect("in front");
            let h = 1e-7;
            for k in 0..6 {
                let mut d = [0.0; 6];
                d[k] = h;
                let rotation = UnitQuaternion::from_scaled_axis(Vector3::new(d[0], d[1], d[2])) * pose.rotation;
                let moved = Isometry3::from_parts(
                    Translation3::from(pose.translation.vector + Vector3::new(d[3], d[4], d[5])),
                    rotation,
                );
                let r = residual(&moved, focal, &wand, offset, &observed).expect("in front");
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
                let r = residual(&pose, focal, &moved, offset, &observed).expect("in front");
                let numeric = (r - l.r) / h;
                prop_assert!((numeric - l.js.column(k)).norm() < 1e-3 * (1.0 + numeric.norm()), "wand {k}: {numeric} vs {}", l.js.column(k));
            }
        }
    }
}
