//! ORB extraction in the manner of ORB-SLAM2 (Mur-Artal & Tardós 2017), on OpenCV primitives.
//!
//! 1. An image pyramid of `levels` levels, each `scale_factor` smaller than the previous
//!    (bilinear `cv::resize`).
//! 2. The feature budget is split over the levels geometrically, level `i` getting
//!    `N (1 - 1/s) / (1 - (1/s)^L) · (1/s)^i` features (the last level takes the remainder).
//! 3. FAST-9 (`cv::FAST`, non-maximum suppression) on a grid of 30 px cells: each cell keeps the
//!    corners found with the initial threshold (20) and only when it has none, FAST runs again
//!    on that cell (grown by FAST's 3 px margin) with the minimum threshold (7). The
//!    initial-threshold pass runs once over the whole level, which gives the corners per-cell
//!    runs would give up to non-maximum suppression across cell borders, without hundreds of
//!    tiny calls.
//! 4. A quadtree distributes the corners over the level: nodes split into four until there are
//!    as many nodes as the level's budget (nodes with one corner stop splitting, empty ones are
//!    dropped; when a full round of splits would overshoot, the most populated nodes split
//!    first), then each node keeps its strongest corner.
//! 5. Orientation from the intensity centroid of a circular patch of radius 15.5 (Rosin; ORB).
//! 6. 256-bit steered BRIEF on the level image smoothed by a 7x7 Gaussian (σ = 2): the test
//!    pairs of `pattern` are rotated by the keypoint angle, quantised to 5° steps with a
//!    precomputed table (the ORB paper's lookup table uses 12°).
//!
//! Keypoints are returned in level-0 pixel coordinates (pixel centres mapped between levels).

use opencv::core::{self, Mat, Rect, Size, Vector};
use opencv::prelude::*;

use super::pattern::{brief_pattern, TestPair};
use super::quadtree::{distribute_quadtree, Corner};
use super::{Descriptor, FeatureExtractor, Features, KeyPoint, ScalePyramid};
use crate::error::{Result, TrackingError};
use crate::image::GrayImage;

/// Keypoints stay this far (px) from a level's border so every patch and test fits.
const EDGE_THRESHOLD: i32 = 19;
/// Radius of the orientation patch.
const HALF_PATCH: i32 = 15;
/// Side of a FAST grid cell (level pixels).
const CELL_SIZE: i32 = 30;

/// Parameters of [`OrbExtractor`] (ORB-SLAM2's `ORBextractor.*` settings).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrbSettings {
    /// Total feature budget over all levels (`nFeatures`, 1000).
    pub features: usize,
    /// Scale between pyramid levels (`scaleFactor`, 1.2).
    pub scale_factor: f64,
    /// Number of pyramid levels (`nLevels`, 8).
    pub levels: usize,
    /// Initial FAST threshold (`iniThFAST`, 20).
    pub initial_fast_threshold: u8,
    /// Minimum FAST threshold used in cells without corners at the initial one (`minThFAST`, 7).
    pub min_fast_threshold: u8,
}

impl Default for OrbSettings {
    fn default() -> Self {
        Self {
            features: 1000,
            scale_factor: 1.2,
            levels: 8,
            initial_fast_threshold: 20,
            min_fast_threshold: 7,
        }
    }
}

impl OrbSettings {
    /// Checks the ranges: at least one feature and level, a scale factor in `(1, 4]`, and
    /// `0 < min_fast_threshold <= initial_fast_threshold`.
    pub fn validate(&self) -> Result<()> {
        let bad = |name, reason: String| Err(TrackingError::InvalidParameter { name, reason });
        if self.features == 0 {
            return bad("features", "must be at least 1".into());
        }
        if self.levels == 0 || self.levels > 32 {
            return bad("levels", format!("must be in 1..=32, got {}", self.levels));
        }
        if !(self.scale_factor > 1.0 && self.scale_factor <= 4.0) {
            return bad(
                "scale_factor",
                format!("must be in (1, 4], got {}", self.scale_factor),
            );
        }
        if self.min_fast_threshold == 0 || self.min_fast_threshold > self.initial_fast_threshold {
            return bad(
                "min_fast_threshold",
                format!(
                    "must be in 1..=initial ({}), got {}",
                    self.initial_fast_threshold, self.min_fast_threshold
                ),
            );
        }
        Ok(())
    }

