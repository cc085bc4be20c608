//! The wand, and its markers found in one camera's blobs.

use mimikry_geometry::{DistortedPx, Intrinsics};
use nalgebra::{Point3, Unit, Vector2, Vector3};

use crate::CalibrationError;

/// A rigid wand: markers in a line at known, asymmetric distances.
#[derive(Debug, Clone, PartialEq)]
pub struct Wand {
    offsets_m: Vec<f64>,
}

/// How far a wand's markers, reversed, must lie from where they are (a
/// fraction of its length, the largest difference), so that each camera
/// can tell its ends apart.
pub const MIN_ASYMMETRY: f64 = 0.25;

/// The wand of the docs: markers 0, 150 and 500 mm along it.
pub const DEFAULT_WAND_MM: [f64; 3] = [0.0, 150.0, 500.0];

impl Wand {
    /// A wand with markers at `offsets_m` (metres along the wand from its
    /// first marker): at least three, the first at 0, strictly increasing,
    /// and asymmetric (reversed, the positions differ by at least 25 % of
    /// the length somewhere), so that each camera can tell its ends apart.
    pub fn new(offsets_m: Vec<f64>) -> Result<Wand, CalibrationError> {
        let bad = |reason: String| Err(CalibrationError::Wand { reason });
        if offsets_m == [0.0] {
            return Ok(Wand::single());
        }
        if offsets_m.len() < 3 {
            return bad(format!(
                "needs at least 3 markers to tell its ends apart (or one, a single marker at 0), got {}",
                offsets_m.len()
            ));
        }
        if let Some(v) = offsets_m.iter().find(|v| !v.is_finite()) {
            return bad(format!("marker offset {v} is not a number"));
        }
        if offsets_m[0] != 0.0 {
            return bad(format!(
                "the first marker's offset must be 0, got {} mm",
                offsets_m[0] * 1000.0
            ));
        }
        if let Some(w) = offsets_m.windows(2).find(|w| w[1] - w[0] < 0.01) {
            return bad(format!(
                "offsets must increase by at least 10 mm, got {} mm then {} mm",
                w[0] * 1000.0,
                w[1] * 1000.0
            ));
        }
        let wand = Wand { offsets_m };
        // `identify` tells the ends apart with 12 % of tolerance either way.
        if wand.asymmetry() < MIN_ASYMMETRY {
            return bad(format!(
                "markers at {:?} mm look too alike from either end (asymmetry {:.3}, needs {MIN_ASYMMETRY})",
                wand.offsets_mm(),
                wand.asymmetry()
            ));
        }
        Ok(wand)
    }

    /// The default wand ([`DEFAULT_WAND_MM`]).
    pub fn default_three() -> Wand {
        Wand {
            offsets_m: DEFAULT_WAND_MM.iter().map(|v| v / 1000.0).collect(),
        }
    }

    /// A single waved marker: no length, so the scale comes from the
    /// L-frame or the floor target's poses ([`crate::solve`]).
    pub fn single() -> Wand {
        Wand {
            offsets_m: vec![0.0],
        }
    }

    /// Whether this is a single marker rather than a rigid wand.
    pub fn is_single(&self) -> bool {
        self.offsets_m.len() == 1
    }

    /// Parses `0,150,500` (millimetres, as `--wand-mm` takes them; `0`: a
    /// single marker).
    pub fn from_mm_list(text: &str) -> Result<Wand, CalibrationError> {
        let offsets = text
            .split(',')
            .map(|s| {
                s.trim()
                    .parse::<f64>()
                    .map(|mm| mm / 1000.0)
                    .map_err(|e| CalibrationError::Wand {
                        reason: format!("{s:?} in {text:?} is not a number of millimetres: {e}"),
                    })
            })
            .collect::<Result<Vec<_>, _>>()?;
        Wand::new(offsets)
    }

    /// The markers' offsets along the wand, metres.
    pub fn offsets_m(&self) -> &[f64] {
        &self.offsets_m
    }

