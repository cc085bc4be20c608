//! A recorded calibration take, split: first the L-frame lying still on the
//! floor, then the wave.

use mimikry_geometry::{DistortedPx, Intrinsics};
use nalgebra::Vector2;

use crate::world::LFrameView;

/// Each camera's blobs at one instant (`None`: it sent nothing).
pub type Instant = Vec<Option<Vec<DistortedPx>>>;

/// A take split into the L-frame stretch and the wave.
#[derive(Debug, Clone, PartialEq)]
pub struct Split {
    /// Each camera's three L-frame blobs averaged over the stretch (`None`
    /// for a camera that did not see all three still).
    pub l_frame_px: Vec<Option<Vec<DistortedPx>>>,
    /// Instants in the L-frame stretch.
    pub l_frame_instants: usize,
    /// The instants after it.
    pub wave: Vec<Instant>,
}

/// Blobs of the L-frame move less than this between instants, pixels.
pub const STILL_PX: f64 = 2.0;

/// Splits `instants` where the L-frame stops lying still: the cameras that
/// see exactly three blobs in the first instant are the L-frame's; the
/// stretch lasts while at least half of them see the same three blobs
/// (each within [`STILL_PX`] of where it first was), and each camera's
/// blobs are averaged over the instants it saw them so. Fewer than two
/// such cameras: no stretch, everything is wave.
pub fn split_l_frame(mut instants: Vec<Instant>) -> Split {
    let cameras = instants.first().map_or(0, Vec::len);
    let reference: Vec<Option<Vec<DistortedPx>>> = instants
        .first()
        .map(|first| {
            first
                .iter()
                .map(|b| b.as_ref().filter(|b| b.len() == 3).cloned())
                .collect()
        })
        .unwrap_or_default();
    let watched = reference.iter().filter(|r| r.is_some()).count();
    let mut sums: Vec<(Vec<Vector2<f64>>, usize)> = vec![(vec![Vector2::zeros(); 3], 0); cameras];
    let mut end = 0;
    if watched >= 2 {
        for instant in &instants {
            let mut still = 0;
            let mut matched: Vec<Option<Vec<Vector2<f64>>>> = vec![None; cameras];
            for (c, (r, seen)) in reference.iter().zip(instant).enumerate() {
                let (Some(r), Some(seen)) = (r, seen) else {
                    continue;
                };
                if seen.len() != 3 {
                    continue;
                }
                let nearest: Option<Vec<Vector2<f64>>> = r
                    .iter()
                    .map(|p| {
                        seen.iter()
                            .map(|q| Vector2::new(q.x, q.y))
                            .find(|q| (q - Vector2::new(p.x, p.y)).norm() <= STILL_PX)
                    })
                    .collect();
                if let Some(m) = nearest {
                    still += 1;
                    matched[c] = Some(m);
                }
            }
            if 2 * still < watched {
                break;
            }
            for (sum, m) in sums.iter_mut().zip(matched) {
                if let Some(m) = m {
                    for (s, p) in sum.0.iter_mut().zip(m) {
                        *s += p;
                    }
                    sum.1 += 1;
                }
            }
            end += 1;
        }
    }
    let l_frame_px = sums
        .into_iter()
        .map(|(sum, n)| {
            (n > 0).then(|| {
                sum.iter()
                    .map(|s| DistortedPx {
                        x: s.x / n as f64,
                        y: s.y / n as f64,
                    })
                    .collect()
            })
        })
        .collect();
    let wave = instants.split_off(end);
    Split {
        l_frame_px,
        l_frame_instants: end,
        wave,
    }
}

/// The L-frame's blobs undistorted for the solve; a camera whose blobs do
/// not undistort is left out.
pub fn l_frame_views(
    intrinsics: &[Intrinsics],
    l_frame_px: &[Option<Vec<DistortedPx>>],
) -> Vec<LFrameView> {
    l_frame_px
        .iter()
        .zip(intrinsics)
        .enumerate()
        .filter_map(|(camera, (px, k))| {
            let pixels = px.as_ref()?.clone();
            let normalized = pixels
                .iter()
                .map(|p| k.undistort(*p).ok().map(|n| Vector2::new(n.x, n.y)))
                .collect::<Option<Vec<_>>>()?;
            Some(LFrameView {
                camera,
                pixels,
                normalized,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn px(x: f64, y: f64) -> DistortedPx {
        DistortedPx { x, y }
    }

    #[test]
    fn the_still_stretch_is_averaged_and_the_rest_is_the_wave() {
        let l = |d: f64| Some(vec![px(10.0 + d, 10.0), px(50.0, 12.0 - d), px(12.0, 40.0)]);
        let wand = Some(vec![px(300.0, 300.0), px(330.0, 300.0), px(400.0, 300.0)]);
        let mut instants = vec![
            vec![l(0.0), l(0.0), None],
            vec![l(0.4), l(-0.4), None],
            // One camera blinks: the other still sees the L-frame.
            vec![l(0.2), None, None],
            vec![Some(vec![]), Some(vec![]), None],
        ];
        instants.extend((0..5).map(|_| vec![wand.clone(), wand.clone(), wand.clone()]));
        let split = split_l_frame(instants);
        assert_eq!(split.l_frame_instants, 3);
        assert_eq!(split.wave.len(), 6);
        let first = split.l_frame_px[0].as_ref().expect("camera 0 saw it");
        assert!((first[0].x - 10.2).abs() < 1e-12, "{first:?}");
        let second = split.l_frame_px[1].as_ref().expect("camera 1 saw it");
        assert!(
            (second[0].x - 9.8).abs() < 1e-12 && (second[1].y - 12.2).abs() < 1e-12,
            "{second:?}"
        );
        assert_eq!(split.l_frame_px[2], None);
    }

    #[test]
    fn without_an_l_frame_first_everything_is_the_wave() {
        let wand = Some(vec![px(300.0, 300.0), px(330.0, 300.0), px(400.0, 300.0)]);
        let instants = vec![vec![wand.clone(), None], vec![wand.clone(), wand.clone()]];
        let split = split_l_frame(instants);
        assert_eq!(split.l_frame_instants, 0);
        assert_eq!(split.wave.len(), 2);
        assert!(split.l_frame_px.iter().all(Option::is_none));
    }
}
