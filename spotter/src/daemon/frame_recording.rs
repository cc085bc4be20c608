//! A frame recording: the frames go to the `spotter-rec` thread, which
//! writes them into a `.mrec` file, so the trigger loop never waits on
//! the disk.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::sync::mpsc::{SyncSender, TrySendError, sync_channel};
use std::time::Instant;

use anyhow::{Context, Result};
use mimikry_protocol::{Envelope, Message, encode};

use super::unix_ns;

/// A frame recording in progress: frames go to the writer thread.
pub(super) struct FrameRecording {
    path: PathBuf,
    tx: SyncSender<(u64, u64, Vec<u8>)>,
    pub(super) frames: u64,
    pub(super) dropped: u64,
    bytes: Arc<std::sync::atomic::AtomicU64>,
    started: Instant,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl FrameRecording {
    pub(super) fn start(
        dir: &Path,
        name: &str,
        spotter_id: u16,
        epoch: u64,
        size: (u32, u32),
    ) -> Result<FrameRecording> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let stamp = unix_ns() / 1_000_000_000;
        let mut path = dir.join(format!("frames-{name}-{stamp}.mrec"));
        let mut n = 1;
        while path.exists() {
            path = dir.join(format!("frames-{name}-{stamp}-{n}.mrec"));
            n += 1;
        }
        let metadata = format!(
            "# Frame recording of a spotter.\nspotter_id = {spotter_id}\nname = {name:?}\nwidth_px = {}\nheight_px = {}\n",
            size.0, size.1
        );
        let mut writer = mimikry_recording::Writer::create(
            &path,
            &mimikry_recording::FileHeader {
                content: mimikry_recording::Content::Frames,
                metadata,
            },
        )
        .with_context(|| format!("creating {}", path.display()))?;
        let (tx, rx) = sync_channel::<(u64, u64, Vec<u8>)>(8);
        let bytes = Arc::new(std::sync::atomic::AtomicU64::new(0));
        let bytes_w = bytes.clone();
        let (w, h) = size;
        let thread = std::thread::Builder::new()
            .name("spotter-rec".into())
            .spawn(move || {
                for (frame, captured_unix_ns, pixels) in rx {
                    let env = Envelope {
                        spotter_id,
                        frame,
                        sender_epoch: epoch,
                        sent_unix_ns: captured_unix_ns,
                        message: Message::Frame(mimikry_protocol::Frame {
                            width_px: w,
                            height_px: h,
                            captured_unix_ns,
                            pixels,
                        }),
                    };
                    let result = encode(&env)
                        .map_err(|e| e.to_string())
                        .and_then(|b| writer.append(unix_ns(), &b).map_err(|e| e.to_string()));
                    if let Err(e) = result {
                        tracing::error!(error = %e, "frame recording failed; stopping it");
                        break;
                    }
                    bytes_w.store(writer.bytes(), Ordering::Relaxed);
                }
                if let Err(e) = writer.sync() {
                    tracing::error!(error = %e, "finishing the frame recording");
                }
            })
            .context("starting the recording thread")?;
        tracing::info!(path = %path.display(), "frame recording started");
        Ok(FrameRecording {
            path,
            tx,
            frames: 0,
            dropped: 0,
            bytes,
            started: Instant::now(),
            thread: Some(thread),
        })
    }

    pub(super) fn push(&mut self, frame: u64, data: &[u8]) {
        match self.tx.try_send((frame, unix_ns(), data.to_vec())) {
            Ok(()) => self.frames += 1,
            Err(TrySendError::Full(_)) => self.dropped += 1,
            Err(TrySendError::Disconnected(_)) => self.dropped += 1,
        }
    }

    pub(super) fn summary(&self) -> String {
        format!(
            "recording {} ({} frames, {:.0} s, {:.1} MB, {} dropped)",
            self.path.display(),
            self.frames,
            self.started.elapsed().as_secs_f64(),
            self.bytes.load(Ordering::Relaxed) as f64 / 1e6,
            self.dropped
        )
    }

    pub(super) fn finish(mut self) -> String {
        let summary = self.summary();
        let (tx, _) = sync_channel(1);
        drop(std::mem::replace(&mut self.tx, tx));
        if let Some(t) = self.thread.take() {
            t.join().ok();
        }
        tracing::info!(%summary, "frame recording finished");
        summary
    }
}
