//! The studio's CURVE keys: key pairs in ZeroMQ's certificate files (the
//! format of czmq's `zcert` and pyzmq's `zmq.auth`, so any ZeroMQ client
//! reads them), secret files refused when others may read them (as ssh
//! refuses a private key), and the allow list of the clients the beholder
//! admits, each with its role ([`allow`]).
//!
//! Files: `NAME.key` holds the public key, `NAME.key_secret` the pair.
//! The allow list is TOML:
//!
//! ```toml
//! [[client]]
//! name = "cam1"
//! public_key = "rq:rM>}U?@Lns47E1%kR.o@n%FcmmsL/@{H8]yf7" # Z85, 40 characters
//! role = "spotter"                                     # spotter, operator or viewer
//! ```

use std::fmt;
use std::io::Write;
use std::path::{Path, PathBuf};

pub mod allow;
pub use allow::{AllowList, Client, Role};

/// Why a key file or the allow list cannot be used. Every variant names
/// the file.
#[derive(Debug, thiserror::Error)]
pub enum KeyError {
    /// The file cannot be read.
    #[error("key file {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The file cannot be written (or exists already: keys are never
    /// overwritten).
    #[error("key file {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// Not a certificate or allow list as described in this module.
    #[error("key file {path}: {reason}")]
    Malformed {
        /// The file.
        path: PathBuf,
        /// What is wrong, and on which line where there is one.
        reason: String,
    },
    /// A secret key that others than its owner may read.
    #[error(
        "key file {path}: readable by others (mode {mode:o}): a secret key must be the owner's alone (chmod 600 {path})"
    )]
    Exposed {
        /// The file.
        path: PathBuf,
        /// Its permission bits.
        mode: u32,
    },
    /// libzmq cannot make a key pair (built without CURVE).
    #[error("cannot make a CURVE key pair: {reason} (libzmq without CURVE?)")]
    Generate {
        /// libzmq's error.
        reason: String,
    },
}

const Z85: &[u8; 85] =
    b"0123456789abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ.-:+=^!/*?&<>()[]{}@%$#";

/// A CURVE key: 32 bytes, written as 40 characters of Z85.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct Key(pub [u8; 32]);

impl Key {
    /// The key's Z85 text (ZeroMQ's 32/Z85 spec).
    pub fn z85(&self) -> String {
        let mut text = String::with_capacity(40);
        for chunk in self.0.chunks(4) {
            let mut value = u32::from_be_bytes([chunk[0], chunk[1], chunk[2], chunk[3]]);
            let mut digits = [0u8; 5];
            for d in digits.iter_mut().rev() {
                *d = Z85[(value % 85) as usize];
                value /= 85;
            }
            text.extend(digits.iter().map(|&b| b as char));
        }
        text
    }

    /// A key from its Z85 text: exactly 40 characters of the Z85
    /// alphabet, each group of five at most 2^32 - 1.
    pub fn from_z85(text: &str) -> Result<Key, String> {
        let bytes = text.as_bytes();
        if bytes.len() != 40 {
            return Err(format!(
                "a key is 40 characters of Z85, not {}",
                text.chars().count()
            ));
        }
        let mut key = [0u8; 32];
        for (group, out) in bytes.chunks(5).zip(key.chunks_mut(4)) {
            let mut value: u64 = 0;
            for &c in group {
                let Some(digit) = Z85.iter().position(|&z| z == c) else {
                    return Err(format!("{:?} is not a Z85 character", c as char));
                };
                value = value * 85 + digit as u64;
            }
            let value = u32::try_from(value).map_err(|_| "not a Z85 key (a group too large)")?;
            out.copy_from_slice(&value.to_be_bytes());
        }
        Ok(Key(key))
    }
}

impl fmt::Display for Key {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.z85())
    }
}

/// Only the public half is ever shown.
impl fmt::Debug for Key {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Key({})", self.z85())
    }
}

/// A client's or the beholder's key pair.
#[derive(Clone)]
pub struct KeyPair {
    /// Given to the other side.
    pub public: Key,
    /// Never leaves its owner.
    pub secret: Key,
}

impl fmt::Debug for KeyPair {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "KeyPair {{ public: {}, secret: <hidden> }}", self.public)
    }
}

