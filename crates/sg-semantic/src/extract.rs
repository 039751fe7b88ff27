//! Object extraction: one static detection in one keyframe to one 3D observation
//! (SG-SLAM.md §4, the thesis algorithm with the reference code's bugs fixed, and the
//! additions below that make it measure occluded objects and objects standing on or in front
//! of planes; each is a field of [`ExtractorConfig`] and can be switched off).
//!
//! For a detection box `B` (clipped to the image) and its central part `C`
//! (`crop_fraction` = 0.6 of its width and height):
//!
//! 1. **Samples.** The depth pixels of `B` and of a ring around it (from `ring_margin_px` to
//!    `ring_margin_px + ring_width_px` outside `B`) on a pixel grid of stride `s` (see
//!    [`ExtractorConfig::stride`]) are back-projected (`sg-pointcloud`), skipping invalid depth
//!    (never placed at the origin), depths outside `[min_depth, max_depth]` and pixels inside
//!    dynamic boxes.
//! 2. **Background planes** (addition). Up to `background_planes` RANSAC planes of the samples
//!    (seeded, inliers within `plane_distance + plane_distance_per_z2 z²`). A plane is
//!    *background* (floor, wall, the table an object stands on) when on some side of `B` most
//!    of its inliers on that side's border continue outward into the ring (and at least 3):
//!    it goes on beyond the detection, which a face of the detected object does not (the box
//!    is the object's visible extent). Sides count separately: a wall behind an object in a
//!    corner goes on upward, but not sideways into the other wall nor down into the floor.
//!    Background inliers are removed from `B`. A plane with more inliers in the ring than in
//!    `B` that does not go on across the border (something in front of it hides that) is
//!    background in `B` where it is seen through holes: its patches there (grown over samples
//!    within twice the inlier distance) that have only nearer samples, or background, around
//!    them (a wall seen through the gaps of a chair that people and a desk hide); a patch next
//!    to a surface at its own depth is that surface crossing the plane and stays.
//! 3. **Statistical outlier removal** of the samples of `C` (`k = 50`, `std_mul = 1.0`):
//!    outliers do not count for the scores or the extent.
//! 4. **Euclidean clustering** (tolerance 0.02 m) of the remaining samples of `B`, computed
//!    exactly on the sample grid (see the `segment` module: a pixel window bound replaces the
//!    k-d tree radius search), plus two kinds of links for what 2 cm misses (additions):
//!    grid neighbours on a surface seen at a grazing angle (closer than `grazing_factor`
//!    sample spacings, at most 3 tolerances, or three samples in a row with equal steps), and
//!    *occlusion bridges* between two parts of one surface layer seen on both sides of
//!    something in front of them (a chair behind a desk: back rest above, legs below).
//!    The clusters of the crop are the components with samples in `C`; the reference's
//!    limits of 1000 / 30000 points at stride 1 become `1000 / s²` and `30000 / s²` (the
//!    minimum capped at `min_cluster_fraction` of the crop's samples).
//! 5. **Similarity.** Each cluster `k` goes back to the image as the bounding box `r3_k` of its
//!    sample pixels (each sample covers an `s x s` cell) and
//!
//!    ```text
//!    overlap_k   = IoU(R, r3_k)
//!    deviate_k   = max(|centre(R) - centre(r3_k)|, min_deviate_px)      (pixels)
//!    similarity_k = overlap_k * n_points_k / deviate_k
//!    ```
//!
//!    with `R = C` and the crop part of the cluster for [`ExtentSource::Crop`] (the thesis),
//!    and `R = B` and the whole component for [`ExtentSource::FullBox`] (default: the cluster
//!    as it will be measured, against the box it has to explain; the clutter in front of an
//!    occluded chair fills its crop but not its box). The floor `min_deviate_px` (1 px)
//!    guards `deviate = 0`.
//! 6. **Occluded parts** (addition, [`ExtractorConfig::join_occluded_parts`], full-box extent
//!    only). One part of an object can hide the part behind it where they meet in the image
//!    (a plant's foliage over its pot, a desk's top over its far legs), so that 2 cm splits
//!    them into clusters of which the similarity keeps one. The best cluster is joined by
//!    every other cluster of `B` that is seen only *behind* it where they meet (consecutive
//!    samples of a grid row or column with only background, invalid or masked cells between
//!    them; farther by more than `occlusion_margin` at two or more such contacts, nearer at
//!    none; the nearest contact within `occlusion_max_gap` in 3D), that has fewer samples
//!    than it, that does not go on beyond `B` (its border samples do not continue, off the
//!    background, into the ring on most of some side: a surface behind the object that is
//!    larger than it) and that is not mostly inside the smaller boxes of the keyframe's other
//!    detections (a chair's legs seen under a desk: [`ObjectExtractor::extract_among`]).
//!    Clutter in front of the object is never joined (it is in front where they meet); a
//!    cluster behind a joined part is not joined either (one round). The union is scored as
//!    one cluster.
//! 7. **Ratio test.** The best and the second-best similarity are tracked (a new best demotes
//!    the old best, the reference's bug fixed); the best (with its occluded parts: the
//!    runner-up is then the best cluster outside them) is kept only when
//!    `best * ratio > second` (thesis `ratio = 0.1`: the best must be 10x the runner-up). No
//!    cluster, or a best similarity of 0, rejects the detection (the reference added an empty
//!    object).
//! 8. **Extent.** The chosen cluster's samples (the whole component in `B`, with its occluded
//!    parts, for
//!    [`ExtentSource::FullBox`], its crop part for [`ExtentSource::Crop`]) go to the world
//!    frame with `world_from_camera`; the centre and axis-aligned size (along world x, y, z)
//!    are their bounding volume ([`parry3d_f64::bounding_volume::Aabb`]). The points and an
//!    [`ObservationView`] of the box go with the observation ([`MeasuredObservation`]) for the
//!    database's multi-view extent fusion ([`crate::extent`]).
//!
//! A box reaching the image border (`border_margin_px`) is a *partial view*: measured the same
//! way and flagged ([`MeasuredObservation::partial`]), or rejected when
//! `measure_partial_views` is false.

use nalgebra::{Isometry3, Point3, Vector3};
use parry3d_f64::bounding_volume::Aabb as ParryAabb;
use sg_geometry::{BoundingBox, PinholeCamera};
use sg_pointcloud::{
    DepthImage, DepthProjector, FrameOptions, NeighborIndex, PixelBox, PointCloud,
    StatisticalOutlierRemoval,
};

use crate::error::{Result, SemanticError};
use crate::segment::{
    border_continuation, cell_range, link_euclidean, link_grid_neighbours, link_occlusion_bridges,
    link_smooth_continuations, plane_threshold, ransac_planes, DisjointSets, SampleGrid,
};

/// Fewest inliers of a plane (inside the box and in the ring).
const MIN_PLANE_INLIERS: usize = 20;
/// Grazing-surface links never span more than this many clustering tolerances.
const GRAZING_CAP_TOLERANCES: f32 = 3.0;
/// Smooth-continuation links never span more than this many clustering tolerances per step.
const SMOOTH_MAX_STEP_TOLERANCES: f32 = 10.0;
/// Fewest samples of an occluded part (see [`ExtractorConfig::min_occluded_part_fraction`]).
pub const MIN_OCCLUDED_PART_SAMPLES: usize = 4;
/// Fewest border cells through which a background plane continues beyond the box.
const MIN_CONTINUING_CELLS: usize = 3;

/// Where the object's centre and size are measured (see the [module docs](self), step 8).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum ExtentSource {
    /// The chosen crop cluster grown over the whole detection box (default).
    #[default]
    FullBox,
    /// The chosen cluster of the central crop only (the thesis, literally).
    Crop,
}

/// How the pixel stride of one detection is chosen.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Stride {
    /// The same stride for every box.
    Fixed(u32),
    /// Per box: the largest stride `s <= max` such that the crop keeps about `target_samples`
    /// samples or more, and such that neighbouring samples at the crop's median depth `z` are
    /// at most 3/4 of the clustering tolerance apart (`s * z / fx <= 0.75 tolerance`), so the
    /// stride does not split a surface facing the camera into clusters. `s >= 1` always.
    Adaptive {
        /// Samples wanted in the crop (bounds the cost per detection).
        target_samples: usize,
        /// Largest stride.
        max: u32,
    },
}

