//! `file:`: recorded frames (`FRAMES.mrec`) or image files (a directory
//! or a glob), played in order and from the start again at the end.

use std::path::{Path, PathBuf};

use mimikry_protocol::{DecodeLimits, Message};
use mimikry_recording::{ReadOptions, Reader};
use mimikry_sim::render::GreyImage;

use super::{CaptureRequest, FrameSource, GreyView, SourceError};

/// Reads an image file (PGM, PNG or JPEG) as 8-bit grey.
pub fn read_grey_image(path: &Path) -> Result<GreyImage, SourceError> {
    let bad = |reason: String| SourceError::File {
        path: path.display().to_string(),
        reason,
    };
    if !path.is_file() {
        return Err(bad("no such file".into()));
    }
    let image = image::ImageReader::open(path)
        .and_then(|r| r.with_guessed_format())
        .map_err(|e| bad(e.to_string()))?
        .decode()
        .map_err(|e| bad(format!("not an image it can read: {e}")))?
        .into_luma8();
    Ok(GreyImage {
        width: image.width(),
        height: image.height(),
        data: image.into_raw(),
    })
}

/// The image files a `--input` / `--images` argument names: a directory
/// (its `.pgm`, `.png`, `.jpg` files), a glob pattern, or one file; sorted.
pub fn image_paths(spec: &str) -> Result<Vec<PathBuf>, SourceError> {
    let bad = |reason: String| SourceError::File {
        path: spec.to_string(),
        reason,
    };
    let p = Path::new(spec);
    let mut paths: Vec<PathBuf> = if p.is_dir() {
        let entries = std::fs::read_dir(p).map_err(|e| bad(e.to_string()))?;
        entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                    ["pgm", "png", "jpg", "jpeg"].contains(&e.to_ascii_lowercase().as_str())
                })
            })
            .collect()
    } else if p.is_file() {
        vec![p.to_path_buf()]
    } else {
        glob::glob(spec)
            .map_err(|e| bad(format!("not a file, directory or glob pattern: {e}")))?
            .filter_map(Result::ok)
            .filter(|p| p.is_file())
            .collect()
    };
    paths.sort();
    if paths.is_empty() {
        return Err(bad("no image files found".into()));
    }
    Ok(paths)
}

enum FileKind {
    Recording {
        path: PathBuf,
        reader: Box<Reader<std::io::BufReader<std::fs::File>>>,
    },
    Images {
        paths: Vec<PathBuf>,
        next: usize,
    },
}

/// Recorded frames (`file:FRAMES.mrec`) or image files (`file:DIR` or
/// `file:GLOB`), played in order and from the start again at the end.
pub struct FileSource {
    spec: String,
    kind: FileKind,
    frame: GreyImage,
    size: (u32, u32),
    /// The frame read at opening has not been served yet.
    first_pending: bool,
}

impl std::fmt::Debug for FileSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FileSource")
            .field("spec", &self.spec)
            .field("size", &self.size)
            .finish_non_exhaustive()
    }
}

fn open_frames(path: &Path) -> Result<Box<Reader<std::io::BufReader<std::fs::File>>>, SourceError> {
    Reader::open(path, ReadOptions::default())
        .map(Box::new)
        .map_err(|e| SourceError::File {
            path: path.display().to_string(),
            reason: e.to_string(),
        })
}

impl FileSource {
    /// Opens `spec` (the part after `file:`) and reads its first frame, so
    /// the size is known and a bad file fails at start-up.
    pub fn open(spec: &str) -> Result<FileSource, SourceError> {
        let is_recording = spec.to_ascii_lowercase().ends_with(".mrec");
        let kind = if is_recording {
            let path = PathBuf::from(spec);
            let reader = open_frames(&path)?;
            FileKind::Recording { path, reader }
        } else {
            FileKind::Images {
                paths: image_paths(spec)?,
                next: 0,
            }
        };
        let mut source = FileSource {
            spec: spec.to_string(),
            kind,
            frame: GreyImage {
                width: 0,
                height: 0,
                data: Vec::new(),
            },
            size: (0, 0),
            first_pending: false,
        };
        source.advance()?;
        source.size = (source.frame.width, source.frame.height);
        // The first capture serves the frame just read.
        source.first_pending = true;
        Ok(source)
    }

