//! Marker detection on 8-bit grey frames (thesis chapter 5.2.6), as a pure
//! library: no IO, no clock.
//!
//! Binarise at the threshold, find connected components of bright pixels as
//! runs per row (8-connected), keep those of 1..500 px, measure each centre
//! as the brightness-weighted centroid above the local background (so the
//! blurred edges below the threshold count too), group centres that lie
//! closer than a couple of pixels, and turn the centres into world rays.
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

#![forbid(unsafe_code)]

use mimikry_geometry::{Camera, DistortedPx};
use wide::{i16x8, i32x4, u8x16};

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

/// A grey frame, row-major, one byte a pixel.
#[derive(Debug, Clone, Copy)]
pub struct Frame<'a> {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// width * height bytes.
    pub data: &'a [u8],
}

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

/// Bytes of the frame whose largest value is looked at together.
const BLOCK: usize = 256;
/// Rows scanned at least between two looks for finished components.
const LOOK_ROWS: u32 = 16;
/// Columns of one bright-pixel mask.
const WORD: usize = 64;

/// The largest value of each lane over a block's 16-byte pieces.
#[inline(always)]
fn lane_max<const N: usize>(block: &[u8; N]) -> u8x16 {
    let (lanes, _) = block.as_chunks::<16>();
    let mut m = u8x16::ZERO;
    for l in lanes {
        m = m.max(u8x16::new(*l));
    }
    m
}

/// Some lane of `m` at or above the threshold `tv`.
#[inline(always)]
fn any_bright(m: u8x16, tv: u8x16) -> bool {
    m.max(tv).simd_eq(m).to_bitmask() != 0
}

