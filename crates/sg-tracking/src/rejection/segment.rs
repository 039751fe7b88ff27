//! Depth segmentation of dynamic-object boxes (an RGB-D refinement of the fused rule).
//!
//! A detector's box is a coarse proxy of the object: on sg-sim's walking sequences only about
//! a quarter of the keypoints inside a person box lie on the person, and about two thirds of
//! the keypoints on a person move less than one pixel between consecutive frames against the
//! ground-truth static-world prediction (people pause, turn, move slowly or along the epipolar
//! lines), so neither the box nor the epipolar distance alone tells person from background.
//! With depth the person can be cut out of its box.
//!
//! [`ForegroundModel::estimate_excluding`] does it in five steps (see there): static
//! **support planes** fitted by seeded RANSAC on the ring of depth samples around the box and
//! followed into it from their own ring samples (floor under the feet, a desk top, the wall:
//! surfaces that extend beyond the box); the person's **depth layer**, chosen among the
//! depth-histogram bins of the box's centre by the support of the **head window** (a person
//! box's top edge is the head, so an occluder in the middle of the box is not taken for the
//! person); **occluders**, surfaces more than [`SegmentationSettings::near_tolerance`] in
//! front of the head (a monitor, a box on the desk in front of a sitter) with what they reach
//! by continuous depth; **region growing** over a grid of the box from the head and
//! central cells in the layer, through depth-continuous cells off the support and the
//! occluders (and across gaps of up to three cells where the background shows through); and
//! **limbs**, small occluders within [`SegmentationSettings::limb_reach`] that the region
//! touches through continuous depth (a sitter's forearm and hand reaching towards the desk),
//! which join it. Surfaces at the person's depth that touch it only through a depth jump (a chair
//! back, the wall behind) or that are planes supported outside the box (the floor around the
//! feet) stay out.
//! [`ForegroundModel::contains`] tests a keypoint against the grown region, the layer and the
//! planes.
//!
//! Why the planes: region growing by depth continuity alone leaked from the feet into the
//! floor and from sitters into desk and chairs; on the full-length sg-sim walking_xyz that
//! gave 2178 of the 10229 false positives (precision 0.856), sitting_static 168 242 of 170 900
//! (precision 0.26). Measured with `examples/ablation.rs --rejection-only`. Why the
//! occluders: with the planes, sitting_static's remaining false positives were the monitor
//! in front of the right-hand sitter (23 502 of 43 212) and a box on the desk in front of the
//! left-hand one (most of the 18 007 on unlabelled clutter), reached through the hands
//! (`examples/rejection_diagnose.rs`, which scores against the renderer's instance ids).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sg_geometry::BoundingBox;

use crate::DepthImage;

/// Settings of the depth segmentation of dynamic boxes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentationSettings {
    /// Segment dynamic boxes by depth in the fused mode (true). When false, or without a
    /// depth image, the fused rule of SG-SLAM.md §2 applies to the whole box.
    pub enabled: bool,
    /// Pixels added on each side of a dynamic box before segmentation, to cover box jitter and
    /// a person's motion between the detector's image and the keypoints (8).
    pub margin: f64,
    /// Largest depth of a cell of the object behind the person's (head) depth, metres (0.4: a
    /// walking person with swinging arms and legs is about 0.6-0.8 m deep).
    pub depth_tolerance: f64,
    /// Largest distance of a cell of the object in front of the person's (head) depth, metres
    /// (0.25: about a body depth). Nearer surfaces are occluders (a monitor or a box on the desk
    /// in front of a sitter), and so are the depth-continuous cells they reach down to 0.15 m
    /// in front of the head (the box's top, receding towards the person).
    pub near_tolerance: f64,
    /// Sampling stride of the depth image inside the central window, pixels (4).
    pub stride: u32,
    /// Fewest valid depth samples for a layer estimate (20); fewer: the box is not segmented.
    pub min_samples: usize,
    /// Largest depth difference between neighbouring grid cells (`stride` pixels apart) of
    /// one object, as a fraction of their depth (0.05: 10 cm at 2 m; 0.03 cut arms and legs
    /// off the torso more often, same precision: walking presets recall 0.943-0.948 instead
    /// of 0.959-0.961, sitting_static 0.805 instead of 0.828).
    pub max_depth_step: f64,
    /// Frames a dynamic box is held when the detector misses it in the next frame (1). A held
    /// box moves with the flow of its object's keypoints ([`super::carry`]). Held boxes are
    /// only used for segmentation, never as boxes of the current frame's detections. Longer
    /// holds lost more frames on fr1_xyz with 8 people pasted in (`docs/benchmarks.md`).
    pub hold_frames: u32,
    /// Width of the ring of pixels around the (dilated) box whose depth samples support the
    /// static planes (floor, desk top, walls) that the object must not grow into, pixels (24;
    /// 0: no support planes).
    pub plane_ring: f64,
    /// Largest inverse-depth residual of a point on a support plane, 1/m (0.008: 3.2 cm at
    /// 2 m, 7.2 cm at 3 m; about three times the Kinect's noise and disparity step there).
    pub plane_tolerance: f64,
    /// Most support planes per box (5).
    pub max_planes: usize,
    /// Fewest ring samples on a support plane (24).
    pub plane_min_inliers: usize,
    /// RANSAC hypotheses per support plane (48).
    pub plane_iterations: usize,
    /// Seed of the support-plane RANSAC (every box starts from it, so a frame's outcome does
    /// not depend on the order or the thread it is computed in).
    pub plane_seed: u64,
    /// A keypoint off the object but with a pixel of the object at this distance (pixels,
    /// eight directions) is a corner of the object's outline and is rejected with it (3: the
    /// radius of FAST's test circle, whose pixels decide the corner). 0: off.
    pub outline_radius: f64,
    /// Farthest an occluder in front of the head layer may lie and still be a limb of the
    /// object, metres (0.5: a forearm and hand reaching forward; a bottle on the desk 0.55 m
    /// in front of a sitter's head stays out; 0: no limbs). See
    /// [`max_limb_fraction`](Self::max_limb_fraction).
    pub limb_reach: f64,
    /// Widest gap, in grid cells, where the background shows through (farther than both sides,
    /// or no depth) that the region grows across (3: the gap between an arm and the torso; 1
    /// cut the sitters' arms off more often, sitting_static recall 0.864 instead of 0.873 at
    /// the same precision, `examples/rejection_diagnose.rs`; a chair back 5 cells beside the
    /// person stays out).
    pub max_gap_cells: u32,
    /// Fraction of the box width on each side whose cells do not seed the region (0.1: cells
    /// of the middle 80% of the box, 10-90% of its height, within 0.15 m of the head layer
    /// seed it; the middle half (0.25) left sitters' arms and the parts of a sitter seen below
    /// a monitor unreached: sitting_static precision / recall 0.918 / 0.870 instead of
    /// 0.914 / 0.934, `examples/rejection_diagnose.rs`). The head window always seeds.
    pub seed_side_margin: f64,
    /// Largest distance of a seed cell (outside the head window) in front of the head layer,
    /// metres (0.1, at most 0.15: a chest is hardly nearer than the head; the top of a box on
    /// the desk receding towards the sitter, 0.1-0.15 m in front of the head, seeded the region
    /// with 0.15: sitting_static precision / recall 0.895 / 0.935 instead of 0.914 / 0.934;
    /// with 0.05 walking_halfsphere's recall fell to 0.896, seeds over the middle 70%).
    pub seed_front: f64,
    /// An occluder (cells connected by continuous depth) that touches the grown object through
    /// continuous depth, lies within [`limb_reach`](Self::limb_reach) and has at most this
    /// fraction of the object's cells is a limb reaching forward (a sitter's forearm and hand
    /// towards the desk) and joins the object (0.15: a forearm and hand are about a twentieth
    /// of a sitter's visible silhouette; a monitor or a box on the desk in front of the person
    /// is a large share of it).
    pub max_limb_fraction: f64,
}

