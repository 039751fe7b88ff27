//! Fundamental-matrix estimation: normalised 8-point, 7-point minimal solver, seeded RANSAC.
//!
//! # Convention
//!
//! Correspondences are `(current, previous)` pixel pairs and `F` satisfies
//!
//! ```text
//! p_prevᵀ F p_cur = 0,   p = [u v 1]ᵀ
//! ```
//!
//! so the epipolar line of a current point in the previous image is `l = F p_cur`, and the
//! epipolar line of a previous point in the current image is `l' = Fᵀ p_prev`. This is OpenCV's
//! `findFundamentalMat(points1 = current, points2 = previous)`. For a camera that moves by
//! `prev_from_cur = (R, t)` with intrinsics `K`, `F ∝ K⁻ᵀ [t]× R K⁻¹`.
//!
//! All matrices returned here are scaled to unit Frobenius norm.

use nalgebra::{Matrix3, Point2, SMatrix, SymmetricEigen, Vector3};
use rand::Rng;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{GeometryError, Result};

/// Minimum number of pairs for the minimal solver.
pub const SEVEN_POINT_SAMPLES: usize = 7;
/// Minimum number of pairs for the linear (8-point) solver.
pub const EIGHT_POINT_SAMPLES: usize = 8;

/// Distance (pixels) from a previous point to the epipolar line of its current point,
/// `d = |l · p_prev| / sqrt(l0² + l1²)` with `l = F p_cur` (SG-SLAM.md §2). Returns
/// `f64::INFINITY` when the line is degenerate (`l0 = l1 = 0`) and the point is off it.
pub fn epipolar_distance_in_previous(
    fundamental: &Matrix3<f64>,
    current: &Point2<f64>,
    previous: &Point2<f64>,
) -> f64 {
    let line = fundamental * Vector3::new(current.x, current.y, 1.0);
    point_line_distance(&line, previous)
}

/// Distance (pixels) from a current point to the epipolar line `l' = Fᵀ p_prev` of its previous
/// point (the other direction of [`epipolar_distance_in_previous`]).
pub fn epipolar_distance_in_current(
    fundamental: &Matrix3<f64>,
    current: &Point2<f64>,
    previous: &Point2<f64>,
) -> f64 {
    let line = fundamental.transpose() * Vector3::new(previous.x, previous.y, 1.0);
    point_line_distance(&line, current)
}

fn point_line_distance(line: &Vector3<f64>, point: &Point2<f64>) -> f64 {
    let numerator = (line.x * point.x + line.y * point.y + line.z).abs();
    let norm = (line.x * line.x + line.y * line.y).sqrt();
    if norm > 0.0 {
        numerator / norm
    } else if numerator == 0.0 {
        0.0
    } else {
        f64::INFINITY
    }
}

/// The larger of the two squared point-to-epipolar-line distances of a pair (the inlier error
/// OpenCV's RANSAC uses); `f64::INFINITY` for a degenerate line.
pub fn symmetric_max_squared_distance(
    fundamental: &Matrix3<f64>,
    current: &Point2<f64>,
    previous: &Point2<f64>,
) -> f64 {
    let f = fundamental;
    let (xc, yc, xp, yp) = (current.x, current.y, previous.x, previous.y);
    // l = F p_cur (line in the previous image)
    let l0 = f[(0, 0)] * xc + f[(0, 1)] * yc + f[(0, 2)];
    let l1 = f[(1, 0)] * xc + f[(1, 1)] * yc + f[(1, 2)];
    let l2 = f[(2, 0)] * xc + f[(2, 1)] * yc + f[(2, 2)];
    // l' = Fᵀ p_prev (line in the current image)
    let m0 = f[(0, 0)] * xp + f[(1, 0)] * yp + f[(2, 0)];
    let m1 = f[(0, 1)] * xp + f[(1, 1)] * yp + f[(2, 1)];
    let numerator = l0 * xp + l1 * yp + l2;
    let n2 = numerator * numerator;
    let a = l0 * l0 + l1 * l1;
    let b = m0 * m0 + m1 * m1;
    let min_norm = a.min(b);
    if min_norm > 0.0 {
        n2 / min_norm
    } else if n2 == 0.0 {
        0.0
    } else {
        f64::INFINITY
    }
}

