//! The adjustment's state and its Levenberg-Marquardt iterations: the cost,
//! the normal equations' blocks, the reduced camera system's step, outlier
//! rejection.

use mimikry_geometry::Intrinsics;
use nalgebra::{DMatrix, DVector, Isometry3, SMatrix, SVector, Unit, UnitQuaternion, Vector3};

use super::options::LensPrior;
use crate::projection::{
    CAMERA_PARAMS, POSE_PARAMS, huber, linearise, residual, step_lens, tangent_basis,
};
use crate::wand_pose::WandPose;
use crate::{CalibrationError, Wand, WandSample};

type MatC = SMatrix<f64, CAMERA_PARAMS, CAMERA_PARAMS>;
type MatCx5 = SMatrix<f64, CAMERA_PARAMS, 5>;
type VecC = SVector<f64, CAMERA_PARAMS>;
type Mat5 = SMatrix<f64, 5, 5>;
type Vec5 = SVector<f64, 5>;
/// A Levenberg-Marquardt step: per camera, and per (sample, its step).
type Step = (Vec<VecC>, Vec<(usize, Vec5)>);
/// Cameras, lenses and wands: one point of the search.
pub(super) type Point = (Vec<Isometry3<f64>>, Vec<Intrinsics>, Vec<Option<WandPose>>);

/// One sample's linearised blocks.
struct SampleBlocks {
    sample: usize,
    v: Mat5,
    g: Vec5,
    /// (camera, W = Jc' Js) per kept view.
    w: Vec<(usize, MatCx5)>,
}

/// The problem being solved.
pub(super) struct State<'a> {
    /// The lenses as given (the prior's centre).
    pub(super) given_lenses: &'a [Intrinsics],
    pub(super) samples: &'a [WandSample],
    pub(super) wand: &'a Wand,
    pub(super) fixed: usize,
    /// A single marker has no length to set the scale: this camera's
    /// translation along this axis is held instead (then the scale is the
    /// initial poses', set right by the world frame).
    pub(super) scale_held: Option<(usize, usize)>,
    pub(super) poses: Vec<Isometry3<f64>>,
    pub(super) lenses: Vec<Intrinsics>,
    pub(super) wands: Vec<Option<WandPose>>,
    pub(super) kept: Vec<Vec<bool>>,
    pub(super) huber_px: f64,
    /// The lens prior's standard deviations when the lenses are refined.
    pub(super) refine_lens: Option<LensPrior>,
}

