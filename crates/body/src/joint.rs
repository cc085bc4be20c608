//! The 13 joints as a type, and a value per joint.
//!
//! The order is the wire's and every file's (docs/design.md), the order of
//! [`mimikry_protocol::JOINT_NAMES`]: a [`Joint`]'s index is its place in a
//! Joints message, a joints CSV row and a C3D file.

use std::fmt;
use std::ops::{Index, IndexMut};

use mimikry_protocol::{JOINT_COUNT, JOINT_NAMES};
use serde::{Deserialize, Serialize};

/// One of the humanoid's 13 joints (marker places), in the wire's order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Joint {
    /// `head`
    Head,
    /// `chest` (the sternum marker)
    Chest,
    /// `hip`
    Hip,
    /// `left_shoulder`
    LeftShoulder,
    /// `left_elbow`
    LeftElbow,
    /// `left_hand`
    LeftHand,
    /// `right_shoulder`
    RightShoulder,
    /// `right_elbow`
    RightElbow,
    /// `right_hand`
    RightHand,
    /// `left_knee`
    LeftKnee,
    /// `left_foot`
    LeftFoot,
    /// `right_knee`
    RightKnee,
    /// `right_foot`
    RightFoot,
}

/// Which side of the body a joint is on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Side {
    /// On the body's middle line (head, chest, hip).
    Centre,
    /// The actor's left.
    Left,
    /// The actor's right.
    Right,
}

impl Joint {
    /// Every joint, in the wire's order.
    pub const ALL: [Joint; JOINT_COUNT] = [
        Joint::Head,
        Joint::Chest,
        Joint::Hip,
        Joint::LeftShoulder,
        Joint::LeftElbow,
        Joint::LeftHand,
        Joint::RightShoulder,
        Joint::RightElbow,
        Joint::RightHand,
        Joint::LeftKnee,
        Joint::LeftFoot,
        Joint::RightKnee,
        Joint::RightFoot,
    ];

    /// The five torso joints (head, chest, hip, shoulders): they move as one
    /// body, the limbs hang from them.
    pub const TORSO: [Joint; 5] = [
        Joint::Head,
        Joint::Chest,
        Joint::Hip,
        Joint::LeftShoulder,
        Joint::RightShoulder,
    ];

    /// The place in every message and file (0 for the head).
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The joint at place `index`, if there is one.
    pub fn from_index(index: usize) -> Option<Joint> {
        Joint::ALL.get(index).copied()
    }

    /// The name in files and messages (`left_elbow`).
    pub const fn name(self) -> &'static str {
        JOINT_NAMES[self.index()]
    }

    /// The joint of a file's name (`left_elbow`), if it is one.
    pub fn from_name(name: &str) -> Option<Joint> {
        Joint::ALL.into_iter().find(|j| j.name() == name)
    }

    /// Whether it is one of [`Joint::TORSO`].
    pub const fn is_torso(self) -> bool {
        matches!(
            self,
            Joint::Head | Joint::Chest | Joint::Hip | Joint::LeftShoulder | Joint::RightShoulder
        )
    }

    /// Its side of the body.
    pub const fn side(self) -> Side {
        match self {
            Joint::Head | Joint::Chest | Joint::Hip => Side::Centre,
            Joint::LeftShoulder
            | Joint::LeftElbow
            | Joint::LeftHand
            | Joint::LeftKnee
            | Joint::LeftFoot => Side::Left,
            Joint::RightShoulder
            | Joint::RightElbow
            | Joint::RightHand
            | Joint::RightKnee
            | Joint::RightFoot => Side::Right,
        }
    }

    /// The same joint on the other side (itself on the middle line).
    pub const fn mirrored(self) -> Joint {
        match self {
            Joint::LeftShoulder => Joint::RightShoulder,
            Joint::LeftElbow => Joint::RightElbow,
            Joint::LeftHand => Joint::RightHand,
            Joint::LeftKnee => Joint::RightKnee,
            Joint::LeftFoot => Joint::RightFoot,
            Joint::RightShoulder => Joint::LeftShoulder,
            Joint::RightElbow => Joint::LeftElbow,
            Joint::RightHand => Joint::LeftHand,
            Joint::RightKnee => Joint::LeftKnee,
            Joint::RightFoot => Joint::LeftFoot,
            centre => centre,
        }
    }
}

impl fmt::Display for Joint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// One value per joint, indexed by [`Joint`], in the wire's order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(transparent)]
pub struct JointMap<T>(pub [T; JOINT_COUNT]);

impl<T> JointMap<T> {
    /// The same value for every joint.
    pub fn splat(value: T) -> JointMap<T>
    where
        T: Clone,
    {
        JointMap(std::array::from_fn(|_| value.clone()))
    }

    /// The map of `f(joint)` for every joint.
    pub fn from_fn(mut f: impl FnMut(Joint) -> T) -> JointMap<T> {
        JointMap(std::array::from_fn(|i| f(Joint::ALL[i])))
    }

    /// Every value turned by `f`.
    pub fn map<U>(self, f: impl FnMut(T) -> U) -> JointMap<U> {
        JointMap(self.0.map(f))
    }

    /// The joints and their values, in the wire's order.
    pub fn iter(&self) -> impl Iterator<Item = (Joint, &T)> {
        Joint::ALL.into_iter().zip(self.0.iter())
    }

