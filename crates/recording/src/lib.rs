//! The `.mrec` recording format (layout in this crate's README).
//!
//! A file header (magic, format version, what was recorded, TOML metadata such
//! as the rig the recording was made with, CRC32), then length-prefixed
//! records, each one encoded protocol message with its receive time and a
//! CRC32. The [`Writer`] appends and flushes each record with a single write,
//! so a process killed mid-recording loses at most the record being written.
//! The [`Reader`] returns every complete record before a truncated tail and
//! says where the tail starts; corruption in the middle is an error naming the
//! byte offset, or is skipped up to the next good record on request.

#![forbid(unsafe_code)]

use std::fs::File;
use std::io::{self, BufReader, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// First eight bytes of every recording (PNG-style: catches text-mode mangling).
pub const FILE_MAGIC: [u8; 8] = *b"\x89MREC\r\n\x1a";
/// The format version this crate writes and reads.
pub const FORMAT_VERSION: u16 = 1;
/// Marks the start of every record, so a reader can resynchronise.
pub const RECORD_SYNC: [u8; 4] = *b"RCRD";
/// Bytes before a record's message: sync, length, receive time.
pub const RECORD_HEAD_LEN: usize = 16;
/// Bytes after a record's message: CRC32.
pub const RECORD_TAIL_LEN: usize = 4;
/// Longest metadata block accepted (16 MiB).
pub const MAX_METADATA_BYTES: u32 = 16 * 1024 * 1024;
/// Fixed part of the file header before the metadata.
const FILE_HEAD_LEN: usize = 16;

/// What a recording holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Content {
    /// Ray messages from spotters (and the Hello messages that introduced them).
    Rays,
    /// Raw camera frames of one spotter.
    Frames,
    /// Any mix of protocol messages.
    Mixed,
}

impl Content {
    fn code(self) -> u16 {
        match self {
            Content::Rays => 1,
            Content::Frames => 2,
            Content::Mixed => 3,
        }
    }

    fn from_code(code: u16) -> Option<Self> {
        match code {
            1 => Some(Content::Rays),
            2 => Some(Content::Frames),
            3 => Some(Content::Mixed),
            _ => None,
        }
    }
}

/// The file header.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FileHeader {
    /// What was recorded.
    pub content: Content,
    /// Free-form TOML text: the rig or calibration the recording was made
    /// with, who wrote it, frame rate, ... (see the README).
    pub metadata: String,
}

/// One record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Record {
    /// 0-based position among the records read.
    pub index: u64,
    /// Byte offset of the record's sync marker in the file.
    pub offset: u64,
    /// When the recorder received the message, nanoseconds since the Unix epoch.
    pub received_unix_ns: u64,
    /// One encoded protocol message (decode with [`mimikry_protocol::decode`]).
    pub message: Vec<u8>,
}

impl Record {
    /// Decodes the record's protocol message.
    pub fn decode(
        &self,
        limits: &mimikry_protocol::DecodeLimits,
    ) -> Result<mimikry_protocol::Envelope, mimikry_protocol::DecodeError> {
        mimikry_protocol::decode(&self.message, limits)
    }
}

/// Where a truncated recording ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Truncation {
    /// 1-based number of the record that is cut off.
    pub record_number: u64,
    /// Byte offset where that record starts.
    pub offset: u64,
    /// Bytes of it present.
    pub bytes_present: u64,
}

impl std::fmt::Display for Truncation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "file ends inside record {} at byte {}; {} complete records read",
            self.record_number,
            self.offset,
            self.record_number - 1
        )
    }
}

/// A stretch of bytes skipped while resynchronising.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Skipped {
    /// First skipped byte.
    pub offset: u64,
    /// Bytes skipped.
    pub len: u64,
    /// Why the record there was rejected.
    pub reason: String,
}

/// Why a record is corrupt.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Corruption {
    /// The bytes where a record should start are not `RCRD`.
    #[error("no record marker (found {found:02x?})")]
    BadSync {
        /// What was there.
        found: [u8; 4],
    },
    /// The record claims more bytes than the reader accepts.
    #[error("record length {len} exceeds the limit of {max} bytes")]
    TooLong {
        /// Claimed message length.
        len: u32,
        /// The reader's limit.
        max: u32,
    },
    /// The CRC does not match the record's bytes.
    #[error("CRC mismatch (stored {stored:#010x}, computed {computed:#010x})")]
    BadCrc {
        /// CRC in the file.
        stored: u32,
        /// CRC of the bytes read.
        computed: u32,
    },
}

