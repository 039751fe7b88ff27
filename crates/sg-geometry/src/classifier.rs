//! The SG-SLAM dynamic-feature classifier (SG-SLAM.md §2, steps 2-4 and 6) as a pure function.
//!
//! Input: for every keypoint of the current frame, its optical-flow partner in the previous
//! frame (or none when tracking it failed), the current frame's dynamic regions with their
//! class weights, and the previous frame's dynamic boxes. Output: a label per current keypoint,
//! the fundamental matrix used, and statistics.
//!
//! # The rule
//!
//! 1. Pairs whose previous point lies in a previous-frame dynamic box are left out of the fit;
//!    if fewer than [`ClassifierSettings::min_fit_pairs`] remain, all valid pairs are used.
//! 2. `F` is fitted by seeded RANSAC ([`estimate_fundamental_ransac`]).
//! 3. With `d` the distance of the previous point to the epipolar line `l = F p_cur` and `w`
//!    the largest weight of the current regions containing the point (1 outside all), a point
//!    is static iff `d · w < eps_std` ([`RejectionMode::Fused`]); [`RejectionMode::Geometric`]
//!    uses `d < eps_std` everywhere; [`RejectionMode::Semantic`] rejects every point inside a
//!    region and needs no `F`; [`RejectionMode::Off`] keeps everything.
//! 4. Fallbacks: when `F` cannot be fitted (too few pairs, RANSAC failure, fewer than
//!    [`ClassifierSettings::min_fit_inliers`] inliers) the frame falls back to the semantic
//!    rule on the mode's regions (none for Geometric, so nothing is rejected); when dynamic
//!    objects are present and fewer than `fallback_ratio · feature_budget` keypoints survive,
//!    every keypoint is kept for the frame.
//!
//! Points whose flow failed have no distance: in Fused mode they are dynamic inside a region
//! and [`FeatureLabel::Unknown`] outside; in Geometric mode they are unknown. Unknown points
//! are not rejected (the caller decides; SG-SLAM tracking keeps them). Coordinates should be
//! undistorted pixels (the reference code used distorted ones: a bug this crate avoids by
//! documenting the contract; the tracking layer passes undistorted keypoints).

use nalgebra::{Matrix3, Point2};
use serde::{Deserialize, Serialize};

use crate::error::GeometryError;
use crate::fundamental::{
    epipolar_distance_in_previous, estimate_fundamental_ransac, FundamentalRansac,
    EIGHT_POINT_SAMPLES,
};
use crate::region::{BoundingBox, WeightedRegion};

/// Which rejection rule to apply (the ablation modes of the thesis, Table 3-8).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum RejectionMode {
    /// No rejection: plain ORB-SLAM2.
    Off,
    /// "S": reject every keypoint inside a dynamic region.
    #[serde(rename = "s", alias = "semantic")]
    Semantic,
    /// "G": epipolar test with the fixed threshold only.
    #[serde(rename = "g", alias = "geometric")]
    Geometric,
    /// "S+G": epipolar test with the threshold divided by the region's class weight.
    #[default]
    #[serde(rename = "sg", alias = "fused")]
    Fused,
}

impl std::str::FromStr for RejectionMode {
    type Err = GeometryError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "off" | "none" => Ok(Self::Off),
            "s" | "semantic" => Ok(Self::Semantic),
            "g" | "geometric" => Ok(Self::Geometric),
            "sg" | "s+g" | "fused" => Ok(Self::Fused),
            other => Err(GeometryError::InvalidParameter {
                name: "mode",
                reason: format!("unknown rejection mode `{other}` (expected off, s, g or sg)"),
            }),
        }
    }
}

impl std::fmt::Display for RejectionMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Off => "off",
            Self::Semantic => "s",
            Self::Geometric => "g",
            Self::Fused => "sg",
        })
    }
}

/// Settings of the classifier.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ClassifierSettings {
    /// The rule.
    pub mode: RejectionMode,
    /// Standard epipolar threshold `eps_std` in pixels (1.0).
    pub eps_std: f64,
    /// Fewer fit pairs than this after excluding previous dynamic boxes: fit on all pairs (20).
    pub min_fit_pairs: usize,
    /// An `F` with fewer inliers than this counts as a failed fit (15).
    pub min_fit_inliers: usize,
    /// Keep everything when fewer than `fallback_ratio · feature_budget` keypoints survive and
    /// dynamic objects are present (0.1).
    pub fallback_ratio: f64,
    /// The feature budget of the extractor (1000).
    pub feature_budget: usize,
    /// RANSAC settings for `F` (1.0 px, 0.99 confidence).
    pub ransac: FundamentalRansac,
}

