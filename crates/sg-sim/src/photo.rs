//! Real photographs as texture sources: where they are (installed packages and the shared data
//! directory), crops of them as RGB patches, and the small patch operations that turn crops into
//! textures (resampling, mirroring into seamless tiles, feathered pasting).
//!
//! Files are read at run time, never copied into the repository. A missing or unreadable file is
//! recorded once (see [`PhotoCache::missing`]); callers fall back to procedural textures.

use std::collections::HashMap;
use std::path::PathBuf;

use crate::error::Result;
use crate::texture::Texture;

/// Where a photo lives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Root {
    /// `<shared>/data/images` (the project's detector test photos).
    SharedImages,
    /// `<shared>/data/tum/fr1_xyz/rgb` (TUM RGB-D fr1/xyz frames, CC BY 4.0).
    Fr1Xyz,
    /// Debian `opencv-doc`: OpenCV's sample data (Apache-2.0 / BSD-3-Clause).
    OpencvSamples,
    /// Debian `python3-skimage`: scikit-image's sample data.
    Skimage,
}

/// The directories photos are read from. A `None` root is not used (its crops are skipped
/// without a warning); a configured root whose file is missing gives one warning.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PhotoSources {
    /// The shared data directory (holds `data/images`, `data/tum/fr1_xyz`).
    pub shared_dir: Option<PathBuf>,
    /// OpenCV's sample data (Debian `opencv-doc`).
    pub opencv_samples: Option<PathBuf>,
    /// scikit-image's sample data (Debian `python3-skimage`).
    pub skimage_data: Option<PathBuf>,
}

/// Where Debian's `opencv-doc` installs OpenCV's sample data.
pub const OPENCV_SAMPLES_DIR: &str = "/usr/share/doc/opencv-doc/examples/data";
/// Where Debian's `python3-skimage` installs scikit-image's sample data.
pub const SKIMAGE_DATA_DIR: &str = "/usr/lib/python3/dist-packages/skimage/data";

impl PhotoSources {
    /// The installed packages' sample data, no shared directory.
    pub fn system() -> Self {
        Self {
            shared_dir: None,
            opencv_samples: Some(PathBuf::from(OPENCV_SAMPLES_DIR)),
            skimage_data: Some(PathBuf::from(SKIMAGE_DATA_DIR)),
        }
    }

    /// No photos at all: every texture is procedural.
    pub fn none() -> Self {
        Self {
            shared_dir: None,
            opencv_samples: None,
            skimage_data: None,
        }
    }

    /// The file `file` under `root`, when that root is configured.
    pub fn path(&self, root: Root, file: &str) -> Option<PathBuf> {
        match root {
            Root::SharedImages => self
                .shared_dir
                .as_ref()
                .map(|d| d.join("data/images").join(file)),
            Root::Fr1Xyz => self
                .shared_dir
                .as_ref()
                .map(|d| d.join("data/tum/fr1_xyz/rgb").join(file)),
            Root::OpencvSamples => self.opencv_samples.as_ref().map(|d| d.join(file)),
            Root::Skimage => self.skimage_data.as_ref().map(|d| d.join(file)),
        }
    }
}

/// A rectangle `[x0, y0, x1, y1)` of a photo (pixels).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Crop {
    /// Where the photo lives.
    pub root: Root,
    /// File name under the root.
    pub file: &'static str,
    /// `[x0, y0, x1, y1)` in pixels.
    pub rect: [u32; 4],
}

/// An RGB patch, texels in `[0, 1]`, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Patch {
    /// Width.
    pub width: usize,
    /// Height.
    pub height: usize,
    /// Texels.
    pub texels: Vec<[f32; 3]>,
}

impl Patch {
    /// A patch filled with `colour`.
    pub fn filled(width: usize, height: usize, colour: [f32; 3]) -> Self {
        Self {
            width,
            height,
            texels: vec![colour; width * height],
        }
    }

    fn at(&self, x: usize, y: usize) -> [f32; 3] {
        self.texels[y.min(self.height - 1) * self.width + x.min(self.width - 1)]
    }

