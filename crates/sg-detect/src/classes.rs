//! Class tables: names in the model's output order, with a dynamic flag and a dynamic weight.
//!
//! The rest of sg-slam speaks **PASCAL VOC names** (`person`, `chair`, `tvmonitor`, `sofa`,
//! `diningtable`, ...). A COCO model's classes are renamed to their VOC equivalent where one
//! exists ([`coco_to_voc`]: `tv` -> `tvmonitor`, `couch` -> `sofa`, `dining table` ->
//! `diningtable`, ...); the other COCO classes keep their COCO names (`cup`, `laptop`, ...).
//!
//! Two per-class properties drive SG-SLAM (SG-SLAM.md §2-§4):
//! - `dynamic`: the class is a *moving-object* class. Its boxes prune LK pairs before the
//!   fundamental-matrix fit, are rejected wholesale in the semantic-only (S) mode, are masked out
//!   of the map cloud and never become semantic objects. Default: `person` only.
//! - `dynamic_weight` `w >= 1`: the epipolar test of the fused (S+G) mode calls a keypoint inside
//!   a box of this class static iff `d * w < eps`. Defaults (the thesis): person 5, chair 2,
//!   every other class 1. A chair thus stays a static, mappable object but its keypoints face a
//!   stricter test.
//!
//! Both can be overridden from YAML ([`ClassTable::apply_yaml_str`]):
//!
//! ```
//! use sg_detect::ClassTable;
//!
//! let mut table = ClassTable::voc();
//! table.apply_yaml_str("
//! classes:
//!   chair: { weight: 3.0 }
//!   dog: { dynamic: true, weight: 4.0 }
//!   'potted plant': { weight: 1.5 }   # COCO spelling is accepted
//! ").unwrap();
//! assert_eq!(table.dynamic_weight_of("chair"), Some(3.0));
//! assert!(table.is_dynamic(table.id_of("dog").unwrap()));
//! assert_eq!(table.dynamic_weight_of("pottedplant"), Some(1.5));
//! ```

use std::collections::HashMap;
use std::path::Path;

use crate::DetectError;

/// The 20 PASCAL VOC classes in the standard (alphabetical) index order.
pub const VOC_CLASSES: [&str; 20] = [
    "aeroplane",
    "bicycle",
    "bird",
    "boat",
    "bottle",
    "bus",
    "car",
    "cat",
    "chair",
    "cow",
    "diningtable",
    "dog",
    "horse",
    "motorbike",
    "person",
    "pottedplant",
    "sheep",
    "sofa",
    "train",
    "tvmonitor",
];

/// The 80 COCO classes in the standard detector index order (person = 0), COCO spelling.
pub const COCO_CLASSES: [&str; 80] = [
    "person",
    "bicycle",
    "car",
    "motorcycle",
    "airplane",
    "bus",
    "train",
    "truck",
    "boat",
    "traffic light",
    "fire hydrant",
    "stop sign",
    "parking meter",
    "bench",
    "bird",
    "cat",
    "dog",
    "horse",
    "sheep",
    "cow",
    "elephant",
    "bear",
    "zebra",
    "giraffe",
    "backpack",
    "umbrella",
    "handbag",
    "tie",
    "suitcase",
    "frisbee",
    "skis",
    "snowboard",
    "sports ball",
    "kite",
    "baseball bat",
    "baseball glove",
    "skateboard",
    "surfboard",
    "tennis racket",
    "bottle",
    "wine glass",
    "cup",
    "fork",
    "knife",
    "spoon",
    "bowl",
    "banana",
    "apple",
    "sandwich",
    "orange",
    "broccoli",
    "carrot",
    "hot dog",
    "pizza",
    "donut",
    "cake",
    "chair",
    "couch",
    "potted plant",
    "bed",
    "dining table",
    "toilet",
    "tv",
    "laptop",
    "mouse",
    "remote",
    "keyboard",
    "cell phone",
    "microwave",
    "oven",
    "toaster",
    "sink",
    "refrigerator",
    "book",
    "clock",
    "vase",
    "scissors",
    "teddy bear",
    "hair drier",
    "toothbrush",
];

/// COCO name -> VOC name, for the classes whose spelling differs (all 20 VOC classes exist in
/// COCO; the other 14 are spelled alike).
const COCO_VOC_RENAMES: [(&str, &str); 6] = [
    ("airplane", "aeroplane"),
    ("motorcycle", "motorbike"),
    ("couch", "sofa"),
    ("potted plant", "pottedplant"),
    ("dining table", "diningtable"),
    ("tv", "tvmonitor"),
];

