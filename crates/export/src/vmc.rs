//! VMC protocol (Virtual Motion Capture: OSC over UDP, spoken by VSeeFace,
//! Warudo, VNyan and Unity's EVMC4U): one OSC bundle per frame with the
//! root (`/VMC/Ext/Root/Pos`), the humanoid bones (`/VMC/Ext/Bone/Pos`:
//! name, local position in metres, local rotation as a quaternion x y z w),
//! `/VMC/Ext/OK 1` and the time (`/VMC/Ext/T`, seconds).
//!
//! Unity's frame: left-handed, Y up, the avatar facing +Z in its T-pose.
//! World (x, y, z) (Z up) becomes Unity (x, z, y); the avatar's forward is
//! where the actor faced in the matched T-pose, so the rest pose is the
//! avatar's T-pose and every bone's rotation is relative to it (a
//! normalised humanoid, as VRM avatars are). Pure: bytes out, the caller
//! sends them.

use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use rosc::{OscBundle, OscMessage, OscPacket, OscTime, OscType};

use mimikry_body::skeleton::NODES;
use mimikry_body::{Joint, Observed, Pose, Skeleton, Solved};

use crate::ExportError;

/// Unity humanoid bone names of the skeleton's nodes, in [`NODES`] order.
pub const BONE_NAMES: [&str; 19] = [
    "Hips",
    "Spine",
    "Chest",
    "Neck",
    "Head",
    "LeftShoulder",
    "LeftUpperArm",
    "LeftLowerArm",
    "LeftHand",
    "RightShoulder",
    "RightUpperArm",
    "RightLowerArm",
    "RightHand",
    "LeftUpperLeg",
    "LeftLowerLeg",
    "LeftFoot",
    "RightUpperLeg",
    "RightLowerLeg",
    "RightFoot",
];

/// A world vector in Unity's axes.
fn unity_vec(v: &Vector3<f64>) -> [f32; 3] {
    [v.x as f32, v.z as f32, v.y as f32]
}

/// A world rotation in Unity's axes (the axis map mirrors, so the turn
/// reverses): x y z w.
fn unity_quat(q: &UnitQuaternion<f64>) -> [f32; 4] {
    let (w, i, j, k) = (q.w, q.i, q.j, q.k);
    [-i as f32, -k as f32, -j as f32, w as f32]
}

/// Streams a take as VMC packets.
#[derive(Debug, Clone)]
pub struct VmcStream {
    skeleton: Skeleton,
    /// Turns the avatar's axes (facing world +Y) to the actor's rest facing.
    facing: UnitQuaternion<f64>,
    previous: Option<Solved>,
}

impl VmcStream {
    /// A stream whose avatar T-pose is `rest` (the matched T-pose).
    pub fn new(rest: &Pose) -> Result<VmcStream, ExportError> {
        let skeleton = Skeleton::new(rest)?;
        let across = rest[Joint::LeftShoulder] - rest[Joint::RightShoulder];
        let forward = across.cross(&Vector3::z());
        let yaw = forward.y.atan2(forward.x) - std::f64::consts::FRAC_PI_2;
        Ok(VmcStream {
            skeleton,
            facing: UnitQuaternion::from_rotation_matrix(&Rotation3::from_axis_angle(
                &Vector3::z_axis(),
                yaw,
            )),
            previous: None,
        })
    }

    /// The OSC bundle of one frame (its joints measured and placed),
    /// `time_s` seconds into the take.
    pub fn frame(&mut self, joints: &Observed, time_s: f64) -> Vec<u8> {
        let s = self.skeleton.solve(joints, self.previous.as_ref());
        let to_avatar = |q: &UnitQuaternion<f64>| self.facing.inverse() * q * self.facing;
        let mut content = Vec::with_capacity(NODES.len() + 3);
        let root_rot = s.local[0] * self.facing;
        let p = unity_vec(&s.root_m.coords);
        let q = unity_quat(&root_rot);
        content.push(message("/VMC/Ext/Root/Pos", "root", [p[0], p[1], p[2]], q));
        for (i, name) in BONE_NAMES.iter().enumerate() {
            let offset = if i == 0 {
                Vector3::zeros()
            } else {
                self.facing.inverse() * self.skeleton.offsets[i]
            };
            let local = if i == 0 {
                UnitQuaternion::identity()
            } else {
                to_avatar(&s.local[i])
            };
            content.push(message(
                "/VMC/Ext/Bone/Pos",
                name,
                unity_vec(&offset),
                unity_quat(&local),
            ));
        }
        content.push(OscPacket::Message(OscMessage {
            addr: "/VMC/Ext/OK".into(),
            args: vec![OscType::Int(1)],
        }));
        content.push(OscPacket::Message(OscMessage {
            addr: "/VMC/Ext/T".into(),
            args: vec![OscType::Float(time_s as f32)],
        }));
        self.previous = Some(s);
        let bundle = OscPacket::Bundle(OscBundle {
            // "Immediately" in OSC.
            timetag: OscTime {
                seconds: 0,
                fractional: 1,
            },
            content,
        });
        rosc::encoder::encode(&bundle).unwrap_or_default()
    }
}