impl Default for ClassifierSettings {
    fn default() -> Self {
        Self {
            mode: RejectionMode::Fused,
            eps_std: 1.0,
            min_fit_pairs: 20,
            min_fit_inliers: 15,
            fallback_ratio: 0.1,
            feature_budget: 1000,
            ransac: FundamentalRansac::default(),
        }
    }
}

/// One current keypoint and its optical-flow partner in the previous image.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FlowPair {
    /// Keypoint in the current image (undistorted pixels).
    pub current: Point2<f64>,
    /// Its tracked position in the previous image (undistorted pixels).
    pub previous: Point2<f64>,
    /// False when the flow failed (LK status, border or appearance check).
    pub valid: bool,
}

/// The decision for one current keypoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum FeatureLabel {
    /// Kept for matching and pose estimation.
    Static,
    /// Rejected.
    Dynamic,
    /// No evidence either way (flow failed outside dynamic regions); not rejected.
    Unknown,
}

/// Where a keypoint lies relative to the dynamic objects, when the caller has segmented them
/// (for instance by depth inside their boxes); see [`classify_dynamic_features_layered`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum PointLayer {
    /// Not segmented: the region weight is looked up in the boxes (the rule of §2).
    Box,
    /// On a segmented dynamic object: rejected in [`RejectionMode::Fused`] whatever its
    /// epipolar distance (the semantic prior where the object actually is).
    OnObject,
    /// Inside a segmented dynamic object's box but off the object (background seen through or
    /// around it): the given weight replaces the box lookup (`None`: outside every other
    /// region, so the plain geometric test applies).
    OffObject {
        /// The largest weight of the unsegmented regions containing the point, if any.
        weight: Option<f64>,
    },
}

/// Why the frame did not get the full rule.
#[derive(Debug, Clone, PartialEq)]
pub enum FitFailure {
    /// Fewer than 8 valid pairs.
    TooFewPairs(usize),
    /// RANSAC or the inlier check failed.
    Fundamental(GeometryError),
    /// The fit had too few inliers to be trusted.
    TooFewInliers(usize),
}

/// Counters of one classification.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ClassifierStats {
    /// Current keypoints.
    pub keypoints: usize,
    /// Pairs with a valid, finite flow partner.
    pub valid_pairs: usize,
    /// Pairs given as valid but with non-finite coordinates (treated as invalid).
    pub non_finite_pairs: usize,
    /// Pairs used to fit `F`.
    pub fit_pairs: usize,
    /// Inliers of the fitted `F`.
    pub fit_inliers: usize,
    /// True when too few pairs survived the previous-box exclusion and all pairs were used.
    pub fit_on_all_pairs: bool,
    /// Why `F` was not available, if it was not (semantic-only fallback applied).
    pub fit_failure: Option<FitFailure>,
    /// Keypoints labelled dynamic by the rule, before the survivor fallback.
    pub dynamic_before_fallback: usize,
    /// True when the survivor fallback kept every keypoint.
    pub kept_all_too_few_survivors: bool,
    /// Final static labels.
    pub static_count: usize,
    /// Final dynamic labels.
    pub dynamic_count: usize,
    /// Final unknown labels.
    pub unknown_count: usize,
}

/// Result of [`classify_dynamic_features`].
#[derive(Debug, Clone, PartialEq)]
pub struct Classification {
    /// One label per current keypoint, in input order (after fallbacks).
    pub labels: Vec<FeatureLabel>,
    /// The epipolar distance of each keypoint when `F` and a valid pair exist.
    pub distances: Vec<Option<f64>>,
    /// The fitted fundamental matrix (`p_prevᵀ F p_cur = 0`), when one was used.
    pub fundamental: Option<Matrix3<f64>>,
    /// Counters.
    pub stats: ClassifierStats,
}

