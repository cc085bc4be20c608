//! Mimikry's camera geometry.
//!
//! A [`Camera`] is plumb-bob intrinsics ([`Intrinsics`]: fx, fy, cx, cy and
//! OpenCV's k1 k2 p1 p2 k3) plus a pose (`world_from_camera`). It projects
//! world points to distorted pixels (through `cam-geom` and
//! `opencv-ros-camera`), undoes the distortion with a Newton iteration that
//! converges to 1e-12 px over the whole image, and turns a distorted pixel into
//! a [`RayInWorld`].
//!
//! Frames: world is right-handed, Z up, metres. The camera frame is OpenCV's:
//! X right, Y down, Z forward along the optical axis. Pixel coordinates have
//! their origin at the centre of the top-left pixel (OpenCV's convention).

#![forbid(unsafe_code)]

mod camera_info;
mod grey;
mod pose_file;
mod rig;
mod wire;

use nalgebra::{
    Isometry3, Matrix2, OMatrix, Point3, Translation3, U3, Unit, UnitQuaternion, Vector2, Vector3,
};
use opencv_ros_camera::{Distortion, RosOpenCvIntrinsics};

pub use camera_info::{camera_info_yaml, parse_camera_info, read_camera_info, write_camera_info};
pub use grey::{GreyImage, GreyView};
pub use pose_file::PoseFile;
pub use rig::{BUILTIN_RIGS, CameraSpec, Rig, STUDIO_CENTRE_M, builtin_rig, ring_rig};

/// Errors of the geometry crate.
#[derive(Debug, thiserror::Error)]
pub enum GeometryError {
    /// A rig file or built-in rig name is wrong.
    #[error("rig {source_name}: {reason}")]
    Rig {
        /// The file or built-in name.
        source_name: String,
        /// What is wrong, naming the camera and key.
        reason: String,
    },
    /// A value that makes no camera.
    #[error("{context}: key `{key}`: {reason}")]
    InvalidValue {
        /// Where (file, camera).
        context: String,
        /// The key.
        key: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// A camera_info or pose file could not be read or written.
    #[error("{path}: {reason}")]
    File {
        /// The file.
        path: String,
        /// What is wrong.
        reason: String,
    },
    /// Undistortion did not converge (the pixel lies where the distortion
    /// model folds over, far outside any real lens's image).
    #[error("undistortion of pixel ({x:.3}, {y:.3}) did not converge")]
    NoConvergence {
        /// Distorted pixel x.
        x: f64,
        /// Distorted pixel y.
        y: f64,
    },
}

/// A pixel position in the distorted (real lens) image, pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DistortedPx {
    /// Column, 0 = centre of the leftmost pixel.
    pub x: f64,
    /// Row, 0 = centre of the top pixel.
    pub y: f64,
}

/// An undistorted point on the camera's z = 1 plane (normalised image
/// coordinates, unitless).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UndistortedNormalized {
    /// x / z in the camera frame.
    pub x: f64,
    /// y / z in the camera frame.
    pub y: f64,
}

/// A ray in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayInWorld {
    /// Camera centre, metres.
    pub origin_m: Point3<f64>,
    /// Unit direction.
    pub direction: Unit<Vector3<f64>>,
}

impl RayInWorld {
    /// The point at `t` metres along the ray.
    pub fn at(&self, t_m: f64) -> Point3<f64> {
        self.origin_m + self.direction.into_inner() * t_m
    }

    /// Distance of `p` from the (infinite) ray line, metres.
    pub fn distance_to(&self, p: &Point3<f64>) -> f64 {
        let v = p - self.origin_m;
        (v - self.direction.into_inner() * v.dot(&self.direction)).norm()
    }
}

/// Plumb-bob intrinsics (OpenCV / ROS `camera_info`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    /// Image width, pixels.
    pub width_px: u32,
    /// Image height, pixels.
    pub height_px: u32,
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// k1, k2, p1, p2, k3 (OpenCV order).
    pub distortion: [f64; 5],
}

impl Intrinsics {
    /// Checks that these intrinsics make a camera; `context` names the source.
    pub fn validate(&self, context: &str) -> Result<(), GeometryError> {
        let bad = |key, reason: String| {
            Err(GeometryError::InvalidValue {
                context: context.to_string(),
                key,
                reason,
            })
        };
        if self.width_px == 0 {
            return bad("width", "must be at least 1 pixel".into());
        }
        if self.height_px == 0 {
            return bad("height", "must be at least 1 pixel".into());
        }
        for (key, v) in [("fx", self.fx), ("fy", self.fy)] {
            if !(v.is_finite() && v > 0.0) {
                return bad(key, format!("focal length must be positive, got {v}"));
            }
        }
        if !(self.cx.is_finite() && self.cx > 0.0 && self.cx < f64::from(self.width_px)) {
            return bad(
                "cx",
                format!("must lie inside the image width, got {}", self.cx),
            );
        }
        if !(self.cy.is_finite() && self.cy > 0.0 && self.cy < f64::from(self.height_px)) {
            return bad(
                "cy",
                format!("must lie inside the image height, got {}", self.cy),
            );
        }
        if let Some(v) = self.distortion.iter().find(|v| !v.is_finite()) {
            return bad(
                "distortion",
                format!("coefficients must be finite, got {v}"),
            );
        }
        Ok(())
    }

