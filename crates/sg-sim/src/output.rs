//! Writes a sequence directory: the TUM layout through sg-dataset's writer (`rgb/`, `depth/`,
//! `rgb.txt`, `depth.txt`, `associations.txt`, `groundtruth.txt`, `annotations.json`), plus
//! `masks/` with `masks.txt`, `objects.json` and `camera.yaml`.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use image::{GrayImage, ImageBuffer, Luma, RgbImage};
use serde::Serialize;
use sg_dataset::{AnnotatedBox, Annotations, TumSequenceWriter};
use sg_geometry::trajectory::Trajectory;
use sg_geometry::PinholeCamera;

use crate::error::{Result, SimError};
use crate::sim::{orb_slam_settings, WorldObject};

/// Name of the dynamic-mask list file.
pub const MASKS_FILE_NAME: &str = "masks.txt";
/// Name of the static-object file.
pub const OBJECTS_FILE_NAME: &str = "objects.json";
/// Name of the camera settings file.
pub const CAMERA_FILE_NAME: &str = "camera.yaml";

/// The frame convention of `objects.json`, written into the file.
pub const OBJECTS_FRAME: &str = "world = camera frame of the first frame (x right, y down, z forward; metres), \
the frame of groundtruth.txt; a box is centre + rotation world_from_box + full size along the box axes";

#[derive(Serialize)]
struct ObjectsFile<'a> {
    format: &'static str,
    version: u32,
    sequence: &'a str,
    frame: &'static str,
    objects: &'a [WorldObject],
}

/// An output sequence being written.
#[derive(Debug)]
pub struct SequenceOutput {
    writer: TumSequenceWriter,
    root: PathBuf,
    masks: BufWriter<File>,
    annotations: Annotations,
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> SimError + '_ {
    move |source| SimError::Io {
        path: path.to_path_buf(),
        source,
    }
}

impl SequenceOutput {
    /// Creates (or reuses) the directory `root` and checks it is writable; writes
    /// `camera.yaml` for `camera`.
    ///
    /// A directory that already holds a sequence (`rgb.txt`) is refused unless `overwrite`;
    /// with `overwrite` its previous frames, masks and lists are removed first.
    pub fn create(
        root: &Path,
        camera: &PinholeCamera,
        width: u32,
        height: u32,
        overwrite: bool,
    ) -> Result<Self> {
        if root.exists() && !root.is_dir() {
            return Err(SimError::OutputDir {
                path: root.to_path_buf(),
                reason: "exists and is not a directory".into(),
            });
        }
        if root.join("rgb.txt").exists() {
            if !overwrite {
                return Err(SimError::OutputDir {
                    path: root.to_path_buf(),
                    reason: "already holds a sequence (rgb.txt); choose another folder or ask \
                             to overwrite it"
                        .into(),
                });
            }
            for dir in ["rgb", "depth", "masks"] {
                let d = root.join(dir);
                if d.is_dir() {
                    std::fs::remove_dir_all(&d).map_err(io(&d))?;
                }
            }
        }
        std::fs::create_dir_all(root).map_err(|e| SimError::OutputDir {
            path: root.to_path_buf(),
            reason: e.to_string(),
        })?;
        let probe = root.join(".sg-sim-write-test");
        File::create(&probe).map_err(|e| SimError::OutputDir {
            path: root.to_path_buf(),
            reason: e.to_string(),
        })?;
        let _ = std::fs::remove_file(&probe);
        let writer = TumSequenceWriter::create(root)?;
        let masks_dir = root.join("masks");
        std::fs::create_dir_all(&masks_dir).map_err(io(&masks_dir))?;
        let masks_path = root.join(MASKS_FILE_NAME);
        let mut masks = BufWriter::new(File::create(&masks_path).map_err(io(&masks_path))?);
        masks
            .write_all(b"# dynamic masks: 255 where a person is the nearest surface\n# timestamp filename\n")
            .map_err(io(&masks_path))?;
        let camera_path = root.join(CAMERA_FILE_NAME);
        std::fs::write(&camera_path, orb_slam_settings(camera)).map_err(io(&camera_path))?;
        Ok(Self {
            writer,
            root: root.to_path_buf(),
            masks,
            annotations: Annotations::new(width, height),
        })
    }

    /// Writes one frame's images, mask and annotations.
    pub fn write_frame(
        &mut self,
        timestamp: f64,
        rgb: &RgbImage,
        depth: &ImageBuffer<Luma<u16>, Vec<u16>>,
        mask: &GrayImage,
        detections: Vec<AnnotatedBox>,
    ) -> Result<()> {
        self.writer.write_frame(timestamp, rgb, timestamp, depth)?;
        let relative = format!("masks/{timestamp:.6}.png");
        let path = self.root.join(&relative);
        mask.save(&path).map_err(|source| SimError::Image {
            path: path.clone(),
            source,
        })?;
        let list = self.root.join(MASKS_FILE_NAME);
        writeln!(self.masks, "{timestamp:.6} {relative}").map_err(io(&list))?;
        self.masks.flush().map_err(io(&list))?;
        self.annotations.insert(timestamp, detections)?;
        Ok(())
    }

    /// Writes `objects.json`.
    pub fn write_objects(&self, objects: &[WorldObject], sequence: &str) -> Result<()> {
        let path = self.root.join(OBJECTS_FILE_NAME);
        let file = ObjectsFile {
            format: "sg-sim-objects",
            version: 1,
            sequence,
            frame: OBJECTS_FRAME,
            objects,
        };
        let text = serde_json::to_string_pretty(&file).map_err(|source| SimError::Json {
            path: path.clone(),
            source,
        })?;
        std::fs::write(&path, text + "\n").map_err(io(&path))
    }

    /// Writes `groundtruth.txt` and `annotations.json`, flushes, and returns the directory.
    pub fn finish(self, groundtruth: &Trajectory) -> Result<PathBuf> {
        self.writer.write_groundtruth(groundtruth)?;
        self.writer.write_annotations(&self.annotations)?;
        Ok(self.writer.finish()?)
    }
}