/// Errors of this crate.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// The file could not be opened, read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: io::Error,
    },
    /// The file does not start with the `.mrec` magic.
    #[error("{path}: not a Mimikry recording (first bytes {found:02x?})")]
    NotARecording {
        /// The file.
        path: PathBuf,
        /// The first bytes.
        found: Vec<u8>,
    },
    /// A format version this build cannot read.
    #[error(
        "{path}: recording format version {found} is not supported (this build reads {supported})"
    )]
    UnsupportedVersion {
        /// The file.
        path: PathBuf,
        /// Version in the file.
        found: u16,
        /// Version this crate reads.
        supported: u16,
    },
    /// The file header is damaged.
    #[error("{path}: damaged file header: {reason}")]
    BadHeader {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A record in the middle of the file is damaged.
    #[error("{path}: record {record_number} at byte {offset} is corrupt: {corruption}")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// 1-based record number.
        record_number: u64,
        /// Byte offset of the record.
        offset: u64,
        /// What is wrong.
        corruption: Corruption,
    },
    /// A message longer than a record may hold.
    #[error("{path}: message of {len} bytes is too long for a record")]
    MessageTooLong {
        /// The file.
        path: PathBuf,
        /// Message length.
        len: usize,
    },
}

fn record_crc(len: u32, received_unix_ns: u64, message: &[u8]) -> u32 {
    let mut h = crc32fast::Hasher::new();
    h.update(&len.to_le_bytes());
    h.update(&received_unix_ns.to_le_bytes());
    h.update(message);
    h.finalize()
}

/// Appends records to a new recording.
#[derive(Debug)]
pub struct Writer {
    path: PathBuf,
    file: File,
    records: u64,
    bytes: u64,
}

impl Writer {
    /// Creates (or truncates) `path` and writes the file header.
    pub fn create(path: impl AsRef<Path>, header: &FileHeader) -> Result<Writer, RecordingError> {
        let path = path.as_ref().to_path_buf();
        let io_err = |source| RecordingError::Io {
            path: path.clone(),
            source,
        };
        let metadata_len = u32::try_from(header.metadata.len())
            .ok()
            .filter(|&n| n <= MAX_METADATA_BYTES)
            .ok_or_else(|| RecordingError::BadHeader {
                path: path.clone(),
                reason: format!(
                    "metadata of {} bytes exceeds {MAX_METADATA_BYTES}",
                    header.metadata.len()
                ),
            })?;
        let mut bytes = Vec::with_capacity(FILE_HEAD_LEN + header.metadata.len() + 4);
        bytes.extend_from_slice(&FILE_MAGIC);
        bytes.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        bytes.extend_from_slice(&header.content.code().to_le_bytes());
        bytes.extend_from_slice(&metadata_len.to_le_bytes());
        bytes.extend_from_slice(header.metadata.as_bytes());
        let crc = crc32fast::hash(&bytes);
        bytes.extend_from_slice(&crc.to_le_bytes());
        let mut file = File::create(&path).map_err(io_err)?;
        file.write_all(&bytes).map_err(io_err)?;
        file.flush().map_err(io_err)?;
        Ok(Writer {
            bytes: bytes.len() as u64,
            path,
            file,
            records: 0,
        })
    }

    /// Appends one record with a single write. After it returns the record is
    /// in the operating system's hands: a `kill -9` of this process cannot lose it.
    pub fn append(&mut self, received_unix_ns: u64, message: &[u8]) -> Result<(), RecordingError> {
        let len = u32::try_from(message.len()).map_err(|_| RecordingError::MessageTooLong {
            path: self.path.clone(),
            len: message.len(),
        })?;
        let mut buf = Vec::with_capacity(RECORD_HEAD_LEN + message.len() + RECORD_TAIL_LEN);
        buf.extend_from_slice(&RECORD_SYNC);
        buf.extend_from_slice(&len.to_le_bytes());
        buf.extend_from_slice(&received_unix_ns.to_le_bytes());
        buf.extend_from_slice(message);
        buf.extend_from_slice(&record_crc(len, received_unix_ns, message).to_le_bytes());
        self.file
            .write_all(&buf)
            .and_then(|()| self.file.flush())
            .map_err(|source| RecordingError::Io {
                path: self.path.clone(),
                source,
            })?;
        self.records += 1;
        self.bytes += buf.len() as u64;
        Ok(())
    }

