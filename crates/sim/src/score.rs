//! Tracked joints scored against the studio's truth, as the free-running
//! camera tests score them: the error of every measured joint, and the
//! frames where some joint is nearer another joint's truth than its own,
//! while the whole actor is inside the 2 m x 2 m cylinder.

use mimikry_geometry::STUDIO_CENTRE_M;
use mimikry_protocol::{JOINT_COUNT, JointSample, TrackingState};
use nalgebra::Point3;

use crate::{Markers, Placement};

/// Where the free-running tests place a motion (as `studio.rs` does): the
/// walk's circle covers the cylinder; a clip starts at its edge, jumps
/// across, out and back; the other built-in motions at the centre.
pub fn studio_placement(motion_name: &str) -> Placement {
    let c = STUDIO_CENTRE_M;
    match motion_name {
        "builtin:walk" => Placement {
            x_m: c[0],
            y_m: c[1] - 0.6,
            yaw_deg: 0.0,
        },
        m if !m.starts_with("builtin:") => Placement {
            x_m: c[0] - 0.9,
            y_m: c[1],
            yaw_deg: 0.0,
        },
        _ => Placement::default(),
    }
}

/// Errors and wrong frames so far.
#[derive(Debug, Clone, Default)]
pub struct Score {
    /// Frames tracked while the actor was inside the cylinder.
    pub tracked: u64,
    /// Of those, frames with a joint nearer another joint's truth.
    pub wrong_frames: u64,
    /// Every measured joint's error, millimetres.
    pub errors_mm: Vec<f64>,
}

impl Score {
    /// Takes in one frame's joints in `state` against `truth`; returns
    /// whether it was scored (tracking, the actor inside the cylinder).
    pub fn add(
        &mut self,
        state: TrackingState,
        joints: &[JointSample; JOINT_COUNT],
        truth: &Markers,
    ) -> bool {
        let c = STUDIO_CENTRE_M;
        let inside = truth
            .iter()
            .all(|t| (t.x - c[0]).hypot(t.y - c[1]) <= 1.0 && t.z <= 2.0);
        if state != TrackingState::Tracking || !inside {
            return false;
        }
        self.tracked += 1;
        let mut wrong = false;
        for (j, s) in joints.iter().enumerate() {
            if !s.measured {
                continue;
            }
            let p = Point3::from(s.position_m);
            let nearest = (0..truth.len())
                .min_by(|&a, &b| (p - truth[a]).norm().total_cmp(&(p - truth[b]).norm()));
            wrong |= nearest != Some(j);
            self.errors_mm.push((p - truth[j]).norm() * 1000.0);
        }
        self.wrong_frames += u64::from(wrong);
        true
    }

    /// RMS of the errors, millimetres.
    pub fn rms(&self) -> f64 {
        (self.errors_mm.iter().map(|e| e * e).sum::<f64>() / self.errors_mm.len().max(1) as f64)
            .sqrt()
    }

    /// The `q` quantile of the errors, millimetres (infinite with none).
    pub fn quantile(&self, q: f64) -> f64 {
        let mut e = self.errors_mm.clone();
        e.sort_by(f64::total_cmp);
        e.get(((e.len() as f64 * q).ceil() as usize).saturating_sub(1))
            .copied()
            .unwrap_or(f64::INFINITY)
    }

    /// The share of tracked frames with every label right.
    pub fn right(&self) -> f64 {
        1.0 - self.wrong_frames as f64 / self.tracked.max(1) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_and_swapped_labels_are_counted_inside_the_cylinder() {
        let c = STUDIO_CENTRE_M;
        let truth: Markers =
            std::array::from_fn(|j| Point3::new(c[0] + 0.05 * j as f64, c[1], 1.0));
        let mut joints = truth.map(|p| JointSample {
            position_m: [p.x, p.y, p.z + 0.001],
            measured: true,
            known: true,
        });
        let mut s = Score::default();
        assert!(s.add(TrackingState::Tracking, &joints, &truth));
        assert!((s.rms() - 1.0).abs() < 1e-6 && s.right() == 1.0);
        joints.swap(0, 1);
        assert!(s.add(TrackingState::Tracking, &joints, &truth));
        assert_eq!((s.tracked, s.wrong_frames), (2, 1));
        assert!(!s.add(TrackingState::Lost, &joints, &truth));
        let outside = truth.map(|p| Point3::new(p.x + 2.0, p.y, p.z));
        assert!(!s.add(TrackingState::Tracking, &joints, &outside));
        assert_eq!(s.tracked, 2);
    }
}
