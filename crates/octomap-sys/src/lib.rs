#![doc = include_str!("../README.md")]

use std::ffi::CString;
use std::fmt;
use std::path::Path;

/// The raw C ABI of the shim (`shim/octomap_shim.cpp`). Prefer the safe [`OcTree`] wrapper.
#[allow(missing_docs)]
pub mod ffi {
    use std::os::raw::{c_char, c_int};

    /// Opaque handle to a liboctomap `OcTree` or `ColorOcTree`.
    #[repr(C)]
    pub struct OmTree {
        _private: [u8; 0],
    }

    extern "C" {
        pub fn om_tree_new(resolution: f64, with_color: c_int) -> *mut OmTree;
        pub fn om_tree_free(tree: *mut OmTree);
        pub fn om_tree_is_color(tree: *const OmTree) -> c_int;
        pub fn om_tree_set_params(
            tree: *mut OmTree,
            prob_hit: f64,
            prob_miss: f64,
            clamp_min: f64,
            clamp_max: f64,
            occupancy_threshold: f64,
        );
        pub fn om_tree_log_odds_params(tree: *const OmTree, out5: *mut f32);
        pub fn om_tree_resolution(tree: *const OmTree) -> f64;
        pub fn om_tree_insert_point_cloud(
            tree: *mut OmTree,
            xyz: *const f32,
            n: usize,
            ox: f32,
            oy: f32,
            oz: f32,
            max_range: f64,
            lazy_eval: c_int,
            discretize: c_int,
        ) -> c_int;
        pub fn om_tree_update_node(
            tree: *mut OmTree,
            x: f64,
            y: f64,
            z: f64,
            occupied: c_int,
        ) -> c_int;
        pub fn om_tree_search(
            tree: *const OmTree,
            x: f64,
            y: f64,
            z: f64,
            log_odds: *mut f32,
        ) -> c_int;
        pub fn om_tree_size(tree: *const OmTree) -> usize;
        pub fn om_tree_num_leaves(tree: *const OmTree) -> usize;
        pub fn om_tree_memory_usage(tree: *const OmTree) -> usize;
        pub fn om_tree_memory_usage_node(tree: *const OmTree) -> usize;
        pub fn om_tree_prune(tree: *mut OmTree);
        pub fn om_tree_to_max_likelihood(tree: *mut OmTree);
        pub fn om_tree_update_inner_occupancy(tree: *mut OmTree);
        pub fn om_tree_leaves(
            tree: *const OmTree,
            keys: *mut u16,
            depths: *mut u8,
            log_odds: *mut f32,
            rgb: *mut u8,
            capacity: usize,
        ) -> usize;
        pub fn om_tree_metric_bounds(tree: *const OmTree, min3: *mut f64, max3: *mut f64);
        pub fn om_tree_cast_ray(
            tree: *const OmTree,
            origin3: *const f32,
            direction3: *const f32,
            ignore_unknown: c_int,
            max_range: f64,
            end3: *mut f32,
        ) -> c_int;
        pub fn om_tree_integrate_color(
            tree: *mut OmTree,
            x: f64,
            y: f64,
            z: f64,
            r: u8,
            g: u8,
            b: u8,
        ) -> c_int;
        pub fn om_tree_set_color(
            tree: *mut OmTree,
            x: f64,
            y: f64,
            z: f64,
            r: u8,
            g: u8,
            b: u8,
        ) -> c_int;
        pub fn om_tree_write_binary_buffer(tree: *mut OmTree, len: *mut usize) -> *mut u8;
        pub fn om_tree_write_buffer(tree: *const OmTree, len: *mut usize) -> *mut u8;
        pub fn om_buffer_free(buffer: *mut u8);
        pub fn om_heap_in_use() -> usize;
        pub fn om_tree_read_binary_buffer(data: *const u8, len: usize) -> *mut OmTree;
        pub fn om_tree_read_buffer(data: *const u8, len: usize) -> *mut OmTree;
        pub fn om_tree_write_binary_file(tree: *mut OmTree, path: *const c_char) -> c_int;
        pub fn om_tree_write_file(tree: *const OmTree, path: *const c_char) -> c_int;
        pub fn om_tree_read_binary_file(path: *const c_char) -> *mut OmTree;
        pub fn om_tree_read_file(path: *const c_char) -> *mut OmTree;
    }
}

