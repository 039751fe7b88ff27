//! Discrete addressing of octree cells, exactly as liboctomap 1.9 computes it.
//!
//! A tree of depth [`TREE_DEPTH`] = 16 covers `2^16` cells per axis, centred on the world origin.
//! A coordinate `c` (metres) maps to the key
//!
//! ```text
//! key(c) = floor(c * (1 / resolution)) + 32768        (valid when 0 <= key < 65536)
//! ```
//!
//! which is liboctomap's `coordToKey`: it multiplies by the precomputed `1 / resolution` (a
//! `double`) rather than dividing by the resolution, and the two differ by one cell for some
//! coordinates exactly on a cell border (e.g. `0.15 / 0.05` rounds below 3, `0.15 * 20` above),
//! so we multiply too. A key maps back to the centre of its cell:
//! `(key - 32768 + 0.5) * resolution`.

/// Number of levels below the root: leaves at depth 16 are `resolution` wide.
pub const TREE_DEPTH: u8 = 16;

/// Key of the cell whose lower corner is the world origin (`2^15`).
pub const TREE_MAX_VAL: u32 = 32768;

/// The address of a cell at the finest level (depth 16): one 16-bit index per axis.
///
/// Keys of coarser cells (pruned leaves at depth `d < 16`) are written with their lower
/// `16 - d` bits cleared, i.e. the key of the cell's lowest-corner voxel; see [`OcTreeKey::at_depth`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
pub struct OcTreeKey(pub [u16; 3]);

impl OcTreeKey {
    /// A key from its three components.
    pub const fn new(x: u16, y: u16, z: u16) -> Self {
        Self([x, y, z])
    }

    /// The index (0..8) of the child containing this key below a node whose children are
    /// selected by key bit `bit` (`bit = 15 - level` when descending from the root at level 0):
    /// x contributes 1, y 2, z 4, as in liboctomap's `computeChildIdx`.
    #[inline]
    pub fn child_index(&self, bit: u32) -> usize {
        let k = &self.0;
        (((k[0] >> bit) & 1) | (((k[1] >> bit) & 1) << 1) | (((k[2] >> bit) & 1) << 2)) as usize
    }

    /// This key with the lower `16 - depth` bits cleared: the lowest-corner voxel of the
    /// depth-`depth` cell containing it.
    #[inline]
    pub fn at_depth(&self, depth: u8) -> Self {
        let shift = u32::from(TREE_DEPTH.saturating_sub(depth));
        let mask: u16 = if shift >= 16 { 0 } else { u16::MAX << shift };
        Self([self.0[0] & mask, self.0[1] & mask, self.0[2] & mask])
    }

    /// Converts the key of a cell's centre at `depth` (what liboctomap's iterators report) to
    /// this crate's lowest-corner convention.
    pub fn from_center_key(center: [u16; 3], depth: u8) -> Self {
        Self(center).at_depth(depth)
    }
}

/// Key conversions for one resolution (liboctomap's `coordToKey` / `keyToCoord`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeyConverter {
    resolution: f64,
    resolution_factor: f64,
}

impl KeyConverter {
    /// Conversions for cells `resolution` metres wide (must be finite and > 0; checked by the tree).
    pub fn new(resolution: f64) -> Self {
        Self {
            resolution,
            resolution_factor: 1.0 / resolution,
        }
    }

    /// Leaf size in metres.
    #[inline]
    pub fn resolution(&self) -> f64 {
        self.resolution
    }

    /// The key index of one coordinate, `None` outside the tree (or for NaN / infinity).
    #[inline]
    pub fn coord_to_key_1d(&self, coordinate: f64) -> Option<u16> {
        let scaled = (self.resolution_factor * coordinate).floor();
        // The negated range check also rejects NaN.
        let half = f64::from(TREE_MAX_VAL);
        if !(scaled >= -half && scaled < half) {
            return None;
        }
        Some((scaled as i32 + TREE_MAX_VAL as i32) as u16)
    }