/// A new key pair from libzmq (libsodium's random numbers).
pub fn generate() -> Result<KeyPair, KeyError> {
    let pair = zmq::CurveKeyPair::new().map_err(|e| KeyError::Generate {
        reason: e.to_string(),
    })?;
    Ok(KeyPair {
        public: Key(pair.public_key),
        secret: Key(pair.secret_key),
    })
}

/// The public and the secret certificate's paths for `name` in `dir`.
pub fn key_paths(dir: &Path, name: &str) -> (PathBuf, PathBuf) {
    (
        dir.join(format!("{name}.key")),
        dir.join(format!("{name}.key_secret")),
    )
}

/// Writes `pair` as `NAME.key` (public, mode 644) and `NAME.key_secret`
/// (mode 600) in `dir`; refuses to overwrite either. Returns the paths.
pub fn write_pair(dir: &Path, name: &str, pair: &KeyPair) -> Result<(PathBuf, PathBuf), KeyError> {
    let (public_path, secret_path) = key_paths(dir, name);
    let public = certificate(name, &pair.public, None);
    let secret = certificate(name, &pair.public, Some(&pair.secret));
    write_new(&secret_path, &secret, 0o600)?;
    write_new(&public_path, &public, 0o644)?;
    Ok((public_path, secret_path))
}

fn certificate(name: &str, public: &Key, secret: Option<&Key>) -> String {
    let kind = if secret.is_some() {
        "Secret Certificate: never give it away; the owner alone may read it"
    } else {
        "Public Certificate: it may be shown to anyone"
    };
    let mut text = format!(
        "#   ZeroMQ CURVE {kind}\n#   Mimikry {name}\n\nmetadata\n    name = \"{name}\"\ncurve\n    public-key = \"{public}\"\n"
    );
    if let Some(secret) = secret {
        text.push_str(&format!("    secret-key = \"{secret}\"\n"));
    }
    text
}

fn write_new(path: &Path, text: &str, mode: u32) -> Result<(), KeyError> {
    let err = |source| KeyError::Write {
        path: path.to_path_buf(),
        source,
    };
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create_new(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.mode(mode);
    }
    #[cfg(not(unix))]
    let _ = mode;
    let mut file = options.open(path).map_err(err)?;
    file.write_all(text.as_bytes()).map_err(err)?;
    file.sync_all().map_err(err)
}

/// A certificate's keys: its public key and, in a secret certificate,
/// the secret one. `path` names it in the errors.
pub fn parse_certificate(path: &Path, text: &str) -> Result<(Key, Option<Key>), KeyError> {
    let malformed = |reason: String| KeyError::Malformed {
        path: path.to_path_buf(),
        reason,
    };
    let mut public = None;
    let mut secret = None;
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        let slot = if line.starts_with("public-key") {
            &mut public
        } else if line.starts_with("secret-key") {
            &mut secret
        } else {
            continue;
        };
        let value = line
            .split_once('=')
            .map(|(_, v)| v.trim().trim_matches(|c: char| c == '"' || c == '\''))
            .ok_or_else(|| malformed(format!("line {}: no `=`", n + 1)))?;
        let key = Key::from_z85(value).map_err(|e| malformed(format!("line {}: {e}", n + 1)))?;
        if slot.replace(key).is_some() {
            return Err(malformed(format!(
                "line {}: a second key of this kind",
                n + 1
            )));
        }
    }
    let public = public.ok_or_else(|| malformed("no `public-key = \"...\"` line".into()))?;
    Ok((public, secret))
}

fn read(path: &Path) -> Result<String, KeyError> {
    std::fs::read_to_string(path).map_err(|source| KeyError::Read {
        path: path.to_path_buf(),
        source,
    })
}

/// The public key in the certificate at `path` (public or secret).
pub fn read_public(path: &Path) -> Result<Key, KeyError> {
    Ok(parse_certificate(path, &read(path)?)?.0)
}

/// The key pair in the secret certificate at `path`, refused when its
/// group or others may read or write it.
pub fn read_pair(path: &Path) -> Result<KeyPair, KeyError> {
    let (public, secret) = parse_certificate(path, &read(path)?)?;
    let secret = secret.ok_or_else(|| KeyError::Malformed {
        path: path.to_path_buf(),
        reason: "no `secret-key = \"...\"` line: this is a public certificate".into(),
    })?;
    check_private(path)?;
    Ok(KeyPair { public, secret })
}

