//! A small reader of darknet `.cfg` files: the input size, the YOLO heads and the exact size the
//! `.weights` file must have.
//!
//! The size check lets a loader reject a truncated or mismatched weights file with a clear
//! message before handing it to a backend (OpenCV reads past the end silently). Weights layout
//! (darknet): a header of three `i32` (major, minor, revision) and a "seen" counter (`i64` when
//! `major * 10 + minor >= 2`, else `i32`), then, for every `[convolutional]` layer in order,
//! `f32` values: biases (`filters`), with batch norm also scales, rolling means and variances
//! (`3 * filters` more), then the kernel (`filters * in_channels / groups * size * size`).

use std::path::Path;

use crate::DetectError;

/// One `[section]` of a cfg file with its `key=value` lines.
#[derive(Debug, Clone, PartialEq)]
pub struct CfgSection {
    /// Section name without brackets (`net`, `convolutional`, `yolo`, ...).
    pub name: String,
    /// 1-based line of the section header.
    pub line: usize,
    /// Keys and raw values, in file order.
    pub entries: Vec<(String, String)>,
}

impl CfgSection {
    /// The raw value of `key`, if present (the last one wins, as in darknet).
    pub fn get(&self, key: &str) -> Option<&str> {
        self.entries
            .iter()
            .rev()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }
}

/// A YOLO output head as declared in the cfg.
#[derive(Debug, Clone, PartialEq)]
pub struct YoloHead {
    /// Anchor indices used by this head.
    pub mask: Vec<usize>,
    /// All anchors `(w, h)` in input pixels.
    pub anchors: Vec<(f32, f32)>,
    /// Number of classes.
    pub classes: usize,
    /// Centre scaling `scale_x_y` (1 when absent).
    pub scale_x_y: f32,
}

/// What sg-detect needs from a darknet cfg.
#[derive(Debug, Clone, PartialEq)]
pub struct DarknetCfg {
    /// Network input width (`[net] width`).
    pub width: usize,
    /// Network input height (`[net] height`).
    pub height: usize,
    /// Input channels (`[net] channels`, default 3).
    pub channels: usize,
    /// The YOLO heads in file order.
    pub yolo_heads: Vec<YoloHead>,
    /// Number of `f32` weights the `.weights` file must hold after its header.
    pub weight_count: usize,
}

/// Parses the sections of cfg text (comments `#`/`;` and blank lines skipped).
pub fn parse_sections(text: &str, path: &Path) -> Result<Vec<CfgSection>, DetectError> {
    let mut sections: Vec<CfgSection> = Vec::new();
    for (index, raw) in text.lines().enumerate() {
        let line_no = index + 1;
        let line = raw.trim();
        if line.is_empty() || line.starts_with('#') || line.starts_with(';') {
            continue;
        }
        if let Some(name) = line.strip_prefix('[') {
            let Some(name) = name.strip_suffix(']') else {
                return Err(DetectError::model(
                    path,
                    format!("line {line_no}: unclosed section `{line}`"),
                ));
            };
            sections.push(CfgSection {
                name: name.trim().to_string(),
                line: line_no,
                entries: Vec::new(),
            });
            continue;
        }
        let Some((key, value)) = line.split_once('=') else {
            return Err(DetectError::model(
                path,
                format!("line {line_no}: expected `key=value`, got `{line}`"),
            ));
        };
        let Some(section) = sections.last_mut() else {
            return Err(DetectError::model(
                path,
                format!("line {line_no}: `{line}` before any [section]"),
            ));
        };
        section
            .entries
            .push((key.trim().to_string(), value.trim().to_string()));
    }
    Ok(sections)
}

fn get_usize(
    section: &CfgSection,
    key: &str,
    default: Option<usize>,
    path: &Path,
) -> Result<usize, DetectError> {
    match section.get(key) {
        Some(v) => v.parse::<usize>().map_err(|_| {
            DetectError::model(
                path,
                format!(
                    "[{}] at line {}: `{key}={v}` is not a non-negative integer",
                    section.name, section.line
                ),
            )
        }),
        None => default.ok_or_else(|| {
            DetectError::model(
                path,
                format!(
                    "[{}] at line {}: missing `{key}`",
                    section.name, section.line
                ),
            )
        }),
    }
}

fn parse_list<T: std::str::FromStr>(
    section: &CfgSection,
    key: &str,
    path: &Path,
) -> Result<Vec<T>, DetectError> {
    let Some(value) = section.get(key) else {
        return Ok(Vec::new());
    };
    value
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| {
            s.parse::<T>().map_err(|_| {
                DetectError::model(
                    path,
                    format!(
                        "[{}] at line {}: bad `{key}` entry `{s}`",
                        section.name, section.line
                    ),
                )
            })
        })
        .collect()
}

impl DarknetCfg {
    /// Reads and analyses a cfg file.
    pub fn from_file(path: &Path) -> Result<Self, DetectError> {
        let text = std::fs::read_to_string(path).map_err(|e| DetectError::io(path, e))?;
        Self::parse(&text, path)
    }

