//! The ray recording's file: the core decides what goes in, this writes it.

use std::path::{Path, PathBuf};

use mimikry_recording::{Content, FileHeader, RecordingError, Writer};

/// An open ray recording.
pub(super) struct Recorder {
    writer: Writer,
    command_id: u32,
}

impl Recorder {
    /// Creates `rays-UNIX_SECONDS.mrec` in `dir` with `metadata` and the
    /// `known` messages first (the spotters' Hello and CameraPose, so a
    /// replay knows them and their cameras); the error is the text for the
    /// Status.
    pub(super) fn start(
        dir: &Path,
        unix_ns: u64,
        command_id: u32,
        metadata: String,
        known: &[Vec<u8>],
    ) -> Result<Recorder, String> {
        std::fs::create_dir_all(dir)
            .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        let path = next_recording_path(dir, unix_ns / 1_000_000_000);
        let header = FileHeader {
            content: Content::Rays,
            metadata,
        };
        let mut writer =
            Writer::create(&path, &header).map_err(|e| format!("cannot record: {e}"))?;
        for message in known {
            writer
                .append(unix_ns, message)
                .map_err(|e| format!("cannot record: {e}"))?;
        }
        tracing::info!(path = %path.display(), "recording rays");
        Ok(Recorder { writer, command_id })
    }

    /// The file's path.
    pub(super) fn path(&self) -> &Path {
        self.writer.path()
    }

    /// Bytes written so far.
    pub(super) fn bytes(&self) -> u64 {
        self.writer.bytes()
    }

    /// Appends one message.
    pub(super) fn append(&mut self, unix_ns: u64, bytes: &[u8]) -> Result<(), RecordingError> {
        self.writer.append(unix_ns, bytes)
    }

    /// Syncs the file to disk; the error is the text for the Status.
    pub(super) fn finish(mut self) -> Result<(), String> {
        let path = self.writer.path().display().to_string();
        match self.writer.sync() {
            Ok(()) => {
                tracing::info!(%path, records = self.writer.records(), bytes = self.writer.bytes(), command = self.command_id, "recording finished");
                Ok(())
            }
            Err(e) => {
                tracing::error!(%path, error = %e, "recording not safely on disk");
                Err(format!("recording may be incomplete: {e}"))
            }
        }
    }
}

/// `rays-UNIX_SECONDS.mrec` in `dir`, with a suffix if that exists.
fn next_recording_path(dir: &Path, unix_s: u64) -> PathBuf {
    let mut path = dir.join(format!("rays-{unix_s}.mrec"));
    let mut n = 1;
    while path.exists() {
        path = dir.join(format!("rays-{unix_s}-{n}.mrec"));
        n += 1;
    }
    path
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recording_names_do_not_collide() {
        let dir = tempfile::tempdir().unwrap();
        let a = next_recording_path(dir.path(), 7);
        std::fs::write(&a, b"x").unwrap();
        let b = next_recording_path(dir.path(), 7);
        assert_ne!(a, b);
    }
}