impl Default for SegmentationSettings {
    fn default() -> Self {
        Self {
            enabled: true,
            margin: 8.0,
            depth_tolerance: 0.4,
            near_tolerance: 0.25,
            stride: 4,
            min_samples: 20,
            max_depth_step: 0.05,
            hold_frames: 1,
            plane_ring: 24.0,
            plane_tolerance: 0.008,
            max_planes: 5,
            plane_min_inliers: 24,
            plane_iterations: 48,
            plane_seed: 0x5e9_9a7e,
            outline_radius: 3.0,
            limb_reach: 0.5,
            max_gap_cells: 3,
            seed_side_margin: 0.1,
            seed_front: 0.1,
            max_limb_fraction: 0.15,
        }
    }
}

/// A plane of the scene in image coordinates and inverse depth: `1/z = a u + b v + c` (`u`,
/// `v` raw pixels, `z` metres). Every 3D plane not through the camera centre is such a plane
/// for a pinhole camera, so planes are fitted without the intrinsics, and a constant residual
/// in inverse depth is the depth sensor's disparity noise (`dz ≈ z² dw`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SupportPlane {
    /// Inverse-depth slope along `u`, 1/(m px).
    pub a: f64,
    /// Inverse-depth slope along `v`, 1/(m px).
    pub b: f64,
    /// Inverse depth at pixel (0, 0), 1/m.
    pub c: f64,
    /// Ring samples on the plane.
    pub inliers: usize,
}

impl SupportPlane {
    /// The plane through three `(u, v, 1/z)` samples; `None` when they are (nearly) collinear
    /// in the image (triangle area below 8 px²).
    pub fn through(p: [[f64; 3]; 3]) -> Option<Self> {
        let (du1, dv1, dw1) = (p[1][0] - p[0][0], p[1][1] - p[0][1], p[1][2] - p[0][2]);
        let (du2, dv2, dw2) = (p[2][0] - p[0][0], p[2][1] - p[0][1], p[2][2] - p[0][2]);
        let det = du1 * dv2 - du2 * dv1;
        if det.is_nan() || det.abs() < 16.0 {
            return None;
        }
        let a = (dw1 * dv2 - dw2 * dv1) / det;
        let b = (du1 * dw2 - du2 * dw1) / det;
        let c = p[0][2] - a * p[0][0] - b * p[0][1];
        Some(Self {
            a,
            b,
            c,
            inliers: 0,
        })
    }

    /// The least-squares plane of `samples` (`(u, v, 1/z)`); `None` for fewer than three
    /// samples or samples on a line.
    pub fn least_squares(samples: &[[f64; 3]]) -> Option<Self> {
        if samples.len() < 3 {
            return None;
        }
        let n = samples.len() as f64;
        let mean = samples.iter().fold([0.0; 3], |m, s| {
            [m[0] + s[0] / n, m[1] + s[1] / n, m[2] + s[2] / n]
        });
        let (mut suu, mut suv, mut svv, mut suw, mut svw) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for s in samples {
            let (u, v, w) = (s[0] - mean[0], s[1] - mean[1], s[2] - mean[2]);
            suu += u * u;
            suv += u * v;
            svv += v * v;
            suw += u * w;
            svw += v * w;
        }
        let det = suu * svv - suv * suv;
        if !det.is_finite() || det <= 1e-9 * (suu * svv).max(1e-300) {
            return None;
        }
        let a = (suw * svv - svw * suv) / det;
        let b = (svw * suu - suw * suv) / det;
        let c = mean[2] - a * mean[0] - b * mean[1];
        Some(Self {
            a,
            b,
            c,
            inliers: samples.len(),
        })
    }

    /// `|1/z - (a u + b v + c)|`, 1/m (infinite for a non-finite or non-positive depth).
    pub fn residual(&self, u: f64, v: f64, z: f64) -> f64 {
        if !(z.is_finite() && z > 0.0) {
            return f64::INFINITY;
        }
        self.residual_inverse(u, v, 1.0 / z)
    }

    fn residual_inverse(&self, u: f64, v: f64, w: f64) -> f64 {
        (w - (self.a * u + self.b * v + self.c)).abs()
    }
}

/// Up to `settings.max_planes` planes of `samples` (`(u, v, 1/z)`) by sequential RANSAC (each
/// plane's inliers removed before the next), refined by least squares on their inliers; a
/// plane needs `settings.plane_min_inliers` samples. Seeded by `settings.plane_seed`.
pub fn fit_support_planes(
    samples: &[[f64; 3]],
    settings: &SegmentationSettings,
) -> Vec<SupportPlane> {
    let tolerance = settings.plane_tolerance;
    let min_inliers = settings.plane_min_inliers.max(3);
    let mut rng = ChaCha8Rng::seed_from_u64(settings.plane_seed);
    let mut remaining: Vec<[f64; 3]> = samples
        .iter()
        .copied()
        .filter(|s| s.iter().all(|x| x.is_finite()))
        .collect();
    let mut planes = Vec::new();
    while planes.len() < settings.max_planes && remaining.len() >= min_inliers {
        let count = |p: &SupportPlane, points: &[[f64; 3]]| {
            points
                .iter()
                .filter(|s| p.residual_inverse(s[0], s[1], s[2]) <= tolerance)
                .count()
        };
        let mut best: Option<(SupportPlane, usize)> = None;
        let m = remaining.len();
        for _ in 0..settings.plane_iterations {
            let i = rng.random_range(0..m);
            let j = rng.random_range(0..m);
            let k = rng.random_range(0..m);
            if i == j || j == k || i == k {
                continue;
            }
            let Some(plane) = SupportPlane::through([remaining[i], remaining[j], remaining[k]])
            else {
                continue;
            };
            let n = count(&plane, &remaining);
            if best.is_none_or(|(_, b)| n > b) {
                best = Some((plane, n));
            }
        }
        let Some((hypothesis, _)) = best else {
            break;
        };
        let inliers: Vec<[f64; 3]> = remaining
            .iter()
            .copied()
            .filter(|s| hypothesis.residual_inverse(s[0], s[1], s[2]) <= tolerance)
            .collect();
        let refined = SupportPlane::least_squares(&inliers)
            .filter(|r| count(r, &remaining) >= inliers.len())
            .unwrap_or(hypothesis);
        let before = remaining.len();
        remaining.retain(|s| refined.residual_inverse(s[0], s[1], s[2]) > tolerance);
        let on_plane = before - remaining.len();
        if on_plane < min_inliers {
            break;
        }
        planes.push(SupportPlane {
            inliers: on_plane,
            ..refined
        });
    }
    planes
}

/// Height of the head window, as a fraction of the box height from its top edge.
const HEAD_WINDOW: f64 = 0.15;

/// Half width of the depth band around a candidate layer in which head-window samples count
/// for it, metres (a head is about 0.2 m deep).
const HEAD_BAND: f64 = 0.1;

/// Half width of the band around the layer depth in which central-window cells seed the
/// region, metres (the head window's cells seed within half the layer's tolerance).
const CENTRAL_SEED_BAND: f64 = 0.15;

/// Fewest head-window samples near the chosen mode for the layer depth to be theirs.
const MIN_HEAD_SAMPLES: usize = 5;

/// Most least-squares refits of a support plane while it is followed into a box (each refit
/// takes the cells found with the previous plane; the following stops when no cell is added).
const PLANE_REFITS: usize = 10;

/// The depth layer of one dynamic object in its box.
#[derive(Debug, Clone, PartialEq)]
pub struct ForegroundModel {
    /// The (dilated) box, raw pixels.
    pub bbox: BoundingBox,
    /// The object's depth, metres.
    pub depth: f64,
    /// Largest depth of the object behind [`depth`](Self::depth), metres.
    pub tolerance: f64,
    /// Largest distance of the object in front of [`depth`](Self::depth), metres.
    pub near_tolerance: f64,
    /// Static planes supported by the ring around the box; the object never contains their
    /// points.
    pub planes: Vec<SupportPlane>,
    /// Inverse-depth tolerance of a point on a plane, 1/m.
    plane_tolerance: f64,
    /// Grid origin (pixel of cell (0, 0)) and stride.
    origin: (i64, i64),
    stride: i64,
    /// Grid size in cells.
    cells: (usize, usize),
    /// Cells of the grown object, row-major.
    region: Vec<bool>,
    /// Cells on a support plane followed into the box from the ring, row-major.
    support: Vec<bool>,
    /// Cells of occluders in front of the object, row-major.
    occluder: Vec<bool>,
    /// Cells of limbs of the object nearer than `near_tolerance` (occluders that joined it),
    /// row-major.
    limb: Vec<bool>,
    /// Largest distance of a limb cell in front of [`depth`](Self::depth), metres.
    limb_reach: f64,
}

