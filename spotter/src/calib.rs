//! Intrinsic calibration and pose estimation through OpenCV (thesis 5.2.4
//! and 5.2.5): `findChessboardCorners`, `cornerSubPix`, `calibrateCamera`,
//! `solvePnP`, `Rodrigues`.
//!
//! The floor target fixes the world frame (docs/design.md): inner corner (i, j)
//! at (i, j) x square, Z up, the square between corners (0,0) and (1,1)
//! black. OpenCV may report the corners in either of the board's reading
//! directions; the order is resolved from the square colours and the
//! handedness of the solution, so every camera finds the same origin.

use mimikry_geometry::GreyView;
use mimikry_geometry::Intrinsics;
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use opencv::core::{self, Mat, Point2f, Point3f, Size, TermCriteria, Vector};
use opencv::prelude::*;
use opencv::{calib3d, imgproc};

/// Errors of calibration and pose estimation.
#[derive(Debug, thiserror::Error)]
pub enum CalibError {
    /// A board spec like `11x8` is malformed.
    #[error("--board: expected COLSxROWS inner corners (both 2..=64), got {spec:?}")]
    BoardSpec {
        /// What was given.
        spec: String,
    },
    /// The square size is not a positive length.
    #[error("--square-mm: expected a positive length in millimetres, got {value}")]
    SquareSize {
        /// What was given.
        value: f64,
    },
    /// The chessboard is not in the image.
    #[error("board of {cols}x{rows} inner corners not found in the image")]
    BoardNotFound {
        /// Inner corners along the board's rows.
        cols: u32,
        /// Inner corners along the board's columns.
        rows: u32,
    },
    /// Fewer usable views than calibration needs.
    #[error("{found} views with the board found; calibration needs at least {needed}")]
    TooFewViews {
        /// Views found.
        found: usize,
        /// Views needed.
        needed: usize,
    },
    /// The image does not match the intrinsics.
    #[error(
        "image is {width}x{height} px but the intrinsics are for {expected_width}x{expected_height}"
    )]
    ImageSize {
        /// Image width.
        width: u32,
        /// Image height.
        height: u32,
        /// Intrinsics' width.
        expected_width: u32,
        /// Intrinsics' height.
        expected_height: u32,
    },
    /// No consistent pose (degenerate view, mirrored or singular solution).
    #[error("no valid pose: {reason}")]
    Pose {
        /// Why.
        reason: String,
    },
    /// The board's corners do not fit one lens: the photos are of another
    /// board than the one given.
    #[error(
        "RMS reprojection error {rms_px:.3} px over {views} views is above the limit of \
         {limit_px} px: are the photos of a {board} board with {square_mm} mm squares \
         (--board COLSxROWS inner corners, --square-mm)? Nothing written \
         (--max-rms-px raises the limit)"
    )]
    ReprojectionTooLarge {
        /// The calibration's RMS reprojection error, pixels.
        rms_px: f64,
        /// The limit, pixels.
        limit_px: f64,
        /// Views calibrated from.
        views: usize,
        /// The board given, inner corners, e.g. `9x6`.
        board: String,
        /// Its square side given, millimetres.
        square_mm: f64,
    },
    /// The reprojection limit given is not a positive number of pixels.
    #[error("--max-rms-px: expected a positive number of pixels, got {value}")]
    RmsLimit {
        /// What was given.
        value: f64,
    },
    /// OpenCV itself failed.
    #[error("OpenCV {call}: {reason}")]
    OpenCv {
        /// Which function.
        call: &'static str,
        /// OpenCV's message.
        reason: String,
    },
}

fn cv<T>(call: &'static str, r: opencv::Result<T>) -> Result<T, CalibError> {
    r.map_err(|e| CalibError::OpenCv {
        call,
        reason: e.message,
    })
}

/// A chessboard: inner corners and square size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoardSpec {
    /// Inner corners along a row (the world X axis for the floor target).
    pub cols: u32,
    /// Inner corners along a column (world Y).
    pub rows: u32,
    /// Square side, millimetres.
    pub square_mm: f64,
}

impl BoardSpec {
    /// The floor target: 11 x 8 inner corners of 121 mm.
    pub const FLOOR: BoardSpec = BoardSpec {
        cols: 11,
        rows: 8,
        square_mm: 121.0,
    };

