//! The torso as a nearly rigid body: each torso joint's place in a frame
//! spanned by three others, learned while all four are seen, predicts it
//! while it is hidden (a boxer's guard hides the chest for seconds; its
//! own motion model would leave it where it was last seen).

use nalgebra::{Point3, Vector3};

use mimikry_body::{Joint, JointMap};

/// For each torso joint, the triples of other torso joints whose frame
/// places it, the first whose three are known being used.
const REFERENCES: [(Joint, [[Joint; 3]; 2]); 5] = [
    (
        Joint::Head,
        [
            [Joint::LeftShoulder, Joint::RightShoulder, Joint::Chest],
            [Joint::LeftShoulder, Joint::RightShoulder, Joint::Hip],
        ],
    ),
    (
        Joint::Chest,
        [
            [Joint::LeftShoulder, Joint::RightShoulder, Joint::Head],
            [Joint::LeftShoulder, Joint::RightShoulder, Joint::Hip],
        ],
    ),
    (
        Joint::Hip,
        [
            [Joint::LeftShoulder, Joint::RightShoulder, Joint::Chest],
            [Joint::LeftShoulder, Joint::RightShoulder, Joint::Head],
        ],
    ),
    (
        Joint::LeftShoulder,
        [
            [Joint::RightShoulder, Joint::Chest, Joint::Head],
            [Joint::RightShoulder, Joint::Chest, Joint::Hip],
        ],
    ),
    (
        Joint::RightShoulder,
        [
            [Joint::LeftShoulder, Joint::Chest, Joint::Head],
            [Joint::LeftShoulder, Joint::Chest, Joint::Hip],
        ],
    ),
];

/// How fast the learned places follow the measured ones, per frame.
const LEARN_RATE: f64 = 0.05;

/// The shortest frame axis, metres: shorter, the frame is undefined.
const MIN_AXIS_M: f64 = 0.02;

/// An orthonormal frame at `a`: first axis towards `b`, second towards `c`.
pub(crate) fn frame(
    a: &Point3<f64>,
    b: &Point3<f64>,
    c: &Point3<f64>,
) -> Option<[Vector3<f64>; 3]> {
    let e1 = b - a;
    if e1.norm() < MIN_AXIS_M {
        return None;
    }
    let e1 = e1.normalize();
    let v = c - a;
    let e2 = v - e1 * v.dot(&e1);
    if e2.norm() < MIN_AXIS_M {
        return None;
    }
    let e2 = e2.normalize();
    Some([e1, e2, e1.cross(&e2)])
}

/// The learned places of the torso joints in their reference frames.
#[derive(Debug, Clone, PartialEq)]
pub struct TorsoModel {
    /// Per entry of [`REFERENCES`], per triple: the joint's coordinates in
    /// the triple's frame, metres.
    local_m: [[Option<Vector3<f64>>; 2]; 5],
}

impl TorsoModel {
    /// Learns the places from a whole pose (the matched T-pose).
    pub fn new(pose: &JointMap<Point3<f64>>) -> TorsoModel {
        let mut model = TorsoModel {
            local_m: [[None; 2]; 5],
        };
        model.learn(&pose.map(Some), 1.0);
        model
    }

    /// Moves the places of every joint known in `pose` whose references
    /// are known towards the measured ones.
    pub fn observe(&mut self, pose: &JointMap<Option<Point3<f64>>>) {
        self.learn(pose, LEARN_RATE);
    }

    fn learn(&mut self, pose: &JointMap<Option<Point3<f64>>>, rate: f64) {
        for (k, (j, triples)) in REFERENCES.iter().enumerate() {
            let Some(p) = pose[*j] else { continue };
            for (t, [a, b, c]) in triples.iter().enumerate() {
                let (Some(pa), Some(pb), Some(pc)) = (pose[*a], pose[*b], pose[*c]) else {
                    continue;
                };
                let Some(axes) = frame(&pa, &pb, &pc) else {
                    continue;
                };
                let d = p - pa;
                let local = Vector3::new(d.dot(&axes[0]), d.dot(&axes[1]), d.dot(&axes[2]));
                let slot = &mut self.local_m[k][t];
                *slot = Some(match *slot {
                    Some(old) => old + (local - old) * rate,
                    None => local,
                });
            }
        }
    }

    /// Where torso joint `j` is, from the other joints' positions in
    /// `known` (None where unknown), if it is a torso joint and one of its
    /// reference triples is known.
    pub fn place(&self, j: Joint, known: &JointMap<Option<Point3<f64>>>) -> Option<Point3<f64>> {
        let k = REFERENCES.iter().position(|(joint, _)| *joint == j)?;
        REFERENCES[k]
            .1
            .iter()
            .enumerate()
            .find_map(|(t, [a, b, c])| {
                let local = self.local_m[k][t]?;
                let (pa, pb, pc) = (known[*a]?, known[*b]?, known[*c]?);
                let axes = frame(&pa, &pb, &pc)?;
                Some(pa + axes[0] * local.x + axes[1] * local.y + axes[2] * local.z)
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Translation3};

    fn torso() -> JointMap<Point3<f64>> {
        let mut p = JointMap::splat(Point3::origin());
        p[Joint::Head] = Point3::new(0.0, 0.0, 1.7);
        p[Joint::Chest] = Point3::new(0.12, 0.0, 1.35);
        p[Joint::Hip] = Point3::new(0.12, 0.0, 0.95);
        p[Joint::LeftShoulder] = Point3::new(0.0, 0.2, 1.5);
        p[Joint::RightShoulder] = Point3::new(0.0, -0.2, 1.5);
        p
    }

    #[test]
    fn a_hidden_torso_joint_moves_with_the_others() {
        let pose = torso();
        let model = TorsoModel::new(&pose);
        // The whole body turned, bent over and moved.
        let motion =
            Translation3::new(0.4, -0.3, 0.1) * Rotation3::from_euler_angles(0.3, 0.8, 1.9);
        let moved = pose.map(|p| motion * p);
        for j in [
            Joint::Head,
            Joint::Chest,
            Joint::Hip,
            Joint::LeftShoulder,
            Joint::RightShoulder,
        ] {
            let mut known = moved.map(Some);
            known[j] = None;
            let at = model.place(j, &known).unwrap();
            assert!((at - moved[j]).norm() < 1e-9, "joint {j}");
        }
        // Without its references a joint has no place.
        let mut known = moved.map(Some);
        known[Joint::Chest] = None;
        known[Joint::LeftShoulder] = None;
        assert_eq!(model.place(Joint::Chest, &known), None);
        assert_eq!(model.place(Joint::LeftHand, &known), None);
    }
}
