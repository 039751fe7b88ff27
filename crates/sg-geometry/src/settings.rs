//! ORB-SLAM2 / SG-SLAM style settings files (`TUM1.yaml` and friends).
//!
//! These files are OpenCV `FileStorage` YAML: a `%YAML:1.0` header, then flat `Key.sub: value`
//! lines (`Camera.fx: 517.306408`). [`OrbSettings`] reads the flat scalar keys, remembering the
//! line of each so errors can name it; nested blocks (such as `!!opencv-matrix` entries of
//! stereo files) are skipped. [`RgbdCameraSettings`] extracts the camera of an RGB-D
//! configuration; both `Camera.` (ORB-SLAM2) and `Camera1.` (ORB-SLAM3) prefixes work.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::camera::{BrownConrady, PinholeCamera};
use crate::error::{GeometryError, Result};

/// One scalar value of a settings file with the (1-based) line it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct SettingValue {
    /// The value text, unquoted.
    pub text: String,
    /// Line number in the file (1-based).
    pub line: usize,
}

/// The flat scalar keys of an ORB-SLAM2 style settings file.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct OrbSettings {
    /// Name used in error messages (the file path, or `<string>`).
    pub source_name: String,
    values: BTreeMap<String, SettingValue>,
}

impl OrbSettings {
    /// Reads and parses a settings file.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| GeometryError::Settings {
            source_name: path.display().to_string(),
            message: format!("cannot read: {e}"),
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Parses settings text; `source_name` names it in errors.
    pub fn parse(text: &str, source_name: &str) -> Result<Self> {
        let mut values = BTreeMap::new();
        for (index, raw_line) in text.lines().enumerate() {
            let line_no = index + 1;
            let line = strip_comment(raw_line);
            let trimmed = line.trim_end();
            if trimmed.trim().is_empty()
                || trimmed.starts_with('%')
                || trimmed.starts_with("---")
                || trimmed.starts_with("...")
            {
                continue;
            }
            // Nested content (indented lines, list items) belongs to a block we skip.
            if trimmed.starts_with(' ') || trimmed.starts_with('\t') || trimmed.starts_with('-') {
                continue;
            }
            let Some((key, value)) = trimmed.split_once(':') else {
                return Err(GeometryError::Settings {
                    source_name: source_name.to_string(),
                    message: format!("line {line_no}: expected `key: value`, got `{trimmed}`"),
                });
            };
            let key = key.trim();
            let value = value.trim();
            if key.is_empty() {
                return Err(GeometryError::Settings {
                    source_name: source_name.to_string(),
                    message: format!("line {line_no}: empty key"),
                });
            }
            if value.is_empty() || value.starts_with("!!") || value.starts_with('{') {
                // Start of a nested block (mapping or OpenCV matrix): not a scalar.
                continue;
            }
            let unquoted = value
                .strip_prefix('"')
                .and_then(|v| v.strip_suffix('"'))
                .or_else(|| value.strip_prefix('\'').and_then(|v| v.strip_suffix('\'')))
                .unwrap_or(value);
            if let Some(first) = values.get(key) {
                let first: &SettingValue = first;
                return Err(GeometryError::Settings {
                    source_name: source_name.to_string(),
                    message: format!(
                        "line {line_no}: key `{key}` given twice (first at line {}); keep one",
                        first.line
                    ),
                });
            }
            values.insert(
                key.to_string(),
                SettingValue {
                    text: unquoted.to_string(),
                    line: line_no,
                },
            );
        }
        Ok(Self {
            source_name: source_name.to_string(),
            values,
        })
    }

    /// The raw value of a key.
    pub fn get(&self, key: &str) -> Option<&SettingValue> {
        self.values.get(key)
    }

    /// Iterates over all keys and values in key order.
    pub fn iter(&self) -> impl Iterator<Item = (&str, &SettingValue)> {
        self.values.iter().map(|(k, v)| (k.as_str(), v))
    }