/// The VOC name of a COCO class, when the class exists in VOC (`"tv"` -> `Some("tvmonitor")`,
/// `"person"` -> `Some("person")`, `"cup"` -> `None`).
pub fn coco_to_voc(coco_name: &str) -> Option<&'static str> {
    if let Some((_, voc)) = COCO_VOC_RENAMES.iter().find(|(c, _)| *c == coco_name) {
        return Some(voc);
    }
    VOC_CLASSES.iter().copied().find(|v| *v == coco_name)
}

/// The COCO name of a VOC class (`"tvmonitor"` -> `Some("tv")`); `None` for non-VOC names.
pub fn voc_to_coco(voc_name: &str) -> Option<&'static str> {
    if let Some((coco, _)) = COCO_VOC_RENAMES.iter().find(|(_, v)| *v == voc_name) {
        return Some(coco);
    }
    if !VOC_CLASSES.contains(&voc_name) {
        return None;
    }
    COCO_CLASSES.iter().copied().find(|c| *c == voc_name)
}

/// The system-vocabulary name of a class name from any model: the VOC name when the class is
/// a VOC class under its COCO spelling, otherwise the name itself (trimmed).
pub fn canonical_name(name: &str) -> String {
    let trimmed = name.trim();
    coco_to_voc(trimmed)
        .map(str::to_string)
        .unwrap_or_else(|| trimmed.to_string())
}

/// Default dynamic weight of person (SG-SLAM thesis).
pub const DEFAULT_PERSON_WEIGHT: f64 = 5.0;
/// Default dynamic weight of chair (SG-SLAM thesis).
pub const DEFAULT_CHAIR_WEIGHT: f64 = 2.0;

/// One class of a [`ClassTable`].
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ClassInfo {
    /// Name in the system vocabulary (VOC names where a VOC class exists).
    pub name: String,
    /// Name as the model (or its class file) spells it, e.g. `"tv"` for a COCO model.
    pub model_name: String,
    /// Moving-object class (see the [module docs](self)).
    pub dynamic: bool,
    /// Epipolar weight `w >= 1` (see the [module docs](self)).
    pub dynamic_weight: f64,
}

impl ClassInfo {
    /// A class with the default flag and weight for its name: person dynamic with weight 5,
    /// chair static with weight 2, everything else static with weight 1.
    pub fn with_defaults(model_name: &str) -> Self {
        let model_name = model_name.trim().to_string();
        let name = canonical_name(&model_name);
        let (dynamic, dynamic_weight) = match name.as_str() {
            "person" => (true, DEFAULT_PERSON_WEIGHT),
            "chair" => (false, DEFAULT_CHAIR_WEIGHT),
            _ => (false, 1.0),
        };
        Self {
            name,
            model_name,
            dynamic,
            dynamic_weight,
        }
    }
}

/// Class names in a model's output order, with dynamic flags and weights.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ClassTable {
    classes: Vec<ClassInfo>,
}

impl ClassTable {
    /// A table from class names in model order, with the default flags and weights
    /// (person dynamic with weight 5, chair weight 2, everything else static with weight 1).
    /// Names are mapped to the system vocabulary with [`canonical_name`].
    ///
    /// Errors on an empty list, an empty name or a name that appears twice.
    pub fn from_names<S: AsRef<str>>(names: &[S]) -> Result<Self, DetectError> {
        if names.is_empty() {
            return Err(DetectError::config(None, "class table has no classes"));
        }
        let mut classes = Vec::with_capacity(names.len());
        let mut seen = HashMap::new();
        for (index, raw) in names.iter().enumerate() {
            let model_name = raw.as_ref().trim().to_string();
            if model_name.is_empty() {
                return Err(DetectError::config(
                    None,
                    format!("class {index} has an empty name"),
                ));
            }
            let info = ClassInfo::with_defaults(&model_name);
            if let Some(previous) = seen.insert(info.name.clone(), index) {
                return Err(DetectError::config(
                    None,
                    format!(
                        "class `{}` appears twice (indices {previous} and {index})",
                        info.name
                    ),
                ));
            }
            classes.push(info);
        }
        Ok(Self { classes })
    }

    /// The 20 PASCAL VOC classes ([`VOC_CLASSES`]) with default flags and weights.
    pub fn voc() -> Self {
        Self::from_builtin(&VOC_CLASSES)
    }

    /// The 80 COCO classes ([`COCO_CLASSES`] order) with VOC names where they exist, default
    /// flags and weights.
    pub fn coco() -> Self {
        Self::from_builtin(&COCO_CLASSES)
    }

