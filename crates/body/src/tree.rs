//! The body's tree and its segments.
//!
//! The tree is rooted at the chest: head, hip and shoulders hang on the
//! chest, elbows on the shoulders, hands on the elbows, knees on the hip,
//! feet on the knees. Labelling walks it (one pass of dynamic programming
//! from the hands and feet inwards, [`POST_ORDER`]); the [`SEGMENTS`] are
//! the distances between markers that the tracker learns from the T-pose.

use crate::Joint;

impl Joint {
    /// The joint this one hangs on in the body's tree (the chest is the
    /// root and has none).
    pub const fn parent(self) -> Option<Joint> {
        match self {
            Joint::Chest => None,
            Joint::Head | Joint::Hip | Joint::LeftShoulder | Joint::RightShoulder => {
                Some(Joint::Chest)
            }
            Joint::LeftElbow => Some(Joint::LeftShoulder),
            Joint::LeftHand => Some(Joint::LeftElbow),
            Joint::RightElbow => Some(Joint::RightShoulder),
            Joint::RightHand => Some(Joint::RightElbow),
            Joint::LeftKnee | Joint::RightKnee => Some(Joint::Hip),
            Joint::LeftFoot => Some(Joint::LeftKnee),
            Joint::RightFoot => Some(Joint::RightKnee),
        }
    }

    /// The joints hanging on this one in the body's tree.
    pub fn children(self) -> impl Iterator<Item = Joint> {
        Joint::ALL
            .into_iter()
            .filter(move |c| c.parent() == Some(self))
    }

    /// The joint a limb joint (elbow, hand, foot) is held to by one bone of
    /// fixed length, marker to marker (the thesis's fixed distances); none
    /// for the torso and the knees, whose markers sit on no common bone
    /// with their parent's.
    pub const fn limb_parent(self) -> Option<Joint> {
        match self {
            Joint::LeftElbow => Some(Joint::LeftShoulder),
            Joint::LeftHand => Some(Joint::LeftElbow),
            Joint::RightElbow => Some(Joint::RightShoulder),
            Joint::RightHand => Some(Joint::RightElbow),
            Joint::LeftFoot => Some(Joint::LeftKnee),
            Joint::RightFoot => Some(Joint::RightKnee),
            _ => None,
        }
    }
}

/// Children before their parents, the root (chest) last.
pub const POST_ORDER: [Joint; 13] = [
    Joint::LeftHand,
    Joint::LeftElbow,
    Joint::LeftShoulder,
    Joint::RightHand,
    Joint::RightElbow,
    Joint::RightShoulder,
    Joint::LeftFoot,
    Joint::LeftKnee,
    Joint::RightFoot,
    Joint::RightKnee,
    Joint::Hip,
    Joint::Head,
    Joint::Chest,
];

/// A distance between two markers whose length is learned.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Segment {
    /// One end.
    pub a: Joint,
    /// The other end.
    pub b: Joint,
    /// A rigid segment is the thesis's fixed distance (marker to marker on
    /// one bone); the others only guide re-acquisition, with a wider
    /// tolerance.
    pub rigid: bool,
}

impl Segment {
    /// Whether it joins `x` and `y` (either way round).
    pub fn joins(&self, x: Joint, y: Joint) -> bool {
        (self.a == x && self.b == y) || (self.a == y && self.b == x)
    }
}

const fn segment(a: Joint, b: Joint, rigid: bool) -> Segment {
    Segment { a, b, rigid }
}

/// How many segments are learned.
pub const SEGMENT_COUNT: usize = 13;

/// The segments whose lengths are learned, in the skeleton file's order.
pub const SEGMENTS: [Segment; SEGMENT_COUNT] = [
    segment(Joint::LeftShoulder, Joint::LeftElbow, true),
    segment(Joint::LeftElbow, Joint::LeftHand, true),
    segment(Joint::RightShoulder, Joint::RightElbow, true),
    segment(Joint::RightElbow, Joint::RightHand, true),
    segment(Joint::LeftKnee, Joint::LeftFoot, true),
    segment(Joint::RightKnee, Joint::RightFoot, true),
    segment(Joint::LeftShoulder, Joint::RightShoulder, false),
    segment(Joint::Chest, Joint::LeftShoulder, true),
    segment(Joint::Chest, Joint::RightShoulder, true),
    segment(Joint::Head, Joint::Chest, false),
    segment(Joint::Chest, Joint::Hip, false),
    segment(Joint::Hip, Joint::LeftKnee, false),
    segment(Joint::Hip, Joint::RightKnee, false),
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tree_is_one_tree_rooted_at_the_chest() {
        for j in Joint::ALL {
            // Every joint reaches the chest within four steps, no cycle.
            let mut at = j;
            let mut steps = 0;
            while let Some(p) = at.parent() {
                at = p;
                steps += 1;
                assert!(steps <= 4, "{j} loops");
            }
            assert_eq!(at, Joint::Chest);
            // A parent stays on its child's side or the middle line.
            if let Some(p) = j.parent() {
                assert!(p.side() == j.side() || p.side() == crate::Side::Centre);
                assert_eq!(j.mirrored().parent(), Some(p.mirrored()));
            }
        }
    }

    #[test]
    fn post_order_puts_children_first() {
        let mut seen = Vec::new();
        for j in POST_ORDER {
            assert!(j.children().all(|c| seen.contains(&c)), "{j}");
            seen.push(j);
        }
        seen.sort();
        assert_eq!(seen, Joint::ALL);
    }

    #[test]
    fn limb_parents_are_tree_parents_on_rigid_segments() {
        for j in Joint::ALL {
            if let Some(p) = j.limb_parent() {
                assert_eq!(j.parent(), Some(p));
                let s = SEGMENTS.iter().find(|s| s.joins(j, p));
                assert!(s.is_some_and(|s| s.rigid), "{j}");
            }
        }
        // Every segment joins two different joints, each pair once.
        for (k, s) in SEGMENTS.iter().enumerate() {
            assert_ne!(s.a, s.b);
            assert!(SEGMENTS[k + 1..].iter().all(|t| !t.joins(s.a, s.b)));
        }
    }
}