impl Classification {
    /// True when keypoint `i` is rejected.
    pub fn is_rejected(&self, i: usize) -> bool {
        self.labels.get(i) == Some(&FeatureLabel::Dynamic)
    }
}

/// Largest weight of the regions containing `p`, or `None` outside all of them.
fn region_weight(regions: &[WeightedRegion], p: &Point2<f64>) -> Option<f64> {
    regions
        .iter()
        .filter(|r| r.bbox.contains(p))
        .map(|r| r.weight)
        .fold(None, |acc, w| Some(acc.map_or(w, |a: f64| a.max(w))))
}

/// Classifies the current keypoints as static / dynamic / unknown (see the module docs).
///
/// Never panics: invalid regions (non-finite boxes or weights <= 0) are ignored, non-finite
/// pairs count as failed flow, and an empty input gives an empty result.
pub fn classify_dynamic_features(
    pairs: &[FlowPair],
    current_regions: &[WeightedRegion],
    previous_dynamic_boxes: &[BoundingBox],
    settings: &ClassifierSettings,
) -> Classification {
    classify_dynamic_features_layered(
        pairs,
        current_regions,
        previous_dynamic_boxes,
        &[],
        settings,
    )
}

/// [`classify_dynamic_features`] with a per-keypoint [`PointLayer`] from a segmentation of the
/// dynamic objects (missing entries count as [`PointLayer::Box`]). Layers only change the
/// [`RejectionMode::Fused`] rule: a point [`PointLayer::OnObject`] is dynamic, a point
/// [`PointLayer::OffObject`] is tested with its own weight (`d · w < eps_std`, `w = 1` off
/// every other region); when `F` cannot be fitted, on-object points are dynamic and off-object
/// points follow the semantic rule of their own weight. The fit, its exclusion of the previous
/// dynamic boxes and the survivor fallback are unchanged.
pub fn classify_dynamic_features_layered(
    pairs: &[FlowPair],
    current_regions: &[WeightedRegion],
    previous_dynamic_boxes: &[BoundingBox],
    layers: &[PointLayer],
    settings: &ClassifierSettings,
) -> Classification {
    let n = pairs.len();
    let regions: Vec<WeightedRegion> = current_regions
        .iter()
        .copied()
        .filter(|r| r.bbox.is_finite() && r.weight.is_finite() && r.weight > 0.0)
        .collect();
    let previous_boxes: Vec<BoundingBox> = previous_dynamic_boxes
        .iter()
        .copied()
        .filter(BoundingBox::is_finite)
        .collect();
    let mut stats = ClassifierStats {
        keypoints: n,
        ..Default::default()
    };
    let valid: Vec<bool> = pairs
        .iter()
        .map(|p| {
            let finite = p.current.x.is_finite()
                && p.current.y.is_finite()
                && p.previous.x.is_finite()
                && p.previous.y.is_finite();
            if p.valid && !finite {
                stats.non_finite_pairs += 1;
            }
            p.valid && finite
        })
        .collect();
    stats.valid_pairs = valid.iter().filter(|&&v| v).count();
    let layer = |i: usize| {
        if settings.mode == RejectionMode::Fused {
            layers.get(i).copied().unwrap_or(PointLayer::Box)
        } else {
            PointLayer::Box
        }
    };
    let weights: Vec<Option<f64>> = pairs
        .iter()
        .enumerate()
        .map(|(i, p)| match layer(i) {
            PointLayer::OffObject { weight } => weight.filter(|w| w.is_finite() && *w > 0.0),
            PointLayer::Box | PointLayer::OnObject => {
                if p.current.x.is_finite() && p.current.y.is_finite() {
                    region_weight(&regions, &p.current)
                } else {
                    None
                }
            }
        })
        .collect();

    let mut distances = vec![None; n];
    let mut fundamental = None;
    let needs_fit = matches!(
        settings.mode,
        RejectionMode::Geometric | RejectionMode::Fused
    );
    if needs_fit {
        match fit(pairs, &valid, &previous_boxes, settings, &mut stats) {
            Ok(f) => {
                for (i, p) in pairs.iter().enumerate() {
                    if valid[i] {
                        distances[i] =
                            Some(epipolar_distance_in_previous(&f, &p.current, &p.previous));
                    }
                }
                fundamental = Some(f);
            }
            Err(failure) => stats.fit_failure = Some(failure),
        }
    }

    let semantic_label = |w: Option<f64>| {
        if w.is_some() {
            FeatureLabel::Dynamic
        } else {
            FeatureLabel::Static
        }
    };
    let mut labels: Vec<FeatureLabel> = (0..n)
        .map(|i| match settings.mode {
            RejectionMode::Off => FeatureLabel::Static,
            RejectionMode::Semantic => semantic_label(weights[i]),
            RejectionMode::Geometric => match (fundamental.is_some(), distances[i]) {
                (false, _) => FeatureLabel::Static,
                (true, None) => FeatureLabel::Unknown,
                (true, Some(d)) => {
                    if d < settings.eps_std {
                        FeatureLabel::Static
                    } else {
                        FeatureLabel::Dynamic
                    }
                }
            },
            RejectionMode::Fused if layer(i) == PointLayer::OnObject => FeatureLabel::Dynamic,
            RejectionMode::Fused => match (fundamental.is_some(), distances[i]) {
                (false, _) => semantic_label(weights[i]),
                (true, None) => {
                    if weights[i].is_some() {
                        FeatureLabel::Dynamic
                    } else {
                        FeatureLabel::Unknown
                    }
                }
                (true, Some(d)) => {
                    if d * weights[i].unwrap_or(1.0) < settings.eps_std {
                        FeatureLabel::Static
                    } else {
                        FeatureLabel::Dynamic
                    }
                }
            },
        })
        .collect();

    let dynamic = labels
        .iter()
        .filter(|&&l| l == FeatureLabel::Dynamic)
        .count();
    stats.dynamic_before_fallback = dynamic;
    let objects_present = match settings.mode {
        RejectionMode::Off => false,
        RejectionMode::Semantic | RejectionMode::Fused => !regions.is_empty(),
        // The geometric mode ignores boxes: its "dynamic objects" are what it rejects.
        RejectionMode::Geometric => dynamic > 0,
    };
    let survivors = n - dynamic;
    let required = settings.fallback_ratio * settings.feature_budget as f64;
    if objects_present && dynamic > 0 && (survivors as f64) < required {
        for label in labels.iter_mut() {
            if *label == FeatureLabel::Dynamic {
                *label = FeatureLabel::Static;
            }
        }
        stats.kept_all_too_few_survivors = true;
    }
    for l in &labels {
        match l {
            FeatureLabel::Static => stats.static_count += 1,
            FeatureLabel::Dynamic => stats.dynamic_count += 1,
            FeatureLabel::Unknown => stats.unknown_count += 1,
        }
    }
    Classification {
        labels,
        distances,
        fundamental,
        stats,
    }
}

