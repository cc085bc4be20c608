//! Intrinsics as ROS `camera_info` YAML (the layout of ROS's
//! `camera_calibration_parsers`, which OpenCV-based tools and
//! `opencv-ros-camera` read too).

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::{GeometryError, Intrinsics};

#[derive(Debug, Serialize, Deserialize)]
struct Matrix {
    rows: usize,
    cols: usize,
    data: Vec<f64>,
}

/// The file layout. Rectification and projection matrices are optional on
/// input (monocular files often omit them) and always written.
#[derive(Debug, Serialize, Deserialize)]
struct CameraInfoFile {
    image_width: u32,
    image_height: u32,
    camera_name: String,
    camera_matrix: Matrix,
    distortion_model: String,
    distortion_coefficients: Matrix,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    rectification_matrix: Option<Matrix>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    projection_matrix: Option<Matrix>,
}

fn file_err(path: &Path, reason: impl Into<String>) -> GeometryError {
    GeometryError::File {
        path: path.display().to_string(),
        reason: reason.into(),
    }
}

/// Parses camera_info YAML text; `path` names it in errors. Returns the
/// camera name and its intrinsics.
pub fn parse_camera_info(path: &Path, text: &str) -> Result<(String, Intrinsics), GeometryError> {
    let f: CameraInfoFile = serde_yaml::from_str(text)
        .map_err(|e| file_err(path, format!("not camera_info YAML: {e}")))?;
    if f.distortion_model != "plumb_bob" {
        return Err(file_err(
            path,
            format!(
                "key `distortion_model`: only plumb_bob is supported, got {:?}",
                f.distortion_model
            ),
        ));
    }
    let k = &f.camera_matrix;
    if k.rows != 3 || k.cols != 3 || k.data.len() != 9 {
        return Err(file_err(
            path,
            "key `camera_matrix`: must be 3x3 with 9 values",
        ));
    }
    let d = &f.distortion_coefficients;
    if d.rows * d.cols != 5 || d.data.len() != 5 {
        return Err(file_err(
            path,
            "key `distortion_coefficients`: must hold 5 values (k1 k2 p1 p2 k3)",
        ));
    }
    if k.data[1].abs() > 1e-9 {
        return Err(file_err(path, "key `camera_matrix`: skew is not supported"));
    }
    let intrinsics = Intrinsics {
        width_px: f.image_width,
        height_px: f.image_height,
        fx: k.data[0],
        fy: k.data[4],
        cx: k.data[2],
        cy: k.data[5],
        distortion: [d.data[0], d.data[1], d.data[2], d.data[3], d.data[4]],
    };
    intrinsics.validate(&path.display().to_string())?;
    Ok((f.camera_name, intrinsics))
}

/// Reads a camera_info YAML file.
pub fn read_camera_info(path: &Path) -> Result<(String, Intrinsics), GeometryError> {
    let text = std::fs::read_to_string(path).map_err(|e| file_err(path, e.to_string()))?;
    parse_camera_info(path, &text)
}

/// The camera_info YAML text for `intrinsics`.
pub fn camera_info_yaml(name: &str, intrinsics: &Intrinsics) -> String {
    let i = intrinsics;
    let f = CameraInfoFile {
        image_width: i.width_px,
        image_height: i.height_px,
        camera_name: name.to_string(),
        camera_matrix: Matrix {
            rows: 3,
            cols: 3,
            data: vec![i.fx, 0.0, i.cx, 0.0, i.fy, i.cy, 0.0, 0.0, 1.0],
        },
        distortion_model: "plumb_bob".into(),
        distortion_coefficients: Matrix {
            rows: 1,
            cols: 5,
            data: i.distortion.to_vec(),
        },
        rectification_matrix: Some(Matrix {
            rows: 3,
            cols: 3,
            data: vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        }),
        projection_matrix: Some(Matrix {
            rows: 3,
            cols: 4,
            data: vec![
                i.fx, 0.0, i.cx, 0.0, 0.0, i.fy, i.cy, 0.0, 0.0, 0.0, 1.0, 0.0,
            ],
        }),
    };
    serde_yaml::to_string(&f).unwrap_or_default()
}

/// Writes a camera_info YAML file.
pub fn write_camera_info(
    path: &Path,
    name: &str,
    intrinsics: &Intrinsics,
) -> Result<(), GeometryError> {
    std::fs::write(path, camera_info_yaml(name, intrinsics))
        .map_err(|e| file_err(path, e.to_string()))
}