/// What went wrong in a call into liboctomap.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Error {
    /// liboctomap could not allocate a tree (or threw).
    Create,
    /// liboctomap rejected a file or buffer (its own message goes to stderr).
    Read(String),
    /// liboctomap failed to write a file or buffer.
    Write(String),
    /// A path contained an interior NUL byte.
    Path(String),
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Create => write!(f, "liboctomap could not create a tree"),
            Error::Read(what) => write!(f, "liboctomap could not read {what}"),
            Error::Write(what) => write!(f, "liboctomap could not write {what}"),
            Error::Path(p) => write!(f, "path {p:?} contains a NUL byte"),
        }
    }
}

impl std::error::Error for Error {}

/// One leaf as liboctomap's leaf iterator reports it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Leaf {
    /// The iterator's key: the key of the leaf's centre at its depth (for depth 16, the voxel key).
    pub key: [u16; 3],
    /// Depth of the leaf (16 = finest resolution, smaller = pruned, larger cell).
    pub depth: u8,
    /// Log-odds occupancy.
    pub log_odds: f32,
    /// Colour (ColorOcTree only; white = unset, as in liboctomap).
    pub rgb: Option<[u8; 3]>,
}

/// Log-odds parameters exactly as liboctomap stores them (single precision).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogOddsParams {
    /// `logodds(prob_hit)`.
    pub hit: f32,
    /// `logodds(prob_miss)`.
    pub miss: f32,
    /// Lower clamping bound in log-odds.
    pub clamp_min: f32,
    /// Upper clamping bound in log-odds.
    pub clamp_max: f32,
    /// Occupancy threshold in log-odds.
    pub threshold: f32,
}

/// Bytes the process currently holds from glibc's `malloc` (`mallinfo2()`: arena chunks in use
/// plus mmap'ed blocks). The difference around building a tree is its real heap cost,
/// allocator overhead included.
pub fn heap_in_use() -> usize {
    // SAFETY: mallinfo2 only reads allocator statistics.
    unsafe { ffi::om_heap_in_use() }
}

/// An owned liboctomap `octomap::OcTree` (or `ColorOcTree`).
pub struct OcTree {
    raw: *mut ffi::OmTree,
}

// SAFETY: the handle owns its tree exclusively; liboctomap trees have no thread affinity.
unsafe impl Send for OcTree {}

impl Drop for OcTree {
    fn drop(&mut self) {
        // SAFETY: `raw` came from the shim and is freed exactly once.
        unsafe { ffi::om_tree_free(self.raw) }
    }
}

impl fmt::Debug for OcTree {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("OcTree")
            .field("resolution", &self.resolution())
            .field("size", &self.size())
            .field("color", &self.is_color())
            .finish()
    }
}

fn c_path(path: &Path) -> Result<CString, Error> {
    CString::new(path.to_string_lossy().as_bytes())
        .map_err(|_| Error::Path(path.display().to_string()))
}

impl OcTree {
    fn from_raw(raw: *mut ffi::OmTree, what: &str) -> Result<Self, Error> {
        if raw.is_null() {
            Err(Error::Read(what.to_string()))
        } else {
            Ok(Self { raw })
        }
    }

    /// A new empty `octomap::OcTree` with liboctomap's default parameters.
    pub fn new(resolution: f64) -> Result<Self, Error> {
        // SAFETY: plain constructor call.
        let raw = unsafe { ffi::om_tree_new(resolution, 0) };
        Self::from_raw(raw, "").map_err(|_| Error::Create)
    }

    /// A new empty `octomap::ColorOcTree`.
    pub fn new_color(resolution: f64) -> Result<Self, Error> {
        // SAFETY: plain constructor call.
        let raw = unsafe { ffi::om_tree_new(resolution, 1) };
        Self::from_raw(raw, "").map_err(|_| Error::Create)
    }

    /// Whether this is a `ColorOcTree`.
    pub fn is_color(&self) -> bool {
        // SAFETY: valid handle.
        unsafe { ffi::om_tree_is_color(self.raw) != 0 }
    }

