//! Keypoints, binary descriptors and the [`FeatureExtractor`] trait, with the ORB-SLAM2-style
//! ORB extractor ([`orb::OrbExtractor`]).

pub mod orb;
mod pattern;
mod quadtree;

pub use orb::{OrbExtractor, OrbSettings};

use crate::error::Result;
use crate::image::GrayImage;

/// A detected keypoint, in level-0 pixel coordinates of the image it was detected in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeyPoint {
    /// Column (pixels, origin at the centre of the top-left pixel).
    pub x: f64,
    /// Row (pixels).
    pub y: f64,
    /// Orientation in degrees, `[0, 360)`, from the intensity centroid.
    pub angle: f64,
    /// Pyramid level the keypoint was detected on.
    pub octave: usize,
    /// Detector response (FAST score).
    pub response: f32,
}

/// A 256-bit binary descriptor (rotated BRIEF).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Descriptor(pub [u8; 32]);

impl Descriptor {
    /// Hamming distance in bits, `0..=256`.
    #[inline]
    pub fn distance(&self, other: &Descriptor) -> u32 {
        let mut d = 0;
        for k in 0..4 {
            let a = u64::from_le_bytes(self.0[8 * k..8 * k + 8].try_into().unwrap_or([0; 8]));
            let b = u64::from_le_bytes(other.0[8 * k..8 * k + 8].try_into().unwrap_or([0; 8]));
            d += (a ^ b).count_ones();
        }
        d
    }
}

/// Scale factors of an image pyramid and the measurement variance of each level.
///
/// Level `i` has scale `s_i = scale_factor^i` (level-0 pixels per level-`i` pixel) and a keypoint
/// position variance of `s_i^2` (px², level 0), as ORB-SLAM2 models it.
#[derive(Debug, Clone, PartialEq)]
pub struct ScalePyramid {
    /// Ratio between consecutive levels (1.2 for ORB-SLAM2).
    pub scale_factor: f64,
    /// `scale_factor^i` for each level.
    pub scale_factors: Vec<f64>,
    /// `scale_factor^(2 i)` for each level (variance of a keypoint position in px²).
    pub level_sigma2: Vec<f64>,
    /// `1 / level_sigma2`.
    pub inv_level_sigma2: Vec<f64>,
}

impl ScalePyramid {
    /// A pyramid of `levels` levels with the given scale factor (> 1).
    pub fn new(levels: usize, scale_factor: f64) -> Self {
        let scale_factors: Vec<f64> = (0..levels).map(|i| scale_factor.powi(i as i32)).collect();
        let level_sigma2: Vec<f64> = scale_factors.iter().map(|s| s * s).collect();
        let inv_level_sigma2 = level_sigma2.iter().map(|s| 1.0 / s).collect();
        Self {
            scale_factor,
            scale_factors,
            level_sigma2,
            inv_level_sigma2,
        }
    }

    /// Number of levels.
    pub fn levels(&self) -> usize {
        self.scale_factors.len()
    }

    /// The level at which a point seen at `distance` appears, for a point whose maximum
    /// scale-invariance distance is `max_distance` (ORB-SLAM2's scale prediction):
    /// `ceil(log(max_distance / distance) / log(scale_factor))`, clamped to the levels.
    pub fn predict_level(&self, distance: f64, max_distance: f64) -> usize {
        let ratio = max_distance / distance;
        if !(ratio.is_finite() && ratio > 0.0) {
            return 0;
        }
        let level = (ratio.ln() / self.scale_factor.ln()).ceil();
        if level < 0.0 {
            0
        } else {
            (level as usize).min(self.levels().saturating_sub(1))
        }
    }
}

/// Keypoints and their descriptors, index-aligned.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Features {
    /// Keypoints in raw (distorted) pixel coordinates.
    pub keypoints: Vec<KeyPoint>,
    /// One descriptor per keypoint.
    pub descriptors: Vec<Descriptor>,
}

impl Features {
    /// Number of features.
    pub fn len(&self) -> usize {
        self.keypoints.len()
    }

    /// True when there are no features.
    pub fn is_empty(&self) -> bool {
        self.keypoints.is_empty()
    }

