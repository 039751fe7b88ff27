//! Per-frame 2D annotation / detection files (`annotations.json`, schema version 1).
//!
//! sg-sim writes them for synthetic sequences, users may write them from any offline detector,
//! and sg-detect's annotation backend reads them. The schema:
//!
//! ```json
//! {
//!   "format": "sg-annotations",
//!   "version": 1,
//!   "image_width": 640,
//!   "image_height": 480,
//!   "frames": [
//!     {
//!       "timestamp": 1305031102.175304,
//!       "detections": [
//!         {"class": "person", "score": 1.0, "x": 100.5, "y": 50.0, "w": 80.0, "h": 200.0,
//!          "instance_id": 3, "visible_fraction": 0.85}
//!       ]
//!     }
//!   ]
//! }
//! ```
//!
//! - `timestamp`: the RGB frame's timestamp as in `rgb.txt`; lookups take the nearest frame
//!   within [`TIMESTAMP_TOLERANCE`] seconds.
//! - Box: `x, y` top-left corner, `w, h` size, in source-image pixels. Classes are PASCAL VOC
//!   names (`person`, `chair`, `tvmonitor`, ...).
//! - `score` in [0, 1]; `instance_id` and `visible_fraction` (in [0, 1]) are optional.
//! - A frame missing from the file, or with an empty list, has no detections.
//!
//! Numbers are written with shortest round-trip precision, so write-then-read is exact.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{DatasetError, Result};

/// The `format` tag of an annotation file.
pub const FORMAT_TAG: &str = "sg-annotations";
/// The schema version this crate reads and writes.
pub const FORMAT_VERSION: u32 = 1;
/// Frames are looked up by nearest timestamp within this many seconds.
pub const TIMESTAMP_TOLERANCE: f64 = 1e-4;
/// The usual file name inside a sequence directory.
pub const ANNOTATIONS_FILE_NAME: &str = "annotations.json";

/// One annotated (or detected) 2D box.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AnnotatedBox {
    /// PASCAL VOC class name, e.g. `person`.
    pub class: String,
    /// Confidence in [0, 1] (1 for ground truth).
    pub score: f64,
    /// Left edge, pixels.
    pub x: f64,
    /// Top edge, pixels.
    pub y: f64,
    /// Width, pixels.
    pub w: f64,
    /// Height, pixels.
    pub h: f64,
    /// Identity of the object instance across frames, when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub instance_id: Option<u32>,
    /// Fraction of the object that is visible (not occluded), in [0, 1], when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub visible_fraction: Option<f64>,
}

/// The boxes of one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameAnnotations {
    /// The RGB frame's timestamp (seconds).
    pub timestamp: f64,
    /// Its boxes (may be empty).
    #[serde(default)]
    pub detections: Vec<AnnotatedBox>,
}

/// A whole annotation file: image size and per-frame boxes, kept sorted by timestamp.
#[derive(Debug, Clone, PartialEq)]
pub struct Annotations {
    /// Source image width in pixels.
    pub image_width: u32,
    /// Source image height in pixels.
    pub image_height: u32,
    frames: Vec<FrameAnnotations>,
}

#[derive(Serialize, Deserialize)]
struct AnnotationsFile {
    format: String,
    version: u32,
    image_width: u32,
    image_height: u32,
    #[serde(default)]
    frames: Vec<FrameAnnotations>,
}

impl Annotations {
    /// An empty annotation set for images of the given size.
    pub fn new(image_width: u32, image_height: u32) -> Self {
        Self {
            image_width,
            image_height,
            frames: Vec::new(),
        }
    }

    /// The frames, sorted by timestamp.
    pub fn frames(&self) -> &[FrameAnnotations] {
        &self.frames
    }

    /// Adds (or replaces) the boxes of the frame at `timestamp`, after validating them.
    pub fn insert(&mut self, timestamp: f64, detections: Vec<AnnotatedBox>) -> Result<()> {
        let frame = FrameAnnotations {
            timestamp,
            detections,
        };
        let index = self.frames.len();
        validate_frame(&frame, index).map_err(|(location, message)| {
            DatasetError::InvalidArgument {
                name: "annotations",
                reason: format!("{location}: {message}"),
            }
        })?;
        match self.position(timestamp) {
            Some(i) => self.frames[i] = frame,
            None => {
                let at = self.frames.partition_point(|f| f.timestamp < timestamp);
                self.frames.insert(at, frame);
            }
        }
        Ok(())
    }