    /// Sets the sensor model and clamping (probabilities, converted to log-odds by liboctomap).
    pub fn set_params(
        &mut self,
        prob_hit: f64,
        prob_miss: f64,
        clamp_min: f64,
        clamp_max: f64,
        threshold: f64,
    ) {
        // SAFETY: valid handle.
        unsafe {
            ffi::om_tree_set_params(
                self.raw, prob_hit, prob_miss, clamp_min, clamp_max, threshold,
            )
        }
    }

    /// The log-odds parameters as liboctomap stores them.
    pub fn log_odds_params(&self) -> LogOddsParams {
        let mut out = [0.0f32; 5];
        // SAFETY: `out` has room for the 5 values written.
        unsafe { ffi::om_tree_log_odds_params(self.raw, out.as_mut_ptr()) };
        LogOddsParams {
            hit: out[0],
            miss: out[1],
            clamp_min: out[2],
            clamp_max: out[3],
            threshold: out[4],
        }
    }

    /// Leaf size in metres.
    pub fn resolution(&self) -> f64 {
        // SAFETY: valid handle.
        unsafe { ffi::om_tree_resolution(self.raw) }
    }

    /// `insertPointCloud(cloud, origin, max_range, lazy_eval, discretize)`; `max_range < 0` is
    /// unlimited. Returns false if liboctomap threw.
    pub fn insert_point_cloud(
        &mut self,
        points: &[[f32; 3]],
        origin: [f32; 3],
        max_range: f64,
        lazy_eval: bool,
        discretize: bool,
    ) -> bool {
        // SAFETY: `points` is a contiguous array of 3 floats per point.
        unsafe {
            ffi::om_tree_insert_point_cloud(
                self.raw,
                points.as_ptr().cast::<f32>(),
                points.len(),
                origin[0],
                origin[1],
                origin[2],
                max_range,
                i32::from(lazy_eval),
                i32::from(discretize),
            ) != 0
        }
    }

    /// `updateNode(x, y, z, occupied)`; false when the point is outside the tree.
    pub fn update_node(&mut self, x: f64, y: f64, z: f64, occupied: bool) -> bool {
        // SAFETY: valid handle.
        unsafe { ffi::om_tree_update_node(self.raw, x, y, z, i32::from(occupied)) != 0 }
    }

    /// `search(x, y, z)`: the log-odds of the leaf containing the point, `None` if unknown.
    pub fn search(&self, x: f64, y: f64, z: f64) -> Option<f32> {
        let mut value = 0.0f32;
        // SAFETY: valid handle and out-pointer.
        let found = unsafe { ffi::om_tree_search(self.raw, x, y, z, &mut value) };
        (found != 0).then_some(value)
    }

    /// Number of nodes (inner and leaves).
    pub fn size(&self) -> usize {
        // SAFETY: valid handle.
        unsafe { ffi::om_tree_size(self.raw) }
    }

    /// Number of leaves.
    pub fn num_leaves(&self) -> usize {
        // SAFETY: valid handle.
        unsafe { ffi::om_tree_num_leaves(self.raw) }
    }

    /// liboctomap's own `memoryUsage()` estimate in bytes (without allocator overhead).
    pub fn memory_usage(&self) -> usize {
        // SAFETY: valid handle.
        unsafe { ffi::om_tree_memory_usage(self.raw) }
    }

    /// `sizeof(NODE)` as liboctomap reports it.
    pub fn memory_usage_node(&self) -> usize {
        // SAFETY: valid handle.
        unsafe { ffi::om_tree_memory_usage_node(self.raw) }
    }

    /// `prune()`.
    pub fn prune(&mut self) {
        // SAFETY: valid handle.
        unsafe { ffi::om_tree_prune(self.raw) }
    }

    /// `toMaxLikelihood()`.
    pub fn to_max_likelihood(&mut self) {
        // SAFETY: valid handle.
        unsafe { ffi::om_tree_to_max_likelihood(self.raw) }
    }

    /// `updateInnerOccupancy()` (for colour trees also the inner colours).
    pub fn update_inner_occupancy(&mut self) {
        // SAFETY: valid handle.
        unsafe { ffi::om_tree_update_inner_occupancy(self.raw) }
    }

