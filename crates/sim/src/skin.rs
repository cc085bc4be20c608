//! Markers as one particular actor wears them: each moved off the place the
//! studio's body gives it by a vector fixed in the frame of the segment it
//! sits on (people differ, and a suit sits a little differently every
//! time), and wobbling a few millimetres as the soft tissue under it moves.
//! So a subject calibration is tested against markers it does not know in
//! advance. Off by default: every take without it is as it was.

use std::f64::consts::TAU;

use mimikry_body::Joint;
use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::Markers;

/// How an actor wears the markers (`mimikry-sim rays --marker-shift-mm
/// --wobble-mm`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Skin {
    /// The largest shift of a marker off the studio body's place, metres:
    /// each marker's own, between half of it and all of it, in a direction
    /// of its own fixed in its segment's frame. 0: none.
    pub shift_m: f64,
    /// The soft tissue's wobble, metres: each marker moves smoothly (two
    /// sines per axis of its segment's frame, 1 to 3 Hz, phases of its
    /// own) by at most this much along each axis. 0: none.
    pub wobble_m: f64,
    /// The actor: the shifts' directions and lengths, the wobble's
    /// frequencies and phases.
    pub seed: u64,
}

/// One marker's shift and wobble, in its segment's frame.
#[derive(Debug, Clone, Copy)]
struct Wear {
    shift_m: Vector3<f64>,
    /// Per axis: (frequency Hz, phase rad) of the two sines.
    wobble: [[(f64, f64); 2]; 3],
}

impl Skin {
    /// Whether it moves no marker.
    pub fn is_none(&self) -> bool {
        self.shift_m == 0.0 && self.wobble_m == 0.0
    }

    /// Checks the sizes: finite, 0 to 10 cm.
    pub fn validate(&self) -> Result<(), String> {
        for (what, v) in [("marker shift", self.shift_m), ("wobble", self.wobble_m)] {
            if !(v.is_finite() && (0.0..=0.1).contains(&v)) {
                return Err(format!(
                    "the {what} must be 0 to 100 mm, got {} mm",
                    v * 1000.0
                ));
            }
        }
        Ok(())
    }

    fn wear(&self, marker: usize) -> Wear {
        let mut rng = ChaCha8Rng::seed_from_u64(
            self.seed
                .wrapping_mul(0x9e37_79b9_7f4a_7c15)
                .wrapping_add(marker as u64 + 1),
        );
        let direction = loop {
            let v = Vector3::from_fn(|_, _| StandardNormal.sample(&mut rng));
            if let Some(d) = v.try_normalize(1e-9) {
                break d;
            }
        };
        let length = self.shift_m * rng.random_range(0.5..=1.0);
        let wobble = std::array::from_fn(|_| {
            [
                (rng.random_range(1.0..2.0), rng.random_range(0.0..TAU)),
                (rng.random_range(2.0..3.0), rng.random_range(0.0..TAU)),
            ]
        });
        Wear {
            shift_m: direction * length,
            wobble,
        }
    }

    /// The markers as this actor wears them at `t_s` seconds.
    pub fn apply(&self, markers: &Markers, t_s: f64) -> Markers {
        if self.is_none() {
            return *markers;
        }
        let frames = segment_frames(markers);
        std::array::from_fn(|i| {
            let w = self.wear(i);
            let wobble = Vector3::from_fn(|axis, _| {
                let [(f1, p1), (f2, p2)] = w.wobble[axis];
                self.wobble_m
                    * (0.6 * (TAU * f1 * t_s + p1).sin() + 0.4 * (TAU * f2 * t_s + p2).sin())
            });
            markers[i] + frames[i] * (w.shift_m + wobble)
        })
    }
}