    /// Parses `COLSxROWS` with the square size in millimetres.
    pub fn parse(spec: &str, square_mm: f64) -> Result<BoardSpec, CalibError> {
        let bad = || CalibError::BoardSpec {
            spec: spec.to_string(),
        };
        let (c, r) = spec.split_once(['x', 'X']).ok_or_else(bad)?;
        let cols: u32 = c.trim().parse().map_err(|_| bad())?;
        let rows: u32 = r.trim().parse().map_err(|_| bad())?;
        if !(2..=64).contains(&cols) || !(2..=64).contains(&rows) {
            return Err(bad());
        }
        if !(square_mm.is_finite() && square_mm > 0.0) {
            return Err(CalibError::SquareSize { value: square_mm });
        }
        Ok(BoardSpec {
            cols,
            rows,
            square_mm,
        })
    }

    /// `COLSxROWS`.
    pub fn name(&self) -> String {
        format!("{}x{}", self.cols, self.rows)
    }

    fn size(&self) -> Size {
        Size::new(self.cols as i32, self.rows as i32)
    }

    /// Corner (i, j) in the board frame, millimetres, in OpenCV's order
    /// (row by row).
    fn object_points_mm(&self) -> Vector<Point3f> {
        let s = self.square_mm as f32;
        (0..self.rows)
            .flat_map(|j| {
                (0..self.cols).map(move |i| Point3f::new(i as f32 * s, j as f32 * s, 0.0))
            })
            .collect()
    }
}

fn mat<'a>(image: &GreyView<'a>) -> Result<opencv::boxed_ref::BoxedRef<'a, Mat>, CalibError> {
    cv(
        "Mat::new_rows_cols_with_data",
        Mat::new_rows_cols_with_data(image.height as i32, image.width as i32, image.data),
    )
}

/// Mean grey level of the 5 x 5 pixels around `p` (clamped to the image).
fn mean_around(image: &GreyView<'_>, p: [f32; 2]) -> f64 {
    let (w, h) = (image.width as i64, image.height as i64);
    let (cx, cy) = (p[0].round() as i64, p[1].round() as i64);
    let mut sum = 0u64;
    let mut n = 0u64;
    for y in (cy - 2).max(0)..=(cy + 2).min(h - 1) {
        for x in (cx - 2).max(0)..=(cx + 2).min(w - 1) {
            sum += u64::from(image.data[(y * w + x) as usize]);
            n += 1;
        }
    }
    if n == 0 { 0.0 } else { sum as f64 / n as f64 }
}

/// The thesis's sub-pixel refinement: EPS + COUNT (30000, 0.01).
fn refine_criteria() -> Result<TermCriteria, CalibError> {
    cv(
        "TermCriteria::new",
        TermCriteria::new(
            core::TermCriteria_Type::COUNT as i32 + core::TermCriteria_Type::EPS as i32,
            30000,
            0.01,
        ),
    )
}

/// Widest image `findChessboardCorners` searches at full size; wider ones
/// are searched at half size first (the search's cost grows steeply with
/// the image, and on a 1640 px frame a view it cannot resolve can take
/// minutes), and the corners are then refined at full size.
const MAX_SEARCH_WIDTH: u32 = 1000;

fn corner_search(
    image: &impl core::ToInputArray,
    board: &BoardSpec,
) -> Result<Option<Vector<Point2f>>, CalibError> {
    let mut corners = Vector::<Point2f>::new();
    let flags = calib3d::CALIB_CB_ADAPTIVE_THRESH
        | calib3d::CALIB_CB_NORMALIZE_IMAGE
        | calib3d::CALIB_CB_FAST_CHECK;
    let found = cv(
        "findChessboardCorners",
        calib3d::find_chessboard_corners(image, board.size(), &mut corners, flags),
    )?;
    if found && corners.len() == (board.cols * board.rows) as usize {
        return Ok(Some(corners));
    }
    // OpenCV's newer sector-based detector finds steeply tilted boards the
    // classic one misses, in bounded time.
    let mut corners = Vector::<Point2f>::new();
    let found = cv(
        "findChessboardCornersSB",
        calib3d::find_chessboard_corners_sb(
            image,
            board.size(),
            &mut corners,
            calib3d::CALIB_CB_NORMALIZE_IMAGE,
        ),
    )?;
    Ok((found && corners.len() == (board.cols * board.rows) as usize).then_some(corners))
}