/// Parameters of [`ObjectExtractor`]; [`Default`] gives SG-SLAM's values.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ExtractorConfig {
    /// Fraction of the box's width and height kept around its centre (0.6).
    pub crop_fraction: f64,
    /// Pixel stride (default adaptive, about 2500 samples per crop, at most 4).
    pub stride: Stride,
    /// Valid depth range in metres (0.5 - 5.0).
    pub min_depth: f64,
    /// Valid depth range in metres (0.5 - 5.0).
    pub max_depth: f64,
    /// Statistical outlier removal neighbours (50).
    pub sor_mean_k: usize,
    /// Statistical outlier removal standard-deviation multiplier (1.0).
    pub sor_std_mul: f64,
    /// Euclidean clustering distance tolerance in metres (0.02).
    pub cluster_tolerance: f32,
    /// Smallest cluster at stride 1 (reference 1000); scaled by `1 / s²`.
    pub min_cluster_points: usize,
    /// Largest cluster at stride 1 (reference 30000); scaled by `1 / s²`.
    pub max_cluster_points: usize,
    /// The smallest cluster is further capped at this fraction of the crop's samples after
    /// outlier removal (0.25): the reference's absolute 1000 points would reject every object
    /// whose central 60% covers fewer than 1000 pixels (a bottle beyond about 1.5 m).
    pub min_cluster_fraction: f64,
    /// Ratio test: the best cluster is kept when `best * ratio > second` (thesis 0.1).
    pub ratio: f64,
    /// Floor of the centre deviation in pixels (guards `deviate = 0`; 1 px).
    pub min_deviate_px: f64,
    /// Boxes whose clipped width or height is below this (pixels) are rejected (4 px).
    pub min_box_side_px: f64,
    /// Where centre and size are measured.
    pub extent: ExtentSource,
    /// Background planes: at most this many RANSAC planes are tested per box (4; 0 disables
    /// background removal).
    pub background_planes: usize,
    /// RANSAC iterations per plane (100).
    pub plane_iterations: usize,
    /// Plane inlier distance at depth `z`: `plane_distance + plane_distance_per_z2 * z^2`
    /// metres (0.01 + 0.001 z²: depth noise of RGB-D cameras grows with z²).
    pub plane_distance: f64,
    /// See [`plane_distance`](Self::plane_distance).
    pub plane_distance_per_z2: f64,
    /// A plane needs at least this fraction of the box-and-ring samples (0.05) to be tested.
    pub plane_min_fraction: f64,
    /// The ring of samples outside the box that decides whether a plane is background starts
    /// this far outside the box (8 px: beyond box jitter, so the object's own faces do not
    /// reach it)...
    pub ring_margin_px: f64,
    /// ...and is this wide (12 px).
    pub ring_width_px: f64,
    /// A plane is background (floor, wall, supporting table top) when at least this fraction
    /// of its inliers on the box's border continue outward into the ring (0.5, a majority):
    /// it goes on beyond the object's box.
    pub background_continuation: f64,
    /// Occlusion bridges join two parts of the object seen on both sides of something in
    /// front of them (`None` disables them): the occluder is nearer than both parts by more
    /// than this margin (0.05 m).
    pub occlusion_margin: Option<f64>,
    /// Largest 3D gap an occlusion bridge spans (1.0 m).
    pub occlusion_max_gap: f64,
    /// Grid neighbours are also joined when closer than `grazing_factor` times the sample
    /// spacing of a surface facing the camera (6: surfaces seen down to 9.6° from grazing,
    /// a table top from a camera above it, stay one cluster; 0 disables).
    pub grazing_factor: f64,
    /// Boxes reaching within this many pixels of the image border are *partial views* (2 px;
    /// `None`: no box is): the part of the object outside the image is not measured.
    pub border_margin_px: Option<f64>,
    /// Partial views are measured and flagged ([`MeasuredObservation::partial`]; the database
    /// lets them extend an object's fused extent, see [`crate::extent`]) when true (default),
    /// rejected ([`Rejection::AtImageBorder`]) when false.
    pub measure_partial_views: bool,
    /// Occluded parts (with [`ExtentSource::FullBox`]): the chosen cluster is joined by the
    /// smaller clusters of the box seen only behind it where they meet it in the image (an
    /// object's own part hidden in part by another part of it: a plant's pot below its
    /// foliage, a desk's far legs below its top), that do not go on beyond the box, are not
    /// mostly inside the smaller boxes of other detections and come within
    /// `occlusion_max_gap` of it in 3D; see the [module docs](self), step 6.
    #[serde(default = "default_true")]
    pub join_occluded_parts: bool,
    /// An occluded part is joined only when it has at least this fraction of the chosen
    /// cluster's samples, and at least [`MIN_OCCLUDED_PART_SAMPLES`] (0.02): a few samples of
    /// the object behind, left at the edge of a depth discontinuity by noisy depth, are not a
    /// part of the object in front.
    #[serde(default = "default_min_occluded_part_fraction")]
    pub min_occluded_part_fraction: f64,
    /// Seed of the RANSAC sampling.
    pub seed: u64,
}

fn default_true() -> bool {
    true
}

fn default_min_occluded_part_fraction() -> f64 {
    0.02
}

impl Default for ExtractorConfig {
    fn default() -> Self {
        Self {
            crop_fraction: 0.6,
            stride: Stride::Adaptive {
                target_samples: 600,
                max: 4,
            },
            min_depth: 0.5,
            max_depth: 5.0,
            sor_mean_k: 50,
            sor_std_mul: 1.0,
            cluster_tolerance: 0.02,
            min_cluster_points: 1000,
            max_cluster_points: 30000,
            min_cluster_fraction: 0.25,
            ratio: 0.1,
            min_deviate_px: 1.0,
            min_box_side_px: 4.0,
            extent: ExtentSource::FullBox,
            background_planes: 6,
            plane_iterations: 100,
            plane_distance: 0.01,
            plane_distance_per_z2: 0.001,
            plane_min_fraction: 0.02,
            ring_margin_px: 8.0,
            ring_width_px: 12.0,
            background_continuation: 0.5,
            occlusion_margin: Some(0.05),
            occlusion_max_gap: 1.0,
            grazing_factor: 6.0,
            border_margin_px: Some(2.0),
            measure_partial_views: true,
            join_occluded_parts: true,
            min_occluded_part_fraction: default_min_occluded_part_fraction(),
            seed: 0,
        }
    }
}

impl ExtractorConfig {
    /// Checks every value.
    pub fn validate(&self) -> Result<()> {
        let bad = |name: &'static str, reason: String| {
            Err(SemanticError::InvalidParameter { name, reason })
        };
        if !(self.crop_fraction > 0.0 && self.crop_fraction <= 1.0) {
            return bad(
                "crop_fraction",
                format!("must be in (0, 1], got {}", self.crop_fraction),
            );
        }
        match self.stride {
            Stride::Fixed(0) => return bad("stride", "must be at least 1".into()),
            Stride::Adaptive { max: 0, .. } => {
                return bad("stride", "adaptive maximum must be at least 1".into())
            }
            Stride::Adaptive {
                target_samples: 0, ..
            } => return bad("stride", "adaptive target must be at least 1 sample".into()),
            _ => {}
        }
        if !(self.min_depth.is_finite()
            && self.max_depth.is_finite()
            && self.min_depth >= 0.0
            && self.min_depth <= self.max_depth)
        {
            return bad(
                "depth_range",
                format!(
                    "need finite 0 <= min <= max, got [{}, {}]",
                    self.min_depth, self.max_depth
                ),
            );
        }
        if self.sor_mean_k == 0 || !self.sor_std_mul.is_finite() {
            return bad(
                "sor",
                format!(
                    "need k >= 1 and a finite multiplier, got ({}, {})",
                    self.sor_mean_k, self.sor_std_mul
                ),
            );
        }
        if !(self.cluster_tolerance.is_finite() && self.cluster_tolerance > 0.0) {
            return bad(
                "cluster_tolerance",
                format!("must be positive, got {}", self.cluster_tolerance),
            );
        }
        if self.min_cluster_points > self.max_cluster_points {
            return bad("min_cluster_points", "exceeds max_cluster_points".into());
        }
        if !(self.min_cluster_fraction >= 0.0 && self.min_cluster_fraction <= 1.0) {
            return bad(
                "min_cluster_fraction",
                format!("must be in [0, 1], got {}", self.min_cluster_fraction),
            );
        }
        if !(self.ratio.is_finite() && self.ratio > 0.0) {
            return bad("ratio", format!("must be positive, got {}", self.ratio));
        }
        if !(self.min_deviate_px.is_finite() && self.min_deviate_px > 0.0) {
            return bad(
                "min_deviate_px",
                format!("must be positive, got {}", self.min_deviate_px),
            );
        }
        if !(self.min_box_side_px.is_finite() && self.min_box_side_px >= 1.0) {
            return bad(
                "min_box_side_px",
                format!("must be at least 1, got {}", self.min_box_side_px),
            );
        }
        let non_negative = [
            ("plane_distance", self.plane_distance),
            ("plane_distance_per_z2", self.plane_distance_per_z2),
            ("ring_margin_px", self.ring_margin_px),
            ("ring_width_px", self.ring_width_px),
            ("occlusion_max_gap", self.occlusion_max_gap),
            ("grazing_factor", self.grazing_factor),
            ("border_margin_px", self.border_margin_px.unwrap_or(0.0)),
            ("occlusion_margin", self.occlusion_margin.unwrap_or(0.0)),
        ];
        for (name, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return bad(name, format!("must be finite and >= 0, got {value}"));
            }
        }
        for (name, value) in [
            ("plane_min_fraction", self.plane_min_fraction),
            ("background_continuation", self.background_continuation),
        ] {
            if !(0.0..=1.0).contains(&value) {
                return bad(name, format!("must be in [0, 1], got {value}"));
            }
        }
        Ok(())
    }
}

/// One object measured in one keyframe (the output of [`ObjectExtractor::extract`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectObservation {
    /// Class name (system vocabulary).
    pub class: String,
    /// Detection score.
    pub score: f32,
    /// Centre of the object's axis-aligned box, world frame (metres).
    pub centre: Point3<f64>,
    /// Edge lengths of the axis-aligned box along world x, y, z (metres).
    pub size: Vector3<f64>,
    /// Points of the chosen cluster (after the extent step).
    pub n_points: usize,
    /// Similarity of the chosen cluster (step 5).
    pub similarity: f64,
    /// Similarity of the runner-up (0 when there was one cluster).
    pub second_similarity: f64,
    /// The pixel stride used for this box.
    pub stride: u32,
}

