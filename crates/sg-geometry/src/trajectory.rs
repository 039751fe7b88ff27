//! Timestamped trajectories and their evaluation against ground truth (APE / RPE as evo
//! computes them).
//!
//! A [`Trajectory`] is a list of [`StampedPose`]s: `world_from_camera` poses with their
//! timestamps in seconds. File IO (TUM format) lives in `sg-dataset`; this module is pure math.
//!
//! [`evaluate`] reproduces what the reference tool evo computes (`evo_ape tum GT EST -a`,
//! `evo_rpe tum GT EST --delta 1 --delta_unit f --all_pairs`):
//!
//! 1. **Association** ([`associate`], evo's `associate_trajectories`): the shorter trajectory
//!    (the estimate when both have the same length) is walked in order; each of its stamps is
//!    matched to the nearest stamp of the other trajectory (ties to the earlier one), kept when
//!    the difference is `<= max_difference` (default 0.01 s). A pose of the longer trajectory
//!    may in principle be matched twice, as in evo.
//! 2. **Alignment** ([`umeyama`], evo's `umeyama_alignment`, Umeyama 1991): the rotation `R`,
//!    translation `t` and (Sim(3) only) scale `c` minimising
//!    `sum_i |p_ref_i - (c R p_est_i + t)|^2`; the estimate's poses become
//!    `(R R_i, c R t_i + t)`.
//! 3. **APE** on the translation part: `e_i = |p_est_i' - p_ref_i|`.
//! 4. **RPE** for index pairs `(i, j)` ([`RpeDelta`]): with `Q` the reference and `P` the aligned
//!    estimate, `E = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j)`; translation error `|t_E|` (metres),
//!    rotation error the angle of `R_E` (degrees).
//! 5. **Statistics** ([`ErrorStatistics`]) as numpy computes them: rmse, mean, median (mean of
//!    the two middle values for an even count), population std, min, max, sse.
//!
//! ```
//! use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
//! use sg_geometry::trajectory::{evaluate, EvaluationOptions, StampedPose, Trajectory};
//!
//! // A ground-truth spiral, and an estimate that is the same path seen from another world
//! // frame, 3 ms late, with one 2 cm error.
//! let world_from_estimate_world = Isometry3::new(Vector3::new(1.0, 2.0, 0.0), Vector3::z() * 0.5);
//! let mut groundtruth = Trajectory::default();
//! let mut estimate = Trajectory::default();
//! for i in 0..100 {
//!     let t = i as f64 / 30.0;
//!     let pose = Isometry3::from_parts(
//!         Translation3::new(t.cos(), t.sin(), 0.1 * t),
//!         UnitQuaternion::from_euler_angles(0.0, 0.0, t),
//!     );
//!     groundtruth.push(t, pose);
//!     let mut seen = world_from_estimate_world.inverse() * pose;
//!     if i == 50 {
//!         seen.translation.vector.x += 0.02;
//!     }
//!     estimate.push(t + 0.003, seen);
//! }
//! let result = evaluate(&groundtruth, &estimate, &EvaluationOptions::default())?;
//! assert_eq!(result.pairs.len(), 100);
//! assert!((result.ape_translation.max - 0.02).abs() < 1e-3);
//! assert!(result.ape_translation.median < 1e-3);
//! # Ok::<(), sg_geometry::GeometryError>(())
//! ```

use std::str::FromStr;

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{GeometryError, Result};

/// One pose with its timestamp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StampedPose {
    /// Time in seconds (e.g. a TUM timestamp, seconds since the epoch).
    pub timestamp: f64,
    /// The pose, `world_from_camera` by the project's convention.
    pub pose: Isometry3<f64>,
}

impl StampedPose {
    /// Pairs a timestamp with a pose.
    pub fn new(timestamp: f64, pose: Isometry3<f64>) -> Self {
        Self { timestamp, pose }
    }
}

/// A timestamped pose sequence, in file order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trajectory {
    /// The poses, in the order they were given (normally increasing time).
    pub poses: Vec<StampedPose>,
}

impl Trajectory {
    /// A trajectory from stamped poses.
    pub fn new(poses: Vec<StampedPose>) -> Self {
        Self { poses }
    }

    /// Number of poses.
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    /// True when there are no poses.
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// The timestamps, in order.
    pub fn timestamps(&self) -> Vec<f64> {
        self.poses.iter().map(|p| p.timestamp).collect()
    }

    /// Appends a pose.
    pub fn push(&mut self, timestamp: f64, pose: Isometry3<f64>) {
        self.poses.push(StampedPose { timestamp, pose });
    }