fn message(addr: &str, name: &str, p: [f32; 3], q: [f32; 4]) -> OscPacket {
    let mut args = vec![OscType::String(name.into())];
    args.extend(p.iter().chain(q.iter()).map(|&v| OscType::Float(v)));
    OscPacket::Message(OscMessage {
        addr: addr.into(),
        args,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 1.75 m T-pose facing +X (left along +Y), the body's skeleton
    /// tests' one.
    fn rest() -> Pose {
        let p = |x: f64, y: f64, z: f64| nalgebra::Point3::new(x, y, z);
        Pose::from_fn(|j| match j {
            Joint::Head => p(0.0, 0.0, 1.70),
            Joint::Chest => p(0.0, 0.0, 1.40),
            Joint::Hip => p(0.0, 0.0, 1.00),
            Joint::LeftShoulder => p(0.0, 0.20, 1.45),
            Joint::LeftElbow => p(0.0, 0.50, 1.45),
            Joint::LeftHand => p(0.0, 0.75, 1.45),
            Joint::RightShoulder => p(0.0, -0.20, 1.45),
            Joint::RightElbow => p(0.0, -0.50, 1.45),
            Joint::RightHand => p(0.0, -0.75, 1.45),
            Joint::LeftKnee => p(0.0, 0.10, 0.50),
            Joint::LeftFoot => p(0.0, 0.10, 0.05),
            Joint::RightKnee => p(0.0, -0.10, 0.50),
            Joint::RightFoot => p(0.0, -0.10, 0.05),
        })
    }

    fn decode(bytes: &[u8]) -> Vec<OscMessage> {
        let (_, packet) = rosc::decoder::decode_udp(bytes).unwrap();
        let OscPacket::Bundle(b) = packet else {
            panic!("not a bundle")
        };
        b.content
            .into_iter()
            .filter_map(|p| match p {
                OscPacket::Message(m) => Some(m),
                OscPacket::Bundle(_) => None,
            })
            .collect()
    }

    #[test]
    fn the_rest_pose_streams_as_the_avatars_t_pose() {
        let r = rest();
        let mut stream = VmcStream::new(&r).unwrap();
        let msgs = decode(&stream.frame(&Observed::measured(r.map(Some)), 0.0));
        let bones: Vec<&OscMessage> = msgs
            .iter()
            .filter(|m| m.addr == "/VMC/Ext/Bone/Pos")
            .collect();
        assert_eq!(bones.len(), 19);
        for b in &bones {
            // Every bone at its T-pose rotation (identity).
            let w = b.args[7].clone().float().unwrap();
            assert!((w.abs() - 1.0).abs() < 1e-6, "{:?}", b.args);
        }
        // The left upper arm points to the avatar's left (-X in Unity: the
        // avatar faces +Z with its left hand at -X... in Unity's left-handed
        // frame the avatar's left is -X).
        let arm = bones
            .iter()
            .find(|b| b.args[0] == OscType::String("LeftLowerArm".into()))
            .unwrap();
        let x = arm.args[1].clone().float().unwrap();
        assert!(x < -0.25, "left elbow offset x {x}");
        let root = msgs.iter().find(|m| m.addr == "/VMC/Ext/Root/Pos").unwrap();
        let height = root.args[2].clone().float().unwrap();
        assert!((height - 1.0).abs() < 1e-6);
    }
}
