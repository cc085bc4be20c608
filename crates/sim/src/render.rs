//! Image-level simulation: grey camera frames with markers, and chessboard
//! images (the floor target and intrinsic-calibration views), rendered per
//! pixel through the camera's distortion model.

use mimikry_geometry::{Camera, DistortedPx, GeometryError};
use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::detect::{apparent_radius_px, visible_markers};
use crate::occlusion::Body;
use crate::{Markers, SimError};

pub use mimikry_geometry::GreyImage;

/// How camera frames look.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameOptions {
    /// Dark background level, grey levels.
    pub background: f64,
    /// Sensor noise, grey levels (standard deviation).
    pub sensor_noise: f64,
    /// Amplitude of smooth ambient light, grey levels (0 = a dark studio).
    pub ambient: f64,
    /// Optical blur of the marker edges, pixels (standard deviation).
    pub blur_px: f64,
    /// Peak brightness of a marker before clipping (above 255 saturates).
    pub peak: f64,
}

impl Default for FrameOptions {
    /// A dark studio with IR lighting: background 12, noise 2, no ambient
    /// light, 0.7 px blur, markers slightly saturated.
    fn default() -> Self {
        FrameOptions {
            background: 12.0,
            sensor_noise: 2.0,
            ambient: 0.0,
            blur_px: 0.7,
            peak: 300.0,
        }
    }
}

/// The truth of one rendered marker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlobTruth {
    /// Which marker.
    pub marker: usize,
    /// True centre, distorted pixels.
    pub centre: DistortedPx,
    /// Disc area, pixels.
    pub area_px: f64,
    /// Mean brightness inside the disc, noise-free, grey levels.
    pub mean_intensity: f64,
}

/// Gaussian error function (Abramowitz & Stegun 7.1.26, |error| < 1.5e-7).
fn erf(x: f64) -> f64 {
    let t = 1.0 / (1.0 + 0.327_591_1 * x.abs());
    let y = 1.0
        - (((((1.061_405_429 * t - 1.453_152_027) * t) + 1.421_413_741) * t - 0.284_496_736) * t
            + 0.254_829_592)
            * t
            * (-x * x).exp();
    if x >= 0.0 { y } else { -y }
}

/// Renders what `camera` sees of `markers`: each visible marker a blurred
/// bright disc of its apparent size (2 cm spheres).
pub fn render_frame(
    camera: &Camera,
    markers: &Markers,
    body: &Body,
    options: &FrameOptions,
    rng: &mut ChaCha8Rng,
) -> (GreyImage, Vec<BlobTruth>) {
    let spots: Vec<(usize, DistortedPx, f64)> = visible_markers(camera, markers, body)
        .into_iter()
        .map(|(i, c, depth)| (i, c, apparent_radius_px(camera, depth)))
        .collect();
    render_spots(camera, &spots, options, rng)
}

/// Renders any number of 2 cm markers at `points` (world metres) as
/// `camera` sees them, without a body to hide them; a truth's `marker` is
/// the point's index.
pub fn render_points(
    camera: &Camera,
    points: &[Point3<f64>],
    options: &FrameOptions,
    rng: &mut ChaCha8Rng,
) -> (GreyImage, Vec<BlobTruth>) {
    let spots: Vec<(usize, DistortedPx, f64)> = camera
        .project_world_to_distorted_px(points)
        .into_iter()
        .enumerate()
        .filter_map(|(i, px)| {
            let px = px?;
            let depth = camera.camera_from_world_point(&points[i]).z;
            (depth > 0.1 && camera.intrinsics.contains(px))
                .then(|| (i, px, apparent_radius_px(camera, depth)))
        })
        .collect();
    render_spots(camera, &spots, options, rng)
}

