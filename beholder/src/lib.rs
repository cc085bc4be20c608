//! The beholder: the Mimikry server.
//!
//! The algorithms live in `mimikry-reconstruction` (pure), the replay and
//! export pipeline in `mimikry-replay`, sending a command in
//! `mimikry-daemon`; this crate adds the configuration, the pure daemon
//! core ([`core`]: registry, frames, recording and streaming decisions,
//! Status) and the ZeroMQ shell around it ([`live`]); the offline wand
//! calibration ([`calibrate_wand`], the solve in `mimikry-calibration`).

#![forbid(unsafe_code)]

pub mod calibrate_wand;
pub mod config;
pub mod core;
pub mod live;

pub use config::BeholderConfig;
pub use mimikry_daemon::unix_ns;