    /// Bilinear sample at `(u, v)` in `[0, 1]` (edges clamped).
    pub fn sample(&self, u: f32, v: f32) -> [f32; 3] {
        let x = (u * self.width as f32 - 0.5).clamp(0.0, (self.width - 1) as f32);
        let y = (v * self.height as f32 - 0.5).clamp(0.0, (self.height - 1) as f32);
        let (x0, y0) = (x as usize, y as usize);
        let (fx, fy) = (x - x0 as f32, y - y0 as f32);
        let (a, b, c, d) = (
            self.at(x0, y0),
            self.at(x0 + 1, y0),
            self.at(x0, y0 + 1),
            self.at(x0 + 1, y0 + 1),
        );
        std::array::from_fn(|k| {
            (a[k] * (1.0 - fx) + b[k] * fx) * (1.0 - fy) + (c[k] * (1.0 - fx) + d[k] * fx) * fy
        })
    }

    /// Resampled to `width x height`.
    pub fn resized(&self, width: usize, height: usize) -> Self {
        let mut texels = Vec::with_capacity(width * height);
        for y in 0..height {
            for x in 0..width {
                texels.push(self.sample(
                    (x as f32 + 0.5) / width as f32,
                    (y as f32 + 0.5) / height as f32,
                ));
            }
        }
        Self {
            width,
            height,
            texels,
        }
    }

    /// The sub-rectangle of columns `[u0, u1)` (fractions of the width).
    pub fn columns(&self, u0: f32, u1: f32) -> Self {
        let x0 = ((u0 * self.width as f32) as usize).min(self.width - 1);
        let x1 = ((u1 * self.width as f32).ceil() as usize).clamp(x0 + 1, self.width);
        let mut texels = Vec::with_capacity((x1 - x0) * self.height);
        for y in 0..self.height {
            texels.extend_from_slice(&self.texels[y * self.width + x0..y * self.width + x1]);
        }
        Self {
            width: x1 - x0,
            height: self.height,
            texels,
        }
    }

    /// The sub-rectangle of rows `[v0, v1)` (fractions of the height).
    pub fn rows(&self, v0: f32, v1: f32) -> Self {
        let y0 = ((v0 * self.height as f32) as usize).min(self.height - 1);
        let y1 = ((v1 * self.height as f32).ceil() as usize).clamp(y0 + 1, self.height);
        Self {
            width: self.width,
            height: y1 - y0,
            texels: self.texels[y0 * self.width..y1 * self.width].to_vec(),
        }
    }

    /// The patch followed by its mirror image to the right: periodic across its width (for the
    /// side of a cylinder).
    pub fn mirrored_wide(&self) -> Self {
        let width = 2 * self.width;
        let mut texels = Vec::with_capacity(width * self.height);
        for y in 0..self.height {
            let row = &self.texels[y * self.width..(y + 1) * self.width];
            texels.extend_from_slice(row);
            texels.extend(row.iter().rev());
        }
        Self {
            width,
            height: self.height,
            texels,
        }
    }

    /// The patch mirrored into a 2x2 block: periodic in both directions (a seamless tile).
    pub fn mirrored_tile(&self) -> Self {
        let wide = self.mirrored_wide();
        let mut texels = wide.texels.clone();
        for y in (0..wide.height).rev() {
            texels.extend_from_slice(&wide.texels[y * wide.width..(y + 1) * wide.width]);
        }
        Self {
            width: wide.width,
            height: 2 * wide.height,
            texels,
        }
    }

    /// Mean colour.
    pub fn mean(&self) -> [f32; 3] {
        let mut sum = [0.0f32; 3];
        for t in &self.texels {
            for k in 0..3 {
                sum[k] += t[k];
            }
        }
        let n = self.texels.len().max(1) as f32;
        [sum[0] / n, sum[1] / n, sum[2] / n]
    }

    /// Multiplies every texel by `gain` (per channel), clamped to `[0, 1]`.
    pub fn tinted(mut self, gain: [f32; 3]) -> Self {
        for t in &mut self.texels {
            for k in 0..3 {
                t[k] = (t[k] * gain[k]).clamp(0.0, 1.0);
            }
        }
        self
    }