fn fit(
    pairs: &[FlowPair],
    valid: &[bool],
    previous_boxes: &[BoundingBox],
    settings: &ClassifierSettings,
    stats: &mut ClassifierStats,
) -> Result<Matrix3<f64>, FitFailure> {
    let outside_previous_boxes =
        |p: &FlowPair| !previous_boxes.iter().any(|b| b.contains(&p.previous));
    let mut selected: Vec<usize> = (0..pairs.len())
        .filter(|&i| valid[i] && outside_previous_boxes(&pairs[i]))
        .collect();
    if selected.len() < settings.min_fit_pairs {
        selected = (0..pairs.len()).filter(|&i| valid[i]).collect();
        stats.fit_on_all_pairs = true;
    }
    stats.fit_pairs = selected.len();
    if selected.len() < EIGHT_POINT_SAMPLES {
        return Err(FitFailure::TooFewPairs(selected.len()));
    }
    let current: Vec<Point2<f64>> = selected.iter().map(|&i| pairs[i].current).collect();
    let previous: Vec<Point2<f64>> = selected.iter().map(|&i| pairs[i].previous).collect();
    let estimate = estimate_fundamental_ransac(&current, &previous, &settings.ransac)
        .map_err(FitFailure::Fundamental)?;
    stats.fit_inliers = estimate.num_inliers;
    if estimate.num_inliers < settings.min_fit_inliers.max(EIGHT_POINT_SAMPLES) {
        return Err(FitFailure::TooFewInliers(estimate.num_inliers));
    }
    Ok(estimate.matrix)
}