    /// The markers' offsets, millimetres.
    pub fn offsets_mm(&self) -> Vec<f64> {
        self.offsets_m.iter().map(|v| v * 1000.0).collect()
    }

    /// The distance of the first marker from the last, metres (0 for a
    /// single marker).
    pub fn length_m(&self) -> f64 {
        self.offsets_m[self.offsets_m.len() - 1]
    }

    /// The number of markers.
    pub fn len(&self) -> usize {
        self.offsets_m.len()
    }

    /// Always false: a wand has one marker or at least three.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The markers' positions for a wand whose first marker is at `first`
    /// and which points along `direction`.
    pub fn markers(&self, first: &Point3<f64>, direction: &Unit<Vector3<f64>>) -> Vec<Point3<f64>> {
        self.offsets_m
            .iter()
            .map(|s| first + direction.into_inner() * *s)
            .collect()
    }

    /// The markers' positions as fractions of the length.
    fn fractions(&self) -> impl Iterator<Item = f64> + '_ {
        self.offsets_m.iter().map(|s| s / self.length_m())
    }

    /// How far the reversed wand's fractions lie from the wand's (largest
    /// difference, a fraction of the length).
    fn asymmetry(&self) -> f64 {
        let forward: Vec<f64> = self.fractions().collect();
        forward
            .iter()
            .zip(forward.iter().rev())
            .map(|(f, r)| (f - (1.0 - r)).abs())
            .fold(0.0, f64::max)
    }
}

/// One camera's view of one wand sample, in the wand's marker order.
#[derive(Debug, Clone, PartialEq)]
pub struct WandView {
    /// The camera's index in the calibration's camera list.
    pub camera: usize,
    /// The markers' distorted pixels (as the spotter detected them).
    pub pixels: Vec<DistortedPx>,
    /// The markers undistorted with the camera's intrinsics, on the z = 1 plane.
    pub normalized: Vec<Vector2<f64>>,
}

/// The wand at one instant, seen by some of the cameras.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct WandSample {
    /// The views, at most one a camera.
    pub views: Vec<WandView>,
}

/// How strictly blobs must look like the wand.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IdentifyOptions {
    /// The largest distance of a marker from the line through the two
    /// outermost, pixels.
    pub line_tolerance_px: f64,
    /// The largest difference of a marker's position along the line from the
    /// wand's, a fraction of the length (perspective shifts the middle
    /// marker a little).
    pub position_tolerance: f64,
}

impl Default for IdentifyOptions {
    fn default() -> Self {
        IdentifyOptions {
            line_tolerance_px: 3.0,
            position_tolerance: 0.12,
        }
    }
}

/// Why a camera's blobs at one instant were not taken as the wand.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rejection {
    /// Not exactly as many blobs as the wand has markers.
    BlobCount,
    /// A blob could not be undistorted.
    Undistortion,
    /// The blobs are not on one line.
    NotALine,
    /// The blobs' spacing is not the wand's (or either end could be first).
    Spacing,
}