    /// Forces the data to the disk (survives a power cut, not only a crash).
    pub fn sync(&mut self) -> Result<(), RecordingError> {
        self.file.sync_data().map_err(|source| RecordingError::Io {
            path: self.path.clone(),
            source,
        })
    }

    /// Records written so far.
    pub fn records(&self) -> u64 {
        self.records
    }

    /// File size so far, bytes.
    pub fn bytes(&self) -> u64 {
        self.bytes
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// How to read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReadOptions {
    /// Skip a corrupt record up to the next good one instead of failing.
    pub skip_corrupt: bool,
    /// Longest record message accepted, bytes.
    pub max_record_bytes: u32,
}

impl Default for ReadOptions {
    /// Fail on corruption; records up to the protocol's hard payload ceiling.
    fn default() -> Self {
        ReadOptions {
            skip_corrupt: false,
            max_record_bytes: mimikry_protocol::HARD_MAX_PAYLOAD_BYTES
                + mimikry_protocol::HEADER_LEN as u32,
        }
    }
}

/// Reads a recording record by record.
#[derive(Debug)]
pub struct Reader<R> {
    path: PathBuf,
    input: R,
    header: FileHeader,
    options: ReadOptions,
    offset: u64,
    file_len: u64,
    records_read: u64,
    truncation: Option<Truncation>,
    skipped: Vec<Skipped>,
    done: bool,
}

/// Reads until `buf` is full or the input ends; returns the bytes read.
fn read_up_to(input: &mut impl Read, buf: &mut [u8]) -> io::Result<usize> {
    let mut filled = 0;
    while filled < buf.len() {
        match input.read(&mut buf[filled..]) {
            Ok(0) => break,
            Ok(n) => filled += n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(filled)
}

impl Reader<BufReader<File>> {
    /// Opens a recording file and reads its header.
    pub fn open(path: impl AsRef<Path>, options: ReadOptions) -> Result<Self, RecordingError> {
        let path = path.as_ref();
        let file = File::open(path).map_err(|source| RecordingError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Reader::new(path, BufReader::new(file), options)
    }
}

enum Step {
    Record(Record),
    End,
    Truncated(Truncation),
    Corrupt(Corruption),
}

impl<R: Read + Seek> Reader<R> {
    /// Reads the header from `input`; `path` only names the source in errors.
    pub fn new(path: &Path, mut input: R, options: ReadOptions) -> Result<Self, RecordingError> {
        let path = path.to_path_buf();
        let io_err = |source| RecordingError::Io {
            path: path.clone(),
            source,
        };
        let file_len = input.seek(SeekFrom::End(0)).map_err(io_err)?;
        input.seek(SeekFrom::Start(0)).map_err(io_err)?;
        let mut head = [0u8; FILE_HEAD_LEN];
        let got = read_up_to(&mut input, &mut head).map_err(io_err)?;
        if got < FILE_MAGIC.len() || head[..8] != FILE_MAGIC {
            return Err(RecordingError::NotARecording {
                path,
                found: head[..got.min(8)].to_vec(),
            });
        }
        if got < FILE_HEAD_LEN {
            return Err(RecordingError::BadHeader {
                path,
                reason: format!("file ends at byte {got}, inside the {FILE_HEAD_LEN}-byte header"),
            });
        }
        let version = u16::from_le_bytes([head[8], head[9]]);
        if version != FORMAT_VERSION {
            return Err(RecordingError::UnsupportedVersion {
                path,
                found: version,
                supported: FORMAT_VERSION,
            });
        }
        let content_code = u16::from_le_bytes([head[10], head[11]]);
        let metadata_len = u32::from_le_bytes([head[12], head[13], head[14], head[15]]);
        if metadata_len > MAX_METADATA_BYTES
            || u64::from(metadata_len) + (FILE_HEAD_LEN as u64) + 4 > file_len
        {
            return Err(RecordingError::BadHeader {
                path,
                reason: format!(
                    "metadata length {metadata_len} does not fit in a file of {file_len} bytes"
                ),
            });
        }
        let mut rest = vec![0u8; metadata_len as usize + 4];
        input.read_exact(&mut rest).map_err(io_err)?;
        let (metadata, crc_bytes) = rest.split_at(metadata_len as usize);
        let stored = u32::from_le_bytes([crc_bytes[0], crc_bytes[1], crc_bytes[2], crc_bytes[3]]);
        let mut h = crc32fast::Hasher::new();
        h.update(&head);
        h.update(metadata);
        let computed = h.finalize();
        if stored != computed {
            return Err(RecordingError::BadHeader {
                path,
                reason: format!("CRC mismatch (stored {stored:#010x}, computed {computed:#010x})"),
            });
        }
        let content =
            Content::from_code(content_code).ok_or_else(|| RecordingError::BadHeader {
                path: path.clone(),
                reason: format!("unknown content code {content_code}"),
            })?;
        let metadata =
            String::from_utf8(metadata.to_vec()).map_err(|e| RecordingError::BadHeader {
                path: path.clone(),
                reason: format!("metadata is not UTF-8: {e}"),
            })?;
        Ok(Reader {
            offset: (FILE_HEAD_LEN + rest.len()) as u64,
            path,
            input,
            header: FileHeader { content, metadata },
            options,
            file_len,
            records_read: 0,
            truncation: None,
            skipped: Vec::new(),
            done: false,
        })
    }

    /// The file header.
    pub fn header(&self) -> &FileHeader {
        &self.header
    }

    /// Set once the reader met a truncated tail.
    pub fn truncation(&self) -> Option<Truncation> {
        self.truncation
    }

    /// Byte ranges skipped (only with [`ReadOptions::skip_corrupt`]).
    pub fn skipped(&self) -> &[Skipped] {
        &self.skipped
    }

    fn io_err(&self, source: io::Error) -> RecordingError {
        RecordingError::Io {
            path: self.path.clone(),
            source,
        }
    }

    /// Tries to read a record at `self.offset` without changing state.
    fn step(&mut self) -> io::Result<Step> {
        let start = self.offset;
        self.input.seek(SeekFrom::Start(start))?;
        let mut head = [0u8; RECORD_HEAD_LEN];
        let got = read_up_to(&mut self.input, &mut head)?;
        let truncated = |present: u64| Truncation {
            record_number: self.records_read + 1,
            offset: start,
            bytes_present: present,
        };
        if got == 0 {
            return Ok(Step::End);
        }
        let sync = [head[0], head[1], head[2], head[3]];
        if got < 4 {
            // A partial marker is only a truncated tail if it is a prefix of one.
            return Ok(if head[..got] == RECORD_SYNC[..got] {
                Step::Truncated(truncated(got as u64))
            } else {
                Step::Corrupt(Corruption::BadSync { found: sync })
            });
        }
        if sync != RECORD_SYNC {
            return Ok(Step::Corrupt(Corruption::BadSync { found: sync }));
        }
        if got < RECORD_HEAD_LEN {
            return Ok(Step::Truncated(truncated(got as u64)));
        }
        let len = u32::from_le_bytes([head[4], head[5], head[6], head[7]]);
        if len > self.options.max_record_bytes {
            return Ok(Step::Corrupt(Corruption::TooLong {
                len,
                max: self.options.max_record_bytes,
            }));
        }
        let received_unix_ns = u64::from_le_bytes([
            head[8], head[9], head[10], head[11], head[12], head[13], head[14], head[15],
        ]);
        let total = (RECORD_HEAD_LEN + RECORD_TAIL_LEN) as u64 + u64::from(len);
        if start + total > self.file_len {
            return Ok(Step::Truncated(truncated(self.file_len - start)));
        }
        let mut body = vec![0u8; len as usize + RECORD_TAIL_LEN];
        self.input.read_exact(&mut body)?;
        let crc_at = len as usize;
        let stored = u32::from_le_bytes([
            body[crc_at],
            body[crc_at + 1],
            body[crc_at + 2],
            body[crc_at + 3],
        ]);
        body.truncate(crc_at);
        let computed = record_crc(len, received_unix_ns, &body);
        if stored != computed {
            return Ok(Step::Corrupt(Corruption::BadCrc { stored, computed }));
        }
        self.offset = start + total;
        let record = Record {
            index: self.records_read,
            offset: start,
            received_unix_ns,
            message: body,
        };
        self.records_read += 1;
        Ok(Step::Record(record))
    }

    /// The next complete record; `Ok(None)` at the end of the file or at a
    /// truncated tail (then [`Reader::truncation`] says where).
    pub fn next_record(&mut self) -> Result<Option<Record>, RecordingError> {
        if self.done {
            return Ok(None);
        }
        loop {
            let step = self.step().map_err(|e| self.io_err(e))?;
            match step {
                Step::Record(r) => return Ok(Some(r)),
                Step::End => {
                    self.done = true;
                    return Ok(None);
                }
                Step::Truncated(t) => {
                    self.done = true;
                    self.truncation = Some(t);
                    return Ok(None);
                }
                Step::Corrupt(corruption) => {
                    if !self.options.skip_corrupt {
                        self.done = true;
                        return Err(RecordingError::Corrupt {
                            path: self.path.clone(),
                            record_number: self.records_read + 1,
                            offset: self.offset,
                            corruption,
                        });
                    }
                    self.resync(corruption)?;
                }
            }
        }
    }

    /// Moves `self.offset` to the next byte position that starts a good
    /// record (or the end of the file), noting the skipped range.
    fn resync(&mut self, corruption: Corruption) -> Result<(), RecordingError> {
        let bad_at = self.offset;
        let mut candidate = bad_at + 1;
        loop {
            if candidate >= self.file_len {
                self.offset = self.file_len;
                break;
            }
            self.offset = candidate;
            match self.step().map_err(|e| self.io_err(e))? {
                Step::Record(_) => {
                    // Re-read it as the next record: step() advanced past it.
                    self.records_read -= 1;
                    self.offset = candidate;
                    break;
                }
                Step::End => break,
                // A cut-off record after garbage: stop there, it is the tail.
                Step::Truncated(_) => {
                    self.offset = candidate;
                    break;
                }
                Step::Corrupt(_) => candidate += 1,
            }
        }
        self.skipped.push(Skipped {
            offset: bad_at,
            len: self.offset - bad_at,
            reason: corruption.to_string(),
        });
        Ok(())
    }
}

impl<R: Read + Seek> Iterator for Reader<R> {
    type Item = Result<Record, RecordingError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_record().transpose()
    }
}

/// A whole recording in memory.
#[derive(Debug, Clone)]
pub struct Recording {
    /// The file header.
    pub header: FileHeader,
    /// Every complete record.
    pub records: Vec<Record>,
    /// Where a truncated tail starts, if the file is cut off.
    pub truncation: Option<Truncation>,
    /// Ranges skipped over corrupt data.
    pub skipped: Vec<Skipped>,
}

/// Reads a whole recording.
pub fn read_all(path: impl AsRef<Path>, options: ReadOptions) -> Result<Recording, RecordingError> {
    let mut reader = Reader::open(path, options)?;
    collect(&mut reader)
}

/// Reads a whole recording held in memory; `name` names it in errors.
pub fn read_all_bytes(
    name: &Path,
    bytes: &[u8],
    options: ReadOptions,
) -> Result<Recording, RecordingError> {
    let mut reader = Reader::new(name, io::Cursor::new(bytes), options)?;
    collect(&mut reader)
}

fn collect<R: Read + Seek>(reader: &mut Reader<R>) -> Result<Recording, RecordingError> {
    let mut records = Vec::new();
    while let Some(r) = reader.next_record()? {
        records.push(r);
    }
    Ok(Recording {
        header: reader.header.clone(),
        records,
        truncation: reader.truncation,
        skipped: reader.skipped.clone(),
    })
}

#[cfg(test)]
mod tests;
