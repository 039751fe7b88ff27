//! Scan insertion (liboctomap's `insertPointCloud`), ray keys (`computeRayKeys`) and ray casting
//! (`castRay`).
//!
//! # Precision
//!
//! Points and sensor origins are `nalgebra::Point3<f32>`, like liboctomap's `point3d` (and PCL's
//! `PointXYZ`). The 3D-DDA below reproduces liboctomap's mixed `float` / `double` arithmetic step
//! by step, so the same scan yields the same cells, bit for bit.
//!
//! # How a scan is integrated
//!
//! For every point `p` with sensor origin `o`:
//! * if there is no max range, or `|p - o| <= max_range`: the voxels the ray `o -> p` passes
//!   through (3D-DDA of Amanatides & Woo, excluding the end voxel) are *free* and the voxel
//!   containing `p` is *occupied*;
//! * otherwise the ray is cut at `o + max_range * (p - o) / |p - o|` and only its voxels are free.
//!
//! Each voxel is updated at most once per scan, and a voxel that is both free on some ray and
//! an end point of another is updated as occupied. The set of touched voxels is collected in
//! a dense bitmap over the scan's bounding box when that box is small (the usual case for an
//! RGB-D frame: a few MB), else in a hash set; then each voxel is updated once.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use nalgebra::{Point3, Vector3};

use crate::key::{KeyConverter, OcTreeKey};
use crate::tree::OcTree;

/// Largest scan bounding box, in voxels, collected in the dense bitmaps (2 bits per voxel).
const DENSE_LIMIT: usize = 1 << 27;

/// Padding of the dense box: the DDA may step one voxel past the end point's box before it
/// notices the end (liboctomap's "discretization error" exit).
const PAD: i32 = 2;

/// What one scan insertion did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ScanStats {
    /// Points given.
    pub points: usize,
    /// Points whose ray was traced (origin and end inside the tree).
    pub rays: usize,
    /// Points beyond the max range (their rays were cut and their end not marked occupied).
    pub truncated: usize,
    /// Points whose ray was not traced: the point or the sensor origin is outside the tree or
    /// not finite. (As in liboctomap, an end point inside the tree is still marked occupied
    /// when only the origin is outside.)
    pub skipped: usize,
    /// Distinct voxels updated as free.
    pub free_cells: usize,
    /// Distinct voxels updated as occupied.
    pub occupied_cells: usize,
}

/// Where a cast ray stopped (see [`OcTree::cast_ray`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RayCast {
    /// The ray reached an occupied voxel; its centre.
    Hit(Point3<f64>),
    /// The ray reached an unknown voxel (only when unknown space is not ignored); its centre.
    Unknown(Point3<f64>),
    /// The ray went beyond the max range without a hit; the centre of the first voxel beyond.
    MaxRange(Point3<f64>),
    /// The origin is outside the tree, the direction is zero, or the ray left the tree.
    OutOfBounds,
}

#[derive(Default)]
struct KeyHasher(u64);

impl Hasher for KeyHasher {
    fn finish(&self) -> u64 {
        // splitmix64 finaliser.
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    fn write(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.0 = (self.0 << 8) ^ u64::from(*b) ^ (self.0 >> 56);
        }
    }

    fn write_u64(&mut self, v: u64) {
        self.0 = v;
    }
}

type KeyMap = HashMap<u64, bool, BuildHasherDefault<KeyHasher>>;

#[inline]
fn pack(key: OcTreeKey) -> u64 {
    u64::from(key.0[0]) | (u64::from(key.0[1]) << 16) | (u64::from(key.0[2]) << 32)
}

#[inline]
fn unpack(v: u64) -> OcTreeKey {
    OcTreeKey::new(v as u16, (v >> 16) as u16, (v >> 32) as u16)
}

/// Reusable buffers of scan insertion (kept in the tree between scans; not part of its state).
#[derive(Debug, Default)]
pub(crate) struct ScanScratch {
    free: Vec<u64>,
    occupied: Vec<u64>,
    overflow: KeyMap,
}