    fn position(&self, timestamp: f64) -> Option<usize> {
        let split = self.frames.partition_point(|f| f.timestamp < timestamp);
        [split.checked_sub(1), Some(split)]
            .into_iter()
            .flatten()
            .filter(|&i| i < self.frames.len())
            .filter(|&i| (self.frames[i].timestamp - timestamp).abs() <= TIMESTAMP_TOLERANCE)
            .min_by(|&a, &b| {
                (self.frames[a].timestamp - timestamp)
                    .abs()
                    .total_cmp(&(self.frames[b].timestamp - timestamp).abs())
            })
    }

    /// The boxes of the frame nearest to `timestamp` within [`TIMESTAMP_TOLERANCE`]; empty when
    /// no frame is that close (no detections).
    pub fn detections_at(&self, timestamp: f64) -> &[AnnotatedBox] {
        self.position(timestamp)
            .map(|i| self.frames[i].detections.as_slice())
            .unwrap_or(&[])
    }

    /// Parses annotation JSON; `source` names the file in errors.
    pub fn parse(text: &str, source: &Path) -> Result<Self> {
        let file: AnnotationsFile = serde_json::from_str(text).map_err(|e| DatasetError::Json {
            path: source.to_path_buf(),
            error: e,
        })?;
        let schema = |location: &str, message: String| DatasetError::Schema {
            path: source.to_path_buf(),
            location: location.to_owned(),
            message,
        };
        if file.format != FORMAT_TAG {
            return Err(schema(
                "format",
                format!("expected \"{FORMAT_TAG}\", found \"{}\"", file.format),
            ));
        }
        if file.version != FORMAT_VERSION {
            return Err(schema(
                "version",
                format!(
                    "unsupported version {}, this reader knows {FORMAT_VERSION}",
                    file.version
                ),
            ));
        }
        if file.image_width == 0 || file.image_height == 0 {
            return Err(schema(
                "image_width/image_height",
                "image size must be positive".into(),
            ));
        }
        for (index, frame) in file.frames.iter().enumerate() {
            validate_frame(frame, index)
                .map_err(|(location, message)| schema(&location, message))?;
        }
        let mut order: Vec<usize> = (0..file.frames.len()).collect();
        order.sort_by(|&a, &b| {
            file.frames[a]
                .timestamp
                .total_cmp(&file.frames[b].timestamp)
        });
        for pair in order.windows(2) {
            let (a, b) = (&file.frames[pair[0]], &file.frames[pair[1]]);
            if b.timestamp - a.timestamp <= TIMESTAMP_TOLERANCE {
                let (first, second) = (pair[0].min(pair[1]), pair[0].max(pair[1]));
                return Err(schema(
                    &format!("frames[{second}].timestamp"),
                    format!(
                        "{} is within {TIMESTAMP_TOLERANCE} s of frames[{first}] ({}): ambiguous frame",
                        file.frames[second].timestamp, file.frames[first].timestamp
                    ),
                ));
            }
        }
        let mut frames = file.frames;
        frames.sort_by(|a, b| a.timestamp.total_cmp(&b.timestamp));
        Ok(Self {
            image_width: file.image_width,
            image_height: file.image_height,
            frames,
        })
    }

    /// Reads an annotation file.
    pub fn read(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| DatasetError::io(path, e))?;
        Self::parse(&text, path)
    }

    /// The JSON text of the file (pretty-printed, frames in time order).
    pub fn to_json(&self) -> String {
        let file = AnnotationsFile {
            format: FORMAT_TAG.to_owned(),
            version: FORMAT_VERSION,
            image_width: self.image_width,
            image_height: self.image_height,
            frames: self.frames.clone(),
        };
        // Serialising plain structs of strings and finite numbers cannot fail.
        serde_json::to_string_pretty(&file).unwrap_or_default() + "\n"
    }

    /// Writes the file.
    pub fn write(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        std::fs::write(path, self.to_json()).map_err(|e| DatasetError::io(path, e))
    }
}