    /// The pose nearest in time to `timestamp`, if one lies within `max_difference` seconds.
    /// Ties go to the earlier pose. Linear in the length when the trajectory is unsorted,
    /// logarithmic when it is sorted by time.
    pub fn nearest(&self, timestamp: f64, max_difference: f64) -> Option<&StampedPose> {
        let sorted = self
            .poses
            .windows(2)
            .all(|w| w[0].timestamp <= w[1].timestamp);
        let best = if sorted {
            let split = self.poses.partition_point(|p| p.timestamp < timestamp);
            [split.checked_sub(1), Some(split)]
                .into_iter()
                .flatten()
                .filter_map(|i| self.poses.get(i))
                .min_by(|a, b| {
                    (a.timestamp - timestamp)
                        .abs()
                        .total_cmp(&(b.timestamp - timestamp).abs())
                })
        } else {
            self.poses.iter().min_by(|a, b| {
                (a.timestamp - timestamp)
                    .abs()
                    .total_cmp(&(b.timestamp - timestamp).abs())
            })
        };
        best.filter(|p| (p.timestamp - timestamp).abs() <= max_difference)
    }
}

impl FromIterator<StampedPose> for Trajectory {
    fn from_iter<I: IntoIterator<Item = StampedPose>>(iter: I) -> Self {
        Self {
            poses: iter.into_iter().collect(),
        }
    }
}

/// How the estimate is aligned to the reference before computing errors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Alignment {
    /// Rigid Umeyama alignment (rotation + translation), evo's `-a`.
    #[default]
    Se3,
    /// Similarity Umeyama alignment (rotation + translation + scale), evo's `-as`.
    Sim3,
    /// No alignment.
    None,
}

impl FromStr for Alignment {
    type Err = GeometryError;

    fn from_str(text: &str) -> Result<Self> {
        match text.to_ascii_lowercase().as_str() {
            "se3" => Ok(Self::Se3),
            "sim3" => Ok(Self::Sim3),
            "none" => Ok(Self::None),
            other => Err(GeometryError::InvalidParameter {
                name: "alignment",
                reason: format!("`{other}` is not one of se3, sim3, none"),
            }),
        }
    }
}

impl std::fmt::Display for Alignment {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Se3 => "se3",
            Self::Sim3 => "sim3",
            Self::None => "none",
        })
    }
}

/// A similarity transform `p -> scale * rotation * p + translation` (rigid when scale is 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Similarity {
    /// The rotation.
    pub rotation: UnitQuaternion<f64>,
    /// The translation.
    pub translation: Vector3<f64>,
    /// The scale (1 for a rigid transform).
    pub scale: f64,
}

impl Similarity {
    /// The identity transform.
    pub fn identity() -> Self {
        Self {
            rotation: UnitQuaternion::identity(),
            translation: Vector3::zeros(),
            scale: 1.0,
        }
    }

    /// Applies the transform to a point: `scale * R * p + t`.
    pub fn transform_point(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * (p * self.scale) + self.translation
    }

    /// Applies the transform to a pose as evo does: position scaled and transformed,
    /// orientation rotated, `(R_a R, s R_a t + t_a)`.
    pub fn transform_pose(&self, pose: &Isometry3<f64>) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::from(self.transform_point(&pose.translation.vector)),
            self.rotation * pose.rotation,
        )
    }
}