/// The wand's markers among `blobs` (one camera, one instant): exactly as
/// many blobs as markers, on one straight line after undistortion, spaced as
/// the wand's markers are, in either direction. Returns them in the wand's
/// order. A single marker is the one blob of a camera that sees one.
pub fn identify(
    camera: usize,
    intrinsics: &Intrinsics,
    blobs: &[DistortedPx],
    wand: &Wand,
    options: &IdentifyOptions,
) -> Result<WandView, Rejection> {
    if blobs.len() != wand.len() {
        return Err(Rejection::BlobCount);
    }
    if wand.is_single() {
        let n = intrinsics
            .undistort(blobs[0])
            .map_err(|_| Rejection::Undistortion)?;
        return Ok(WandView {
            camera,
            pixels: blobs.to_vec(),
            normalized: vec![Vector2::new(n.x, n.y)],
        });
    }
    let normalized = blobs
        .iter()
        .map(|px| {
            intrinsics
                .undistort(*px)
                .map(|n| Vector2::new(n.x, n.y))
                .map_err(|_| Rejection::Undistortion)
        })
        .collect::<Result<Vec<_>, _>>()?;
    // The two outermost blobs are the ends.
    let mut ends = (0, 1);
    let mut longest = -1.0;
    for i in 0..normalized.len() {
        for j in i + 1..normalized.len() {
            let d = (normalized[i] - normalized[j]).norm();
            if d > longest {
                longest = d;
                ends = (i, j);
            }
        }
    }
    if longest <= 0.0 {
        return Err(Rejection::NotALine);
    }
    let origin = normalized[ends.0];
    let along = (normalized[ends.1] - origin) / longest;
    let across = Vector2::new(-along.y, along.x);
    let focal = intrinsics.fx.max(intrinsics.fy);
    let mut positions: Vec<(f64, usize)> = Vec::with_capacity(normalized.len());
    for (i, n) in normalized.iter().enumerate() {
        let v = n - origin;
        if v.dot(&across).abs() * focal > options.line_tolerance_px {
            return Err(Rejection::NotALine);
        }
        positions.push((v.dot(&along) / longest, i));
    }
    positions.sort_by(|a, b| a.0.total_cmp(&b.0));
    let fractions: Vec<f64> = wand.fractions().collect();
    let forward = positions
        .iter()
        .zip(&fractions)
        .map(|((p, _), f)| (p - f).abs())
        .fold(0.0, f64::max);
    let reverse = positions
        .iter()
        .rev()
        .zip(&fractions)
        .map(|((p, _), f)| (1.0 - p - f).abs())
        .fold(0.0, f64::max);
    let (best, other) = (forward.min(reverse), forward.max(reverse));
    if best > options.position_tolerance || other - best < options.position_tolerance {
        return Err(Rejection::Spacing);
    }
    let order: Vec<usize> = if forward <= reverse {
        positions.iter().map(|(_, i)| *i).collect()
    } else {
        positions.iter().rev().map(|(_, i)| *i).collect()
    };
    Ok(WandView {
        camera,
        pixels: order.iter().map(|&i| blobs[i]).collect(),
        normalized: order.iter().map(|&i| normalized[i]).collect(),
    })
}

/// How many instants' camera views were not taken as the wand, by reason.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Rejections {
    /// Not as many blobs as markers (the wand partly hidden, stray reflections).
    pub blob_count: usize,
    /// A blob could not be undistorted.
    pub undistortion: usize,
    /// The blobs are not on a line.
    pub not_a_line: usize,
    /// The blobs are not spaced as the wand's markers.
    pub spacing: usize,
    /// Instants left with fewer than two cameras' views (not a sample).
    pub too_few_views: usize,
}

impl Rejections {
    /// Counts one view rejected for `r`.
    pub fn count(&mut self, r: Rejection) {
        match r {
            Rejection::BlobCount => self.blob_count += 1,
            Rejection::Undistortion => self.undistortion += 1,
            Rejection::NotALine => self.not_a_line += 1,
            Rejection::Spacing => self.spacing += 1,
        }
    }
}

