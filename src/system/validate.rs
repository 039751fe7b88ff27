//! The allowed range of every numeric settings key, checked when a settings file is read
//! ([`check_key`]) and again for the whole [`SystemSettings`] before a run starts
//! ([`SystemSettings::validate`]: settings built in code or changed by command-line flags,
//! and the pairs that must agree, such as `Mapping.minDepth < Mapping.maxDepth`). Errors name
//! the key, where the value came from (the settings file and its line) and the allowed range.

use anyhow::bail;

use super::SystemSettings;

/// An allowed range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Range {
    /// An integer in `lo..=hi`.
    Int(f64, f64),
    /// A finite number in `[lo, hi]`.
    Closed(f64, f64),
    /// A finite number in `(lo, hi]`.
    AboveUpTo(f64, f64),
    /// 0 or 1.
    Flag,
}

impl Range {
    fn contains(self, v: f64) -> bool {
        match self {
            Self::Int(lo, hi) => v.fract() == 0.0 && (lo..=hi).contains(&v),
            Self::Closed(lo, hi) => (lo..=hi).contains(&v),
            Self::AboveUpTo(lo, hi) => v > lo && v <= hi,
            Self::Flag => v == 0.0 || v == 1.0,
        }
    }
}

impl std::fmt::Display for Range {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Int(lo, hi) => write!(f, "an integer from {lo} to {hi}"),
            Self::Closed(lo, hi) => write!(f, "a number from {lo} to {hi}"),
            Self::AboveUpTo(lo, hi) => write!(f, "a number above {lo} and at most {hi}"),
            Self::Flag => f.write_str("0 or 1"),
        }
    }
}

/// Longest `Detection.timeoutMs` (one hour).
pub(super) const MAX_DETECTION_TIMEOUT_MS: f64 = 3.6e6;

/// Every numeric key with its allowed range. `Octree.maxRange` <= 0 means "no limit" (any
/// value up to the maximum); camera sizes are capped at 16384 pixels.
pub(super) const RANGES: &[(&str, Range)] = &[
    ("Camera.fx", Range::AboveUpTo(0.0, 1e5)),
    ("Camera.fy", Range::AboveUpTo(0.0, 1e5)),
    ("Camera.cx", Range::Closed(0.0, 16384.0)),
    ("Camera.cy", Range::Closed(0.0, 16384.0)),
    ("Camera.k1", Range::Closed(-100.0, 100.0)),
    ("Camera.k2", Range::Closed(-100.0, 100.0)),
    ("Camera.p1", Range::Closed(-100.0, 100.0)),
    ("Camera.p2", Range::Closed(-100.0, 100.0)),
    ("Camera.k3", Range::Closed(-100.0, 100.0)),
    ("Camera.width", Range::Int(1.0, 16384.0)),
    ("Camera.height", Range::Int(1.0, 16384.0)),
    ("Camera.fps", Range::AboveUpTo(0.0, 1000.0)),
    ("Camera.bf", Range::AboveUpTo(0.0, 1e6)),
    ("Camera.RGB", Range::Flag),
    ("ThDepth", Range::AboveUpTo(0.0, 1e6)),
    ("DepthMapFactor", Range::AboveUpTo(0.0, 1e6)),
    ("ORBextractor.nFeatures", Range::Int(1.0, 100_000.0)),
    ("ORBextractor.nLevels", Range::Int(1.0, 32.0)),
    ("ORBextractor.scaleFactor", Range::AboveUpTo(1.0, 4.0)),
    ("ORBextractor.iniThFAST", Range::Int(1.0, 255.0)),
    ("ORBextractor.minThFAST", Range::Int(1.0, 255.0)),
    ("Rejection.epsStd", Range::AboveUpTo(0.0, 1000.0)),
    ("Rejection.lkWindow", Range::Int(3.0, 101.0)),
    ("Rejection.lkMaxLevel", Range::Int(0.0, 8.0)),
    ("Rejection.maxPatchMad", Range::AboveUpTo(0.0, 255.0)),
    ("Rejection.fallbackRatio", Range::Closed(0.0, 1.0)),
    ("Rejection.overlapFlow", Range::Flag),
    ("Rejection.holdFrames", Range::Int(0.0, 300.0)),
    ("Detection.scoreThreshold", Range::Closed(0.0, 1.0)),
    ("Detection.threads", Range::Int(1.0, 256.0)),
    (
        "Detection.timeoutMs",
        Range::Closed(0.0, MAX_DETECTION_TIMEOUT_MS),
    ),
    ("Detection.lookahead", Range::Int(0.0, 64.0)),
    ("Mapping.stride", Range::Int(1.0, 64.0)),
    ("Mapping.minDepth", Range::Closed(0.0, 100.0)),
    ("Mapping.maxDepth", Range::AboveUpTo(0.0, 100.0)),
    ("Mapping.voxelLeaf", Range::Closed(0.001, 10.0)),
    ("Mapping.sorMeanK", Range::Int(1.0, 1000.0)),
    ("Mapping.sorStdMul", Range::AboveUpTo(0.0, 100.0)),
    ("Mapping.queue", Range::Int(1.0, 1000.0)),
    ("Mapping.synchronous", Range::Flag),
    ("Tracking.weakInliers", Range::Int(0.0, 100_000.0)),
    ("Tracking.maxDepth", Range::AboveUpTo(0.0, 100.0)),
    ("Octree.resolution", Range::Closed(0.005, 10.0)),
    ("Octree.maxRange", Range::Closed(-1e6, 1000.0)),
    ("Grid.minHeight", Range::Closed(-100.0, 100.0)),
    ("Grid.maxHeight", Range::Closed(-100.0, 100.0)),
    ("Semantic.enabled", Range::Flag),
    ("LoopClosing.enabled", Range::Flag),
    ("Output.debugEvery", Range::Int(1.0, 1e6)),
];