/// Umeyama's least-squares similarity taking `source` points onto `target` points:
/// minimises `sum_i |target_i - (c R source_i + t)|^2` over rotations `R`, translations `t`
/// and, when `with_scale`, scales `c` (else `c = 1`).
///
/// With means `mu_s, mu_t`, source variance `sigma^2 = 1/n sum |s_i - mu_s|^2` and covariance
/// `C = 1/n sum (t_i - mu_t)(s_i - mu_s)^T = U D V^T`: `S = diag(1, 1, det(U) det(V) < 0 ? -1 : 1)`,
/// `R = U S V^T`, `c = tr(D S) / sigma^2`, `t = mu_t - c R mu_s`.
///
/// # Errors
/// Length mismatch, fewer than 3 points, non-finite coordinates, or a covariance of rank < 2
/// (collinear points; evo refuses these too).
pub fn umeyama(
    source: &[Vector3<f64>],
    target: &[Vector3<f64>],
    with_scale: bool,
) -> Result<Similarity> {
    if source.len() != target.len() {
        return Err(GeometryError::LengthMismatch {
            left: source.len(),
            right: target.len(),
        });
    }
    let n = source.len();
    if n < 3 {
        return Err(GeometryError::NotEnoughPoints { got: n, needed: 3 });
    }
    for (what, points) in [("source", source), ("target", target)] {
        if let Some(index) = points.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
            return Err(GeometryError::NonFinite { what, index });
        }
    }
    let inv_n = 1.0 / n as f64;
    let mean_source = source.iter().sum::<Vector3<f64>>() * inv_n;
    let mean_target = target.iter().sum::<Vector3<f64>>() * inv_n;
    let mut variance = 0.0;
    let mut covariance = Matrix3::zeros();
    for (s, t) in source.iter().zip(target) {
        let ds = s - mean_source;
        let dt = t - mean_target;
        variance += ds.norm_squared();
        covariance += dt * ds.transpose();
    }
    let variance = variance * inv_n;
    let covariance = covariance * inv_n;
    if !(variance.is_finite() && covariance.iter().all(|v| v.is_finite())) {
        let largest = source
            .iter()
            .chain(target)
            .flat_map(|p| p.iter().map(|v| v.abs()))
            .fold(0.0, f64::max);
        return Err(GeometryError::InvalidParameter {
            name: "coordinates",
            reason: format!(
                "a coordinate of {largest:e} makes the alignment's sums overflow (squares beyond \
                 the f64 range); are these positions in metres?"
            ),
        });
    }
    let svd = covariance.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(GeometryError::Degenerate(
            "SVD of the covariance failed".into(),
        ));
    };
    let d = svd.singular_values;
    if d.iter().filter(|&&value| value > f64::EPSILON).count() < 2 {
        return Err(GeometryError::Degenerate(
            "covariance has rank < 2 (collinear or coincident points), Umeyama alignment is not possible".into(),
        ));
    }
    // The reflection fix flips the direction of the smallest singular value.
    let smallest = (0..3).min_by(|&a, &b| d[a].total_cmp(&d[b])).unwrap_or(2);
    let mut s = Vector3::new(1.0, 1.0, 1.0);
    if u.determinant() * v_t.determinant() < 0.0 {
        s[smallest] = -1.0;
    }
    let rotation_matrix = u * Matrix3::from_diagonal(&s) * v_t;
    let scale = if with_scale {
        if variance <= 0.0 {
            return Err(GeometryError::Degenerate(
                "source points have zero variance".into(),
            ));
        }
        d.dot(&s) / variance
    } else {
        1.0
    };
    let rotation = UnitQuaternion::from_matrix(&rotation_matrix);
    let translation = mean_target - scale * (rotation_matrix * mean_source);
    Ok(Similarity {
        rotation,
        translation,
        scale,
    })
}

/// Index of the stamp in `stamps` nearest to `t` (first index on ties, as `numpy.argmin` of
/// `|stamps - t|`), with its difference. `sorted` says `stamps` is non-decreasing.
fn nearest_index(stamps: &[f64], sorted: bool, t: f64) -> Option<(usize, f64)> {
    let diff = |j: usize| (stamps[j] - t).abs();
    let first_min = |candidates: &mut dyn Iterator<Item = usize>| {
        let mut best: Option<(usize, f64)> = None;
        for j in candidates {
            let d = diff(j);
            if best.is_none_or(|(_, b)| d < b) {
                best = Some((j, d));
            }
        }
        best
    };
    if !sorted {
        return first_min(&mut (0..stamps.len()));
    }
    let split = stamps.partition_point(|&s| s < t);
    let (mut best, d) = first_min(
        &mut [split.checked_sub(1), Some(split)]
            .into_iter()
            .flatten()
            .filter(|&j| j < stamps.len()),
    )?;
    // Earlier stamps with the same floating-point difference (duplicates, or rounding) win.
    while best > 0 && diff(best - 1) == d {
        best -= 1;
    }
    Some((best, d))
}

/// evo's match of one stamp `t` against non-decreasing `stamps` (its binary-search path):
/// skip `t` outside `[stamps[0] - max, stamps[last] + max]`; `k` = first index with
/// `stamps[k] > t` (clamped to the last); `ub = stamps[k] - t`, `lb = t - stamps[k - 1]`
/// (infinite for `k = 0`); take `k` if `ub <= max && ub < lb`, else `k - 1` if
/// `lb <= max && lb <= ub`.
fn evo_match_sorted(stamps: &[f64], t: f64, max_difference: f64) -> Option<usize> {
    let (&first, &last) = (stamps.first()?, stamps.last()?);
    if t < first - max_difference || t > last + max_difference {
        return None;
    }
    let k = stamps.partition_point(|&s| s <= t).min(stamps.len() - 1);
    let upper = stamps[k] - t;
    let lower = if k > 0 {
        t - stamps[k - 1]
    } else {
        f64::INFINITY
    };
    if upper <= max_difference && upper < lower {
        Some(k)
    } else if lower <= max_difference && lower <= upper {
        Some(k - 1)
    } else {
        None
    }
}