impl ObjectObservation {
    /// Volume of the axis-aligned box (cubic metres).
    pub fn volume(&self) -> f64 {
        self.size.x * self.size.y * self.size.z
    }
}

/// An observation with what it measured: the world points of the chosen cluster (the
/// object's surface in this keyframe) and whether the box was cut by the image border. It
/// dereferences to its [`ObjectObservation`].
#[derive(Debug, Clone, PartialEq)]
pub struct MeasuredObservation {
    /// Class, score, centre and size of this view.
    pub observation: ObjectObservation,
    /// The chosen cluster's points, world frame (the samples of the pixel grid).
    pub points: Vec<Point3<f64>>,
    /// What the detection box showed: its depth samples and which of them the chosen cluster
    /// holds ([`ObservationView::classify`]).
    pub view: ObservationView,
    /// The box reaches the image border ([`ExtractorConfig::border_margin_px`]): the object
    /// may go on outside the image.
    pub partial: bool,
}

/// The depth samples of one detection box on the extraction's pixel grid, each marked as part
/// of the chosen cluster or not, with the camera: whether a world point was in view in the box
/// and part of the object there.
#[derive(Debug, Clone, PartialEq)]
pub struct ObservationView {
    camera: PinholeCamera,
    camera_from_world: Isometry3<f64>,
    /// The detection box (clipped to the image).
    bbox: BoundingBox,
    stride: u32,
    u0: u32,
    v0: u32,
    cols: usize,
    rows: usize,
    /// Sample depth per grid cell (metres; 0: no sample: invalid, out of range, masked).
    depth: Vec<f32>,
    /// The sample belongs to the chosen cluster.
    chosen: Vec<bool>,
}

impl ObservationView {
    /// A view without samples: no evidence about any point (for observations made by hand).
    pub fn blind(camera: PinholeCamera) -> Self {
        Self {
            camera,
            camera_from_world: Isometry3::identity(),
            bbox: BoundingBox::new(0.0, 0.0, 0.0, 0.0),
            stride: 1,
            u0: 0,
            v0: 0,
            cols: 0,
            rows: 0,
            depth: Vec::new(),
            chosen: Vec::new(),
        }
    }

    /// What this view says about the world point `p`: `Some(true)` when the sample at its
    /// pixel is within `tolerance` (metres, along the ray) of `p` and part of the chosen
    /// cluster, `Some(false)` when it is another surface within `tolerance`; `None` without
    /// evidence (outside the box, no sample at its pixel, something nearer than
    /// `p - tolerance` in front of it, or a sample farther than `p + tolerance`).
    pub fn classify(&self, p: &[f64; 3], tolerance: f64) -> Option<bool> {
        let q = self.camera_from_world * Point3::from(*p);
        let px = self.camera.project(&q)?;
        if !self.bbox.contains(&px) {
            return None;
        }
        let s = f64::from(self.stride);
        let c = ((px.x - f64::from(self.u0)) / s).round();
        let r = ((px.y - f64::from(self.v0)) / s).round();
        if c < 0.0 || r < 0.0 || c as usize >= self.cols || r as usize >= self.rows {
            return None;
        }
        let k = r as usize * self.cols + c as usize;
        let z = f64::from(self.depth[k]);
        if z <= 0.0 || z < q.z - tolerance {
            return None;
        }
        // A sample farther than the point is no evidence either: at grazing angles the sample
        // next to a surface point's projection is often far behind it.
        (z <= q.z + tolerance).then_some(self.chosen[k])
    }
}

impl std::ops::Deref for MeasuredObservation {
    type Target = ObjectObservation;
    fn deref(&self) -> &ObjectObservation {
        &self.observation
    }
}

/// Why a detection gave no object.
#[derive(Debug, Clone, PartialEq)]
pub enum Rejection {
    /// The box has a non-finite coordinate.
    NonFiniteBox,
    /// Nothing of the box is inside the image, or what is left is thinner than
    /// `min_box_side_px`.
    DegenerateBox,
    /// The box reaches the image border (within `border_margin_px`) and partial views are
    /// not measured (`measure_partial_views` false): the object may go on outside the image.
    AtImageBorder,
    /// The crop has too few valid depth samples for outlier removal (`<= sor_mean_k`).
    TooFewPoints {
        /// Valid samples in the crop.
        samples: usize,
    },
    /// Clustering found no cluster within the size limits.
    NoCluster,
    /// The ratio test failed: `best * ratio <= second`.
    Ambiguous {
        /// Best similarity.
        best: f64,
        /// Second-best similarity.
        second: f64,
    },
}

/// The outcome of one detection.
#[derive(Debug, Clone, PartialEq)]
pub enum Extraction {
    /// An object was measured.
    Object(Box<MeasuredObservation>),
    /// The detection was rejected, and why.
    Rejected(Rejection),
}

/// The similarity score of one candidate cluster (step 5 of the [module docs](self)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClusterScore {
    /// `IoU(crop, r3)`.
    pub overlap: f64,
    /// Centre distance in pixels, floored at `min_deviate_px`.
    pub deviate: f64,
    /// Points of the cluster.
    pub n_points: usize,
    /// `overlap * n_points / deviate`.
    pub similarity: f64,
}

/// Scores a cluster's image box `r3` against the crop `region`.
pub fn score_cluster(
    region: &BoundingBox,
    r3: &BoundingBox,
    n_points: usize,
    min_deviate_px: f64,
) -> ClusterScore {
    let overlap = region.iou(r3);
    let deviate = (region.centre() - r3.centre()).norm().max(min_deviate_px);
    ClusterScore {
        overlap,
        deviate,
        n_points,
        similarity: overlap * n_points as f64 / deviate,
    }
}

/// The best and second-best of a list of similarities: `(index of best, best, second)`, or
/// `None` for an empty list. A new best demotes the previous best to second (the reference
/// code forgot to). NaN similarities count as 0.
pub fn best_and_second(similarities: &[f64]) -> Option<(usize, f64, f64)> {
    let mut best: Option<(usize, f64)> = None;
    let mut second = 0.0f64;
    for (i, &s) in similarities.iter().enumerate() {
        let s = if s.is_nan() { 0.0 } else { s };
        match best {
            None => best = Some((i, s)),
            Some((_, b)) if s > b => {
                second = b;
                best = Some((i, s));
            }
            Some(_) => second = second.max(s),
        }
    }
    best.map(|(i, b)| (i, b, second))
}

/// The ratio test: keep the best when `best > 0` and `best * ratio > second`.
pub fn passes_ratio_test(best: f64, second: f64, ratio: f64) -> bool {
    best > 0.0 && best * ratio > second
}

/// Extracts 3D objects from detection boxes of one camera (build once, reuse per keyframe).
#[derive(Debug, Clone)]
pub struct ObjectExtractor {
    projector: DepthProjector,
    /// One projector per stride the configuration can choose (index = stride - 1), built once:
    /// a projector holds a ray per pixel.
    strided: Vec<DepthProjector>,
    config: ExtractorConfig,
    sor: StatisticalOutlierRemoval,
}