    /// The key of the voxel containing `(x, y, z)`, `None` outside the tree.
    #[inline]
    pub fn coord_to_key(&self, x: f64, y: f64, z: f64) -> Option<OcTreeKey> {
        Some(OcTreeKey([
            self.coord_to_key_1d(x)?,
            self.coord_to_key_1d(y)?,
            self.coord_to_key_1d(z)?,
        ]))
    }

    /// The centre of voxel index `key` along one axis (depth 16).
    #[inline]
    pub fn key_to_coord_1d(&self, key: u16) -> f64 {
        (f64::from(i32::from(key) - TREE_MAX_VAL as i32) + 0.5) * self.resolution
    }

    /// The centre of the depth-`depth` cell containing key index `key` along one axis
    /// (liboctomap's `keyToCoord(key, depth)`; the root, depth 0, is centred on 0).
    pub fn key_to_coord_1d_at_depth(&self, key: u16, depth: u8) -> f64 {
        if depth == 0 {
            0.0
        } else if depth >= TREE_DEPTH {
            self.key_to_coord_1d(key)
        } else {
            let cells = f64::from(1u32 << (TREE_DEPTH - depth));
            (((f64::from(key) - f64::from(TREE_MAX_VAL)) / cells).floor() + 0.5)
                * self.node_size(depth)
        }
    }

    /// The centre of the depth-`depth` cell containing `key`.
    pub fn key_to_coord(&self, key: OcTreeKey, depth: u8) -> [f64; 3] {
        [
            self.key_to_coord_1d_at_depth(key.0[0], depth),
            self.key_to_coord_1d_at_depth(key.0[1], depth),
            self.key_to_coord_1d_at_depth(key.0[2], depth),
        ]
    }

    /// Edge length of a cell at `depth`: `resolution * 2^(16 - depth)`.
    #[inline]
    pub fn node_size(&self, depth: u8) -> f64 {
        self.resolution * f64::from(1u32 << TREE_DEPTH.saturating_sub(depth))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_follow_floor_of_scaled_coordinate() {
        let k = KeyConverter::new(0.05);
        assert_eq!(k.coord_to_key_1d(0.0), Some(32768));
        assert_eq!(k.coord_to_key_1d(0.049), Some(32768));
        assert_eq!(k.coord_to_key_1d(-0.001), Some(32767));
        assert_eq!(k.coord_to_key_1d(1.0), Some(32768 + 20));
        // liboctomap multiplies by 1/res: 0.15 * 20 = 3.0000000000000004 -> 3 (0.15 / 0.05 would give 2).
        assert_eq!(k.coord_to_key_1d(0.15), Some(32768 + 3));
        assert_eq!(k.coord_to_key_1d(f64::NAN), None);
        assert_eq!(k.coord_to_key_1d(1e300), None);
        // The tree spans [-32768, 32768) cells.
        assert_eq!(k.coord_to_key_1d(-32768.0 * 0.05), Some(0));
        assert_eq!(k.coord_to_key_1d(32768.0 * 0.05), None);
    }

    #[test]
    fn centres_and_sizes() {
        let k = KeyConverter::new(0.1);
        assert!((k.key_to_coord_1d(32768) - 0.05).abs() < 1e-15);
        assert!((k.key_to_coord_1d(32767) + 0.05).abs() < 1e-15);
        assert!((k.node_size(15) - 0.2).abs() < 1e-15);
        // A depth-15 cell holding keys 32768 and 32769 is centred at 0.1.
        assert!((k.key_to_coord_1d_at_depth(32769, 15) - 0.1).abs() < 1e-15);
        assert_eq!(
            OcTreeKey::new(32769, 7, 65535).at_depth(15),
            OcTreeKey::new(32768, 6, 65534)
        );
    }

    #[test]
    fn child_index_bits() {
        let key = OcTreeKey::new(0b1, 0b0, 0b1);
        assert_eq!(key.child_index(0), 1 + 4);
        assert_eq!(OcTreeKey::new(0, 2, 0).child_index(1), 2);
    }
}