/// Associates an estimate with a reference by timestamp exactly as evo's
/// `associate_trajectories(reference, estimate, max_diff=max_difference)` does (evo 1.38,
/// `evo_ape` / `evo_rpe`): the shorter trajectory (the estimate when both have the same
/// length) is walked in order and each stamp is matched in the other one, by evo's binary
/// search when those stamps are sorted ([`evo_match_sorted`] rule: nearest stamp, ties to the
/// earlier one, kept within `max_difference` inclusive) and otherwise by `numpy.argmin` of
/// `|stamps - t|` (first index on ties), kept when `<= max_difference`.
/// Returns `(reference_index, estimate_index)` pairs in the order of the shorter trajectory.
pub fn associate(
    reference: &Trajectory,
    estimate: &Trajectory,
    max_difference: f64,
) -> Vec<(usize, usize)> {
    let reference_stamps = reference.timestamps();
    let estimate_stamps = estimate.timestamps();
    let estimate_longer = estimate_stamps.len() > reference_stamps.len();
    let (short, long) = if estimate_longer {
        (&reference_stamps, &estimate_stamps)
    } else {
        (&estimate_stamps, &reference_stamps)
    };
    let long_sorted = long.windows(2).all(|w| w[0] <= w[1]);
    let mut pairs = Vec::with_capacity(short.len());
    for (i, &t) in short.iter().enumerate() {
        let matched = if long_sorted {
            evo_match_sorted(long, t, max_difference)
        } else {
            nearest_index(long, false, t)
                .filter(|&(_, d)| d <= max_difference)
                .map(|(j, _)| j)
        };
        if let Some(j) = matched {
            pairs.push(if estimate_longer { (i, j) } else { (j, i) });
        }
    }
    pairs
}

/// The step between the two poses of an RPE pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RpeDelta {
    /// `j = i + n` in the associated pose list (evo's `--delta n --delta_unit f`).
    Frames(usize),
    /// `j` = the associated pose whose timestamp is nearest to `t_i + seconds`, kept when
    /// `|t_j - t_i - seconds| <= 0.1 * seconds` (evo's relative delta tolerance) and `j > i`.
    /// evo has no seconds unit; this follows TUM's `evaluate_rpe.py` fixed-delta rule.
    Seconds(f64),
}

impl Default for RpeDelta {
    fn default() -> Self {
        Self::Frames(1)
    }
}

/// Relative tolerance on the time step of [`RpeDelta::Seconds`] pairs.
pub const RPE_SECONDS_RELATIVE_TOLERANCE: f64 = 0.1;

/// Index pairs `(i, j)` for RPE over `timestamps` (the associated poses).
/// `all_pairs`: every `i` starts a pair (evo's `--all_pairs`); otherwise pairs are chained,
/// `(0, d), (d, 2d), ...` (evo's default).
pub fn rpe_pairs(
    timestamps: &[f64],
    delta: RpeDelta,
    all_pairs: bool,
) -> Result<Vec<(usize, usize)>> {
    let n = timestamps.len();
    match delta {
        RpeDelta::Frames(0) => Err(GeometryError::InvalidParameter {
            name: "delta",
            reason: "must be at least 1 frame".into(),
        }),
        RpeDelta::Frames(step) => Ok(if all_pairs {
            (0..n)
                .filter(|i| i + step < n)
                .map(|i| (i, i + step))
                .collect()
        } else {
            let ids: Vec<usize> = (0..n).step_by(step).collect();
            ids.windows(2).map(|w| (w[0], w[1])).collect()
        }),
        RpeDelta::Seconds(seconds) if !(seconds > 0.0 && seconds.is_finite()) => {
            Err(GeometryError::InvalidParameter {
                name: "delta",
                reason: format!("{seconds} s is not a positive duration"),
            })
        }
        RpeDelta::Seconds(seconds) => {
            let sorted = timestamps.windows(2).all(|w| w[0] <= w[1]);
            let tolerance = RPE_SECONDS_RELATIVE_TOLERANCE * seconds;
            let partner = |i: usize| -> Option<usize> {
                let (j, _) = nearest_index(timestamps, sorted, timestamps[i] + seconds)?;
                (j > i && (timestamps[j] - timestamps[i] - seconds).abs() <= tolerance).then_some(j)
            };
            let mut pairs = Vec::new();
            if all_pairs {
                pairs.extend((0..n).filter_map(|i| partner(i).map(|j| (i, j))));
            } else {
                let mut i = 0;
                while i < n {
                    match partner(i) {
                        Some(j) => {
                            pairs.push((i, j));
                            i = j;
                        }
                        None => i += 1,
                    }
                }
            }
            Ok(pairs)
        }
    }
}

