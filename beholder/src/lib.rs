//! The beholder: the Mimikry server.
//!
//! The algorithms live in `mimikry-reconstruction` (pure), the replay and
//! export pipeline in `mimikry-replay`, sending a command in
//! `mimikry-daemon`; this crate adds the configuration and the ZeroMQ
//! daemon ([`live`]).

#![forbid(unsafe_code)]

pub mod config;
pub mod live;

pub use config::BeholderConfig;