    /// The same intrinsics as `opencv-ros-camera`'s model.
    pub fn to_ros(&self) -> RosOpenCvIntrinsics<f64> {
        let d = self.distortion;
        RosOpenCvIntrinsics::from_params_with_distortion(
            self.fx,
            0.0,
            self.fy,
            self.cx,
            self.cy,
            Distortion::from_opencv_vec(nalgebra::Vector5::new(d[0], d[1], d[2], d[3], d[4])),
        )
    }

    /// Applies the distortion to normalised coordinates and returns the
    /// distortion's Jacobian too (used by the Newton undistortion and by
    /// the wand calibration's bundle adjustment).
    pub fn distort_normalized(&self, x: f64, y: f64) -> (Vector2<f64>, Matrix2<f64>) {
        let [k1, k2, p1, p2, k3] = self.distortion;
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        let dradial_dr2 = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2);
        let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
        let dxd_dx = radial + x * dradial_dr2 * 2.0 * x + 2.0 * p1 * y + 6.0 * p2 * x;
        let dxd_dy = x * dradial_dr2 * 2.0 * y + 2.0 * p1 * x + 2.0 * p2 * y;
        let dyd_dx = y * dradial_dr2 * 2.0 * x + 2.0 * p1 * x + 2.0 * p2 * y;
        let dyd_dy = radial + y * dradial_dr2 * 2.0 * y + 6.0 * p1 * y + 2.0 * p2 * x;
        (
            Vector2::new(xd, yd),
            Matrix2::new(dxd_dx, dxd_dy, dyd_dx, dyd_dy),
        )
    }

    /// Normalised undistorted coordinates -> distorted pixel.
    pub fn distort(&self, n: UndistortedNormalized) -> DistortedPx {
        let (d, _) = self.distort_normalized(n.x, n.y);
        DistortedPx {
            x: self.fx * d.x + self.cx,
            y: self.fy * d.y + self.cy,
        }
    }

    /// Distorted pixel -> normalised undistorted coordinates.
    ///
    /// Newton's method on the distortion polynomial, started at the
    /// distorted point, at most 50 steps, until the pixel residual is below
    /// 1e-12 px. `opencv-ros-camera`'s `undistort` is OpenCV's fixed-point
    /// iteration: five steps leave errors of 1e-3 px and more in the image
    /// corners, and its epsilon mode has no step limit, so it is used here only
    /// as a cross-check in the tests.
    pub fn undistort(&self, px: DistortedPx) -> Result<UndistortedNormalized, GeometryError> {
        let target = Vector2::new((px.x - self.cx) / self.fx, (px.y - self.cy) / self.fy);
        if !(target.x.is_finite() && target.y.is_finite()) {
            return Err(GeometryError::NoConvergence { x: px.x, y: px.y });
        }
        let tolerance = 1e-12 / self.fx.max(self.fy);
        let mut p = target;
        for _ in 0..50 {
            let (d, jac) = self.distort_normalized(p.x, p.y);
            let residual = d - target;
            if residual.norm() < tolerance {
                return Ok(UndistortedNormalized { x: p.x, y: p.y });
            }
            let Some(inv) = jac.try_inverse() else { break };
            let mut step = inv * residual;
            // Damp steps that would jump far (only happens outside the image).
            let max_step = 0.5 * (1.0 + p.norm());
            if step.norm() > max_step {
                step *= max_step / step.norm();
            }
            p -= step;
        }
        Err(GeometryError::NoConvergence { x: px.x, y: px.y })
    }

    /// Whether `px` lies on the sensor (pixel centres 0..width-1 and a half
    /// pixel around them).
    pub fn contains(&self, px: DistortedPx) -> bool {
        px.x >= -0.5
            && px.y >= -0.5
            && px.x < f64::from(self.width_px) - 0.5
            && px.y < f64::from(self.height_px) - 0.5
    }
}

/// A calibrated camera.
#[derive(Debug, Clone)]
pub struct Camera {
    /// Unique name within the rig.
    pub name: String,
    /// Lens and sensor.
    pub intrinsics: Intrinsics,
    world_from_camera: Isometry3<f64>,
    model: cam_geom::Camera<f64, RosOpenCvIntrinsics<f64>>,
}

