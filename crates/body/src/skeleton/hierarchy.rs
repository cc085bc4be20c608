//! The skeleton's hierarchy: 19 nodes (BVH joints) at the 13 joints or at
//! the joint centres the limbs and the spine swing about.

use crate::Joint;

/// How a node's orientation is found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rule {
    /// The hip: upright, turned across the shoulders (one hip marker shows
    /// no tilt of the pelvis).
    Pelvis,
    /// The chest: up to the head, across the shoulders.
    Thorax,
    /// Aimed at joint `.0` (the smallest turn from where the parent points it).
    Aim(Joint),
    /// Keeps its parent's orientation (hands, feet, head, shoulder markers).
    Leaf,
}

/// Where a node sits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Anchor {
    /// At one of the 13 joints (markers).
    Joint(Joint),
    /// At joint centre `.0` of [`CENTRES`].
    Centre(usize),
}

/// One node of the hierarchy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Node {
    /// BVH joint name.
    pub name: &'static str,
    /// Parent node (None for the root).
    pub parent: Option<usize>,
    /// Where it sits.
    pub at: Anchor,
    /// How its orientation is found.
    pub rule: Rule,
}

const fn node(name: &'static str, parent: Option<usize>, at: Anchor, rule: Rule) -> Node {
    Node {
        name,
        parent,
        at,
        rule,
    }
}

const fn j(joint: Joint) -> Anchor {
    Anchor::Joint(joint)
}

/// A joint centre: which node's frame holds it, which joint swings about it,
/// and the marker it sits at without a fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Centre {
    /// The node whose orientation carries it (chest or hip).
    pub frame_node: usize,
    /// The joint that keeps a constant distance from it.
    pub swinging: Joint,
    /// Where it is without a fit.
    pub marker: Joint,
}

/// Shoulders (in the chest's frame), hips and the spine's pivot (in the
/// pelvis's frame).
pub const CENTRES: [Centre; 5] = [
    Centre {
        frame_node: 2,
        swinging: Joint::LeftElbow,
        marker: Joint::LeftShoulder,
    },
    Centre {
        frame_node: 2,
        swinging: Joint::RightElbow,
        marker: Joint::RightShoulder,
    },
    Centre {
        frame_node: 0,
        swinging: Joint::LeftKnee,
        marker: Joint::Hip,
    },
    Centre {
        frame_node: 0,
        swinging: Joint::RightKnee,
        marker: Joint::Hip,
    },
    Centre {
        frame_node: 0,
        swinging: Joint::Chest,
        marker: Joint::Hip,
    },
];

/// The hierarchy, parents before children (depth first, BVH order).
pub const NODES: [Node; 19] = [
    node("hip", None, j(Joint::Hip), Rule::Pelvis),
    node("spine", Some(0), Anchor::Centre(4), Rule::Aim(Joint::Chest)),
    node("chest", Some(1), j(Joint::Chest), Rule::Thorax),
    node("neck", Some(2), j(Joint::Chest), Rule::Aim(Joint::Head)),
    node("head", Some(3), j(Joint::Head), Rule::Leaf),
    node("left_shoulder", Some(2), j(Joint::LeftShoulder), Rule::Leaf),
    node(
        "left_shoulder_centre",
        Some(2),
        Anchor::Centre(0),
        Rule::Aim(Joint::LeftElbow),
    ),
    node(
        "left_elbow",
        Some(6),
        j(Joint::LeftElbow),
        Rule::Aim(Joint::LeftHand),
    ),
    node("left_hand", Some(7), j(Joint::LeftHand), Rule::Leaf),
    node(
        "right_shoulder",
        Some(2),
        j(Joint::RightShoulder),
        Rule::Leaf,
    ),
    node(
        "right_shoulder_centre",
        Some(2),
        Anchor::Centre(1),
        Rule::Aim(Joint::RightElbow),
    ),
    node(
        "right_elbow",
        Some(10),
        j(Joint::RightElbow),
        Rule::Aim(Joint::RightHand),
    ),
    node("right_hand", Some(11), j(Joint::RightHand), Rule::Leaf),
    node(
        "left_hip",
        Some(0),
        Anchor::Centre(2),
        Rule::Aim(Joint::LeftKnee),
    ),
    node(
        "left_knee",
        Some(13),
        j(Joint::LeftKnee),
        Rule::Aim(Joint::LeftFoot),
    ),
    node("left_foot", Some(14), j(Joint::LeftFoot), Rule::Leaf),
    node(
        "right_hip",
        Some(0),
        Anchor::Centre(3),
        Rule::Aim(Joint::RightKnee),
    ),
    node(
        "right_knee",
        Some(16),
        j(Joint::RightKnee),
        Rule::Aim(Joint::RightFoot),
    ),
    node("right_foot", Some(17), j(Joint::RightFoot), Rule::Leaf),
];
