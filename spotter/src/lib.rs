//! The spotter: the camera daemon that runs on every Raspberry Pi camera
//! (thesis chapter 5.2). It captures a frame when the beholder triggers,
//! finds the markers, turns them into world rays and pushes them to the
//! beholder; it estimates its own pose from the floor target and keeps the
//! IR LEDs on while it detects.
//!
//! - [`source`]: the frame sources behind one trait (`rpicam:`, `v4l2:`,
//!   `sim:`, `file:`).
//! - [`leds`]: the Bright Pi driver over `embedded-hal`.
//! - [`calib`]: intrinsic calibration and pose estimation (OpenCV).
//! - [`state`]: the pure state machine.
//! - [`rays`]: blobs to world rays.
//! - [`daemon`]: `spotter run` (sockets, threads).
//! - [`offline`]: `spotter detect`, `calibrate-intrinsics`, `estimate-pose`.
//! - [`probe`]: `spotter probe` (the cameras there are, a few frames measured).

#![forbid(unsafe_code)]

pub mod calib;
pub mod config;
pub mod daemon;
pub mod leds;
pub mod offline;
pub mod preview;
pub mod probe;
pub mod rays;
pub mod source;
pub mod state;
