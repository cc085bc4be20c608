//! The test oracle: the blobs by a plain flood fill, to check the block
//! scan and its labelling against.

use mimikry_geometry::DistortedPx;

use crate::moments::centroid;
use crate::{Blob, Component, DetectConfig, GreyView};

/// The blobs by a plain flood fill of the 8-connected bright pixels,
/// in raster order of each component's first pixel, measured by the
/// same centroid (no grouping).
pub(crate) fn flood_fill_blobs(frame: &GreyView<'_>, cfg: &DetectConfig) -> Vec<Blob> {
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
                if (0..w).contains(&nx) && (0..h).contains(&ny) && !seen[j] && frame.data[j] >= t {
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
