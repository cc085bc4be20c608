//! C3D (the biomechanics standard, <https://www.c3d.org>): the 13 labelled
//! points in millimetres at the capture rate, Intel byte order, float data.
//! A sample not measured in its frame is marked invalid as the format
//! defines it (residual word -1, coordinates 0).
//!
//! Written here rather than with the `c3dio` crate: its float-format writer
//! packs the residual word so that it can never be negative, i.e. it cannot
//! mark a sample invalid, and its writer needs every parameter group the
//! reader knows inserted by hand. The file is small and fixed: a header
//! block, the POINT, ANALOG and TRIAL groups, the frames.

use nalgebra::Point3;

use mimikry_body::{Joint, Partial};

use crate::ExportError;

const BLOCK: usize = 512;
/// Intel processor type in the parameter section.
const INTEL: u8 = 84;
/// |POINT:SCALE|: the residual's unit (mm); negative = float data.
const SCALE: f32 = -0.1;

/// One parameter's value.
enum Value {
    Int(i16),
    Float(f32),
    /// Characters, `dims` = [length, count...].
    Chars {
        dims: Vec<u8>,
        data: Vec<u8>,
    },
}

struct Group {
    name: &'static str,
    description: &'static str,
    parameters: Vec<(&'static str, &'static str, Value)>,
}

/// Fixed-width character array of `strings` (C3D stores them blank-padded).
fn char_array(strings: &[&str], width: usize) -> Value {
    let mut data = Vec::with_capacity(width * strings.len());
    for s in strings {
        let mut b: Vec<u8> = s.bytes().take(width).collect();
        b.resize(width, b' ');
        data.extend(b);
    }
    Value::Chars {
        dims: vec![width as u8, strings.len() as u8],
        data,
    }
}

fn push_record(out: &mut Vec<u8>, body: impl FnOnce(&mut Vec<u8>), last: bool) {
    // The offset field counts from its own first byte to the next record.
    let at = out.len();
    out.extend([0, 0]);
    body(out);
    let offset = if last { 0 } else { (out.len() - at) as u16 };
    out[at..at + 2].copy_from_slice(&offset.to_le_bytes());
}

fn parameter_section(groups: &[Group]) -> Vec<u8> {
    let mut out = vec![0x01, 0x50, 0, INTEL];
    let total: usize = groups.iter().map(|g| 1 + g.parameters.len()).sum();
    let mut written = 0;
    for (gi, g) in groups.iter().enumerate() {
        let id = (gi + 1) as i8;
        out.push(g.name.len() as u8);
        out.push((-id) as u8);
        out.extend(g.name.as_bytes());
        written += 1;
        push_record(
            &mut out,
            |o| {
                o.push(g.description.len() as u8);
                o.extend(g.description.as_bytes());
            },
            written == total,
        );
        for (name, description, value) in &g.parameters {
            out.push(name.len() as u8);
            out.push(id as u8);
            out.extend(name.as_bytes());
            written += 1;
            push_record(
                &mut out,
                |o| {
                    match value {
                        Value::Int(v) => {
                            o.extend([2u8, 0]);
                            o.extend(v.to_le_bytes());
                        }
                        Value::Float(v) => {
                            o.extend([4u8, 0]);
                            o.extend(v.to_le_bytes());
                        }
                        Value::Chars { dims, data } => {
                            o.push((-1i8) as u8);
                            o.push(dims.len() as u8);
                            o.extend(dims);
                            o.extend(data);
                        }
                    }
                    o.push(description.len() as u8);
                    o.extend(description.as_bytes());
                },
                written == total,
            );
        }
    }
    let blocks = out.len().div_ceil(BLOCK);
    out[2] = blocks as u8;
    out.resize(blocks * BLOCK, 0);
    out
}