/// Hartley normalisation: translate the centroid to the origin and scale so the mean distance
/// from it is √2. Returns the 3x3 transform, or an error when all points coincide.
fn normalising_transform(points: &[Point2<f64>]) -> Result<Matrix3<f64>> {
    let n = points.len() as f64;
    let (mut mx, mut my) = (0.0, 0.0);
    for p in points {
        mx += p.x;
        my += p.y;
    }
    mx /= n;
    my /= n;
    let mut mean_distance = 0.0;
    for p in points {
        mean_distance += ((p.x - mx).powi(2) + (p.y - my).powi(2)).sqrt();
    }
    mean_distance /= n;
    if !(mean_distance > 1e-12 && mean_distance.is_finite()) {
        return Err(GeometryError::Degenerate("all points coincide".into()));
    }
    let s = std::f64::consts::SQRT_2 / mean_distance;
    Ok(Matrix3::new(
        s,
        0.0,
        -s * mx,
        0.0,
        s,
        -s * my,
        0.0,
        0.0,
        1.0,
    ))
}

fn check_inputs(current: &[Point2<f64>], previous: &[Point2<f64>], needed: usize) -> Result<()> {
    if current.len() != previous.len() {
        return Err(GeometryError::LengthMismatch {
            left: current.len(),
            right: previous.len(),
        });
    }
    if current.len() < needed {
        return Err(GeometryError::NotEnoughPoints {
            got: current.len(),
            needed,
        });
    }
    for (what, points) in [("current", current), ("previous", previous)] {
        if let Some(index) = points
            .iter()
            .position(|p| !(p.x.is_finite() && p.y.is_finite()))
        {
            return Err(GeometryError::NonFinite { what, index });
        }
    }
    Ok(())
}

fn apply(transform: &Matrix3<f64>, p: &Point2<f64>) -> Point2<f64> {
    Point2::new(
        transform[(0, 0)] * p.x + transform[(0, 2)],
        transform[(1, 1)] * p.y + transform[(1, 2)],
    )
}

/// One row of the linear system `p_prevᵀ F p_cur = 0` in the unknowns `vec(F)` (row-major).
#[inline]
fn epipolar_row(c: &Point2<f64>, p: &Point2<f64>) -> [f64; 9] {
    [
        p.x * c.x,
        p.x * c.y,
        p.x,
        p.y * c.x,
        p.y * c.y,
        p.y,
        c.x,
        c.y,
        1.0,
    ]
}

fn unit_frobenius(mut f: Matrix3<f64>) -> Matrix3<f64> {
    let norm = f.norm();
    if norm > 0.0 {
        f /= norm;
    }
    // Fix the sign so equal matrices compare equal: largest-magnitude entry positive.
    let (mut best, mut value) = (0.0, 0.0);
    for v in f.iter() {
        if v.abs() > best {
            best = v.abs();
            value = *v;
        }
    }
    if value < 0.0 {
        f = -f;
    }
    f
}

/// Normalised 8-point algorithm (Hartley 1997) on `n >= 8` pairs: least-squares `F` with the
/// rank-2 constraint enforced, in pixel coordinates. Fails on fewer than 8 pairs, non-finite
/// input or a degenerate configuration (e.g. all points collinear or coincident).
pub fn fundamental_eight_point(
    current: &[Point2<f64>],
    previous: &[Point2<f64>],
) -> Result<Matrix3<f64>> {
    check_inputs(current, previous, EIGHT_POINT_SAMPLES)?;
    let t_cur = normalising_transform(current)?;
    let t_prev = normalising_transform(previous)?;
    let mut ata = SMatrix::<f64, 9, 9>::zeros();
    for (c, p) in current.iter().zip(previous) {
        let row = epipolar_row(&apply(&t_cur, c), &apply(&t_prev, p));
        for i in 0..9 {
            for j in i..9 {
                ata[(i, j)] += row[i] * row[j];
            }
        }
    }
    for i in 0..9 {
        for j in 0..i {
            ata[(i, j)] = ata[(j, i)];
        }
    }
    let eigen = SymmetricEigen::new(ata);
    let mut order: Vec<usize> = (0..9).collect();
    order.sort_by(|&a, &b| eigen.eigenvalues[a].total_cmp(&eigen.eigenvalues[b]));
    let largest = eigen.eigenvalues[order[8]].abs();
    let second = eigen.eigenvalues[order[1]].abs();
    if largest.is_nan() || largest <= 0.0 || second <= 1e-12 * largest {
        return Err(GeometryError::Degenerate(
            "the correspondences do not determine F (collinear or repeated points)".into(),
        ));
    }
    let v = eigen.eigenvectors.column(order[0]);
    let f_normalised = Matrix3::new(v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8]);
    let f_rank2 = enforce_rank_two(&f_normalised);
    Ok(unit_frobenius(t_prev.transpose() * f_rank2 * t_cur))
}