impl ForegroundModel {
    /// [`estimate_excluding`](Self::estimate_excluding) with no other objects.
    pub fn estimate(
        bbox: &BoundingBox,
        depth: &DepthImage,
        depth_factor: f64,
        settings: &SegmentationSettings,
    ) -> Option<Self> {
        Self::estimate_excluding(bbox, &[], depth, depth_factor, settings)
    }

    /// Segments the object of `bbox` in `depth` (raw units, `metres = raw / depth_factor`).
    ///
    /// 1. Support planes: the depth samples of the ring of width
    ///    [`SegmentationSettings::plane_ring`] around `bbox` (outside it, and outside the
    ///    `others` boxes of other objects) are static surroundings; the planes they support
    ///    ([`fit_support_planes`]) are surfaces that extend beyond the box (floor, desk top,
    ///    wall). The samples lie on the box's grid continued over the ring; each plane is
    ///    followed from its own ring samples (and from cells where the grid meets the image
    ///    border, beyond which the surface goes on) through contiguous cells on it into the box,
    ///    refitted on the ring and those cells, and followed again until no cell is added (at
    ///    most 10 refits: a ring strip alone fixes a plane's slope across it poorly); its cells
    ///    in the box are the static support: region growing by depth continuity alone would
    ///    leak from the object into them (feet on the floor, a sitter at a desk). Following from
    ///    the ring, not from any cell on the box's edge, keeps a head that touches the box's top
    ///    edge and happens to lie on a plane's continuation.
    /// 2. The object's depth: the bins (at least a tenth of the highest, smoothed over three
    ///    bins) of a 10 cm histogram of the central window (the middle half of the width,
    ///    10-90% of the height) and the head window off the support are candidates; the one
    ///    with most head-window samples within 0.1 m (the head window: the top 15% of the
    ///    central columns, as the top edge of a person box is the head) is the object's; its
    ///    depth is the median of those head samples (of the central samples within the layer's
    ///    tolerance when there are fewer than 5). Every bin is a candidate, not only the local
    ///    peaks: a head just behind a large occluder lies on the flank of the occluder's peak.
    /// 3. Occluders: cells more than [`SegmentationSettings::near_tolerance`] in front of the
    ///    layer, and the cells they reach through continuous depth down to 0.15 m in front of
    ///    it.
    /// 4. The region: grown over the `stride` grid of the box from the head cells within half
    ///    the layer's tolerance and the cells of the middle of the box
    ///    ([`SegmentationSettings::seed_side_margin`], 10-90% of the height) from
    ///    [`SegmentationSettings::seed_front`] in front of the layer to 0.15 m behind it; a cell joins
    ///    when its depth is continuous with the cell it is reached from
    ///    ([`SegmentationSettings::max_depth_step`]; also across one cell where the background
    ///    shows through, farther than both or without depth), within the layer (from
    ///    `near_tolerance` in front to [`SegmentationSettings::depth_tolerance`] behind), off the
    ///    support and the occluders; across a gap, up to
    ///    [`SegmentationSettings::max_gap_cells`] cells all behind both sides.
    /// 5. Limbs: an occluder (its cells connected by continuous depth) that touches the region
    ///    through continuous depth, lies within [`SegmentationSettings::limb_reach`] in front of
    ///    the layer and has at most [`SegmentationSettings::max_limb_fraction`] of the region's
    ///    cells is a forearm and hand reaching forward: it joins the region, which grows on from
    ///    it as in 4. A monitor or a box in front of the person is too large, or touches it only
    ///    through a depth jump.
    ///
    /// `None` when the central window has fewer than `settings.min_samples` valid samples.
    pub fn estimate_excluding(
        bbox: &BoundingBox,
        others: &[BoundingBox],
        depth: &DepthImage,
        depth_factor: f64,
        settings: &SegmentationSettings,
    ) -> Option<Self> {
        if !(bbox.is_finite() && depth_factor.is_finite() && depth_factor > 0.0) {
            return None;
        }
        let w = f64::from(depth.width());
        let h = f64::from(depth.height());
        let stride = settings.stride.max(1) as usize;
        let stride_i = stride as i64;
        let metres = |u: i64, v: i64| {
            depth
                .get(u, v)
                .filter(|&r| r > 0)
                .map(|r| f64::from(r) / depth_factor)
        };

        // The grid of the box and the depth of its cells (NaN: no depth).
        let gx0 = bbox.x_min.max(0.0).round() as i64;
        let gy0 = bbox.y_min.max(0.0).round() as i64;
        let gx1 = bbox.x_max.min(w - 1.0).round() as i64;
        let gy1 = bbox.y_max.min(h - 1.0).round() as i64;
        if gx1 < gx0 || gy1 < gy0 {
            return None;
        }
        let nx = ((gx1 - gx0) / stride_i + 1) as usize;
        let ny = ((gy1 - gy0) / stride_i + 1) as usize;
        let pixel = |i: usize, j: usize| {
            (
                (gx0 + i as i64 * stride_i) as f64,
                (gy0 + j as i64 * stride_i) as f64,
            )
        };
        let raw_depth: Vec<f64> = (0..ny)
            .flat_map(|j| (0..nx).map(move |i| (i, j)))
            .map(|(i, j)| {
                metres(gx0 + i as i64 * stride_i, gy0 + j as i64 * stride_i).unwrap_or(f64::NAN)
            })
            .collect();

        // 1. Support planes from the ring around the box, followed into it. The ring's samples
        // lie on an extended grid (the box's grid continued outward over the ring), so a plane
        // is followed from its own ring samples into the box through contiguous cells on it.
        let tolerance_w = settings.plane_tolerance;
        let mut planes = Vec::new();
        let mut support = vec![false; nx * ny];
        if settings.plane_ring > 0.0 && settings.max_planes > 0 {
            let ring = settings.plane_ring;
            let reach = (ring / stride as f64).ceil() as i64;
            // Extra cells on each side: (left, top, right, bottom), inside the image.
            let left = reach.min(gx0 / stride_i);
            let top = reach.min(gy0 / stride_i);
            let last_u = gx0 + (nx as i64 - 1) * stride_i;
            let last_v = gy0 + (ny as i64 - 1) * stride_i;
            let right = reach.min((w as i64 - 1 - last_u) / stride_i).max(0);
            let bottom = reach.min((h as i64 - 1 - last_v) / stride_i).max(0);
            let ex = nx + (left + right) as usize;
            let ey = ny + (top + bottom) as usize;
            let (ox, oy) = (gx0 - left * stride_i, gy0 - top * stride_i);
            let ext_pixel =
                |i: usize, j: usize| (ox + i as i64 * stride_i, oy + j as i64 * stride_i);
            let in_box_grid = |i: usize, j: usize| {
                let (bi, bj) = (i as i64 - left, j as i64 - top);
                bi >= 0 && bj >= 0 && bi < nx as i64 && bj < ny as i64
            };
            // Inverse depth of every extended cell (NaN: none), and which cells are ring samples.
            let mut ext_w = vec![f64::NAN; ex * ey];
            let mut ring_cell = vec![false; ex * ey];
            let mut samples = Vec::new();
            for j in 0..ey {
                for i in 0..ex {
                    let (u, v) = ext_pixel(i, j);
                    let Some(z) = metres(u, v) else {
                        continue;
                    };
                    ext_w[j * ex + i] = 1.0 / z;
                    if in_box_grid(i, j) {
                        continue;
                    }
                    let (uf, vf) = (u as f64, v as f64);
                    let p = nalgebra::Point2::new(uf, vf);
                    let within_ring = uf >= bbox.x_min - ring
                        && uf <= bbox.x_max + ring
                        && vf >= bbox.y_min - ring
                        && vf <= bbox.y_max + ring;
                    if within_ring && !others.iter().any(|o| o.contains(&p)) {
                        ring_cell[j * ex + i] = true;
                        samples.push([uf, vf, 1.0 / z]);
                    }
                }
            }
            let at_image_border = |c: usize| {
                let (i, j) = (c % ex, c / ex);
                let (u, v) = ext_pixel(i, j);
                (i == 0 && u - stride_i < 0)
                    || (j == 0 && v - stride_i < 0)
                    || (i + 1 == ex && u + stride_i > w as i64 - 1)
                    || (j + 1 == ey && v + stride_i > h as i64 - 1)
            };
            // Per extended cell, computed once for all planes: its pixel, whether it may seed
            // a plane (a ring sample, or where the grid meets the image border), whether a
            // plane may grow through it (also the box), and its cell in the box grid.
            let ext_uv: Vec<(f64, f64)> = (0..ex * ey)
                .map(|c| {
                    let (u, v) = ext_pixel(c % ex, c / ex);
                    (u as f64, v as f64)
                })
                .collect();
            let seed_cell: Vec<bool> = (0..ex * ey)
                .map(|c| ring_cell[c] || at_image_border(c))
                .collect();
            let seed_candidates: Vec<usize> = (0..ex * ey).filter(|&c| seed_cell[c]).collect();
            let box_cell: Vec<Option<usize>> = (0..ex * ey)
                .map(|c| {
                    let (i, j) = (c % ex, c / ex);
                    in_box_grid(i, j).then(|| (j - top as usize) * nx + (i - left as usize))
                })
                .collect();
            for mut plane in fit_support_planes(&samples, settings) {
                let mut cells: Vec<usize> = Vec::new();
                for round in 0..=PLANE_REFITS {
                    let on_plane = |c: usize| {
                        plane.residual_inverse(ext_uv[c].0, ext_uv[c].1, ext_w[c]) <= tolerance_w
                    };
                    // Seeds: the plane's ring samples, and cells where the grid meets the
                    // image border (the surface goes on beyond the image there).
                    let seeds: Vec<usize> = seed_candidates
                        .iter()
                        .copied()
                        .filter(|&c| on_plane(c))
                        .collect();
                    // Grown through the box and the ring, not through other objects' boxes.
                    let grown: Vec<usize> = grow_cells(ex, ey, &seeds, |c| {
                        on_plane(c) && (seed_cell[c] || box_cell[c].is_some())
                    })
                    .into_iter()
                    .filter_map(|c| box_cell[c])
                    .collect();
                    let converged = grown.len() <= cells.len();
                    cells = grown;
                    if round == PLANE_REFITS || converged && round > 0 {
                        break;
                    }
                    let points: Vec<[f64; 3]> = samples
                        .iter()
                        .filter(|s| plane.residual_inverse(s[0], s[1], s[2]) <= tolerance_w)
                        .copied()
                        .chain(cells.iter().map(|&c| {
                            let (u, v) = pixel(c % nx, c / nx);
                            [u, v, 1.0 / raw_depth[c]]
                        }))
                        .collect();
                    match SupportPlane::least_squares(&points) {
                        Some(refit) => {
                            plane = SupportPlane {
                                inliers: plane.inliers,
                                ..refit
                            }
                        }
                        None => break,
                    }
                }
                for c in cells {
                    support[c] = true;
                }
                planes.push(plane);
            }
        }
        let cell_depth: Vec<f64> = raw_depth
            .iter()
            .zip(&support)
            .map(|(&z, &s)| if s { f64::NAN } else { z })
            .collect();

        // 2. The object's depth layer.
        let central_columns =
            |u: f64| u >= bbox.x_min + 0.25 * bbox.width() && u <= bbox.x_max - 0.25 * bbox.width();
        let in_central = |u: f64, v: f64| {
            central_columns(u)
                && v >= bbox.y_min + 0.1 * bbox.height()
                && v <= bbox.y_max - 0.1 * bbox.height()
        };
        let in_head =
            |u: f64, v: f64| central_columns(u) && v <= bbox.y_min + HEAD_WINDOW * bbox.height();
        let mut samples = Vec::new();
        let mut head = Vec::new();
        for j in 0..ny {
            for i in 0..nx {
                let z = cell_depth[j * nx + i];
                if !z.is_finite() {
                    continue;
                }
                let (u, v) = pixel(i, j);
                if in_central(u, v) {
                    samples.push(z);
                }
                if in_head(u, v) {
                    head.push(z);
                }
            }
        }
        if samples.len() < settings.min_samples.max(1) {
            return None;
        }
        const BIN: f64 = 0.1;
        let max_depth = samples.iter().chain(&head).copied().fold(0.0, f64::max);
        let bins = (max_depth / BIN).floor() as usize + 1;
        let mut histogram = vec![0usize; bins];
        for &z in samples.iter().chain(&head) {
            histogram[((z / BIN).floor() as usize).min(bins - 1)] += 1;
        }
        // Smoothed over three bins so a layer split across a bin edge still wins.
        let score = |i: usize| {
            histogram[i]
                + i.checked_sub(1).map_or(0, |j| histogram[j])
                + histogram.get(i + 1).copied().unwrap_or(0)
        };
        let best_score = (0..bins).map(score).max().unwrap_or(0);
        let tolerance = settings.depth_tolerance;
        let seed_tolerance = 0.5 * tolerance;
        let head_support = |centre: f64| {
            head.iter()
                .filter(|&&z| (z - centre).abs() <= HEAD_BAND)
                .count()
        };
        // Bins of at least a tenth of the highest score (not only its local peaks: a head just
        // behind an occluder lies on the flank of the occluder's smoothed peak).
        let mode_bin = (0..bins)
            .filter(|&i| {
                let s = score(i);
                s > 0 && 10 * s >= best_score
            })
            .max_by_key(|&i| {
                (
                    head_support((i as f64 + 0.5) * BIN),
                    score(i),
                    std::cmp::Reverse(i),
                )
            })?;
        let mode = (mode_bin as f64 + 0.5) * BIN;
        // The layer's depth: the median of the head samples near the mode, so an occluder
        // just in front of the person (a monitor 0.25 m before a sitter's head) does not pull
        // it; without head samples there, of the central samples.
        let mut near: Vec<f64> = head
            .iter()
            .copied()
            .filter(|z| (z - mode).abs() <= HEAD_BAND)
            .collect();
        if near.len() < MIN_HEAD_SAMPLES {
            near = samples
                .iter()
                .copied()
                .filter(|z| (z - mode).abs() <= tolerance)
                .collect();
        }
        if near.is_empty() {
            return None;
        }
        near.sort_by(f64::total_cmp);
        let layer_depth = near[near.len() / 2];

        // 3. Occluders: surfaces more than `near_tolerance` in front of the layer (a monitor or
        // a box on the desk in front of a sitter), with the depth-continuous cells they reach
        // down to `CENTRAL_SEED_BAND` in front of the layer (the top of that box, receding
        // towards the person); the object never contains them.
        let near = settings.near_tolerance;
        let step_ok = |z: f64, zn: f64| (zn - z).abs() <= settings.max_depth_step * z;
        let occluder_seeds: Vec<usize> = (0..nx * ny)
            .filter(|&c| cell_depth[c] < layer_depth - near)
            .collect();
        let mut occluder = vec![false; nx * ny];
        {
            let mut queue: std::collections::VecDeque<usize> = occluder_seeds.into();
            for &c in &queue {
                occluder[c] = true;
            }
            while let Some(c) = queue.pop_front() {
                let (i, j) = (c % nx, c / nx);
                for (a, b) in [
                    (i.wrapping_sub(1), j),
                    (i + 1, j),
                    (i, j.wrapping_sub(1)),
                    (i, j + 1),
                ] {
                    if a >= nx || b >= ny || occluder[b * nx + a] {
                        continue;
                    }
                    let zn = cell_depth[b * nx + a];
                    if zn < layer_depth - CENTRAL_SEED_BAND && step_ok(cell_depth[c], zn) {
                        occluder[b * nx + a] = true;
                        queue.push_back(b * nx + a);
                    }
                }
            }
        }

        // 4. Region growing from the central and head cells in the layer.
        let side = settings.seed_side_margin.clamp(0.0, 0.5);
        let seed_front = settings.seed_front.min(CENTRAL_SEED_BAND);
        let in_seed = |u: f64, v: f64| {
            u >= bbox.x_min + side * bbox.width()
                && u <= bbox.x_max - side * bbox.width()
                && v >= bbox.y_min + 0.1 * bbox.height()
                && v <= bbox.y_max - 0.1 * bbox.height()
        };
        let in_layer = |z: f64| z - layer_depth <= tolerance && layer_depth - z <= near;
        let mut region = vec![false; nx * ny];
        let mut queue = std::collections::VecDeque::new();
        for j in 0..ny {
            for i in 0..nx {
                let (u, v) = pixel(i, j);
                let z = cell_depth[j * nx + i];
                let offset = (z - layer_depth).abs();
                if !occluder[j * nx + i]
                    && ((in_head(u, v) && offset <= seed_tolerance.min(near))
                        || (in_seed(u, v)
                            && offset <= CENTRAL_SEED_BAND
                            && z >= layer_depth - seed_front))
                {
                    region[j * nx + i] = true;
                    queue.push_back((i, j));
                }
            }
        }
        // A cell joins from a 4-neighbour with continuous depth, or across one cell where the
        // background shows through (farther than both, or no depth): a thin gap between an arm
        // and the torso does not cut the arm off.
        let mut limb = vec![false; nx * ny];
        let grow = |region: &mut Vec<bool>,
                    queue: &mut std::collections::VecDeque<(usize, usize)>,
                    occluder: &[bool]| {
            while let Some((i, j)) = queue.pop_front() {
                let z = cell_depth[j * nx + i];
                for (di, dj) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)] {
                    for reach in 1..=1 + i64::from(settings.max_gap_cells) {
                        let a = i as i64 + di * reach;
                        let b = j as i64 + dj * reach;
                        if a < 0 || b < 0 || a >= nx as i64 || b >= ny as i64 {
                            break;
                        }
                        let c = b as usize * nx + a as usize;
                        if reach >= 2 {
                            // Across a gap: every cell between is background, behind both
                            // sides; a background cell here widens the gap.
                            let behind = |m: usize, than: f64| {
                                raw_depth[m].is_nan() && !support[m]
                                    || raw_depth[m] > than + settings.max_depth_step * z
                            };
                            if behind(c, z) {
                                continue;
                            }
                            let zn = cell_depth[c];
                            let gap_behind = (1..reach).all(|g| {
                                let m = (j as i64 + dj * g) as usize * nx
                                    + (i as i64 + di * g) as usize;
                                behind(m, z.max(zn))
                            });
                            if !gap_behind {
                                break;
                            }
                        }
                        if region[c] || occluder[c] {
                            continue;
                        }
                        let zn = cell_depth[c];
                        if zn.is_finite() && in_layer(zn) && step_ok(z, zn) {
                            region[c] = true;
                            queue.push_back((a as usize, b as usize));
                        }
                    }
                }
            }
        };
        grow(&mut region, &mut queue, &occluder);

        // 5. Limbs: an occluder within `limb_reach` that touches the object through continuous
        // depth and is small against it (a forearm and hand reaching forward) joins it, and
        // the growth goes on from it.
        let reach = settings.limb_reach.max(near);
        if settings.limb_reach > near && settings.max_limb_fraction > 0.0 {
            let object_cells = region.iter().filter(|&&r| r).count();
            let mut seen = vec![false; nx * ny];
            let mut released = Vec::new();
            for start in 0..nx * ny {
                if !occluder[start] || seen[start] {
                    continue;
                }
                seen[start] = true;
                let mut component = vec![start];
                let mut touches = false;
                let mut within_reach = true;
                let mut k = 0;
                while k < component.len() {
                    let c = component[k];
                    k += 1;
                    let z = cell_depth[c];
                    within_reach &= layer_depth - z <= reach;
                    let (i, j) = (c % nx, c / nx);
                    for (a, b) in [
                        (i.wrapping_sub(1), j),
                        (i + 1, j),
                        (i, j.wrapping_sub(1)),
                        (i, j + 1),
                    ] {
                        if a >= nx || b >= ny {
                            continue;
                        }
                        let n = b * nx + a;
                        let zn = cell_depth[n];
                        if !step_ok(z, zn) {
                            continue;
                        }
                        if region[n] {
                            touches = true;
                        } else if occluder[n] && !seen[n] {
                            seen[n] = true;
                            component.push(n);
                        }
                    }
                }
                if touches
                    && within_reach
                    && component.len() as f64 <= settings.max_limb_fraction * object_cells as f64
                {
                    released.extend(component);
                }
            }
            for &c in &released {
                occluder[c] = false;
                limb[c] = true;
                region[c] = true;
                queue.push_back((c % nx, c / nx));
            }
            if !released.is_empty() {
                grow(&mut region, &mut queue, &occluder);
            }
        }
        Some(Self {
            bbox: *bbox,
            depth: layer_depth,
            tolerance,
            near_tolerance: near,
            planes,
            plane_tolerance: tolerance_w,
            origin: (gx0, gy0),
            stride: stride_i,
            cells: (nx, ny),
            region,
            support,
            occluder,
            limb,
            limb_reach: reach,
        })
    }

    /// Fraction of the box's grid cells in the grown object.
    pub fn fill(&self) -> f64 {
        if self.region.is_empty() {
            0.0
        } else {
            self.region.iter().filter(|&&r| r).count() as f64 / self.region.len() as f64
        }
    }

    /// True when a cell of the grown object lies in the square of half side `radius` around
    /// pixel `(x, y)` (for instance an optical-flow window straddling the object).
    pub fn overlaps_window(&self, x: f64, y: f64, radius: f64) -> bool {
        if !(x.is_finite() && y.is_finite() && radius.is_finite()) {
            return false;
        }
        let s = self.stride as f64;
        let (nx, ny) = (self.cells.0 as i64, self.cells.1 as i64);
        let i0 = (((x - radius) - self.origin.0 as f64) / s).ceil().max(0.0) as i64;
        let i1 = (((x + radius) - self.origin.0 as f64) / s).floor() as i64;
        let j0 = (((y - radius) - self.origin.1 as f64) / s).ceil().max(0.0) as i64;
        let j1 = (((y + radius) - self.origin.1 as f64) / s).floor() as i64;
        (j0..=j1.min(ny - 1))
            .any(|j| (i0..=i1.min(nx - 1)).any(|i| self.region[(j * nx + i) as usize]))
    }

    /// True when `(x, y, depth)` (pixels, metres) lies on one of the support planes next to its
    /// support cells inside the box (the nearest cell or one of its 8 neighbours).
    pub fn on_support_plane(&self, x: f64, y: f64, depth_metres: f64) -> bool {
        self.planes
            .iter()
            .any(|p| p.residual(x, y, depth_metres) <= self.plane_tolerance)
            && self.near_cell(&self.support, x, y)
    }

    /// True when the grid cell nearest to `(x, y)` belongs to an occluder in front of the object
    /// (see [`SegmentationSettings::near_tolerance`]).
    pub fn on_occluder(&self, x: f64, y: f64) -> bool {
        if !(x.is_finite() && y.is_finite()) {
            return false;
        }
        let i = ((x - self.origin.0 as f64) / self.stride as f64).round() as i64;
        let j = ((y - self.origin.1 as f64) / self.stride as f64).round() as i64;
        let (nx, ny) = (self.cells.0 as i64, self.cells.1 as i64);
        i >= 0 && j >= 0 && i < nx && j < ny && self.occluder[(j * nx + i) as usize]
    }

    /// True when the nearest grid cell of `(x, y)` or one of its 8 neighbours is set in `cells`.
    fn near_cell(&self, cells: &[bool], x: f64, y: f64) -> bool {
        if !(x.is_finite() && y.is_finite()) {
            return false;
        }
        let i = ((x - self.origin.0 as f64) / self.stride as f64).round() as i64;
        let j = ((y - self.origin.1 as f64) / self.stride as f64).round() as i64;
        let (nx, ny) = (self.cells.0 as i64, self.cells.1 as i64);
        (-1..=1).any(|dj| {
            (-1..=1).any(|di| {
                let (a, b) = (i + di, j + dj);
                a >= 0 && b >= 0 && a < nx && b < ny && cells[(b * nx + a) as usize]
            })
        })
    }

    /// True when pixel `(x, y)` is inside the box, next to a cell of the grown object (the
    /// nearest cell or one of its 8 neighbours), its depth (metres) lies in the layer (or,
    /// nearer, within the limb reach next to a limb cell) and not on a support plane.
    pub fn contains(&self, x: f64, y: f64, depth_metres: f64) -> bool {
        if !(self.bbox.contains(&nalgebra::Point2::new(x, y))
            && depth_metres - self.depth <= self.tolerance
            && self.depth - depth_metres <= self.limb_reach)
            || self.on_support_plane(x, y, depth_metres)
        {
            return false;
        }
        if self.depth - depth_metres <= self.near_tolerance {
            self.near_cell(&self.region, x, y)
        } else {
            self.near_cell(&self.limb, x, y)
        }
    }
}

