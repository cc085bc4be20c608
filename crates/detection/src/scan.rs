//! The scan: the frame read once, front to back, in blocks whose largest
//! value is folded in 16-lane vectors; only a bright block is looked at
//! again, its bright pixels as 64-bit masks handed to the labelling.

use wide::u8x16;

use mimikry_geometry::DistortedPx;

use crate::{Blob, DetectConfig, DetectError, Detector, GreyView};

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
pub(crate) fn bright_mask(chunk: &[u8], t: u8) -> u64 {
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

/// The floor of any detector: one pass that reads every pixel (returns the
/// brightest grey level). As fast as reading can be made here: 64 bytes a
/// step into four 16-lane maxima (a plain fold took 35 or 50 us on the
/// bench machine depending on where its loop landed; this one does not).
pub fn read_floor(frame: &GreyView<'_>) -> u8 {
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
        frame: &GreyView<'_>,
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
        frame: &GreyView<'_>,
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
    fn enter_row(&mut self, frame: &GreyView<'_>, y: u32, cfg: &DetectConfig) {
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
    fn end_row(&mut self, frame: &GreyView<'_>) {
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
}