fn validate_frame(frame: &FrameAnnotations, index: usize) -> Result<(), (String, String)> {
    let here = |field: &str| format!("frames[{index}].{field}");
    if !frame.timestamp.is_finite() {
        return Err((
            here("timestamp"),
            format!("{} is not finite", frame.timestamp),
        ));
    }
    for (d, detection) in frame.detections.iter().enumerate() {
        let at = |field: &str| format!("frames[{index}].detections[{d}].{field}");
        if detection.class.trim().is_empty() {
            return Err((at("class"), "class name is empty".into()));
        }
        if !(0.0..=1.0).contains(&detection.score) {
            return Err((at("score"), format!("{} is not in [0, 1]", detection.score)));
        }
        for (name, value) in [("x", detection.x), ("y", detection.y)] {
            if !value.is_finite() {
                return Err((at(name), format!("{value} is not finite")));
            }
        }
        for (name, value) in [("w", detection.w), ("h", detection.h)] {
            if !(value.is_finite() && value >= 0.0) {
                return Err((at(name), format!("{value} must be a finite size >= 0")));
            }
        }
        if let Some(fraction) = detection.visible_fraction {
            if !(0.0..=1.0).contains(&fraction) {
                return Err((
                    at("visible_fraction"),
                    format!("{fraction} is not in [0, 1]"),
                ));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn person(x: f64) -> AnnotatedBox {
        AnnotatedBox {
            class: "person".into(),
            score: 0.75,
            x,
            y: 50.0,
            w: 80.0,
            h: 200.0,
            instance_id: Some(3),
            visible_fraction: Some(0.85),
        }
    }

    #[test]
    fn contract_example_parses() {
        let text = r#"{"format": "sg-annotations", "version": 1, "image_width": 640,
          "image_height": 480, "frames": [{"timestamp": 1305031102.175304, "detections": [
          {"class": "person", "score": 1.0, "x": 100.5, "y": 50.0, "w": 80.0, "h": 200.0,
           "instance_id": 3, "visible_fraction": 0.85}]}]}"#;
        let annotations = Annotations::parse(text, Path::new("a.json")).unwrap();
        let boxes = annotations.detections_at(1305031102.17535);
        assert_eq!(boxes.len(), 1);
        assert_eq!(boxes[0].x, 100.5);
        assert_eq!(boxes[0].instance_id, Some(3));
        assert!(annotations.detections_at(1305031102.1756).is_empty());
    }

    #[test]
    fn round_trip_is_exact() {
        let mut annotations = Annotations::new(640, 480);
        annotations
            .insert(2.0 / 3.0, vec![person(0.1 + 0.2)])
            .unwrap();
        annotations.insert(0.1, vec![]).unwrap();
        let mut plain = person(1.0 / 7.0);
        plain.instance_id = None;
        plain.visible_fraction = None;
        annotations.insert(1e9 + 1.0 / 3.0, vec![plain]).unwrap();
        let json = annotations.to_json();
        assert!(
            !json.contains("null"),
            "optional fields are omitted, not null"
        );
        let back = Annotations::parse(&json, Path::new("x.json")).unwrap();
        assert_eq!(back, annotations);
        assert_eq!(back.frames()[0].timestamp, 0.1, "frames are sorted by time");
    }

    #[test]
    fn schema_violations_are_located() {
        let bad = |body: &str| {
            let text = format!(
                r#"{{"format": "sg-annotations", "version": 1, "image_width": 640, "image_height": 480, "frames": [{body}]}}"#
            );
            Annotations::parse(&text, Path::new("ann.json"))
                .unwrap_err()
                .to_string()
        };
        let message = bad(
            r#"{"timestamp": 1.0, "detections": [{"class": "chair", "score": 1.5, "x": 0, "y": 0, "w": 1, "h": 1}]}"#,
        );
        assert!(
            message.contains("ann.json: frames[0].detections[0].score"),
            "{message}"
        );
        let message = bad(r#"{"timestamp": 1.0}, {"timestamp": 1.00005}"#);
        assert!(message.contains("frames[1].timestamp"), "{message}");
        let message = bad(r#"{"timestamp": 1.0, "detections": [{"class": "chair"}]}"#);
        assert!(
            message.starts_with("ann.json: missing field `score` at line 1"),
            "{message}"
        );
        let text = r#"{"format": "other", "version": 1, "image_width": 1, "image_height": 1}"#;
        let message = Annotations::parse(text, Path::new("o.json"))
            .unwrap_err()
            .to_string();
        assert!(message.contains("format"), "{message}");
    }
}