/// Cells of a row-major `nx` by `ny` grid 4-connected to one of `seeds` through cells where
/// `member` holds (the seeds included when they are members).
fn grow_cells(nx: usize, ny: usize, seeds: &[usize], member: impl Fn(usize) -> bool) -> Vec<usize> {
    let mut seen = vec![false; nx * ny];
    let mut out = Vec::new();
    let mut queue = std::collections::VecDeque::new();
    for &c in seeds {
        if c < nx * ny && !seen[c] && member(c) {
            seen[c] = true;
            queue.push_back(c);
        }
    }
    while let Some(c) = queue.pop_front() {
        out.push(c);
        let (i, j) = (c % nx, c / nx);
        for (a, b) in [
            (i.wrapping_sub(1), j),
            (i + 1, j),
            (i, j.wrapping_sub(1)),
            (i, j + 1),
        ] {
            if a < nx && b < ny && !seen[b * nx + a] && member(b * nx + a) {
                seen[b * nx + a] = true;
                queue.push_back(b * nx + a);
            }
        }
    }
    out
}

/// `bbox` grown by `margin` pixels on each side.
pub fn dilate(bbox: &BoundingBox, margin: f64) -> BoundingBox {
    BoundingBox::new(
        bbox.x_min - margin,
        bbox.y_min - margin,
        bbox.x_max + margin,
        bbox.y_max + margin,
    )
}