/// Renders discs `(index, centre, radius in px)` on the camera's sensor.
fn render_spots(
    camera: &Camera,
    spots: &[(usize, DistortedPx, f64)],
    options: &FrameOptions,
    rng: &mut ChaCha8Rng,
) -> (GreyImage, Vec<BlobTruth>) {
    let (w, h) = (
        camera.intrinsics.width_px as usize,
        camera.intrinsics.height_px as usize,
    );
    // Sensor noise from a table of Gaussian samples read at a random offset
    // each frame: the same statistics as a fresh sample per pixel at the
    // cost of a copy (a fresh sample for each of 2 M pixels took most of a
    // frame's rendering time).
    let noise: Vec<f32> = match Normal::new(0.0, options.sensor_noise) {
        Ok(n) if options.sensor_noise > 0.0 => {
            (0..NOISE_TABLE_LEN).map(|_| n.sample(rng) as f32).collect()
        }
        _ => vec![0.0; NOISE_TABLE_LEN],
    };
    let offset = rng.random_range(0..NOISE_TABLE_LEN);
    let noise_at = |i: usize| f64::from(noise[(offset + i) % NOISE_TABLE_LEN]);
    let ambient = |x: usize, y: usize| {
        if options.ambient > 0.0 {
            options.ambient * (0.5 + 0.5 * (x as f64 / 310.0).sin() * (y as f64 / 270.0).cos())
        } else {
            0.0
        }
    };
    let grey = |v: f64| v.round().clamp(0.0, 255.0) as u8;
    let mut data = vec![0u8; w * h];
    if options.ambient > 0.0 {
        for (i, d) in data.iter_mut().enumerate() {
            *d = grey(options.background + ambient(i % w, i / w) + noise_at(i));
        }
    } else {
        // Background plus noise, quantised once, copied table-length at a time.
        let table: Vec<u8> = (0..NOISE_TABLE_LEN)
            .map(|k| grey(options.background + f64::from(noise[k])))
            .collect();
        let mut i = 0;
        while i < data.len() {
            let k = (offset + i) % NOISE_TABLE_LEN;
            let n = (NOISE_TABLE_LEN - k).min(data.len() - i);
            data[i..i + n].copy_from_slice(&table[k..k + n]);
            i += n;
        }
    }
    // The markers' light, added where it falls (overlapping discs add up).
    let mut light: std::collections::HashMap<usize, f64> = std::collections::HashMap::new();
    let mut truths = Vec::new();
    const SS: usize = 4;
    let sigma = options.blur_px.max(0.05);
    for &(marker, c, r) in spots {
        let reach = r + 4.0 * sigma + 1.0;
        let x0 = ((c.x - reach).floor().max(0.0)) as usize;
        let x1 = ((c.x + reach).ceil() as usize).min(w - 1);
        let y0 = ((c.y - reach).floor().max(0.0)) as usize;
        let y1 = ((c.y + reach).ceil() as usize).min(h - 1);
        let (mut inside_sum, mut inside_n) = (0.0, 0u32);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let mut acc = 0.0;
                for sy in 0..SS {
                    for sx in 0..SS {
                        let px = x as f64 - 0.5 + (sx as f64 + 0.5) / SS as f64;
                        let py = y as f64 - 0.5 + (sy as f64 + 0.5) / SS as f64;
                        let rho = (px - c.x).hypot(py - c.y);
                        acc += 0.5 * (1.0 - erf((rho - r) / (std::f64::consts::SQRT_2 * sigma)));
                    }
                }
                let v = options.peak * acc / (SS * SS) as f64;
                *light.entry(y * w + x).or_insert(0.0) += v;
                if (x as f64 - c.x).hypot(y as f64 - c.y) <= r {
                    inside_sum += (options.background + v).min(255.0);
                    inside_n += 1;
                }
            }
        }
        truths.push(BlobTruth {
            marker,
            centre: c,
            area_px: std::f64::consts::PI * r * r,
            mean_intensity: if inside_n > 0 {
                inside_sum / f64::from(inside_n)
            } else {
                (options.background + options.peak * 0.5).min(255.0)
            },
        });
    }
    for (&i, &v) in &light {
        data[i] = grey(options.background + ambient(i % w, i / w) + v + noise_at(i));
    }
    (
        GreyImage {
            width: w as u32,
            height: h as u32,
            data,
        },
        truths,
    )
}

/// Length of the sensor-noise table (a prime, so its repeats do not line
/// up with image rows).
const NOISE_TABLE_LEN: usize = 65_521;

/// A chessboard: `cols` x `rows` inner corners, squares of `square_m`.
/// Inner corner (i, j) is at (i, j) * square in the board frame; the square
/// between corners (0,0) and (1,1) is black and colours alternate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Board {
    /// Inner corners along the board's X axis.
    pub cols: u32,
    /// Inner corners along the board's Y axis.
    pub rows: u32,
    /// Square size, metres.
    pub square_m: f64,
}

impl Board {
    /// The floor target: 11 x 8 inner corners of 121 mm.
    pub const FLOOR: Board = Board {
        cols: 11,
        rows: 8,
        square_m: 0.121,
    };

