//! Sparse bundle adjustment of every camera pose and every wand sample.
//!
//! Unknowns: each camera's `camera_from_world` (6 each; one camera held
//! fixed, which fixes the gauge; the wand's lengths fix the scale) and each
//! sample's wand (its first marker, 3, and its direction, 2). Residuals: each
//! marker's reprojection in pixels (undistorted, the camera's focal lengths).
//! Levenberg-Marquardt on the reduced camera system: the samples' 5x5 blocks
//! are eliminated (Schur complement), the dense 6(n-1) system solved by
//! Cholesky, the samples back-substituted. Huber loss; after convergence,
//! views whose worst marker is off by more than the outlier limit are
//! dropped and the solve repeated.

use nalgebra::{
    DMatrix, DVector, Isometry3, Point3, SMatrix, SVector, Unit, UnitQuaternion, Vector3,
};

use crate::projection::{huber, least_squares_point, linearise, ray, residual, tangent_basis};
use crate::{CalibrationError, Wand, WandSample};

type Mat6 = SMatrix<f64, 6, 6>;
type Mat5 = SMatrix<f64, 5, 5>;
type Mat6x5 = SMatrix<f64, 6, 5>;
type Vec6 = SVector<f64, 6>;
type Vec5 = SVector<f64, 5>;
/// A Levenberg-Marquardt step: per camera, and per (sample, its step).
type Step = (Vec<Vec6>, Vec<(usize, Vec5)>);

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
}

impl Default for BundleOptions {
    fn default() -> Self {
        BundleOptions {
            huber_px: 1.0,
            outlier_px: 3.0,
            max_iterations: 60,
            max_rounds: 4,
        }
    }
}

/// A camera's focal lengths, pixels (residuals are in pixels).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Focal {
    /// Along x.
    pub fx: f64,
    /// Along y.
    pub fy: f64,
}

/// One wand sample's unknowns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WandPose {
    /// The first marker, metres.
    pub first: Point3<f64>,
    /// From the first marker towards the last.
    pub direction: Unit<Vector3<f64>>,
}

/// What the bundle adjustment found.
#[derive(Debug, Clone)]
pub struct Bundle {
    /// Each camera's pose, in the frame of the initial poses (the camera
    /// held fixed stays where it was).
    pub camera_from_world: Vec<Isometry3<f64>>,
    /// Each sample's wand; `None` for a sample fewer than two cameras kept.
    pub wands: Vec<Option<WandPose>>,
    /// Per sample, per view: whether the view was kept (false: an outlier,
    /// or its sample was left with fewer than two views).
    pub kept: Vec<Vec<bool>>,
    /// Levenberg-Marquardt iterations, all solves together.
    pub iterations: usize,
    /// Solves (rounds of outlier rejection).
    pub rounds: usize,
}

/// One sample's linearised blocks.
struct SampleBlocks {
    sample: usize,
    v: Mat5,
    g: Vec5,
    /// (camera, W = Jc' Js) per kept view.
    w: Vec<(usize, Mat6x5)>,
}

/// The problem being solved.
struct State<'a> {
    focal: &'a [Focal],
    samples: &'a [WandSample],
    wand: &'a Wand,
    fixed: usize,
    poses: Vec<Isometry3<f64>>,
    wands: Vec<Option<WandPose>>,
    kept: Vec<Vec<bool>>,
    huber_px: f64,
}