/// Bit i set where `chunk[i] >= t` (up to 64 pixels): 16 pixels compared
/// at once and their high bits gathered (pmaxub / pcmpeqb / pmovmskb on
/// x86, NEON on the Pi); a dark word costs one test.
fn bright_mask(chunk: &[u8], t: u8) -> u64 {
    if let Some(word) = chunk.first_chunk::<WORD>()
        && chunk.len() == WORD
    {
        let tv = u8x16::splat(t);
        if !any_bright(lane_max(word), tv) {
            return 0;
        }
        let (lanes, _) = word.as_chunks::<16>();
        lanes.iter().enumerate().fold(0u64, |m, (i, l)| {
            let v = u8x16::new(*l);
            m | (u64::from(v.max(tv).simd_eq(v).to_bitmask()) << (16 * i))
        })
    } else {
        chunk
            .iter()
            .take(WORD)
            .enumerate()
            .fold(0u64, |m, (i, &v)| m | (u64::from(v >= t) << i))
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

fn find(parent: &mut [u32], mut x: u32) -> u32 {
    while parent[x as usize] != x {
        let p = parent[x as usize];
        parent[x as usize] = parent[p as usize];
        x = p;
    }
    x
}

/// The floor of any detector: one pass that reads every pixel (returns the
/// brightest grey level). As fast as reading can be made here: 64 bytes a
/// step into four 16-lane maxima (a plain fold took 35 or 50 us on the
/// bench machine depending on where its loop landed; this one does not).
pub fn read_floor(frame: &Frame<'_>) -> u8 {
    let (steps, rest) = frame.data.as_chunks::<64>();
    let mut acc = [u8x16::ZERO; 4];
    for step in steps {
        let (lanes, _) = step.as_chunks::<16>();
        for (a, l) in acc.iter_mut().zip(lanes) {
            *a = a.max(u8x16::new(*l));
        }
    }
    let m = acc[0].max(acc[1]).max(acc[2].max(acc[3]));
    let lanes = m.to_array().into_iter().max().unwrap_or(0);
    rest.iter().fold(lanes, |m, &v| m.max(v))
}

impl Detector {
    /// A detector with empty buffers.
    pub fn new() -> Detector {
        Detector::default()
    }

    /// Finds the markers of `frame`.
    pub fn detect(
        &mut self,
        frame: &Frame<'_>,
        cfg: &DetectConfig,
    ) -> Result<&[Blob], DetectError> {
        let (w, h) = (frame.width as usize, frame.height as usize);
        if frame.data.len() != w * h {
            return Err(DetectError::FrameSize {
                width: frame.width,
                height: frame.height,
                len: frame.data.len(),
            });
        }
        self.prev_runs.clear();
        self.row_runs.clear();
        self.parent.clear();
        self.components.clear();
        self.pending.clear();
        self.found.clear();
        self.blobs.clear();
        (self.row, self.open, self.last_end, self.prev_from) = (None, None, 0, 0);
        self.due_after = cfg.margin_px.max(1) + 1;
        (self.next_due, self.next_look) = (u32::MAX, 0);
        let t = cfg.threshold.max(1);
        let tv = u8x16::splat(t);
        // Every pixel read once, block by block as the floor does; only a
        // bright block is looked at again.
        let (blocks, tail) = frame.data.as_chunks::<BLOCK>();
        for (k, block) in blocks.iter().enumerate() {
            if any_bright(lane_max(block), tv) {
                self.bright_span(frame, k * BLOCK, (k + 1) * BLOCK, t, cfg);
            }
        }
        if tail.iter().any(|&v| v >= t) {
            let start = blocks.len() * BLOCK;
            self.bright_span(frame, start, start + tail.len(), t, cfg);
        }
        self.end_row(frame);
        self.measure_finished(frame, cfg, None);
        let mut found = std::mem::take(&mut self.found);
        // In raster order of the components' first pixels, as found.
        found.sort_unstable_by_key(|f| f.5);
        // Group centres closer than the group distance (weighted means):
        // each centre in turn takes the later ones within the distance,
        // found through the centres sorted by x.
        let g = cfg.group_distance_px;
        let mut used = std::mem::take(&mut self.used);
        used.clear();
        used.resize(found.len(), false);
        let mut by_x = std::mem::take(&mut self.by_x);
        by_x.clear();
        by_x.extend(found.iter().enumerate().map(|(i, f)| (f.0, i)));
        by_x.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
        let mut group = std::mem::take(&mut self.group);
        for i in 0..found.len() {
            if used[i] {
                continue;
            }
            let (xi, yi) = (found[i].0, found[i].1);
            let from = by_x.partition_point(|e| e.0 <= xi - g);
            group.clear();
            group.extend(
                by_x[from..]
                    .iter()
                    .take_while(|e| e.0 < xi + g)
                    .map(|e| e.1)
                    .filter(|&j| {
                        let (dx, dy) = (found[j].0 - xi, found[j].1 - yi);
                        j > i && !used[j] && dx * dx + dy * dy < g * g
                    }),
            );
            group.sort_unstable();
            let (mut sx, mut sy, mut sw) = (xi * found[i].2, yi * found[i].2, found[i].2);
            let (mut area, mut isum) = (found[i].3, found[i].4 * found[i].3 as f32);
            for &j in &group {
                used[j] = true;
                sx += found[j].0 * found[j].2;
                sy += found[j].1 * found[j].2;
                sw += found[j].2;
                area += found[j].3;
                isum += found[j].4 * found[j].3 as f32;
            }
            self.blobs.push(Blob {
                centre: DistortedPx {
                    x: sx / sw,
                    y: sy / sw,
                },
                area_px: area,
                mean_intensity: isum / area as f32,
            });
        }
        self.used = used;
        self.by_x = by_x;
        self.group = group;
        self.found = found;
        Ok(&self.blobs)
    }

    /// The bright block of the frame's bytes `start..end`, row by row:
    /// its bright pixels as masks of up to 64 columns, their runs joined
    /// to the previous row's.
    #[cold]
    #[inline(never)]
    fn bright_span(
        &mut self,
        frame: &Frame<'_>,
        start: usize,
        end: usize,
        t: u8,
        cfg: &DetectConfig,
    ) {
        let w = frame.width as usize;
        let mut at = start;
        while at < end {
            let y = at / w;
            let row_start = y * w;
            let stop = (row_start + w).min(end) - row_start;
            self.enter_row(frame, y as u32, cfg);
            let row = &frame.data[row_start..row_start + w];
            let mut x = at - row_start;
            while x < stop {
                let n = (stop - x).min(WORD);
                let mask = bright_mask(&row[x..x + n], t);
                if mask != 0 {
                    self.take_runs(row, y as u32, x as u32, n as u32, mask);
                }
                x += n;
            }
            at = row_start + stop;
        }
    }

    /// Moves the scan to row `y`: the row before is finished, and so are
    /// the components it did not reach.
    fn enter_row(&mut self, frame: &Frame<'_>, y: u32, cfg: &DetectConfig) {
        match self.row {
            Some(r) if r == y => return,
            Some(r) => {
                self.end_row(frame);
                if r + 1 != y {
                    // A row without bright pixels between.
                    self.prev_runs.clear();
                }
            }
            None => {}
        }
        self.row = Some(y);
        if y >= self.next_due && y >= self.next_look {
            self.measure_finished(frame, cfg, Some(y));
            // In batches: a look at the pending ones costs more than the
            // rows they wait in cache.
            self.next_look = y + LOOK_ROWS;
        }
    }

    /// Closes the row being scanned: its open run ends, its runs become
    /// the previous row's.
    fn end_row(&mut self, frame: &Frame<'_>) {
        let Some(y) = self.row else { return };
        if let Some(x0) = self.open.take() {
            let w = frame.width as usize;
            let row = &frame.data[y as usize * w..(y as usize + 1) * w];
            self.add_run(row, y, x0, self.last_end);
        }
        std::mem::swap(&mut self.prev_runs, &mut self.row_runs);
        self.row_runs.clear();
        self.prev_from = 0;
    }

    /// The runs of one mask: bit i is column `x + i` of row `y`, `n`
    /// columns valid. A run open from the mask before goes on only if
    /// that mask ended right here.
    fn take_runs(&mut self, row: &[u8], y: u32, x: u32, n: u32, mask: u64) {
        if let Some(x0) = self.open
            && self.last_end != x
        {
            self.add_run(row, y, x0, self.last_end);
            self.open = None;
        }
        let valid = if n == 64 { u64::MAX } else { (1u64 << n) - 1 };
        let mut from = 0u32;
        loop {
            let candidates = match self.open {
                Some(_) => !mask & valid,
                None => mask,
            } & (u64::MAX << from);
            if candidates == 0 {
                break;
            }
            let j = candidates.trailing_zeros();
            match self.open {
                Some(x0) => {
                    self.add_run(row, y, x0, x + j);
                    self.open = None;
                }
                None => self.open = Some(x + j),
            }
            from = j;
        }
        self.last_end = x + n;
    }

    /// Measures the pending components that are finished and whose box has
    /// been read (rows before `read_to`, or all with `None`), while their
    /// rows are still in cache; merged labels are dropped.
    fn measure_finished(&mut self, frame: &Frame<'_>, cfg: &DetectConfig, read_to: Option<u32>) {
        let mut pending = std::mem::take(&mut self.pending);
        self.next_due = u32::MAX;
        pending.retain(|&l| {
            if self.parent[l as usize] != l {
                return false;
            }
            let c = &self.components[l as usize];
            let due = c.y_max + self.due_after;
            if let Some(end) = read_to
                && due > end
            {
                self.next_due = self.next_due.min(due);
                return true;
            }
            if (cfg.min_area_px..=cfg.max_area_px).contains(&c.area)
                && let Some((x, y, weight)) = centroid(frame, c, cfg.margin_px)
            {
                let mean = c.sum as f32 / c.area as f32;
                self.found.push((x, y, weight, c.area, mean, l));
            }
            false
        });
        self.pending = pending;
    }

    /// A new run `x0..x1` of `row` (row `y`), summed while the row is in
    /// cache and joined at once with the previous row's runs it touches
    /// (8-connected: columns overlapping with one pixel of slack). A run
    /// below exactly one run, the usual case, only adds to that label.
    fn add_run(&mut self, row: &[u8], y: u32, x0: u32, x1: u32) {
        let sum = row[x0 as usize..x1 as usize]
            .iter()
            .fold(0u64, |a, &v| a + u64::from(v));
        let mut label: Option<u32> = None;
        // The previous row's runs are sorted by column, and so are this
        // row's: the ones left of this run are left of the next one too.
        while self
            .prev_runs
            .get(self.prev_from)
            .is_some_and(|r| r.x1 < x0)
        {
            self.prev_from += 1;
        }
        for k in self.prev_from..self.prev_runs.len() {
            let r = self.prev_runs[k];
            if r.x0 > x1 {
                break;
            }
            let root = find(&mut self.parent, r.label);
            match label {
                None => label = Some(root),
                Some(l) if l != root => label = Some(self.union(l, root)),
                Some(_) => {}
            }
        }
        let run = Component {
            area: x1 - x0,
            sum,
            x_min: x0,
            x_max: x1 - 1,
            y_min: y,
            y_max: y,
        };
        let label = match label {
            Some(l) => {
                self.components[l as usize].absorb(&run);
                l
            }
            None => {
                let l = self.parent.len() as u32;
                self.parent.push(l);
                self.pending.push(l);
                self.next_due = self.next_due.min(y + self.due_after);
                self.components.push(run);
                l
            }
        };
        self.row_runs.push(Run { x0, x1, label });
    }

    /// Joins the components of roots `a` and `b` under the smaller label
    /// (the one first met in raster order); returns it.
    fn union(&mut self, a: u32, b: u32) -> u32 {
        let (keep, gone) = (a.min(b), a.max(b));
        self.parent[gone as usize] = keep;
        let g = self.components[gone as usize];
        self.components[keep as usize].absorb(&g);
        keep
    }
}

/// Brightness-weighted centroid above the local background: the component's
/// box grown by `margin` px; the background and its noise from the box's
/// border; weights = grey level above background + 2 noise sigmas. Returns
/// (x, y, total weight).
fn centroid(frame: &Frame<'_>, c: &Component, margin: u32) -> Option<(f64, f64, f64)> {
    let b = PixelBox {
        x0: c.x_min.saturating_sub(margin),
        y0: c.y_min.saturating_sub(margin),
        x1: (c.x_max + margin).min(frame.width - 1),
        y1: (c.y_max + margin).min(frame.height - 1),
    };
    let floor = background_floor(frame, &b);
    // Weights v - floor for v > floor, summed exactly in integers:
    // sum (v - floor) x = sum v x - floor sum x, and so on.
    let above = floor.floor().clamp(-1.0, 255.0) as i32; // v > floor <=> v > above
    let m = if above == 255 {
        Moments::default()
    } else {
        moments(frame, &b, (above + 1) as u8)
    };
    let sw = m.v as f64 - floor * m.n as f64;
    let sx = m.xv as f64 - floor * m.x as f64;
    let sy = m.yv as f64 - floor * m.y as f64;
    (sw > 0.0).then(|| (sx / sw, sy / sw, sw))
}

/// A pixel box, inclusive bounds.
#[derive(Debug, Clone, Copy)]
struct PixelBox {
    x0: u32,
    y0: u32,
    x1: u32,
    y1: u32,
}

/// Background + 2 sigmas of the box's border ring.
fn background_floor(frame: &Frame<'_>, b: &PixelBox) -> f64 {
    let w = frame.width as usize;
    let (x0, x1) = (b.x0 as usize, b.x1 as usize);
    let row = |y: u32| &frame.data[y as usize * w..y as usize * w + w];
    // Counts and sums in u32 (below 2^32 / 255 pixels), squares in u64.
    let (mut n, mut s, mut s2) = (0u32, 0u32, 0u64);
    for y in [b.y0, b.y1] {
        let (rs, rs2) = row_sums(row(y), x0, x1);
        s += rs;
        s2 += rs2;
        n += (x1 - x0 + 1) as u32;
    }
    for y in b.y0 + 1..b.y1 {
        let r = row(y);
        for v in [r[x0], r[x1]] {
            let v = u32::from(v);
            s += v;
            s2 += u64::from(v * v);
        }
        n += 2;
    }
    let (n, s, s2) = (f64::from(n), f64::from(s), s2 as f64);
    let bg = s / n;
    let sigma = (s2 / n - bg * bg).max(0.0).sqrt();
    bg + 2.0 * sigma
}

/// Lanes `lo..=hi` set (any bounds; those outside 0..16 are left out).
fn lanes_in(lo: isize, hi: isize) -> u8x16 {
    // Lanes from `a` on: a window into 16 zeros then 16 ones.
    const RAMP: [u8; 32] = {
        let mut r = [0u8; 32];
        let mut i = 16;
        while i < 32 {
            r[i] = 0xff;
            i += 1;
        }
        r
    };
    let from = |a: isize| {
        let a = a.clamp(0, 16) as usize;
        RAMP[16 - a..]
            .first_chunk::<16>()
            .map_or(u8x16::ZERO, |&l| u8x16::new(l))
    };
    from(lo) & !from(hi + 1)
}

/// Sum and sum of squares of `row[x0..=x1]`, 16 lanes at a time (the
/// squares through `pmaddwd`).
fn row_sums(row: &[u8], x0: usize, x1: usize) -> (u32, u64) {
    let w = row.len();
    let (mut s, mut s2) = (0u32, 0u64);
    let mut sx = x0;
    while sx <= x1 {
        let end = (sx + 15).min(x1);
        // The window stays inside the row; columns outside sx..=end are masked.
        let ws = sx.min(w.saturating_sub(16));
        let Some(&win) = row[ws..].first_chunk::<16>() else {
            for &v in &row[sx..=x1] {
                s += u32::from(v);
                s2 += u64::from(u32::from(v) * u32::from(v));
            }
            break;
        };
        let v = u8x16::new(win) & lanes_in((sx - ws) as isize, (end - ws) as isize);
        let (low, high) = (i16x8::from_u8x16_low(v), i16x8::from_u8x16_high(v));
        let squares = low.dot(low) + high.dot(high); // <= 4 * 255^2 a lane
        let sums = (low + high).dot(i16x8::splat(1));
        s += lane_sum(sums) as u32;
        s2 += lane_sum(squares) as u64;
        sx = end + 1;
    }
    (s, s2)
}

/// Sums over the pixels `v >= lo` of a box: count, sum v, and both
/// coordinates plain and weighted by v (pixel coordinates of the frame).
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
struct Moments {
    n: u64,
    v: u64,
    x: u64,
    y: u64,
    xv: u64,
    yv: u64,
}

/// [`Moments`] of a box: strips of one 16-lane vector for narrow boxes,
/// of two (32 columns) otherwise; see [`moments_in_strips`].
fn moments(frame: &Frame<'_>, b: &PixelBox, lo: u8) -> Moments {
    if b.x1 - b.x0 < 16 {
        moments_in_strips::<1>(frame, b, lo)
    } else {
        moments_in_strips::<2>(frame, b, lo)
    }
}

/// Rows summed in lanes at most before they are reduced: the running sums
/// of the per-column counts stay below 256 (22 * 23 / 2 = 253) and those of
/// the column sums below 65 536 (253 * 255).
const CHUNK_ROWS: u32 = 22;

/// Lane numbers, for sums weighted by column through `pmaddwd`.
const LANE: [i16x8; 2] = [
    i16x8::new([0, 1, 2, 3, 4, 5, 6, 7]),
    i16x8::new([8, 9, 10, 11, 12, 13, 14, 15]),
];

/// The sum of the four lanes.
fn lane_sum(v: i32x4) -> i64 {
    v.to_array().into_iter().map(i64::from).sum()
}

/// [`Moments`] of a box, `16 L` columns at a time and up to
/// [`CHUNK_ROWS`] rows: per column the count and sum of the kept pixels,
/// and the running sums of both over the rows, which give the moments in
/// y without a reduction per row (sum over rows of dy r = rows sum r - sum
/// of the running sums). Columns outside the box are dropped once, at the
/// end, and the sums weighted by column through `pmaddwd`. Frames narrower
/// than a strip take [`moments_plain`].
fn moments_in_strips<const L: usize>(frame: &Frame<'_>, b: &PixelBox, lo: u8) -> Moments {
    let w = frame.width as usize;
    let strip = 16 * L;
    if w < strip {
        return moments_plain(frame, b, lo);
    }
    let lo_v = u8x16::splat(lo);
    let ones = i16x8::splat(1);
    let mut m = Moments::default();
    let mut sx = b.x0 as usize;
    while sx <= b.x1 as usize {
        let end = (sx + strip - 1).min(b.x1 as usize); // last column of this strip
        // The window stays inside the row; columns outside sx..=end are dropped.
        let ws = sx.min(w - strip);
        let inside: [u8x16; L] = std::array::from_fn(|l| {
            let first = (ws + 16 * l) as isize;
            lanes_in(sx as isize - first, end as isize - first)
        });
        let mut y0 = b.y0;
        while y0 <= b.y1 {
            let y1 = (y0 + CHUNK_ROWS - 1).min(b.y1);
            let (mut cn, mut run_n) = ([u8x16::ZERO; L], [u8x16::ZERO; L]);
            // Column sums <= 22 * 255 fit i16; their running sums are u16
            // in i16 lanes (wrapping adds, read back as u16).
            let (mut cv, mut run_v) = ([[i16x8::ZERO; 2]; L], [[i16x8::ZERO; 2]; L]);
            for y in y0..=y1 {
                let at = y as usize * w + ws;
                let Some(row) = frame.data.get(at..at + strip) else {
                    return moments_plain(frame, b, lo);
                };
                let (lanes, _) = row.as_chunks::<16>();
                for l in 0..L {
                    let v = u8x16::new(lanes[l]);
                    let keep = v.max(lo_v).simd_eq(v);
                    cn[l] -= keep; // keep is 0xff, -1, where v >= lo
                    run_n[l] += cn[l];
                    let kept = v & keep;
                    cv[l][0] += i16x8::from_u8x16_low(kept);
                    cv[l][1] += i16x8::from_u8x16_high(kept);
                    run_v[l][0] += cv[l][0];
                    run_v[l][1] += cv[l][1];
                }
            }
            let rows = u64::from(y1 - y0 + 1);
            for l in 0..L {
                let keep = inside[l];
                let (c, rc) = (cn[l] & keep, run_n[l] & keep);
                let halves = [i16x8::from_u8x16_low(keep), i16x8::from_u8x16_high(keep)]
                    .map(|k| k.simd_eq(i16x8::splat(0xff)));
                let c = [i16x8::from_u8x16_low(c), i16x8::from_u8x16_high(c)];
                let rc = i16x8::from_u8x16_low(rc) + i16x8::from_u8x16_high(rc);
                let v = [cv[l][0] & halves[0], cv[l][1] & halves[1]];
                let rv = [run_v[l][0] & halves[0], run_v[l][1] & halves[1]];
                let first = (ws + 16 * l) as u64;
                let n = lane_sum((c[0] + c[1]).dot(ones)) as u64;
                let sum = lane_sum(v[0].dot(ones) + v[1].dot(ones)) as u64;
                let run_n = lane_sum(rc.dot(ones)) as u64;
                let run_v: u64 = rv
                    .iter()
                    .flat_map(|h| h.to_array())
                    .map(|x| u64::from(x as u16))
                    .sum();
                m.n += n;
                m.v += sum;
                m.x += first * n + lane_sum(c[0].dot(LANE[0]) + c[1].dot(LANE[1])) as u64;
                m.xv += first * sum + lane_sum(v[0].dot(LANE[0]) + v[1].dot(LANE[1])) as u64;
                m.y += u64::from(y0) * n + rows * n - run_n;
                m.yv += u64::from(y0) * sum + rows * sum - run_v;
            }
            y0 = y1 + 1;
        }
        sx = end + 1;
    }
    m
}

/// [`Moments`] pixel by pixel.
fn moments_plain(frame: &Frame<'_>, b: &PixelBox, lo: u8) -> Moments {
    let w = frame.width as usize;
    let mut m = Moments::default();
    for y in b.y0..=b.y1 {
        let row = &frame.data[y as usize * w..];
        for x in b.x0..=b.x1 {
            let v = row[x as usize];
            if v >= lo {
                let v = u64::from(v);
                m.n += 1;
                m.v += v;
                m.x += u64::from(x);
                m.y += u64::from(y);
                m.xv += v * u64::from(x);
                m.yv += v * u64::from(y);
            }
        }
    }
    m
}

/// World rays through the blobs' centres (for the Rays message). Blobs whose
/// pixel cannot be undistorted (outside any sane lens) are left out.
pub fn rays(camera: &Camera, blobs: &[Blob]) -> Vec<mimikry_protocol::Ray> {
    blobs
        .iter()
        .filter_map(|b| {
            let ray = camera.ray_in_world(b.centre).ok()?;
            Some(mimikry_protocol::Ray {
                origin_m: [ray.origin_m.x, ray.origin_m.y, ray.origin_m.z],
                direction: [ray.direction.x, ray.direction.y, ray.direction.z],
                distorted_px: [b.centre.x as f32, b.centre.y as f32],
                area_px: b.area_px,
                mean_intensity: b.mean_intensity,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_lane_wise_bright_mask_equals_the_plain_one() {
        let mut chunk = [0u8; 64];
        for t in 0..=255u8 {
            for seed in 0..8u32 {
                for (i, c) in chunk.iter_mut().enumerate() {
                    *c = ((i as u32 * 37 + seed * 101 + u32::from(t) * 7) % 256) as u8;
                }
                chunk[(seed as usize * 5) % 64] = t;
                chunk[(seed as usize * 11 + 3) % 64] = t.saturating_sub(1);
                for n in [64, 63, 17, 1] {
                    let plain = chunk[..n]
                        .iter()
                        .enumerate()
                        .fold(0u64, |m, (i, &v)| m | (u64::from(v >= t) << i));
                    assert_eq!(
                        bright_mask(&chunk[..n], t),
                        plain,
                        "t {t} seed {seed} n {n}"
                    );
                }
            }
            // A word dark but for its last pixel.
            let mut dark = [t.saturating_sub(1); 64];
            assert_eq!(bright_mask(&dark, t), u64::from(t == 0) * u64::MAX);
            dark[63] = t;
            assert_eq!(bright_mask(&dark, t) >> 63, 1);
        }
    }

    #[test]
    fn lane_ranges_and_row_sums_equal_the_plain_ones() {
        for lo in -3..20isize {
            for hi in -3..20isize {
                let plain: [u8; 16] = std::array::from_fn(|i| {
                    if (lo..=hi).contains(&(i as isize)) {
                        0xff
                    } else {
                        0
                    }
                });
                assert_eq!(lanes_in(lo, hi).to_array(), plain, "{lo}..={hi}");
            }
        }
        let row: Vec<u8> = (0..70u32).map(|i| (i * 97 % 256) as u8).collect();
        for w in [1, 15, 16, 17, 40, 70] {
            for x0 in 0..w {
                for x1 in x0..w {
                    let plain = row[x0..=x1].iter().fold((0u32, 0u64), |(s, s2), &v| {
                        (s + u32::from(v), s2 + u64::from(v) * u64::from(v))
                    });
                    assert_eq!(row_sums(&row[..w], x0, x1), plain, "w {w} {x0}..={x1}");
                }
            }
        }
    }

    proptest::proptest! {
        /// The strip-wise sums equal the pixel-by-pixel ones for any box
        /// (also at the right edge, on frames narrower than a strip and on
        /// boxes taller than the lanes allow).
        #[test]
        fn strip_moments_equal_the_plain_ones(
            w in 1u32..80,
            h in 1u32..300,
            seed in 0u64..u64::MAX,
            corners in proptest::array::uniform4(0.0f64..1.0),
            lo in 0u8..=255,
        ) {
            let mut state = seed | 1;
            let data: Vec<u8> = (0..w * h)
                .map(|_| {
                    state ^= state << 13;
                    state ^= state >> 7;
                    state ^= state << 17;
                    (state >> 56) as u8
                })
                .collect();
            let frame = Frame { width: w, height: h, data: &data };
            let at = |f: f64, n: u32| ((f * f64::from(n)) as u32).min(n - 1);
            let (xa, xb) = (at(corners[0], w), at(corners[1], w));
            let (ya, yb) = (at(corners[2], h), at(corners[3], h));
            let b = PixelBox { x0: xa.min(xb), x1: xa.max(xb), y0: ya.min(yb), y1: ya.max(yb) };
            proptest::prop_assert_eq!(moments(&frame, &b, lo), moments_plain(&frame, &b, lo));
        }
    }

    /// The blobs by a plain flood fill of the 8-connected bright pixels,
    /// in raster order of each component's first pixel, measured by the
    /// same centroid (no grouping).
    fn flood_fill_blobs(frame: &Frame<'_>, cfg: &DetectConfig) -> Vec<Blob> {
        let (w, h) = (frame.width as i64, frame.height as i64);
        let t = cfg.threshold.max(1);
        let mut seen = vec![false; frame.data.len()];
        let mut blobs = Vec::new();
        for start in 0..frame.data.len() {
            if seen[start] || frame.data[start] < t {
                continue;
            }
            seen[start] = true;
            let mut stack = vec![start];
            let (sx, sy) = ((start as i64 % w) as u32, (start as i64 / w) as u32);
            let mut c = Component {
                area: 0,
                sum: 0,
                x_min: sx,
                x_max: sx,
                y_min: sy,
                y_max: sy,
            };
            while let Some(i) = stack.pop() {
                let (x, y) = (i as i64 % w, i as i64 / w);
                c.absorb(&Component {
                    area: 1,
                    sum: u64::from(frame.data[i]),
                    x_min: x as u32,
                    x_max: x as u32,
                    y_min: y as u32,
                    y_max: y as u32,
                });
                for (dx, dy) in (-1..=1).flat_map(|dx| (-1..=1).map(move |dy| (dx, dy))) {
                    let (nx, ny) = (x + dx, y + dy);
                    let j = (ny * w + nx) as usize;
                    if (0..w).contains(&nx)
                        && (0..h).contains(&ny)
                        && !seen[j]
                        && frame.data[j] >= t
                    {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
            if (cfg.min_area_px..=cfg.max_area_px).contains(&c.area)
                && let Some((x, y, _)) = centroid(frame, &c, cfg.margin_px)
            {
                blobs.push(Blob {
                    centre: DistortedPx { x, y },
                    area_px: c.area,
                    mean_intensity: c.sum as f32 / c.area as f32,
                });
            }
        }
        blobs
    }

    proptest::proptest! {
        /// The block-wise scan finds exactly the flood fill's components,
        /// wherever blocks and masks cut rows (any width, blobs at the
        /// frame's edges and across block boundaries).
        #[test]
        fn the_scan_finds_the_flood_fills_components(
            w in 1u32..700,
            h in 1u32..24,
            seeds in proptest::collection::vec((0.0f64..1.0, 0.0f64..1.0, 0u32..9, 160u8..=255), 0..30),
            noise_seed in 0u64..u64::MAX,
        ) {
            let mut data = vec![0u8; (w * h) as usize];
            let mut state = noise_seed | 1;
            for v in data.iter_mut() {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                *v = (state >> 60) as u8 * 8; // dark noise, at most 120
            }
            for (fx, fy, r, v) in seeds {
                let (cx, cy) = ((fx * f64::from(w)) as i64, (fy * f64::from(h)) as i64);
                let r = i64::from(r);
                for y in (cy - r).max(0)..(cy + r + 1).min(i64::from(h)) {
                    for x in (cx - r).max(0)..(cx + r + 1).min(i64::from(w)) {
                        if (x - cx).pow(2) + (y - cy).pow(2) <= r * r {
                            data[(y * i64::from(w) + x) as usize] = v;
                        }
                    }
                }
            }
            let frame = Frame { width: w, height: h, data: &data };
            let cfg = DetectConfig { group_distance_px: 0.0, max_area_px: 60, ..DetectConfig::default() };
            let found = Detector::new().detect(&frame, &cfg).unwrap().to_vec();
            proptest::prop_assert_eq!(found, flood_fill_blobs(&frame, &cfg));
        }
    }

    fn frame(w: u32, h: u32, bright: &[(u32, u32, u8)]) -> Vec<u8> {
        let mut d = vec![10u8; (w * h) as usize];
        for &(x, y, v) in bright {
            d[(y * w + x) as usize] = v;
        }
        d
    }

    #[test]
    fn components_are_eight_connected_and_filtered_by_area() {
        // A diagonal pair (one blob), a lone pixel, and a 3x3 square.
        let data = frame(
            64,
            16,
            &[
                (2, 2, 200),
                (3, 3, 200),
                (40, 10, 250),
                (20, 5, 200),
                (21, 5, 200),
                (22, 5, 200),
                (20, 6, 200),
                (21, 6, 200),
                (22, 6, 200),
                (20, 7, 200),
                (21, 7, 200),
                (22, 7, 200),
            ],
        );
        let f = Frame {
            width: 64,
            height: 16,
            data: &data,
        };
        let mut d = Detector::new();
        let blobs = d
            .detect(
                &f,
                &DetectConfig {
                    group_distance_px: 0.5,
                    ..DetectConfig::default()
                },
            )
            .unwrap()
            .to_vec();
        assert_eq!(blobs.len(), 3, "{blobs:?}");
        let square = blobs.iter().find(|b| b.area_px == 9).unwrap();
        assert!((square.centre.x - 21.0).abs() < 1e-9 && (square.centre.y - 6.0).abs() < 1e-9);
        let blobs = d
            .detect(
                &f,
                &DetectConfig {
                    min_area_px: 2,
                    max_area_px: 5,
                    ..DetectConfig::default()
                },
            )
            .unwrap();
        assert_eq!(blobs.len(), 1);
        assert_eq!(blobs[0].area_px, 2);
    }

    #[test]
    fn runs_across_chunk_boundaries_and_row_ends() {
        let mut bright = Vec::new();
        for x in 28..70 {
            bright.push((x, 1, 220));
        }
        bright.push((99, 3, 220));
        let data = frame(100, 5, &bright);
        let f = Frame {
            width: 100,
            height: 5,
            data: &data,
        };
        let blobs = Detector::new()
            .detect(&f, &DetectConfig::default())
            .unwrap()
            .to_vec();
        assert_eq!(blobs.len(), 2);
        assert!(blobs.iter().any(|b| b.area_px == 42));
    }

    #[test]
    fn a_dark_row_between_separates_blobs_in_the_same_columns() {
        // Rows 2 and 4 are each inside one block of their own; row 3 is in
        // no bright block at all, so the scan never enters it.
        let data = frame(1000, 6, &[(500, 2, 200), (500, 4, 200)]);
        let f = Frame {
            width: 1000,
            height: 6,
            data: &data,
        };
        let cfg = DetectConfig {
            group_distance_px: 0.0,
            ..DetectConfig::default()
        };
        let blobs = Detector::new().detect(&f, &cfg).unwrap().to_vec();
        assert_eq!(blobs.len(), 2, "{blobs:?}");
        assert!(blobs.iter().all(|b| b.area_px == 1));
    }

    #[test]
    fn wrong_frame_size_is_an_error() {
        let data = vec![0u8; 10];
        let err = Detector::new()
            .detect(
                &Frame {
                    width: 4,
                    height: 4,
                    data: &data,
                },
                &DetectConfig::default(),
            )
            .unwrap_err();
        assert_eq!(err.to_string(), "frame of 4x4 needs 16 bytes, got 10");
    }

    #[test]
    fn floor_reads_every_pixel() {
        let data = frame(64, 64, &[(63, 63, 201)]);
        assert_eq!(
            read_floor(&Frame {
                width: 64,
                height: 64,
                data: &data
            }),
            201
        );
    }
}