impl Clone for ScanScratch {
    fn clone(&self) -> Self {
        Self::default()
    }
}

#[derive(Debug, Clone, Copy)]
struct DenseBox {
    min: [i32; 3],
    dims: [usize; 3],
}

impl DenseBox {
    #[inline]
    fn index(&self, key: OcTreeKey) -> Option<usize> {
        let x = i32::from(key.0[0]) - self.min[0];
        let y = i32::from(key.0[1]) - self.min[1];
        let z = i32::from(key.0[2]) - self.min[2];
        if x < 0 || y < 0 || z < 0 {
            return None;
        }
        let (x, y, z) = (x as usize, y as usize, z as usize);
        if x >= self.dims[0] || y >= self.dims[1] || z >= self.dims[2] {
            return None;
        }
        Some(x + self.dims[0] * (y + self.dims[1] * z))
    }

    #[inline]
    fn key(&self, index: usize) -> OcTreeKey {
        let x = index % self.dims[0];
        let yz = index / self.dims[0];
        let y = yz % self.dims[1];
        let z = yz / self.dims[1];
        OcTreeKey::new(
            (x as i32 + self.min[0]) as u16,
            (y as i32 + self.min[1]) as u16,
            (z as i32 + self.min[2]) as u16,
        )
    }
}

/// The rare path of scan marking, kept out of line so that the DDA loop stays small.
#[cold]
#[inline(never)]
fn mark_overflow_free(overflow: &mut KeyMap, key: OcTreeKey) {
    overflow.entry(pack(key)).or_insert(false);
}

#[inline]
fn key_of(conv: &KeyConverter, p: [f32; 3]) -> Option<OcTreeKey> {
    conv.coord_to_key(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]))
}

