//! Writes TUM-layout sequences: `rgb/`, `depth/`, `rgb.txt`, `depth.txt`, `associations.txt`,
//! and optionally `groundtruth.txt` and `annotations.json`.
//!
//! List lines are appended and flushed frame by frame, so a sequence cut short (error, crash)
//! is still a valid, shorter sequence. Images are PNG (lossless, deterministic: same pixels,
//! same bytes). Timestamps in list files and file names have six decimals, as TUM's; use
//! [`tum_timestamp`] to get the exact value a reader will see.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use image::{ExtendedColorType, ImageBuffer, ImageEncoder, Luma, RgbImage};
use sg_geometry::trajectory::Trajectory;

use crate::annotations::{Annotations, ANNOTATIONS_FILE_NAME};
use crate::error::{DatasetError, Result};
use crate::trajectory_file::write_tum_trajectory;

/// `t` rounded to the microsecond exactly as a reader parses the six-decimal text the writer
/// puts in list files.
pub fn tum_timestamp(t: f64) -> f64 {
    format!("{t:.6}").parse().unwrap_or(t)
}

/// Writes a TUM-layout sequence frame by frame.
#[derive(Debug)]
pub struct TumSequenceWriter {
    root: PathBuf,
    rgb_list: BufWriter<File>,
    depth_list: BufWriter<File>,
    associations: BufWriter<File>,
    frames: usize,
    last_rgb_timestamp: Option<f64>,
}

fn create_list(path: &Path, header: &str) -> Result<BufWriter<File>> {
    let file = File::create(path).map_err(|e| DatasetError::io(path, e))?;
    let mut writer = BufWriter::new(file);
    writer
        .write_all(header.as_bytes())
        .map_err(|e| DatasetError::io(path, e))?;
    writer.flush().map_err(|e| DatasetError::io(path, e))?;
    Ok(writer)
}

/// Encodes a PNG deterministically (fast deflate, adaptive filter).
fn write_png(
    path: &Path,
    bytes: &[u8],
    width: u32,
    height: u32,
    color: ExtendedColorType,
) -> Result<()> {
    let file = File::create(path).map_err(|e| DatasetError::io(path, e))?;
    let mut writer = BufWriter::new(file);
    PngEncoder::new_with_quality(&mut writer, CompressionType::Fast, FilterType::Adaptive)
        .write_image(bytes, width, height, color)
        .map_err(|e| DatasetError::Image {
            path: path.to_path_buf(),
            list: path.to_path_buf(),
            line: 0,
            message: e.to_string(),
        })?;
    writer.flush().map_err(|e| DatasetError::io(path, e))
}

impl TumSequenceWriter {
    /// Creates `root` (and `rgb/`, `depth/`) and starts the list files. Existing list files in
    /// `root` are overwritten.
    pub fn create(root: impl AsRef<Path>) -> Result<Self> {
        let root = root.as_ref().to_path_buf();
        for dir in [root.clone(), root.join("rgb"), root.join("depth")] {
            std::fs::create_dir_all(&dir).map_err(|e| DatasetError::io(&dir, e))?;
        }
        let rgb_list = create_list(
            &root.join("rgb.txt"),
            "# color images\n# timestamp filename\n",
        )?;
        let depth_list = create_list(
            &root.join("depth.txt"),
            "# depth maps\n# timestamp filename\n",
        )?;
        let associations = create_list(
            &root.join("associations.txt"),
            "# rgb_timestamp rgb_filename depth_timestamp depth_filename\n",
        )?;
        Ok(Self {
            root,
            rgb_list,
            depth_list,
            associations,
            frames: 0,
            last_rgb_timestamp: None,
        })
    }

    /// The sequence directory.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Frames written so far.
    pub fn frames_written(&self) -> usize {
        self.frames
    }