    /// Parses `COLSxROWS`.
    pub fn parse(spec: &str, square_mm: f64) -> Result<Board, SimError> {
        let bad = |reason: String| SimError::Input {
            what: "--board".into(),
            reason,
        };
        let (c, r) = spec
            .split_once(['x', 'X'])
            .ok_or_else(|| bad(format!("expected COLSxROWS inner corners, got {spec:?}")))?;
        let parse = |s: &str| {
            s.trim()
                .parse::<u32>()
                .ok()
                .filter(|&n| (2..=100).contains(&n))
        };
        let (Some(cols), Some(rows)) = (parse(c), parse(r)) else {
            return Err(bad(format!(
                "expected COLSxROWS with 2..100 corners each, got {spec:?}"
            )));
        };
        if !(square_mm.is_finite() && square_mm > 0.0) {
            return Err(SimError::Input {
                what: "--square-mm".into(),
                reason: format!("must be positive, got {square_mm}"),
            });
        }
        Ok(Board {
            cols,
            rows,
            square_m: square_mm / 1000.0,
        })
    }

    /// The inner corners in the board frame, (i, j) with i fastest.
    pub fn corners(&self) -> Vec<(u32, u32, Point3<f64>)> {
        let mut v = Vec::new();
        for j in 0..self.rows {
            for i in 0..self.cols {
                v.push((
                    i,
                    j,
                    Point3::new(
                        f64::from(i) * self.square_m,
                        f64::from(j) * self.square_m,
                        0.0,
                    ),
                ));
            }
        }
        v
    }

    /// Region code at board-frame point (x, y): 0 floor, 1 white paper, 2 black.
    fn region(&self, x: f64, y: f64) -> u8 {
        let s = self.square_m;
        let margin = 0.5 * s;
        let (xmax, ymax) = (f64::from(self.cols) * s, f64::from(self.rows) * s);
        if !(x.is_finite() && y.is_finite())
            || x < -s - margin
            || y < -s - margin
            || x > xmax + margin
            || y > ymax + margin
        {
            return 0;
        }
        if x < -s || y < -s || x >= xmax || y >= ymax {
            return 1;
        }
        let (a, b) = ((x / s).floor() as i64, (y / s).floor() as i64);
        if (a + b).rem_euclid(2) == 0 { 2 } else { 1 }
    }
}

/// Grey levels of the board image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoardOptions {
    /// The floor around the paper.
    pub floor: f64,
    /// Above the horizon.
    pub sky: f64,
    /// White squares and margin.
    pub white: f64,
    /// Black squares.
    pub black: f64,
    /// Sensor noise, grey levels.
    pub sensor_noise: f64,
}

impl Default for BoardOptions {
    /// White LEDs on the floor target: paper 215, ink 25, floor 80.
    fn default() -> Self {
        BoardOptions {
            floor: 80.0,
            sky: 40.0,
            white: 215.0,
            black: 25.0,
            sensor_noise: 1.0,
        }
    }
}

/// Renders the board (lying in the world's z = 0 plane, board frame = world
/// frame) as `camera` sees it, anti-aliased with 8 x 8 samples in every pixel
/// an edge crosses.
pub fn render_board(
    camera: &Camera,
    board: &Board,
    options: &BoardOptions,
    rng: &mut ChaCha8Rng,
) -> Result<GreyImage, GeometryError> {
    let (w, h) = (
        camera.intrinsics.width_px as usize,
        camera.intrinsics.height_px as usize,
    );
    let (gw, gh) = (w + 1, h + 1);
    // Undistorted normalised coordinates at every pixel corner.
    let mut norm = vec![(0.0f64, 0.0f64); gw * gh];
    for gy in 0..gh {
        for gx in 0..gw {
            let n = camera.intrinsics.undistort(DistortedPx {
                x: gx as f64 - 0.5,
                y: gy as f64 - 0.5,
            })?;
            norm[gy * gw + gx] = (n.x, n.y);
        }
    }
    let rot = camera.world_from_camera().rotation.to_rotation_matrix();
    let centre = camera.centre_m();
    // Where the ray through normalised (x, y) meets z = 0: (x, y) on the
    // board, or None above the horizon.
    let hit = |x: f64, y: f64| -> Option<(f64, f64)> {
        let d = rot * Vector3::new(x, y, 1.0);
        if d.z.abs() < 1e-12 {
            return None;
        }
        let t = -centre.z / d.z;
        (t > 0.0).then(|| (centre.x + t * d.x, centre.y + t * d.y))
    };
    let region_at = |x: f64, y: f64| -> i16 {
        match hit(x, y) {
            Some((bx, by)) => i16::from(board.region(bx, by)),
            None => -1,
        }
    };
    let level = |r: i16| match r {
        -1 => options.sky,
        0 => options.floor,
        1 => options.white,
        _ => options.black,
    };
    let corner_region: Vec<i16> = norm.iter().map(|&(x, y)| region_at(x, y)).collect();
    let noise = (options.sensor_noise > 0.0)
        .then(|| Normal::new(0.0, options.sensor_noise).ok())
        .flatten();
    let mut data = vec![0u8; w * h];
    const SS: usize = 8;
    for y in 0..h {
        for x in 0..w {
            let c = [
                corner_region[y * gw + x],
                corner_region[y * gw + x + 1],
                corner_region[(y + 1) * gw + x],
                corner_region[(y + 1) * gw + x + 1],
            ];
            // Also compare squares, not only colours: a pixel spanning two
            // black squares at a corner is not uniform.
            let square = |gx: usize, gy: usize| {
                let (nx, ny) = norm[gy * gw + gx];
                hit(nx, ny).map(|(bx, by)| {
                    (
                        (bx / board.square_m).floor() as i64,
                        (by / board.square_m).floor() as i64,
                    )
                })
            };
            let uniform = c.iter().all(|&r| r == c[0])
                && (c[0] < 1 || {
                    let s = square(x, y);
                    s == square(x + 1, y) && s == square(x, y + 1) && s == square(x + 1, y + 1)
                });
            let mut v = if uniform {
                level(c[0])
            } else {
                let n00 = norm[y * gw + x];
                let n10 = norm[y * gw + x + 1];
                let n01 = norm[(y + 1) * gw + x];
                let n11 = norm[(y + 1) * gw + x + 1];
                let mut acc = 0.0;
                for sy in 0..SS {
                    let fy = (sy as f64 + 0.5) / SS as f64;
                    for sx in 0..SS {
                        let fx = (sx as f64 + 0.5) / SS as f64;
                        let bil = |a: f64, b: f64, c: f64, d: f64| {
                            a * (1.0 - fx) * (1.0 - fy)
                                + b * fx * (1.0 - fy)
                                + c * (1.0 - fx) * fy
                                + d * fx * fy
                        };
                        let nx = bil(n00.0, n10.0, n01.0, n11.0);
                        let ny = bil(n00.1, n10.1, n01.1, n11.1);
                        acc += level(region_at(nx, ny));
                    }
                }
                acc / (SS * SS) as f64
            };
            if let Some(n) = &noise {
                v += n.sample(rng);
            }
            data[y * w + x] = v.round().clamp(0.0, 255.0) as u8;
        }
    }
    Ok(GreyImage {
        width: w as u32,
        height: h as u32,
        data,
    })
}

