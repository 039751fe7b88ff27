//! Loading detector input images, with an explicit pixel-format policy.
//!
//! Detectors take 8-bit RGB ([`RgbImage`]). What [`load_rgb_image`] and [`to_detector_rgb`] do
//! with other formats:
//!
//! | input | result |
//! |---|---|
//! | 8-bit RGB | used as is |
//! | 8-bit RGBA | alpha dropped |
//! | 8-bit grey (or grey + alpha) | **converted**: the grey value is copied to R, G and B (the networks were trained on colour, so expect lower scores) |
//! | 16-bit or float, any channels | **rejected** with [`ErrorKind::InvalidInput`](crate::ErrorKind): such files are depth maps or HDR data, not camera colour images, and guessing a scale would hide the mistake |
//! | empty (0 pixels), undecodable or truncated file | rejected with a message naming the file |
//!
//! Two decoders give the same policy and errors: the pure-Rust `image` crate
//! ([`ImageDecoder::Image`]) and, with the `opencv` feature, OpenCV's `imdecode` (libjpeg-turbo /
//! libpng, exactly what `cv2.imread` gives: [`ImageDecoder::OpenCv`]). JPEG decoders differ by a
//! few grey levels (mean absolute difference about 0.1-0.2 levels on the test photos), which moves
//! detector scores by up to about 0.01; [`load_rgb_image`] therefore uses OpenCV's decoder when it
//! is compiled in, so results match OpenCV-based reference tools.
//!
//! Truncated JPEGs: both decoders return a partly grey image without error for a JPEG cut inside
//! its entropy-coded data, so the file is first checked for an end-of-image marker after its last
//! start-of-scan marker (inside scan data `FF` is always followed by `00` or a restart marker, so
//! the check cannot be fooled by image content).

use std::path::Path;

use image::{DynamicImage, RgbImage};

use crate::DetectError;

/// Which library decodes image files.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageDecoder {
    /// The pure-Rust `image` crate.
    Image,
    /// OpenCV's `imdecode` (feature `opencv`).
    OpenCv,
}

impl ImageDecoder {
    /// OpenCV's decoder when the `opencv` feature is on, else the `image` crate.
    pub fn preferred() -> Self {
        if cfg!(feature = "opencv") {
            ImageDecoder::OpenCv
        } else {
            ImageDecoder::Image
        }
    }
}

/// Reads an image file (format guessed from its content) with the [preferred
/// decoder](ImageDecoder::preferred) and converts it to detector input following the
/// [module's policy](self).
pub fn load_rgb_image(path: &Path) -> Result<RgbImage, DetectError> {
    load_rgb_image_with(path, ImageDecoder::preferred())
}

/// [`load_rgb_image`] with a chosen decoder ([`ImageDecoder::OpenCv`] without the `opencv`
/// feature is an [`ErrorKind::Unsupported`](crate::ErrorKind) error).
pub fn load_rgb_image_with(path: &Path, decoder: ImageDecoder) -> Result<RgbImage, DetectError> {
    let bytes = std::fs::read(path).map_err(|e| DetectError::io(path, e))?;
    decode_rgb_image_with(&bytes, Some(path), decoder)
}

/// Decodes an encoded image (PNG or JPEG bytes) to detector input with the `image` crate;
/// `source` names it in errors.
pub fn decode_rgb_image(bytes: &[u8], source: Option<&Path>) -> Result<RgbImage, DetectError> {
    decode_rgb_image_with(bytes, source, ImageDecoder::Image)
}

/// Decodes an encoded image with a chosen decoder.
pub fn decode_rgb_image_with(
    bytes: &[u8],
    source: Option<&Path>,
    decoder: ImageDecoder,
) -> Result<RgbImage, DetectError> {
    if bytes.is_empty() {
        return Err(DetectError::image(source, "the file is empty"));
    }
    let reader = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| DetectError::image(source, format!("cannot read: {e}")))?;
    let Some(format) = reader.format() else {
        return Err(DetectError::image(
            source,
            "unknown image format (not a PNG or JPEG file)",
        ));
    };
    if format == image::ImageFormat::Jpeg && !jpeg_is_complete(bytes) {
        return Err(DetectError::image(
            source,
            "truncated JPEG: no end-of-image marker after the image data",
        ));
    }
    match decoder {
        ImageDecoder::Image => {}
        #[cfg(feature = "opencv")]
        ImageDecoder::OpenCv => return crate::opencv_dnn::decode_with_opencv(bytes, source),
        #[cfg(not(feature = "opencv"))]
        ImageDecoder::OpenCv => {
            return Err(DetectError::Unsupported(
                "OpenCV image decoding needs the `opencv` feature".to_string(),
            ))
        }
    }
    let decoded = reader.decode().map_err(|e| {
        DetectError::image(
            source,
            format!("cannot decode (corrupted or truncated?): {e}"),
        )
    })?;
    to_detector_rgb(decoded, source)
}

