//! Blobs to world rays, for the Rays message: each blob's centre
//! undistorted and turned into a ray from the camera's centre (thesis
//! 5.2.6: origin `o = wTc (0,0,0,1)`, direction `normalize(p_w - o)`).

use mimikry_detection::Blob;
use mimikry_geometry::{Camera, Intrinsics};

/// World rays through the blobs' centres. Blobs whose pixel cannot be
/// undistorted (outside any sane lens) are left out.
pub fn rays(camera: &Camera, blobs: &[Blob]) -> Vec<mimikry_protocol::Ray> {
    blobs
        .iter()
        .filter_map(|b| {
            let ray = camera.ray_in_world(b.centre).ok()?;
            Some(mimikry_protocol::Ray {
                origin_m: [ray.origin_m.x, ray.origin_m.y, ray.origin_m.z],
                direction: [ray.direction.x, ray.direction.y, ray.direction.z],
                distorted_px: [b.centre.x as f32, b.centre.y as f32],
                area_px: b.area_px,
                mean_intensity: b.mean_intensity,
            })
        })
        .collect()
}

/// Rays of a spotter without a pose (a wand calibration's first take): the
/// blob's pixel, origin zero, direction in the camera frame (OpenCV's: X
/// right, Y down, Z forward). Blobs that cannot be undistorted are left out.
pub fn camera_frame_rays(intrinsics: &Intrinsics, blobs: &[Blob]) -> Vec<mimikry_protocol::Ray> {
    blobs
        .iter()
        .filter_map(|b| {
            let n = intrinsics.undistort(b.centre).ok()?;
            let d = nalgebra::Vector3::new(n.x, n.y, 1.0).normalize();
            Some(mimikry_protocol::Ray {
                origin_m: [0.0; 3],
                direction: [d.x, d.y, d.z],
                distorted_px: [b.centre.x as f32, b.centre.y as f32],
                area_px: b.area_px,
                mean_intensity: b.mean_intensity,
            })
        })
        .collect()
}

/// The pose of a SetPose command (the beholder's accepted wand
/// calibration), checked: every number finite, the quaternion of unit
/// length within 1e-3 (it is normalised), the centre within 1 km.
pub fn world_from_camera(
    pose: &mimikry_protocol::SpotterPose,
) -> Result<nalgebra::Isometry3<f64>, String> {
    let [x, y, z, w] = pose.world_from_camera_rotation_xyzw;
    let q = nalgebra::Quaternion::new(w, x, y, z);
    let c = nalgebra::Vector3::from(pose.centre_m);
    if !(q.coords.iter().all(|v| v.is_finite()) && (q.norm() - 1.0).abs() < 1e-3) {
        return Err(format!(
            "the rotation [{x}, {y}, {z}, {w}] is not a unit quaternion"
        ));
    }
    if !(c.iter().all(|v| v.is_finite()) && c.norm() < 1000.0) {
        return Err(format!(
            "the centre {:?} m is not a place in a studio",
            pose.centre_m
        ));
    }
    Ok(nalgebra::Isometry3::from_parts(
        c.into(),
        nalgebra::UnitQuaternion::from_quaternion(q),
    ))
}

/// The lens of a SetPose command, if it carries one, checked as a
/// camera_info file is (`Intrinsics::validate`).
pub fn lens(pose: &mimikry_protocol::SpotterPose) -> Result<Option<Intrinsics>, String> {
    let Some(l) = &pose.lens else {
        return Ok(None);
    };
    let intrinsics = Intrinsics::from(*l);
    intrinsics
        .validate("the lens sent with the pose")
        .map_err(|e| e.to_string())?;
    Ok(Some(intrinsics))
}

#[cfg(test)]
mod tests {
    use super::*;
    use mimikry_geometry::{DistortedPx, Rig};
    use nalgebra::{Point3, Vector3};

    #[test]
    fn a_ray_passes_through_the_point_its_blob_images() {
        let rig = Rig::load("builtin:ring6").unwrap();
        let cam = &rig.cameras()[0];
        let target = Point3::new(0.6, 0.4, 1.2);
        let px = cam.project_point(&target).unwrap();
        let blob = Blob {
            centre: px,
            area_px: 12,
            mean_intensity: 200.0,
        };
        let far = Blob {
            centre: DistortedPx { x: 1e9, y: -1e9 },
            ..blob
        };
        let out = rays(cam, &[blob, far]);
        assert_eq!(out.len(), 1, "the pixel no lens makes is left out");
        let (o, d) = (
            Point3::from(out[0].origin_m),
            Vector3::from(out[0].direction),
        );
        let v = target - o;
        assert!((v - d * v.dot(&d)).norm() < 1e-6);
        assert!((d.norm() - 1.0).abs() < 1e-9);
        assert_eq!(out[0].area_px, 12);
        assert_eq!(out[0].distorted_px, [px.x as f32, px.y as f32]);
    }

    #[test]
    fn without_a_pose_the_ray_points_at_the_blob_in_the_camera_frame() {
        let rig = Rig::load("builtin:ring6").unwrap();
        let cam = &rig.cameras()[2];
        let target = Point3::new(0.2, 0.9, 0.4);
        let px = cam.project_point(&target).unwrap();
        let blob = Blob {
            centre: px,
            area_px: 9,
            mean_intensity: 210.0,
        };
        let out = camera_frame_rays(&cam.intrinsics, &[blob]);
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].origin_m, [0.0; 3]);
        assert_eq!(out[0].distorted_px, [px.x as f32, px.y as f32]);
        let expected = cam.camera_from_world_point(&target).coords.normalize();
        assert!((Vector3::from(out[0].direction) - expected).norm() < 1e-9);
    }

    #[test]
    fn a_set_pose_is_read_back_and_a_bad_one_is_named() {
        let rig = Rig::load("builtin:ring6").unwrap();
        let truth = rig.cameras()[1].world_from_camera();
        let q = truth.rotation.coords;
        let mut pose = mimikry_protocol::SpotterPose {
            world_from_camera_rotation_xyzw: [q.x, q.y, q.z, q.w],
            centre_m: truth.translation.vector.into(),
            reprojection_rms_px: 0.1,
            source: "wand 0,150,500".into(),
            lens: None,
        };
        let back = world_from_camera(&pose).unwrap();
        assert!((back.to_homogeneous() - truth.to_homogeneous()).norm() < 1e-12);
        pose.world_from_camera_rotation_xyzw = [0.0, 0.0, 0.0, 2.0];
        let e = world_from_camera(&pose).unwrap_err();
        assert!(e.contains("unit quaternion"), "{e}");
        pose.world_from_camera_rotation_xyzw = [0.0, 0.0, 0.0, 1.0];
        pose.centre_m = [f64::NAN, 0.0, 0.0];
        let e = world_from_camera(&pose).unwrap_err();
        assert!(e.contains("centre"), "{e}");
    }
}