    /// All leaves, in liboctomap's leaf-iterator order.
    pub fn leaves(&self) -> Vec<Leaf> {
        // SAFETY: a zero capacity writes nothing and returns the count.
        let n = unsafe {
            ffi::om_tree_leaves(
                self.raw,
                std::ptr::null_mut(),
                std::ptr::null_mut(),
                std::ptr::null_mut(),
                std::ptr::null_mut(),
                0,
            )
        };
        let mut keys = vec![0u16; 3 * n];
        let mut depths = vec![0u8; n];
        let mut log_odds = vec![0f32; n];
        let color = self.is_color();
        let mut rgb = vec![0u8; if color { 3 * n } else { 0 }];
        let rgb_ptr = if color {
            rgb.as_mut_ptr()
        } else {
            std::ptr::null_mut()
        };
        // SAFETY: every buffer holds `n` records; the tree was not modified since counting.
        let written = unsafe {
            ffi::om_tree_leaves(
                self.raw,
                keys.as_mut_ptr(),
                depths.as_mut_ptr(),
                log_odds.as_mut_ptr(),
                rgb_ptr,
                n,
            )
        };
        (0..written.min(n))
            .map(|i| Leaf {
                key: [keys[3 * i], keys[3 * i + 1], keys[3 * i + 2]],
                depth: depths[i],
                log_odds: log_odds[i],
                rgb: color.then(|| [rgb[3 * i], rgb[3 * i + 1], rgb[3 * i + 2]]),
            })
            .collect()
    }

    /// `getMetricMin` / `getMetricMax`.
    pub fn metric_bounds(&self) -> ([f64; 3], [f64; 3]) {
        let mut min = [0.0; 3];
        let mut max = [0.0; 3];
        // SAFETY: both out arrays hold 3 doubles.
        unsafe { ffi::om_tree_metric_bounds(self.raw, min.as_mut_ptr(), max.as_mut_ptr()) };
        (min, max)
    }

    /// `castRay(origin, direction, end, ignore_unknown, max_range)`: (hit, end).
    pub fn cast_ray(
        &self,
        origin: [f32; 3],
        direction: [f32; 3],
        ignore_unknown: bool,
        max_range: f64,
    ) -> (bool, [f32; 3]) {
        let mut end = [0.0f32; 3];
        // SAFETY: 3-element arrays as documented by the shim.
        let hit = unsafe {
            ffi::om_tree_cast_ray(
                self.raw,
                origin.as_ptr(),
                direction.as_ptr(),
                i32::from(ignore_unknown),
                max_range,
                end.as_mut_ptr(),
            )
        };
        (hit != 0, end)
    }

    /// `ColorOcTree::integrateNodeColor` at the cell containing the point.
    pub fn integrate_color(&mut self, x: f64, y: f64, z: f64, rgb: [u8; 3]) -> bool {
        // SAFETY: valid handle.
        unsafe { ffi::om_tree_integrate_color(self.raw, x, y, z, rgb[0], rgb[1], rgb[2]) != 0 }
    }

    /// `ColorOcTree::setNodeColor` at the cell containing the point.
    pub fn set_color(&mut self, x: f64, y: f64, z: f64, rgb: [u8; 3]) -> bool {
        // SAFETY: valid handle.
        unsafe { ffi::om_tree_set_color(self.raw, x, y, z, rgb[0], rgb[1], rgb[2]) != 0 }
    }

    fn take_buffer(ptr: *mut u8, len: usize, what: &str) -> Result<Vec<u8>, Error> {
        if ptr.is_null() {
            return Err(Error::Write(what.to_string()));
        }
        // SAFETY: the shim returned `len` initialised bytes at `ptr`, freed right after copying.
        let bytes = unsafe { std::slice::from_raw_parts(ptr, len) }.to_vec();
        // SAFETY: `ptr` came from the shim's malloc.
        unsafe { ffi::om_buffer_free(ptr) };
        Ok(bytes)
    }

    /// `writeBinary` to memory (.bt; converts this tree to max-likelihood and prunes it first,
    /// as liboctomap does).
    pub fn write_binary_bytes(&mut self) -> Result<Vec<u8>, Error> {
        let mut len = 0usize;
        // SAFETY: valid handle and out-pointer.
        let ptr = unsafe { ffi::om_tree_write_binary_buffer(self.raw, &mut len) };
        Self::take_buffer(ptr, len, ".bt buffer")
    }