impl State<'_> {
    /// The Huber cost of everything kept; `None` if a marker fell behind a camera.
    fn cost(&self, poses: &[Isometry3<f64>], wands: &[Option<WandPose>]) -> Option<f64> {
        let mut cost = 0.0;
        for (s, sample) in self.samples.iter().enumerate() {
            let Some(wand) = &wands[s] else { continue };
            for (v, view) in sample.views.iter().enumerate() {
                if !self.kept[s][v] {
                    continue;
                }
                for (k, n) in view.normalized.iter().enumerate() {
                    let r = residual(
                        &poses[view.camera],
                        self.focal[view.camera],
                        wand,
                        self.wand.offsets_m()[k],
                        n,
                    )?;
                    cost += huber(r.norm(), self.huber_px).0;
                }
            }
        }
        Some(cost)
    }

    /// The normal equations' blocks at the current state.
    fn linearise(&self) -> (Vec<Mat6>, Vec<Vec6>, Vec<SampleBlocks>) {
        let n = self.poses.len();
        let mut u = vec![Mat6::zeros(); n];
        let mut gc = vec![Vec6::zeros(); n];
        let mut blocks = Vec::with_capacity(self.samples.len());
        for (s, sample) in self.samples.iter().enumerate() {
            let Some(wand) = &self.wands[s] else { continue };
            let basis = tangent_basis(&wand.direction);
            let mut b = SampleBlocks {
                sample: s,
                v: Mat5::zeros(),
                g: Vec5::zeros(),
                w: Vec::with_capacity(sample.views.len()),
            };
            for (v, view) in sample.views.iter().enumerate() {
                if !self.kept[s][v] {
                    continue;
                }
                let c = view.camera;
                let mut w = Mat6x5::zeros();
                for (k, obs) in view.normalized.iter().enumerate() {
                    let Some(l) = linearise(
                        &self.poses[c],
                        self.focal[c],
                        wand,
                        &basis,
                        self.wand.offsets_m()[k],
                        obs,
                    ) else {
                        continue;
                    };
                    let (_, weight) = huber(l.r.norm(), self.huber_px);
                    let jct = l.jc.transpose() * weight;
                    let jst = l.js.transpose() * weight;
                    u[c] += jct * l.jc;
                    gc[c] += jct * l.r;
                    w += jct * l.js;
                    b.v += jst * l.js;
                    b.g += jst * l.r;
                }
                b.w.push((c, w));
            }
            blocks.push(b);
        }
        (u, gc, blocks)
    }

    /// The step for damping `lambda`, or why the system could not be solved.
    fn step(&self, u: &[Mat6], gc: &[Vec6], blocks: &[SampleBlocks], lambda: f64) -> Option<Step> {
        let n = self.poses.len();
        let index: Vec<Option<usize>> = {
            let mut next = 0;
            (0..n)
                .map(|c| {
                    (c != self.fixed).then(|| {
                        next += 1;
                        next - 1
                    })
                })
                .collect()
        };
        let m = 6 * (n - 1);
        let mut s = DMatrix::<f64>::zeros(m, m);
        let mut rhs = DVector::<f64>::zeros(m);
        for c in 0..n {
            let Some(i) = index[c] else { continue };
            let mut d = u[c];
            for k in 0..6 {
                d[(k, k)] += lambda * u[c][(k, k)] + 1e-9;
            }
            let mut block = s.fixed_view_mut::<6, 6>(6 * i, 6 * i);
            block += d;
            let mut r = rhs.fixed_rows_mut::<6>(6 * i);
            r -= gc[c];
        }
        let mut inverses = Vec::with_capacity(blocks.len());
        for b in blocks {
            let mut v = b.v;
            for k in 0..5 {
                v[(k, k)] += lambda * b.v[(k, k)] + 1e-12;
            }
            let vinv = v.cholesky()?.inverse();
            let vg = vinv * b.g;
            for (ca, wa) in &b.w {
                let Some(ia) = index[*ca] else { continue };
                let wav = wa * vinv;
                let mut r = rhs.fixed_rows_mut::<6>(6 * ia);
                r += wa * vg;
                for (cb, wb) in &b.w {
                    let Some(ib) = index[*cb] else { continue };
                    if ib < ia {
                        continue;
                    }
                    let prod = wav * wb.transpose();
                    let mut block = s.fixed_view_mut::<6, 6>(6 * ia, 6 * ib);
                    block -= prod;
                    if ib != ia {
                        let mut mirror = s.fixed_view_mut::<6, 6>(6 * ib, 6 * ia);
                        mirror -= prod.transpose();
                    }
                }
            }
            inverses.push(vinv);
        }
        let dc = s.cholesky()?.solve(&rhs);
        let camera_steps: Vec<Vec6> = (0..n)
            .map(|c| index[c].map_or(Vec6::zeros(), |i| dc.fixed_rows::<6>(6 * i).into_owned()))
            .collect();
        let sample_steps = blocks
            .iter()
            .zip(&inverses)
            .map(|(b, vinv)| {
                let mut rhs = -b.g;
                for (c, w) in &b.w {
                    rhs -= w.transpose() * camera_steps[*c];
                }
                (b.sample, vinv * rhs)
            })
            .collect();
        Some((camera_steps, sample_steps))
    }

    fn apply(
        &self,
        camera_steps: &[Vec6],
        sample_steps: &[(usize, Vec5)],
    ) -> (Vec<Isometry3<f64>>, Vec<Option<WandPose>>) {
        let poses = self
            .poses
            .iter()
            .zip(camera_steps)
            .map(|(p, d)| {
                let rotation =
                    UnitQuaternion::from_scaled_axis(Vector3::new(d[0], d[1], d[2])) * p.rotation;
                let mut q = Isometry3::from_parts(p.translation, rotation);
                q.translation.vector += Vector3::new(d[3], d[4], d[5]);
                q
            })
            .collect();
        let mut wands = self.wands.clone();
        for (s, d) in sample_steps {
            if let Some(w) = &mut wands[*s] {
                let (e1, e2) = tangent_basis(&w.direction);
                w.first += Vector3::new(d[0], d[1], d[2]);
                w.direction = Unit::new_normalize(w.direction.into_inner() + e1 * d[3] + e2 * d[4]);
            }
        }
        (poses, wands)
    }

    /// Levenberg-Marquardt until the cost stops falling; returns iterations.
    fn solve(&mut self, max_iterations: usize) -> Result<usize, CalibrationError> {
        let mut cost =
            self.cost(&self.poses, &self.wands)
                .ok_or_else(|| CalibrationError::Solve {
                    reason: "a wand marker lies behind a camera that sees it".into(),
                })?;
        let mut lambda = 1e-4;
        for iteration in 0..max_iterations {
            let (u, gc, blocks) = self.linearise();
            let mut improved = false;
            for _ in 0..12 {
                let Some((dc, ds)) = self.step(&u, &gc, &blocks, lambda) else {
                    lambda *= 10.0;
                    continue;
                };
                let (poses, wands) = self.apply(&dc, &ds);
                match self.cost(&poses, &wands) {
                    Some(new_cost) if new_cost < cost => {
                        let relative = (cost - new_cost) / cost.max(1e-300);
                        self.poses = poses;
                        self.wands = wands;
                        cost = new_cost;
                        lambda = (lambda / 3.0).max(1e-12);
                        improved = true;
                        if relative < 1e-10 {
                            return Ok(iteration + 1);
                        }
                        break;
                    }
                    _ => lambda *= 4.0,
                }
            }
            if !improved {
                return Ok(iteration + 1);
            }
        }
        Ok(max_iterations)
    }

    /// Drops views whose worst marker is off by more than `limit_px`, and
    /// samples left with fewer than two views; returns how many views went.
    fn reject(&mut self, limit_px: f64) -> usize {
        let mut dropped = 0;
        for (s, sample) in self.samples.iter().enumerate() {
            let Some(wand) = self.wands[s] else { continue };
            for (v, view) in sample.views.iter().enumerate() {
                if !self.kept[s][v] {
                    continue;
                }
                let worst = view
                    .normalized
                    .iter()
                    .enumerate()
                    .map(|(k, n)| {
                        residual(
                            &self.poses[view.camera],
                            self.focal[view.camera],
                            &wand,
                            self.wand.offsets_m()[k],
                            n,
                        )
                        .map_or(f64::INFINITY, |r| r.norm())
                    })
                    .fold(0.0, f64::max);
                if worst > limit_px {
                    self.kept[s][v] = false;
                    dropped += 1;
                }
            }
            if self.kept[s].iter().filter(|k| **k).count() < 2 {
                self.wands[s] = None;
                self.kept[s].fill(false);
            }
        }
        dropped
    }
}