impl ObjectExtractor {
    /// An extractor for `camera` with depth `depth_factor` (raw units per metre, 5000 for TUM).
    pub fn new(camera: PinholeCamera, depth_factor: f64, config: ExtractorConfig) -> Result<Self> {
        config.validate()?;
        let projector = DepthProjector::new(camera, depth_factor)?
            .with_depth_range(config.min_depth, config.max_depth)?;
        let sor = StatisticalOutlierRemoval::new(config.sor_mean_k, config.sor_std_mul)?;
        let max_stride = match config.stride {
            Stride::Fixed(s) => s,
            Stride::Adaptive { max, .. } => max,
        };
        let strided = (1..=max_stride)
            .map(|s| projector.clone().with_stride(s))
            .collect::<std::result::Result<Vec<_>, _>>()?;
        Ok(Self {
            projector,
            strided,
            config,
            sor,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &ExtractorConfig {
        &self.config
    }

    /// The camera.
    pub fn camera(&self) -> &PinholeCamera {
        self.projector.camera()
    }

    /// Measures the object of one detection box.
    ///
    /// `dynamic_boxes` are excluded from the object's pixels (people in front of a chair).
    ///
    /// # Errors
    /// Only for inputs that do not fit the camera (depth image size); everything about the box
    /// and the depth content is a [`Rejection`].
    pub fn extract(
        &self,
        depth: DepthImage<'_>,
        world_from_camera: &Isometry3<f64>,
        class: &str,
        score: f32,
        bbox: &BoundingBox,
        dynamic_boxes: &[BoundingBox],
    ) -> Result<Extraction> {
        self.extract_among(
            depth,
            world_from_camera,
            class,
            score,
            bbox,
            dynamic_boxes,
            &[],
        )
    }

    /// [`extract`](Self::extract) knowing the boxes of the keyframe's other static detections
    /// (`other_boxes`): a cluster mostly inside a smaller one of them is that object's, not an
    /// occluded part of this one ([`ExtractorConfig::join_occluded_parts`]).
    ///
    /// # Errors
    /// As [`extract`](Self::extract).
    #[allow(clippy::too_many_arguments)]
    pub fn extract_among(
        &self,
        depth: DepthImage<'_>,
        world_from_camera: &Isometry3<f64>,
        class: &str,
        score: f32,
        bbox: &BoundingBox,
        dynamic_boxes: &[BoundingBox],
        other_boxes: &[BoundingBox],
    ) -> Result<Extraction> {
        let camera = self.projector.camera();
        let cfg = &self.config;
        let (w, h) = (camera.width as usize, camera.height as usize);
        if depth.width != camera.width || depth.height != camera.height || depth.data.len() < w * h
        {
            return Err(sg_pointcloud::PointCloudError::ImageSize(format!(
                "depth image is {}x{} ({} values), the camera is {w}x{h}",
                depth.width,
                depth.height,
                depth.data.len()
            ))
            .into());
        }
        if !bbox.is_finite() {
            return Ok(Extraction::Rejected(Rejection::NonFiniteBox));
        }
        let Some(full) = bbox.clipped(camera.width, camera.height) else {
            return Ok(Extraction::Rejected(Rejection::DegenerateBox));
        };
        if full.width() < cfg.min_box_side_px || full.height() < cfg.min_box_side_px {
            return Ok(Extraction::Rejected(Rejection::DegenerateBox));
        }
        let partial = cfg.border_margin_px.is_some_and(|margin| {
            let (w, h) = (f64::from(camera.width), f64::from(camera.height));
            // Pixel edges of the image are -0.5 and w - 0.5 (pixel centres at integers).
            full.x_min < margin - 0.5
                || full.y_min < margin - 0.5
                || full.x_max > w - 0.5 - margin
                || full.y_max > h - 0.5 - margin
        });
        if partial && !cfg.measure_partial_views {
            return Ok(Extraction::Rejected(Rejection::AtImageBorder));
        }
        let crop = full.scaled_about_centre(cfg.crop_fraction);
        let stride = self.choose_stride(depth, &crop);
        let projector = &self.strided[(stride as usize).clamp(1, self.strided.len()) - 1];
        let exclusions: Vec<PixelBox> = dynamic_boxes.iter().map(PixelBox::from).collect();
        // The box and the ring around it (clipped to the image).
        let outer = cfg.ring_margin_px + cfg.ring_width_px;
        let region = BoundingBox::new(
            full.x_min - outer,
            full.y_min - outer,
            full.x_max + outer,
            full.y_max + outer,
        )
        .clipped(camera.width, camera.height)
        .unwrap_or(full);
        let options = FrameOptions::new()
            .exclude(exclusions)
            .region(PixelBox::from(region));
        let (cloud, pixels) = projector.project_with_pixels(depth, None, &options)?;
        let (points, _) = cloud.into_parts();
        let span = |lo: f64, hi: f64, n: u32| {
            let clamp = |x: f64| x.max(0.0).ceil().min(f64::from(n)) as u32;
            (clamp(lo), clamp(hi))
        };
        let grid = SampleGrid::new(
            stride,
            span(region.x_min, region.x_max, camera.width),
            span(region.y_min, region.y_max, camera.height),
            points,
            &pixels,
            depth.data,
            camera.width as usize,
            self.projector.depth_factor() as f32,
        );
        let n = grid.points.len();
        let full_px = PixelBox::from(full);
        let crop_px = PixelBox::from(crop);
        let inside = |b: &PixelBox, i: usize| {
            let [u, v] = pixels[i];
            b.contains(f64::from(u), f64::from(v))
        };
        let in_box: Vec<bool> = (0..n).map(|i| inside(&full_px, i)).collect();
        let in_crop: Vec<bool> = (0..n).map(|i| inside(&crop_px, i)).collect();
        // Background planes: planes of the box and its ring that continue beyond the box.
        let mut active = in_box.clone();
        let on_background = self.background(&grid, &full);
        for (a, &bg) in active.iter_mut().zip(&on_background) {
            if bg {
                *a = false;
            }
        }
        // Statistical outlier removal of the crop's samples (thesis step 2).
        let crop_indices: Vec<usize> = (0..n).filter(|&i| active[i] && in_crop[i]).collect();
        if crop_indices.len() <= cfg.sor_mean_k {
            return Ok(Extraction::Rejected(Rejection::TooFewPoints {
                samples: crop_indices.len(),
            }));
        }
        let crop_cloud =
            PointCloud::from_points(crop_indices.iter().map(|&i| grid.points[i]).collect());
        let crop_inliers = self.sor.inlier_indices(&crop_cloud)?;
        // Outliers do not count as the object's samples (scores and extent), but they stay
        // in the connectivity: they are the crop's border rows (their neighbours are
        // farther), and cutting them would cut the crop off from the rest of the box.
        let mut counted = active.clone();
        for &i in &crop_indices {
            counted[i] = false;
        }
        for &k in &crop_inliers {
            counted[crop_indices[k]] = true;
        }
        let crop_inlier_count = crop_inliers.len();
        // Euclidean connectivity over the box (exact, on the grid) and occlusion bridges.
        let mut sets = DisjointSets::new(n);
        link_euclidean(
            &grid,
            &active,
            cfg.cluster_tolerance,
            camera.fx,
            camera.fy,
            &mut sets,
        );
        if cfg.grazing_factor > 0.0 {
            link_grid_neighbours(
                &grid,
                &active,
                (
                    cfg.grazing_factor as f32,
                    GRAZING_CAP_TOLERANCES * cfg.cluster_tolerance,
                ),
                camera.fx.min(camera.fy) as f32,
                &mut sets,
            );
        }
        if cfg.grazing_factor > 0.0 {
            link_smooth_continuations(
                &grid,
                &active,
                cfg.cluster_tolerance,
                SMOOTH_MAX_STEP_TOLERANCES * cfg.cluster_tolerance,
                &mut sets,
            );
        }
        if let Some(margin) = cfg.occlusion_margin {
            link_occlusion_bridges(
                &grid,
                &active,
                margin as f32,
                cfg.occlusion_max_gap as f32,
                &mut sets,
            );
        }
        // Components, in order of their first sample.
        let mut slot: Vec<u32> = vec![u32::MAX; n];
        let mut components: Vec<Vec<usize>> = Vec::new();
        for i in (0..n).filter(|&i| counted[i]) {
            let root = sets.find(i as u32) as usize;
            if slot[root] == u32::MAX {
                slot[root] = components.len() as u32;
                components.push(Vec::new());
            }
            components[slot[root] as usize].push(i);
        }
        // Clusters of the crop: each component's crop samples (thesis steps 3-4).
        let s2 = (stride * stride) as usize;
        let fraction_cap = (cfg.min_cluster_fraction * crop_inlier_count as f64).ceil() as usize;
        let min_size = cfg.min_cluster_points.div_ceil(s2).min(fraction_cap).max(1);
        let max_size = cfg.max_cluster_points.div_ceil(s2).max(min_size);
        let half = 0.5 * f64::from(stride);
        let mut candidates: Vec<(usize, f64)> = Vec::new();
        for (c, members) in components.iter().enumerate() {
            let crop_part: Vec<usize> = members.iter().copied().filter(|&i| in_crop[i]).collect();
            // The size limits hold for what is measured: the crop's cluster (thesis), or the
            // whole component of a crop cluster (full-box extent; an occluded object's crop
            // may hold only its legs).
            let measured = match cfg.extent {
                ExtentSource::Crop => crop_part.len(),
                ExtentSource::FullBox => members.len(),
            };
            if crop_part.is_empty() || measured < min_size || measured > max_size {
                continue;
            }
            let score = match cfg.extent {
                ExtentSource::Crop => {
                    let r3 = pixel_bounds(crop_part.iter().map(|&i| pixels[i]), half);
                    score_cluster(&crop, &r3, crop_part.len(), cfg.min_deviate_px)
                }
                // The cluster as it will be measured, against the box it has to explain.
                ExtentSource::FullBox => {
                    let r3 = pixel_bounds(members.iter().map(|&i| pixels[i]), half);
                    score_cluster(&full, &r3, members.len(), cfg.min_deviate_px)
                }
            };
            candidates.push((c, score.similarity));
        }
        let similarities: Vec<f64> = candidates.iter().map(|c| c.1).collect();
        let Some((best_index, mut best, mut second)) = best_and_second(&similarities) else {
            return Ok(Extraction::Rejected(Rejection::NoCluster));
        };
        let mut parts = vec![candidates[best_index].0];
        if cfg.join_occluded_parts && cfg.extent == ExtentSource::FullBox {
            let context = JoinContext {
                grid: &grid,
                components: &components,
                pixels: &pixels,
                full: &full,
                other_boxes,
                frame: self.border_frame(&grid, &full),
                on_background: &on_background,
                margin: cfg.occlusion_margin.unwrap_or(0.0) as f32,
                max_gap: cfg.occlusion_max_gap as f32,
                grazing_factor: cfg.grazing_factor as f32,
                focal: camera.fx.min(camera.fy) as f32,
                fraction: cfg.background_continuation,
                min_part_fraction: cfg.min_occluded_part_fraction,
            };
            // The best cluster with its occluded parts; the runner-up is the best candidate
            // outside them.
            let union = context.with_occluded_parts(candidates[best_index].0);
            let n_union: usize = union.iter().map(|&c| components[c].len()).sum();
            let r3 = pixel_bounds(
                union
                    .iter()
                    .flat_map(|&c| components[c].iter().map(|&i| pixels[i])),
                half,
            );
            let score = score_cluster(&full, &r3, n_union, cfg.min_deviate_px).similarity;
            second = candidates
                .iter()
                .filter(|(c, _)| !union.contains(c))
                .map(|c| c.1)
                .fold(0.0, f64::max);
            best = score;
            parts = union;
        }
        if !passes_ratio_test(best, second, cfg.ratio) {
            return Ok(Extraction::Rejected(Rejection::Ambiguous { best, second }));
        }
        let members: Vec<usize> = {
            let mut m: Vec<usize> = parts
                .iter()
                .flat_map(|&c| components[c].iter().copied())
                .collect();
            m.sort_unstable();
            m
        };
        let chosen: Vec<usize> = match cfg.extent {
            ExtentSource::Crop => members.iter().copied().filter(|&i| in_crop[i]).collect(),
            ExtentSource::FullBox => members,
        };
        let to_world = |i: usize| {
            let p = grid.points[i];
            world_from_camera * Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]))
        };
        let world: Vec<Point3<f64>> = chosen.iter().map(|&i| to_world(i)).collect();
        let view = {
            let (u0, v0) = (grid.u0, grid.v0);
            let mut depth = vec![0.0f32; grid.cols * grid.rows];
            let mut is_chosen = vec![false; grid.cols * grid.rows];
            for i in (0..n).filter(|&i| in_box[i]) {
                let k = grid.cell_of[i] as usize;
                depth[k] = grid.points[i][2];
            }
            for &i in &chosen {
                is_chosen[grid.cell_of[i] as usize] = true;
            }
            ObservationView {
                camera: *camera,
                camera_from_world: world_from_camera.inverse(),
                bbox: full,
                stride,
                u0,
                v0,
                cols: grid.cols,
                rows: grid.rows,
                depth,
                chosen: is_chosen,
            }
        };
        let aabb = ParryAabb::from_points(world.iter().copied());
        Ok(Extraction::Object(Box::new(MeasuredObservation {
            observation: ObjectObservation {
                class: class.to_string(),
                score,
                centre: aabb.center(),
                size: aabb.extents(),
                n_points: chosen.len(),
                similarity: best,
                second_similarity: second,
                stride,
            },
            points: world,
            view,
            partial,
        })))
    }