    /// A key parsed as a finite `f64`; `Ok(None)` when absent, an error naming the line when
    /// present but not a finite number.
    pub fn get_f64(&self, key: &str) -> Result<Option<f64>> {
        let Some(value) = self.values.get(key) else {
            return Ok(None);
        };
        match value.text.parse::<f64>() {
            Ok(number) if number.is_finite() => Ok(Some(number)),
            _ => Err(GeometryError::Settings {
                source_name: self.source_name.clone(),
                message: format!(
                    "line {}: `{key}` must be a finite number, got `{}`",
                    value.line, value.text
                ),
            }),
        }
    }

    /// A required `f64` key; the error names the missing key.
    pub fn require_f64(&self, key: &str) -> Result<f64> {
        self.get_f64(key)?.ok_or_else(|| GeometryError::Settings {
            source_name: self.source_name.clone(),
            message: format!("missing required key `{key}`"),
        })
    }

    /// The first present key among `keys`, parsed as `f64`.
    pub fn first_f64(&self, keys: &[&str]) -> Result<Option<f64>> {
        for key in keys {
            if let Some(v) = self.get_f64(key)? {
                return Ok(Some(v));
            }
        }
        Ok(None)
    }
}

fn strip_comment(line: &str) -> &str {
    // A `#` starts a comment unless it is inside quotes.
    let mut in_quotes = None;
    for (i, c) in line.char_indices() {
        match (c, in_quotes) {
            ('"' | '\'', None) => in_quotes = Some(c),
            (q, Some(open)) if q == open => in_quotes = None,
            ('#', None) => return &line[..i],
            _ => {}
        }
    }
    line
}

/// The camera part of an RGB-D settings file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RgbdCameraSettings {
    /// Intrinsics, distortion and image size.
    pub camera: PinholeCamera,
    /// Raw depth units per metre (`DepthMapFactor`, 5000 for TUM).
    pub depth_map_factor: f64,
    /// Virtual stereo baseline times fx (`Camera.bf`, pixels·metres), used for the virtual
    /// right coordinate of RGB-D keypoints.
    pub bf: f64,
    /// Close/far point threshold in baselines (`ThDepth`): close points have
    /// `depth < th_depth * bf / fx`.
    pub th_depth: f64,
    /// Frame rate (`Camera.fps`).
    pub fps: f64,
    /// True when images are RGB ordered (`Camera.RGB: 1`), false for BGR.
    pub rgb_order: bool,
}

impl RgbdCameraSettings {
    /// ORB-SLAM2's TUM1.yaml: freiburg1 camera, bf 40, ThDepth 40, 30 fps, factor 5000.
    pub fn tum_freiburg1() -> Self {
        Self::tum_defaults(PinholeCamera::tum_freiburg1(), 5000.0)
    }

    /// ORB-SLAM2's TUM2.yaml: freiburg2 camera, factor 5208.
    pub fn tum_freiburg2() -> Self {
        Self::tum_defaults(PinholeCamera::tum_freiburg2(), 5208.0)
    }

    /// ORB-SLAM2's TUM3.yaml: freiburg3 camera (no distortion), factor 5000.
    pub fn tum_freiburg3() -> Self {
        Self::tum_defaults(PinholeCamera::tum_freiburg3(), 5000.0)
    }

    /// The Bonn RGB-D Dynamic dataset: freiburg3 intrinsics, factor 5000.
    pub fn bonn() -> Self {
        Self::tum_freiburg3()
    }

    fn tum_defaults(camera: PinholeCamera, depth_map_factor: f64) -> Self {
        Self {
            camera,
            depth_map_factor,
            bf: 40.0,
            th_depth: 40.0,
            fps: 30.0,
            rgb_order: true,
        }
    }

    /// Maximum depth (metres) of a "close" point: `th_depth * bf / fx`.
    pub fn close_depth_threshold(&self) -> f64 {
        self.th_depth * self.bf / self.camera.fx
    }

