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

/// A child process killed and reaped when dropped (also when a test fails),
/// unless taken back with [`KillOnDrop::take`].
#[derive(Debug)]
pub struct KillOnDrop(Option<std::process::Child>);

impl KillOnDrop {
    /// Guards `child`.
    pub fn new(child: std::process::Child) -> KillOnDrop {
        KillOnDrop(Some(child))
    }

    /// The guarded child.
    pub fn child(&mut self) -> &mut std::process::Child {
        self.0.as_mut().expect("a child not taken yet")
    }

    /// Takes the child back (it is no longer killed on drop).
    pub fn take(&mut self) -> std::process::Child {
        self.0.take().expect("a child not taken yet")
    }
}

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        if let Some(c) = &mut self.0 {
            c.kill().ok();
            c.wait().ok();
        }
    }
}

/// The Python with the independent checkers: `MIMIKRY_PYTHON` (set by
/// `.ci/run` and `.ci/test`), else `python3`.
pub fn python() -> String {
    std::env::var("MIMIKRY_PYTHON").unwrap_or_else(|_| "python3".into())
}

/// Runs the checker `tests/python/<script>` with `args`; panics naming the
/// script when Python cannot run. Returns its output.
pub fn run_checker<I, S>(script: &str, args: I) -> std::process::Output
where
    I: IntoIterator<Item = S>,
    S: AsRef<std::ffi::OsStr>,
{
    std::process::Command::new(python())
        .arg(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("python")
                .join(script),
        )
        .args(args)
        .output()
        .unwrap_or_else(|e| {
            panic!("{script}: Python does not run ({e}); set MIMIKRY_PYTHON or run .ci/run")
        })
}