    /// Writes one frame: `rgb/<t>.png`, `depth/<t>.png` (16-bit) and the list lines. RGB
    /// timestamps must increase (by at least a microsecond) and RGB and depth must have the
    /// same size.
    pub fn write_frame(
        &mut self,
        rgb_timestamp: f64,
        rgb: &RgbImage,
        depth_timestamp: f64,
        depth: &ImageBuffer<Luma<u16>, Vec<u16>>,
    ) -> Result<()> {
        for (name, t) in [
            ("rgb_timestamp", rgb_timestamp),
            ("depth_timestamp", depth_timestamp),
        ] {
            if !(t.is_finite() && t >= 0.0) {
                return Err(DatasetError::InvalidArgument {
                    name,
                    reason: format!("{t} is not a finite time >= 0"),
                });
            }
        }
        let rgb_stamp = format!("{rgb_timestamp:.6}");
        let depth_stamp = format!("{depth_timestamp:.6}");
        if let Some(last) = self.last_rgb_timestamp {
            if tum_timestamp(rgb_timestamp) <= tum_timestamp(last) {
                return Err(DatasetError::InvalidArgument {
                    name: "rgb_timestamp",
                    reason: format!(
                        "{rgb_stamp} does not come after the previous frame's {last:.6}"
                    ),
                });
            }
        }
        if rgb.dimensions() != depth.dimensions() {
            return Err(DatasetError::InvalidArgument {
                name: "depth",
                reason: format!(
                    "depth is {:?} but rgb is {:?}",
                    depth.dimensions(),
                    rgb.dimensions()
                ),
            });
        }
        let rgb_relative = format!("rgb/{rgb_stamp}.png");
        let depth_relative = format!("depth/{depth_stamp}.png");
        let (width, height) = rgb.dimensions();
        write_png(
            &self.root.join(&rgb_relative),
            rgb.as_raw(),
            width,
            height,
            ExtendedColorType::Rgb8,
        )?;
        let depth_bytes: Vec<u8> = depth
            .as_raw()
            .iter()
            .flat_map(|v| v.to_ne_bytes())
            .collect();
        write_png(
            &self.root.join(&depth_relative),
            &depth_bytes,
            width,
            height,
            ExtendedColorType::L16,
        )?;
        let root = &self.root;
        let append = |writer: &mut BufWriter<File>, name: &str, line: String| -> Result<()> {
            let path = root.join(name);
            writer
                .write_all(line.as_bytes())
                .map_err(|e| DatasetError::io(&path, e))?;
            writer.flush().map_err(|e| DatasetError::io(&path, e))
        };
        append(
            &mut self.rgb_list,
            "rgb.txt",
            format!("{rgb_stamp} {rgb_relative}\n"),
        )?;
        append(
            &mut self.depth_list,
            "depth.txt",
            format!("{depth_stamp} {depth_relative}\n"),
        )?;
        append(
            &mut self.associations,
            "associations.txt",
            format!("{rgb_stamp} {rgb_relative} {depth_stamp} {depth_relative}\n"),
        )?;
        self.frames += 1;
        self.last_rgb_timestamp = Some(rgb_timestamp);
        Ok(())
    }

    /// Writes `groundtruth.txt` (full precision).
    pub fn write_groundtruth(&self, groundtruth: &Trajectory) -> Result<()> {
        write_tum_trajectory(
            self.root.join("groundtruth.txt"),
            groundtruth,
            Some("ground truth trajectory\ntimestamp tx ty tz qx qy qz qw"),
        )
    }

    /// Writes `annotations.json`.
    pub fn write_annotations(&self, annotations: &Annotations) -> Result<()> {
        annotations.write(self.root.join(ANNOTATIONS_FILE_NAME))
    }

    /// Flushes everything and returns the sequence directory.
    pub fn finish(mut self) -> Result<PathBuf> {
        for (writer, name) in [
            (&mut self.rgb_list, "rgb.txt"),
            (&mut self.depth_list, "depth.txt"),
            (&mut self.associations, "associations.txt"),
        ] {
            writer
                .flush()
                .map_err(|e| DatasetError::io(self.root.join(name), e))?;
        }
        Ok(self.root)
    }
}