    /// Feature budget of each level (geometric split, remainder to the last level).
    pub fn features_per_level(&self) -> Vec<usize> {
        let factor = 1.0 / self.scale_factor;
        let n = self.features as f64;
        let mut per_level = Vec::with_capacity(self.levels);
        let mut desired = n * (1.0 - factor) / (1.0 - factor.powi(self.levels as i32));
        let mut total = 0usize;
        for _ in 0..self.levels.saturating_sub(1) {
            let count = desired.round() as usize;
            per_level.push(count);
            total += count;
            desired *= factor;
        }
        per_level.push(self.features.saturating_sub(total));
        per_level
    }
}

/// The ORB-SLAM2-style ORB extractor; see the module docs for the algorithm.
pub struct OrbExtractor {
    settings: OrbSettings,
    pyramid: ScalePyramid,
    features_per_level: Vec<usize>,
    /// The BRIEF pattern rotated to each of [`ANGLE_BINS`] orientations.
    rotated_pattern: Vec<Vec<RotatedPair>>,
    /// [`Self::rotated_pattern`] as offsets from the centre in a level of `offsets_step`
    /// columns (recomputed when the level width changes).
    pattern_offsets: Vec<Vec<(isize, isize)>>,
    offsets_step: usize,
    /// `u_max[v]`: half-width of the circular orientation patch at row offset `v`.
    u_max: Vec<i32>,
    /// Reused level images (index 0 = input copy).
    levels: Vec<Mat>,
    /// Reused blurred level images.
    blurred: Vec<Mat>,
}

impl std::fmt::Debug for OrbExtractor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OrbExtractor")
            .field("settings", &self.settings)
            .finish_non_exhaustive()
    }
}

impl OrbExtractor {
    /// An extractor with the given settings (validated).
    pub fn new(settings: OrbSettings) -> Result<Self> {
        settings.validate()?;
        // The patch is {(u, v) : u² + v² <= (r + 1/2)²}: symmetric under 90° rotations.
        let r2 = (f64::from(HALF_PATCH) + 0.5).powi(2);
        let u_max = (0..=HALF_PATCH)
            .map(|v| (r2 - f64::from(v * v)).max(0.0).sqrt().floor() as i32)
            .collect();
        Ok(Self {
            settings,
            pyramid: ScalePyramid::new(settings.levels, settings.scale_factor),
            features_per_level: settings.features_per_level(),
            rotated_pattern: rotate_pattern(&brief_pattern()),
            pattern_offsets: Vec::new(),
            offsets_step: 0,
            u_max,
            levels: Vec::new(),
            blurred: Vec::new(),
        })
    }

    /// The settings.
    pub fn settings(&self) -> &OrbSettings {
        &self.settings
    }

    fn build_pyramid(&mut self, image: &GrayImage) -> Result<()> {
        let rows = image.height() as i32;
        let cols = image.width() as i32;
        let base = Mat::new_rows_cols_with_data(rows, cols, image.data())?;
        self.levels.resize_with(self.settings.levels, Mat::default);
        base.copy_to(&mut self.levels[0])?;
        for level in 1..self.settings.levels {
            let scale = self.pyramid.scale_factors[level];
            let size = Size::new(
                (f64::from(cols) / scale).round() as i32,
                (f64::from(rows) / scale).round() as i32,
            );
            let (done, rest) = self.levels.split_at_mut(level);
            if size.width <= 2 * EDGE_THRESHOLD || size.height <= 2 * EDGE_THRESHOLD {
                rest[0] = Mat::default();
                continue;
            }
            opencv::imgproc::resize(
                &done[level - 1],
                &mut rest[0],
                size,
                0.0,
                0.0,
                opencv::imgproc::INTER_LINEAR,
            )?;
        }
        Ok(())
    }

