//! One wand sample's unknowns in the solve: where its first marker is and
//! which way it points.

use nalgebra::{Point3, Unit, Vector3};

/// One wand sample's unknowns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WandPose {
    /// The first marker, metres.
    pub first: Point3<f64>,
    /// From the first marker towards the last.
    pub direction: Unit<Vector3<f64>>,
}