/// The seven statistics evo reports, computed as numpy does.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ErrorStatistics {
    /// `sqrt(mean(e^2))`.
    pub rmse: f64,
    /// Arithmetic mean.
    pub mean: f64,
    /// Middle value (mean of the two middle values for an even count).
    pub median: f64,
    /// Population standard deviation `sqrt(mean((e - mean)^2))`.
    pub std: f64,
    /// Smallest error.
    pub min: f64,
    /// Largest error.
    pub max: f64,
    /// Sum of squared errors.
    pub sse: f64,
}

impl ErrorStatistics {
    /// Statistics of `errors`.
    ///
    /// # Errors
    /// Empty input, or a non-finite error.
    pub fn from_errors(errors: &[f64]) -> Result<Self> {
        if errors.is_empty() {
            return Err(GeometryError::NotEnoughPoints { got: 0, needed: 1 });
        }
        if let Some(index) = errors.iter().position(|e| !e.is_finite()) {
            return Err(GeometryError::NonFinite {
                what: "errors",
                index,
            });
        }
        let n = errors.len() as f64;
        let sse: f64 = errors.iter().map(|e| e * e).sum();
        let mean = errors.iter().sum::<f64>() / n;
        let std = (errors.iter().map(|e| (e - mean) * (e - mean)).sum::<f64>() / n).sqrt();
        let mut sorted = errors.to_vec();
        sorted.sort_by(f64::total_cmp);
        let half = sorted.len() / 2;
        let median = if sorted.len() % 2 == 1 {
            sorted[half]
        } else {
            (sorted[half - 1] + sorted[half]) / 2.0
        };
        Ok(Self {
            rmse: (sse / n).sqrt(),
            mean,
            median,
            std,
            min: sorted[0],
            max: sorted[sorted.len() - 1],
            sse,
        })
    }

    /// `(name, value)` for the seven statistics, in evo's order.
    pub fn named(&self) -> [(&'static str, f64); 7] {
        [
            ("rmse", self.rmse),
            ("mean", self.mean),
            ("median", self.median),
            ("std", self.std),
            ("min", self.min),
            ("max", self.max),
            ("sse", self.sse),
        ]
    }
}

/// Options of [`evaluate`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvaluationOptions {
    /// Alignment of the estimate to the reference (default SE(3)).
    pub alignment: Alignment,
    /// Maximum timestamp difference for association, seconds (default 0.01, evo's).
    pub max_difference: f64,
    /// RPE step (default 1 frame).
    pub rpe_delta: RpeDelta,
    /// RPE over all pairs (default) or chained pairs.
    pub rpe_all_pairs: bool,
}

impl Default for EvaluationOptions {
    fn default() -> Self {
        Self {
            alignment: Alignment::Se3,
            max_difference: 0.01,
            rpe_delta: RpeDelta::Frames(1),
            rpe_all_pairs: true,
        }
    }
}

/// Everything [`evaluate`] computes.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluation {
    /// `(reference_index, estimate_index)` of the associated poses.
    pub pairs: Vec<(usize, usize)>,
    /// Timestamps of the associated estimate poses.
    pub timestamps: Vec<f64>,
    /// The associated reference poses.
    pub reference: Vec<Isometry3<f64>>,
    /// The associated estimate poses after alignment.
    pub aligned_estimate: Vec<Isometry3<f64>>,
    /// The transform applied to the estimate (identity for [`Alignment::None`]).
    pub alignment: Similarity,
    /// Per-pair APE translation errors (metres).
    pub ape_errors: Vec<f64>,
    /// APE translation statistics (metres).
    pub ape_translation: ErrorStatistics,
    /// RPE index pairs into the associated lists.
    pub rpe_pairs: Vec<(usize, usize)>,
    /// Per-pair RPE translation errors (metres).
    pub rpe_translation_errors: Vec<f64>,
    /// Per-pair RPE rotation errors (degrees).
    pub rpe_rotation_errors_deg: Vec<f64>,
    /// RPE translation statistics (metres).
    pub rpe_translation: ErrorStatistics,
    /// RPE rotation-angle statistics (degrees).
    pub rpe_rotation_deg: ErrorStatistics,
}