    /// The plane inlier distance coefficients `(a, b)` of `a + b z^2`.
    fn plane_distance(&self) -> (f32, f32) {
        (
            self.config.plane_distance as f32,
            self.config.plane_distance_per_z2 as f32,
        )
    }

    /// The samples (box and ring) on the background planes of a box: RANSAC planes of the
    /// box-and-ring samples that go on beyond the box on some side ([`goes_beyond`]: at least
    /// `background_continuation` of their inliers on that side's border continue into the
    /// ring outward, see [`border_continuation`]).
    fn background(&self, grid: &SampleGrid, full: &BoundingBox) -> Vec<bool> {
        let cfg = &self.config;
        if cfg.background_planes == 0 || grid.points.is_empty() {
            return vec![false; grid.points.len()];
        }
        let (a, b) = self.plane_distance();
        let points = &grid.points;
        let min_inliers =
            ((cfg.plane_min_fraction * points.len() as f64).ceil() as usize).max(MIN_PLANE_INLIERS);
        let seed = cfg.seed ^ (points.len() as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15);
        let all: Vec<usize> = (0..points.len()).collect();
        let planes = ransac_planes(
            points,
            &all,
            cfg.background_planes,
            min_inliers,
            cfg.plane_iterations,
            (a, b),
            seed,
        );
        let frame = self.border_frame(grid, full);
        let mut on_background = vec![false; points.len()];
        let mut seen_outside = Vec::new();
        for plane in planes {
            let inlier: Vec<bool> = points
                .iter()
                .map(|p| plane.distance(p) < plane_threshold(a, b, p[2]))
                .collect();
            let is_inlier = |i: usize| inlier[i];
            // The band goes on with the plane when at least half of its samples are inliers.
            let continues = |_: usize, band: &[usize]| {
                !band.is_empty() && 2 * band.iter().filter(|&&j| inlier[j]).count() >= band.len()
            };
            let sides = frame.continuation(grid, &is_inlier, &continues);
            // A plane seen mostly outside the box (in the ring) is background too where
            // something in front of it hides its continuation at the box's border (a wall seen
            // through the gaps of a chair that people and a desk hide).
            let (mut inside, mut outside) = (0usize, 0usize);
            for (i, &is) in inlier.iter().enumerate() {
                if is {
                    let k = grid.cell_of[i] as usize;
                    let (r, c) = (k / grid.cols, k % grid.cols);
                    if frame.box_cells.0.contains(&c) && frame.box_cells.1.contains(&r) {
                        inside += 1;
                    } else {
                        outside += 1;
                    }
                }
            }
            if goes_beyond(&sides, cfg.background_continuation) {
                for (bg, &is) in on_background.iter_mut().zip(&inlier) {
                    *bg |= is;
                }
            } else if outside > inside {
                seen_outside.push(plane);
            }
        }
        // Planes seen mostly outside the box but not going on across its border: in the box,
        // only the patches of them seen through holes (everything around them nearer, or
        // background) are background; a patch bordering a surface at its own depth is that
        // surface crossing the plane (an object's side cut by a table top's plane). The
        // patches grow over the samples within twice the inlier distance: the RANSAC plane
        // (three samples, not refined) leaves some samples of its own surface just outside.
        let margin = cfg.occlusion_margin.unwrap_or(0.0) as f32;
        let known_background = on_background.clone();
        for plane in seen_outside {
            let near: Vec<bool> = points
                .iter()
                .map(|p| plane.distance(p) < 2.0 * plane_threshold(a, b, p[2]))
                .collect();
            for patch in through_holes(grid, &near, &known_background, &frame.box_cells, margin) {
                for i in patch {
                    on_background[i] = true;
                }
            }
            for (i, p) in points.iter().enumerate() {
                let k = grid.cell_of[i] as usize;
                let (r, c) = (k / grid.cols, k % grid.cols);
                let in_box = frame.box_cells.0.contains(&c) && frame.box_cells.1.contains(&r);
                if !in_box && plane.distance(p) < plane_threshold(a, b, p[2]) {
                    on_background[i] = true;
                }
            }
        }
        on_background
    }

    /// The box's border cells and the ring's bands on `grid` (see [`border_continuation`]).
    fn border_frame(&self, grid: &SampleGrid, full: &BoundingBox) -> BorderFrame {
        let cfg = &self.config;
        let (s, m, w) = (grid.stride, cfg.ring_margin_px, cfg.ring_width_px);
        let cols = |lo: f64, hi: f64| cell_range(lo, hi, grid.u0, s, grid.cols);
        let rows = |lo: f64, hi: f64| cell_range(lo, hi, grid.v0, s, grid.rows);
        BorderFrame {
            box_cells: (cols(full.x_min, full.x_max), rows(full.y_min, full.y_max)),
            bands: [
                cols(full.x_min - m - w, full.x_min - m),
                cols(full.x_max + m, full.x_max + m + w),
                rows(full.y_min - m - w, full.y_min - m),
                rows(full.y_max + m, full.y_max + m + w),
            ],
            // Two cells of border, at least 3 px.
            border_cells: (3u32.div_ceil(s) as usize).max(2),
        }
    }

    /// The stride for a crop (see [`Stride`]).
    fn choose_stride(&self, depth: DepthImage<'_>, crop: &BoundingBox) -> u32 {
        match self.config.stride {
            Stride::Fixed(s) => s,
            Stride::Adaptive {
                target_samples,
                max,
            } => {
                let by_count = (crop.area() / target_samples as f64).sqrt().floor();
                let mut s = (by_count as u32).clamp(1, max);
                if s > 1 {
                    if let Some(z) = median_depth(depth, crop, self.projector.depth_factor()) {
                        let fx = self.projector.camera().fx;
                        let tol = f64::from(self.config.cluster_tolerance);
                        let by_spacing = (2.0 * tol * fx / z).floor().max(1.0) as u32;
                        s = s.min(by_spacing);
                    }
                }
                s.max(1)
            }
        }
    }
}

/// What joining occluded parts to a chosen cluster needs (see
/// [`ExtractorConfig::join_occluded_parts`]).
struct JoinContext<'a> {
    grid: &'a SampleGrid,
    /// The box's clusters (counted samples).
    components: &'a [Vec<usize>],
    pixels: &'a [[u32; 2]],
    full: &'a BoundingBox,
    other_boxes: &'a [BoundingBox],
    frame: BorderFrame,
    /// Samples on a background surface (box and ring).
    on_background: &'a [bool],
    margin: f32,
    max_gap: f32,
    grazing_factor: f32,
    focal: f32,
    fraction: f64,
    /// Smallest occluded part, as a fraction of the chosen cluster's samples.
    min_part_fraction: f64,
}