/// Sets the smallest singular value of `f` to zero.
pub fn enforce_rank_two(f: &Matrix3<f64>) -> Matrix3<f64> {
    let mut svd = f.svd(true, true);
    let (mut min_index, mut min_value) = (0, f64::INFINITY);
    for (i, s) in svd.singular_values.iter().enumerate() {
        if *s < min_value {
            min_value = *s;
            min_index = i;
        }
    }
    svd.singular_values[min_index] = 0.0;
    svd.recompose().unwrap_or(*f)
}

/// The 7-point minimal solver: the one to three fundamental matrices (pixel coordinates) that
/// satisfy seven correspondences exactly and have rank 2. An empty result means the sample is
/// degenerate.
pub fn fundamental_seven_point(
    current: &[Point2<f64>],
    previous: &[Point2<f64>],
) -> Result<Vec<Matrix3<f64>>> {
    check_inputs(current, previous, SEVEN_POINT_SAMPLES)?;
    if current.len() != SEVEN_POINT_SAMPLES {
        return Err(GeometryError::InvalidParameter {
            name: "current/previous",
            reason: format!(
                "the 7-point solver takes exactly 7 pairs, got {}",
                current.len()
            ),
        });
    }
    let t_cur = normalising_transform(current)?;
    let t_prev = normalising_transform(previous)?;
    let cur: [Point2<f64>; 7] = std::array::from_fn(|i| apply(&t_cur, &current[i]));
    let prev: [Point2<f64>; 7] = std::array::from_fn(|i| apply(&t_prev, &previous[i]));
    Ok(seven_point_normalised(&cur, &prev)
        .into_iter()
        .map(|f| unit_frobenius(t_prev.transpose() * f * t_cur))
        .collect())
}

/// 7-point solver on already-normalised coordinates (no allocation besides the result).
fn seven_point_normalised(cur: &[Point2<f64>; 7], prev: &[Point2<f64>; 7]) -> Vec<Matrix3<f64>> {
    let mut a = [[0.0f64; 9]; 7];
    for i in 0..7 {
        a[i] = epipolar_row(&cur[i], &prev[i]);
    }
    let Some([n1, n2]) = null_space_7x9(&mut a) else {
        return Vec::new();
    };
    let f1 = Matrix3::from_row_slice(&n1);
    let f2 = Matrix3::from_row_slice(&n2);
    // det(f2 + x (f1 - f2)) = c0 + c1 x + c2 x² + c3 x³, recovered from four samples.
    let d = f1 - f2;
    let p0 = f2.determinant();
    let p1 = (f2 + d).determinant();
    let m1 = (f2 - d).determinant();
    let p2 = (f2 + 2.0 * d).determinant();
    let c0 = p0;
    let c2 = 0.5 * (p1 + m1) - c0;
    let c1_plus_c3 = 0.5 * (p1 - m1);
    let c1_plus_4c3 = 0.5 * (p2 - c0 - 4.0 * c2);
    let c3 = (c1_plus_4c3 - c1_plus_c3) / 3.0;
    let c1 = c1_plus_c3 - c3;
    let mut solutions = Vec::with_capacity(3);
    for x in real_cubic_roots(c3, c2, c1, c0) {
        let f = f2 + x * d;
        if f.iter().all(|v| v.is_finite()) && f.norm() > 0.0 {
            solutions.push(f);
        }
    }
    solutions
}