/// A random pose of `camera` relative to `board` for intrinsic calibration:
/// the whole board in view (20 px margin), tilted up to 40 degrees, seen from
/// its front. Returns the camera with `world_from_camera` = board_from_camera.
pub fn random_board_view(camera: &Camera, board: &Board, rng: &mut ChaCha8Rng) -> Option<Camera> {
    let i = &camera.intrinsics;
    let size = f64::from(board.cols + 1).hypot(f64::from(board.rows + 1)) * board.square_m;
    let centre_b = Vector3::new(
        f64::from(board.cols - 1) * board.square_m / 2.0,
        f64::from(board.rows - 1) * board.square_m / 2.0,
        0.0,
    );
    for _ in 0..500 {
        // Board diagonal spans 35..85 % of the image width.
        let fraction = rng.random_range(0.35..0.85);
        let depth = size * i.fx / (fraction * f64::from(i.width_px));
        let half_w = 0.5 * f64::from(i.width_px) / i.fx * depth;
        let half_h = 0.5 * f64::from(i.height_px) / i.fy * depth;
        let p_c = Vector3::new(
            rng.random_range(-0.5..0.5) * half_w,
            rng.random_range(-0.5..0.5) * half_h,
            depth,
        );
        let tilt = 40f64.to_radians();
        let r_cb = Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
            * Rotation3::from_axis_angle(&Vector3::x_axis(), rng.random_range(-tilt..tilt))
            * Rotation3::from_axis_angle(&Vector3::y_axis(), rng.random_range(-tilt..tilt))
            * Rotation3::from_axis_angle(&Vector3::z_axis(), rng.random_range(-0.6..0.6));
        let t_cb = p_c - r_cb * centre_b;
        let camera_from_board = Isometry3::from_parts(
            Translation3::from(t_cb),
            UnitQuaternion::from_rotation_matrix(&r_cb),
        );
        let board_from_camera = camera_from_board.inverse();
        if board_from_camera.translation.vector.z <= 0.0 {
            continue;
        }
        let view = Camera::new(camera.name.clone(), *i, board_from_camera);
        let corners: Vec<Point3<f64>> = board.corners().iter().map(|c| c.2).collect();
        let all_in = view
            .project_world_to_distorted_px(&corners)
            .iter()
            .all(|px| {
                px.is_some_and(|p| {
                    p.x > 20.0
                        && p.y > 20.0
                        && p.x < f64::from(i.width_px) - 21.0
                        && p.y < f64::from(i.height_px) - 21.0
                })
            });
        if all_in {
            return Some(view);
        }
    }
    None
}
