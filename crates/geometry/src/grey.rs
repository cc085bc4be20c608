//! Grey images, one byte a pixel, row-major: the one image type of the
//! workspace. The renderer makes [`GreyImage`]s, the cameras and files hand
//! out [`GreyView`]s, detection and calibration read views.

use std::io::Write;
use std::path::Path;

use crate::GeometryError;

/// An 8-bit grey image that owns its pixels.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GreyImage {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// width * height bytes.
    pub data: Vec<u8>,
}

/// An 8-bit grey image borrowed from a camera buffer, a file or a
/// [`GreyImage`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GreyView<'a> {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// width * height bytes (a reader checks with [`GreyView::is_whole`]).
    pub data: &'a [u8],
}

impl GreyView<'_> {
    /// Whether `data` holds exactly width x height bytes.
    pub fn is_whole(&self) -> bool {
        self.data.len() as u64 == u64::from(self.width) * u64::from(self.height)
    }

    /// The pixel at column `x`, row `y` (panics outside the image).
    pub fn get(&self, x: u32, y: u32) -> u8 {
        self.data[y as usize * self.width as usize + x as usize]
    }

    /// A copy that owns its pixels.
    pub fn to_image(&self) -> GreyImage {
        GreyImage {
            width: self.width,
            height: self.height,
            data: self.data.to_vec(),
        }
    }
}

impl GreyImage {
    /// A black image.
    pub fn black(width: u32, height: u32) -> GreyImage {
        GreyImage {
            width,
            height,
            data: vec![0; width as usize * height as usize],
        }
    }

    /// The image, borrowed.
    pub fn view(&self) -> GreyView<'_> {
        GreyView {
            width: self.width,
            height: self.height,
            data: &self.data,
        }
    }

    /// The pixel at column `x`, row `y` (panics outside the image).
    pub fn get(&self, x: u32, y: u32) -> u8 {
        self.view().get(x, y)
    }

    /// Writes a binary PGM (P5).
    pub fn write_pgm(&self, path: &Path) -> Result<(), GeometryError> {
        let err = |e: std::io::Error| GeometryError::File {
            path: path.display().to_string(),
            reason: e.to_string(),
        };
        let mut f = std::io::BufWriter::new(std::fs::File::create(path).map_err(err)?);
        write!(f, "P5\n{} {}\n255\n", self.width, self.height).map_err(err)?;
        f.write_all(&self.data).map_err(err)?;
        f.flush().map_err(err)
    }

    /// Reads a binary 8-bit PGM (P5).
    pub fn read_pgm(path: &Path) -> Result<GreyImage, GeometryError> {
        let bad = |reason: String| GeometryError::File {
            path: path.display().to_string(),
            reason,
        };
        let bytes = std::fs::read(path).map_err(|e| bad(e.to_string()))?;
        GreyImage::from_pgm(&bytes).map_err(bad)
    }

    /// Parses a binary 8-bit PGM (P5); the error says what is wrong.
    pub fn from_pgm(bytes: &[u8]) -> Result<GreyImage, String> {
        // Header: magic, width, height, maxval, separated by whitespace
        // (comments start with '#').
        let mut fields = Vec::new();
        let mut i = 0;
        while fields.len() < 4 && i < bytes.len() {
            while i < bytes.len() && (bytes[i].is_ascii_whitespace() || bytes[i] == b'#') {
                if bytes[i] == b'#' {
                    while i < bytes.len() && bytes[i] != b'\n' {
                        i += 1;
                    }
                }
                i += 1;
            }
            let start = i;
            while i < bytes.len() && !bytes[i].is_ascii_whitespace() {
                i += 1;
            }
            fields.push(String::from_utf8_lossy(&bytes[start.min(i)..i]).to_string());
        }
        i += 1;
        if fields.len() < 4 || fields[0] != "P5" {
            return Err("not a binary PGM (P5) file".into());
        }
        let num = |s: &str, what: &str| s.parse::<u32>().map_err(|_| format!("bad {what} {s:?}"));
        let width = num(&fields[1], "width")?;
        let height = num(&fields[2], "height")?;
        if num(&fields[3], "maxval")? != 255 {
            return Err("only 8-bit PGM (maxval 255) is supported".into());
        }
        let n = width as usize * height as usize;
        let data = bytes
            .get(i..i.saturating_add(n))
            .ok_or_else(|| format!("{n} pixel bytes expected, file is shorter"))?
            .to_vec();
        Ok(GreyImage {
            width,
            height,
            data,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pgm_round_trips_and_bad_headers_are_named() {
        let mut image = GreyImage::black(3, 2);
        image.data[4] = 200;
        let dir = std::env::temp_dir().join(format!("grey-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("a.pgm");
        image.write_pgm(&path).unwrap();
        let back = GreyImage::read_pgm(&path).unwrap();
        std::fs::remove_dir_all(&dir).ok();
        assert_eq!(back, image);
        assert_eq!(back.get(1, 1), 200);
        assert!(back.view().is_whole());
        assert_eq!(back.view().to_image(), image);
        assert!(
            GreyImage::from_pgm(b"P2\n1 1\n255\n\0")
                .unwrap_err()
                .contains("P5")
        );
        assert!(
            GreyImage::from_pgm(b"P5\n2 2\n65535\n")
                .unwrap_err()
                .contains("8-bit")
        );
        assert!(
            GreyImage::from_pgm(b"P5\n2 2\n255\n\0")
                .unwrap_err()
                .contains("shorter")
        );
        assert!(
            GreyImage::from_pgm(b"P5 # c\nx 2 255 ")
                .unwrap_err()
                .contains("width")
        );
    }

    #[test]
    fn a_view_knows_whether_it_is_whole() {
        let data = [0u8; 5];
        let v = GreyView {
            width: 2,
            height: 3,
            data: &data,
        };
        assert!(!v.is_whole());
    }
}
