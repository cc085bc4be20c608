//! Measuring a finished component: the brightness-weighted centroid above
//! the local background, the moments summed in 16-lane strips.

use wide::{i16x8, i32x4, u8x16};

use crate::{Component, DetectConfig, Detector, GreyView};

impl Detector {
    /// Measures the pending components that are finished and whose box has
    /// been read (rows before `read_to`, or all with `None`), while their
    /// rows are still in cache; merged labels are dropped.
    pub(crate) fn measure_finished(
        &mut self,
        frame: &GreyView<'_>,
        cfg: &DetectConfig,
        read_to: Option<u32>,
    ) {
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
}

/// Brightness-weighted centroid above the local background: the component's
/// box grown by `margin` px; the background and its noise from the box's
/// border; weights = grey level above background + 2 noise sigmas. Returns
/// (x, y, total weight).
pub(crate) fn centroid(
    frame: &GreyView<'_>,
    c: &Component,
    margin: u32,
) -> Option<(f64, f64, f64)> {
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
pub(crate) struct PixelBox {
    pub(crate) x0: u32,
    pub(crate) y0: u32,
    pub(crate) x1: u32,
    pub(crate) y1: u32,
}

/// Background + 2 sigmas of the box's border ring.
pub(crate) fn background_floor(frame: &GreyView<'_>, b: &PixelBox) -> f64 {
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
pub(crate) fn lanes_in(lo: isize, hi: isize) -> u8x16 {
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
pub(crate) fn row_sums(row: &[u8], x0: usize, x1: usize) -> (u32, u64) {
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
pub(crate) struct Moments {
    n: u64,
    v: u64,
    x: u64,
    y: u64,
    xv: u64,
    yv: u64,
}

/// [`Moments`] of a box: strips of one 16-lane vector for narrow boxes,
/// of two (32 columns) otherwise; see [`moments_in_strips`].
pub(crate) fn moments(frame: &GreyView<'_>, b: &PixelBox, lo: u8) -> Moments {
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
pub(crate) fn moments_in_strips<const L: usize>(
    frame: &GreyView<'_>,
    b: &PixelBox,
    lo: u8,
) -> Moments {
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
pub(crate) fn moments_plain(frame: &GreyView<'_>, b: &PixelBox, lo: u8) -> Moments {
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