/// The allowed range of `key` (`None` for keys that are not numbers).
pub(super) fn range_of(key: &str) -> Option<Range> {
    RANGES.iter().find(|(k, _)| *k == key).map(|(_, r)| *r)
}

/// `v` when it is in the range of `key`, else an error naming `source`, the key and the range.
pub(super) fn check_key(source: &str, key: &str, v: f64) -> anyhow::Result<f64> {
    match range_of(key) {
        Some(range) if !range.contains(v) => {
            bail!("{source}: {key} must be {range}, got {}", show(v))
        }
        _ => Ok(v),
    }
}

/// `v` as written in a settings file: exponent notation for very large or small magnitudes.
fn show(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-4..1e7).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        v.to_string()
    }
}

impl SystemSettings {
    /// Where these settings came from, for messages.
    pub fn source_name(&self) -> String {
        match &self.source {
            Some(path) => format!("settings file {}", path.display()),
            None => "built-in settings (no settings file)".to_string(),
        }
    }

    /// The value of every numeric key of [`RANGES`].
    fn numeric_values(&self) -> Vec<(&'static str, f64)> {
        let c = &self.camera;
        let (r, d, m) = (&self.rejection, &self.detection, &self.mapping);
        let flag = |b: bool| f64::from(u8::from(b));
        vec![
            ("Camera.fx", c.camera.fx),
            ("Camera.fy", c.camera.fy),
            ("Camera.cx", c.camera.cx),
            ("Camera.cy", c.camera.cy),
            ("Camera.k1", c.camera.distortion.k1),
            ("Camera.k2", c.camera.distortion.k2),
            ("Camera.p1", c.camera.distortion.p1),
            ("Camera.p2", c.camera.distortion.p2),
            ("Camera.k3", c.camera.distortion.k3),
            ("Camera.width", f64::from(c.camera.width)),
            ("Camera.height", f64::from(c.camera.height)),
            ("Camera.fps", c.fps),
            ("Camera.bf", c.bf),
            ("ThDepth", c.th_depth),
            ("DepthMapFactor", c.depth_map_factor),
            ("ORBextractor.nFeatures", self.orb.features as f64),
            ("ORBextractor.nLevels", self.orb.levels as f64),
            ("ORBextractor.scaleFactor", self.orb.scale_factor),
            (
                "ORBextractor.iniThFAST",
                f64::from(self.orb.initial_fast_threshold),
            ),
            (
                "ORBextractor.minThFAST",
                f64::from(self.orb.min_fast_threshold),
            ),
            ("Rejection.epsStd", r.classifier.eps_std),
            ("Rejection.lkWindow", f64::from(r.lk_window)),
            ("Rejection.lkMaxLevel", f64::from(r.lk_max_level)),
            ("Rejection.maxPatchMad", r.max_patch_mad),
            ("Rejection.fallbackRatio", r.classifier.fallback_ratio),
            (
                "Rejection.holdFrames",
                f64::from(r.segmentation.hold_frames),
            ),
            (
                "Detection.scoreThreshold",
                d.score_threshold.map_or(0.5, f64::from),
            ),
            ("Detection.threads", f64::from(d.threads)),
            ("Detection.timeoutMs", d.timeout.as_secs_f64() * 1e3),
            ("Detection.lookahead", d.lookahead as f64),
            ("Mapping.stride", f64::from(m.stride)),
            ("Mapping.minDepth", m.min_depth),
            ("Mapping.maxDepth", m.max_depth),
            ("Mapping.voxelLeaf", f64::from(m.voxel_leaf)),
            ("Mapping.sorMeanK", m.sor_mean_k as f64),
            ("Mapping.sorStdMul", m.sor_std_mul),
            ("Mapping.queue", m.queue as f64),
            (
                "Tracking.weakInliers",
                self.tracking.weak_tracking_inliers as f64,
            ),
            ("Tracking.maxDepth", self.tracking.max_depth),
            ("Octree.resolution", m.octree_resolution),
            ("Octree.maxRange", m.octree_max_range.unwrap_or(0.0)),
            ("Grid.minHeight", m.grid_min_height),
            ("Grid.maxHeight", m.grid_max_height),
            ("Output.debugEvery", self.output.debug_every as f64),
            ("Camera.RGB", flag(c.rgb_order)),
        ]
    }