    /// FAST corners of one level with the cell rule of the module docs.
    fn detect_level(&self, level_image: &Mat) -> Result<Vec<Corner>> {
        let cols = level_image.cols();
        let rows = level_image.rows();
        let min_border = EDGE_THRESHOLD - 3;
        let width = cols - 2 * min_border;
        let height = rows - 2 * min_border;
        if width <= 6 || height <= 6 {
            return Ok(Vec::new());
        }
        let roi = Mat::roi(
            level_image,
            Rect::new(min_border, min_border, width, height),
        )?;
        let mut keypoints: Vector<core::KeyPoint> = Vector::new();
        opencv::features2d::fast(
            &roi,
            &mut keypoints,
            i32::from(self.settings.initial_fast_threshold),
            true,
        )?;
        let n_cols = (width / CELL_SIZE).max(1);
        let n_rows = (height / CELL_SIZE).max(1);
        let cell_w = f64::from(width) / f64::from(n_cols);
        let cell_h = f64::from(height) / f64::from(n_rows);
        let cell_of = |x: f32, y: f32| -> usize {
            let cx = ((f64::from(x) / cell_w) as i32).clamp(0, n_cols - 1);
            let cy = ((f64::from(y) / cell_h) as i32).clamp(0, n_rows - 1);
            (cy * n_cols + cx) as usize
        };
        // Positions in one call (OpenCV's keypoints are boxed objects); the responses are
        // FAST's scores, computed here from the image as `cv::FAST` computes them.
        let step = cols as usize;
        let data = level_image.data_bytes()?;
        let score_at = |x: f32, y: f32| -> f32 {
            let centre =
                (y as usize + min_border as usize) * step + x as usize + min_border as usize;
            f32::from(fast_score(data, step, centre))
        };
        let mut positions: Vector<core::Point2f> = Vector::new();
        core::KeyPoint::convert_def(&keypoints, &mut positions)?;
        let mut occupied = vec![false; (n_cols * n_rows) as usize];
        let mut weak: Vector<core::KeyPoint> = Vector::new();
        // ROI coordinates of every corner.
        let mut found: Vec<Corner> = Vec::with_capacity(positions.len() + 64);
        for pt in positions.as_slice() {
            occupied[cell_of(pt.x, pt.y)] = true;
            found.push(Corner {
                x: pt.x,
                y: pt.y,
                response: score_at(pt.x, pt.y),
            });
        }
        // Cells without a corner at the initial threshold: FAST again at the minimum threshold
        // on the cell grown by FAST's 3 px margin (clamped to the ROI); keep corners of the cell.
        for cy in 0..n_rows {
            for cx in 0..n_cols {
                let cell = (cy * n_cols + cx) as usize;
                if occupied[cell] {
                    continue;
                }
                let x0 = ((f64::from(cx) * cell_w) as i32 - 3).max(0);
                let y0 = ((f64::from(cy) * cell_h) as i32 - 3).max(0);
                let x1 = ((f64::from(cx + 1) * cell_w).ceil() as i32 + 3).min(width);
                let y1 = ((f64::from(cy + 1) * cell_h).ceil() as i32 + 3).min(height);
                if x1 - x0 < 7 || y1 - y0 < 7 {
                    continue;
                }
                let cell_roi = Mat::roi(&roi, Rect::new(x0, y0, x1 - x0, y1 - y0))?;
                weak.clear();
                opencv::features2d::fast(
                    &cell_roi,
                    &mut weak,
                    i32::from(self.settings.min_fast_threshold),
                    true,
                )?;
                if weak.is_empty() {
                    continue;
                }
                core::KeyPoint::convert_def(&weak, &mut positions)?;
                for pt in positions.as_slice() {
                    let (x, y) = (pt.x + x0 as f32, pt.y + y0 as f32);
                    if cell_of(x, y) == cell {
                        found.push(Corner {
                            x,
                            y,
                            response: score_at(x, y),
                        });
                    }
                }
            }
        }
        let offset = min_border as f32;
        let corners = found
            .into_iter()
            .map(|c| Corner {
                x: c.x + offset,
                y: c.y + offset,
                response: c.response,
            })
            // FAST keeps a 3 px margin inside the ROI, so corners are >= EDGE_THRESHOLD inside.
            .filter(|c| {
                c.x >= EDGE_THRESHOLD as f32
                    && c.y >= EDGE_THRESHOLD as f32
                    && c.x < (cols - EDGE_THRESHOLD) as f32
                    && c.y < (rows - EDGE_THRESHOLD) as f32
            })
            .collect();
        Ok(corners)
    }

