//! Intrinsics to and from the lens the wire carries
//! ([`mimikry_protocol::SpotterLens`], with a SetPose command): the same
//! plumb-bob numbers, field for field.

use mimikry_protocol::SpotterLens;

use crate::Intrinsics;

impl From<SpotterLens> for Intrinsics {
    fn from(l: SpotterLens) -> Intrinsics {
        Intrinsics {
            width_px: l.width_px,
            height_px: l.height_px,
            fx: l.focal_px[0],
            fy: l.focal_px[1],
            cx: l.principal_point_px[0],
            cy: l.principal_point_px[1],
            distortion: l.distortion,
        }
    }
}

impl From<Intrinsics> for SpotterLens {
    fn from(i: Intrinsics) -> SpotterLens {
        SpotterLens {
            width_px: i.width_px,
            height_px: i.height_px,
            focal_px: [i.fx, i.fy],
            principal_point_px: [i.cx, i.cy],
            distortion: i.distortion,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lens_goes_to_the_wire_and_back_unchanged() {
        let i = Intrinsics {
            width_px: 1640,
            height_px: 1232,
            fx: 1355.5,
            fy: 1354.25,
            cx: 820.3,
            cy: 615.8,
            distortion: [0.14, -0.32, 0.0006, -0.0004, 0.18],
        };
        let l = SpotterLens::from(i);
        assert_eq!(l.focal_px, [1355.5, 1354.25]);
        assert_eq!(l.principal_point_px, [820.3, 615.8]);
        assert_eq!(Intrinsics::from(l), i);
    }
}