/// Each sample's wand triangulated with `poses` from the kept views;
/// `None` where fewer than two views are kept.
pub fn triangulate_wands(
    poses: &[Isometry3<f64>],
    samples: &[WandSample],
    kept: &[Vec<bool>],
    wand: &Wand,
) -> Vec<Option<WandPose>> {
    let last = wand.len() - 1;
    samples
        .iter()
        .zip(kept)
        .map(|(sample, kept)| {
            let views: Vec<_> = sample
                .views
                .iter()
                .zip(kept)
                .filter(|(_, k)| **k)
                .map(|(v, _)| v)
                .collect();
            if views.len() < 2 {
                return None;
            }
            let point = |k: usize| {
                let rays: Vec<_> = views
                    .iter()
                    .map(|v| ray(&poses[v.camera], &v.normalized[k]))
                    .collect();
                least_squares_point(&rays)
            };
            let (first, end) = (point(0)?, point(last)?);
            let direction = Unit::try_new(end - first, 1e-9)?;
            Some(WandPose { first, direction })
        })
        .collect()
}

/// Refines `initial` (`camera_from_world` per camera) and every sample's
/// wand by bundle adjustment, camera `fixed` held where it is.
pub fn adjust(
    initial: &[Isometry3<f64>],
    focal: &[Focal],
    samples: &[WandSample],
    wand: &Wand,
    fixed: usize,
    options: &BundleOptions,
) -> Result<Bundle, CalibrationError> {
    if initial.len() != focal.len() || fixed >= initial.len() {
        return Err(CalibrationError::Input {
            reason: format!(
                "{} poses, {} focal lengths, fixed camera {fixed}",
                initial.len(),
                focal.len()
            ),
        });
    }
    if let Some(v) = samples
        .iter()
        .flat_map(|s| &s.views)
        .find(|v| v.camera >= initial.len() || v.normalized.len() != wand.len())
    {
        return Err(CalibrationError::Input {
            reason: format!(
                "a view of camera {} with {} markers (there are {} cameras and {} markers)",
                v.camera,
                v.normalized.len(),
                initial.len(),
                wand.len()
            ),
        });
    }
    let mut kept: Vec<Vec<bool>> = samples.iter().map(|s| vec![true; s.views.len()]).collect();
    let mut wands = triangulate_wands(initial, samples, &kept, wand);
    // Views where the initial wand lies behind the camera cannot be linearised.
    for (s, sample) in samples.iter().enumerate() {
        let Some(w) = wands[s] else { continue };
        for (v, view) in sample.views.iter().enumerate() {
            let behind = wand.offsets_m().iter().zip(&view.normalized).any(|(o, n)| {
                residual(&initial[view.camera], focal[view.camera], &w, *o, n).is_none()
            });
            if behind {
                kept[s][v] = false;
            }
        }
        if kept[s].iter().filter(|k| **k).count() < 2 {
            wands[s] = None;
            kept[s].fill(false);
        }
    }
    let mut state = State {
        focal,
        samples,
        wand,
        fixed,
        poses: initial.to_vec(),
        wands,
        kept,
        huber_px: options.huber_px,
    };
    let mut iterations = 0;
    let mut rounds = 0;
    while rounds < options.max_rounds {
        iterations += state.solve(options.max_iterations)?;
        rounds += 1;
        if state.reject(options.outlier_px) == 0 {
            break;
        }
    }
    Ok(Bundle {
        camera_from_world: state.poses,
        wands: state.wands,
        kept: state.kept,
        iterations,
        rounds,
    })
}
