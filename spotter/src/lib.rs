//! The spotter: the camera daemon that runs on every Raspberry Pi.
//!
//! Not built yet: capture, blob detection, LEDs, calibration and pose
//! estimation arrive with the spotter issue. Until then the virtual studio
//! (`mimikry-sim rays`) stands in for a rig of spotters.

#![forbid(unsafe_code)]

/// What the binary says while the spotter is not built.
pub const NOT_YET: &str = "the spotter daemon is not built yet (capture, blob detection and pose \
estimation come with the spotter issue); `mimikry-sim rays` simulates a rig of spotters meanwhile";