impl JoinContext<'_> {
    /// The cluster `start` and the clusters joined to it as its occluded parts: a cluster
    /// joins when, where it meets `start` in the image (consecutive counted samples of a grid
    /// row or column, only uncounted cells between them), it is behind it by more than
    /// `margin` at two contacts or more and never in front of it, the nearest of those
    /// contacts is within `max_gap` in 3D, it has fewer samples than `start` (a part hidden
    /// behind the object's main visible part; the floor and a wall joined at the image border,
    /// where their continuation is not seen, are larger) and it is
    /// [`eligible`](Self::eligible). One round: a cluster behind a joined part does not join
    /// (four rounds measured worse on the sg-sim presets, see the README).
    fn with_occluded_parts(&self, start: usize) -> Vec<usize> {
        let grid = self.grid;
        let n = grid.points.len();
        let mut comp_of = vec![u32::MAX; n];
        for (c, members) in self.components.iter().enumerate() {
            for &i in members {
                comp_of[i] = c as u32;
            }
        }
        let start = start as u32;
        // Per cluster: (behind, in front, nearest 3D distance squared) at its contacts with
        // `start`: consecutive counted samples of a grid row or column (only uncounted cells
        // between them: background, invalid or masked depth) of which one is in `start`.
        let mut contact: std::collections::HashMap<u32, (usize, usize, f32)> = Default::default();
        let mut record = |i: usize, j: usize| {
            let (ci, cj) = (comp_of[i], comp_of[j]);
            if ci == cj || (ci != start && cj != start) {
                return;
            }
            let (u, o) = if ci == start { (i, j) } else { (j, i) };
            let (p, q) = (grid.points[u], grid.points[o]);
            let entry = contact.entry(comp_of[o]).or_insert((0, 0, f32::MAX));
            if q[2] > p[2] + self.margin {
                entry.0 += 1;
                let d2 = (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) + (q[2] - p[2]).powi(2);
                entry.2 = entry.2.min(d2);
            } else if q[2] < p[2] - self.margin {
                entry.1 += 1;
            }
        };
        let mut scan = |cells: &mut dyn Iterator<Item = usize>| {
            let mut last: Option<usize> = None;
            for k in cells {
                let j = grid.cell[k];
                if j == crate::segment::EMPTY || comp_of[j as usize] == u32::MAX {
                    continue;
                }
                if let Some(i) = last {
                    record(i, j as usize);
                }
                last = Some(j as usize);
            }
        };
        for r in 0..grid.rows {
            scan(&mut (r * grid.cols..(r + 1) * grid.cols));
        }
        for c in 0..grid.cols {
            scan(&mut (0..grid.rows).map(|r| r * grid.cols + c));
        }
        let mut parts: Vec<usize> = contact
            .into_iter()
            .filter(|&(_, (behind, front, d2))| {
                behind >= 2 && front == 0 && d2 <= self.max_gap * self.max_gap
            })
            .map(|(c, _)| c as usize)
            .filter(|&c| {
                let (len, start_len) = (
                    self.components[c].len(),
                    self.components[start as usize].len(),
                );
                len < start_len
                    && len >= MIN_OCCLUDED_PART_SAMPLES
                    && len as f64 >= self.min_part_fraction * start_len as f64
            })
            .filter(|&c| self.eligible(c, &comp_of))
            .collect();
        parts.sort_unstable();
        parts.insert(0, start as usize);
        parts
    }

    /// Whether cluster `c` may be an occluded part: not mostly (more than half of its samples)
    /// inside the smaller boxes of the keyframe's other detections (their objects' parts: a
    /// chair's legs under a desk) and not going on beyond the box ([`goes_beyond`]: its border
    /// samples continue into the ring, off the background planes, on a surface no steeper than
    /// `grazing_factor` sample spacings, on most of some side).
    fn eligible(&self, c: usize, comp_of: &[u32]) -> bool {
        let members = &self.components[c];
        let area = self.full.area();
        let smaller: Vec<&BoundingBox> = self
            .other_boxes
            .iter()
            .filter(|b| b.area() < area)
            .collect();
        if !smaller.is_empty() {
            let inside = members
                .iter()
                .filter(|&&i| {
                    let [u, v] = self.pixels[i];
                    let p = nalgebra::Point2::new(f64::from(u), f64::from(v));
                    smaller.iter().any(|b| b.contains(&p))
                })
                .count();
            if 2 * inside > members.len() {
                return false;
            }
        }
        let grid = self.grid;
        let is_member = |i: usize| comp_of[i] == c as u32;
        // The nearest ring sample continues the surface when it is off the background and
        // within `grazing_factor` sample spacings of the border sample.
        let continues = |i: usize, band: &[usize]| {
            let Some(&j) = band.first() else {
                return false;
            };
            if self.on_background[j] {
                return false;
            }
            let (p, q) = (grid.points[i], grid.points[j]);
            let (pi, pj) = (self.pixels[i], self.pixels[j]);
            let px = ((f64::from(pi[0]) - f64::from(pj[0])).powi(2)
                + (f64::from(pi[1]) - f64::from(pj[1])).powi(2))
            .sqrt() as f32;
            let spacing = px * p[2].max(q[2]) / self.focal;
            let d2 = (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) + (q[2] - p[2]).powi(2);
            d2 < (self.grazing_factor * spacing).powi(2)
        };

        let sides = self.frame.continuation(grid, &is_member, &continues);
        !goes_beyond(&sides, self.fraction)
    }
}

/// The patches (grid-connected sets, 8-neighbourhood) of the `inlier` samples inside the box
/// `box_cells` that are seen through holes: every sample next to them (4-neighbourhood, in
/// the box) that is neither an inlier nor `background` is nearer than its neighbour in the
/// patch by more than `margin`.
fn through_holes(
    grid: &SampleGrid,
    inlier: &[bool],
    background: &[bool],
    (cols, rows): &(std::ops::Range<usize>, std::ops::Range<usize>),
    margin: f32,
) -> Vec<Vec<usize>> {
    let at = |r: usize, c: usize| {
        let j = grid.cell[r * grid.cols + c];
        (j != crate::segment::EMPTY).then_some(j as usize)
    };
    let mut seen = vec![false; grid.points.len()];
    let mut patches = Vec::new();
    for r0 in rows.clone() {
        for c0 in cols.clone() {
            let Some(i0) = at(r0, c0) else { continue };
            if !inlier[i0] || seen[i0] {
                continue;
            }
            seen[i0] = true;
            let (mut stack, mut patch, mut hole) = (vec![(r0, c0)], Vec::new(), true);
            while let Some((r, c)) = stack.pop() {
                let Some(i) = at(r, c) else { continue };
                patch.push(i);
                for (dr, dc) in [
                    (-1isize, -1isize),
                    (-1, 0),
                    (-1, 1),
                    (0, -1),
                    (0, 1),
                    (1, -1),
                    (1, 0),
                    (1, 1),
                ] {
                    let (rr, cc) = (r as isize + dr, c as isize + dc);
                    if rr < rows.start as isize
                        || cc < cols.start as isize
                        || rr >= rows.end as isize
                        || cc >= cols.end as isize
                    {
                        continue;
                    }
                    let (rr, cc) = (rr as usize, cc as usize);
                    let Some(j) = at(rr, cc) else { continue };
                    if inlier[j] {
                        if !seen[j] {
                            seen[j] = true;
                            stack.push((rr, cc));
                        }
                    } else if (dr == 0 || dc == 0)
                        && !background[j]
                        && grid.points[j][2] >= grid.points[i][2] - margin
                    {
                        hole = false;
                    }
                }
            }
            if hole {
                patches.push(patch);
            }
        }
    }
    patches
}

/// The border cells of a detection box on its sample grid and the ring's bands outward of
/// each side.
struct BorderFrame {
    box_cells: (std::ops::Range<usize>, std::ops::Range<usize>),
    bands: [std::ops::Range<usize>; 4],
    border_cells: usize,
}

impl BorderFrame {
    /// Per side `(border, continuing)` of the samples `is_member` (see [`border_continuation`]).
    fn continuation(
        &self,
        grid: &SampleGrid,
        is_member: &dyn Fn(usize) -> bool,
        continues: &dyn Fn(usize, &[usize]) -> bool,
    ) -> [(usize, usize); 4] {
        border_continuation(
            grid,
            is_member,
            continues,
            self.box_cells.clone(),
            self.border_cells,
            self.bands.clone(),
        )
    }
}

/// A surface goes on beyond the box when on some side at least [`MIN_CONTINUING_CELLS`] and
/// at least `fraction` of its samples on that side's border continue outward: the box bounds
/// the detected object on every side, so a surface crossing a side of it, along most of where
/// it meets that side, is something else (a wall behind an object in a corner continues
/// upward but not sideways into the other wall or down into the floor).
fn goes_beyond(sides: &[(usize, usize); 4], fraction: f64) -> bool {
    sides.iter().any(|&(border, continuing)| {
        continuing >= MIN_CONTINUING_CELLS && continuing as f64 >= fraction * border as f64
    })
}

/// Median valid depth (metres) of a box on a coarse grid; `None` without valid depth.
fn median_depth(depth: DepthImage<'_>, region: &BoundingBox, depth_factor: f64) -> Option<f64> {
    let (w, h) = (depth.width as usize, depth.height as usize);
    let u0 = region.x_min.max(0.0).ceil() as usize;
    let v0 = region.y_min.max(0.0).ceil() as usize;
    let u1 = (region.x_max.min(w as f64).ceil() as usize).min(w);
    let v1 = (region.y_max.min(h as f64).ceil() as usize).min(h);
    let step = ((u1.saturating_sub(u0) * v1.saturating_sub(v0)) as f64 / 400.0)
        .sqrt()
        .max(1.0) as usize;
    let mut values: Vec<u16> = Vec::new();
    for v in (v0..v1).step_by(step) {
        for u in (u0..u1).step_by(step) {
            if let Some(&d) = depth.data.get(v * w + u) {
                if d > 0 {
                    values.push(d);
                }
            }
        }
    }
    if values.is_empty() {
        return None;
    }
    let mid = values.len() / 2;
    let (_, m, _) = values.select_nth_unstable(mid);
    Some(f64::from(*m) / depth_factor)
}

/// The image box of sample pixels, each covering `[u - half, u + half)`.
fn pixel_bounds(pixels: impl Iterator<Item = [u32; 2]>, half: f64) -> BoundingBox {
    let (mut u0, mut v0, mut u1, mut v1) = (u32::MAX, u32::MAX, 0u32, 0u32);
    for [u, v] in pixels {
        u0 = u0.min(u);
        v0 = v0.min(v);
        u1 = u1.max(u);
        v1 = v1.max(v);
    }
    BoundingBox::new(
        f64::from(u0) - half,
        f64::from(v0) - half,
        f64::from(u1) + half,
        f64::from(v1) + half,
    )
}