/// The half side of the refinement window (`cornerSubPix`'s `winSize`):
/// the thesis's 11 (a 23 px window) where the squares are large, less
/// where a steep or distant view makes them small, so the window never
/// reaches the next corner (it would pull the corner towards it: 3 px
/// reprojection error on a 1280x720 view from 3.5 m away).
fn refine_half_window(corners: &Vector<Point2f>, cols: usize) -> i32 {
    let c: Vec<Point2f> = corners.iter().collect();
    let d = |a: Point2f, b: Point2f| (a.x - b.x).hypot(a.y - b.y);
    let mut nearest = f32::INFINITY;
    for k in 0..c.len() {
        if (k + 1) % cols != 0 && k + 1 < c.len() {
            nearest = nearest.min(d(c[k], c[k + 1]));
        }
        if k + cols < c.len() {
            nearest = nearest.min(d(c[k], c[k + cols]));
        }
    }
    ((nearest / 2.0 - 1.0).floor() as i32).clamp(2, 11)
}

/// Finds the board's inner corners with sub-pixel refinement (the thesis's
/// `cornerSubPix`), in OpenCV's order; `None` when the board is not
/// (completely) in view.
pub fn find_corners(
    image: &GreyView<'_>,
    board: &BoardSpec,
) -> Result<Option<Vec<[f32; 2]>>, CalibError> {
    let mat = mat(image)?;
    let corners = if image.width > MAX_SEARCH_WIDTH {
        let mut half = Mat::default();
        cv(
            "resize",
            imgproc::resize(
                &mat,
                &mut half,
                Size::new(image.width as i32 / 2, image.height as i32 / 2),
                0.0,
                0.0,
                imgproc::INTER_AREA,
            ),
        )?;
        corner_search(&half, board)?.map(|c| {
            // Half-size pixel centres sit at 2x + 0.5 in the full image.
            c.iter()
                .map(|p| Point2f::new(p.x * 2.0 + 0.5, p.y * 2.0 + 0.5))
                .collect::<Vector<Point2f>>()
        })
    } else {
        corner_search(&mat, board)?
    };
    let Some(mut corners) = corners else {
        return Ok(None);
    };
    let half = refine_half_window(&corners, board.cols as usize);
    cv(
        "cornerSubPix",
        imgproc::corner_sub_pix(
            &mat,
            &mut corners,
            Size::new(half, half),
            Size::new(-1, -1),
            refine_criteria()?,
        ),
    )?;
    Ok(Some(corners.iter().map(|p| [p.x, p.y]).collect()))
}

/// The result of intrinsic calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// The camera's intrinsics.
    pub intrinsics: Intrinsics,
    /// RMS reprojection error over all views, pixels.
    pub rms_px: f64,
    /// RMS reprojection error of each view, pixels, in the order given.
    pub per_view_rms_px: Vec<f64>,
}

/// Fewest views `calibrate` accepts.
pub const MIN_VIEWS: usize = 3;

/// Largest RMS reprojection error an intrinsic calibration may have,
/// pixels (the limit a pose from the floor target is held to,
/// [`MAX_POSE_RMS_PX`]): the right board gives 0.1 to 0.5 px (OpenCV's own
/// photos 0.25 px, the virtual camera's renders less); photos of another
/// board than `--board` says give 9 to 36 px.
pub const MAX_INTRINSICS_RMS_PX: f64 = MAX_POSE_RMS_PX;

impl Calibration {
    /// The calibration, if its RMS reprojection error is within `limit_px`;
    /// else the error naming both and the `board` the corners were taken for.
    pub fn within(self, board: &BoardSpec, limit_px: f64) -> Result<Calibration, CalibError> {
        if !(limit_px.is_finite() && limit_px > 0.0) {
            return Err(CalibError::RmsLimit { value: limit_px });
        }
        if self.rms_px.is_finite() && self.rms_px <= limit_px {
            return Ok(self);
        }
        Err(CalibError::ReprojectionTooLarge {
            rms_px: self.rms_px,
            limit_px,
            views: self.per_view_rms_px.len(),
            board: board.name(),
            square_mm: board.square_mm,
        })
    }
}