    /// Orientation (degrees, `[0, 360)`) from the intensity centroid around `(x, y)`.
    fn orientation(&self, data: &[u8], step: usize, x: i32, y: i32) -> f64 {
        let centre = y as usize * step + x as usize;
        // The centre row, then rows v and -v together: m10 takes u (p(u, v) + p(u, -v)), m01
        // takes v (p(u, v) - p(u, -v)); integer sums, so the order does not matter.
        let half = HALF_PATCH as usize;
        let row = &data[centre - half..=centre + half];
        let mut m10: i64 = 0;
        for (k, &value) in row.iter().enumerate() {
            m10 += (k as i64 - half as i64) * i64::from(value);
        }
        let mut m01: i64 = 0;
        for v in 1..=HALF_PATCH as usize {
            let half = self.u_max[v] as usize;
            let below = &data[centre + v * step - half..=centre + v * step + half];
            let above = &data[centre - v * step - half..=centre - v * step + half];
            let (mut row_moment, mut row_difference) = (0i32, 0i32);
            for (k, (&b, &a)) in below.iter().zip(above).enumerate() {
                let (b, a) = (i32::from(b), i32::from(a));
                row_moment += (k as i32 - half as i32) * (b + a);
                row_difference += b - a;
            }
            m10 += i64::from(row_moment);
            m01 += v as i64 * i64::from(row_difference);
        }
        let angle = (m01 as f64).atan2(m10 as f64).to_degrees();
        if angle < 0.0 {
            angle + 360.0
        } else {
            angle
        }
    }

    /// The pattern offsets for levels of `step` columns.
    fn prepare_offsets(&mut self, step: usize) {
        if self.offsets_step == step && !self.pattern_offsets.is_empty() {
            return;
        }
        let step = step as isize;
        let linear = |(dx, dy): (i8, i8)| isize::from(dy) * step + isize::from(dx);
        self.pattern_offsets = self
            .rotated_pattern
            .iter()
            .map(|pairs| pairs.iter().map(|&(a, b)| (linear(a), linear(b))).collect())
            .collect();
        self.offsets_step = step as usize;
    }

    /// Steered BRIEF on the blurred level image, with the pattern rotated to the nearest of
    /// [`ANGLE_BINS`] precomputed orientations (the ORB paper's lookup table, here 5° steps).
    /// `offsets` is [`Self::pattern_offsets`] for the level's step.
    fn describe_with(
        offsets: &[Vec<(isize, isize)>],
        data: &[u8],
        centre: usize,
        angle_deg: f64,
    ) -> Descriptor {
        let bin = ((angle_deg * ANGLE_BINS as f64 / 360.0).round() as usize) % ANGLE_BINS;
        let offsets = &offsets[bin];
        let at = |o: isize| -> u8 { data[(centre as isize + o) as usize] };
        let mut bytes = [0u8; 32];
        for (byte, pairs) in bytes.iter_mut().zip(offsets.chunks_exact(8)) {
            let mut b = 0u8;
            for (bit, &(pa, pb)) in pairs.iter().enumerate() {
                b |= u8::from(at(pa) < at(pb)) << bit;
            }
            *byte = b;
        }
        Descriptor(bytes)
    }

    /// Steered BRIEF of the keypoint at `(x, y)` of a level of `step` columns.
    #[cfg(test)]
    fn describe(&mut self, data: &[u8], step: usize, x: i32, y: i32, angle_deg: f64) -> Descriptor {
        self.prepare_offsets(step);
        let centre = y as usize * step + x as usize;
        Self::describe_with(&self.pattern_offsets, data, centre, angle_deg)
    }
}

