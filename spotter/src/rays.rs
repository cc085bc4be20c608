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
}