/// Null space of a rank-7 7x9 matrix by Gauss-Jordan elimination with full pivoting. `None`
/// when the rank is below 7.
fn null_space_7x9(a: &mut [[f64; 9]; 7]) -> Option<[[f64; 9]; 2]> {
    let mut col_of_pivot = [0usize; 7];
    let mut is_pivot_col = [false; 9];
    let scale = a
        .iter()
        .flat_map(|r| r.iter())
        .fold(0.0f64, |m, v| m.max(v.abs()));
    if scale.is_nan() || scale <= 0.0 {
        return None;
    }
    for r in 0..7 {
        // Full pivot search over rows r.. and non-pivot columns.
        let (mut best, mut br, mut bc) = (0.0, r, 0);
        for (i, row) in a.iter().enumerate().skip(r) {
            for (j, v) in row.iter().enumerate() {
                if !is_pivot_col[j] && v.abs() > best {
                    best = v.abs();
                    br = i;
                    bc = j;
                }
            }
        }
        if best <= 1e-10 * scale {
            return None;
        }
        a.swap(r, br);
        is_pivot_col[bc] = true;
        col_of_pivot[r] = bc;
        let pivot = a[r][bc];
        for v in a[r].iter_mut() {
            *v /= pivot;
        }
        let pivot_row = a[r];
        for (i, row) in a.iter_mut().enumerate() {
            if i != r {
                let factor = row[bc];
                if factor != 0.0 {
                    for (v, p) in row.iter_mut().zip(pivot_row.iter()) {
                        *v -= factor * p;
                    }
                }
            }
        }
    }
    let free: Vec<usize> = (0..9).filter(|&j| !is_pivot_col[j]).collect();
    let mut out = [[0.0; 9]; 2];
    for (k, &fcol) in free.iter().enumerate() {
        out[k][fcol] = 1.0;
        for r in 0..7 {
            out[k][col_of_pivot[r]] = -a[r][fcol];
        }
    }
    Some(out)
}

/// Real roots of `a x³ + b x² + c x + d`, polished by Newton steps. Falls back to the quadratic
/// (or linear) formula when the leading coefficients vanish.
fn real_cubic_roots(a: f64, b: f64, c: f64, d: f64) -> Vec<f64> {
    let scale = a.abs().max(b.abs()).max(c.abs()).max(d.abs());
    if !(scale > 0.0 && scale.is_finite()) {
        return Vec::new();
    }
    let (a, b, c, d) = (a / scale, b / scale, c / scale, d / scale);
    let mut roots = Vec::with_capacity(3);
    if a.abs() < 1e-12 {
        if b.abs() < 1e-12 {
            if c.abs() > 1e-12 {
                roots.push(-d / c);
            }
        } else {
            let disc = c * c - 4.0 * b * d;
            if disc >= 0.0 {
                let sq = disc.sqrt();
                let q = -0.5 * (c + c.signum() * sq);
                if q != 0.0 {
                    roots.push(q / b);
                    roots.push(d / q);
                } else {
                    roots.push(0.0);
                }
            }
        }
    } else {
        // Depressed cubic t³ + p t + q with x = t - b/(3a).
        let (b, c, d) = (b / a, c / a, d / a);
        let shift = b / 3.0;
        let p = c - b * b / 3.0;
        let q = 2.0 * b * b * b / 27.0 - b * c / 3.0 + d;
        let disc = (q / 2.0).powi(2) + (p / 3.0).powi(3);
        if disc > 0.0 {
            let sq = disc.sqrt();
            let u = (-q / 2.0 + sq).cbrt();
            let v = (-q / 2.0 - sq).cbrt();
            roots.push(u + v - shift);
        } else if p.abs() < 1e-300 {
            roots.push(-shift);
        } else {
            let r = (-p / 3.0).sqrt();
            let cos_arg = (-q / (2.0 * r * r * r)).clamp(-1.0, 1.0);
            let phi = cos_arg.acos();
            for k in 0..3 {
                let t = 2.0 * r * ((phi + 2.0 * std::f64::consts::PI * f64::from(k)) / 3.0).cos();
                roots.push(t - shift);
            }
        }
        let poly = |x: f64| ((x + b) * x + c) * x + d;
        let deriv = |x: f64| (3.0 * x + 2.0 * b) * x + c;
        for x in roots.iter_mut() {
            for _ in 0..3 {
                let dv = deriv(*x);
                if dv.abs() > 1e-300 {
                    let step = poly(*x) / dv;
                    if step.is_finite() {
                        *x -= step;
                    }
                }
            }
        }
    }
    roots.retain(|x| x.is_finite());
    roots
}

