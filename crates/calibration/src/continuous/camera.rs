//! One camera's watch: its window of matched residuals, its correction,
//! the rays collected for a re-solve, and whether its rays meet the
//! markers at all; and the marker a ray is matched to.

use std::collections::VecDeque;

use nalgebra::{Isometry3, Point3};

use super::resolve::{View, offset};
use super::{CameraWatch, SentRay};

#[derive(Debug, Clone)]
pub(super) struct Camera {
    /// Maps the rays as sent onto the world.
    pub(super) correction: Isometry3<f64>,
    /// The camera centre the spotter sends from.
    pub(super) sent_origin_m: Point3<f64>,
    /// (time, residual in metres) of the matched rays in the window.
    pub(super) window: VecDeque<(f64, f64)>,
    /// Its rays are being collected for a re-solve.
    pub(super) collecting: bool,
    pub(super) moved: bool,
    pub(super) collected: Vec<View>,
    pub(super) resolved: u32,
    /// (time, whether a ray met a marker) of its frames with rays, over
    /// the lost window.
    pub(super) frames: VecDeque<(f64, bool)>,
    /// Its rays meet no marker.
    pub(super) lost: bool,
    /// Re-solves that failed since it moved.
    pub(super) failed: u32,
}

impl Camera {
    pub(super) fn new(origin: Point3<f64>) -> Camera {
        Camera {
            correction: Isometry3::identity(),
            sent_origin_m: origin,
            window: VecDeque::new(),
            collecting: false,
            moved: false,
            collected: Vec::new(),
            resolved: 0,
            frames: VecDeque::new(),
            lost: false,
            failed: 0,
        }
    }

    /// Frames with rays in the lost window, and the share of them in
    /// which a ray met a marker.
    pub(super) fn met_share(&self) -> (usize, f64) {
        let n = self.frames.len();
        let met = self.frames.iter().filter(|(_, m)| *m).count();
        (n, met as f64 / n.max(1) as f64)
    }

    pub(super) fn median_m(&self, min_rays: usize) -> Option<f64> {
        if self.window.len() < min_rays.max(1) {
            return None;
        }
        let mut r: Vec<f64> = self.window.iter().map(|(_, r)| *r).collect();
        let mid = r.len() / 2;
        let (_, m, _) = r.select_nth_unstable_by(mid, f64::total_cmp);
        Some(*m)
    }

    pub(super) fn summary(&self, min_rays: usize) -> CameraWatch {
        let centre = self.sent_origin_m;
        CameraWatch {
            residual_mm: self.median_m(min_rays).map(|m| m * 1e3),
            moved: self.moved,
            rotation_deg: self.correction.rotation.angle().to_degrees(),
            shift_mm: ((self.correction * centre) - centre).norm() * 1e3,
            resolved: self.resolved,
        }
    }
}

/// The marker a ray passes nearest, if within `gate_m` and clearly nearer
/// than the next (half the distance or less): its index and the offset.
pub(super) fn nearest_marker(
    correction: &Isometry3<f64>,
    ray: &SentRay,
    markers: &[Point3<f64>],
    gate_m: f64,
) -> Option<(usize, f64)> {
    let mut best: Option<(usize, f64)> = None;
    let mut second = f64::INFINITY;
    for (i, m) in markers.iter().enumerate() {
        let view = View {
            marker_m: *m,
            origin_m: ray.origin_m,
            direction: ray.direction,
        };
        let e = offset(correction, &view).norm();
        match best {
            Some((_, b)) if e >= b => second = second.min(e),
            _ => {
                if let Some((_, b)) = best {
                    second = second.min(b);
                }
                best = Some((i, e));
            }
        }
    }
    best.filter(|&(_, e)| e <= gate_m && second >= 2.0 * e)
}
