//! Reconstruction and labelling against the virtual studio's truth.
//!
//! Every scenario: builtin:ring6, pixel noise 0.2 px, the actor starting in
//! a T-pose; the processor starts matching at the first frame. Labels are
//! right in a frame when every joint measured that frame lies within 30 mm
//! of its own true joint (a swapped or mislabelled joint is far from it).
//!
//! `harness.rs` holds the scenarios, the run and the scoring; the tests
//! are grouped by what they hold: `labels.rs` (accuracy and labels on the
//! built-in, procedural and real motions, on six and four cameras),
//! `recovery.rs` (hidden limbs, lost and resumed tracking, a dead camera),
//! `points.rs` (the intersections against the reference and the truth).

#![expect(clippy::unwrap_used, reason = "test fixtures fail loudly")]

mod harness;
mod labels;
mod points;
mod recovery;