    fn advance(&mut self) -> Result<(), SourceError> {
        match &mut self.kind {
            FileKind::Images { paths, next } => {
                let path = &paths[*next % paths.len()];
                *next += 1;
                self.frame = read_grey_image(path)?;
            }
            FileKind::Recording { path, reader } => {
                let bad = |reason: String| SourceError::File {
                    path: path.display().to_string(),
                    reason,
                };
                let mut restarted = false;
                loop {
                    let record = reader.next_record().map_err(|e| bad(e.to_string()))?;
                    let Some(record) = record else {
                        if restarted {
                            return Err(bad("holds no Frame records".into()));
                        }
                        restarted = true;
                        *reader = open_frames(path)?;
                        continue;
                    };
                    let limits = DecodeLimits {
                        max_payload_bytes: mimikry_protocol::HARD_MAX_PAYLOAD_BYTES,
                    };
                    let env = record.decode(&limits).map_err(|e| {
                        bad(format!(
                            "record {} at byte {}: {e}",
                            record.index + 1,
                            record.offset
                        ))
                    })?;
                    if let Message::Frame(f) = env.message {
                        if f.pixels.len() as u64 != u64::from(f.width_px) * u64::from(f.height_px) {
                            return Err(bad(format!(
                                "record {}: frame of {}x{} holds {} bytes",
                                record.index + 1,
                                f.width_px,
                                f.height_px,
                                f.pixels.len()
                            )));
                        }
                        self.frame = GreyImage {
                            width: f.width_px,
                            height: f.height_px,
                            data: f.pixels,
                        };
                        break;
                    }
                }
            }
        }
        if self.size != (0, 0) && (self.frame.width, self.frame.height) != self.size {
            return Err(SourceError::File {
                path: self.spec.clone(),
                reason: format!(
                    "frame of {}x{} among frames of {}x{}",
                    self.frame.width, self.frame.height, self.size.0, self.size.1
                ),
            });
        }
        Ok(())
    }
}

impl FrameSource for FileSource {
    fn describe(&self) -> String {
        format!("file:{}", self.spec)
    }

    fn size(&self) -> (u32, u32) {
        self.size
    }

    fn capture(&mut self, _request: &CaptureRequest) -> Result<GreyView<'_>, SourceError> {
        if !std::mem::take(&mut self.first_pending) {
            self.advance()?;
        }
        Ok(self.frame.view())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::source::ir;

    #[test]
    fn recorded_frames_play_in_order_and_loop() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("frames.mrec");
        let mut w = mimikry_recording::Writer::create(
            &path,
            &mimikry_recording::FileHeader {
                content: mimikry_recording::Content::Frames,
                metadata: String::new(),
            },
        )
        .unwrap();
        for k in 0..3u8 {
            let env = mimikry_protocol::Envelope {
                spotter_id: 1,
                frame: u64::from(k),
                sender_epoch: 1,
                sent_unix_ns: 0,
                message: Message::Frame(mimikry_protocol::Frame {
                    width_px: 4,
                    height_px: 2,
                    captured_unix_ns: 0,
                    pixels: vec![k; 8],
                }),
            };
            w.append(0, &mimikry_protocol::encode(&env).unwrap())
                .unwrap();
        }
        drop(w);
        let mut s = FileSource::open(path.to_str().unwrap()).unwrap();
        assert_eq!(s.size(), (4, 2));
        let seen: Vec<u8> = (0..5).map(|k| s.capture(&ir(k)).unwrap().data[0]).collect();
        assert_eq!(seen, [0, 1, 2, 0, 1]);
    }

    #[test]
    fn an_unreadable_image_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("broken.png");
        std::fs::write(&path, b"not a png").unwrap();
        let e = read_grey_image(&path).unwrap_err();
        assert!(e.to_string().contains("broken.png"), "{e}");
    }
}