/// All points of `cloud` connected to `seed` by chains of neighbours closer than `tolerance`
/// (the Euclidean-cluster relation of [`EuclideanClustering`](sg_pointcloud::EuclideanClustering)), increasing indices.
pub fn grow(cloud: &PointCloud, seed: &[usize], tolerance: f32) -> Result<Vec<usize>> {
    let index = NeighborIndex::new(cloud)?;
    let mut visited = vec![false; cloud.len()];
    let mut queue: Vec<usize> = Vec::with_capacity(cloud.len());
    for &i in seed {
        if i < visited.len() && !visited[i] {
            visited[i] = true;
            queue.push(i);
        }
    }
    let points = cloud.points();
    let mut head = 0;
    while head < queue.len() {
        let i = queue[head];
        head += 1;
        for j in index.within(&points[i], tolerance) {
            if !visited[j] {
                visited[j] = true;
                queue.push(j);
            }
        }
    }
    queue.sort_unstable();
    Ok(queue)
}

#[cfg(test)]
mod tests {
    use super::*;

    const W: u32 = 160;
    const H: u32 = 120;

    fn camera() -> PinholeCamera {
        PinholeCamera::new(150.0, 150.0, 79.5, 59.5, W, H).expect("valid camera")
    }

    /// A wall at `wall` metres with rectangles `(u0, v0, u1, v1, z)` in front of it.
    fn depth_image(wall: f64, rects: &[(usize, usize, usize, usize, f64)]) -> Vec<u16> {
        let mut d = vec![(wall * 5000.0) as u16; (W * H) as usize];
        for &(u0, v0, u1, v1, z) in rects {
            for v in v0..v1 {
                for u in u0..u1 {
                    d[v * W as usize + u] = (z * 5000.0) as u16;
                }
            }
        }
        d
    }

    fn extractor(config: ExtractorConfig) -> ObjectExtractor {
        ObjectExtractor::new(camera(), 5000.0, config).expect("valid")
    }

    fn run(
        ex: &ObjectExtractor,
        depth: &[u16],
        bbox: BoundingBox,
        dynamic: &[BoundingBox],
    ) -> Extraction {
        ex.extract(
            DepthImage {
                data: depth,
                width: W,
                height: H,
            },
            &Isometry3::identity(),
            "tvmonitor",
            0.9,
            &bbox,
            dynamic,
        )
        .expect("sizes fit")
    }

    #[test]
    fn best_and_second_demotes_the_old_best() {
        assert_eq!(best_and_second(&[]), None);
        assert_eq!(best_and_second(&[2.0]), Some((0, 2.0, 0.0)));
        // The reference forgot to demote: with [3, 5] it kept second = 0.
        assert_eq!(best_and_second(&[3.0, 5.0]), Some((1, 5.0, 3.0)));
        assert_eq!(best_and_second(&[5.0, 1.0, 4.0]), Some((0, 5.0, 4.0)));
        assert_eq!(best_and_second(&[f64::NAN, 1.0]), Some((1, 1.0, 0.0)));
        assert!(passes_ratio_test(10.0, 0.99, 0.1));
        assert!(!passes_ratio_test(10.0, 1.0, 0.1));
        assert!(!passes_ratio_test(0.0, 0.0, 0.1));
        // deviate = 0 is floored at 1 px.
        let b = BoundingBox::new(10.0, 10.0, 20.0, 20.0);
        let s = score_cluster(&b, &b, 50, 1.0);
        assert_eq!((s.overlap, s.deviate, s.similarity), (1.0, 1.0, 50.0));
    }

    #[test]
    fn a_box_in_front_of_a_wall_is_measured_exactly() {
        // 40 x 40 px face at 1.5 m; the detection box is 10 px larger on every side, so the
        // full box also sees the wall at 3 m (a separate cluster, far from the face).
        let depth = depth_image(3.0, &[(60, 40, 100, 80, 1.5)]);
        let bbox = BoundingBox::new(50.0, 30.0, 110.0, 90.0);
        // Full resolution, so the spans below are whole pixels.
        let ex = extractor(ExtractorConfig {
            stride: Stride::Fixed(1),
            ..ExtractorConfig::default()
        });
        let Extraction::Object(o) = run(&ex, &depth, bbox, &[]) else {
            panic!("expected an object");
        };
        // Pixels u in 60..=99: x = (u - 79.5) * 1.5 / 150, from -0.195 to 0.195 m.
        let expect = 39.0 * 1.5 / 150.0;
        assert!((o.size.x - expect).abs() < 1e-4, "{:?}", o.size);
        assert!((o.size.y - expect).abs() < 1e-4);
        assert!(o.size.z.abs() < 1e-4);
        assert!(o.centre.coords.xy().norm() < 1e-4 && (o.centre.z - 1.5).abs() < 1e-4);
        // The view of the box: the face is the object, the wall around it in the box is
        // something else, the wall behind the face is hidden, outside the box nothing is
        // known, and a point in front of the face (empty space) is no evidence either.
        let v = &o.view;
        assert_eq!(v.classify(&[0.0, 0.0, 1.5], 0.05), Some(true));
        assert_eq!(v.classify(&[0.0, 0.0, 1.53], 0.05), Some(true));
        let wall_in_box = [(52.0 - 79.5) * 3.0 / 150.0, 0.0, 3.0];
        assert_eq!(v.classify(&wall_in_box, 0.05), Some(false));
        assert_eq!(v.classify(&[0.0, 0.0, 3.0], 0.05), None);
        let wall_outside = [(20.0 - 79.5) * 3.0 / 150.0, 0.0, 3.0];
        assert_eq!(v.classify(&wall_outside, 0.05), None);
        assert_eq!(v.classify(&[0.0, 0.0, 1.0], 0.05), None);
        assert_eq!(
            ObservationView::blind(camera()).classify(&[0.0, 0.0, 1.5], 0.05),
            None
        );
        // 1600 face pixels, less the crop's border samples that outlier removal does not count
        // (std_mul 1 trims a few rows of the 36 x 36 crop's border: their neighbours are
        // farther); the extent still reaches the face's edges through them.
        assert!((1400..=1600).contains(&o.n_points), "{}", o.n_points);
        // The crop-only extent sees only the central 36 x 36 px of the box (60% of 60 px,
        // u in 62..=97, 35 px spacing); outlier removal with std_mul 1 trims the crop's
        // border samples (their neighbours are farther), so 33 to 35 px remain.
        let ex = extractor(ExtractorConfig {
            extent: ExtentSource::Crop,
            stride: Stride::Fixed(1),
            ..ExtractorConfig::default()
        });
        let Extraction::Object(c) = run(&ex, &depth, bbox, &[]) else {
            panic!("expected an object");
        };
        let px = c.size.x / 0.01;
        assert!((32.99..=35.01).contains(&px), "{:?}", c.size);
        // A pose moves the centre.
        let t = Isometry3::translation(1.0, 2.0, 3.0);
        let Extraction::Object(m) = ex
            .extract(
                DepthImage {
                    data: &depth,
                    width: W,
                    height: H,
                },
                &t,
                "tvmonitor",
                0.9,
                &bbox,
                &[],
            )
            .expect("fits")
        else {
            panic!("expected an object");
        };
        assert!((m.centre - c.centre - nalgebra::Vector3::new(1.0, 2.0, 3.0)).norm() < 1e-9);
    }

    /// Depth from a function of the pixel.
    fn depth_from(f: impl Fn(usize, usize) -> f64) -> Vec<u16> {
        let mut d = vec![0u16; (W * H) as usize];
        for v in 0..H as usize {
            for u in 0..W as usize {
                d[v * W as usize + u] = (f(u, v) * 5000.0).round() as u16;
            }
        }
        d
    }

    #[test]
    fn occluded_parts_join_the_object_and_clutter_in_front_does_not() {
        // A wall at 3 m; "foliage": u 60..100, v 30..60 at 1.5 m; "pot" below it, narrower and
        // 12 cm farther: u 70..90, v 64..85 at 1.62 m, the wall showing between them; a
        // "book" in front of the foliage: u 76..84, v 40..48 at 1.3 m. The box is the
        // object's (foliage and pot).
        let depth = depth_from(|u, v| {
            if (76..84).contains(&u) && (40..48).contains(&v) {
                1.3
            } else if (60..100).contains(&u) && (30..60).contains(&v) {
                1.5
            } else if (70..90).contains(&u) && (64..85).contains(&v) {
                1.62
            } else {
                3.0
            }
        });
        let bbox = BoundingBox::new(60.0, 30.0, 100.0, 85.0);
        let config = ExtractorConfig {
            stride: Stride::Fixed(1),
            ..ExtractorConfig::default()
        };
        let ex = extractor(config.clone());
        let Extraction::Object(o) = run(&ex, &depth, bbox, &[]) else {
            panic!("expected an object");
        };
        let (lo, hi) = (o.centre - o.size / 2.0, o.centre + o.size / 2.0);
        // Rows 30..=84: from the foliage's top at 1.5 m to the pot's bottom at 1.62 m.
        let (top, bottom) = ((30.0 - 59.5) * 1.5 / 150.0, (84.0 - 59.5) * 1.62 / 150.0);
        assert!(
            (lo.y - top).abs() < 1e-4 && (hi.y - bottom).abs() < 1e-4,
            "{lo} {hi}"
        );
        // The book in front is not part of it: depth from the foliage to the pot.
        assert!(
            (lo.z - 1.5).abs() < 1e-4 && (hi.z - 1.62).abs() < 1e-4,
            "{lo} {hi}"
        );
        // Without joining, the foliage alone.
        let alone = extractor(ExtractorConfig {
            join_occluded_parts: false,
            ..config
        });
        let Extraction::Object(f) = run(&alone, &depth, bbox, &[]) else {
            panic!("expected an object");
        };
        assert!(
            (f.size.z).abs() < 1e-4 && (f.centre.z - 1.5).abs() < 1e-4,
            "{f:?}"
        );
        // A smaller box of another detection around the pot: the pot is that object's.
        let pot_box = BoundingBox::new(68.0, 62.0, 92.0, 87.0);
        let Extraction::Object(g) = ex
            .extract_among(
                DepthImage {
                    data: &depth,
                    width: W,
                    height: H,
                },
                &Isometry3::identity(),
                "pottedplant",
                0.9,
                &bbox,
                &[],
                &[pot_box],
            )
            .expect("sizes fit")
        else {
            panic!("expected an object");
        };
        assert!((g.size.z).abs() < 1e-4, "{g:?}");
    }