    /// Keeps the features whose flag is true (the hook for rejection stages that drop
    /// keypoints before matching, such as SG-SLAM's dynamic-feature filter). Flags beyond the
    /// number of features are ignored; missing flags count as false.
    pub fn retain_flagged(&mut self, keep: &[bool]) {
        let mut k = 0;
        let mut i = 0;
        self.keypoints.retain(|_| {
            let keep_it = keep.get(i).copied().unwrap_or(false);
            i += 1;
            keep_it
        });
        self.descriptors.retain(|_| {
            let keep_it = keep.get(k).copied().unwrap_or(false);
            k += 1;
            keep_it
        });
    }
}

/// Detects keypoints and computes descriptors on a grey image.
///
/// Implementations own their scratch buffers (hence `&mut self`) and must be deterministic:
/// the same image gives the same features.
pub trait FeatureExtractor: Send {
    /// Detects and describes features. Keypoints are in raw pixel coordinates of `image`.
    fn extract(&mut self, image: &GrayImage) -> Result<Features>;

    /// [`extract`](Self::extract), handing each batch of keypoint positions to `on_keypoints`
    /// as soon as it is known, before the batch is described, so that work that only needs
    /// positions (optical flow) can run meanwhile on another thread. The batches, concatenated,
    /// are the result's keypoints in order. The default calls `on_keypoints` once, after
    /// extraction.
    fn extract_streaming(
        &mut self,
        image: &GrayImage,
        on_keypoints: &mut dyn FnMut(&[nalgebra::Point2<f64>]),
    ) -> Result<Features> {
        let features = self.extract(image)?;
        let positions: Vec<nalgebra::Point2<f64>> = features
            .keypoints
            .iter()
            .map(|k| nalgebra::Point2::new(k.x, k.y))
            .collect();
        on_keypoints(&positions);
        Ok(features)
    }

    /// The scale pyramid the keypoints' `octave` fields refer to.
    fn scale_pyramid(&self) -> &ScalePyramid;
}

impl<T: FeatureExtractor + ?Sized> FeatureExtractor for Box<T> {
    fn extract(&mut self, image: &GrayImage) -> Result<Features> {
        (**self).extract(image)
    }

    fn extract_streaming(
        &mut self,
        image: &GrayImage,
        on_keypoints: &mut dyn FnMut(&[nalgebra::Point2<f64>]),
    ) -> Result<Features> {
        (**self).extract_streaming(image, on_keypoints)
    }

    fn scale_pyramid(&self) -> &ScalePyramid {
        (**self).scale_pyramid()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hamming_distance_counts_bits() {
        let a = Descriptor([0; 32]);
        let mut b = Descriptor([0; 32]);
        assert_eq!(a.distance(&b), 0);
        b.0[0] = 0b1011;
        b.0[31] = 0xFF;
        assert_eq!(a.distance(&b), 3 + 8);
        assert_eq!(Descriptor([0xFF; 32]).distance(&a), 256);
    }

    #[test]
    fn pyramid_predicts_levels() {
        let p = ScalePyramid::new(8, 1.2);
        assert!((p.scale_factors[3] - 1.728).abs() < 1e-12);
        assert_eq!(p.predict_level(1.0, 1.0), 0);
        // max/d = 1.2^2.5 -> ceil(2.5) = 3
        assert_eq!(p.predict_level(1.0, 1.2f64.powf(2.5)), 3);
        assert_eq!(p.predict_level(1.0, 1e9), 7);
        assert_eq!(p.predict_level(2.0, 1.0), 0);
    }

    #[test]
    fn retain_flagged_keeps_alignment() {
        let kp = |x| KeyPoint {
            x,
            y: 0.0,
            angle: 0.0,
            octave: 0,
            response: 0.0,
        };
        let mut f = Features {
            keypoints: vec![kp(0.0), kp(1.0), kp(2.0)],
            descriptors: vec![
                Descriptor([0; 32]),
                Descriptor([1; 32]),
                Descriptor([2; 32]),
            ],
        };
        f.retain_flagged(&[true, false, true]);
        assert_eq!(f.len(), 2);
        assert_eq!(f.keypoints[1].x, 2.0);
        assert_eq!(f.descriptors[1], Descriptor([2; 32]));
    }
}