impl Camera {
    /// A camera with the given pose (`world_from_camera` maps camera-frame
    /// metres to world metres).
    pub fn new(
        name: impl Into<String>,
        intrinsics: Intrinsics,
        world_from_camera: Isometry3<f64>,
    ) -> Self {
        let camera_from_world = world_from_camera.inverse();
        let extrinsics = cam_geom::ExtrinsicParameters::from_pose(&camera_from_world);
        Camera {
            name: name.into(),
            model: cam_geom::Camera::new(intrinsics.to_ros(), extrinsics),
            intrinsics,
            world_from_camera,
        }
    }

    /// A camera at `position_m` looking at `look_at_m`, rolled about its
    /// optical axis by `roll_rad` (0 keeps the image's x axis horizontal).
    pub fn looking_at(
        name: impl Into<String>,
        intrinsics: Intrinsics,
        position_m: Point3<f64>,
        look_at_m: Point3<f64>,
        roll_rad: f64,
    ) -> Option<Self> {
        let rotation = world_from_camera_rotation(position_m, look_at_m, roll_rad)?;
        let iso = Isometry3::from_parts(Translation3::from(position_m.coords), rotation);
        Some(Camera::new(name, intrinsics, iso))
    }

    /// The pose: camera frame -> world frame.
    pub fn world_from_camera(&self) -> &Isometry3<f64> {
        &self.world_from_camera
    }

    /// Camera centre in the world frame, metres.
    pub fn centre_m(&self) -> Point3<f64> {
        Point3::from(self.world_from_camera.translation.vector)
    }

    /// World point -> camera frame point, metres.
    pub fn camera_from_world_point(&self, p_world: &Point3<f64>) -> Point3<f64> {
        self.world_from_camera.inverse_transform_point(p_world)
    }

    /// Projects world points to distorted pixels; `None` for points on or
    /// behind the camera plane. Points outside the image are returned too
    /// (check with [`Intrinsics::contains`]).
    pub fn project_world_to_distorted_px(
        &self,
        points_world: &[Point3<f64>],
    ) -> Vec<Option<DistortedPx>> {
        if points_world.is_empty() {
            return Vec::new();
        }
        let mut m = OMatrix::<f64, nalgebra::Dyn, U3>::zeros(points_world.len());
        for (i, p) in points_world.iter().enumerate() {
            m.set_row(i, &p.coords.transpose());
        }
        let pixels = self.model.world_to_pixel(&cam_geom::Points::new(m));
        points_world
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let z = self.camera_from_world_point(p).z;
                (z > 1e-9).then(|| DistortedPx {
                    x: pixels.data[(i, 0)],
                    y: pixels.data[(i, 1)],
                })
            })
            .collect()
    }

    /// Projects one world point (see [`Camera::project_world_to_distorted_px`]).
    pub fn project_point(&self, p_world: &Point3<f64>) -> Option<DistortedPx> {
        self.project_world_to_distorted_px(std::slice::from_ref(p_world))
            .pop()
            .flatten()
    }

    /// The direction in the camera frame (unit) for a distorted pixel.
    pub fn direction_in_camera(
        &self,
        px: DistortedPx,
    ) -> Result<Unit<Vector3<f64>>, GeometryError> {
        let n = self.intrinsics.undistort(px)?;
        Ok(Unit::new_normalize(Vector3::new(n.x, n.y, 1.0)))
    }

    /// The world ray through a distorted pixel.
    pub fn ray_in_world(&self, px: DistortedPx) -> Result<RayInWorld, GeometryError> {
        let d_cam = self.direction_in_camera(px)?;
        Ok(RayInWorld {
            origin_m: self.centre_m(),
            direction: Unit::new_normalize(self.world_from_camera.rotation * d_cam.into_inner()),
        })
    }

    /// World rays for many pixels.
    pub fn rays_in_world(&self, pixels: &[DistortedPx]) -> Vec<Result<RayInWorld, GeometryError>> {
        pixels.iter().map(|&px| self.ray_in_world(px)).collect()
    }
}

/// The rotation of a camera at `position` looking at `look_at` with world Z
/// up, rolled about its optical axis by `roll_rad`. `None` if the two points
/// coincide or are not finite.
pub fn world_from_camera_rotation(
    position: Point3<f64>,
    look_at: Point3<f64>,
    roll_rad: f64,
) -> Option<UnitQuaternion<f64>> {
    let forward = look_at - position;
    if !(forward.norm() > 1e-9 && forward.iter().all(|v| v.is_finite()) && roll_rad.is_finite()) {
        return None;
    }
    let z = forward.normalize();
    // Image x points right: forward x up. Looking straight up or down, use
    // world +Y as "up" instead so the pose stays defined.
    let up = if z.z.abs() > 0.999_999 {
        Vector3::y()
    } else {
        Vector3::z()
    };
    let x = z.cross(&up).normalize();
    let y = z.cross(&x);
    let m = nalgebra::Matrix3::from_columns(&[x, y, z]);
    let r0 = UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(m));
    Some(r0 * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll_rad))
}

#[cfg(test)]
mod tests;