    fn from_builtin(names: &[&str]) -> Self {
        Self {
            classes: names.iter().map(|n| ClassInfo::with_defaults(n)).collect(),
        }
    }

    /// Reads a class-names file (one name per line, in model order, like darknet's
    /// `classes.txt` / `voc.names`; blank lines and `#` comments are skipped).
    pub fn from_names_file(path: &Path) -> Result<Self, DetectError> {
        let text = std::fs::read_to_string(path).map_err(|e| DetectError::io(path, e))?;
        let names: Vec<&str> = text
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty() && !l.starts_with('#'))
            .collect();
        Self::from_names(&names).map_err(|e| match e {
            DetectError::InvalidConfig { reason, .. } => DetectError::config(Some(path), reason),
            other => other,
        })
    }

    /// Number of classes.
    pub fn len(&self) -> usize {
        self.classes.len()
    }

    /// Whether the table is empty (never true for a table built by this crate).
    pub fn is_empty(&self) -> bool {
        self.classes.is_empty()
    }

    /// The class with index `id`.
    pub fn get(&self, id: usize) -> Option<&ClassInfo> {
        self.classes.get(id)
    }

    /// The system-vocabulary name of class `id`.
    pub fn name(&self, id: usize) -> Option<&str> {
        self.classes.get(id).map(|c| c.name.as_str())
    }

    /// All classes in model order.
    pub fn iter(&self) -> impl Iterator<Item = &ClassInfo> {
        self.classes.iter()
    }

    /// Index of a class by name; accepts the system name, the model's spelling and the COCO
    /// spelling of a VOC class.
    pub fn id_of(&self, name: &str) -> Option<usize> {
        let canonical = canonical_name(name);
        self.classes
            .iter()
            .position(|c| c.name == canonical || c.model_name == name.trim())
    }

    /// Whether class `id` is a moving-object class (false for unknown ids).
    pub fn is_dynamic(&self, id: usize) -> bool {
        self.classes.get(id).is_some_and(|c| c.dynamic)
    }

    /// Epipolar weight of class `id` (1 for unknown ids).
    pub fn dynamic_weight(&self, id: usize) -> f64 {
        self.classes.get(id).map_or(1.0, |c| c.dynamic_weight)
    }

    /// Epipolar weight of a class by name, `None` when the class is not in the table.
    pub fn dynamic_weight_of(&self, name: &str) -> Option<f64> {
        self.id_of(name).map(|id| self.classes[id].dynamic_weight)
    }

    /// Sets the flag and weight of a class by name.
    ///
    /// Errors when the class is unknown or the weight is not a finite number >= 1.
    pub fn set_dynamic(
        &mut self,
        name: &str,
        dynamic: bool,
        weight: f64,
    ) -> Result<(), DetectError> {
        let id = self.id_of(name).ok_or_else(|| {
            DetectError::config(
                None,
                format!("unknown class `{name}` (known: {})", self.names_list()),
            )
        })?;
        if !(weight.is_finite() && weight >= 1.0) {
            return Err(DetectError::config(
                None,
                format!("dynamic weight of `{name}` must be a finite number >= 1, got {weight}"),
            ));
        }
        self.classes[id].dynamic = dynamic;
        self.classes[id].dynamic_weight = weight;
        Ok(())
    }

    fn names_list(&self) -> String {
        self.classes
            .iter()
            .map(|c| c.name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// Applies YAML overrides (see [`ClassTableYaml`] for the schema) to this table.
    pub fn apply_yaml_str(&mut self, yaml: &str) -> Result<(), DetectError> {
        self.apply_yaml_impl(yaml, None)
    }

    /// Reads a YAML file of overrides and applies it (see [`ClassTableYaml`]).
    pub fn apply_yaml_file(&mut self, path: &Path) -> Result<(), DetectError> {
        let text = std::fs::read_to_string(path).map_err(|e| DetectError::io(path, e))?;
        self.apply_yaml_impl(&text, Some(path))
    }

    /// Builds a table from YAML alone: `names` (or `base: voc|coco`) gives the classes, then
    /// `classes` overrides apply (see [`ClassTableYaml`]).
    pub fn from_yaml_str(yaml: &str) -> Result<Self, DetectError> {
        Self::from_yaml_impl(yaml, None)
    }

    /// [`ClassTable::from_yaml_str`] on a file.
    pub fn from_yaml_file(path: &Path) -> Result<Self, DetectError> {
        let text = std::fs::read_to_string(path).map_err(|e| DetectError::io(path, e))?;
        Self::from_yaml_impl(&text, Some(path))
    }

    fn from_yaml_impl(yaml: &str, path: Option<&Path>) -> Result<Self, DetectError> {
        let parsed = parse_yaml(yaml, path)?;
        let mut table = match (&parsed.names, parsed.base.as_deref()) {
            (Some(_), Some(_)) => {
                return Err(DetectError::config(
                    path,
                    "give either `names` or `base`, not both",
                ))
            }
            (Some(names), None) => {
                Self::from_names(names).map_err(|e| relocate_config_error(e, path))?
            }
            (None, Some("voc")) => Self::voc(),
            (None, Some("coco")) => Self::coco(),
            (None, Some(other)) => {
                return Err(DetectError::config(
                    path,
                    format!("unknown `base: {other}` (expected voc or coco)"),
                ))
            }
            (None, None) => {
                return Err(DetectError::config(
                    path,
                    "needs `names: [...]` or `base: voc|coco`",
                ))
            }
        };
        table.apply_overrides(&parsed, path)?;
        Ok(table)
    }

    fn apply_yaml_impl(&mut self, yaml: &str, path: Option<&Path>) -> Result<(), DetectError> {
        let parsed = parse_yaml(yaml, path)?;
        if parsed.names.is_some() || parsed.base.is_some() {
            return Err(DetectError::config(
                path,
                "`names`/`base` cannot change the classes of a loaded model; only `classes` \
                 overrides apply here",
            ));
        }
        self.apply_overrides(&parsed, path)
    }

    fn apply_overrides(
        &mut self,
        parsed: &ClassTableYaml,
        path: Option<&Path>,
    ) -> Result<(), DetectError> {
        // Validate everything first so a bad entry leaves the table untouched.
        let mut updated = self.clone();
        for (name, entry) in &parsed.classes {
            let id = updated.id_of(name).ok_or_else(|| {
                DetectError::config(
                    path,
                    format!("unknown class `{name}` (known: {})", updated.names_list()),
                )
            })?;
            let current = &updated.classes[id];
            let dynamic = entry.dynamic.unwrap_or(current.dynamic);
            let weight = entry.weight.unwrap_or(current.dynamic_weight);
            updated
                .set_dynamic(name, dynamic, weight)
                .map_err(|e| relocate_config_error(e, path))?;
        }
        *self = updated;
        Ok(())
    }
}

fn relocate_config_error(error: DetectError, path: Option<&Path>) -> DetectError {
    match error {
        DetectError::InvalidConfig { reason, .. } => DetectError::config(path, reason),
        other => other,
    }
}

fn parse_yaml(yaml: &str, path: Option<&Path>) -> Result<ClassTableYaml, DetectError> {
    let mut options = serde_saphyr::Options::default();
    // A one-line message (with the line and column) rather than a source snippet.
    options.with_snippet = false;
    serde_saphyr::from_str_with_options(yaml, options)
        .map_err(|e| DetectError::config(path, e.to_string()))
}

/// Schema of the class-table YAML.
///
/// ```yaml
/// # Optional, only for ClassTable::from_yaml_*: the classes in model order ...
/// names: [background, person, chair]
/// # ... or a built-in table
/// base: voc            # voc | coco
/// # Per-class overrides; keys may use VOC or COCO spelling. Each field is optional.
/// classes:
///   person: { dynamic: true, weight: 5.0 }
///   chair: { weight: 2.0 }
/// ```
#[derive(Debug, Clone, Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClassTableYaml {
    /// Class names in model order.
    #[serde(default)]
    pub names: Option<Vec<String>>,
    /// Built-in table to start from (`voc` or `coco`).
    #[serde(default)]
    pub base: Option<String>,
    /// Per-class overrides, keyed by class name.
    #[serde(default)]
    pub classes: std::collections::BTreeMap<String, ClassOverride>,
}

