//! Lenses as they come: every camera of a rig given its own focal length,
//! principal point and distortion, spread about the rig's as units of one
//! camera model spread. The rig file written holds each camera's own lens
//! (the truth the studio renders with); a spotter estimates it from
//! chessboard views (`mimikry-sim board --pose random`, then `spotter
//! calibrate-intrinsics`) as it would a real one.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use mimikry_geometry::{Intrinsics, Rig};

use crate::SimError;

/// How far units of one camera model differ, one standard deviation
/// each (draws beyond three are clipped).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LensSpread {
    /// Focal length, a fraction of the rig's (fx and fy move together,
    /// their ratio by a tenth of it).
    pub focal: f64,
    /// Principal point, pixels in x and in y.
    pub principal_px: f64,
    /// Radial distortion k1 and k2, absolute.
    pub k1: f64,
    /// See `k1`.
    pub k2: f64,
    /// Tangential distortion p1 and p2, absolute.
    pub tangential: f64,
}

impl LensSpread {
    /// Raspberry Pi camera v2 (NoIR) units in the 1640 x 1232 binned mode:
    /// focal length 1 % (the lens is glued and focused by hand),
    /// principal point 10 px (sensor and lens placement), k1 0.02, k2 0.05,
    /// tangential 0.0005 (spread of published per-unit calibrations of
    /// this module).
    pub const PI_NOIR_V2: LensSpread = LensSpread {
        focal: 0.01,
        principal_px: 10.0,
        k1: 0.02,
        k2: 0.05,
        tangential: 0.0005,
    };

    /// No spread: every camera has the rig's lens.
    pub const NONE: LensSpread = LensSpread {
        focal: 0.0,
        principal_px: 0.0,
        k1: 0.0,
        k2: 0.0,
        tangential: 0.0,
    };

    /// A preset by name: `pi-noir-v2` or `none`.
    pub fn preset(name: &str) -> Result<LensSpread, SimError> {
        match name {
            "pi-noir-v2" => Ok(LensSpread::PI_NOIR_V2),
            "none" => Ok(LensSpread::NONE),
            other => Err(SimError::Input {
                what: "--spread".into(),
                reason: format!("{other:?} is not a preset (pi-noir-v2, none)"),
            }),
        }
    }
}

/// `rig` with each camera's lens drawn from `spread` about its own
/// (deterministic for a `seed`); poses are unchanged.
pub fn spread_lenses(rig: &Rig, spread: &LensSpread, seed: u64) -> Result<Rig, SimError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x01e4_55e5);
    let unit = Normal::<f64>::new(0.0, 1.0).map_err(|e| SimError::Input {
        what: "lens spread".into(),
        reason: e.to_string(),
    })?;
    let mut draw = |sigma: f64| sigma * unit.sample(&mut rng).clamp(-3.0, 3.0);
    let mut specs = rig.specs().to_vec();
    for s in &mut specs {
        let focal = 1.0 + draw(spread.focal);
        let aspect = 1.0 + draw(spread.focal / 10.0);
        s.fx *= focal * aspect;
        s.fy *= focal / aspect;
        s.cx += draw(spread.principal_px);
        s.cy += draw(spread.principal_px);
        s.distortion[0] += draw(spread.k1);
        s.distortion[1] += draw(spread.k2);
        s.distortion[2] += draw(spread.tangential);
        s.distortion[3] += draw(spread.tangential);
    }
    Ok(Rig::from_specs(
        &format!("{} (lenses spread)", rig.source_name),
        specs,
    )?)
}

/// How lens `other` differs from `reference`: focal length (percent),
/// principal point (pixels), k1 and k2.
pub fn lens_difference(reference: &Intrinsics, other: &Intrinsics) -> String {
    format!(
        "fx {:+.3} %, principal point {:+.2} / {:+.2} px, k1 {:+.4}, k2 {:+.4}",
        100.0 * (other.fx / reference.fx - 1.0),
        other.cx - reference.cx,
        other.cy - reference.cy,
        other.distortion[0] - reference.distortion[0],
        other.distortion[1] - reference.distortion[1]
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_camera_gets_its_own_lens_within_three_sigma_and_the_same_pose() {
        let rig = Rig::load("builtin:ring8").unwrap();
        let spread = spread_lenses(&rig, &LensSpread::PI_NOIR_V2, 3).unwrap();
        let again = spread_lenses(&rig, &LensSpread::PI_NOIR_V2, 3).unwrap();
        assert_eq!(spread.specs(), again.specs(), "deterministic");
        let mut focal: Vec<f64> = Vec::new();
        for (a, b) in rig.cameras().iter().zip(spread.cameras()) {
            let (ka, kb) = (a.intrinsics, b.intrinsics);
            assert_eq!(a.world_from_camera(), b.world_from_camera());
            let f = kb.fx / ka.fx - 1.0;
            assert!(f.abs() <= 0.0331, "{f}");
            assert!((kb.cx - ka.cx).abs() <= 30.0 && (kb.cy - ka.cy).abs() <= 30.0);
            assert!((kb.distortion[1] - ka.distortion[1]).abs() <= 0.15);
            focal.push(f);
        }
        // Eight different lenses.
        focal.sort_by(f64::total_cmp);
        assert!(focal.windows(2).all(|w| w[1] > w[0]), "{focal:?}");
        let spread_pct = 100.0 * (focal[7] - focal[0]);
        assert!(spread_pct > 0.5, "focal lengths {spread_pct:.2} % apart");
        let none = spread_lenses(&rig, &LensSpread::NONE, 3).unwrap();
        assert_eq!(none.specs(), rig.specs());
        assert!(LensSpread::preset("pi-noir-v3").is_err());
    }
}