/// The Bresenham circle of radius 3 FAST-9 tests, in order around the centre.
const FAST_CIRCLE: [(isize, isize); 16] = [
    (0, 3),
    (1, 3),
    (2, 2),
    (3, 1),
    (3, 0),
    (3, -1),
    (2, -2),
    (1, -3),
    (0, -3),
    (-1, -3),
    (-2, -2),
    (-3, -1),
    (-3, 0),
    (-3, 1),
    (-2, 2),
    (-1, 3),
];

/// The FAST-9 score of the corner at `centre` (index into `data`, a level of `step` columns):
/// the largest `t` such that 9 contiguous circle pixels are all brighter than the centre by
/// more than `t`, or all darker by more than `t` (`cv::FAST`'s response for a corner found at
/// any threshold below it). Every circle pixel must lie in `data`.
fn fast_score(data: &[u8], step: usize, centre: usize) -> u8 {
    let v = i16::from(data[centre]);
    // The differences around the circle, wrapped to 24 entries so that every arc of 9 is a
    // contiguous slice; the extremes of 3 consecutive entries, then of 3 such triples.
    let mut d = [0i16; 24];
    for (k, &(dx, dy)) in FAST_CIRCLE.iter().enumerate() {
        let at = (centre as isize + dy * step as isize + dx) as usize;
        d[k] = v - i16::from(data[at]);
    }
    for k in 16..24 {
        d[k] = d[k - 16];
    }
    let mut low = [0i16; 22];
    let mut high = [0i16; 22];
    for k in 0..22 {
        low[k] = d[k].min(d[k + 1]).min(d[k + 2]);
        high[k] = d[k].max(d[k + 1]).max(d[k + 2]);
    }
    let mut best: i16 = 0;
    for k in 0..16 {
        // Darker by more than t on the arc: min(d) > t; brighter: min(-d) = -max(d) > t.
        let darker = low[k].min(low[k + 3]).min(low[k + 6]);
        let brighter = -(high[k].max(high[k + 3]).max(high[k + 6]));
        best = best.max(darker).max(brighter);
    }
    (best - 1).clamp(0, 255) as u8
}

/// A test pair rotated to one orientation: integer `(dx, dy)` offsets of its two points.
type RotatedPair = ((i8, i8), (i8, i8));

/// Number of precomputed pattern orientations (5° apart).
pub const ANGLE_BINS: usize = 72;

/// The pattern rotated by `360° · k / ANGLE_BINS` for each `k`, rounded half away from zero.
fn rotate_pattern(pattern: &[TestPair]) -> Vec<Vec<RotatedPair>> {
    let round = |v: f64| -> i8 { v.round() as i8 };
    (0..ANGLE_BINS)
        .map(|k| {
            let (sin, cos) = (k as f64 * 360.0 / ANGLE_BINS as f64)
                .to_radians()
                .sin_cos();
            let rotate =
                |(px, py): (f64, f64)| (round(px * cos - py * sin), round(px * sin + py * cos));
            pattern.iter().map(|t| (rotate(t.a), rotate(t.b))).collect()
        })
        .collect()
}

impl FeatureExtractor for OrbExtractor {
    fn extract(&mut self, image: &GrayImage) -> Result<Features> {
        self.extract_streaming(image, &mut |_| {})
    }