/// RANSAC settings for [`estimate_fundamental_ransac`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FundamentalRansac {
    /// Inlier threshold in pixels on the larger of the two point-to-epipolar-line distances.
    pub threshold_px: f64,
    /// Desired probability of drawing at least one outlier-free sample (0..1).
    pub confidence: f64,
    /// Upper bound on the number of hypotheses.
    pub max_iterations: usize,
    /// Seed of the sampler: same input and seed, same output.
    pub seed: u64,
    /// Refit every new best hypothesis on its inliers with the 8-point algorithm (up to 3
    /// rounds while its support grows): LO-RANSAC. The final model is refined once more.
    pub refit: bool,
}

impl Default for FundamentalRansac {
    /// SG-SLAM's settings: 1.0 px, confidence 0.99, at most 1000 hypotheses, refit on.
    fn default() -> Self {
        Self {
            threshold_px: 1.0,
            confidence: 0.99,
            max_iterations: 1000,
            seed: 0,
            refit: true,
        }
    }
}

/// Result of [`estimate_fundamental_ransac`].
#[derive(Debug, Clone, PartialEq)]
pub struct FundamentalEstimate {
    /// The fundamental matrix (unit Frobenius norm), `p_prevᵀ F p_cur = 0`.
    pub matrix: Matrix3<f64>,
    /// One flag per input pair: inlier of `matrix`.
    pub inliers: Vec<bool>,
    /// Number of `true` flags in `inliers`.
    pub num_inliers: usize,
    /// Hypotheses drawn.
    pub iterations: usize,
}

/// True when the pair is an inlier of `f`: the larger squared point-to-epipolar-line distance
/// is at most `threshold_sq` (division-free form of [`symmetric_max_squared_distance`]).
#[inline(always)]
fn is_inlier(f: &[f64; 9], c: &Point2<f64>, p: &Point2<f64>, threshold_sq: f64) -> bool {
    let (xc, yc, xp, yp) = (c.x, c.y, p.x, p.y);
    let l0 = f[0] * xc + f[1] * yc + f[2];
    let l1 = f[3] * xc + f[4] * yc + f[5];
    let l2 = f[6] * xc + f[7] * yc + f[8];
    let numerator = l0 * xp + l1 * yp + l2;
    let n2 = numerator * numerator;
    let a = l0 * l0 + l1 * l1;
    if n2 > threshold_sq * a {
        return false;
    }
    let m0 = f[0] * xp + f[3] * yp + f[6];
    let m1 = f[1] * xp + f[4] * yp + f[7];
    let b = m0 * m0 + m1 * m1;
    n2 <= threshold_sq * b
}

fn row_major(f: &Matrix3<f64>) -> [f64; 9] {
    [
        f[(0, 0)],
        f[(0, 1)],
        f[(0, 2)],
        f[(1, 0)],
        f[(1, 1)],
        f[(1, 2)],
        f[(2, 0)],
        f[(2, 1)],
        f[(2, 2)],
    ]
}

/// Counts inliers of `f`; stops early (returning `None`) when the count can no longer exceed
/// `to_beat`.
fn score(
    f: &Matrix3<f64>,
    current: &[Point2<f64>],
    previous: &[Point2<f64>],
    threshold_sq: f64,
    to_beat: usize,
) -> Option<usize> {
    let f = row_major(f);
    let n = current.len();
    let mut count = 0usize;
    let mut misses_allowed = n.saturating_sub(to_beat);
    for (c, p) in current.iter().zip(previous) {
        if is_inlier(&f, c, p, threshold_sq) {
            count += 1;
        } else {
            // count + remaining <= to_beat  <=>  misses > n - to_beat - 1
            if misses_allowed <= 1 {
                return None;
            }
            misses_allowed -= 1;
        }
    }
    Some(count)
}

fn mask_of(
    f: &Matrix3<f64>,
    current: &[Point2<f64>],
    previous: &[Point2<f64>],
    threshold_sq: f64,
) -> (Vec<bool>, usize) {
    let f = row_major(f);
    let mask: Vec<bool> = current
        .iter()
        .zip(previous)
        .map(|(c, p)| is_inlier(&f, c, p, threshold_sq))
        .collect();
    let count = mask.iter().filter(|&&m| m).count();
    (mask, count)
}