/// `calibrateCamera` over the corners of several views of `board`.
pub fn calibrate<V: AsRef<[[f32; 2]]>>(
    views: &[V],
    board: &BoardSpec,
    width: u32,
    height: u32,
) -> Result<Calibration, CalibError> {
    if views.len() < MIN_VIEWS {
        return Err(CalibError::TooFewViews {
            found: views.len(),
            needed: MIN_VIEWS,
        });
    }
    let object = board.object_points_mm();
    let object_points: Vector<Vector<Point3f>> = views.iter().map(|_| object.clone()).collect();
    let image_points: Vector<Vector<Point2f>> = views
        .iter()
        .map(|v| {
            v.as_ref()
                .iter()
                .map(|p| Point2f::new(p[0], p[1]))
                .collect()
        })
        .collect();
    let mut camera_matrix = Mat::default();
    let mut dist = Mat::default();
    let mut rvecs = Vector::<Mat>::new();
    let mut tvecs = Vector::<Mat>::new();
    let mut std_in = Mat::default();
    let mut std_ex = Mat::default();
    let mut per_view = Mat::default();
    let criteria = cv(
        "TermCriteria::new",
        TermCriteria::new(
            core::TermCriteria_Type::COUNT as i32 + core::TermCriteria_Type::EPS as i32,
            30,
            f64::EPSILON,
        ),
    )?;
    let rms = cv(
        "calibrateCamera",
        calib3d::calibrate_camera_extended(
            &object_points,
            &image_points,
            Size::new(width as i32, height as i32),
            &mut camera_matrix,
            &mut dist,
            &mut rvecs,
            &mut tvecs,
            &mut std_in,
            &mut std_ex,
            &mut per_view,
            0,
            criteria,
        ),
    )?;
    let k = |r: i32, c: i32| cv("Mat::at_2d", camera_matrix.at_2d::<f64>(r, c).copied());
    let mut d = [0.0; 5];
    for (i, v) in d.iter_mut().enumerate() {
        *v = cv("Mat::at", dist.at::<f64>(i as i32).copied())?;
    }
    let per_view_rms_px = (0..per_view.rows())
        .map(|i| cv("Mat::at", per_view.at::<f64>(i).copied()))
        .collect::<Result<Vec<_>, _>>()?;
    let intrinsics = Intrinsics {
        width_px: width,
        height_px: height,
        fx: k(0, 0)?,
        fy: k(1, 1)?,
        cx: k(0, 2)?,
        cy: k(1, 2)?,
        distortion: d,
    };
    intrinsics
        .validate("calibration result")
        .map_err(|e| CalibError::Pose {
            reason: e.to_string(),
        })?;
    Ok(Calibration {
        intrinsics,
        rms_px: rms,
        per_view_rms_px,
    })
}

/// A camera pose found from the floor target.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseEstimate {
    /// Camera to world, metres (camera frame as OpenCV's).
    pub world_from_camera: Isometry3<f64>,
    /// RMS reprojection error of the corners, pixels.
    pub rms_px: f64,
}

fn camera_matrix(i: &Intrinsics) -> Result<Mat, CalibError> {
    cv(
        "Mat::from_slice_2d",
        Mat::from_slice_2d(&[[i.fx, 0.0, i.cx], [0.0, i.fy, i.cy], [0.0, 0.0, 1.0]]),
    )
}

fn dist_coeffs(i: &Intrinsics) -> Result<Mat, CalibError> {
    cv(
        "Mat::from_slice",
        Mat::from_slice(&i.distortion).and_then(|m| m.try_clone()),
    )
}

/// The corner orders OpenCV can report for the same board: as it is, turned
/// by 180 degrees, and either mirror image. Returns index maps from the
/// board's (i, j) order to OpenCV's.
fn candidate_orders(cols: usize, rows: usize) -> [Vec<usize>; 4] {
    let map = |f: &dyn Fn(usize, usize) -> (usize, usize)| -> Vec<usize> {
        (0..rows)
            .flat_map(|j| (0..cols).map(move |i| (i, j)))
            .map(|(i, j)| {
                let (a, b) = f(i, j);
                b * cols + a
            })
            .collect()
    };
    [
        map(&|i, j| (i, j)),
        map(&|i, j| (cols - 1 - i, rows - 1 - j)),
        map(&|i, j| (cols - 1 - i, j)),
        map(&|i, j| (i, rows - 1 - j)),
    ]
}

