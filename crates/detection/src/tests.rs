//! The detector's tests: the SIMD pieces against plain code, the scan
//! against the flood-fill oracle, the moments against pixel-by-pixel sums.

use super::*;
use crate::moments::{PixelBox, lanes_in, moments, moments_plain, row_sums};
use crate::oracle::flood_fill_blobs;
use crate::scan::bright_mask;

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
        let frame = GreyView { width: w, height: h, data: &data };
        let at = |f: f64, n: u32| ((f * f64::from(n)) as u32).min(n - 1);
        let (xa, xb) = (at(corners[0], w), at(corners[1], w));
        let (ya, yb) = (at(corners[2], h), at(corners[3], h));
        let b = PixelBox { x0: xa.min(xb), x1: xa.max(xb), y0: ya.min(yb), y1: ya.max(yb) };
        proptest::prop_assert_eq!(moments(&frame, &b, lo), moments_plain(&frame, &b, lo));
    }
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
        let frame = GreyView { width: w, height: h, data: &data };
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
    let f = GreyView {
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
    let f = GreyView {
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
    let f = GreyView {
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
            &GreyView {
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
        read_floor(&GreyView {
            width: 64,
            height: 64,
            data: &data
        }),
        201
    );
}