/// Each marker's segment frame (columns: its three axes in the world):
/// the torso's (up from hip to chest, left across the shoulders) for the
/// head, chest, hip and shoulders; for a limb marker its bone (from the
/// marker it hangs from) and the torso's forward made square to it.
fn segment_frames(m: &Markers) -> [Matrix3<f64>; 13] {
    let at = |j: Joint| m[j.index()];
    let up = (at(Joint::Chest) - at(Joint::Hip))
        .try_normalize(1e-9)
        .unwrap_or(Vector3::z());
    let across = at(Joint::LeftShoulder) - at(Joint::RightShoulder);
    let left = (across - up * across.dot(&up))
        .try_normalize(1e-9)
        .unwrap_or(Vector3::y());
    let forward = left.cross(&up);
    let torso = Matrix3::from_columns(&[forward, left, up]);
    std::array::from_fn(|i| {
        let j = Joint::ALL[i];
        let from = match j {
            Joint::LeftKnee | Joint::RightKnee => Some(Joint::Hip),
            _ => j.limb_parent(),
        };
        let Some(from) = from else {
            return torso;
        };
        let Some(axis) = (at(j) - at(from)).try_normalize(1e-9) else {
            return torso;
        };
        let second = [forward, up, left]
            .into_iter()
            .find_map(|d: Vector3<f64>| (d - axis * d.dot(&axis)).try_normalize(1e-3))
            .unwrap_or(left);
        Matrix3::from_columns(&[axis, second, axis.cross(&second)])
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::BodyPose;
    use nalgebra::Point3;

    /// Distance from every marker of `a` to its own in `b`, metres.
    fn distances(a: &Markers, b: &Markers) -> [f64; 13] {
        std::array::from_fn(|i| (a[i] - b[i]).norm())
    }

    /// The markers' mean.
    fn centroid(m: &Markers) -> Point3<f64> {
        Point3::from(m.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / m.len() as f64)
    }

    fn tpose() -> Markers {
        BodyPose::tpose().markers(1.75)
    }

    #[test]
    fn no_skin_moves_nothing() {
        let m = tpose();
        assert_eq!(Skin::default().apply(&m, 0.3), m);
    }

    #[test]
    fn shifts_are_the_actors_own_and_as_large_as_asked() {
        let m = tpose();
        let skin = Skin {
            shift_m: 0.03,
            wobble_m: 0.0,
            seed: 4,
        };
        let d = distances(&m, &skin.apply(&m, 0.0));
        for (i, d) in d.iter().enumerate() {
            assert!((0.015 - 1e-9..=0.03 + 1e-9).contains(d), "marker {i}: {d}");
        }
        // Still in time without wobble; another actor wears them otherwise.
        assert_eq!(skin.apply(&m, 0.0), skin.apply(&m, 5.0));
        let other = Skin { seed: 5, ..skin };
        assert_ne!(skin.apply(&m, 0.0), other.apply(&m, 0.0));
        assert!((centroid(&skin.apply(&m, 0.0)) - centroid(&m)).norm() < 0.03);
    }

    #[test]
    fn a_shift_turns_with_its_segment() {
        // The left forearm raised: the hand's shift keeps its place in the
        // forearm's frame, so its distance to the elbow's marker and the
        // angle it makes with the bone stay as they were.
        let flat = tpose();
        let mut pose = BodyPose::tpose();
        pose.arms[0].elbow_frontal = 1.2;
        let raised = pose.markers(1.75);
        let skin = Skin {
            shift_m: 0.04,
            wobble_m: 0.0,
            seed: 9,
        };
        let (a, b) = (skin.apply(&flat, 0.0), skin.apply(&raised, 0.0));
        let (hand, elbow) = (Joint::LeftHand.index(), Joint::LeftElbow.index());
        let along = |m: &Markers, worn: &Markers| {
            let bone = (m[hand] - m[elbow]).normalize();
            (worn[hand] - m[hand]).dot(&bone)
        };
        assert!((along(&flat, &a) - along(&raised, &b)).abs() < 1e-9);
        assert!(((a[hand] - flat[hand]).norm() - (b[hand] - raised[hand]).norm()).abs() < 1e-12);
    }

    #[test]
    fn the_wobble_is_smooth_and_bounded() {
        let m = tpose();
        let skin = Skin {
            shift_m: 0.0,
            wobble_m: 0.003,
            seed: 2,
        };
        let mut largest: f64 = 0.0;
        let mut prev = skin.apply(&m, 0.0);
        for k in 1..600 {
            let now = skin.apply(&m, f64::from(k) / 120.0);
            for i in 0..13 {
                largest = largest.max((now[i] - m[i]).norm());
                // At most 3 mm x 2 pi x (0.6 x 2 Hz + 0.4 x 3 Hz) = 45 mm/s
                // per axis, 78 mm/s in all: 0.65 mm between frames at
                // 120 Hz; no jumps.
                assert!((now[i] - prev[i]).norm() < 0.00066);
            }
            prev = now;
        }
        assert!(
            largest > 0.002 && largest <= 0.003 * 3f64.sqrt() + 1e-12,
            "{largest}"
        );
    }

    #[test]
    fn sizes_are_checked() {
        assert!(Skin::default().validate().is_ok());
        for bad in [-0.001, f64::NAN, 0.2] {
            let e = Skin {
                shift_m: bad,
                ..Skin::default()
            }
            .validate()
            .unwrap_err();
            assert!(e.contains("marker shift"), "{e}");
        }
    }
}
