//! System settings: one ORB-SLAM2-style `%YAML:1.0` file. The camera and `ORBextractor.*` keys
//! are those of ORB-SLAM2 / SG-SLAM (a user's `TUM1.yaml` works unchanged); sg-slam's own keys
//! are flat, dotted keys in the same file, each with the default below:
//!
//! | key | default | meaning |
//! |---|---|---|
//! | `Rejection.maskDynamicBoxes` | 1 | drop keypoints inside boxes of dynamic classes before tracking |
//! | `Mapping.stride` | 4 | pixel stride of the per-keyframe clouds |
//! | `Mapping.minDepth` / `Mapping.maxDepth` | 0.5 / 5.0 | valid depth range, metres |
//! | `Mapping.voxelLeaf` | 0.02 | voxel grid leaf of keyframe and global clouds, metres |
//! | `Mapping.sorMeanK` / `Mapping.sorStdMul` | 20 / 1.0 | statistical outlier removal |
//! | `Mapping.queue` | 8 | keyframes that may wait for the mapping thread |
//! | `Octree.resolution` | 0.05 | OcTree voxel size, metres |
//! | `Octree.maxRange` | 5.0 | scan insertion max range, metres (<= 0: none) |
//! | `Grid.minHeight` / `Grid.maxHeight` | 0.1 / 1.8 | obstacle band above the floor, metres |
//! | `Semantic.enabled` | 1 | run the semantic object mapper on keyframes |
//!
//! Keys outside these sections and outside ORB-SLAM2's (`Camera.*`, `ORBextractor.*`,
//! `Viewer.*`, `DepthMapFactor`, `ThDepth`) are reported by [`SystemSettings::unknown_keys`].

use std::path::Path;

use anyhow::{bail, Context};
use sg_geometry::{OrbSettings as SettingsFile, RgbdCameraSettings};
use sg_tracking::OrbSettings;

/// Settings of the mapping thread.
#[derive(Debug, Clone, PartialEq)]
pub struct MappingSettings {
    /// Pixel stride of the keyframe clouds.
    pub stride: u32,
    /// Valid depth range, metres.
    pub min_depth: f64,
    /// Valid depth range, metres.
    pub max_depth: f64,
    /// Voxel leaf, metres.
    pub voxel_leaf: f32,
    /// SOR neighbours.
    pub sor_mean_k: usize,
    /// SOR standard-deviation multiplier.
    pub sor_std_mul: f64,
    /// Bounded keyframe queue capacity.
    pub queue: usize,
    /// OcTree resolution, metres.
    pub octree_resolution: f64,
    /// OcTree max insertion range (`None`: unlimited).
    pub octree_max_range: Option<f64>,
    /// 2D grid obstacle band above the floor, metres.
    pub grid_min_height: f64,
    /// 2D grid obstacle band above the floor, metres.
    pub grid_max_height: f64,
    /// Run the semantic mapper.
    pub semantic: bool,
}

impl Default for MappingSettings {
    fn default() -> Self {
        Self {
            stride: 4,
            min_depth: 0.5,
            max_depth: 5.0,
            voxel_leaf: 0.02,
            sor_mean_k: 20,
            sor_std_mul: 1.0,
            queue: 8,
            octree_resolution: 0.05,
            octree_max_range: Some(5.0),
            grid_min_height: 0.1,
            grid_max_height: 1.8,
            semantic: true,
        }
    }
}

/// Everything a [`System`](super::System) needs.
#[derive(Debug, Clone)]
pub struct SystemSettings {
    /// Camera, depth factor, bf, fps.
    pub camera: RgbdCameraSettings,
    /// ORB extractor.
    pub orb: OrbSettings,
    /// Drop keypoints inside dynamic-class boxes before tracking.
    pub mask_dynamic_boxes: bool,
    /// Mapping thread.
    pub mapping: MappingSettings,
    /// Keys of the file that no section knows.
    pub unknown_keys: Vec<String>,
}