    /// Reads an ORB-SLAM2 / SG-SLAM RGB-D settings file.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self> {
        Self::from_orb_settings(&OrbSettings::from_file(path)?)
    }

    /// Extracts the RGB-D camera from parsed settings. Intrinsics are required; distortion
    /// defaults to zero, `Camera.width/height` to 640x480, `DepthMapFactor` to 5000,
    /// `Camera.bf` to 40, `ThDepth` to 40, `Camera.fps` to 30, `Camera.RGB` to 1.
    pub fn from_orb_settings(settings: &OrbSettings) -> Result<Self> {
        let key = |name: &str| [format!("Camera.{name}"), format!("Camera1.{name}")];
        let get = |name: &str| -> Result<Option<f64>> {
            let [a, b] = key(name);
            settings.first_f64(&[a.as_str(), b.as_str()])
        };
        let require = |name: &str| -> Result<f64> {
            get(name)?.ok_or_else(|| GeometryError::Settings {
                source_name: settings.source_name.clone(),
                message: format!("missing required key `Camera.{name}`"),
            })
        };
        let distortion = BrownConrady {
            k1: get("k1")?.unwrap_or(0.0),
            k2: get("k2")?.unwrap_or(0.0),
            p1: get("p1")?.unwrap_or(0.0),
            p2: get("p2")?.unwrap_or(0.0),
            k3: get("k3")?.unwrap_or(0.0),
        };
        let size = |name: &str, default: u32| -> Result<u32> {
            match get(name)? {
                None => Ok(default),
                Some(v) if v >= 1.0 && v.fract() == 0.0 && v <= f64::from(u32::MAX) => Ok(v as u32),
                Some(v) => Err(GeometryError::Settings {
                    source_name: settings.source_name.clone(),
                    message: format!("`Camera.{name}` must be a positive integer, got {v}"),
                }),
            }
        };
        let camera = PinholeCamera::with_distortion(
            require("fx")?,
            require("fy")?,
            require("cx")?,
            require("cy")?,
            distortion,
            size("width", 640)?,
            size("height", 480)?,
        )
        .map_err(|e| GeometryError::Settings {
            source_name: settings.source_name.clone(),
            message: e.to_string(),
        })?;
        let positive = |name: &str, value: f64| -> Result<f64> {
            if value > 0.0 {
                Ok(value)
            } else {
                Err(GeometryError::Settings {
                    source_name: settings.source_name.clone(),
                    message: format!("`{name}` must be positive, got {value}"),
                })
            }
        };
        let depth_map_factor = positive(
            "DepthMapFactor",
            settings
                .first_f64(&["DepthMapFactor", "RGBD.DepthMapFactor"])?
                .unwrap_or(5000.0),
        )?;
        let bf = positive("Camera.bf", get("bf")?.unwrap_or(40.0))?;
        let th_depth = positive(
            "ThDepth",
            settings
                .first_f64(&["ThDepth", "Stereo.ThDepth"])?
                .unwrap_or(40.0),
        )?;
        let fps = positive("Camera.fps", get("fps")?.unwrap_or(30.0))?;
        let rgb_order = settings
            .first_f64(&["Camera.RGB", "Camera1.RGB"])?
            .unwrap_or(1.0)
            != 0.0;
        Ok(Self {
            camera,
            depth_map_factor,
            bf,
            th_depth,
            fps,
            rgb_order,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TUM1: &str = r#"%YAML:1.0

#--------------------------------------------------------------------------------------------
# Camera Parameters. Adjust them!
#--------------------------------------------------------------------------------------------

# Camera calibration and distortion parameters (OpenCV)
Camera.fx: 517.306408
Camera.fy: 516.469215
Camera.cx: 318.643040
Camera.cy: 255.313989

Camera.k1: 0.262383
Camera.k2: -0.953104
Camera.p1: -0.005358
Camera.p2: 0.002628
Camera.k3: 1.163314

Camera.width: 640
Camera.height: 480

# Camera frames per second
Camera.fps: 30.0

# IR projector baseline times fx (aprox.)
Camera.bf: 40.0

# Color order of the images (0: BGR, 1: RGB. It is ignored if images are grayscale)
Camera.RGB: 1

# Close/Far threshold. Baseline times.
ThDepth: 40.0

# Deptmap values factor
DepthMapFactor: 5000.0

ORBextractor.nFeatures: 1000
ORBextractor.scaleFactor: 1.2
Viewer.KeyFrameSize: 0.05
"#;

    #[test]
    fn reads_orb_slam2_tum1() {
        let settings = OrbSettings::parse(TUM1, "TUM1.yaml").unwrap();
        let rgbd = RgbdCameraSettings::from_orb_settings(&settings).unwrap();
        assert_eq!(rgbd, RgbdCameraSettings::tum_freiburg1());
        assert_eq!(
            settings.get_f64("ORBextractor.nFeatures").unwrap(),
            Some(1000.0)
        );
        assert_eq!(settings.get("Camera.fx").unwrap().line, 8);
        assert!((rgbd.close_depth_threshold() - 40.0 * 40.0 / 517.306408).abs() < 1e-12);
    }

    #[test]
    fn skips_opencv_matrices() {
        let text = "%YAML:1.0\nCamera.fx: 500\nLEFT.K: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [1, 0, 0]\nCamera.fy: 501\n";
        let settings = OrbSettings::parse(text, "s").unwrap();
        assert_eq!(settings.get_f64("Camera.fy").unwrap(), Some(501.0));
        assert!(settings.get("rows").is_none());
    }

    #[test]
    fn errors_name_the_line_and_key() {
        let bad = TUM1.replace("Camera.fx: 517.306408", "Camera.fx: abc");
        let settings = OrbSettings::parse(&bad, "TUM1.yaml").unwrap();
        let err = RgbdCameraSettings::from_orb_settings(&settings)
            .unwrap_err()
            .to_string();
        assert!(err.contains("line 8") && err.contains("Camera.fx"), "{err}");

        let missing = TUM1.replace("Camera.fy: 516.469215", "");
        let settings = OrbSettings::parse(&missing, "TUM1.yaml").unwrap();
        let err = RgbdCameraSettings::from_orb_settings(&settings)
            .unwrap_err()
            .to_string();
        assert!(err.contains("Camera.fy"), "{err}");

        let zero = TUM1.replace("DepthMapFactor: 5000.0", "DepthMapFactor: 0");
        let settings = OrbSettings::parse(&zero, "TUM1.yaml").unwrap();
        assert!(RgbdCameraSettings::from_orb_settings(&settings).is_err());

        assert!(OrbSettings::parse("%YAML:1.0\njust words\n", "x").is_err());
        assert!(OrbSettings::from_file("/nonexistent/settings.yaml").is_err());
    }

    #[test]
    fn duplicate_keys_are_refused_naming_both_lines() {
        let err = OrbSettings::parse("%YAML:1.0\nCamera.fx: 1\nCamera.fy: 2\nCamera.fx: 3\n", "f")
            .expect_err("duplicate");
        let text = err.to_string();
        assert!(
            text.contains("line 4") && text.contains("Camera.fx") && text.contains("line 2"),
            "{text}"
        );
    }

    #[test]
    fn orb_slam3_prefix_works() {
        let text = "%YAML:1.0\nCamera1.fx: 535.4\nCamera1.fy: 539.2\nCamera1.cx: 320.1\nCamera1.cy: 247.6\nRGBD.DepthMapFactor: 5000.0\n";
        let rgbd =
            RgbdCameraSettings::from_orb_settings(&OrbSettings::parse(text, "s").unwrap()).unwrap();
        assert_eq!(rgbd.camera, PinholeCamera::tum_freiburg3());
    }
}