    /// `write` to memory (.ot, full log-odds).
    pub fn write_bytes(&self) -> Result<Vec<u8>, Error> {
        let mut len = 0usize;
        // SAFETY: valid handle and out-pointer.
        let ptr = unsafe { ffi::om_tree_write_buffer(self.raw, &mut len) };
        Self::take_buffer(ptr, len, ".ot buffer")
    }

    /// `readBinary` from memory (.bt) into a new plain tree.
    pub fn read_binary_bytes(bytes: &[u8]) -> Result<Self, Error> {
        // SAFETY: pointer and length of a live slice.
        let raw = unsafe { ffi::om_tree_read_binary_buffer(bytes.as_ptr(), bytes.len()) };
        Self::from_raw(raw, ".bt buffer")
    }

    /// `AbstractOcTree::read` from memory (.ot; OcTree or ColorOcTree).
    pub fn read_bytes(bytes: &[u8]) -> Result<Self, Error> {
        // SAFETY: pointer and length of a live slice.
        let raw = unsafe { ffi::om_tree_read_buffer(bytes.as_ptr(), bytes.len()) };
        Self::from_raw(raw, ".ot buffer")
    }

    /// `writeBinary(path)` (.bt; converts this tree to max-likelihood and prunes it first).
    pub fn write_binary_file(&mut self, path: &Path) -> Result<(), Error> {
        let p = c_path(path)?;
        // SAFETY: valid handle and NUL-terminated path.
        let ok = unsafe { ffi::om_tree_write_binary_file(self.raw, p.as_ptr()) };
        if ok != 0 {
            Ok(())
        } else {
            Err(Error::Write(path.display().to_string()))
        }
    }

    /// `write(path)` (.ot).
    pub fn write_file(&self, path: &Path) -> Result<(), Error> {
        let p = c_path(path)?;
        // SAFETY: valid handle and NUL-terminated path.
        let ok = unsafe { ffi::om_tree_write_file(self.raw, p.as_ptr()) };
        if ok != 0 {
            Ok(())
        } else {
            Err(Error::Write(path.display().to_string()))
        }
    }

    /// `readBinary(path)` (.bt) into a new plain tree.
    pub fn read_binary_file(path: &Path) -> Result<Self, Error> {
        let p = c_path(path)?;
        // SAFETY: NUL-terminated path.
        let raw = unsafe { ffi::om_tree_read_binary_file(p.as_ptr()) };
        Self::from_raw(raw, &path.display().to_string())
    }

    /// `AbstractOcTree::read(path)` (.ot).
    pub fn read_file(path: &Path) -> Result<Self, Error> {
        let p = c_path(path)?;
        // SAFETY: NUL-terminated path.
        let raw = unsafe { ffi::om_tree_read_file(p.as_ptr()) };
        Self::from_raw(raw, &path.display().to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_parameters_are_octomaps() {
        let tree = OcTree::new(0.1).expect("tree");
        let p = tree.log_odds_params();
        // logodds(p) = ln(p / (1 - p)) in single precision, as liboctomap stores it.
        let logodds = |p: f64| (p / (1.0 - p)).ln() as f32;
        assert_eq!(p.hit, logodds(0.7));
        assert_eq!(p.miss, logodds(0.4));
        assert_eq!(p.clamp_min, logodds(0.1192));
        assert_eq!(p.clamp_max, logodds(0.971));
        assert_eq!(p.threshold, 0.0);
    }

    #[test]
    fn a_ray_marks_its_end_occupied_and_its_path_free() {
        let mut tree = OcTree::new(0.1).expect("tree");
        assert!(tree.insert_point_cloud(
            &[[1.05, 0.05, 0.05]],
            [0.05, 0.05, 0.05],
            -1.0,
            false,
            false
        ));
        let hit = tree.search(1.05, 0.05, 0.05).expect("end cell known");
        let free = tree.search(0.55, 0.05, 0.05).expect("ray cell known");
        assert_eq!(hit, tree.log_odds_params().hit);
        assert_eq!(free, tree.log_odds_params().miss);
        assert!(tree.search(0.05, 1.05, 0.05).is_none());
    }

    #[test]
    fn garbage_is_rejected() {
        assert!(OcTree::read_binary_bytes(b"not an octree").is_err());
        assert!(OcTree::read_bytes(b"# Octomap OcTree file\nid Nope\nres 0.1\ndata\n").is_err());
    }
}
