//! Helpers for the system tests: the workspace's binaries, built by the
//! same `cargo test --workspace` run.

#![forbid(unsafe_code)]

use std::path::PathBuf;

/// The path of workspace binary `name` (`mimikry-sim`, `beholder`, ...),
/// next to this test executable's `deps` directory.
pub fn binary(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("the test executable has a path");
    let dir = exe
        .parent()
        .and_then(|deps| deps.parent())
        .expect("target/<profile>/deps");
    let path = dir.join(name);
    assert!(
        path.exists(),
        "{} is not built: run `cargo test --workspace` (it builds every binary of the workspace)",
        path.display()
    );
    path
}
