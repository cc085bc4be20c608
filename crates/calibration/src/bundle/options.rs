//! The bundle adjustment's settings: the solve's limits and, when the
//! lenses are refined, the prior that holds each near the lens as given.

/// The bundle adjustment's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BundleOptions {
    /// Residuals above this are weighted down (Huber), pixels.
    pub huber_px: f64,
    /// A view whose worst marker is off by more than this after a solve is
    /// dropped, pixels.
    pub outlier_px: f64,
    /// Levenberg-Marquardt iterations per solve, at most.
    pub max_iterations: usize,
    /// Solves (each after dropping outliers), at most.
    pub max_rounds: usize,
    /// Refine each camera's lens too, held near the given one by this
    /// prior; `None`: the lenses are taken as given.
    pub refine_lens: Option<LensPrior>,
}

impl Default for BundleOptions {
    fn default() -> Self {
        BundleOptions {
            huber_px: 1.0,
            outlier_px: 3.0,
            max_iterations: 60,
            max_rounds: 4,
            refine_lens: Some(LensPrior::default()),
        }
    }
}

/// How far a refined lens may stray from the lens as given: the standard
/// deviations of a Gaussian prior on each of its unknowns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LensPrior {
    /// Focal length, a fraction of the given one (fx and fy move together).
    pub focal_scale: f64,
    /// Principal point, pixels.
    pub principal_px: f64,
    /// k1.
    pub k1: f64,
    /// k2.
    pub k2: f64,
}

impl Default for LensPrior {
    /// About one and a half times a chessboard calibration's errors
    /// (`spotter calibrate-intrinsics`: 0.01 to 0.034 % focal length, up
    /// to 0.3 px principal point): the wave corrects the lens by what the
    /// chessboard got wrong, and a camera the wave hardly constrains (few
    /// samples, or lenses already right) keeps its lens near where it was
    /// (measured: wider priors let the rotation and the principal point
    /// trade places within the noise).
    fn default() -> Self {
        LensPrior {
            focal_scale: 0.0005,
            principal_px: 0.5,
            k1: 0.002,
            k2: 0.005,
        }
    }
}