impl State<'_> {
    /// Whether camera `c`'s unknown `k` is solved for.
    fn free(&self, c: usize, k: usize) -> bool {
        if k < POSE_PARAMS {
            c != self.fixed && self.scale_held != Some((c, k.wrapping_sub(3)))
        } else {
            self.refine_lens.is_some()
        }
    }

    /// Each lens's prior residuals (its change from the given lens, in
    /// standard deviations); zeros when the lenses are held.
    fn prior(&self, c: usize, lens: &Intrinsics) -> [f64; CAMERA_PARAMS - POSE_PARAMS] {
        let Some(p) = self.refine_lens else {
            return [0.0; CAMERA_PARAMS - POSE_PARAMS];
        };
        let g = &self.given_lenses[c];
        [
            (lens.fx / g.fx - 1.0) / p.focal_scale,
            (lens.cx - g.cx) / p.principal_px,
            (lens.cy - g.cy) / p.principal_px,
            (lens.distortion[0] - g.distortion[0]) / p.k1,
            (lens.distortion[1] - g.distortion[1]) / p.k2,
        ]
    }

    /// The prior's standard deviations, in the order of the lens's unknowns.
    fn prior_sigmas(&self) -> Option<[f64; CAMERA_PARAMS - POSE_PARAMS]> {
        self.refine_lens
            .map(|p| [p.focal_scale, p.principal_px, p.principal_px, p.k1, p.k2])
    }

    /// The Huber cost of everything kept and the lens prior; `None` if a
    /// marker fell behind a camera.
    pub(super) fn cost(&self, point: &Point) -> Option<f64> {
        let (poses, lenses, wands) = point;
        let mut cost = 0.0;
        for (s, sample) in self.samples.iter().enumerate() {
            let Some(wand) = &wands[s] else { continue };
            for (v, view) in sample.views.iter().enumerate() {
                if !self.kept[s][v] {
                    continue;
                }
                for (k, px) in view.pixels.iter().enumerate() {
                    let r = residual(
                        &poses[view.camera],
                        &lenses[view.camera],
                        wand,
                        self.wand.offsets_m()[k],
                        px,
                    )?;
                    cost += huber(r.norm(), self.huber_px).0;
                }
            }
        }
        for (c, lens) in lenses.iter().enumerate() {
            cost += self.prior(c, lens).iter().map(|r| r * r).sum::<f64>();
        }
        Some(cost)
    }

    /// The normal equations' blocks at the current state.
    fn linearise(&self) -> (Vec<MatC>, Vec<VecC>, Vec<SampleBlocks>) {
        let n = self.poses.len();
        let mut u = vec![MatC::zeros(); n];
        let mut gc = vec![VecC::zeros(); n];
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
                let mut w = MatCx5::zeros();
                for (k, px) in view.pixels.iter().enumerate() {
                    let Some(l) = linearise(
                        &self.poses[c],
                        &self.lenses[c],
                        wand,
                        &basis,
                        self.wand.offsets_m()[k],
                        px,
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
            if self.wand.is_single() {
                // No direction to solve for (its Jacobian is nil): held.
                b.v[(3, 3)] += 1.0;
                b.v[(4, 4)] += 1.0;
            }
            blocks.push(b);
        }
        if let Some(sigmas) = self.prior_sigmas() {
            for (c, lens) in self.lenses.iter().enumerate() {
                for (k, (r, sigma)) in self.prior(c, lens).iter().zip(sigmas).enumerate() {
                    u[c][(POSE_PARAMS + k, POSE_PARAMS + k)] += 1.0 / (sigma * sigma);
                    gc[c][POSE_PARAMS + k] += r / sigma;
                }
            }
        }
        (u, gc, blocks)
    }

    /// The step for damping `lambda`, or `None` if the system could not be solved.
    fn step(&self, u: &[MatC], gc: &[VecC], blocks: &[SampleBlocks], lambda: f64) -> Option<Step> {
        const C: usize = CAMERA_PARAMS;
        let n = self.poses.len();
        // The reduced system of every camera unknown, those held included
        // (block adds); the held rows and columns are dropped before the solve.
        let mut s = DMatrix::<f64>::zeros(C * n, C * n);
        let mut rhs = DVector::<f64>::zeros(C * n);
        for c in 0..n {
            let mut d = u[c];
            for k in 0..C {
                d[(k, k)] += lambda * u[c][(k, k)] + 1e-9;
            }
            let mut block = s.fixed_view_mut::<C, C>(C * c, C * c);
            block += d;
            let mut r = rhs.fixed_rows_mut::<C>(C * c);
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
            for (a, (ca, wa)) in b.w.iter().enumerate() {
                let wav = wa * vinv;
                let mut r = rhs.fixed_rows_mut::<C>(C * ca);
                r += wa * vg;
                for (cb, wb) in &b.w[a..] {
                    let prod = wav * wb.transpose();
                    let mut block = s.fixed_view_mut::<C, C>(C * ca, C * cb);
                    block -= prod;
                    if cb != ca {
                        let mut mirror = s.fixed_view_mut::<C, C>(C * cb, C * ca);
                        mirror -= prod.transpose();
                    }
                }
            }
            inverses.push(vinv);
        }
        let free: Vec<usize> = (0..C * n).filter(|i| self.free(i / C, i % C)).collect();
        let reduced = s.select_rows(&free).select_columns(&free);
        let solved = reduced.cholesky()?.solve(&rhs.select_rows(&free));
        let mut dc = DVector::<f64>::zeros(C * n);
        for (row, i) in free.iter().enumerate() {
            dc[*i] = solved[row];
        }
        let camera_steps: Vec<VecC> = (0..n)
            .map(|c| dc.fixed_rows::<C>(C * c).into_owned())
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

    fn apply(&self, camera_steps: &[VecC], sample_steps: &[(usize, Vec5)]) -> Point {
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
        let lenses = self
            .lenses
            .iter()
            .zip(camera_steps)
            .map(|(lens, d)| step_lens(lens, &d.as_slice()[POSE_PARAMS..]))
            .collect();
        let mut wands = self.wands.clone();
        for (s, d) in sample_steps {
            if let Some(w) = &mut wands[*s] {
                let (e1, e2) = tangent_basis(&w.direction);
                w.first += Vector3::new(d[0], d[1], d[2]);
                w.direction = Unit::new_normalize(w.direction.into_inner() + e1 * d[3] + e2 * d[4]);
            }
        }
        (poses, lenses, wands)
    }

    /// Levenberg-Marquardt until the cost stops falling; returns iterations.
    pub(super) fn solve(&mut self, max_iterations: usize) -> Result<usize, CalibrationError> {
        let mut cost = self
            .cost(&(self.poses.clone(), self.lenses.clone(), self.wands.clone()))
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
                let point = self.apply(&dc, &ds);
                match self.cost(&point) {
                    Some(new_cost) if new_cost < cost => {
                        let relative = (cost - new_cost) / cost.max(1e-300);
                        (self.poses, self.lenses, self.wands) = point;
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
    pub(super) fn reject(&mut self, limit_px: f64) -> usize {
        let mut dropped = 0;
        for (s, sample) in self.samples.iter().enumerate() {
            let Some(wand) = self.wands[s] else { continue };
            for (v, view) in sample.views.iter().enumerate() {
                if !self.kept[s][v] {
                    continue;
                }
                let worst = view
                    .pixels
                    .iter()
                    .enumerate()
                    .map(|(k, px)| {
                        residual(
                            &self.poses[view.camera],
                            &self.lenses[view.camera],
                            &wand,
                            self.wand.offsets_m()[k],
                            px,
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