impl SystemSettings {
    /// Defaults for a camera.
    pub fn new(camera: RgbdCameraSettings) -> Self {
        Self {
            camera,
            orb: OrbSettings::default(),
            mask_dynamic_boxes: true,
            mapping: MappingSettings::default(),
            unknown_keys: Vec::new(),
        }
    }

    /// Keys of the settings file no section knows (empty for built settings).
    pub fn unknown_keys(&self) -> &[String] {
        &self.unknown_keys
    }

    /// Reads an ORB-SLAM2 settings file with optional sg-slam sections.
    pub fn from_file(path: &Path) -> anyhow::Result<Self> {
        let file = SettingsFile::from_file(path)
            .with_context(|| format!("reading settings {}", path.display()))?;
        let camera = RgbdCameraSettings::from_orb_settings(&file)
            .with_context(|| format!("camera settings in {}", path.display()))?;
        let mut settings = Self::new(camera);
        let get = |key: &str| -> anyhow::Result<Option<f64>> {
            file.get_f64(key)
                .with_context(|| format!("{}: {key}", path.display()))
        };
        let positive_int = |key: &str, v: f64| -> anyhow::Result<usize> {
            if v >= 1.0 && v.fract() == 0.0 && v <= 1e6 {
                Ok(v as usize)
            } else {
                bail!(
                    "{}: {key} must be a positive integer, got {v}",
                    path.display()
                )
            }
        };
        let non_negative = |key: &str, v: f64| -> anyhow::Result<f64> {
            if v.is_finite() && v >= 0.0 {
                Ok(v)
            } else {
                bail!("{}: {key} must be finite and >= 0, got {v}", path.display())
            }
        };
        let orb = &mut settings.orb;
        if let Some(v) = get("ORBextractor.nFeatures")? {
            orb.features = positive_int("ORBextractor.nFeatures", v)?;
        }
        if let Some(v) = get("ORBextractor.nLevels")? {
            orb.levels = positive_int("ORBextractor.nLevels", v)?;
        }
        if let Some(v) = get("ORBextractor.scaleFactor")? {
            orb.scale_factor = v;
        }
        for (key, slot) in [
            ("ORBextractor.iniThFAST", &mut orb.initial_fast_threshold),
            ("ORBextractor.minThFAST", &mut orb.min_fast_threshold),
        ] {
            if let Some(v) = get(key)? {
                if !((1.0..=255.0).contains(&v) && v.fract() == 0.0) {
                    bail!(
                        "{}: {key} must be an integer in 1..=255, got {v}",
                        path.display()
                    );
                }
                *slot = v as u8;
            }
        }
        orb.validate()
            .with_context(|| format!("ORBextractor settings in {}", path.display()))?;
        if let Some(v) = get("Rejection.maskDynamicBoxes")? {
            settings.mask_dynamic_boxes = v != 0.0;
        }
        let m = &mut settings.mapping;
        if let Some(v) = get("Mapping.stride")? {
            m.stride = positive_int("Mapping.stride", v)? as u32;
        }
        if let Some(v) = get("Mapping.minDepth")? {
            m.min_depth = non_negative("Mapping.minDepth", v)?;
        }
        if let Some(v) = get("Mapping.maxDepth")? {
            m.max_depth = non_negative("Mapping.maxDepth", v)?;
        }
        if let Some(v) = get("Mapping.voxelLeaf")? {
            m.voxel_leaf = non_negative("Mapping.voxelLeaf", v)? as f32;
        }
        if let Some(v) = get("Mapping.sorMeanK")? {
            m.sor_mean_k = positive_int("Mapping.sorMeanK", v)?;
        }
        if let Some(v) = get("Mapping.sorStdMul")? {
            m.sor_std_mul = non_negative("Mapping.sorStdMul", v)?;
        }
        if let Some(v) = get("Mapping.queue")? {
            m.queue = positive_int("Mapping.queue", v)?;
        }
        if let Some(v) = get("Octree.resolution")? {
            m.octree_resolution = non_negative("Octree.resolution", v)?;
        }
        if let Some(v) = get("Octree.maxRange")? {
            m.octree_max_range = (v > 0.0).then_some(v);
        }
        if let Some(v) = get("Grid.minHeight")? {
            m.grid_min_height = v;
        }
        if let Some(v) = get("Grid.maxHeight")? {
            m.grid_max_height = v;
        }
        if let Some(v) = get("Semantic.enabled")? {
            m.semantic = v != 0.0;
        }
        const KNOWN: [&str; 9] = [
            "Camera.",
            "ORBextractor.",
            "Viewer.",
            "Rejection.",
            "Mapping.",
            "Octree.",
            "Grid.",
            "Semantic.",
            "File.",
        ];
        const KNOWN_MAPPING: [&str; 12] = [
            "Mapping.stride",
            "Mapping.minDepth",
            "Mapping.maxDepth",
            "Mapping.voxelLeaf",
            "Mapping.sorMeanK",
            "Mapping.sorStdMul",
            "Mapping.queue",
            "Octree.resolution",
            "Octree.maxRange",
            "Grid.minHeight",
            "Grid.maxHeight",
            "Semantic.enabled",
        ];
        for (key, _) in file.iter() {
            let ours = ["Rejection.", "Mapping.", "Octree.", "Grid.", "Semantic."]
                .iter()
                .any(|p| key.starts_with(p));
            let known = if ours {
                KNOWN_MAPPING.contains(&key) || key == "Rejection.maskDynamicBoxes"
            } else {
                KNOWN.iter().any(|p| key.starts_with(p))
                    || ["DepthMapFactor", "ThDepth"].contains(&key)
            };
            if !known {
                settings.unknown_keys.push(key.to_string());
            }
        }
        settings.unknown_keys.sort();
        for key in &settings.unknown_keys {
            tracing::warn!("{}: unknown key `{key}` (ignored)", path.display());
        }
        Ok(settings)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tum1_style_file_with_sg_sections_and_unknown_keys() {
        let dir = std::env::temp_dir().join(format!("sg-slam-settings-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let path = dir.join("TUM1.yaml");
        std::fs::write(
            &path,
            "%YAML:1.0\nCamera.fx: 517.306408\nCamera.fy: 516.469215\nCamera.cx: 318.643040\n\
             Camera.cy: 255.313989\nCamera.k1: 0.262383\nCamera.k2: -0.953104\nCamera.p1: -0.005358\n\
             Camera.p2: 0.002628\nCamera.k3: 1.163314\nCamera.width: 640\nCamera.height: 480\n\
             Camera.fps: 30.0\nCamera.bf: 40.0\nCamera.RGB: 1\nThDepth: 40.0\nDepthMapFactor: 5000.0\n\
             ORBextractor.nFeatures: 1000\nORBextractor.scaleFactor: 1.2\nORBextractor.nLevels: 8\n\
             ORBextractor.iniThFAST: 20\nORBextractor.minThFAST: 7\nViewer.PointSize: 2\n\
             Mapping.stride: 2\nOctree.resolution: 0.1\nMapping.strid: 3\nFoo: 1\n",
        )
        .expect("write");
        let s = SystemSettings::from_file(&path).expect("reads");
        assert_eq!(s.orb.features, 1000);
        assert_eq!(s.mapping.stride, 2);
        assert_eq!(s.mapping.octree_resolution, 0.1);
        assert_eq!(s.mapping.voxel_leaf, MappingSettings::default().voxel_leaf);
        assert_eq!(s.unknown_keys(), ["Foo", "Mapping.strid"]);
        std::fs::write(&path, "%YAML:1.0\nCamera.fx: 517.3\nCamera.fy: 516.5\nCamera.cx: 318.6\nCamera.cy: 255.3\nMapping.stride: 0\n").expect("write");
        let err = SystemSettings::from_file(&path).expect_err("stride 0");
        assert!(format!("{err:#}").contains("Mapping.stride"), "{err:#}");
    }
}