/// Least-squares 8-point refits on the inliers of `f` (up to 10 rounds while the support
/// grows). Returns the best model and its inlier count.
fn locally_optimise(
    f: &Matrix3<f64>,
    count: usize,
    current: &[Point2<f64>],
    previous: &[Point2<f64>],
    threshold_sq: f64,
) -> (Matrix3<f64>, usize) {
    let (mut best_f, mut best_count) = (*f, count);
    let mut inlier_current = Vec::with_capacity(count);
    let mut inlier_previous = Vec::with_capacity(count);
    for _ in 0..10 {
        if best_count < EIGHT_POINT_SAMPLES {
            break;
        }
        inlier_current.clear();
        inlier_previous.clear();
        let f_rows = row_major(&best_f);
        for (c, p) in current.iter().zip(previous) {
            if is_inlier(&f_rows, c, p, threshold_sq) {
                inlier_current.push(*c);
                inlier_previous.push(*p);
            }
        }
        let Ok(refit) = fundamental_eight_point(&inlier_current, &inlier_previous) else {
            break;
        };
        let Some(refit_count) = score(
            &refit,
            current,
            previous,
            threshold_sq,
            best_count.saturating_sub(1),
        ) else {
            break;
        };
        if refit_count < best_count {
            break;
        }
        let grew = refit_count > best_count;
        best_f = refit;
        best_count = refit_count;
        if !grew {
            break;
        }
    }
    (best_f, best_count)
}

/// Number of RANSAC hypotheses needed so that, with inlier ratio `w`, at least one 7-sample is
/// outlier-free with probability `confidence`.
pub fn ransac_iterations_needed(inlier_ratio: f64, confidence: f64, sample_size: usize) -> f64 {
    let w = inlier_ratio.clamp(0.0, 1.0);
    let outlier_free = w.powi(sample_size as i32);
    if outlier_free >= 1.0 - f64::EPSILON {
        return 1.0;
    }
    if outlier_free <= 0.0 {
        return f64::INFINITY;
    }
    ((1.0 - confidence).ln() / (1.0 - outlier_free).ln()).max(1.0)
}

