#![doc = include_str!("../README.md")]

pub mod annotation;
pub mod classes;
pub mod darknet_cfg;
pub mod detection;
pub mod draw;
mod error;
pub mod image_io;
pub mod locate;
#[cfg(feature = "opencv")]
pub mod opencv_dnn;
pub mod worker;

pub use annotation::AnnotationDetector;
pub use classes::{
    canonical_name, coco_to_voc, voc_to_coco, ClassInfo, ClassTable, COCO_CLASSES, VOC_CLASSES,
};
pub use detection::{non_maximum_suppression, BoundingBox, Detection, DetectionInput, Detector};
pub use error::{DetectError, ErrorKind};
pub use image::RgbImage;
pub use image_io::{decode_rgb_image, load_rgb_image, load_rgb_image_with, ImageDecoder};
pub use worker::{DetectionStatus, DetectionWorker, FrameDetections, WorkerConfig, WorkerStats};