/// Whether a JPEG stream has an end-of-image marker (`FF D9`) after its last start-of-scan
/// marker (`FF DA`).
pub fn jpeg_is_complete(bytes: &[u8]) -> bool {
    let Some(last_sos) = bytes.windows(2).rposition(|w| w == [0xFF, 0xDA]) else {
        return false;
    };
    bytes[last_sos..].windows(2).any(|w| w == [0xFF, 0xD9])
}

/// Converts a decoded image to detector input following the [module's policy](self).
pub fn to_detector_rgb(
    image: DynamicImage,
    source: Option<&Path>,
) -> Result<RgbImage, DetectError> {
    if image.width() == 0 || image.height() == 0 {
        return Err(DetectError::image(
            source,
            format!("image has no pixels ({}x{})", image.width(), image.height()),
        ));
    }
    match image {
        DynamicImage::ImageRgb8(rgb) => Ok(rgb),
        DynamicImage::ImageRgba8(_)
        | DynamicImage::ImageLuma8(_)
        | DynamicImage::ImageLumaA8(_) => {
            if matches!(
                image,
                DynamicImage::ImageLuma8(_) | DynamicImage::ImageLumaA8(_)
            ) {
                tracing::debug!(
                    source = %source.map(|p| p.display().to_string()).unwrap_or_default(),
                    "grey image converted to RGB for detection"
                );
            }
            Ok(image.to_rgb8())
        }
        other => Err(DetectError::image(
            source,
            format!(
                "unsupported pixel format {:?}: detectors need an 8-bit colour (or grey) image; \
                 16-bit and float images (depth maps?) are rejected",
                other.color()
            ),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ErrorKind;

    fn encode_png(image: &DynamicImage) -> Vec<u8> {
        let mut bytes = Vec::new();
        image
            .write_to(
                &mut std::io::Cursor::new(&mut bytes),
                image::ImageFormat::Png,
            )
            .unwrap();
        bytes
    }

    #[test]
    fn grey_is_converted_to_equal_channels() {
        let grey = image::GrayImage::from_fn(4, 3, |x, y| image::Luma([(x * 10 + y) as u8]));
        let bytes = encode_png(&DynamicImage::ImageLuma8(grey.clone()));
        let rgb = decode_rgb_image(&bytes, None).unwrap();
        assert_eq!(rgb.dimensions(), (4, 3));
        for (x, y, p) in rgb.enumerate_pixels() {
            let g = grey.get_pixel(x, y)[0];
            assert_eq!(p.0, [g, g, g]);
        }
    }

    #[test]
    fn sixteen_bit_is_rejected_with_the_file_name() {
        let depth =
            image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_pixel(8, 8, image::Luma([5000]));
        let bytes = encode_png(&DynamicImage::ImageLuma16(depth));
        let err = decode_rgb_image(&bytes, Some(Path::new("depth/0001.png"))).unwrap_err();
        assert_eq!(err.kind(), ErrorKind::InvalidInput);
        let text = err.to_string();
        assert!(
            text.contains("depth/0001.png") && text.contains("16-bit"),
            "{text}"
        );
        let rgb16 = image::ImageBuffer::<image::Rgb<u16>, Vec<u16>>::new(2, 2);
        assert!(decode_rgb_image(&encode_png(&DynamicImage::ImageRgb16(rgb16)), None).is_err());
    }

    #[test]
    fn corrupted_truncated_and_empty_files_are_rejected() {
        let rgb = RgbImage::from_fn(32, 32, |x, y| image::Rgb([x as u8 * 8, y as u8 * 8, 7]));
        let bytes = encode_png(&DynamicImage::ImageRgb8(rgb));
        let truncated = &bytes[..bytes.len() / 2];
        let err = decode_rgb_image(truncated, Some(Path::new("cut.png"))).unwrap_err();
        assert_eq!(err.kind(), ErrorKind::InvalidInput);
        assert!(err.to_string().contains("cut.png"), "{err}");
        let err = decode_rgb_image(b"this is not an image at all", None).unwrap_err();
        assert!(err.to_string().contains("unknown image format"), "{err}");
        assert!(decode_rgb_image(&[], None).is_err());
        let missing = load_rgb_image(Path::new("/nonexistent/sg-detect/x.png")).unwrap_err();
        assert_eq!(missing.kind(), ErrorKind::Io);
    }
}
