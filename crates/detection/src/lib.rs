//! Marker detection on 8-bit grey frames (thesis chapter 5.2.6), as a pure
//! library: no IO, no clock.
//!
//! Binarise at the threshold, find connected components of bright pixels as
//! runs per row (8-connected), keep those of 1..500 px, measure each centre
//! as the brightness-weighted centroid above the local background (so the
//! blurred edges below the threshold count too), group centres that lie
//! closer than a couple of pixels (the spotter turns the centres into
//! world rays).
//!
//! Written for speed: the frame is 2 MB and almost all of it is dark. It is
//! read once, front to back, in blocks of 256 bytes whose largest value is
//! folded in 16-lane vectors (through `wide`: SSE2 on x86, NEON on the Pi)
//! exactly as the read floor does; a dark block costs nothing more. Only a
//! bright block is looked at again, while it is in L1: its bright pixels as
//! 64-bit masks, whose runs are read off with `trailing_zeros` and joined
//! to the previous row's at once; each component's sums live at its
//! union-find root, and a finished component is measured while its rows are
//! still in cache. A [`Detector`] keeps its buffers between frames.
//!
//! By stage: `scan.rs` (the block scan and the read floor), `label.rs`
//! (runs and union-find), `moments.rs` (background, centroid, moments),
//! `oracle.rs` (the flood fill the tests check the scan against).

#![forbid(unsafe_code)]

use mimikry_geometry::DistortedPx;

mod label;
mod moments;
#[cfg(test)]
mod oracle;
mod scan;
#[cfg(test)]
mod tests;

pub use scan::read_floor;

/// Detection settings (the thesis's values are the defaults).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DetectConfig {
    /// Pixels at or above this grey level are bright (thesis: about 160).
    pub threshold: u8,
    /// Smallest blob, bright pixels.
    pub min_area_px: u32,
    /// Largest blob, bright pixels.
    pub max_area_px: u32,
    /// Centres closer than this are one marker, pixels.
    pub group_distance_px: f64,
    /// Border around a blob searched for its faint edge and background, pixels.
    pub margin_px: u32,
}

impl Default for DetectConfig {
    /// Threshold 160, 1..500 px, group within 2 px, 3 px margin.
    fn default() -> Self {
        DetectConfig {
            threshold: 160,
            min_area_px: 1,
            max_area_px: 500,
            group_distance_px: 2.0,
            margin_px: 3,
        }
    }
}

/// A grey frame, row-major, one byte a pixel (the workspace's one image
/// type, from the geometry crate).
pub use mimikry_geometry::GreyView;

/// Why a frame cannot be searched.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DetectError {
    /// The buffer does not hold width x height bytes.
    #[error("frame of {width}x{height} needs {} bytes, got {len}", *width as u64 * *height as u64)]
    FrameSize {
        /// Claimed width.
        width: u32,
        /// Claimed height.
        height: u32,
        /// Bytes present.
        len: usize,
    },
}

/// One detected marker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Blob {
    /// Centre in the distorted image, pixels (origin at the centre of the
    /// top-left pixel).
    pub centre: DistortedPx,
    /// Bright pixels.
    pub area_px: u32,
    /// Mean grey level of the bright pixels.
    pub mean_intensity: f32,
}

/// A run of bright pixels in one row: columns `x0..x1`, and its label.
#[derive(Debug, Clone, Copy)]
struct Run {
    x0: u32,
    x1: u32,
    label: u32,
}

/// Per-component sums.
#[derive(Debug, Clone, Copy)]
struct Component {
    area: u32,
    sum: u64,
    x_min: u32,
    x_max: u32,
    y_min: u32,
    y_max: u32,
}

impl Component {
    /// Adds `other`'s pixels (a run, or a component being merged).
    fn absorb(&mut self, other: &Component) {
        self.area += other.area;
        self.sum += other.sum;
        self.x_min = self.x_min.min(other.x_min);
        self.x_max = self.x_max.max(other.x_max);
        self.y_min = self.y_min.min(other.y_min);
        self.y_max = self.y_max.max(other.y_max);
    }
}

/// A reusable detector (keeps its buffers between frames).
#[derive(Debug, Default, Clone)]
pub struct Detector {
    /// Measured centres: (x, y, weight, area, mean intensity, label).
    found: Vec<(f64, f64, f64, u32, f32, u32)>,
    /// Labels whose component is not measured yet, the first row at which
    /// one of them may be finished, how many rows after its last one a
    /// component is (its box's margin read, no run below it), and the
    /// first row at which the pending ones are looked at again.
    pending: Vec<u32>,
    next_due: u32,
    due_after: u32,
    next_look: u32,
    used: Vec<bool>,
    by_x: Vec<(f64, usize)>,
    group: Vec<usize>,
    /// The row being scanned (`None` before the first bright pixel), its
    /// open run's first column and where its last mask ended.
    row: Option<u32>,
    open: Option<u32>,
    last_end: u32,
    /// The previous row's runs and this row's, left to right, and the
    /// first of the previous row's that the next run can touch.
    prev_runs: Vec<Run>,
    row_runs: Vec<Run>,
    prev_from: usize,
    /// Union-find over the labels; a root's sums are its component's.
    parent: Vec<u32>,
    components: Vec<Component>,
    blobs: Vec<Blob>,
}