/// Robust fundamental matrix: 7-point hypotheses inside RANSAC (adaptive number of
/// iterations from the confidence), inliers by the larger point-to-epipolar-line distance
/// (as OpenCV does), then an optional least-squares 8-point refit on the inliers.
///
/// # Errors
/// Fewer than 8 pairs, mismatched lengths, non-finite coordinates, invalid settings, or no
/// hypothesis with at least 8 inliers.
pub fn estimate_fundamental_ransac(
    current: &[Point2<f64>],
    previous: &[Point2<f64>],
    settings: &FundamentalRansac,
) -> Result<FundamentalEstimate> {
    check_inputs(current, previous, EIGHT_POINT_SAMPLES)?;
    if !(settings.threshold_px.is_finite() && settings.threshold_px > 0.0) {
        return Err(GeometryError::InvalidParameter {
            name: "threshold_px",
            reason: format!("must be finite and positive, got {}", settings.threshold_px),
        });
    }
    if !(settings.confidence > 0.0 && settings.confidence < 1.0) {
        return Err(GeometryError::InvalidParameter {
            name: "confidence",
            reason: format!("must be in (0, 1), got {}", settings.confidence),
        });
    }
    let n = current.len();
    let threshold_sq = settings.threshold_px * settings.threshold_px;
    let t_cur = normalising_transform(current)?;
    let t_prev = normalising_transform(previous)?;
    let cur_n: Vec<Point2<f64>> = current.iter().map(|p| apply(&t_cur, p)).collect();
    let prev_n: Vec<Point2<f64>> = previous.iter().map(|p| apply(&t_prev, p)).collect();
    let t_prev_t = t_prev.transpose();

    let mut rng = ChaCha8Rng::seed_from_u64(settings.seed);
    let mut best: Option<(Matrix3<f64>, usize)> = None;
    let mut needed = settings.max_iterations as f64;
    let mut iterations = 0usize;
    let mut sample = [0usize; SEVEN_POINT_SAMPLES];
    while (iterations as f64) < needed.min(settings.max_iterations as f64) {
        iterations += 1;
        // Seven distinct indices.
        let mut k = 0;
        while k < SEVEN_POINT_SAMPLES {
            let candidate = rng.random_range(0..n);
            if !sample[..k].contains(&candidate) {
                sample[k] = candidate;
                k += 1;
            }
        }
        let cur7: [Point2<f64>; 7] = std::array::from_fn(|i| cur_n[sample[i]]);
        let prev7: [Point2<f64>; 7] = std::array::from_fn(|i| prev_n[sample[i]]);
        for f_normalised in seven_point_normalised(&cur7, &prev7) {
            let f = t_prev_t * f_normalised * t_cur;
            let to_beat = best.map_or(SEVEN_POINT_SAMPLES, |(_, c)| c);
            if let Some(count) = score(&f, current, previous, threshold_sq, to_beat) {
                if count > to_beat || best.is_none() {
                    // Local optimisation (LO-RANSAC): an exact fit to 7 noisy points
                    // under-counts its support; a least-squares refit on its inliers gives
                    // the support of the model it stands for, so the adaptive stopping rule
                    // sees the real inlier ratio and stops much earlier.
                    let (f, count) = if settings.refit {
                        locally_optimise(&f, count, current, previous, threshold_sq)
                    } else {
                        (f, count)
                    };
                    best = Some((f, count));
                    needed = ransac_iterations_needed(
                        count as f64 / n as f64,
                        settings.confidence,
                        SEVEN_POINT_SAMPLES,
                    );
                }
            }
        }
    }
    let Some((best_f, _)) = best else {
        return Err(GeometryError::RansacFailed(format!(
            "no non-degenerate 7-point sample in {iterations} draws from {n} pairs"
        )));
    };
    let (matrix, _) = if settings.refit {
        let (_, count) = mask_of(&best_f, current, previous, threshold_sq);
        locally_optimise(&best_f, count, current, previous, threshold_sq)
    } else {
        (best_f, 0)
    };
    let (mask, count) = mask_of(&matrix, current, previous, threshold_sq);
    if count < EIGHT_POINT_SAMPLES {
        return Err(GeometryError::RansacFailed(format!(
            "best model has only {count} inliers among {n} pairs"
        )));
    }
    Ok(FundamentalEstimate {
        matrix: unit_frobenius(matrix),
        inliers: mask,
        num_inliers: count,
        iterations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cubic_roots_are_exact() {
        // (x - 1)(x + 2)(x - 3) = x³ - 2x² - 5x + 6
        let mut roots = real_cubic_roots(1.0, -2.0, -5.0, 6.0);
        roots.sort_by(f64::total_cmp);
        assert_eq!(roots.len(), 3);
        for (r, e) in roots.iter().zip([-2.0, 1.0, 3.0]) {
            assert!((r - e).abs() < 1e-12, "{roots:?}");
        }
        // x³ + x + 1 has one real root near -0.6823278
        let roots = real_cubic_roots(1.0, 0.0, 1.0, 1.0);
        assert_eq!(roots.len(), 1);
        assert!((roots[0] + 0.682_327_803_828_019_3).abs() < 1e-12);
        // degenerate to quadratic: 2x² - 8 = 0
        let mut roots = real_cubic_roots(0.0, 2.0, 0.0, -8.0);
        roots.sort_by(f64::total_cmp);
        assert!((roots[0] + 2.0).abs() < 1e-12 && (roots[1] - 2.0).abs() < 1e-12);
    }

    #[test]
    fn iterations_formula() {
        // w = 0.7, 7 samples: log(0.01) / log(1 - 0.7^7) ≈ 53.6
        let n = ransac_iterations_needed(0.7, 0.99, 7);
        assert!((n - 53.6).abs() < 0.2, "{n}");
        assert_eq!(ransac_iterations_needed(1.0, 0.99, 7), 1.0);
        assert!(ransac_iterations_needed(0.0, 0.99, 7).is_infinite());
    }

    #[test]
    fn point_line_distance_is_geometric() {
        // F chosen so that l = F p_cur = (0, 1, -10): the horizontal line v = 10.
        let f = Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, -10.0);
        let d = epipolar_distance_in_previous(&f, &Point2::new(3.0, 4.0), &Point2::new(7.0, 13.0));
        assert!((d - 3.0).abs() < 1e-15);
    }
}