    #[test]
    fn a_wall_going_on_beyond_one_side_of_the_box_is_background() {
        // An object (u 50..110, v 40..100 at 1.5 m) in front of a wall at 3 m seen above it
        // and beside it in the box (u 40..120, v 20..100). Outside the box the wall goes on
        // only upward: left and right of the box is another surface (2 m), below it the
        // floor's (1 m). On the box's border the wall's inliers continue on the top side only
        // (a third of them): the wall is still background, and the object is measured.
        let depth = depth_from(|u, v| {
            if (50..110).contains(&u) && (40..100).contains(&v) {
                1.5
            } else if v < 20 {
                3.0
            } else if v >= 100 {
                1.0
            } else if !(40..120).contains(&u) {
                2.0
            } else {
                3.0
            }
        });
        let bbox = BoundingBox::new(40.0, 20.0, 120.0, 100.0);
        let ex = extractor(ExtractorConfig {
            stride: Stride::Fixed(1),
            ..ExtractorConfig::default()
        });
        let Extraction::Object(o) = run(&ex, &depth, bbox, &[]) else {
            panic!("expected an object");
        };
        assert!(
            (o.centre.z - 1.5).abs() < 1e-6 && o.size.z.abs() < 1e-6,
            "{o:?}"
        );
        assert!((o.size.x - 59.0 * 1.5 / 150.0).abs() < 1e-4, "{:?}", o.size);
        // Per side: the top side alone continues; three cells are needed.
        assert!(goes_beyond(&[(240, 0), (240, 0), (240, 240), (0, 0)], 0.5));
        assert!(!goes_beyond(&[(240, 100), (240, 0), (2, 2), (0, 0)], 0.5));
        assert!(!goes_beyond(&[(0, 0); 4], 0.5));
    }

    #[test]
    fn a_wall_seen_through_a_hole_of_the_object_is_background() {
        // An object (u 40..120, v 20..100 at 2 m) with a 30 x 30 px hole (u 65..95, v 45..75)
        // showing a wall at 2.6 m. Around the box, something nearer (1 m) hides the wall up to
        // 16 px out, so the wall does not go on across the box's border; beyond, out to the
        // ring's end (20 px), the wall again: it is seen mostly outside the box. The patch in
        // the hole, with the object nearer all around it, is background, not an occluded part
        // of the object.
        let depth = depth_from(|u, v| {
            let (u, v) = (u as i64, v as i64);
            let outside = |lo: i64, hi: i64, x: i64| {
                (x < lo) as i64 * (lo - x) + (x >= hi) as i64 * (x - hi + 1)
            };
            let gap = outside(40, 120, u).max(outside(20, 100, v));
            if gap == 0 {
                if (65..95).contains(&u) && (45..75).contains(&v) {
                    2.6
                } else {
                    2.0
                }
            } else if gap <= 16 {
                1.0
            } else {
                2.6
            }
        });
        let bbox = BoundingBox::new(40.0, 20.0, 120.0, 100.0);
        let ex = extractor(ExtractorConfig {
            stride: Stride::Fixed(1),
            ..ExtractorConfig::default()
        });
        let Extraction::Object(o) = run(&ex, &depth, bbox, &[]) else {
            panic!("expected an object");
        };
        assert!(
            (o.centre.z - 2.0).abs() < 1e-6 && o.size.z.abs() < 1e-6,
            "{o:?}"
        );
    }

    #[test]
    fn two_equal_clusters_fail_the_ratio_test() {
        // The crop of this box is u in [65, 95), v in [45, 75), centre (80, 60). Two 5 x 30 px
        // slabs at 1.5 m (pixels 66..=70 and 90..=94, box centres 68 and 92: both 12 px
        // from the crop centre), nothing else in range.
        let depth = depth_image(6.0, &[(66, 45, 71, 75, 1.5), (90, 45, 95, 75, 1.5)]);
        let bbox = BoundingBox::new(55.0, 35.0, 105.0, 85.0);
        let ex = extractor(ExtractorConfig {
            extent: ExtentSource::Crop,
            ..ExtractorConfig::default()
        });
        match run(&ex, &depth, bbox, &[]) {
            Extraction::Rejected(Rejection::Ambiguous { best, second }) => {
                assert!(second > 0.9 * best, "{best} {second}")
            }
            other => panic!("expected the ratio test to fail, got {other:?}"),
        }
        // A 20 px slab centred on the crop and a 5 x 5 px speck: the slab wins by far.
        let depth = depth_image(6.0, &[(70, 45, 90, 75, 1.5), (90, 45, 95, 50, 1.0)]);
        let ex = extractor(ExtractorConfig {
            extent: ExtentSource::Crop,
            min_cluster_fraction: 0.0,
            ..ExtractorConfig::default()
        });
        let Extraction::Object(o) = run(&ex, &depth, bbox, &[]) else {
            panic!("expected an object");
        };
        assert!((o.centre.z - 1.5).abs() < 1e-6);
        assert!(o.second_similarity * 10.0 < o.similarity);
    }

    #[test]
    fn borders_missing_depth_and_dynamic_masks() {
        let ex = extractor(ExtractorConfig::default());
        let depth = depth_image(3.0, &[(0, 0, 40, 40, 1.0)]);
        // Entirely outside, thin after clipping, non-finite.
        for b in [
            BoundingBox::new(-50.0, -50.0, -10.0, -10.0),
            BoundingBox::new(158.0, 10.0, 200.0, 60.0),
        ] {
            assert_eq!(
                run(&ex, &depth, b, &[]),
                Extraction::Rejected(Rejection::DegenerateBox)
            );
        }
        assert_eq!(
            run(
                &ex,
                &depth,
                BoundingBox {
                    x_min: f64::NAN,
                    y_min: 0.0,
                    x_max: 10.0,
                    y_max: 10.0
                },
                &[]
            ),
            Extraction::Rejected(Rejection::NonFiniteBox)
        );
        // A box half outside the top-left corner is a partial view (measured and flagged by
        // default, rejected without partial views); a box 2 px or more inside the border is
        // not. Without the border rule the box is clipped to the object's visible part.
        let corner = BoundingBox::new(-40.0, -40.0, 40.0, 40.0);
        let Extraction::Object(o) = run(&ex, &depth, corner, &[]) else {
            panic!("a partial view is measured");
        };
        assert!(o.partial && (o.centre.z - 1.0).abs() < 1e-6);
        let ex_whole_only = extractor(ExtractorConfig {
            measure_partial_views: false,
            ..ExtractorConfig::default()
        });
        assert_eq!(
            run(&ex_whole_only, &depth, corner, &[]),
            Extraction::Rejected(Rejection::AtImageBorder)
        );
        let inside = BoundingBox::new(1.5, 1.5, 40.0, 40.0);
        for e in [&ex, &ex_whole_only] {
            assert!(matches!(run(e, &depth, inside, &[]), Extraction::Object(o) if !o.partial));
        }
        let ex_clipping = extractor(ExtractorConfig {
            border_margin_px: None,
            ..ExtractorConfig::default()
        });
        let Extraction::Object(o) = run(&ex_clipping, &depth, corner, &[]) else {
            panic!("expected an object");
        };
        assert!((o.centre.z - 1.0).abs() < 1e-6);
        // No valid depth: every pixel 0.
        let empty = vec![0u16; (W * H) as usize];
        assert_eq!(
            run(&ex, &empty, BoundingBox::new(20.0, 20.0, 80.0, 80.0), &[]),
            Extraction::Rejected(Rejection::TooFewPoints { samples: 0 })
        );
        // A dynamic box covering the whole detection leaves nothing.
        let b = BoundingBox::new(0.0, 0.0, 40.0, 40.0);
        assert!(matches!(
            run(
                &ex_clipping,
                &depth,
                b,
                &[BoundingBox::new(0.0, 0.0, 60.0, 60.0)]
            ),
            Extraction::Rejected(Rejection::TooFewPoints { .. })
        ));
        // Wrong depth image size is an error, not a rejection.
        assert!(ex
            .extract(
                DepthImage {
                    data: &depth[..100],
                    width: 10,
                    height: 10
                },
                &Isometry3::identity(),
                "x",
                1.0,
                &b,
                &[]
            )
            .is_err());
        assert!(ObjectExtractor::new(
            camera(),
            5000.0,
            ExtractorConfig {
                ratio: 0.0,
                ..ExtractorConfig::default()
            }
        )
        .is_err());
    }
}