/// The headline numbers of an [`Evaluation`]: what `sg-slam eval --json` writes,
/// `{"pairs": N, "ape_translation": {...}, "rpe_translation": {...}, "rpe_rotation_deg": {...}}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EvaluationSummary {
    /// Associated pose pairs.
    pub pairs: usize,
    /// APE translation statistics (metres).
    pub ape_translation: ErrorStatistics,
    /// RPE translation statistics (metres).
    pub rpe_translation: ErrorStatistics,
    /// RPE rotation-angle statistics (degrees).
    pub rpe_rotation_deg: ErrorStatistics,
}

impl Evaluation {
    /// The headline numbers.
    pub fn summary(&self) -> EvaluationSummary {
        EvaluationSummary {
            pairs: self.pairs.len(),
            ape_translation: self.ape_translation,
            rpe_translation: self.rpe_translation,
            rpe_rotation_deg: self.rpe_rotation_deg,
        }
    }

    /// A readable table of the three metrics and their seven statistics, e.g.
    ///
    /// ```text
    /// pairs: 757   alignment: se3 (scale 1)   RPE pairs: 756
    /// metric                 rmse       mean     median        std        min        max        sse
    /// APE trans (m)      0.016314   0.013869 ...
    /// ```
    pub fn table(&self) -> String {
        let mut out = format!(
            "pairs: {}   alignment scale: {:.6}   RPE pairs: {}\n{:<18}",
            self.pairs.len(),
            self.alignment.scale,
            self.rpe_pairs.len(),
            "metric"
        );
        for (name, _) in self.ape_translation.named() {
            out.push_str(&format!(" {name:>11}"));
        }
        out.push('\n');
        for (label, statistics) in [
            ("APE trans (m)", &self.ape_translation),
            ("RPE trans (m)", &self.rpe_translation),
            ("RPE rot (deg)", &self.rpe_rotation_deg),
        ] {
            out.push_str(&format!("{label:<18}"));
            for (_, value) in statistics.named() {
                out.push_str(&format!(" {value:>11.6}"));
            }
            out.push('\n');
        }
        out
    }
}

/// Rotation angle of a unit quaternion in radians, in `[0, pi]`, accurate for small angles.
fn quaternion_angle(q: &UnitQuaternion<f64>) -> f64 {
    2.0 * q.imag().norm().atan2(q.scalar().abs())
}

