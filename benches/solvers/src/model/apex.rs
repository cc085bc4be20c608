//! apex-solver 1.5: the same factors with their Jacobians from num-dual's
//! fixed-size duals (apex-solver asks each factor for its own), the wands marked for
//! elimination (explicit sparse Schur complement, as ours) or the whole
//! system by sparse Cholesky; faer, rayon's threads.

use std::time::Instant;

use apex_solver::core::loss_functions::HuberLoss;
use apex_solver::core::problem::Problem as Graph;
use apex_solver::linalg::LinearSolverType;
use apex_solver::optimizer::levenberg_marquardt::{LevenbergMarquardt, LevenbergMarquardtConfig};
use apex_solver::{Factor, JacobianMode, ManifoldType};
use faer::prelude::ReborrowMut;
use nalgebra34 as na;
use num_dual::{Derivative, DualSVec64};

use super::{Problem, unit_residual, view_residuals};
use crate::{Found, isometry, wand_pose};

/// The residuals of `f` at `params` (concatenated, `N` values) and their
/// Jacobian, by forward-mode dual numbers of fixed size (on the stack).
fn linearize_with<const N: usize>(
    params: &[&[f64]],
    residual: &mut [f64],
    jacobian: Option<faer::mat::MatMut<'_, f64>>,
    f: impl Fn(&[Vec<DualSVec64<N>>]) -> na::DVector<DualSVec64<N>>,
) {
    let mut column = 0;
    let duals: Vec<Vec<DualSVec64<N>>> = params
        .iter()
        .map(|p| {
            p.iter()
                .map(|&re| {
                    let mut unit = na::SVector::<f64, N>::zeros();
                    unit[column] = 1.0;
                    column += 1;
                    DualSVec64::new(re, Derivative::some(unit))
                })
                .collect()
        })
        .collect();
    let out = f(&duals);
    for (r, value) in residual.iter_mut().zip(out.iter()) {
        *r = value.re;
    }
    if let Some(mut jac) = jacobian {
        for (row, value) in out.iter().enumerate() {
            let eps = value.eps.unwrap_generic(na::Const::<N>, na::Const::<1>);
            for (col, d) in eps.iter().enumerate() {
                *jac.rb_mut().get_mut(row, col) = *d;
            }
        }
    }
}

struct ViewFactor {
    offsets_m: [f64; 3],
    observed: [[f64; 2]; 3],
    focal_px: f64,
}

impl Factor for ViewFactor {
    fn linearize(
        &self,
        params: &[&[f64]],
        residual: &mut [f64],
        jacobian: Option<faer::mat::MatMut<'_, f64>>,
    ) {
        linearize_with::<12>(params, residual, jacobian, |d| {
            view_residuals(&d[0], &d[1], &self.offsets_m, &self.observed, self.focal_px)
        });
    }

    fn residual_dim(&self) -> usize {
        6
    }

    fn jacobian_shape(&self) -> (usize, usize) {
        (6, 12)
    }
}

struct UnitFactor;

impl Factor for UnitFactor {
    fn linearize(
        &self,
        params: &[&[f64]],
        residual: &mut [f64],
        jacobian: Option<faer::mat::MatMut<'_, f64>>,
    ) {
        linearize_with::<6>(params, residual, jacobian, |d| unit_residual(&d[0]));
    }

    fn residual_dim(&self) -> usize {
        1
    }

    fn jacobian_shape(&self) -> (usize, usize) {
        (1, 6)
    }
}

pub fn solve(problem: &Problem, root: usize, schur: bool) -> Found {
    let started = Instant::now();
    let mut graph = Graph::new(JacobianMode::Sparse);
    let cameras: Vec<_> = problem
        .initial_poses
        .iter()
        .map(|p| graph.add_variable(ManifoldType::RN, nalgebra33::DVector::from_row_slice(p)))
        .collect();
    let wands: Vec<_> = problem
        .initial_wands
        .iter()
        .map(|w| graph.add_variable(ManifoldType::RN, nalgebra33::DVector::from_row_slice(w)))
        .collect();
    for i in 0..6 {
        graph.fix_variable(cameras[root], i);
    }
    for v in &problem.views {
        graph.add_residual_block(
            &[cameras[v.camera], wands[v.sample]],
            Box::new(ViewFactor {
                offsets_m: problem.offsets_m,
                observed: v.observed,
                focal_px: v.focal_px,
            }),
            Some(Box::new(HuberLoss::new(1.0).expect("a Huber loss"))),
        );
    }
    for &w in &wands {
        graph.add_residual_block(&[w], Box::new(UnitFactor), None);
        if schur {
            graph.mark_for_elimination(w);
        }
    }
    let config = LevenbergMarquardtConfig::new()
        .with_max_iterations(60)
        .with_linear_solver_type(if schur {
            LinearSolverType::ExplicitSparseSchur
        } else {
            LinearSolverType::SparseCholesky
        });
    let result = LevenbergMarquardt::with_config(config)
        .optimize(&mut graph)
        .expect("apex-solver solved");
    let seconds = started.elapsed().as_secs_f64();
    println!(
        "  apex-solver: {:?}, cost {:.4e} -> {:.4e}",
        result.status, result.initial_cost, result.final_cost
    );
    Found {
        camera_from_root: cameras
            .iter()
            .map(|&k| isometry(result.parameters[k].as_param_slice()))
            .collect(),
        wands: wands
            .iter()
            .map(|&k| wand_pose(result.parameters[k].as_param_slice()))
            .collect(),
        iterations: Some(result.iterations),
        seconds,
    }
}