    /// Analyses cfg text; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self, DetectError> {
        let sections = parse_sections(text, path)?;
        let Some(net) = sections
            .first()
            .filter(|s| s.name == "net" || s.name == "network")
        else {
            return Err(DetectError::model(path, "the first section must be [net]"));
        };
        let width = get_usize(net, "width", None, path)?;
        let height = get_usize(net, "height", None, path)?;
        let channels = get_usize(net, "channels", Some(3), path)?;
        if width == 0 || height == 0 || channels == 0 {
            return Err(DetectError::model(
                path,
                "[net] width, height and channels must be positive",
            ));
        }
        // Output channels of every layer, to size convolution kernels.
        let mut layer_channels: Vec<usize> = Vec::new();
        let mut weight_count = 0usize;
        let mut yolo_heads = Vec::new();
        for section in &sections[1..] {
            let input = layer_channels.last().copied().unwrap_or(channels);
            let index = layer_channels.len();
            let out = match section.name.as_str() {
                "convolutional" => {
                    let filters = get_usize(section, "filters", Some(1), path)?;
                    let size = get_usize(section, "size", Some(1), path)?;
                    let groups = get_usize(section, "groups", Some(1), path)?.max(1);
                    let batch_normalize =
                        get_usize(section, "batch_normalize", Some(0), path)? != 0;
                    if input % groups != 0 {
                        return Err(DetectError::model(
                            path,
                            format!("[convolutional] at line {}: {input} input channels not divisible by groups={groups}", section.line),
                        ));
                    }
                    let per_filter = if batch_normalize { 4 } else { 1 };
                    weight_count += filters * per_filter + filters * (input / groups) * size * size;
                    filters
                }
                "route" => {
                    let layers: Vec<i64> = parse_list(section, "layers", path)?;
                    if layers.is_empty() {
                        return Err(DetectError::model(
                            path,
                            format!("[route] at line {}: no `layers`", section.line),
                        ));
                    }
                    let mut sum = 0;
                    for l in layers {
                        let absolute = if l < 0 { index as i64 + l } else { l };
                        let Some(c) = usize::try_from(absolute)
                            .ok()
                            .and_then(|a| layer_channels.get(a))
                        else {
                            return Err(DetectError::model(
                                path,
                                format!(
                                    "[route] at line {}: layer {l} does not exist",
                                    section.line
                                ),
                            ));
                        };
                        sum += c;
                    }
                    let groups = get_usize(section, "groups", Some(1), path)?.max(1);
                    sum / groups
                }
                "shortcut" | "maxpool" | "upsample" | "dropout" | "avgpool" | "reorg" => {
                    if section.name == "reorg" {
                        let stride = get_usize(section, "stride", Some(2), path)?;
                        input * stride * stride
                    } else {
                        input
                    }
                }
                "yolo" => {
                    let classes = get_usize(section, "classes", Some(20), path)?;
                    let mask: Vec<usize> = parse_list(section, "mask", path)?;
                    let flat: Vec<f32> = parse_list(section, "anchors", path)?;
                    if flat.len() % 2 != 0 {
                        return Err(DetectError::model(
                            path,
                            format!(
                                "[yolo] at line {}: odd number of anchor values",
                                section.line
                            ),
                        ));
                    }
                    let anchors: Vec<(f32, f32)> =
                        flat.chunks_exact(2).map(|c| (c[0], c[1])).collect();
                    if let Some(bad) = mask.iter().find(|&&m| m >= anchors.len()) {
                        return Err(DetectError::model(
                            path,
                            format!("[yolo] at line {}: mask {bad} has no anchor", section.line),
                        ));
                    }
                    let scale_x_y = match section.get("scale_x_y") {
                        Some(v) => v.parse::<f32>().map_err(|_| {
                            DetectError::model(
                                path,
                                format!("[yolo] at line {}: bad scale_x_y `{v}`", section.line),
                            )
                        })?,
                        None => 1.0,
                    };
                    yolo_heads.push(YoloHead {
                        mask,
                        anchors,
                        classes,
                        scale_x_y,
                    });
                    input
                }
                other => {
                    return Err(DetectError::model(
                        path,
                        format!(
                            "[{other}] at line {}: layer type not supported by the size check",
                            section.line
                        ),
                    ))
                }
            };
            layer_channels.push(out);
        }
        if yolo_heads.is_empty() {
            return Err(DetectError::model(
                path,
                "no [yolo] layer: not a YOLO detector",
            ));
        }
        Ok(Self {
            width,
            height,
            channels,
            yolo_heads,
            weight_count,
        })
    }

    /// Number of classes of the heads (they must agree).
    pub fn classes(&self, path: &Path) -> Result<usize, DetectError> {
        let first = self.yolo_heads[0].classes;
        if self.yolo_heads.iter().any(|h| h.classes != first) {
            return Err(DetectError::model(
                path,
                "the [yolo] heads disagree on `classes`",
            ));
        }
        Ok(first)
    }

    /// Checks that a weights file has exactly the size this cfg needs.
    pub fn check_weights_file(&self, weights: &Path) -> Result<(), DetectError> {
        let mut file = std::fs::File::open(weights).map_err(|e| DetectError::io(weights, e))?;
        let actual = file
            .metadata()
            .map_err(|e| DetectError::io(weights, e))?
            .len();
        let mut header = [0u8; 12];
        use std::io::Read;
        file.read_exact(&mut header).map_err(|_| {
            DetectError::model(
                weights,
                format!("truncated: {actual} bytes, not even a darknet header"),
            )
        })?;
        let major = i32::from_le_bytes([header[0], header[1], header[2], header[3]]);
        let minor = i32::from_le_bytes([header[4], header[5], header[6], header[7]]);
        let seen_bytes = if major * 10 + minor >= 2 && major < 1000 && minor < 1000 {
            8
        } else {
            4
        };
        let expected = 12 + seen_bytes + 4 * self.weight_count as u64;
        if actual != expected {
            let what = if actual < expected {
                "truncated"
            } else {
                "too long"
            };
            return Err(DetectError::model(
                weights,
                format!(
                    "{what}: {actual} bytes, but the cfg needs {expected} ({} weights after a \
                     {}-byte header, version {major}.{minor}); wrong or damaged weights file",
                    self.weight_count,
                    12 + seen_bytes
                ),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TINY: &str = "[net]\nwidth=32\nheight=16\nchannels=3\n\
        [convolutional]\nfilters=8\nsize=3\nbatch_normalize=1\n\
        [convolutional]\nfilters=8\nsize=3\ngroups=8\nbatch_normalize=1\n\
        [route]\nlayers=-1,-2\n\
        [convolutional]\nfilters=21\nsize=1\n\
        [yolo]\nmask=0,1,2\nanchors=1,2, 3,4, 5,6\nclasses=2\nscale_x_y=1.05\n";

    #[test]
    fn counts_weights_of_a_hand_computed_network() {
        let cfg = DarknetCfg::parse(TINY, Path::new("tiny.cfg")).unwrap();
        // conv1: 8*4 + 8*3*9 = 248; conv2 (depthwise): 8*4 + 8*1*9 = 104;
        // route -> 16 channels; conv3: 21 + 21*16 = 357.
        assert_eq!(cfg.weight_count, 248 + 104 + 357);
        assert_eq!((cfg.width, cfg.height), (32, 16));
        assert_eq!(cfg.yolo_heads[0].anchors[2], (5.0, 6.0));
        assert_eq!(cfg.yolo_heads[0].scale_x_y, 1.05);
        assert_eq!(cfg.classes(Path::new("tiny.cfg")).unwrap(), 2);
    }

    #[test]
    fn bad_cfgs_name_the_line() {
        let err = DarknetCfg::parse("[net]\nwidth=32\nheight=x\n[yolo]\n", Path::new("a.cfg"))
            .unwrap_err();
        assert!(err.to_string().contains("height=x"), "{err}");
        let err = DarknetCfg::parse(
            "[net]\nwidth=8\nheight=8\n[route]\nlayers=-3\n[yolo]\n",
            Path::new("b.cfg"),
        )
        .unwrap_err();
        assert!(err.to_string().contains("line 4"), "{err}");
        assert!(DarknetCfg::parse("[net]\nwidth=8\nheight=8\n", Path::new("c.cfg")).is_err());
    }

    #[test]
    fn the_shared_model_has_exactly_its_weights() {
        let dir = sg_testdata::require("models/mobilenetv2-yolov3-nano-voc");
        let cfg = DarknetCfg::from_file(&dir.join("model.cfg")).unwrap();
        assert_eq!((cfg.width, cfg.height), (320, 320));
        assert_eq!(cfg.yolo_heads.len(), 2);
        assert_eq!(cfg.yolo_heads[0].mask, vec![3, 4, 5]);
        assert_eq!(cfg.classes(&dir).unwrap(), 20);
        cfg.check_weights_file(&dir.join("model.weights")).unwrap();
    }

    #[test]
    fn truncated_weights_are_detected() {
        let dir = sg_testdata::require("models/mobilenetv2-yolov3-nano-voc");
        let cfg = DarknetCfg::from_file(&dir.join("model.cfg")).unwrap();
        let bytes = std::fs::read(dir.join("model.weights")).unwrap();
        let scratch = sg_testdata::scratch_dir("sg-detect-truncated-weights");
        let cut = scratch.join("model.weights");
        std::fs::write(&cut, &bytes[..bytes.len() - 1000]).unwrap();
        let err = cfg.check_weights_file(&cut).unwrap_err();
        assert!(err.to_string().contains("truncated"), "{err}");
        std::fs::write(&cut, &bytes[..5]).unwrap();
        assert!(cfg
            .check_weights_file(&cut)
            .unwrap_err()
            .to_string()
            .contains("header"));
    }
}
