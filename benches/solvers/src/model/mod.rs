//! The problem as the two factor-graph crates see it: each camera's
//! `camera_from_world` as a rotation vector and a translation (6 values),
//! each sample's wand as its first marker and a direction (6 values, the
//! direction normalised in the residual and held near unit length by a
//! prior), one factor per view with the three markers' reprojection errors
//! in pixels.

pub mod apex;
pub mod tiny;

use mimikry_calibration::bundle::WandPose;
use mimikry_calibration::{Wand, WandSample};
use mimikry_geometry::Rig;
use nalgebra::Isometry3;
use nalgebra34 as na;

/// One camera's view of one sample.
pub struct View {
    pub camera: usize,
    pub sample: usize,
    /// The camera's focal length, pixels (residuals are in pixels).
    pub focal_px: f64,
    /// The three markers undistorted, on the z = 1 plane.
    pub observed: [[f64; 2]; 3],
}

pub struct Problem {
    pub offsets_m: [f64; 3],
    pub views: Vec<View>,
    pub cameras: usize,
    /// Each camera's start: rotation vector, translation (m).
    pub initial_poses: Vec<[f64; 6]>,
    /// Each sample's start: first marker (m), unit direction.
    pub initial_wands: Vec<[f64; 6]>,
}

impl Problem {
    pub fn new(
        rig: &Rig,
        samples: &[WandSample],
        wand: &Wand,
        initial: &[Isometry3<f64>],
        wands: &[WandPose],
    ) -> Problem {
        let offsets = wand.offsets_m();
        let mut views = Vec::new();
        for (sample, s) in samples.iter().enumerate() {
            for v in &s.views {
                let n = &v.normalized;
                views.push(View {
                    camera: v.camera,
                    sample,
                    focal_px: rig.cameras()[v.camera].intrinsics.fx,
                    observed: [[n[0].x, n[0].y], [n[1].x, n[1].y], [n[2].x, n[2].y]],
                });
            }
        }
        Problem {
            offsets_m: [offsets[0], offsets[1], offsets[2]],
            views,
            cameras: initial.len(),
            initial_poses: initial
                .iter()
                .map(|p| {
                    let r = p.rotation.scaled_axis();
                    let t = p.translation.vector;
                    [r.x, r.y, r.z, t.x, t.y, t.z]
                })
                .collect(),
            initial_wands: wands
                .iter()
                .map(|w| {
                    let d = w.direction;
                    [w.first.x, w.first.y, w.first.z, d.x, d.y, d.z]
                })
                .collect(),
        }
    }

    /// The reprojection RMS over every view's markers, pixels.
    pub fn reprojection_rms_px(&self, poses: &[Isometry3<f64>], wands: &[WandPose]) -> f64 {
        let mut sum = 0.0;
        let mut count = 0usize;
        for v in &self.views {
            let pose = poses[v.camera];
            let w = wands[v.sample];
            for (offset, seen) in self.offsets_m.iter().zip(&v.observed) {
                let x = pose * (w.first + w.direction.into_inner() * *offset);
                let dx = v.focal_px * (x.x / x.z - seen[0]);
                let dy = v.focal_px * (x.y / x.z - seen[1]);
                sum += dx * dx + dy * dy;
                count += 2;
            }
        }
        (sum / count as f64).sqrt()
    }
}

/// `X` turned by the rotation vector `w` (Rodrigues).
fn rotate<T: na::RealField>(w: &[T; 3], x: &[T; 3]) -> [T; 3] {
    let cross = |a: &[T; 3], b: &[T; 3]| {
        [
            a[1].clone() * b[2].clone() - a[2].clone() * b[1].clone(),
            a[2].clone() * b[0].clone() - a[0].clone() * b[2].clone(),
            a[0].clone() * b[1].clone() - a[1].clone() * b[0].clone(),
        ]
    };
    let theta2 =
        w[0].clone() * w[0].clone() + w[1].clone() * w[1].clone() + w[2].clone() * w[2].clone();
    if theta2 > T::from_f64(1e-18).expect("a real") {
        let theta = theta2.sqrt();
        let k = [
            w[0].clone() / theta.clone(),
            w[1].clone() / theta.clone(),
            w[2].clone() / theta.clone(),
        ];
        let (sin, cos) = (theta.clone().sin(), theta.cos());
        let kx = cross(&k, x);
        let dot =
            k[0].clone() * x[0].clone() + k[1].clone() * x[1].clone() + k[2].clone() * x[2].clone();
        let one_minus = T::one() - cos.clone();
        std::array::from_fn(|i| {
            x[i].clone() * cos.clone()
                + kx[i].clone() * sin.clone()
                + k[i].clone() * dot.clone() * one_minus.clone()
        })
    } else {
        let wx = cross(w, x);
        std::array::from_fn(|i| x[i].clone() + wx[i].clone())
    }
}

/// One view's six residuals (pixels): the three markers' reprojection errors.
pub fn view_residuals<T: na::RealField>(
    pose: &[T],
    wand: &[T],
    offsets_m: &[f64; 3],
    observed: &[[f64; 2]; 3],
    focal_px: f64,
) -> na::DVector<T> {
    let w = [pose[0].clone(), pose[1].clone(), pose[2].clone()];
    let norm = (wand[3].clone() * wand[3].clone()
        + wand[4].clone() * wand[4].clone()
        + wand[5].clone() * wand[5].clone())
    .sqrt();
    let focal = T::from_f64(focal_px).expect("a real");
    let mut out = Vec::with_capacity(6);
    for (offset, seen) in offsets_m.iter().zip(observed) {
        let along = T::from_f64(*offset).expect("a real") / norm.clone();
        let world: [T; 3] =
            std::array::from_fn(|i| wand[i].clone() + wand[3 + i].clone() * along.clone());
        let turned = rotate(&w, &world);
        let camera: [T; 3] = std::array::from_fn(|i| turned[i].clone() + pose[3 + i].clone());
        for (axis, seen) in seen.iter().enumerate() {
            out.push(
                focal.clone()
                    * (camera[axis].clone() / camera[2].clone()
                        - T::from_f64(*seen).expect("a real")),
            );
        }
    }
    na::DVector::from_vec(out)
}

/// Holds a wand's direction near unit length (its scale is a free gauge).
pub fn unit_residual<T: na::RealField>(wand: &[T]) -> na::DVector<T> {
    let n2 = wand[3].clone() * wand[3].clone()
        + wand[4].clone() * wand[4].clone()
        + wand[5].clone() * wand[5].clone();
    na::DVector::from_vec(vec![T::from_f64(100.0).expect("a real") * (n2 - T::one())])
}
