//! BVH (Biovision hierarchy) of a take: the skeleton of
//! [`mimikry_body::skeleton`],
//! offsets from the rest pose, one rotation set per frame, the capture's
//! frame rate, centimetres. Y up as BVH tools expect (Blender's importer
//! turns it back to Z up): BVH (x, y, z) = world (x, z, -y). Rotation
//! channels `Zrotation Xrotation Yrotation` (R = Rz Rx Ry), degrees.

use std::fmt::Write;

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use mimikry_body::skeleton::NODES;
use mimikry_body::{Observed, Partial, Skeleton, Solved};

use crate::ExportError;

/// World axes (Z up) into BVH axes (Y up).
fn to_bvh() -> Matrix3<f64> {
    Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0)
}

fn cm(v: &Vector3<f64>) -> Vector3<f64> {
    to_bvh() * v * 100.0
}

/// Z, X, Y angles (degrees) of R = Rz(a) Rx(b) Ry(c).
pub fn zxy_degrees(q: &UnitQuaternion<f64>) -> [f64; 3] {
    let c = to_bvh();
    let r = c * q.to_rotation_matrix().matrix() * c.transpose();
    let b = r[(2, 1)].clamp(-1.0, 1.0).asin();
    let (a, cc) = if b.cos().abs() > 1e-9 {
        ((-r[(0, 1)]).atan2(r[(1, 1)]), (-r[(2, 0)]).atan2(r[(2, 2)]))
    } else {
        // Gimbal lock: put the whole turn into Z.
        (r[(1, 0)].atan2(r[(0, 0)]), 0.0)
    };
    [a.to_degrees(), b.to_degrees(), cc.to_degrees()]
}

/// The BVH text of `frames` (the joints measured and placed in each) at
/// `fps`. The first frame with every joint measured (the matched T-pose) is
/// the rest pose and the first frame written; after it, each frame is
/// solved as [`Skeleton::solve`] says. Returns the text and the index of
/// the first exported frame.
pub fn write_bvh(frames: &[Observed], fps: f64) -> Result<(String, usize), ExportError> {
    if !(fps.is_finite() && fps > 0.0) {
        return Err(ExportError::FrameRate { fps });
    }
    let (first, rest) = frames
        .iter()
        .enumerate()
        .find_map(|(k, f)| f.measured.complete().map(|p| (k, p)))
        .ok_or(ExportError::NoCompleteFrame)?;
    // The joint centres from the measured joints alone.
    let measured: Vec<Partial> = frames[first..].iter().map(|f| f.measured).collect();
    let skeleton = Skeleton::fitted(&rest, &measured)?;
    let mut out = String::from("HIERARCHY\n");
    hierarchy(&skeleton, 0, 0, &mut out);
    let count = frames.len() - first;
    let _ = writeln!(out, "MOTION\nFrames: {count}\nFrame Time: {:.8}", 1.0 / fps);
    let mut previous: Option<Solved> = None;
    for f in &frames[first..] {
        let s = skeleton.solve(f, previous.as_ref());
        let root = cm(&s.root_m.coords);
        let mut line = format!("{:.4} {:.4} {:.4}", root.x, root.y, root.z);
        for q in &s.local {
            let [z, x, y] = zxy_degrees(q);
            let _ = write!(line, " {z:.4} {x:.4} {y:.4}");
        }
        out.push_str(&line);
        out.push('\n');
        previous = Some(s);
    }
    Ok((out, first))
}

fn hierarchy(skeleton: &Skeleton, i: usize, depth: usize, out: &mut String) {
    let pad = "  ".repeat(depth);
    let n = &NODES[i];
    let o = cm(&skeleton.offsets[i]);
    if n.parent.is_none() {
        let _ = writeln!(out, "{pad}ROOT {}", n.name);
    } else {
        let _ = writeln!(out, "{pad}JOINT {}", n.name);
    }
    let _ = writeln!(out, "{pad}{{");
    let _ = writeln!(out, "{pad}  OFFSET {:.4} {:.4} {:.4}", o.x, o.y, o.z);
    if n.parent.is_none() {
        let _ = writeln!(
            out,
            "{pad}  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
        );
    } else {
        let _ = writeln!(out, "{pad}  CHANNELS 3 Zrotation Xrotation Yrotation");
    }
    let children: Vec<usize> = (0..NODES.len())
        .filter(|&c| NODES[c].parent == Some(i))
        .collect();
    if children.is_empty() {
        // A short end segment along the last bone, so tools draw it.
        let end = skeleton.offsets[i]
            .try_normalize(1e-9)
            .map_or(Vector3::new(0.0, 5.0, 0.0), |d| cm(&(d * 0.05)));
        let _ = writeln!(out, "{pad}  End Site\n{pad}  {{");
        let _ = writeln!(
            out,
            "{pad}    OFFSET {:.4} {:.4} {:.4}",
            end.x, end.y, end.z
        );
        let _ = writeln!(out, "{pad}  }}");
    }
    for c in children {
        hierarchy(skeleton, c, depth + 1, out);
    }
    let _ = writeln!(out, "{pad}}}");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zxy_angles_round_trip() {
        for (a, b, c) in [
            (10.0f64, 20.0f64, 30.0f64),
            (-120.0, 45.0, 80.0),
            (170.0, -60.0, -5.0),
        ] {
            let (a, b, cc) = (a.to_radians(), b.to_radians(), c.to_radians());
            let rz = Matrix3::new(a.cos(), -a.sin(), 0.0, a.sin(), a.cos(), 0.0, 0.0, 0.0, 1.0);
            let rx = Matrix3::new(1.0, 0.0, 0.0, 0.0, b.cos(), -b.sin(), 0.0, b.sin(), b.cos());
            let ry = Matrix3::new(
                cc.cos(),
                0.0,
                cc.sin(),
                0.0,
                1.0,
                0.0,
                -cc.sin(),
                0.0,
                cc.cos(),
            );
            let r_bvh = rz * rx * ry;
            let c3 = to_bvh();
            let r_world = c3.transpose() * r_bvh * c3;
            let q = UnitQuaternion::from_rotation_matrix(
                &nalgebra::Rotation3::from_matrix_unchecked(r_world),
            );
            let [z, x, y] = zxy_degrees(&q);
            assert!((z - a.to_degrees()).abs() < 1e-6, "{z}");
            assert!((x - b.to_degrees()).abs() < 1e-6, "{x}");
            assert!((y - cc.to_degrees()).abs() < 1e-6, "{y}");
        }
    }
}