/// Wand samples from each instant's blobs, one entry a camera (`None` or
/// empty: that camera saw nothing then), undistorted with `intrinsics[camera]`; an
/// instant becomes a sample when at least two cameras saw the wand.
pub fn samples_from_blobs(
    intrinsics: &[Intrinsics],
    instants: impl IntoIterator<Item = Vec<Option<Vec<DistortedPx>>>>,
    wand: &Wand,
    options: &IdentifyOptions,
) -> (Vec<WandSample>, Rejections) {
    let mut samples = Vec::new();
    let mut rejections = Rejections::default();
    for cameras in instants {
        let mut sample = WandSample::default();
        for (camera, (blobs, k)) in cameras.iter().zip(intrinsics).enumerate() {
            // Nothing seen is no rejection (the wand out of view, hidden).
            let Some(blobs) = blobs.as_ref().filter(|b| !b.is_empty()) else {
                continue;
            };
            match identify(camera, k, blobs, wand, options) {
                Ok(view) => sample.views.push(view),
                Err(r) => rejections.count(r),
            }
        }
        if sample.views.len() >= 2 {
            samples.push(sample);
        } else {
            rejections.too_few_views += 1;
        }
    }
    (samples, rejections)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pinhole() -> Intrinsics {
        Intrinsics {
            width_px: 1640,
            height_px: 1232,
            fx: 1355.0,
            fy: 1355.0,
            cx: 819.5,
            cy: 615.5,
            distortion: [0.0; 5],
        }
    }

    fn px(x: f64, y: f64) -> DistortedPx {
        DistortedPx { x, y }
    }

    #[test]
    fn the_wand_is_found_in_either_direction_and_in_any_blob_order() {
        let wand = Wand::default_three();
        let k = pinhole();
        let options = IdentifyOptions::default();
        // Marker 0 at x = 100, 150 mm -> 130, 500 mm -> 200 (fractions 0, 0.3, 1).
        let blobs = [px(200.0, 50.0), px(100.0, 50.0), px(130.0, 50.0)];
        let view = identify(3, &k, &blobs, &wand, &options).expect("a wand");
        assert_eq!(view.camera, 3);
        assert_eq!(view.pixels, vec![blobs[1], blobs[2], blobs[0]]);
        // Reversed: marker 0 at the right.
        let blobs = [px(100.0, 80.0), px(170.0, 80.0), px(200.0, 80.0)];
        let view = identify(0, &k, &blobs, &wand, &options).expect("a wand");
        assert_eq!(view.pixels, vec![blobs[2], blobs[1], blobs[0]]);
    }

    #[test]
    fn blobs_unlike_the_wand_are_rejected_with_the_reason() {
        let wand = Wand::default_three();
        let k = pinhole();
        let o = IdentifyOptions::default();
        let two = [px(100.0, 50.0), px(200.0, 50.0)];
        assert_eq!(identify(0, &k, &two, &wand, &o), Err(Rejection::BlobCount));
        let bent = [px(100.0, 50.0), px(130.0, 60.0), px(200.0, 50.0)];
        assert_eq!(identify(0, &k, &bent, &wand, &o), Err(Rejection::NotALine));
        let even = [px(100.0, 50.0), px(150.0, 50.0), px(200.0, 50.0)];
        assert_eq!(identify(0, &k, &even, &wand, &o), Err(Rejection::Spacing));
    }

    #[test]
    fn a_wand_must_have_three_increasing_asymmetric_markers() {
        assert!(Wand::from_mm_list("0,150,500").is_ok());
        for bad in [
            "0,500",
            "0,250,500",
            "0,200,500",
            "10,150,500",
            "0,500,150",
            "0,x,500",
        ] {
            let err = Wand::from_mm_list(bad).expect_err(bad);
            assert!(matches!(err, CalibrationError::Wand { .. }), "{bad}: {err}");
        }
        let wand = Wand::from_mm_list("0, 150, 500").expect("wand");
        assert_eq!(wand.offsets_mm(), vec![0.0, 150.0, 500.0]);
        assert!((wand.length_m() - 0.5).abs() < 1e-12);
        assert!(!wand.is_single());
    }

    #[test]
    fn a_single_marker_is_its_cameras_one_blob() {
        let single = Wand::from_mm_list("0").expect("a single marker");
        assert!(single.is_single());
        assert_eq!((single.len(), single.length_m()), (1, 0.0));
        for bad in ["5", "0,0"] {
            assert!(Wand::from_mm_list(bad).is_err(), "{bad}");
        }
        let k = pinhole();
        let o = IdentifyOptions::default();
        let view = identify(2, &k, &[px(819.5, 615.5)], &single, &o).expect("one blob");
        assert_eq!(view.pixels, vec![px(819.5, 615.5)]);
        assert!(view.normalized[0].norm() < 1e-9);
        let two = [px(100.0, 50.0), px(200.0, 50.0)];
        assert_eq!(
            identify(2, &k, &two, &single, &o),
            Err(Rejection::BlobCount)
        );
    }
}
