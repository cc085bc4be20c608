//! The beholder: the Mimikry server.
//!
//! The algorithms live in `mimikry-reconstruction` (pure); this crate adds
//! the configuration, the offline commands over recordings ([`offline`])
//! the ZeroMQ daemon ([`live`]) and `beholder send` ([`send`]).

#![forbid(unsafe_code)]

pub mod config;
pub mod live;
pub mod offline;
pub mod send;

pub use config::BeholderConfig;