    /// Hands over each pyramid level's keypoints (after FAST and the quadtree distribution,
    /// before orientation and descriptors).
    fn extract_streaming(
        &mut self,
        image: &GrayImage,
        on_keypoints: &mut dyn FnMut(&[nalgebra::Point2<f64>]),
    ) -> Result<Features> {
        self.build_pyramid(image)?;
        let mut features = Features::default();
        features.keypoints.reserve(self.settings.features);
        features.descriptors.reserve(self.settings.features);
        let mut positions = Vec::new();
        self.blurred.resize_with(self.settings.levels, Mat::default);
        for level in 0..self.settings.levels {
            let level_image = &self.levels[level];
            if level_image.empty() {
                continue;
            }
            let corners = self.detect_level(level_image)?;
            let bounds = (
                EDGE_THRESHOLD as f32,
                (level_image.cols() - EDGE_THRESHOLD) as f32,
                EDGE_THRESHOLD as f32,
                (level_image.rows() - EDGE_THRESHOLD) as f32,
            );
            let kept = distribute_quadtree(&corners, bounds, self.features_per_level[level]);
            if kept.is_empty() {
                continue;
            }
            let scale = self.pyramid.scale_factors[level];
            positions.clear();
            positions.extend(kept.iter().map(|&i| {
                let c = corners[i];
                nalgebra::Point2::new(
                    (f64::from(c.x) + 0.5) * scale - 0.5,
                    (f64::from(c.y) + 0.5) * scale - 0.5,
                )
            }));
            on_keypoints(&positions);
            opencv::imgproc::gaussian_blur(
                &self.levels[level],
                &mut self.blurred[level],
                Size::new(7, 7),
                2.0,
                2.0,
                core::BORDER_REFLECT_101,
            )?;
            let step = self.levels[level].cols() as usize;
            self.prepare_offsets(step);
            let raw = self.levels[level].data_bytes()?;
            let blurred = self.blurred[level].data_bytes()?;
            for (&i, position) in kept.iter().zip(&positions) {
                let c = corners[i];
                let (x, y) = (c.x.round() as i32, c.y.round() as i32);
                let angle = self.orientation(raw, step, x, y);
                let centre = y as usize * step + x as usize;
                let descriptor = Self::describe_with(&self.pattern_offsets, blurred, centre, angle);
                features.keypoints.push(KeyPoint {
                    x: position.x,
                    y: position.y,
                    angle,
                    octave: level,
                    response: c.response,
                });
                features.descriptors.push(descriptor);
            }
        }
        Ok(features)
    }

