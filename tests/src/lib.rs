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

/// A child started in a process group of its own, the whole group killed
/// and the child reaped when dropped: for `xvfb-run`, whose X server and
/// program would outlive a kill of the script alone.
#[derive(Debug)]
pub struct GroupKillOnDrop(std::process::Child);

impl GroupKillOnDrop {
    /// Spawns `command` as the leader of a new process group.
    pub fn spawn(command: &mut std::process::Command) -> std::io::Result<GroupKillOnDrop> {
        use std::os::unix::process::CommandExt;
        command.process_group(0).spawn().map(GroupKillOnDrop)
    }

    /// Waits up to `timeout` for the child to exit; `None` if it is still running.
    pub fn wait_for(
        &mut self,
        timeout: std::time::Duration,
    ) -> std::io::Result<Option<std::process::ExitStatus>> {
        let until = std::time::Instant::now() + timeout;
        loop {
            if let Some(s) = self.0.try_wait()? {
                return Ok(Some(s));
            }
            if std::time::Instant::now() > until {
                return Ok(None);
            }
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
    }
}

impl Drop for GroupKillOnDrop {
    fn drop(&mut self) {
        // The group's id is the leader's pid.
        std::process::Command::new("kill")
            .args(["-KILL", "--", &format!("-{}", self.0.id())])
            .stderr(std::process::Stdio::null())
            .status()
            .ok();
        self.0.wait().ok();
    }
}