/// One class's overrides in a [`ClassTableYaml`].
#[derive(Debug, Clone, Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClassOverride {
    /// New moving-object flag.
    #[serde(default)]
    pub dynamic: Option<bool>,
    /// New epipolar weight (>= 1).
    #[serde(default)]
    pub weight: Option<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_tables_have_the_standard_sizes_and_defaults() {
        let voc = ClassTable::voc();
        assert_eq!(voc.len(), 20);
        assert_eq!(voc.id_of("person"), Some(14));
        assert_eq!(voc.id_of("chair"), Some(8));
        assert!(voc.is_dynamic(14));
        assert!(!voc.is_dynamic(8));
        assert_eq!(voc.dynamic_weight(14), 5.0);
        assert_eq!(voc.dynamic_weight(8), 2.0);
        assert_eq!(voc.dynamic_weight(4), 1.0);
        let coco = ClassTable::coco();
        assert_eq!(coco.len(), 80);
        assert_eq!(coco.name(0), Some("person"));
        assert_eq!(coco.dynamic_weight(56), 2.0); // chair
        assert_eq!(coco.name(62), Some("tvmonitor"));
        assert_eq!(coco.get(62).unwrap().model_name, "tv");
        assert_eq!(coco.id_of("tv"), Some(62));
        assert_eq!(coco.id_of("tvmonitor"), Some(62));
    }

    #[test]
    fn every_voc_class_maps_to_a_coco_class_and_back() {
        for voc in VOC_CLASSES {
            let coco = voc_to_coco(voc).unwrap_or_else(|| panic!("{voc} has no COCO name"));
            assert!(COCO_CLASSES.contains(&coco), "{coco}");
            assert_eq!(coco_to_voc(coco), Some(voc));
        }
        let mapped = COCO_CLASSES
            .iter()
            .filter(|c| coco_to_voc(c).is_some())
            .count();
        assert_eq!(mapped, 20);
        assert_eq!(coco_to_voc("dining table"), Some("diningtable"));
        assert_eq!(coco_to_voc("couch"), Some("sofa"));
        assert_eq!(coco_to_voc("airplane"), Some("aeroplane"));
        assert_eq!(coco_to_voc("motorcycle"), Some("motorbike"));
        assert_eq!(coco_to_voc("potted plant"), Some("pottedplant"));
        assert_eq!(coco_to_voc("cup"), None);
        assert_eq!(voc_to_coco("cup"), None);
        // The COCO table speaks VOC names for all 20 shared classes.
        let coco = ClassTable::coco();
        for voc in VOC_CLASSES {
            assert!(coco.iter().any(|c| c.name == voc), "{voc}");
        }
    }

    #[test]
    fn yaml_overrides_apply_and_bad_ones_are_rejected_whole() {
        let mut table = ClassTable::voc();
        table
            .apply_yaml_str("classes:\n  person: { weight: 7 }\n  couch: { dynamic: true }\n")
            .unwrap();
        assert_eq!(table.dynamic_weight_of("person"), Some(7.0));
        assert!(table.is_dynamic(table.id_of("sofa").unwrap()));

        let before = table.clone();
        let err = table
            .apply_yaml_str("classes:\n  chair: { weight: 4 }\n  unicorn: { weight: 2 }\n")
            .unwrap_err();
        assert!(err.to_string().contains("unicorn"), "{err}");
        assert_eq!(table, before, "a failed override must not half-apply");

        let err = table
            .apply_yaml_str("classes:\n  chair: { weight: 0.5 }\n")
            .unwrap_err();
        assert!(err.to_string().contains(">= 1"), "{err}");
        let err = table
            .apply_yaml_str("classes:\n  chair: { wieght: 2 }\n")
            .unwrap_err();
        assert!(err.to_string().contains("line 2"), "{err}");
    }

    #[test]
    fn yaml_builds_custom_tables() {
        let table = ClassTable::from_yaml_str(
            "names: [background, person, tv]\nclasses:\n  background: { weight: 1.0 }\n",
        )
        .unwrap();
        assert_eq!(table.len(), 3);
        assert_eq!(table.name(2), Some("tvmonitor"));
        assert!(table.is_dynamic(1));
        let coco = ClassTable::from_yaml_str("base: coco\n").unwrap();
        assert_eq!(coco, ClassTable::coco());
        assert!(ClassTable::from_yaml_str("names: [a, a]\n").is_err());
        assert!(ClassTable::from_yaml_str("base: imagenet\n").is_err());
        assert!(ClassTable::from_yaml_str("classes: {}\n").is_err());
    }

    #[test]
    fn names_file_is_read_in_order() {
        let dir = std::env::temp_dir().join(format!("sg-detect-classes-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("classes.txt");
        std::fs::write(&path, "# comment\nperson\n\nchair\n").unwrap();
        let table = ClassTable::from_names_file(&path).unwrap();
        assert_eq!(table.len(), 2);
        assert_eq!(table.dynamic_weight(1), 2.0);
        std::fs::write(&path, "\n").unwrap();
        let err = ClassTable::from_names_file(&path).unwrap_err();
        assert!(err.to_string().contains("classes.txt"), "{err}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
