//! The learned skeleton's file (`[skeleton] file`): written when the core
//! learns a skeleton at a match, read at start so a restarted beholder
//! re-acquires the actor without a T-pose. TOML, one `[[segment]]` per
//! learned segment: the two joints by name (`docs/design.md`'s names) and
//! the length in metres.

use std::path::Path;

use mimikry_body::{Joint, SEGMENTS, SegmentLengths};
use serde::{Deserialize, Serialize};

/// Shortest and longest plausible segment, metres.
const LENGTH_RANGE_M: (f64, f64) = (0.02, 1.5);

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    segment: Vec<Segment>,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Segment {
    /// A joint's name.
    from: String,
    /// The other joint's name.
    to: String,
    /// Marker to marker, metres.
    length_m: f64,
}

/// Writes `skeleton` to `path` (a temporary file renamed over it, so a
/// crash never leaves half a file); the error is the text for the Status.
pub(super) fn save(path: &Path, skeleton: &SegmentLengths) -> Result<(), String> {
    let file = File {
        segment: SEGMENTS
            .iter()
            .zip(skeleton.lengths)
            .map(|(s, length_m)| Segment {
                from: s.a.name().into(),
                to: s.b.name().into(),
                length_m,
            })
            .collect(),
    };
    let body = toml::to_string(&file).map_err(|e| format!("cannot write the skeleton: {e}"))?;
    let text = format!(
        "# The actor's skeleton as the beholder learned it at its last match:\n\
         # marker-to-marker lengths, metres. Read at start to re-acquire the\n\
         # actor without a T-pose; delete the file to forget the actor.\n\n{body}"
    );
    mimikry_daemon::write_replacing(path, &text)
        .map_err(|e| format!("cannot save the skeleton to {}: {e}", path.display()))
}

/// Reads the skeleton saved at `path`: `Ok(None)` when there is no file;
/// an error names the file and what is wrong in it.
pub(super) fn load(path: &Path) -> Result<Option<SegmentLengths>, String> {
    let text = match std::fs::read_to_string(path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(format!("cannot read {}: {e}", path.display())),
    };
    let bad = |reason: String| format!("{}: {reason}", path.display());
    let file: File = toml::from_str(&text).map_err(|e| bad(e.to_string()))?;
    let mut lengths = [f64::NAN; SEGMENTS.len()];
    for s in &file.segment {
        let joint = |name: &str| {
            Joint::from_name(name).ok_or_else(|| bad(format!("no joint is called {name:?}")))
        };
        let (a, b) = (joint(&s.from)?, joint(&s.to)?);
        let Some(i) = SEGMENTS.iter().position(|seg| seg.joins(a, b)) else {
            return Err(bad(format!("{} to {} is not a segment", s.from, s.to)));
        };
        if !(LENGTH_RANGE_M.0..=LENGTH_RANGE_M.1).contains(&s.length_m) {
            return Err(bad(format!(
                "{} to {}: length_m {} is not between {} and {} m",
                s.from, s.to, s.length_m, LENGTH_RANGE_M.0, LENGTH_RANGE_M.1
            )));
        }
        if !lengths[i].is_nan() {
            return Err(bad(format!("{} to {} is given twice", s.from, s.to)));
        }
        lengths[i] = s.length_m;
    }
    if let Some(i) = lengths.iter().position(|l| l.is_nan()) {
        let seg = SEGMENTS[i];
        return Err(bad(format!("no length for {} to {}", seg.a, seg.b)));
    }
    Ok(Some(SegmentLengths { lengths }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn skeleton() -> SegmentLengths {
        SegmentLengths {
            lengths: std::array::from_fn(|i| 0.1 + 0.03 * i as f64),
        }
    }

    #[test]
    fn a_saved_skeleton_reads_back() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("skeleton.toml");
        assert_eq!(load(&path), Ok(None));
        save(&path, &skeleton()).unwrap();
        assert_eq!(load(&path), Ok(Some(skeleton())));
        assert!(!dir.path().join("skeleton.toml.tmp").exists());
    }

    #[test]
    fn a_bad_file_is_named_with_what_is_wrong() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("skeleton.toml");
        save(&path, &skeleton()).unwrap();
        let good = std::fs::read_to_string(&path).unwrap();
        for (text, says) in [
            ("not toml [".to_string(), "skeleton.toml"),
            (good.replacen("left_elbow", "left_wing", 1), "left_wing"),
            (
                good.replacen("length_m = 0.1\n", "length_m = 7.0\n", 1),
                "7",
            ),
            (
                good.replacen("length_m = 0.1\n", "length_m = nan\n", 1),
                "NaN",
            ),
            (
                good.replacen("[[segment]]", "", 1).replacen(
                    "from = \"left_shoulder\"\nto = \"left_elbow\"\nlength_m = 0.1\n",
                    "",
                    1,
                ),
                "no length for left_shoulder to left_elbow",
            ),
            (
                good.replacen("to = \"left_elbow\"", "to = \"right_foot\"", 1),
                "not a segment",
            ),
        ] {
            std::fs::write(&path, &text).unwrap();
            let e = load(&path).unwrap_err();
            assert!(
                e.contains("skeleton.toml") && e.contains(says),
                "{e}\n{text}"
            );
        }
    }
}