/// Intersection over union of two boxes (0 when disjoint or degenerate).
pub fn iou(a: &BoundingBox, b: &BoundingBox) -> f64 {
    let Some(i) = a.intersection(b) else {
        return 0.0;
    };
    let union = a.area() + b.area() - i.area();
    if union > 0.0 {
        i.area() / union
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn depth_image(width: u32, height: u32, f: impl Fn(u32, u32) -> u16) -> DepthImage {
        let data = (0..height)
            .flat_map(|v| (0..width).map(move |u| (u, v)))
            .map(|(u, v)| f(u, v))
            .collect();
        DepthImage::new(width, height, data).unwrap()
    }

    #[test]
    fn finds_the_person_layer_in_front_of_a_wall() {
        // Wall at 4 m, a 'person' column at 2 m covering the middle third of the box (inside
        // it: the box is the person's visible extent).
        let depth = depth_image(200, 200, |u, v| {
            if (80..120).contains(&u) && (30..=170).contains(&v) {
                10000
            } else {
                20000
            }
        });
        let bbox = BoundingBox::new(40.0, 20.0, 160.0, 180.0);
        let model =
            ForegroundModel::estimate(&bbox, &depth, 5000.0, &SegmentationSettings::default())
                .unwrap();
        assert!((model.depth - 2.0).abs() < 1e-9, "{}", model.depth);
        assert!(model.contains(100.0, 100.0, 2.1));
        assert!(!model.contains(50.0, 100.0, 4.0));
        assert!(!model.contains(170.0, 100.0, 2.0), "outside the box");
    }

    #[test]
    fn a_surface_at_the_same_depth_behind_a_gap_is_not_the_object() {
        // Person column at 2 m inside the box, a 'chair back' at 2.1 m separated from it by
        // the wall (4 m).
        let depth = depth_image(200, 200, |u, v| match u {
            80..=119 if (30..=170).contains(&v) => 10000,
            140..=150 => 10500,
            _ => 20000,
        });
        let bbox = BoundingBox::new(40.0, 20.0, 160.0, 180.0);
        let model =
            ForegroundModel::estimate(&bbox, &depth, 5000.0, &SegmentationSettings::default())
                .unwrap();
        assert!(model.contains(100.0, 60.0, 2.0));
        assert!(
            !model.contains(146.0, 60.0, 2.1),
            "separated by a depth jump"
        );
        assert!(
            model.overlaps_window(126.0, 60.0, 10.5),
            "window reaches the cell at u = 116"
        );
        assert!(!model.overlaps_window(135.0, 60.0, 10.0));
        // The person column is a third of the box width and 141 of its 161 rows.
        assert!(
            (model.fill() - (40.0 * 141.0) / (121.0 * 161.0)).abs() < 0.05,
            "{}",
            model.fill()
        );
    }

    #[test]
    fn planes_through_points_and_by_least_squares_are_exact() {
        let (a, b, c) = (1e-3, -2e-3, 0.4);
        let w = |u: f64, v: f64| a * u + b * v + c;
        let p = SupportPlane::through([
            [10.0, 20.0, w(10.0, 20.0)],
            [200.0, 30.0, w(200.0, 30.0)],
            [50.0, 150.0, w(50.0, 150.0)],
        ])
        .unwrap();
        assert!((p.a - a).abs() < 1e-12 && (p.b - b).abs() < 1e-12 && (p.c - c).abs() < 1e-12);
        assert!(p.residual(77.0, 88.0, 1.0 / w(77.0, 88.0)) < 1e-12);
        assert!(
            SupportPlane::through([[0.0, 0.0, 1.0], [1.0, 1.0, 1.0], [5.0, 5.0, 1.0]]).is_none(),
            "collinear"
        );
        let grid: Vec<[f64; 3]> = (0..10)
            .flat_map(|i| (0..7).map(move |j| (f64::from(i) * 9.0, f64::from(j) * 13.0)))
            .map(|(u, v)| [u, v, w(u, v)])
            .collect();
        let q = SupportPlane::least_squares(&grid).unwrap();
        assert!((q.a - a).abs() < 1e-12 && (q.b - b).abs() < 1e-12 && (q.c - c).abs() < 1e-12);
        assert_eq!(q.inliers, 70);
        let line: Vec<[f64; 3]> = (0..10).map(|i| [f64::from(i), 0.0, 1.0]).collect();
        assert!(SupportPlane::least_squares(&line).is_none());
        assert_eq!(p.residual(1.0, 1.0, 0.0), f64::INFINITY);
    }

    #[test]
    fn ransac_finds_two_known_planes_among_outliers() {
        // A wall (constant inverse depth 0.25) and a floor (w = (v - 240) / 420), sampled on a
        // grid, plus scattered samples on neither.
        let mut samples = Vec::new();
        for i in 0..40 {
            for j in 0..10 {
                let (u, v) = (f64::from(i) * 8.0, f64::from(j) * 8.0 + 360.0);
                samples.push([u, v, (v - 240.0) / 420.0]);
                samples.push([u, v - 300.0, 0.25]);
            }
        }
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..100 {
            samples.push([
                rng.random_range(0.0..320.0),
                rng.random_range(0.0..480.0),
                rng.random_range(0.6..1.0),
            ]);
        }
        let settings = SegmentationSettings::default();
        let planes = fit_support_planes(&samples, &settings);
        assert!(planes.len() >= 2, "{planes:?}");
        let find = |a: f64, b: f64, c: f64| {
            planes
                .iter()
                .any(|p| (p.a - a).abs() < 1e-6 && (p.b - b).abs() < 1e-6 && (p.c - c).abs() < 1e-4)
        };
        assert!(find(0.0, 0.0, 0.25), "{planes:?}");
        assert!(find(0.0, 1.0 / 420.0, -240.0 / 420.0), "{planes:?}");
        assert_eq!(planes[0].inliers, 400);
        // Same seed, same planes.
        assert_eq!(planes, fit_support_planes(&samples, &settings));
    }

    /// A pinhole view (f = 525, principal point (320, 240), camera 0.8 m above the floor,
    /// looking horizontally) of a 'person' slab at 2 m standing on the floor, a wall at 4 m.
    fn person_on_floor() -> (DepthImage, BoundingBox) {
        let floor = |v: u32| 525.0 * 0.8 / (f64::from(v) - 240.0);
        let depth = depth_image(640, 480, |u, v| {
            let z = if (268..=372).contains(&u) && (4..=450).contains(&v) {
                2.0
            } else if v > 240 && floor(v) < 4.0 {
                floor(v)
            } else {
                4.0
            };
            (z * 5000.0).round() as u16
        });
        (depth, BoundingBox::new(268.0, 4.0, 372.0, 450.0))
    }

    #[test]
    fn the_floor_around_the_feet_is_not_the_person() {
        let (depth, visible) = person_on_floor();
        let bbox = dilate(&visible, 8.0);
        let floor_z = |v: f64| 525.0 * 0.8 / (v - 240.0);
        // Floor beside the feet, inside the dilated box, within the depth layer and reached from
        // the feet through continuous depth.
        let floor_points = [(262.0, 440.0), (378.0, 436.0), (320.0, 456.0)];
        let without_planes = ForegroundModel::estimate(
            &bbox,
            &depth,
            5000.0,
            &SegmentationSettings {
                plane_ring: 0.0,
                ..SegmentationSettings::default()
            },
        )
        .unwrap();
        assert!(without_planes.planes.is_empty());
        assert!(
            floor_points
                .iter()
                .all(|&(u, v)| without_planes.contains(u, v, floor_z(v))),
            "depth continuity alone leaks into the floor"
        );
        let model =
            ForegroundModel::estimate(&bbox, &depth, 5000.0, &SegmentationSettings::default())
                .unwrap();
        assert!((model.depth - 2.0).abs() < 1e-9, "{}", model.depth);
        // The wall and the floor are found.
        assert!(model.planes.len() >= 2, "{:?}", model.planes);
        for &(u, v) in &floor_points {
            assert!(model.on_support_plane(u, v, floor_z(v)));
            assert!(!model.contains(u, v, floor_z(v)), "floor at ({u}, {v})");
        }
        for &(u, v) in &[
            (320.0, 200.0),
            (270.0, 30.0),
            (370.0, 440.0),
            (320.0, 445.0),
        ] {
            assert!(model.contains(u, v, 2.0), "person at ({u}, {v})");
        }
    }

    #[test]
    fn other_objects_do_not_support_planes() {
        // The slab's ring lies in a second object's box: without exclusion the ring samples of
        // the second object (a plane at the person's depth) would cut the person away.
        let depth = depth_image(320, 240, |u, _| if u < 200 { 10000 } else { 20000 });
        let bbox = BoundingBox::new(60.0, 40.0, 140.0, 200.0);
        let other = BoundingBox::new(0.0, 0.0, 200.0, 239.0);
        let excluded = ForegroundModel::estimate_excluding(
            &bbox,
            &[other],
            &depth,
            5000.0,
            &Default::default(),
        )
        .unwrap();
        assert!(excluded.planes.is_empty(), "{:?}", excluded.planes);
        assert!(excluded.contains(100.0, 100.0, 2.0));
        let included = ForegroundModel::estimate(&bbox, &depth, 5000.0, &Default::default());
        // The ring sees the 2 m surface around the box: it is a plane, the whole box lies on it.
        assert!(included.is_none_or(|m| !m.contains(100.0, 100.0, 2.0)));
    }

    #[test]
    fn a_monitor_in_front_of_the_person_is_an_occluder() {
        // Wall at 4 m; a person column at 1.98 m (head at the box's top); a 'monitor' 0.28 m in
        // front of the person, in the middle of the box and not touching its edges (so no
        // support plane follows it in); an 'arm' whose depth runs continuously from the torso
        // to the monitor. The monitor's histogram bin (1.7) makes the head's bin (1.9) a flank
        // of its smoothed peak.
        let depth = depth_image(200, 200, |u, v| {
            let z = if (60..140).contains(&u) && (80..130).contains(&v) {
                1.70
            } else if (120..128).contains(&u) && (56..80).contains(&v) {
                // Arm: 1.98 at v = 56 down to 1.72 at v = 79.
                1.98 - 0.26 * f64::from(v - 56) / 23.0
            } else if (80..120).contains(&u) && (20..=170).contains(&v) {
                1.98
            } else {
                4.0
            };
            (z * 5000.0).round() as u16
        });
        let bbox = BoundingBox::new(40.0, 20.0, 160.0, 180.0);
        let model =
            ForegroundModel::estimate(&bbox, &depth, 5000.0, &SegmentationSettings::default())
                .unwrap();
        assert!((model.depth - 1.98).abs() < 1e-9, "{}", model.depth);
        for (u, v) in [(100.0, 30.0), (100.0, 60.0), (100.0, 150.0)] {
            assert!(model.contains(u, v, 1.98), "person at ({u}, {v})");
        }
        for (u, v) in [(70.0, 100.0), (100.0, 100.0), (132.0, 120.0)] {
            assert!(!model.contains(u, v, 1.70), "monitor at ({u}, {v})");
            assert!(model.on_occluder(u, v), "monitor at ({u}, {v})");
        }
        // Without the near limit the arm carries the region into the monitor.
        let loose = ForegroundModel::estimate(
            &bbox,
            &depth,
            5000.0,
            &SegmentationSettings {
                near_tolerance: 0.4,
                ..SegmentationSettings::default()
            },
        )
        .unwrap();
        assert!(loose.contains(70.0, 100.0, 1.70));
    }

    #[test]
    fn a_plane_enters_the_box_only_from_its_ring_samples() {
        // A slanted surface in the ring left of the box, w = 1/z = 0.4 + (u - 30) / 700, and a
        // person inside the box, touching its top edge, whose depth happens to lie on that
        // plane's continuation; the wall (4 m) separates the two inside the box.
        let plane_z = |u: u32| 1.0 / (0.4 + (f64::from(u) - 30.0) / 700.0);
        let depth = depth_image(200, 200, |u, v| {
            let ring_strip = u < 40 && (10..190).contains(&v);
            let person = (80..120).contains(&u) && (20..=170).contains(&v);
            let z = if ring_strip || person {
                plane_z(u)
            } else {
                4.0
            };
            (z * 5000.0).round() as u16
        });
        let bbox = BoundingBox::new(40.0, 20.0, 160.0, 180.0);
        let model =
            ForegroundModel::estimate(&bbox, &depth, 5000.0, &SegmentationSettings::default())
                .unwrap();
        let on_slant = |p: &SupportPlane| (p.a - 1.0 / 700.0).abs() < 1e-5 && p.b.abs() < 1e-5;
        assert!(model.planes.iter().any(on_slant), "{:?}", model.planes);
        for (u, v) in [(100.0, 24.0), (100.0, 100.0), (88.0, 160.0)] {
            let z = plane_z(u as u32);
            assert!(!model.on_support_plane(u, v, z), "person at ({u}, {v})");
            assert!(model.contains(u, v, z), "person at ({u}, {v})");
        }
    }

    #[test]
    fn a_surface_cut_by_the_image_border_is_support() {
        // The box spans the image's height and touches its left border; the wall (4 m) is seen
        // in the ring right of the box and, inside the box, left of the person, where it meets
        // the image border but not the ring. The head is narrow: the head window sees more wall
        // than head, so the wall must be recognised as support for the head to set the layer.
        let depth = depth_image(200, 200, |u, v| {
            let person = ((55..70).contains(&u) && v < 30) || ((45..80).contains(&u) && v >= 30);
            ((if person { 2.0 } else { 4.0 }) * 5000.0) as u16
        });
        let bbox = BoundingBox::new(0.0, 0.0, 120.0, 199.0);
        let model =
            ForegroundModel::estimate(&bbox, &depth, 5000.0, &SegmentationSettings::default())
                .unwrap();
        assert!((model.depth - 2.0).abs() < 1e-9, "{}", model.depth);
        assert!(model.on_support_plane(20.0, 10.0, 4.0));
        assert!(model.contains(60.0, 10.0, 2.0));
        assert!(model.contains(60.0, 100.0, 2.0));
    }

    #[test]
    fn a_one_cell_background_gap_does_not_cut_an_arm_off() {
        // Person column 80..148 at 2 m, the wall (4 m) showing through one grid cell (u 148..152,
        // the grid has cells at 40, 44, ...), an 'arm' at 2.02 m beyond it, outside the columns
        // (52..148) whose cells seed the region.
        let depth = depth_image(200, 200, |u, v| {
            let z = match u {
                80..=147 if (30..=170).contains(&v) => 2.0,
                152..=159 if (60..=120).contains(&v) => 2.02,
                _ => 4.0,
            };
            (z * 5000.0) as u16
        });
        let bbox = BoundingBox::new(40.0, 20.0, 160.0, 180.0);
        let model =
            ForegroundModel::estimate(&bbox, &depth, 5000.0, &SegmentationSettings::default())
                .unwrap();
        assert!(model.contains(100.0, 90.0, 2.0));
        assert!(model.contains(156.0, 90.0, 2.02), "arm");
        assert!(!model.contains(149.0, 90.0, 4.0), "the gap is the wall");
        let no_bridging = ForegroundModel::estimate(
            &bbox,
            &depth,
            5000.0,
            &SegmentationSettings {
                max_gap_cells: 0,
                ..SegmentationSettings::default()
            },
        )
        .unwrap();
        assert!(!no_bridging.contains(156.0, 90.0, 2.02), "arm cut off");
    }

    #[test]
    fn a_three_cell_background_gap_is_bridged_a_wider_one_is_not() {
        // Person column 80..=139 at 2 m; an 'arm' at 2.02 m beyond a gap of the wall (4 m) of
        // three grid cells (u 140..152; cells at 140, 144, 148), outside the seed columns
        // (52..148) as the rest of the arm (cells 152, 156), a 'chair back' at 2.05 m beyond
        // a gap of seven cells on the other side (u 52..80; cells at 52 .. 76), outside the
        // seed columns (52..148).
        let depth = depth_image(200, 200, |u, v| {
            let z = match u {
                80..=139 if (30..=170).contains(&v) => 2.0,
                152..=159 if (60..=120).contains(&v) => 2.02,
                40..=51 if (60..=120).contains(&v) => 2.05,
                _ => 4.0,
            };
            (z * 5000.0) as u16
        });
        let bbox = BoundingBox::new(40.0, 20.0, 160.0, 180.0);
        let model =
            ForegroundModel::estimate(&bbox, &depth, 5000.0, &SegmentationSettings::default())
                .unwrap();
        assert!(model.contains(100.0, 90.0, 2.0));
        assert!(model.contains(156.0, 90.0, 2.02), "arm");
        assert!(!model.contains(146.0, 90.0, 4.0), "the gap is the wall");
        assert!(!model.contains(46.0, 90.0, 2.05), "chair back");
        let narrow = ForegroundModel::estimate(
            &bbox,
            &depth,
            5000.0,
            &SegmentationSettings {
                max_gap_cells: 1,
                ..SegmentationSettings::default()
            },
        )
        .unwrap();
        assert!(
            !narrow.contains(156.0, 90.0, 2.02),
            "one-cell bridging cuts the arm off"
        );
    }

    #[test]
    fn a_forearm_reaching_forward_joins_a_monitor_does_not() {
        // Wall at 4 m; a person column at 2 m (head at the box's top); a 'forearm' running from
        // the torso's depth at v = 100 to 1.55 m at v = 130 (a hand 0.45 m in front of the
        // head), beside the torso; a 'monitor' at 1.7 m over most of the lower box, touching
        // the person only through a depth jump.
        let depth = depth_image(200, 200, |u, v| {
            let z = if (60..112).contains(&u) && (120..170).contains(&v) {
                1.70
            } else if (120..132).contains(&u) && (100..=130).contains(&v) {
                2.0 - 0.45 * f64::from(v - 100) / 30.0
            } else if (80..120).contains(&u) && (20..=170).contains(&v) {
                2.0
            } else {
                4.0
            };
            (z * 5000.0).round() as u16
        });
        let bbox = BoundingBox::new(40.0, 20.0, 160.0, 180.0);
        let model =
            ForegroundModel::estimate(&bbox, &depth, 5000.0, &SegmentationSettings::default())
                .unwrap();
        assert!((model.depth - 2.0).abs() < 1e-9, "{}", model.depth);
        let forearm_z = |v: f64| 2.0 - 0.45 * (v - 100.0) / 30.0;
        for v in [104.0, 116.0, 128.0] {
            assert!(model.contains(126.0, v, forearm_z(v)), "forearm at v = {v}");
        }
        for (u, v) in [(70.0, 140.0), (100.0, 160.0)] {
            assert!(!model.contains(u, v, 1.70), "monitor at ({u}, {v})");
            assert!(model.on_occluder(u, v), "monitor at ({u}, {v})");
        }
        // Without limbs the hand end of the forearm is an occluder.
        let without = ForegroundModel::estimate(
            &bbox,
            &depth,
            5000.0,
            &SegmentationSettings {
                limb_reach: 0.0,
                ..SegmentationSettings::default()
            },
        )
        .unwrap();
        assert!(!without.contains(126.0, 128.0, forearm_z(128.0)));
        // A limb reach short of the hand leaves the forearm out.
        let short = ForegroundModel::estimate(
            &bbox,
            &depth,
            5000.0,
            &SegmentationSettings {
                limb_reach: 0.4,
                ..SegmentationSettings::default()
            },
        )
        .unwrap();
        assert!(!short.contains(126.0, 128.0, forearm_z(128.0)));
    }

    #[test]
    fn seeds_span_the_middle_of_the_box_but_not_surfaces_in_front_of_the_head() {
        // Box u 40..160: seeds from u 52 to 148 (the middle half: 70 to 130). Person column
        // 80..120 at 2 m; the far 'arm' at 2.12 m (u 56..67, beyond a wall gap, not continuous
        // with the torso); a 'box top' 0.12 m in front of the head over the torso.
        let depth = depth_image(200, 200, |u, v| {
            let z = match u {
                90..=110 if (140..=160).contains(&v) => 1.88_f64,
                80..=119 if (20..=170).contains(&v) => 2.0,
                56..=67 if (60..=120).contains(&v) => 2.12,
                _ => 4.0,
            };
            (z * 5000.0).round() as u16
        });
        let bbox = BoundingBox::new(40.0, 20.0, 160.0, 180.0);
        let settings = SegmentationSettings::default();
        let model = ForegroundModel::estimate(&bbox, &depth, 5000.0, &settings).unwrap();
        assert!((model.depth - 2.0).abs() < 1e-9, "{}", model.depth);
        assert!(model.contains(100.0, 60.0, 2.0));
        assert!(model.contains(60.0, 90.0, 2.12), "arm");
        assert!(!model.contains(100.0, 150.0, 1.88), "box top");
        let middle_half = ForegroundModel::estimate(
            &bbox,
            &depth,
            5000.0,
            &SegmentationSettings {
                seed_side_margin: 0.25,
                ..settings
            },
        )
        .unwrap();
        assert!(!middle_half.contains(60.0, 90.0, 2.12), "arm");
        let deep_front = ForegroundModel::estimate(
            &bbox,
            &depth,
            5000.0,
            &SegmentationSettings {
                seed_front: 0.15,
                ..settings
            },
        )
        .unwrap();
        assert!(deep_front.contains(100.0, 150.0, 1.88), "box top");
    }

    #[test]
    fn no_valid_depth_gives_no_model() {
        let depth = depth_image(64, 64, |_, _| 0);
        let bbox = BoundingBox::new(0.0, 0.0, 63.0, 63.0);
        assert!(
            ForegroundModel::estimate(&bbox, &depth, 5000.0, &SegmentationSettings::default())
                .is_none()
        );
        let bad = BoundingBox::new(f64::NAN, 0.0, 10.0, 10.0);
        assert!(
            ForegroundModel::estimate(&bad, &depth, 5000.0, &SegmentationSettings::default())
                .is_none()
        );
    }

    #[test]
    fn iou_of_known_boxes() {
        let a = BoundingBox::new(0.0, 0.0, 10.0, 10.0);
        let b = BoundingBox::new(5.0, 0.0, 15.0, 10.0);
        assert!((iou(&a, &b) - 50.0 / 150.0).abs() < 1e-12);
        assert_eq!(iou(&a, &BoundingBox::new(20.0, 20.0, 30.0, 30.0)), 0.0);
    }
}