    fn scale_pyramid(&self) -> &ScalePyramid {
        &self.pyramid
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn budget_split_matches_orb_slam2_formula() {
        let per_level = OrbSettings::default().features_per_level();
        assert_eq!(per_level.len(), 8);
        assert_eq!(per_level.iter().sum::<usize>(), 1000);
        // N (1 - 1/1.2) / (1 - 1.2^-8) = 217.0...
        assert_eq!(per_level[0], 217);
        assert_eq!(per_level[1], 181);
        assert!(per_level.windows(2).all(|w| w[0] >= w[1]));
    }

    #[test]
    fn settings_are_validated() {
        assert!(OrbSettings {
            features: 0,
            ..Default::default()
        }
        .validate()
        .is_err());
        assert!(OrbSettings {
            scale_factor: 1.0,
            ..Default::default()
        }
        .validate()
        .is_err());
        assert!(OrbSettings {
            min_fast_threshold: 30,
            ..Default::default()
        }
        .validate()
        .is_err());
        assert!(OrbSettings::default().validate().is_ok());
    }

    fn textured_image(width: u32, height: u32, shift: f64) -> GrayImage {
        // Smooth random blobs: deterministic texture with corners at many scales.
        let mut data = vec![0u8; (width * height) as usize];
        for y in 0..height {
            for x in 0..width {
                let (xf, yf) = (f64::from(x) - shift, f64::from(y));
                let v = 128.0
                    + 50.0 * ((xf * 0.11).sin() * (yf * 0.07).cos())
                    + 40.0 * ((xf * 0.031 + yf * 0.047).sin()).signum()
                    + 30.0 * (((xf * 0.013).floor() + (yf * 0.019).floor()) % 2.0);
                data[(y * width + x) as usize] = v.clamp(0.0, 255.0) as u8;
            }
        }
        GrayImage::new(width, height, data).unwrap()
    }

    #[test]
    fn extracts_budgeted_features_inside_the_border() {
        let mut orb = OrbExtractor::new(OrbSettings::default()).unwrap();
        let image = textured_image(640, 480, 0.0);
        let f = orb.extract(&image).unwrap();
        assert!(f.len() > 300 && f.len() <= 1000, "{}", f.len());
        assert_eq!(f.keypoints.len(), f.descriptors.len());
        for kp in &f.keypoints {
            let s = 1.2f64.powi(kp.octave as i32);
            assert!(
                kp.x >= 19.0 * s - 1.0 && kp.x < 640.0 - 19.0 * s + 1.0,
                "{kp:?}"
            );
            assert!((0.0..360.0).contains(&kp.angle));
        }
        assert!(f.keypoints.iter().any(|k| k.octave > 3));
        // Deterministic.
        assert_eq!(orb.extract(&image).unwrap(), f);
        // A uniform image has no corners at all.
        let black = GrayImage::new(640, 480, vec![0; 640 * 480]).unwrap();
        assert!(orb.extract(&black).unwrap().is_empty());
        // A tiny image gives no features, not a panic.
        let tiny = GrayImage::new(20, 20, vec![9; 400]).unwrap();
        assert!(orb.extract(&tiny).unwrap().is_empty());
    }

    #[test]
    fn fast_score_is_opencv_fast_response() {
        // cv::FAST's response of every corner it finds, at a low and a high threshold, is the
        // score computed here from the image alone.
        let image = textured_image(400, 320, 1.5);
        let mat = Mat::new_rows_cols_with_data(320, 400, image.data()).unwrap();
        let mut compared = 0;
        for threshold in [7, 20, 40] {
            let mut keypoints: Vector<core::KeyPoint> = Vector::new();
            opencv::features2d::fast(&mat, &mut keypoints, threshold, true).unwrap();
            for kp in keypoints.iter() {
                let (x, y) = (kp.pt().x as usize, kp.pt().y as usize);
                let score = fast_score(image.data(), 400, y * 400 + x);
                assert_eq!(f32::from(score), kp.response(), "({x}, {y}) at {threshold}");
                assert!(i32::from(score) >= threshold);
                compared += 1;
            }
        }
        assert!(compared > 100, "{compared} corners compared");
    }

    #[test]
    fn orientation_follows_a_rotated_gradient() {
        // A linear ramp increasing along direction theta: the intensity centroid lies in that
        // direction, so the angle must be theta.
        let orb = OrbExtractor::new(OrbSettings::default()).unwrap();
        for theta_deg in [0.0f64, 37.0, 90.0, 200.0, 315.0] {
            let (s, c) = theta_deg.to_radians().sin_cos();
            let size = 64usize;
            let mut data = vec![0u8; size * size];
            for y in 0..size {
                for x in 0..size {
                    let (dx, dy) = (x as f64 - 32.0, y as f64 - 32.0);
                    data[y * size + x] = (128.0 + 3.0 * (dx * c + dy * s)) as u8;
                }
            }
            let angle = orb.orientation(&data, size, 32, 32);
            let diff = (angle - theta_deg + 540.0) % 360.0 - 180.0;
            assert!(diff.abs() < 1.0, "theta {theta_deg}: got {angle}");
        }
    }

    #[test]
    fn descriptors_are_rotation_invariant_for_rotated_patches() {
        // Rotating the image by 90 degrees about a keypoint and adding 90 to its angle must give
        // (nearly) the same descriptor: only rounding of rotated test points differs.
        let mut orb = OrbExtractor::new(OrbSettings::default()).unwrap();
        let size = 61usize;
        let centre = 30i32;
        let image = textured_image(size as u32, size as u32, 3.0);
        let src = image.data();
        let mut rotated = vec![0u8; size * size];
        // rotated(x, y) = src at the point rotated by -90 degrees about the centre.
        for y in 0..size as i32 {
            for x in 0..size as i32 {
                let (dx, dy) = (x - centre, y - centre);
                let (sx, sy) = (centre + dy, centre - dx);
                rotated[(y as usize) * size + x as usize] = src[sy as usize * size + sx as usize];
            }
        }
        let a0 = orb.orientation(src, size, centre, centre);
        let a1 = orb.orientation(&rotated, size, centre, centre);
        let diff = (a1 - a0 + 540.0) % 360.0 - 180.0;
        assert!((diff - 90.0).abs() < 1e-9, "angles {a0} {a1}");
        let d0 = orb.describe(src, size, centre, centre, a0);
        let d1 = orb.describe(&rotated, size, centre, centre, a0 + 90.0);
        assert!(d0.distance(&d1) <= 8, "distance {}", d0.distance(&d1));
    }
}