    /// Pastes `other` resampled into the rectangle `[u0, u1) x [v0, v1)` (fractions), blended
    /// by an elliptical alpha that is 1 inside and falls to 0 over the outer `feather` share.
    pub fn paste_ellipse(&mut self, other: &Patch, rect: [f32; 4], feather: f32) {
        let [u0, v0, u1, v1] = rect;
        let x0 = (u0 * self.width as f32) as usize;
        let x1 = ((u1 * self.width as f32) as usize).min(self.width);
        let y0 = (v0 * self.height as f32) as usize;
        let y1 = ((v1 * self.height as f32) as usize).min(self.height);
        for y in y0..y1 {
            for x in x0..x1 {
                let s = (x - x0) as f32 / (x1 - x0).max(1) as f32;
                let t = (y - y0) as f32 / (y1 - y0).max(1) as f32;
                let r = ((2.0 * s - 1.0).powi(2) + (2.0 * t - 1.0).powi(2)).sqrt();
                let alpha = ((1.0 - r) / feather.max(1e-3)).clamp(0.0, 1.0);
                if alpha <= 0.0 {
                    continue;
                }
                let c = other.sample(s, t);
                let dst = &mut self.texels[y * self.width + x];
                for k in 0..3 {
                    dst[k] += (c[k] - dst[k]) * alpha;
                }
            }
        }
    }

    /// A texture of this patch (`wrap`: periodic sampling).
    pub fn texture(&self, wrap: bool) -> Result<Texture> {
        Texture::from_texels(self.width, self.height, self.texels.clone(), wrap)
    }
}

/// Loads photos once and cuts crops of them, remembering the files that could not be read.
#[derive(Debug, Default)]
pub struct PhotoCache {
    sources: Option<PhotoSources>,
    images: HashMap<PathBuf, Option<image::RgbImage>>,
    missing: Vec<PathBuf>,
}

impl PhotoCache {
    /// A cache reading from `sources`.
    pub fn new(sources: PhotoSources) -> Self {
        Self {
            sources: Some(sources),
            ..Self::default()
        }
    }

    /// The crop as a patch; `None` when its root is not configured, the file cannot be read
    /// (recorded in [`missing`](Self::missing)) or the rectangle is outside the image.
    pub fn crop(&mut self, crop: &Crop) -> Option<Patch> {
        let path = self.sources.as_ref()?.path(crop.root, crop.file)?;
        let missing = &mut self.missing;
        let image = self
            .images
            .entry(path.clone())
            .or_insert_with(|| match image::open(&path) {
                Ok(image) => Some(image.to_rgb8()),
                Err(_) => {
                    missing.push(path.clone());
                    None
                }
            })
            .as_ref()?;
        let [x0, y0, x1, y1] = crop.rect;
        if x1 <= x0 || y1 <= y0 || x1 > image.width() || y1 > image.height() {
            return None;
        }
        let mut texels = Vec::with_capacity(((x1 - x0) * (y1 - y0)) as usize);
        for y in y0..y1 {
            for x in x0..x1 {
                let p = image.get_pixel(x, y);
                texels.push([
                    f32::from(p[0]) / 255.0,
                    f32::from(p[1]) / 255.0,
                    f32::from(p[2]) / 255.0,
                ]);
            }
        }
        Some(Patch {
            width: (x1 - x0) as usize,
            height: (y1 - y0) as usize,
            texels,
        })
    }

    /// Files that were configured but could not be read, in the order first asked for.
    pub fn missing(&self) -> &[PathBuf] {
        &self.missing
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp() -> Patch {
        Patch {
            width: 3,
            height: 2,
            texels: (0..6).map(|i| [i as f32 / 5.0; 3]).collect(),
        }
    }

    #[test]
    fn mirrored_tile_is_periodic() {
        let t = ramp().mirrored_tile();
        assert_eq!((t.width, t.height), (6, 4));
        for y in 0..t.height {
            assert_eq!(
                t.at(0, y),
                t.at(t.width - 1, y),
                "left and right columns meet"
            );
        }
        for x in 0..t.width {
            assert_eq!(
                t.at(x, 0),
                t.at(x, t.height - 1),
                "top and bottom rows meet"
            );
        }
    }

    #[test]
    fn missing_file_is_recorded_once() {
        let mut cache = PhotoCache::new(PhotoSources {
            shared_dir: Some(PathBuf::from("/nonexistent-sg-sim")),
            ..PhotoSources::none()
        });
        let crop = Crop {
            root: Root::SharedImages,
            file: "nothing.jpg",
            rect: [0, 0, 4, 4],
        };
        assert!(cache.crop(&crop).is_none());
        assert!(cache.crop(&crop).is_none());
        assert_eq!(cache.missing().len(), 1);
        // A root that is not configured is skipped without a record.
        let skimage = Crop {
            root: Root::Skimage,
            ..crop
        };
        assert!(cache.crop(&skimage).is_none());
        assert_eq!(cache.missing().len(), 1);
    }
}
