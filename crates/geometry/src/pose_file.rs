//! The pose file written by pose estimation (docs/design.md's file contract).

use std::path::Path;

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::GeometryError;

/// A camera's pose. Millimetres; the camera frame is OpenCV's (X right,
/// Y down, Z forward).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseFile {
    /// Camera centre in the world frame, mm.
    pub camera_centre_mm: [f64; 3],
    /// Rows of the rotation world_from_camera.
    pub rotation_world_from_camera: [[f64; 3]; 3],
    /// Translation of world_from_camera, mm (equals the camera centre).
    pub translation_world_from_camera_mm: [f64; 3],
    /// RMS reprojection error of the board corners, pixels.
    pub reprojection_rms_px: f64,
    /// Inner corners of the board, `COLSxROWS`.
    pub board: String,
    /// Square size, mm.
    pub square_mm: f64,
}

fn file_err(path: &Path, reason: impl Into<String>) -> GeometryError {
    GeometryError::File {
        path: path.display().to_string(),
        reason: reason.into(),
    }
}

impl PoseFile {
    /// A pose file for `world_from_camera` (metres).
    pub fn new(
        world_from_camera: &Isometry3<f64>,
        reprojection_rms_px: f64,
        board: &str,
        square_mm: f64,
    ) -> Self {
        let r = world_from_camera.rotation.to_rotation_matrix();
        let m = r.matrix();
        let t = world_from_camera.translation.vector * 1000.0;
        PoseFile {
            camera_centre_mm: [t.x, t.y, t.z],
            rotation_world_from_camera: [
                [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
                [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
                [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
            ],
            translation_world_from_camera_mm: [t.x, t.y, t.z],
            reprojection_rms_px,
            board: board.to_string(),
            square_mm,
        }
    }

    /// world_from_camera in metres. Fails if the rotation is not a rotation.
    pub fn world_from_camera(&self) -> Result<Isometry3<f64>, String> {
        let r = self.rotation_world_from_camera;
        let m = Matrix3::new(
            r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2],
        );
        let orthonormal =
            (m * m.transpose() - Matrix3::identity()).norm() < 1e-6 && m.determinant() > 0.0;
        if !orthonormal {
            return Err("key `rotation_world_from_camera`: not a rotation matrix".into());
        }
        let t = Vector3::from(self.translation_world_from_camera_mm) / 1000.0;
        if !t.iter().all(|v| v.is_finite()) {
            return Err("key `translation_world_from_camera_mm`: not finite".into());
        }
        let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m));
        Ok(Isometry3::from_parts(Translation3::from(t), q))
    }

    /// Reads a pose file.
    pub fn read(path: &Path) -> Result<PoseFile, GeometryError> {
        let text = std::fs::read_to_string(path).map_err(|e| file_err(path, e.to_string()))?;
        let pose: PoseFile = toml::from_str(&text)
            .map_err(|e| file_err(path, e.to_string().trim_end().replace('\n', " ")))?;
        pose.world_from_camera()
            .map_err(|reason| file_err(path, reason))?;
        Ok(pose)
    }

    /// Writes the pose file.
    pub fn write(&self, path: &Path) -> Result<(), GeometryError> {
        let text = toml::to_string(self).map_err(|e| file_err(path, e.to_string()))?;
        std::fs::write(path, text).map_err(|e| file_err(path, e.to_string()))
    }
}
