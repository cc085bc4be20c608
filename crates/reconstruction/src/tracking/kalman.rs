//! One joint's motion: a constant-velocity Kalman filter (white-noise
//! acceleration), the same on every axis, so its covariance is one 2x2
//! matrix (position, velocity) shared by x, y and z.

use nalgebra::{Point3, Vector3};

/// A joint's filtered position and velocity with their uncertainty.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointFilter {
    /// Filtered position, metres.
    pub position_m: Point3<f64>,
    /// Filtered velocity, metres per second.
    pub velocity_m_per_s: Vector3<f64>,
    /// Position variance per axis, m^2.
    var_pp: f64,
    /// Position-velocity covariance per axis, m^2/s.
    var_pv: f64,
    /// Velocity variance per axis, m^2/s^2.
    var_vv: f64,
}

/// Uncertainty of a freshly matched joint: 1 cm in position, 1 m/s in
/// velocity (the actor holds still in the T-pose, but need not).
const START_SIGMA_M: f64 = 0.01;
const START_SIGMA_M_PER_S: f64 = 1.0;
/// The largest position standard deviation a joint's prediction reaches
/// while unseen, metres: beyond it the prediction says nothing anyway.
const MAX_SIGMA_M: f64 = 0.5;
/// The largest velocity standard deviation, metres per second (a hand's
/// top speed).
const MAX_SIGMA_M_PER_S: f64 = 10.0;

impl JointFilter {
    /// A filter at rest at `position_m`.
    pub fn new(position_m: Point3<f64>) -> JointFilter {
        JointFilter {
            position_m,
            velocity_m_per_s: Vector3::zeros(),
            var_pp: START_SIGMA_M.powi(2),
            var_pv: 0.0,
            var_vv: START_SIGMA_M_PER_S.powi(2),
        }
    }

    /// Moves the state `dt_s` ahead under white-noise acceleration of
    /// standard deviation `accel_sigma_m_per_s2`. An unseen joint's velocity
    /// is damped by `velocity_keep` (a limb does not fly on for ever).
    pub fn predict(&mut self, dt_s: f64, accel_sigma_m_per_s2: f64, velocity_keep: f64) {
        let q = accel_sigma_m_per_s2.powi(2);
        let (dt2, dt3, dt4) = (dt_s * dt_s, dt_s.powi(3), dt_s.powi(4));
        self.position_m += self.velocity_m_per_s * dt_s;
        let pp = self.var_pp + 2.0 * dt_s * self.var_pv + dt2 * self.var_vv + q * dt4 / 4.0;
        let pv = self.var_pv + dt_s * self.var_vv + q * dt3 / 2.0;
        let vv = self.var_vv + q * dt2;
        self.var_pp = pp.min(MAX_SIGMA_M.powi(2));
        self.var_vv = vv.min(MAX_SIGMA_M_PER_S.powi(2));
        // Kept a valid covariance after the clamps.
        let bound = (self.var_pp * self.var_vv).sqrt();
        self.var_pv = pv.clamp(-bound, bound);
        self.velocity_m_per_s *= velocity_keep;
    }

    /// The predicted position's variance per axis plus a measurement's,
    /// m^2: the innovation variance a candidate is gated and scored by.
    pub fn innovation_var(&self, measurement_var_m2: f64) -> f64 {
        self.var_pp + measurement_var_m2
    }

    /// Squared Mahalanobis distance of `z` from the prediction (3 degrees
    /// of freedom).
    pub fn mahalanobis2(&self, z: &Point3<f64>, measurement_var_m2: f64) -> f64 {
        (z - self.position_m).norm_squared() / self.innovation_var(measurement_var_m2)
    }

    /// Takes in a measured position.
    pub fn update(&mut self, z: &Point3<f64>, measurement_var_m2: f64) {
        let s = self.innovation_var(measurement_var_m2);
        let (kp, kv) = (self.var_pp / s, self.var_pv / s);
        let innovation = z - self.position_m;
        self.position_m += innovation * kp;
        self.velocity_m_per_s += innovation * kv;
        let (pp, pv, vv) = (self.var_pp, self.var_pv, self.var_vv);
        self.var_pp = (1.0 - kp) * pp;
        self.var_pv = (1.0 - kp) * pv;
        self.var_vv = vv - kv * pv;
    }

    /// Moves the prediction to `position_m` with velocity
    /// `velocity_m_per_s`, its uncertainty unchanged (a hidden joint carried
    /// along by its parent).
    pub fn follow(&mut self, position_m: Point3<f64>, velocity_m_per_s: Vector3<f64>) {
        self.position_m = position_m;
        self.velocity_m_per_s = velocity_m_per_s;
    }

    /// Starts again at `position_m`, at rest, as [`JointFilter::new`].
    pub fn reset(&mut self, position_m: Point3<f64>) {
        *self = JointFilter::new(position_m);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn follows_a_constant_velocity_exactly_after_a_few_frames() {
        let dt = 0.01;
        let v = Vector3::new(3.0, -1.0, 0.5);
        let mut f = JointFilter::new(Point3::origin());
        for k in 1..=50 {
            f.predict(dt, 50.0, 1.0);
            f.update(&Point3::from(v * (f64::from(k) * dt)), 1e-6);
        }
        f.predict(dt, 50.0, 1.0);
        let truth = Point3::from(v * (51.0 * dt));
        assert!((f.position_m - truth).norm() < 1e-4, "{:?}", f.position_m);
        assert!((f.velocity_m_per_s - v).norm() < 0.05);
    }

    proptest! {
        #[test]
        fn uncertainty_grows_unseen_and_shrinks_when_measured(
            dt in 0.002f64..0.05, accel in 1.0f64..200.0, r in 1e-7f64..1e-4, frames in 1usize..40,
        ) {
            let mut f = JointFilter::new(Point3::origin());
            let mut last = f.innovation_var(r);
            for _ in 0..frames {
                f.predict(dt, accel, 0.8);
                let now = f.innovation_var(r);
                prop_assert!(now >= last - 1e-15);
                prop_assert!(now <= MAX_SIGMA_M.powi(2) + r + 1e-12);
                last = now;
            }
            let before = f.innovation_var(r);
            f.update(&Point3::new(0.01, 0.0, 0.0), r);
            prop_assert!(f.innovation_var(r) < before);
            prop_assert!(f.var_pp >= 0.0 && f.var_vv >= 0.0);
        }
    }
}
