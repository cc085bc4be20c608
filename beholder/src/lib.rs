//! The beholder: the Mimikry server.
//!
//! The algorithms live in `mimikry-reconstruction` (pure); this crate adds
//! the configuration, the offline commands over recordings ([`offline`])
//! and the ZeroMQ daemon ([`live`]).

#![forbid(unsafe_code)]

pub mod config;
pub mod live;
pub mod offline;

pub use config::BeholderConfig;
