//! The mimic: the Bevy visualiser and control panel.
//!
//! Not built yet: it arrives with the mimic issue (Bevy 0.19 + bevy_egui
//! 0.42). Until then `beholder rays-csv` and `beholder inspect` show what a
//! recording holds.

#![forbid(unsafe_code)]

/// What the binary says while the mimic is not built.
pub const NOT_YET: &str = "the mimic visualiser is not built yet (it comes with the mimic issue)";
