//! tiny-solver 0.18: a factor graph, residuals differentiated by num-dual,
//! the whole normal equations by faer's sparse Cholesky (no Schur
//! complement), Jacobians built on rayon's threads.

use std::collections::HashMap;
use std::time::Instant;

use nalgebra34 as na;
use tiny_solver::Optimizer;
use tiny_solver::loss_functions::HuberLoss;

use super::{Problem, unit_residual, view_residuals};
use crate::{Found, isometry, wand_pose};

struct ViewFactor {
    offsets_m: [f64; 3],
    observed: [[f64; 2]; 3],
    focal_px: f64,
}

impl<T: na::RealField> tiny_solver::factors::Factor<T> for ViewFactor {
    fn residual_func(&self, params: &[na::DVector<T>]) -> na::DVector<T> {
        view_residuals(
            params[0].as_slice(),
            params[1].as_slice(),
            &self.offsets_m,
            &self.observed,
            self.focal_px,
        )
    }
}

struct UnitFactor;

impl<T: na::RealField> tiny_solver::factors::Factor<T> for UnitFactor {
    fn residual_func(&self, params: &[na::DVector<T>]) -> na::DVector<T> {
        unit_residual(params[0].as_slice())
    }
}

pub fn solve(problem: &Problem, root: usize) -> Found {
    let started = Instant::now();
    let mut graph = tiny_solver::Problem::new();
    for v in &problem.views {
        graph.add_residual_block(
            6,
            &[&format!("c{}", v.camera), &format!("w{}", v.sample)],
            Box::new(ViewFactor {
                offsets_m: problem.offsets_m,
                observed: v.observed,
                focal_px: v.focal_px,
            }),
            Some(Box::new(HuberLoss::new(1.0))),
        );
    }
    for s in 0..problem.initial_wands.len() {
        graph.add_residual_block(1, &[&format!("w{s}")], Box::new(UnitFactor), None);
    }
    for i in 0..6 {
        graph.fix_variable(&format!("c{root}"), i);
    }
    let mut initial = HashMap::new();
    for (c, p) in problem.initial_poses.iter().enumerate() {
        initial.insert(format!("c{c}"), na::DVector::from_row_slice(p));
    }
    for (s, w) in problem.initial_wands.iter().enumerate() {
        initial.insert(format!("w{s}"), na::DVector::from_row_slice(w));
    }
    let options = tiny_solver::OptimizerOptions {
        max_iteration: 60,
        ..Default::default()
    };
    let result = tiny_solver::LevenbergMarquardtOptimizer::default()
        .optimize(&graph, &initial, Some(options))
        .expect("tiny-solver solved");
    let seconds = started.elapsed().as_secs_f64();
    Found {
        camera_from_root: (0..problem.cameras)
            .map(|c| isometry(result[&format!("c{c}")].as_slice()))
            .collect(),
        wands: (0..problem.initial_wands.len())
            .map(|s| wand_pose(result[&format!("w{s}")].as_slice()))
            .collect(),
        iterations: None,
        seconds,
    }
}