/// Whether the square between corners (0,0) and (1,1) of `order` is darker
/// than its neighbour between (1,0) and (2,1): the floor target's origin.
fn origin_square_is_black(
    image: &GreyView<'_>,
    corners: &[[f32; 2]],
    order: &[usize],
    cols: usize,
) -> bool {
    let c = |i: usize, j: usize| corners[order[j * cols + i]];
    let centre = |a: [f32; 2], b: [f32; 2], d: [f32; 2], e: [f32; 2]| {
        [
            (a[0] + b[0] + d[0] + e[0]) / 4.0,
            (a[1] + b[1] + d[1] + e[1]) / 4.0,
        ]
    };
    let origin = centre(c(0, 0), c(1, 0), c(0, 1), c(1, 1));
    let next = centre(c(1, 0), c(2, 0), c(1, 1), c(2, 1));
    mean_around(image, origin) < mean_around(image, next)
}

fn solve(
    object: &Vector<Point3f>,
    image_points: &Vector<Point2f>,
    k: &Mat,
    d: &Mat,
) -> Result<Option<(Isometry3<f64>, f64)>, CalibError> {
    let mut rvec = Mat::default();
    let mut tvec = Mat::default();
    let ok = cv(
        "solvePnP",
        calib3d::solve_pnp(
            object,
            image_points,
            k,
            d,
            &mut rvec,
            &mut tvec,
            false,
            calib3d::SOLVEPNP_ITERATIVE,
        ),
    )?;
    if !ok {
        return Ok(None);
    }
    let mut r = Mat::default();
    cv(
        "Rodrigues",
        calib3d::rodrigues(&rvec, &mut r, &mut core::no_array()),
    )?;
    let at = |m: &Mat, r: i32, c: i32| cv("Mat::at_2d", m.at_2d::<f64>(r, c).copied());
    let mut rot = Matrix3::zeros();
    for row in 0..3 {
        for col in 0..3 {
            rot[(row, col)] = at(&r, row as i32, col as i32)?;
        }
    }
    let t_mm = Vector3::new(at(&tvec, 0, 0)?, at(&tvec, 1, 0)?, at(&tvec, 2, 0)?);
    if !(rot.iter().all(|v| v.is_finite()) && t_mm.iter().all(|v| v.is_finite())) {
        return Ok(None);
    }
    let mut projected = Vector::<Point2f>::new();
    cv(
        "projectPoints",
        calib3d::project_points(
            object,
            &rvec,
            &tvec,
            k,
            d,
            &mut projected,
            &mut core::no_array(),
            0.0,
        ),
    )?;
    let sq: f64 = projected
        .iter()
        .zip(image_points.iter())
        .map(|(p, q)| f64::from((p.x - q.x).powi(2) + (p.y - q.y).powi(2)))
        .sum();
    let rms = (sq / image_points.len().max(1) as f64).sqrt();
    let camera_from_world = Isometry3::from_parts(
        Translation3::from(t_mm / 1000.0),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(rot)),
    );
    Ok(Some((camera_from_world.inverse(), rms)))
}

/// Largest reprojection RMS a pose may have, pixels: beyond it the corners
/// do not fit the intrinsics (wrong file, wrong board).
pub const MAX_POSE_RMS_PX: f64 = 2.0;

