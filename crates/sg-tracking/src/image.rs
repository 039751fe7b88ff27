//! Minimal owned image buffers the tracker consumes: an 8-bit grey image and a 16-bit depth
//! image (raw sensor units, 0 = no measurement), both row-major without padding.

use crate::error::{Result, TrackingError};

/// An 8-bit grey image, row-major, `data.len() == width * height`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GrayImage {
    width: u32,
    height: u32,
    data: Vec<u8>,
}

impl GrayImage {
    /// Wraps a buffer; fails when its length is not `width * height` or the image is empty.
    pub fn new(width: u32, height: u32, data: Vec<u8>) -> Result<Self> {
        check_len("grey", width, height, data.len())?;
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// Converts interleaved 8-bit RGB (`rgb = true`) or BGR to grey with the ITU-R BT.601 weights
    /// OpenCV's `cvtColor(.., COLOR_RGB2GRAY)` uses (0.299 R + 0.587 G + 0.114 B, rounded, in
    /// OpenCV's 14-bit fixed point).
    pub fn from_interleaved_rgb(width: u32, height: u32, pixels: &[u8], rgb: bool) -> Result<Self> {
        let n = (width as usize) * (height as usize);
        if pixels.len() != 3 * n || n == 0 {
            return Err(TrackingError::InvalidImage {
                what: "rgb",
                reason: format!(
                    "{} bytes for a {width}x{height} 3-channel image (expected {})",
                    pixels.len(),
                    3 * n
                ),
            });
        }
        // OpenCV fixed point: R 4899, G 9617, B 1868 (sum 16384), shift 14 with rounding.
        const R: u32 = 4899;
        const G: u32 = 9617;
        const B: u32 = 1868;
        let data = pixels
            .chunks_exact(3)
            .map(|p| {
                let (r, g, b) = if rgb {
                    (p[0], p[1], p[2])
                } else {
                    (p[2], p[1], p[0])
                };
                ((u32::from(r) * R + u32::from(g) * G + u32::from(b) * B + (1 << 13)) >> 14) as u8
            })
            .collect();
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The pixels, row-major.
    pub fn data(&self) -> &[u8] {
        &self.data
    }

    /// True when every pixel has the same value (e.g. a black frame): no texture to track.
    pub fn is_uniform(&self) -> bool {
        self.data
            .first()
            .is_none_or(|&first| self.data.iter().all(|&p| p == first))
    }
}

/// A 16-bit depth image in raw sensor units (divide by the depth factor for metres), 0 = no
/// measurement.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DepthImage {
    width: u32,
    height: u32,
    data: Vec<u16>,
}

impl DepthImage {
    /// Wraps a buffer; fails when its length is not `width * height` or the image is empty.
    pub fn new(width: u32, height: u32, data: Vec<u16>) -> Result<Self> {
        check_len("depth", width, height, data.len())?;
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The raw values, row-major.
    pub fn data(&self) -> &[u16] {
        &self.data
    }

    /// The raw value at integer pixel `(u, v)`, `None` outside the image.
    pub fn get(&self, u: i64, v: i64) -> Option<u16> {
        if u < 0 || v < 0 || u >= i64::from(self.width) || v >= i64::from(self.height) {
            return None;
        }
        self.data
            .get(v as usize * self.width as usize + u as usize)
            .copied()
    }
}

fn check_len(what: &'static str, width: u32, height: u32, len: usize) -> Result<()> {
    let expected = (width as usize) * (height as usize);
    if expected == 0 || len != expected {
        return Err(TrackingError::InvalidImage {
            what,
            reason: format!("{len} values for a {width}x{height} image (expected {expected})"),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_wrong_lengths() {
        assert!(GrayImage::new(4, 4, vec![0; 15]).is_err());
        assert!(GrayImage::new(0, 4, vec![]).is_err());
        assert!(DepthImage::new(2, 2, vec![0; 4]).is_ok());
        assert!(GrayImage::from_interleaved_rgb(2, 1, &[0; 5], true).is_err());
    }

    #[test]
    fn grey_conversion_matches_bt601() {
        let g = GrayImage::from_interleaved_rgb(3, 1, &[255, 0, 0, 0, 255, 0, 0, 0, 255], true)
            .unwrap();
        // 0.299 * 255 = 76.2, 0.587 * 255 = 149.7, 0.114 * 255 = 29.1
        assert_eq!(g.data(), &[76, 150, 29]);
        let bgr = GrayImage::from_interleaved_rgb(1, 1, &[0, 0, 255], false).unwrap();
        assert_eq!(bgr.data(), &[76]);
        assert!(GrayImage::new(2, 2, vec![7; 4]).unwrap().is_uniform());
    }
}