    /// Checks every setting against its range ([`RANGES`]) and the pairs that must agree
    /// (`Mapping.minDepth < Mapping.maxDepth`, `Grid.minHeight < Grid.maxHeight`,
    /// `ORBextractor.minThFAST <= ORBextractor.iniThFAST`, the principal point inside the
    /// image). The error names the key, the settings file and the allowed range.
    pub fn validate(&self) -> anyhow::Result<()> {
        let source = self.source_name();
        for (key, value) in self.numeric_values() {
            check_key(&source, key, value)?;
        }
        let c = &self.camera.camera;
        let m = &self.mapping;
        let pairs = [
            (
                m.min_depth < m.max_depth,
                format!(
                    "Mapping.minDepth ({}) must be below Mapping.maxDepth ({})",
                    m.min_depth, m.max_depth
                ),
            ),
            (
                m.grid_min_height < m.grid_max_height,
                format!(
                    "Grid.minHeight ({}) must be below Grid.maxHeight ({})",
                    m.grid_min_height, m.grid_max_height
                ),
            ),
            (
                self.orb.min_fast_threshold <= self.orb.initial_fast_threshold,
                format!(
                    "ORBextractor.minThFAST ({}) must be at most ORBextractor.iniThFAST ({})",
                    self.orb.min_fast_threshold, self.orb.initial_fast_threshold
                ),
            ),
            (
                c.cx <= f64::from(c.width) && c.cy <= f64::from(c.height),
                format!(
                    "the principal point Camera.cx, Camera.cy ({}, {}) must lie inside the \
                     image Camera.width x Camera.height ({} x {})",
                    c.cx, c.cy, c.width, c.height
                ),
            ),
        ];
        for (ok, message) in pairs {
            if !ok {
                bail!("{source}: {message}");
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sg_geometry::RgbdCameraSettings;

    #[test]
    fn ranges_name_the_key_the_source_and_the_range() {
        let err = check_key("f.yaml line 3", "Mapping.voxelLeaf", 0.0).expect_err("zero");
        assert_eq!(
            err.to_string(),
            "f.yaml line 3: Mapping.voxelLeaf must be a number from 0.001 to 10, got 0"
        );
        assert!(check_key("f", "Detection.lookahead", 1e18).is_err());
        assert!(check_key("f", "Detection.timeoutMs", 1e300).is_err());
        assert!(check_key("f", "Semantic.enabled", 2.0).is_err());
        assert!(check_key("f", "Mapping.stride", 2.5).is_err());
        assert!(check_key("f", "Mapping.stride", f64::NAN).is_err());
        assert_eq!(check_key("f", "Octree.maxRange", -1.0).expect("none"), -1.0);
        assert_eq!(
            check_key("f", "Rejection.mode", 1e300).expect("text key"),
            1e300
        );
        for (key, _) in RANGES {
            assert!(range_of(key).is_some());
        }
    }

    #[test]
    fn defaults_are_valid_and_pairs_are_checked() {
        let mut s = SystemSettings::new(RgbdCameraSettings::tum_freiburg1());
        s.validate().expect("defaults");
        s.mapping.grid_min_height = 5.0;
        s.mapping.grid_max_height = -5.0;
        let err = s.validate().expect_err("min > max").to_string();
        assert!(
            err.contains("Grid.minHeight") && err.contains("Grid.maxHeight"),
            "{err}"
        );
        assert!(err.contains("built-in settings"), "{err}");
        let mut s = SystemSettings::new(RgbdCameraSettings::tum_freiburg1());
        s.mapping.octree_resolution = 0.0;
        let err = s.validate().expect_err("zero").to_string();
        assert!(err.contains("Octree.resolution"), "{err}");
    }
}