/// Estimates the camera pose from an image of the floor target (or any
/// board lying in the world's z = 0 plane with its origin square black).
pub fn estimate_pose(
    image: &GreyView<'_>,
    intrinsics: &Intrinsics,
    board: &BoardSpec,
) -> Result<PoseEstimate, CalibError> {
    if image.width != intrinsics.width_px || image.height != intrinsics.height_px {
        return Err(CalibError::ImageSize {
            width: image.width,
            height: image.height,
            expected_width: intrinsics.width_px,
            expected_height: intrinsics.height_px,
        });
    }
    let corners = find_corners(image, board)?.ok_or(CalibError::BoardNotFound {
        cols: board.cols,
        rows: board.rows,
    })?;
    let (cols, rows) = (board.cols as usize, board.rows as usize);
    let object = board.object_points_mm();
    let k = camera_matrix(intrinsics)?;
    let d = dist_coeffs(intrinsics)?;
    let mut best: Option<PoseEstimate> = None;
    for order in candidate_orders(cols, rows) {
        if !origin_square_is_black(image, &corners, &order, cols) {
            continue;
        }
        let pts: Vector<Point2f> = order
            .iter()
            .map(|&k| Point2f::new(corners[k][0], corners[k][1]))
            .collect();
        let Some((world_from_camera, rms)) = solve(&object, &pts, &k, &d)? else {
            continue;
        };
        // A mirrored order has no proper rotation: its fit puts the camera
        // under the floor or misses the corners.
        if world_from_camera.translation.vector.z <= 0.0 || rms > MAX_POSE_RMS_PX {
            continue;
        }
        if best.as_ref().is_none_or(|b| rms < b.rms_px) {
            best = Some(PoseEstimate {
                world_from_camera,
                rms_px: rms,
            });
        }
    }
    best.ok_or_else(|| CalibError::Pose {
        reason: format!(
            "no reading of the {}x{} corners gives a camera above the floor with reprojection \
             error below {MAX_POSE_RMS_PX} px (wrong intrinsics, or the origin square is not black)",
            board.cols, board.rows
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn board_specs_parse_and_reject() {
        let b = BoardSpec::parse("11x8", 121.0).unwrap();
        assert_eq!((b.cols, b.rows, b.name()), (11, 8, "11x8".to_string()));
        for bad in ["11", "x8", "1x8", "11x-8", "axb", "100x8"] {
            assert!(
                matches!(
                    BoardSpec::parse(bad, 121.0),
                    Err(CalibError::BoardSpec { .. })
                ),
                "{bad}"
            );
        }
        assert!(matches!(
            BoardSpec::parse("11x8", 0.0),
            Err(CalibError::SquareSize { .. })
        ));
    }

    #[test]
    fn candidate_orders_are_permutations() {
        for order in candidate_orders(11, 8) {
            let mut sorted = order.clone();
            sorted.sort_unstable();
            assert_eq!(sorted, (0..88).collect::<Vec<_>>());
        }
        // Turned by 180 degrees: the first corner is OpenCV's last.
        assert_eq!(candidate_orders(11, 8)[1][0], 87);
    }

    #[test]
    fn a_calibration_past_the_reprojection_limit_is_refused_naming_both() {
        let board = BoardSpec::parse("4x3", 25.0).unwrap();
        let calibration = |rms_px| Calibration {
            intrinsics: Intrinsics {
                width_px: 640,
                height_px: 480,
                fx: 530.0,
                fy: 530.0,
                cx: 320.0,
                cy: 240.0,
                distortion: [0.0; 5],
            },
            rms_px,
            per_view_rms_px: vec![rms_px; 13],
        };
        assert!(
            calibration(0.25)
                .within(&board, MAX_INTRINSICS_RMS_PX)
                .is_ok()
        );
        assert!(calibration(2.0).within(&board, 2.0).is_ok());
        let e = calibration(16.812)
            .within(&board, MAX_INTRINSICS_RMS_PX)
            .unwrap_err();
        assert!(matches!(
            e,
            CalibError::ReprojectionTooLarge { views: 13, .. }
        ));
        let e = e.to_string();
        assert!(
            e.contains("16.812 px")
                && e.contains("limit of 2 px")
                && e.contains("4x3 board")
                && e.contains("--board")
                && e.contains("--square-mm")
                && e.contains("--max-rms-px"),
            "{e}"
        );
        assert!(calibration(f64::NAN).within(&board, 2.0).is_err());
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                calibration(0.2).within(&board, bad),
                Err(CalibError::RmsLimit { .. })
            ));
        }
        // A higher limit, asked for, lets it through.
        assert!(calibration(16.812).within(&board, 20.0).is_ok());
    }

    #[test]
    fn too_few_views_is_an_error() {
        assert!(matches!(
            calibrate(&[vec![[0.0, 0.0]; 4]], &BoardSpec::FLOOR, 640, 480),
            Err(CalibError::TooFewViews {
                found: 1,
                needed: 3
            })
        ));
    }

    #[test]
    fn a_blank_image_has_no_board() {
        let data = vec![128u8; 320 * 240];
        let view = GreyView {
            width: 320,
            height: 240,
            data: &data,
        };
        assert!(find_corners(&view, &BoardSpec::FLOOR).unwrap().is_none());
    }
}
