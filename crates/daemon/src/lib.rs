//! What every Mimikry daemon (spotter, beholder, mimic, demo) repeats, in
//! one place: a TOML config loaded with one error type, logging set up the
//! same way (one variable, `MIMIKRY_LOG`; colour only on a terminal), the
//! stop flag raised by SIGINT and SIGTERM, and the wall clock in
//! nanoseconds since the Unix epoch; [`send`], one command to a
//! running beholder with its acknowledgements; and [`keys`], the studio's
//! CURVE key files and the allow list of clients with their roles.

#![forbid(unsafe_code)]

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{SystemTime, UNIX_EPOCH};

use serde::de::DeserializeOwned;

pub mod keys;
pub mod send;

/// Why a configuration cannot be used. Every variant names the file; a
/// parse error also the line and key, an invalid value the key.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file cannot be read.
    #[error("config {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// Not valid TOML for this config (malformed, a wrong type, an unknown key).
    #[error("config {path}: {reason}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's message, on one line (names the line and key).
        reason: String,
    },
    /// A value out of range.
    #[error("config {path}: key `{key}`: {reason}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The key, dotted (`timing.trigger_rate_hz`).
        key: &'static str,
        /// What is wrong.
        reason: String,
    },
}

impl ConfigError {
    /// An out-of-range `key` in the config at `path`.
    pub fn invalid(path: &Path, key: &'static str, reason: impl Into<String>) -> ConfigError {
        ConfigError::Invalid {
            path: path.to_path_buf(),
            key,
            reason: reason.into(),
        }
    }
}

/// Parses config text; `path` says where it came from (for the errors).
pub fn parse_toml<T: DeserializeOwned>(path: &Path, text: &str) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| ConfigError::Parse {
        path: path.to_path_buf(),
        reason: e.to_string().trim_end().replace('\n', " "),
    })
}

/// Reads and parses the config file at `path` (checking its values is the
/// config's own business).
pub fn load_toml<T: DeserializeOwned>(path: &Path) -> Result<T, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    parse_toml(path, &text)
}

/// The environment variable that sets the log filter of every daemon
/// (`tracing`'s `EnvFilter` syntax, e.g. `debug` or `info,beholder=trace`).
pub const LOG_VARIABLE: &str = "MIMIKRY_LOG";

/// Logs to stderr, filtered by `MIMIKRY_LOG` or else `default_filter`;
/// colour codes only when stderr is a terminal (never in a log file).
pub fn init_logging(default_filter: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_env(LOG_VARIABLE)
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default_filter));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr)
        .init();
}

/// A flag that SIGINT and SIGTERM raise (the daemons finish their frame,
/// close their recordings and exit).
pub fn stop_on_signals() -> std::io::Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, stop.clone())?;
    }
    Ok(stop)
}

/// Writes `text` to `path` through `path` with the extension `.toml.tmp`
/// and a rename, so that a reader meanwhile finds the old file or the new
/// one, never half of one (the saved skeleton, the allow list).
pub fn write_replacing(path: &Path, text: &str) -> std::io::Result<()> {
    let tmp = path.with_extension("toml.tmp");
    std::fs::write(&tmp, text)?;
    std::fs::rename(&tmp, path)
}

/// Wall clock, nanoseconds since the Unix epoch (0 before 1970).
pub fn unix_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, serde::Deserialize, PartialEq)]
    #[serde(deny_unknown_fields)]
    struct Cfg {
        rate_hz: f64,
    }

    #[test]
    fn errors_name_the_file_and_the_key() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.toml");
        let e = load_toml::<Cfg>(&path).unwrap_err().to_string();
        assert!(e.contains("x.toml"), "{e}");
        std::fs::write(&path, "rate_hz = 60.0\nspeed = 1\n").unwrap();
        let e = load_toml::<Cfg>(&path).unwrap_err().to_string();
        assert!(
            e.contains("x.toml") && e.contains("speed") && !e.contains('\n'),
            "{e}"
        );
        std::fs::write(&path, "rate_hz = \"fast\"\n").unwrap();
        let e = load_toml::<Cfg>(&path).unwrap_err().to_string();
        assert!(e.contains("rate_hz") && e.contains("line 1"), "{e}");
        std::fs::write(&path, "rate_hz = 60.0\n").unwrap();
        assert_eq!(load_toml::<Cfg>(&path).unwrap(), Cfg { rate_hz: 60.0 });
        let e = ConfigError::invalid(&path, "rate_hz", "must be positive").to_string();
        assert!(
            e.contains("x.toml") && e.contains("`rate_hz`: must be positive"),
            "{e}"
        );
    }

    #[test]
    fn the_clock_is_after_2020() {
        assert!(unix_ns() > 1_577_836_800_000_000_000);
    }

    /// On Linux the daemons link the system's libzmq (.cargo/config.toml),
    /// which has CURVE; the copy zmq-sys would build has not.
    #[cfg(all(
        target_os = "linux",
        any(target_arch = "x86_64", target_arch = "aarch64")
    ))]
    #[test]
    fn the_linked_zeromq_is_the_systems_with_curve() {
        assert_eq!(zmq::has("curve"), Some(true), "libzmq {:?}", zmq::version());
        assert!(zmq::CurveKeyPair::new().is_ok());
    }
}