/// The C3D file of a take: `labels` (at most 255, each up to 30 characters)
/// and, per frame, each point's position (world metres) or None when not
/// measured; `fps` frames per second.
pub fn write_c3d(labels: &[&str], frames: &[Partial], fps: f64) -> Result<Vec<u8>, ExportError> {
    if !(fps.is_finite() && fps > 0.0) {
        return Err(ExportError::FrameRate { fps });
    }
    if frames.is_empty() || frames.len() > usize::from(u16::MAX) {
        return Err(ExportError::FrameCount {
            frames: frames.len(),
        });
    }
    let n_points = labels.len();
    let groups = |data_start: i16| {
        vec![
            Group {
                name: "POINT",
                description: "3D points",
                parameters: vec![
                    ("USED", "number of points", Value::Int(n_points as i16)),
                    ("SCALE", "negative: float data", Value::Float(SCALE)),
                    ("RATE", "frames per second", Value::Float(fps as f32)),
                    ("DATA_START", "first data block", Value::Int(data_start)),
                    // FRAMES is a signed 16-bit word; longer takes say so as
                    // a float (as other writers do) and in the header.
                    (
                        "FRAMES",
                        "number of frames",
                        if frames.len() <= i16::MAX as usize {
                            Value::Int(frames.len() as i16)
                        } else {
                            Value::Float(frames.len() as f32)
                        },
                    ),
                    ("UNITS", "length unit", char_array(&["mm"], 4)),
                    (
                        "LABELS",
                        "joint names, Mimikry's order",
                        char_array(labels, 30),
                    ),
                    (
                        "DESCRIPTIONS",
                        "Mimikry joints",
                        char_array(&vec!["Mimikry joint"; n_points], 32),
                    ),
                ],
            },
            Group {
                name: "ANALOG",
                description: "analog data",
                parameters: vec![
                    ("USED", "number of channels", Value::Int(0)),
                    ("RATE", "samples per second", Value::Float(fps as f32)),
                ],
            },
            Group {
                name: "TRIAL",
                description: "trial",
                parameters: vec![("CAMERA_RATE", "frames per second", Value::Float(fps as f32))],
            },
        ]
    };
    // The parameter section's size does not depend on DATA_START's value.
    let data_start = 2 + parameter_section(&groups(0)).len() / BLOCK;
    let parameters = parameter_section(&groups(data_start as i16));

    let mut header = vec![0u8; BLOCK];
    let word =
        |h: &mut Vec<u8>, w: usize, v: u16| h[2 * (w - 1)..2 * w].copy_from_slice(&v.to_le_bytes());
    header[0] = 2;
    header[1] = 0x50;
    word(&mut header, 2, n_points as u16);
    word(&mut header, 3, 0);
    word(&mut header, 4, 1);
    word(&mut header, 5, frames.len() as u16);
    word(&mut header, 6, 10);
    header[12..16].copy_from_slice(&SCALE.to_le_bytes());
    word(&mut header, 9, data_start as u16);
    word(&mut header, 10, 0);
    header[20..24].copy_from_slice(&(fps as f32).to_le_bytes());

    let mut data = Vec::with_capacity(frames.len() * n_points * 16);
    for f in frames {
        for j in 0..n_points {
            match Joint::from_index(j).and_then(|joint| f[joint]) {
                Some(p) => {
                    let mm: Point3<f64> = p * 1000.0;
                    for v in [mm.x as f32, mm.y as f32, mm.z as f32, 0.0] {
                        data.extend(v.to_le_bytes());
                    }
                }
                None => {
                    for v in [0.0f32, 0.0, 0.0, -1.0] {
                        data.extend(v.to_le_bytes());
                    }
                }
            }
        }
    }
    data.resize(data.len().div_ceil(BLOCK) * BLOCK, 0);
    let mut out = header;
    out.extend(parameters);
    out.extend(data);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_layout_has_its_blocks_in_place() {
        let names: Vec<&str> = mimikry_protocol::JOINT_NAMES.to_vec();
        let p = Some(Point3::new(1.0, 2.0, 3.0));
        let mut f = Partial::from_fn(|_| p);
        f[Joint::LeftElbow] = None;
        let bytes = write_c3d(&names, &[f, Partial::from_fn(|_| None)], 60.0).unwrap();
        assert_eq!(bytes.len() % BLOCK, 0);
        assert_eq!((bytes[0], bytes[1]), (2, 0x50));
        let data_start = u16::from_le_bytes([bytes[16], bytes[17]]) as usize;
        assert_eq!(bytes[BLOCK + 3], INTEL);
        let sample = |frame: usize, point: usize, k: usize| {
            let at = (data_start - 1) * BLOCK + (frame * 13 + point) * 16 + 4 * k;
            f32::from_le_bytes([bytes[at], bytes[at + 1], bytes[at + 2], bytes[at + 3]])
        };
        assert_eq!(
            (sample(0, 0, 0), sample(0, 0, 2), sample(0, 0, 3)),
            (1000.0, 3000.0, 0.0)
        );
        assert_eq!(sample(0, 4, 3), -1.0);
        assert_eq!(sample(1, 12, 3), -1.0);
        assert!(matches!(
            write_c3d(&names, &[], 60.0),
            Err(ExportError::FrameCount { frames: 0 })
        ));
    }
}