/// `|v|` as liboctomap's `Vector3::norm`: the squares summed in `float`, the root in `double`.
#[inline]
fn norm_f32(v: [f32; 3]) -> f64 {
    f64::from(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

#[inline]
fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// Where the ray of `point` ends and whether its end voxel is a hit (liboctomap's max-range rule).
#[inline]
fn ray_end(origin: [f32; 3], point: [f32; 3], max_range: f64) -> ([f32; 3], bool) {
    let d = sub(point, origin);
    let norm = norm_f32(d);
    if max_range < 0.0 || norm <= max_range {
        (point, true)
    } else {
        // (p - o).normalized(): divide by (float) |p - o|, then o + dir * (float) max_range.
        let len = norm as f32;
        let dir = [d[0] / len, d[1] / len, d[2] / len];
        let r = max_range as f32;
        (
            [
                origin[0] + dir[0] * r,
                origin[1] + dir[1] * r,
                origin[2] + dir[2] * r,
            ],
            false,
        )
    }
}

/// The 3D-DDA of liboctomap's `computeRayKeys` from key `key_origin` (containing `origin`) to
/// `key_end` (containing `end`): calls `visit` for each voxel on the way, origin voxel included,
/// end voxel excluded.
#[inline(always)]
pub(crate) fn trace_ray(
    conv: &KeyConverter,
    origin: [f32; 3],
    end: [f32; 3],
    key_origin: OcTreeKey,
    key_end: OcTreeKey,
    mut visit: impl FnMut(OcTreeKey),
) {
    if key_origin == key_end {
        return;
    }
    visit(key_origin);
    let d = sub(end, origin);
    let length = norm_f32(d) as f32;
    let dir = [d[0] / length, d[1] / length, d[2] / length];
    let res = conv.resolution();
    let mut step = [0i32; 3];
    let mut t_max = [f64::MAX; 3];
    let mut t_delta = [f64::MAX; 3];
    let current = key_origin;
    for i in 0..3 {
        step[i] = if dir[i] > 0.0 {
            1
        } else if dir[i] < 0.0 {
            -1
        } else {
            0
        };
        if step[i] != 0 {
            let mut border = conv.key_to_coord_1d(current.0[i]);
            border += f64::from((f64::from(step[i]) * res * 0.5) as f32);
            t_max[i] = (border - f64::from(origin[i])) / f64::from(dir[i]);
            t_delta[i] = res / f64::from(dir[i].abs());
        }
    }
    let length = f64::from(length);
    // The walk in scalars (not arrays indexed by the axis), so that it stays in registers.
    let [mut k0, mut k1, mut k2] = current.0;
    let [e0, e1, e2] = key_end.0;
    let [s0, s1, s2] = step.map(|s| s as u16);
    let [mut t0, mut t1, mut t2] = t_max;
    let [d0, d1, d2] = t_delta;
    loop {
        // Advance along the axis of the smallest t_max (ties as liboctomap breaks them).
        if t0 < t1 {
            if t0 < t2 {
                k0 = k0.wrapping_add(s0);
                t0 += d0;
            } else {
                k2 = k2.wrapping_add(s2);
                t2 += d2;
            }
        } else if t1 < t2 {
            k1 = k1.wrapping_add(s1);
            t1 += d1;
        } else {
            k2 = k2.wrapping_add(s2);
            t2 += d2;
        }
        if k0 == e0 && k1 == e1 && k2 == e2 {
            break;
        }
        // std::min(std::min(t0, t1), t2): the ray length travelled to the current voxel's exit.
        let t01 = if t1 < t0 { t1 } else { t0 };
        let dist = if t2 < t01 { t2 } else { t01 };
        if dist > length {
            break;
        }
        visit(OcTreeKey([k0, k1, k2]));
    }
}

impl OcTree {
    /// The voxels a ray from `origin` to `end` passes through (origin voxel included, end voxel
    /// excluded), or `None` if either point is outside the tree (liboctomap's `computeRayKeys`).
    pub fn compute_ray_keys(
        &self,
        origin: Point3<f32>,
        end: Point3<f32>,
    ) -> Option<Vec<OcTreeKey>> {
        let (o, e) = ([origin.x, origin.y, origin.z], [end.x, end.y, end.z]);
        let ko = key_of(&self.conv, o)?;
        let ke = key_of(&self.conv, e)?;
        let mut keys = Vec::new();
        trace_ray(&self.conv, o, e, ko, ke, |k| keys.push(k));
        Some(keys)
    }

    /// Integrates one scan taken from `sensor_origin` (both in the tree's frame), like
    /// liboctomap's `insertPointCloud(scan, origin, max_range)` (non-lazy, not discretised).
    ///
    /// `max_range`: `None` (or a negative value) for unlimited range. Points outside the tree
    /// or not finite are skipped and counted in [`ScanStats::skipped`].
    pub fn insert_scan(
        &mut self,
        points: &[Point3<f32>],
        sensor_origin: Point3<f32>,
        max_range: Option<f64>,
    ) -> ScanStats {
        let max_range = max_range.unwrap_or(-1.0);
        let origin = [sensor_origin.x, sensor_origin.y, sensor_origin.z];
        let key_origin = key_of(&self.conv, origin);
        let mut stats = ScanStats {
            points: points.len(),
            ..Default::default()
        };

        // Pass 1: bounding box of all ray ends (and the origin) in key space.
        let mut lo = [i32::MAX; 3];
        let mut hi = [i32::MIN; 3];
        let mut grow = |k: OcTreeKey| {
            for i in 0..3 {
                lo[i] = lo[i].min(i32::from(k.0[i]));
                hi[i] = hi[i].max(i32::from(k.0[i]));
            }
        };
        if let Some(k) = key_origin {
            grow(k);
        }
        for p in points {
            let (end, _) = ray_end(origin, [p.x, p.y, p.z], max_range);
            if let Some(k) = key_of(&self.conv, end) {
                grow(k);
            }
        }
        if lo[0] > hi[0] {
            stats.skipped = points.len();
            return stats;
        }
        let dims = [0, 1, 2].map(|i| (hi[i] - lo[i] + 1 + 2 * PAD) as usize);
        let volume = dims[0].saturating_mul(dims[1]).saturating_mul(dims[2]);
        let dense = (volume <= DENSE_LIMIT).then(|| DenseBox {
            min: [0, 1, 2].map(|i| lo[i] - PAD),
            dims,
        });

        let mut scratch = std::mem::take(&mut self.scratch);
        let words = dense.map_or(0, |_| volume.div_ceil(64));
        scratch.free.clear();
        scratch.free.resize(words, 0);
        scratch.occupied.clear();
        scratch.occupied.resize(words, 0);
        scratch.overflow.clear();

        // Pass 2: trace the rays and mark free / occupied voxels.
        {
            let ScanScratch {
                free,
                occupied,
                overflow,
            } = &mut scratch;
            // Without a dense box every key goes to the hash set (an empty box holds nothing).
            let bitmap_box = dense.unwrap_or(DenseBox {
                min: [0; 3],
                dims: [0; 3],
            });
            let mut mark_free = |k: OcTreeKey| match bitmap_box.index(k) {
                Some(i) => free[i >> 6] |= 1u64 << (i & 63),
                None => mark_overflow_free(overflow, k),
            };
            let mut hits: Vec<OcTreeKey> = Vec::new();
            for p in points {
                let point = [p.x, p.y, p.z];
                let (end, hit) = ray_end(origin, point, max_range);
                let key_end = key_of(&self.conv, end);
                if !hit {
                    stats.truncated += 1;
                }
                if let (Some(ko), Some(ke)) = (key_origin, key_end) {
                    trace_ray(&self.conv, origin, end, ko, ke, &mut mark_free);
                    stats.rays += 1;
                } else {
                    stats.skipped += 1;
                }
                if hit {
                    if let Some(ke) = key_end {
                        hits.push(ke);
                    }
                }
            }
            for k in hits {
                match dense.and_then(|b| b.index(k)) {
                    Some(i) => occupied[i >> 6] |= 1u64 << (i & 63),
                    None => {
                        overflow.insert(pack(k), true);
                    }
                }
            }
        }

        // Pass 3: one update per voxel, occupied winning over free.
        let (hit, miss) = (self.lo.hit, self.lo.miss);
        if let Some(b) = dense {
            for w in 0..words {
                let occ = scratch.occupied[w];
                let fr = scratch.free[w] & !occ;
                if occ == 0 && fr == 0 {
                    continue;
                }
                let mut bits = occ;
                while bits != 0 {
                    let i = (w << 6) | bits.trailing_zeros() as usize;
                    bits &= bits - 1;
                    self.update_key(b.key(i), hit);
                    stats.occupied_cells += 1;
                }
                let mut bits = fr;
                while bits != 0 {
                    let i = (w << 6) | bits.trailing_zeros() as usize;
                    bits &= bits - 1;
                    self.update_key(b.key(i), miss);
                    stats.free_cells += 1;
                }
            }
        }
        for (&k, &occupied) in &scratch.overflow {
            if occupied {
                self.update_key(unpack(k), hit);
                stats.occupied_cells += 1;
            } else {
                self.update_key(unpack(k), miss);
                stats.free_cells += 1;
            }
        }
        self.scratch = scratch;
        stats
    }

    /// Like liboctomap's `insertPointCloud(..., discretize = true)`: end points falling into
    /// the same voxel are merged first, each voxel's ray then ends at the voxel centre. Fewer
    /// rays for dense clouds, at the price of end-point precision. (Points outside the tree
    /// are skipped; liboctomap would wrap their keys around.)
    pub fn insert_scan_discretized(
        &mut self,
        points: &[Point3<f32>],
        sensor_origin: Point3<f32>,
        max_range: Option<f64>,
    ) -> ScanStats {
        let mut seen: std::collections::HashSet<u64, BuildHasherDefault<KeyHasher>> =
            Default::default();
        let mut centers = Vec::new();
        let mut outside = 0;
        for p in points {
            match key_of(&self.conv, [p.x, p.y, p.z]) {
                Some(k) => {
                    if seen.insert(pack(k)) {
                        let c = [0, 1, 2].map(|i| self.conv.key_to_coord_1d(k.0[i]) as f32);
                        centers.push(Point3::new(c[0], c[1], c[2]));
                    }
                }
                None => outside += 1,
            }
        }
        let mut stats = self.insert_scan(&centers, sensor_origin, max_range);
        stats.points = points.len();
        stats.skipped += outside;
        stats
    }

    /// Integrates a scan given in the sensor frame: each point is mapped by `world_from_sensor`
    /// (in `f64`, then rounded to `f32`) and the sensor origin is the pose's translation.
    /// (liboctomap's `insertPointCloud(scan, origin, frame_origin)` transforms in `float`, so
    /// border cells may differ from it; [`OcTree::insert_scan`] on pre-transformed points is
    /// the bit-identical path.)
    pub fn insert_scan_from_pose(
        &mut self,
        points_in_sensor: &[Point3<f32>],
        world_from_sensor: &nalgebra::Isometry3<f64>,
        max_range: Option<f64>,
    ) -> ScanStats {
        let world: Vec<Point3<f32>> = points_in_sensor
            .iter()
            .map(|p| (world_from_sensor * p.cast::<f64>()).cast::<f32>())
            .collect();
        let origin = Point3::from(world_from_sensor.translation.vector).cast::<f32>();
        self.insert_scan(&world, origin, max_range)
    }

    /// [`OcTree::insert_scan`] for `f64` points (rounded to `f32` first, as liboctomap does).
    pub fn insert_scan_f64(
        &mut self,
        points: &[Point3<f64>],
        sensor_origin: Point3<f64>,
        max_range: Option<f64>,
    ) -> ScanStats {
        let pts: Vec<Point3<f32>> = points.iter().map(|p| p.cast::<f32>()).collect();
        self.insert_scan(&pts, sensor_origin.cast::<f32>(), max_range)
    }

    /// Integrates one ray immediately, without the per-scan de-duplication (liboctomap's
    /// `insertRay`): free voxels along it, the end voxel occupied unless the ray is longer than
    /// `max_range`. Returns false when the origin or end is outside the tree.
    pub fn insert_ray(
        &mut self,
        origin: Point3<f32>,
        end: Point3<f32>,
        max_range: Option<f64>,
    ) -> bool {
        let o = [origin.x, origin.y, origin.z];
        let p = [end.x, end.y, end.z];
        let max_range = max_range.unwrap_or(-1.0);
        let truncated = max_range > 0.0 && norm_f32(sub(p, o)) > max_range;
        let (e, hit) = if truncated {
            ray_end(o, p, max_range)
        } else {
            (p, true)
        };
        let (Some(ko), Some(ke)) = (key_of(&self.conv, o), key_of(&self.conv, e)) else {
            return false;
        };
        let mut keys = Vec::new();
        trace_ray(&self.conv, o, e, ko, ke, |k| keys.push(k));
        let miss = self.lo.miss;
        for k in keys {
            self.update_key(k, miss);
        }
        if hit {
            let h = self.lo.hit;
            self.update_key(ke, h);
        }
        true
    }

    /// Integrates a coloured scan: [`OcTree::insert_scan`], then each point's colour blended into
    /// its voxel (`ColorOcTree::integrateNodeColor`), then the inner nodes' colours refreshed
    /// (`updateInnerOccupancy`). Needs a tree made with [`OcTree::with_color`]; `colors` pairs
    /// with `points` (extra entries on either side are ignored).
    pub fn insert_colored_scan(
        &mut self,
        points: &[Point3<f32>],
        colors: &[crate::Color],
        sensor_origin: Point3<f32>,
        max_range: Option<f64>,
    ) -> ScanStats {
        let stats = self.insert_scan(points, sensor_origin, max_range);
        if self.colors.is_some() {
            for (p, c) in points.iter().zip(colors) {
                self.integrate_color(
                    Point3::new(f64::from(p.x), f64::from(p.y), f64::from(p.z)),
                    *c,
                );
            }
            self.update_inner_occupancy();
        }
        stats
    }

    /// Blends `color` into the leaf containing the point (`integrateNodeColor`); false when the
    /// tree has no colour or the cell is unknown.
    pub fn integrate_color(&mut self, point: Point3<f64>, color: crate::Color) -> bool {
        let Some(key) = self.conv.coord_to_key(point.x, point.y, point.z) else {
            return false;
        };
        let Some((node, _)) = self.search_node(key) else {
            return false;
        };
        let p = crate::params::probability(f64::from(self.nodes[node as usize].log_odds));
        match &mut self.colors {
            Some(colors) => {
                colors[node as usize] = colors[node as usize].integrate(color, p);
                true
            }
            None => false,
        }
    }

    /// Sets the colour of the leaf containing the point (`setNodeColor`).
    pub fn set_color(&mut self, point: Point3<f64>, color: crate::Color) -> bool {
        let Some(key) = self.conv.coord_to_key(point.x, point.y, point.z) else {
            return false;
        };
        let Some((node, _)) = self.search_node(key) else {
            return false;
        };
        match &mut self.colors {
            Some(colors) => {
                colors[node as usize] = color;
                true
            }
            None => false,
        }
    }

    /// Casts a ray from `origin` along `direction` until it meets an occupied voxel
    /// (liboctomap's `castRay`; coordinates rounded to `f32` as there). Unknown voxels stop the
    /// ray unless `ignore_unknown`; `max_range` (metres, `None` = unlimited) bounds the search.
    pub fn cast_ray(
        &self,
        origin: Point3<f64>,
        direction: Vector3<f64>,
        ignore_unknown: bool,
        max_range: Option<f64>,
    ) -> RayCast {
        let o = [origin.x as f32, origin.y as f32, origin.z as f32];
        let Some(mut current) = key_of(&self.conv, o) else {
            return RayCast::OutOfBounds;
        };
        let center = |k: OcTreeKey| {
            let c = [0, 1, 2].map(|i| f64::from(self.conv.key_to_coord_1d(k.0[i]) as f32));
            Point3::new(c[0], c[1], c[2])
        };
        match self.search_key(current) {
            Some(l) if self.is_occupied_log_odds(l) => return RayCast::Hit(center(current)),
            None if !ignore_unknown => return RayCast::Unknown(center(current)),
            _ => {}
        }
        let mut d = [direction.x as f32, direction.y as f32, direction.z as f32];
        let len = norm_f32(d);
        if len > 0.0 {
            let l = len as f32;
            d = [d[0] / l, d[1] / l, d[2] / l];
        }
        let res = self.conv.resolution();
        let mut step = [0i32; 3];
        let mut t_max = [f64::MAX; 3];
        let mut t_delta = [f64::MAX; 3];
        for i in 0..3 {
            step[i] = if d[i] > 0.0 {
                1
            } else if d[i] < 0.0 {
                -1
            } else {
                0
            };
            if step[i] != 0 {
                let border =
                    self.conv.key_to_coord_1d(current.0[i]) + f64::from(step[i]) * res * 0.5;
                t_max[i] = (border - f64::from(o[i])) / f64::from(d[i]);
                t_delta[i] = res / f64::from(d[i].abs());
            }
        }
        if step == [0, 0, 0] {
            return RayCast::OutOfBounds;
        }
        let max_range = max_range.unwrap_or(-1.0);
        let max_range_sq = max_range * max_range;
        loop {
            let dim = if t_max[0] < t_max[1] {
                if t_max[0] < t_max[2] {
                    0
                } else {
                    2
                }
            } else if t_max[1] < t_max[2] {
                1
            } else {
                2
            };
            if (step[dim] < 0 && current.0[dim] == 0)
                || (step[dim] > 0 && current.0[dim] == u16::MAX)
            {
                return RayCast::OutOfBounds;
            }
            current.0[dim] = current.0[dim].wrapping_add(step[dim] as u16);
            t_max[dim] += t_delta[dim];
            let end = [0, 1, 2].map(|i| self.conv.key_to_coord_1d(current.0[i]) as f32);
            let end_point = Point3::new(f64::from(end[0]), f64::from(end[1]), f64::from(end[2]));
            if max_range > 0.0 {
                let mut dist_sq = 0.0f64;
                for j in 0..3 {
                    dist_sq += f64::from((end[j] - o[j]) * (end[j] - o[j]));
                }
                if dist_sq > max_range_sq {
                    return RayCast::MaxRange(end_point);
                }
            }
            match self.search_key(current) {
                Some(l) if self.is_occupied_log_odds(l) => return RayCast::Hit(end_point),
                None if !ignore_unknown => return RayCast::Unknown(end_point),
                _ => {}
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_aligned_ray_visits_every_voxel_once() {
        let tree = OcTree::new(0.1).expect("tree");
        let keys = tree
            .compute_ray_keys(Point3::new(0.05, 0.05, 0.05), Point3::new(1.05, 0.05, 0.05))
            .expect("in bounds");
        // Voxels x = 0.05 .. 0.95: 10 voxels, end voxel (1.05) excluded.
        assert_eq!(keys.len(), 10);
        for (i, k) in keys.iter().enumerate() {
            assert_eq!(*k, OcTreeKey::new(32768 + i as u16, 32768, 32768));
        }
    }

    #[test]
    fn diagonal_ray_steps_are_face_connected_and_monotone() {
        let tree = OcTree::new(0.05).expect("tree");
        let o = Point3::new(0.01f32, -0.02, 0.03);
        let e = Point3::new(1.3f32, 0.7, -0.9);
        let keys = tree.compute_ray_keys(o, e).expect("in bounds");
        let end = tree
            .keys()
            .coord_to_key(1.3f32 as f64, 0.7f32 as f64, -0.9f32 as f64)
            .expect("key");
        // Each step changes one axis by one voxel, towards the end.
        for w in keys.windows(2) {
            let diff: i32 = (0..3)
                .map(|i| (i32::from(w[1].0[i]) - i32::from(w[0].0[i])).abs())
                .sum();
            assert_eq!(diff, 1);
        }
        let last = keys.last().expect("non-empty");
        let to_end: i32 = (0..3)
            .map(|i| (i32::from(end.0[i]) - i32::from(last.0[i])).abs())
            .sum();
        assert_eq!(to_end, 1);
        // L1 voxel distance origin -> end, minus the end voxel itself.
        let start = keys[0];
        let l1: i32 = (0..3)
            .map(|i| (i32::from(end.0[i]) - i32::from(start.0[i])).abs())
            .sum();
        assert_eq!(keys.len() as i32, l1);
    }

    #[test]
    fn scan_updates_each_cell_once_and_occupied_wins() {
        let mut tree = OcTree::new(0.1).expect("tree");
        let lo = *tree.log_odds_params();
        let origin = Point3::new(0.05f32, 0.05, 0.05);
        // Two identical rays, and a third ending on a voxel the first ones cross.
        let pts = [
            Point3::new(1.05f32, 0.05, 0.05),
            Point3::new(1.05, 0.05, 0.05),
            Point3::new(0.55, 0.05, 0.05),
        ];
        let stats = tree.insert_scan(&pts, origin, None);
        assert_eq!(stats.rays, 3);
        assert_eq!(stats.occupied_cells, 2);
        assert_eq!(stats.free_cells, 9);
        assert_eq!(tree.search(Point3::new(1.05, 0.05, 0.05)), Some(lo.hit));
        assert_eq!(tree.search(Point3::new(0.55, 0.05, 0.05)), Some(lo.hit));
        assert_eq!(tree.search(Point3::new(0.25, 0.05, 0.05)), Some(lo.miss));
        assert_eq!(
            tree.occupancy(Point3::new(0.05, 1.05, 0.05)),
            crate::Occupancy::Unknown
        );
    }

    #[test]
    fn max_range_cuts_rays_without_marking_the_end() {
        let mut tree = OcTree::new(0.1).expect("tree");
        let stats = tree.insert_scan(
            &[Point3::new(2.05f32, 0.05, 0.05)],
            Point3::new(0.05, 0.05, 0.05),
            Some(1.0),
        );
        assert_eq!(stats.truncated, 1);
        assert_eq!(stats.occupied_cells, 0);
        // Cut at x = 1.05: voxels 0.05 .. 0.95 free, 1.05 onwards unknown.
        assert_eq!(stats.free_cells, 10);
        assert!(tree.search(Point3::new(1.55, 0.05, 0.05)).is_none());
        assert!(tree.search(Point3::new(0.95, 0.05, 0.05)).is_some());
    }

    #[test]
    fn scans_in_the_sensor_frame_are_moved_by_the_pose() {
        use nalgebra::{Isometry3, Translation3, UnitQuaternion};
        let pose = Isometry3::from_parts(
            Translation3::new(0.52, -0.31, 1.07),
            UnitQuaternion::from_euler_angles(0.1, -0.4, 0.7),
        );
        let local = [Point3::new(0.1f32, -0.2, 2.0), Point3::new(-0.5, 0.3, 1.5)];
        let mut a = OcTree::new(0.05).expect("tree");
        a.insert_scan_from_pose(&local, &pose, None);
        let world: Vec<Point3<f32>> = local
            .iter()
            .map(|p| (pose * p.cast::<f64>()).cast::<f32>())
            .collect();
        let mut b = OcTree::new(0.05).expect("tree");
        b.insert_scan(&world, Point3::new(0.52, -0.31, 1.07), None);
        assert_eq!(
            a.leaves().collect::<Vec<_>>(),
            b.leaves().collect::<Vec<_>>()
        );
        assert_eq!(
            a.occupancy((pose * Point3::new(0.1, -0.2, 2.0)).cast()),
            crate::Occupancy::Occupied
        );
    }

    #[test]
    fn non_finite_and_far_points_are_skipped() {
        let mut tree = OcTree::new(0.1).expect("tree");
        let pts = [
            Point3::new(f32::NAN, 0.0, 0.0),
            Point3::new(1e9, 0.0, 0.0),
            Point3::new(0.5, 0.5, 0.5),
        ];
        let stats = tree.insert_scan(&pts, Point3::origin(), None);
        assert_eq!(stats.skipped, 2);
        assert_eq!(stats.occupied_cells, 1);
    }

    #[test]
    fn hash_path_matches_dense_path() {
        // A scan whose bounding box exceeds the dense limit (rays 4 km long at 0.1 m) goes
        // through the hash set; the result must equal inserting the rays one by one with
        // occupied-wins de-duplication, which we check on the keys of a single long ray.
        let mut tree = OcTree::new(0.1).expect("tree");
        let far = [
            Point3::new(3000.05f32, 0.05, 0.05),
            Point3::new(0.05, 3000.05, 3000.05),
        ];
        let stats = tree.insert_scan(&far, Point3::new(0.05, 0.05, 0.05), None);
        assert_eq!(stats.occupied_cells, 2);
        let k1 = tree
            .compute_ray_keys(Point3::new(0.05, 0.05, 0.05), far[0])
            .expect("keys");
        let k2 = tree
            .compute_ray_keys(Point3::new(0.05, 0.05, 0.05), far[1])
            .expect("keys");
        let mut all: Vec<OcTreeKey> = k1.into_iter().chain(k2).collect();
        all.sort();
        all.dedup();
        assert_eq!(stats.free_cells, all.len());
    }

    #[test]
    fn cast_ray_finds_the_first_occupied_voxel() {
        let mut tree = OcTree::new(0.1).expect("tree");
        tree.insert_scan(
            &[Point3::new(1.05f32, 0.05, 0.05)],
            Point3::new(0.05, 0.05, 0.05),
            None,
        );
        let hit = tree.cast_ray(Point3::new(0.05, 0.05, 0.05), Vector3::x(), false, None);
        match hit {
            RayCast::Hit(p) => assert!((p.x - 1.05).abs() < 1e-6),
            other => panic!("expected a hit, got {other:?}"),
        }
        assert!(matches!(
            tree.cast_ray(Point3::new(0.05, 0.05, 0.05), -Vector3::x(), false, None),
            RayCast::Unknown(_)
        ));
        assert!(matches!(
            tree.cast_ray(
                Point3::new(0.05, 0.05, 0.05),
                Vector3::x(),
                false,
                Some(0.5)
            ),
            RayCast::MaxRange(_)
        ));
    }
}
