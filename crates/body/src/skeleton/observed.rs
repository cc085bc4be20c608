//! A frame's joints as the skeleton is given them: the measured ones, and
//! where the labeller placed the others without a measurement.

use super::Partial;
use crate::{Joint, JointMap};

/// One frame's joints for [`Skeleton::solve`](super::Skeleton::solve).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observed {
    /// The joints measured this frame, metres, world frame.
    pub measured: Partial,
    /// The joints placed without a measurement (by the labeller, from the
    /// body around them), metres; None where measured or not known.
    pub placed: Partial,
}

impl Observed {
    /// A frame of measured joints only.
    pub fn measured(measured: Partial) -> Observed {
        Observed {
            measured,
            placed: JointMap::splat(None),
        }
    }

    /// The joints the skeleton aims its bones at: the measured ones and the
    /// placed ones where no measured joint pays for it: the hip (the root),
    /// and a limb joint with nothing measured below it. A placed elbow or
    /// knee above a measured hand or foot is only a hint of how the limb
    /// bends (two-bone inverse kinematics keeps the hand or foot where it
    /// was measured); a placed chest, head or shoulder is left to the
    /// torso's other markers.
    pub fn aimed_at(&self) -> Partial {
        let measured_below = |j: Joint| j.children().any(|c| self.measured[c].is_some());
        JointMap::from_fn(|j| {
            self.measured[j].or_else(|| {
                let free = j == Joint::Hip || (!j.is_torso() && !measured_below(j));
                self.placed[j].filter(|_| free)
            })
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    #[test]
    fn placed_joints_are_aimed_at_where_no_measured_joint_pays_for_them() {
        let at = |j: Joint| Some(Point3::new(j.index() as f64, 0.0, 1.0));
        let hidden = [
            Joint::Hip,
            Joint::Chest,
            Joint::LeftKnee,
            Joint::RightKnee,
            Joint::RightFoot,
        ];
        let frame = Observed {
            measured: JointMap::from_fn(|j| at(j).filter(|_| !hidden.contains(&j))),
            placed: JointMap::from_fn(|j| at(j).filter(|_| hidden.contains(&j))),
        };
        let aimed = frame.aimed_at();
        // The root where the labeller put it; a hidden chest left to the
        // torso's other markers; the left knee above a measured foot left to
        // the inverse kinematics; the right knee and foot, with nothing
        // measured below them, where the labeller put them.
        let taken: Vec<Joint> = hidden.into_iter().filter(|j| aimed[*j].is_some()).collect();
        assert_eq!(taken, vec![Joint::Hip, Joint::RightKnee, Joint::RightFoot]);
        assert_eq!(aimed[Joint::Hip], at(Joint::Hip));
        assert!(
            Joint::ALL
                .iter()
                .all(|j| hidden.contains(j) || aimed[*j] == at(*j))
        );
        // Measured joints only: nothing else.
        let measured = Observed::measured(frame.measured).aimed_at();
        assert!(hidden.iter().all(|j| measured[*j].is_none()));
    }
}
