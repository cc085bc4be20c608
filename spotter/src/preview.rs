//! The JPEG preview stream: a scaled-down grey or binarised copy of the frame
//! (OpenCV's `resize` + `threshold`, the `image` crate's JPEG encoder). Only
//! made while switched on, and at most at the configured rate.

use mimikry_protocol::ImageMode;
use opencv::core::{Mat, Size};
use opencv::imgproc;
use opencv::prelude::*;

use crate::state::PreviewSettings;

/// A preview that failed to encode.
#[derive(Debug, thiserror::Error)]
#[error("JPEG preview: {call}: {reason}")]
pub struct PreviewError {
    /// Which function.
    pub call: &'static str,
    /// Its message.
    pub reason: String,
}

fn cv<T>(call: &'static str, r: opencv::Result<T>) -> Result<T, PreviewError> {
    r.map_err(|e| PreviewError {
        call,
        reason: format!("OpenCV: {}", e.message),
    })
}

/// One encoded preview.
#[derive(Debug, Clone, PartialEq)]
pub struct Preview {
    /// Width of the JPEG, pixels.
    pub width_px: u32,
    /// Height of the JPEG, pixels.
    pub height_px: u32,
    /// The JPEG file.
    pub jpeg: Vec<u8>,
}

/// Encodes `data` (width x height grey) as the settings say; `None` when off.
pub fn encode_preview(
    data: &[u8],
    width: u32,
    height: u32,
    threshold: u8,
    settings: &PreviewSettings,
) -> Result<Option<Preview>, PreviewError> {
    if settings.mode == ImageMode::Off {
        return Ok(None);
    }
    let src = cv(
        "Mat::new_rows_cols_with_data",
        Mat::new_rows_cols_with_data(height as i32, width as i32, data),
    )?;
    let d = i32::from(settings.downscale.max(1));
    let size = Size::new((width as i32 / d).max(1), (height as i32 / d).max(1));
    let mut small = Mat::default();
    cv(
        "resize",
        imgproc::resize(&src, &mut small, size, 0.0, 0.0, imgproc::INTER_AREA),
    )?;
    let out = if settings.mode == ImageMode::Binarised {
        let mut bin = Mat::default();
        // Scaling first keeps the cost low; a marker smaller than the scale
        // still shows as its brightest average.
        cv(
            "threshold",
            imgproc::threshold(
                &small,
                &mut bin,
                f64::from(threshold) - 1.0,
                255.0,
                imgproc::THRESH_BINARY,
            ),
        )?;
        bin
    } else {
        small
    };
    let pixels = cv("Mat::data_bytes", out.data_bytes())?;
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(
        &mut jpeg,
        settings.jpeg_quality.clamp(1, 100),
    )
    .encode(
        pixels,
        size.width as u32,
        size.height as u32,
        image::ExtendedColorType::L8,
    )
    .map_err(|e| PreviewError {
        call: "JPEG encoder",
        reason: e.to_string(),
    })?;
    Ok(Some(Preview {
        width_px: size.width as u32,
        height_px: size.height as u32,
        jpeg,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn off_costs_nothing_and_on_makes_a_jpeg_of_the_scaled_size() {
        let data = vec![20u8; 64 * 48];
        let off = PreviewSettings::default();
        assert!(encode_preview(&data, 64, 48, 160, &off).unwrap().is_none());
        for mode in [ImageMode::Grey, ImageMode::Binarised] {
            let on = PreviewSettings { mode, ..off };
            let p = encode_preview(&data, 64, 48, 160, &on).unwrap().unwrap();
            assert_eq!((p.width_px, p.height_px), (16, 12));
            assert_eq!(&p.jpeg[..2], &[0xff, 0xd8], "JPEG SOI marker");
        }
    }
}