/// Refuses a file that its group or others may read or write.
pub fn check_private(path: &Path) -> Result<(), KeyError> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let meta = std::fs::metadata(path).map_err(|source| KeyError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        let mode = meta.permissions().mode() & 0o777;
        if mode & 0o077 != 0 {
            return Err(KeyError::Exposed {
                path: path.to_path_buf(),
                mode,
            });
        }
    }
    #[cfg(not(unix))]
    let _ = path;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn z85_is_zeromqs() {
        // The spec's example (rfc.zeromq.org 32/Z85): 86 4F D2 6F B5 59 F7 5B
        // is "HelloWorld"; a key is eight such groups.
        let mut bytes = [0u8; 32];
        for chunk in bytes.chunks_mut(8) {
            chunk.copy_from_slice(&[0x86, 0x4F, 0xD2, 0x6F, 0xB5, 0x59, 0xF7, 0x5B]);
        }
        assert_eq!(Key(bytes).z85(), "HelloWorld".repeat(4));
        assert_eq!(Key::from_z85(&"HelloWorld".repeat(4)), Ok(Key(bytes)));
        // libzmq's own encoder agrees.
        let pair = generate().unwrap();
        assert_eq!(pair.public.z85(), zmq::z85_encode(&pair.public.0).unwrap());
    }

    #[test]
    fn bad_z85_is_refused() {
        assert!(
            Key::from_z85("short")
                .unwrap_err()
                .contains("40 characters")
        );
        let mut text = "HelloWorld".repeat(4);
        text.replace_range(3..4, "~");
        assert!(Key::from_z85(&text).unwrap_err().contains("'~'"));
        // "#####" is 85^5 - 1, beyond 32 bits.
        let text = format!("#####{}", &"HelloWorld".repeat(4)[5..]);
        assert!(Key::from_z85(&text).unwrap_err().contains("too large"));
    }

    proptest! {
        #[test]
        fn z85_reads_back(bytes in proptest::array::uniform32(any::<u8>())) {
            let key = Key(bytes);
            prop_assert_eq!(Key::from_z85(&key.z85()), Ok(key));
        }
    }

    #[test]
    fn a_written_pair_reads_back_and_is_never_overwritten() {
        let dir = tempfile::tempdir().unwrap();
        let pair = generate().unwrap();
        let (public, secret) = write_pair(dir.path(), "cam1", &pair).unwrap();
        assert_eq!(read_public(&public).unwrap(), pair.public);
        assert_eq!(read_public(&secret).unwrap(), pair.public);
        let back = read_pair(&secret).unwrap();
        assert_eq!((back.public, back.secret), (pair.public, pair.secret));
        // The public certificate has no secret; a second pair is refused.
        let e = read_pair(&public).unwrap_err().to_string();
        assert!(e.contains("public certificate"), "{e}");
        let e = write_pair(dir.path(), "cam1", &generate().unwrap())
            .unwrap_err()
            .to_string();
        assert!(e.contains("cam1.key_secret"), "{e}");
        assert_eq!(read_pair(&secret).unwrap().secret, pair.secret);
        // The secret is never printed.
        assert!(!format!("{back:?}").contains(&pair.secret.z85()));
    }

    #[cfg(unix)]
    #[test]
    fn a_secret_key_others_may_read_is_refused_naming_the_file() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let (_, secret) = write_pair(dir.path(), "mimic", &generate().unwrap()).unwrap();
        assert_eq!(
            std::fs::metadata(&secret).unwrap().permissions().mode() & 0o777,
            0o600
        );
        std::fs::set_permissions(&secret, std::fs::Permissions::from_mode(0o640)).unwrap();
        let e = read_pair(&secret).unwrap_err().to_string();
        assert!(e.contains("mimic.key_secret") && e.contains("640"), "{e}");
    }

    #[test]
    fn a_malformed_certificate_names_the_file_and_line() {
        let path = Path::new("cam2.key");
        let e = parse_certificate(path, "curve\n    public-key = \"abc\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("key file cam2.key: line 2:"), "{e}");
        let e = parse_certificate(path, "metadata\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("no `public-key"), "{e}");
        let missing = read_public(Path::new("/nonexistent/cam3.key"))
            .unwrap_err()
            .to_string();
        assert!(missing.contains("/nonexistent/cam3.key"), "{missing}");
    }
}