    /// The joints and their values, mutable, in the wire's order.
    pub fn iter_mut(&mut self) -> impl Iterator<Item = (Joint, &mut T)> {
        Joint::ALL.into_iter().zip(self.0.iter_mut())
    }

    /// The values, in the wire's order.
    pub fn values(&self) -> std::slice::Iter<'_, T> {
        self.0.iter()
    }

    /// The values as the wire's array.
    pub fn as_array(&self) -> &[T; JOINT_COUNT] {
        &self.0
    }

    /// The values as the wire's array.
    pub fn into_array(self) -> [T; JOINT_COUNT] {
        self.0
    }
}

impl<T> JointMap<Option<T>> {
    /// Every value, if every joint has one.
    pub fn complete(self) -> Option<JointMap<T>> {
        let mut values = Vec::with_capacity(JOINT_COUNT);
        for v in self.0 {
            values.push(v?);
        }
        values.try_into().ok().map(JointMap)
    }

    /// How many joints have a value.
    pub fn count_some(&self) -> usize {
        self.0.iter().filter(|v| v.is_some()).count()
    }
}

impl JointMap<bool> {
    /// How many joints are `true`.
    pub fn count(&self) -> usize {
        self.0.iter().filter(|v| **v).count()
    }
}

impl<T> From<[T; JOINT_COUNT]> for JointMap<T> {
    fn from(values: [T; JOINT_COUNT]) -> JointMap<T> {
        JointMap(values)
    }
}

impl<T> From<JointMap<T>> for [T; JOINT_COUNT] {
    fn from(map: JointMap<T>) -> [T; JOINT_COUNT] {
        map.0
    }
}

impl<T> Index<Joint> for JointMap<T> {
    type Output = T;

    fn index(&self, joint: Joint) -> &T {
        &self.0[joint.index()]
    }
}

impl<T> IndexMut<Joint> for JointMap<T> {
    fn index_mut(&mut self, joint: Joint) -> &mut T {
        &mut self.0[joint.index()]
    }
}

impl<T> IntoIterator for JointMap<T> {
    type Item = (Joint, T);
    type IntoIter = std::iter::Zip<
        std::array::IntoIter<Joint, JOINT_COUNT>,
        std::array::IntoIter<T, JOINT_COUNT>,
    >;

    fn into_iter(self) -> Self::IntoIter {
        Joint::ALL.into_iter().zip(self.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn order_and_names_are_the_wires() {
        for (i, j) in Joint::ALL.into_iter().enumerate() {
            assert_eq!(j.index(), i);
            assert_eq!(Joint::from_index(i), Some(j));
            assert_eq!(j.name(), JOINT_NAMES[i]);
            assert_eq!(Joint::from_name(JOINT_NAMES[i]), Some(j));
        }
        assert_eq!(Joint::from_index(13), None);
        assert_eq!(Joint::from_name("tail"), None);
        assert_eq!(Joint::LeftElbow.to_string(), "left_elbow");
    }

    #[test]
    fn mirrors_and_sides_pair_up() {
        for j in Joint::ALL {
            assert_eq!(j.mirrored().mirrored(), j);
            match j.side() {
                Side::Centre => assert_eq!(j.mirrored(), j),
                Side::Left => assert_eq!(j.mirrored().side(), Side::Right),
                Side::Right => assert_eq!(j.mirrored().side(), Side::Left),
            }
            // The name says the side.
            let named = if j.name().starts_with("left_") {
                Side::Left
            } else if j.name().starts_with("right_") {
                Side::Right
            } else {
                Side::Centre
            };
            assert_eq!(j.side(), named, "{j}");
            assert_eq!(j.is_torso(), Joint::TORSO.contains(&j));
        }
        assert_eq!(
            Joint::LeftKnee.mirrored().name(),
            "right_knee",
            "mirrored by name"
        );
    }

    #[test]
    fn a_map_is_indexed_by_joint() {
        let mut m = JointMap::from_fn(Joint::index);
        assert_eq!(m[Joint::RightFoot], 12);
        m[Joint::Hip] = 40;
        assert_eq!(m.as_array()[2], 40);
        let names = JointMap::from_fn(Joint::name);
        assert_eq!(names.into_array(), JOINT_NAMES);
        let seen: Vec<Joint> = m.iter().map(|(j, _)| j).collect();
        assert_eq!(seen, Joint::ALL);
        let partial = JointMap::from_fn(|j| (j != Joint::Head).then_some(j.index()));
        assert_eq!(partial.count_some(), 12);
        assert_eq!(partial.complete(), None);
        let full = JointMap::from_fn(|j| Some(j.index())).complete();
        assert_eq!(full, Some(JointMap::from_fn(Joint::index)));
        assert_eq!(JointMap::from_fn(|j| j.is_torso()).count(), 5);
    }

    #[test]
    fn serialises_as_the_names_and_a_plain_list() {
        let j: Joint = serde_json_like(Joint::LeftHand);
        assert_eq!(j, Joint::LeftHand);
    }

    /// A round trip through the TOML the skeleton file uses.
    fn serde_json_like(j: Joint) -> Joint {
        #[derive(Serialize, Deserialize)]
        struct Wrap {
            joint: Joint,
        }
        let text = toml::to_string(&Wrap { joint: j }).unwrap_or_default();
        assert_eq!(text.trim(), format!("joint = \"{}\"", j.name()));
        toml::from_str::<Wrap>(&text).map_or(Joint::Head, |w| w.joint)
    }
}
