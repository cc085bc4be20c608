//! A camera knocked or drifting after its pose was taken: from `at_s` its
//! true pose tilts about its own x axis (the image's rows, so the picture
//! moves up or down) and shifts along that axis (sideways), at once or
//! ramped over `over_s` seconds (a slow drift). Whoever computes the rays
//! still uses the pose taken before, as a spotter would.

use mimikry_geometry::Camera;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// A move of one camera of the rig.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Bump {
    /// The camera that moves (its name in the rig; empty: none).
    pub camera: String,
    /// When the move starts, seconds of the take.
    pub at_s: f64,
    /// How long it takes, seconds (0: at once, a knock).
    pub over_s: f64,
    /// The tilt about the camera's own x axis, degrees.
    pub tilt_deg: f64,
    /// The shift along the camera's own x axis, millimetres.
    pub shift_mm: f64,
}

impl Default for Bump {
    /// No camera moves.
    fn default() -> Self {
        Bump {
            camera: String::new(),
            at_s: 0.0,
            over_s: 0.0,
            tilt_deg: 0.0,
            shift_mm: 0.0,
        }
    }
}

impl Bump {
    /// How much of the move has happened at `t_s`, 0 to 1.
    pub fn share_at(&self, t_s: f64) -> f64 {
        if self.camera.is_empty() || t_s < self.at_s {
            0.0
        } else if self.over_s <= 0.0 {
            1.0
        } else {
            ((t_s - self.at_s) / self.over_s).min(1.0)
        }
    }

    /// `camera` as it truly is at `t_s` (unchanged unless it is the one
    /// that moves).
    pub fn camera_at(&self, camera: &Camera, t_s: f64) -> Camera {
        let share = self.share_at(t_s);
        if camera.name != self.camera || share == 0.0 {
            return camera.clone();
        }
        let in_camera = Isometry3::from_parts(
            Translation3::new(self.shift_mm * 1e-3 * share, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(
                &Vector3::x_axis(),
                (self.tilt_deg * share).to_radians(),
            ),
        );
        Camera::new(
            camera.name.clone(),
            camera.intrinsics,
            camera.world_from_camera() * in_camera,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mimikry_geometry::Rig;

    #[test]
    fn the_named_camera_tilts_and_shifts_as_told_and_no_other() {
        let rig = Rig::load("builtin:ring6").expect("ring6");
        let bump = Bump {
            camera: "cam3".into(),
            at_s: 10.0,
            over_s: 4.0,
            tilt_deg: 0.5,
            shift_mm: 10.0,
        };
        let cam3 = &rig.cameras()[2];
        assert_eq!(
            bump.camera_at(cam3, 9.9).world_from_camera(),
            cam3.world_from_camera()
        );
        for (t, share) in [(12.0, 0.5), (14.0, 1.0), (60.0, 1.0)] {
            let moved = bump.camera_at(cam3, t);
            let shift = (moved.centre_m() - cam3.centre_m()).norm() * 1e3;
            let tilt = (moved.world_from_camera().rotation.inverse()
                * cam3.world_from_camera().rotation)
                .angle()
                .to_degrees();
            assert!((shift - 10.0 * share).abs() < 1e-9, "{shift} mm at {t} s");
            assert!((tilt - 0.5 * share).abs() < 1e-9, "{tilt} deg at {t} s");
        }
        let cam1 = &rig.cameras()[0];
        assert_eq!(
            bump.camera_at(cam1, 20.0).world_from_camera(),
            cam1.world_from_camera()
        );
        assert_eq!(Bump::default().share_at(100.0), 0.0);
    }
}