/// Associates, aligns, and computes APE (translation) and RPE (translation, rotation angle)
/// of `estimate` against `reference` as evo does (see the module docs).
///
/// # Errors
/// No associated pairs, too few for alignment (3) or RPE (no pair at the delta), degenerate
/// alignment, invalid options, non-finite poses.
pub fn evaluate(
    reference: &Trajectory,
    estimate: &Trajectory,
    options: &EvaluationOptions,
) -> Result<Evaluation> {
    if !(options.max_difference >= 0.0 && options.max_difference.is_finite()) {
        return Err(GeometryError::InvalidParameter {
            name: "max_difference",
            reason: format!("{} is not a finite duration >= 0", options.max_difference),
        });
    }
    let pairs = associate(reference, estimate, options.max_difference);
    if pairs.is_empty() {
        return Err(GeometryError::InvalidParameter {
            name: "trajectories",
            reason: format!(
                "no pose of the estimate ({} poses) has a reference pose within {} s",
                estimate.len(),
                options.max_difference
            ),
        });
    }
    let reference_poses: Vec<Isometry3<f64>> = pairs
        .iter()
        .map(|&(r, _)| reference.poses[r].pose)
        .collect();
    let estimate_poses: Vec<Isometry3<f64>> =
        pairs.iter().map(|&(_, e)| estimate.poses[e].pose).collect();
    let timestamps: Vec<f64> = pairs
        .iter()
        .map(|&(_, e)| estimate.poses[e].timestamp)
        .collect();
    let alignment = match options.alignment {
        Alignment::None => Similarity::identity(),
        Alignment::Se3 | Alignment::Sim3 => {
            let source: Vec<Vector3<f64>> = estimate_poses
                .iter()
                .map(|p| p.translation.vector)
                .collect();
            let target: Vec<Vector3<f64>> = reference_poses
                .iter()
                .map(|p| p.translation.vector)
                .collect();
            umeyama(&source, &target, options.alignment == Alignment::Sim3)?
        }
    };
    let aligned_estimate: Vec<Isometry3<f64>> = estimate_poses
        .iter()
        .map(|p| alignment.transform_pose(p))
        .collect();
    let ape_errors: Vec<f64> = aligned_estimate
        .iter()
        .zip(&reference_poses)
        .map(|(e, r)| (e.translation.vector - r.translation.vector).norm())
        .collect();
    let ape_translation = ErrorStatistics::from_errors(&ape_errors)?;
    let rpe_pairs = rpe_pairs(&timestamps, options.rpe_delta, options.rpe_all_pairs)?;
    if rpe_pairs.is_empty() {
        return Err(GeometryError::InvalidParameter {
            name: "delta",
            reason: format!(
                "no RPE pair at a step of {:?} among the {} associated poses (APE has {} pairs); \
                 use a smaller --delta",
                options.rpe_delta,
                pairs.len(),
                pairs.len()
            ),
        });
    }
    let mut rpe_translation_errors = Vec::with_capacity(rpe_pairs.len());
    let mut rpe_rotation_errors_deg = Vec::with_capacity(rpe_pairs.len());
    for &(i, j) in &rpe_pairs {
        let reference_motion = reference_poses[i].inverse() * reference_poses[j];
        let estimate_motion = aligned_estimate[i].inverse() * aligned_estimate[j];
        let error = reference_motion.inverse() * estimate_motion;
        rpe_translation_errors.push(error.translation.vector.norm());
        rpe_rotation_errors_deg.push(quaternion_angle(&error.rotation).to_degrees());
    }
    let rpe_translation = ErrorStatistics::from_errors(&rpe_translation_errors)?;
    let rpe_rotation_deg = ErrorStatistics::from_errors(&rpe_rotation_errors_deg)?;
    Ok(Evaluation {
        pairs,
        timestamps,
        reference: reference_poses,
        aligned_estimate,
        alignment,
        ape_errors,
        ape_translation,
        rpe_pairs,
        rpe_translation_errors,
        rpe_rotation_errors_deg,
        rpe_translation,
        rpe_rotation_deg,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn spiral(n: usize) -> Trajectory {
        (0..n)
            .map(|i| {
                let t = i as f64 * 0.1;
                StampedPose::new(
                    100.0 + t,
                    Isometry3::from_parts(
                        Translation3::new(t.cos(), t.sin(), 0.3 * t + 0.1 * (3.0 * t).sin()),
                        UnitQuaternion::from_scaled_axis(Vector3::new(0.1 * t, -0.05 * t, 0.2)),
                    ),
                )
            })
            .collect()
    }

    #[test]
    fn statistics_match_hand_computation() {
        let s = ErrorStatistics::from_errors(&[1.0, 2.0, 4.0, 3.0]).unwrap();
        assert_eq!(s.mean, 2.5);
        assert_eq!(s.median, 2.5);
        assert_eq!(s.sse, 30.0);
        assert_eq!(s.rmse, 7.5f64.sqrt());
        assert_eq!(s.std, 1.25f64.sqrt());
        assert_eq!((s.min, s.max), (1.0, 4.0));
        assert_eq!(
            ErrorStatistics::from_errors(&[3.0, 1.0, 2.0])
                .unwrap()
                .median,
            2.0
        );
        assert!(ErrorStatistics::from_errors(&[]).is_err());
    }

    #[test]
    fn umeyama_recovers_a_known_similarity() {
        let truth = Similarity {
            rotation: UnitQuaternion::from_scaled_axis(Vector3::new(0.3, -1.2, 2.0)),
            translation: Vector3::new(1.0, -2.0, 0.5),
            scale: 1.7,
        };
        let source: Vec<Vector3<f64>> = spiral(50)
            .poses
            .iter()
            .map(|p| p.pose.translation.vector)
            .collect();
        let target: Vec<Vector3<f64>> = source.iter().map(|p| truth.transform_point(p)).collect();
        let found = umeyama(&source, &target, true).unwrap();
        assert_relative_eq!(found.scale, truth.scale, epsilon = 1e-12);
        assert_relative_eq!(found.translation, truth.translation, epsilon = 1e-12);
        assert!(found.rotation.angle_to(&truth.rotation) < 1e-12);
        // Rigid alignment of rigidly moved points is exact too.
        let rigid = Similarity {
            scale: 1.0,
            ..truth
        };
        let target: Vec<Vector3<f64>> = source.iter().map(|p| rigid.transform_point(p)).collect();
        let found = umeyama(&source, &target, false).unwrap();
        assert_eq!(found.scale, 1.0);
        assert!(found.rotation.angle_to(&rigid.rotation) < 1e-12);
        // Collinear points are refused.
        let line: Vec<Vector3<f64>> = (0..5).map(|i| Vector3::new(i as f64, 0.0, 0.0)).collect();
        assert!(matches!(
            umeyama(&line, &line, false),
            Err(GeometryError::Degenerate(_))
        ));
    }

    #[test]
    fn evaluation_of_a_moved_copy_is_zero_after_alignment() {
        let reference = spiral(60);
        let moved = Similarity {
            rotation: UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.0, 1.0)),
            translation: Vector3::new(3.0, 0.0, -1.0),
            scale: 1.0,
        };
        let estimate: Trajectory = reference
            .poses
            .iter()
            .map(|p| StampedPose::new(p.timestamp + 0.004, moved.transform_pose(&p.pose)))
            .collect();
        let result = evaluate(&reference, &estimate, &EvaluationOptions::default()).unwrap();
        assert_eq!(result.pairs.len(), 60);
        assert!(result.ape_translation.max < 1e-12);
        assert!(result.rpe_translation.max < 1e-12 && result.rpe_rotation_deg.max < 1e-9);
        let unaligned = evaluate(
            &reference,
            &estimate,
            &EvaluationOptions {
                alignment: Alignment::None,
                ..Default::default()
            },
        )
        .unwrap();
        assert!(unaligned.ape_translation.min > 0.5);
        assert!(
            unaligned.rpe_translation.max < 1e-12,
            "RPE is invariant to a rigid motion"
        );
    }

    #[test]
    fn association_follows_evo() {
        let stamps = |ts: &[f64]| -> Trajectory {
            ts.iter()
                .map(|&t| StampedPose::new(t, Isometry3::identity()))
                .collect()
        };
        // The shorter one (here the estimate) drives; nearest within max_difference inclusive;
        // exact ties (binary fractions) go to the first index, as numpy.argmin.
        let reference = stamps(&[1.0, 1.25, 1.5, 1.75, 3.0]);
        let estimate = stamps(&[1.125, 1.5, 2.0, 2.75]);
        assert_eq!(
            associate(&reference, &estimate, 0.25),
            vec![(0, 0), (2, 1), (3, 2), (4, 3)]
        );
        assert_eq!(
            associate(&reference, &estimate, 0.125),
            vec![(0, 0), (2, 1)]
        );
        // A longer estimate: the reference drives, pairs stay (reference, estimate).
        let pairs = associate(
            &stamps(&[1.0, 2.0]),
            &stamps(&[0.995, 1.5, 1.999, 3.0]),
            0.01,
        );
        assert_eq!(pairs, vec![(0, 0), (1, 2)]);
        // Exact duplicates, as evo 1.38 resolves them (checked with evo's
        // matching_time_indices): sorted stamps go through its binary search, which lands on
        // the second of three; unsorted ones through numpy.argmin, which takes the first.
        assert_eq!(
            associate(&stamps(&[1.0, 1.0, 1.0]), &stamps(&[1.0]), 0.0),
            vec![(1, 0)]
        );
        assert_eq!(
            associate(&stamps(&[1.0, 2.0, 1.0]), &stamps(&[1.0]), 0.0),
            vec![(0, 0)]
        );
    }

    #[test]
    fn rpe_pairs_in_frames_and_seconds() {
        let t: Vec<f64> = (0..10).map(|i| i as f64 * 0.1).collect();
        assert_eq!(rpe_pairs(&t, RpeDelta::Frames(3), true).unwrap().len(), 7);
        assert_eq!(
            rpe_pairs(&t, RpeDelta::Frames(3), false).unwrap(),
            vec![(0, 3), (3, 6), (6, 9)]
        );
        let seconds = rpe_pairs(&t, RpeDelta::Seconds(0.2), true).unwrap();
        assert_eq!(seconds, (0..8).map(|i| (i, i + 2)).collect::<Vec<_>>());
        assert!(rpe_pairs(&t, RpeDelta::Frames(0), true).is_err());
        assert!(rpe_pairs(&t, RpeDelta::Seconds(-1.0), true).is_err());
    }
}
