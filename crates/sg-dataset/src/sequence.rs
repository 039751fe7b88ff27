//! TUM-layout RGB-D sequences (TUM RGB-D benchmark, Bonn RGB-D Dynamic, sg-sim output).
//!
//! A sequence directory holds `rgb.txt` and `depth.txt` (`timestamp path` lines, paths relative
//! to the directory), the images they name, and optionally `groundtruth.txt` (a TUM trajectory)
//! and `associations.txt` (`rgb_timestamp rgb_path depth_timestamp depth_path` lines).
//!
//! Without an associations file, RGB and depth frames are paired the way TUM's `associate.py`
//! does it: every (rgb, depth) pair with `|t_rgb - t_depth| < max_difference` is a candidate,
//! candidates are taken greedily in order of increasing difference (ties by RGB, then depth
//! timestamp), each frame is used at most once, and the pairs are returned in RGB time order.
//!
//! Opening reads only the list files and checks that every named image exists; images are
//! decoded when a frame is loaded ([`TumSequence::load_frame`]).

use std::path::{Path, PathBuf};

use image::{DynamicImage, ImageBuffer, Luma, RgbImage};
use sg_geometry::trajectory::Trajectory;
use sg_geometry::RgbdCameraSettings;

use crate::annotations::Annotations;
use crate::error::{DatasetError, Result};
use crate::trajectory_file::{fields, is_skipped, read_tum_trajectory};

/// Default maximum RGB/depth timestamp difference for association (seconds), as `associate.py`.
pub const DEFAULT_MAX_DIFFERENCE: f64 = 0.02;

/// Default raw depth units per metre (TUM freiburg1/3, Bonn).
pub const DEFAULT_DEPTH_FACTOR: f64 = 5000.0;

/// One line of a `timestamp path` list file.
#[derive(Debug, Clone, PartialEq)]
pub struct ListEntry {
    /// Timestamp in seconds.
    pub timestamp: f64,
    /// Path relative to the sequence directory, as written.
    pub relative_path: String,
    /// 1-based line in the list file.
    pub line: usize,
}

/// Parses the text of a TUM list file (`rgb.txt`, `depth.txt`): `#` comments and blank lines
/// are skipped, fields are separated by spaces, tabs or commas, and each data line must start
/// with a finite timestamp followed by a path. Duplicate timestamps are an error.
pub fn parse_list_file(text: &str, source: &Path) -> Result<Vec<ListEntry>> {
    let mut entries: Vec<ListEntry> = Vec::new();
    for (index, line) in text.lines().enumerate() {
        let line_number = index + 1;
        if is_skipped(line) {
            continue;
        }
        let mut parts = fields(line);
        let (Some(stamp), Some(path)) = (parts.next(), parts.next()) else {
            return Err(DatasetError::parse(
                source,
                line_number,
                "expected `timestamp path`",
            ));
        };
        let timestamp = parse_timestamp(stamp, source, line_number)?;
        entries.push(ListEntry {
            timestamp,
            relative_path: path.to_owned(),
            line: line_number,
        });
    }
    let mut order: Vec<usize> = (0..entries.len()).collect();
    order.sort_by(|&a, &b| entries[a].timestamp.total_cmp(&entries[b].timestamp));
    for pair in order.windows(2) {
        let (first, second) = (&entries[pair[0]], &entries[pair[1]]);
        if first.timestamp == second.timestamp {
            let (early, late) = if first.line < second.line {
                (first, second)
            } else {
                (second, first)
            };
            return Err(DatasetError::parse(
                source,
                late.line,
                format!(
                    "duplicate timestamp {} (first at line {})",
                    late.timestamp, early.line
                ),
            ));
        }
    }
    Ok(entries)
}

fn parse_timestamp(field: &str, source: &Path, line: usize) -> Result<f64> {
    match field.parse::<f64>() {
        Ok(t) if t.is_finite() => Ok(t),
        _ => Err(DatasetError::parse(
            source,
            line,
            format!("`{field}` is not a valid timestamp"),
        )),
    }
}

/// Pairs two timestamp lists as TUM's `associate.py`: all pairs with `|a - b| < max_difference`
/// (strictly), taken greedily by increasing difference (ties broken by `a`, then `b`), each
/// element used once. Returns `(index_in_first, index_in_second)` sorted by the first list's
/// timestamp. The inputs need not be sorted.
pub fn associate_timestamps(
    first: &[f64],
    second: &[f64],
    max_difference: f64,
) -> Vec<(usize, usize)> {
    let mut second_order: Vec<usize> = (0..second.len()).collect();
    second_order.sort_by(|&a, &b| second[a].total_cmp(&second[b]));
    let sorted_second: Vec<f64> = second_order.iter().map(|&i| second[i]).collect();
    let mut candidates: Vec<(f64, usize, usize)> = Vec::new();
    for (i, &a) in first.iter().enumerate() {
        // Candidates lie in (a - max_difference, a + max_difference); widen the search window
        // by one element each side and apply the exact test, so rounding never drops a pair.
        let start = sorted_second
            .partition_point(|&b| b < a - max_difference)
            .saturating_sub(1);
        for (offset, &b) in sorted_second[start..].iter().enumerate() {
            if b - a >= max_difference {
                break;
            }
            let difference = (a - b).abs();
            if difference < max_difference {
                candidates.push((difference, i, second_order[start + offset]));
            }
        }
    }
    candidates.sort_by(|x, y| {
        x.0.total_cmp(&y.0)
            .then(first[x.1].total_cmp(&first[y.1]))
            .then(second[x.2].total_cmp(&second[y.2]))
    });
    let mut first_used = vec![false; first.len()];
    let mut second_used = vec![false; second.len()];
    let mut matches = Vec::new();
    for (_, i, j) in candidates {
        if !first_used[i] && !second_used[j] {
            first_used[i] = true;
            second_used[j] = true;
            matches.push((i, j));
        }
    }
    matches.sort_by(|x, y| {
        first[x.0]
            .total_cmp(&first[y.0])
            .then(second[x.1].total_cmp(&second[y.1]))
    });
    matches
}

/// How to open a sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct TumOptions {
    /// Maximum RGB/depth timestamp difference for association, seconds (strict `<`).
    pub max_difference: f64,
    /// Raw depth units per metre.
    pub depth_factor: f64,
    /// Required image size `(width, height)`; `None` accepts any size (RGB and depth must
    /// still agree).
    pub expected_size: Option<(u32, u32)>,
    /// Use `associations.txt` when present (otherwise always associate by timestamp).
    pub use_associations_file: bool,
}

impl Default for TumOptions {
    fn default() -> Self {
        Self {
            max_difference: DEFAULT_MAX_DIFFERENCE,
            depth_factor: DEFAULT_DEPTH_FACTOR,
            expected_size: None,
            use_associations_file: true,
        }
    }
}

impl TumOptions {
    /// Options matching camera settings: their depth factor and image size.
    pub fn from_settings(settings: &RgbdCameraSettings) -> Self {
        Self {
            depth_factor: settings.depth_map_factor,
            expected_size: Some((settings.camera.width, settings.camera.height)),
            ..Self::default()
        }
    }
}

/// Where one image of a frame pair comes from.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageRef {
    /// Timestamp in seconds.
    pub timestamp: f64,
    /// Absolute (or sequence-relative joined) path of the image.
    pub path: PathBuf,
    /// The list file naming it.
    pub list: PathBuf,
    /// 1-based line in that list file.
    pub line: usize,
}

/// An associated RGB + depth pair, not yet loaded.
#[derive(Debug, Clone, PartialEq)]
pub struct FramePair {
    /// The colour image.
    pub rgb: ImageRef,
    /// The depth image.
    pub depth: ImageRef,
}

/// A 16-bit depth image with its scale: `metres = raw / depth_factor`, raw 0 = no measurement.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthImage {
    /// The raw values, row-major.
    pub raw: ImageBuffer<Luma<u16>, Vec<u16>>,
    /// Raw units per metre.
    pub depth_factor: f64,
}

impl DepthImage {
    /// Wraps raw depth values.
    pub fn new(raw: ImageBuffer<Luma<u16>, Vec<u16>>, depth_factor: f64) -> Self {
        Self { raw, depth_factor }
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.raw.width()
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.raw.height()
    }

    /// Depth in metres at `(x, y)`; `None` outside the image or where there is no measurement.
    pub fn metres(&self, x: u32, y: u32) -> Option<f64> {
        let raw = self.raw.get_pixel_checked(x, y)?.0[0];
        (raw != 0).then(|| f64::from(raw) / self.depth_factor)
    }

    /// All depths in metres, row-major, 0.0 where there is no measurement.
    pub fn to_metres(&self) -> Vec<f32> {
        let scale = 1.0 / self.depth_factor;
        self.raw
            .as_raw()
            .iter()
            .map(|&v| (f64::from(v) * scale) as f32)
            .collect()
    }
}

/// A loaded RGB-D frame.
#[derive(Debug, Clone, PartialEq)]
pub struct RgbdFrame {
    /// Index of the pair in the sequence.
    pub index: usize,
    /// The frame's time: the RGB timestamp (seconds), as ORB-SLAM2 and TUM's tools use.
    pub timestamp: f64,
    /// The depth image's own timestamp.
    pub depth_timestamp: f64,
    /// Colour, 8-bit RGB.
    pub rgb: RgbImage,
    /// Depth, 16-bit with its factor.
    pub depth: DepthImage,
}

/// A TUM-layout sequence: associated frame pairs (loaded lazily), optional ground truth.
#[derive(Debug, Clone)]
pub struct TumSequence {
    root: PathBuf,
    frames: Vec<FramePair>,
    groundtruth: Option<Trajectory>,
    options: TumOptions,
    unmatched_rgb: usize,
    unmatched_depth: usize,
}

impl TumSequence {
    /// Opens a sequence with default options (association 0.02 s, depth factor 5000).
    pub fn open(root: impl AsRef<Path>) -> Result<Self> {
        Self::open_with(root, TumOptions::default())
    }

    /// Opens a sequence with camera settings (their depth factor and image size).
    pub fn open_with_settings(
        root: impl AsRef<Path>,
        settings: &RgbdCameraSettings,
    ) -> Result<Self> {
        Self::open_with(root, TumOptions::from_settings(settings))
    }

    /// Opens a sequence: reads the list files, associates, checks that all images exist and
    /// reads `groundtruth.txt` when present.
    pub fn open_with(root: impl AsRef<Path>, options: TumOptions) -> Result<Self> {
        let root = root.as_ref().to_path_buf();
        if !(options.max_difference > 0.0 && options.max_difference.is_finite()) {
            return Err(DatasetError::InvalidArgument {
                name: "max_difference",
                reason: format!(
                    "must be positive and finite, got {}",
                    options.max_difference
                ),
            });
        }
        if !(options.depth_factor > 0.0 && options.depth_factor.is_finite()) {
            return Err(DatasetError::InvalidArgument {
                name: "depth_factor",
                reason: format!("must be positive and finite, got {}", options.depth_factor),
            });
        }
        if !root.is_dir() {
            return Err(DatasetError::io(
                &root,
                std::io::Error::new(std::io::ErrorKind::NotFound, "sequence directory not found"),
            ));
        }
        let associations_path = root.join("associations.txt");
        let (frames, unmatched_rgb, unmatched_depth) =
            if options.use_associations_file && associations_path.is_file() {
                (read_associations(&root, &associations_path)?, 0, 0)
            } else {
                associate_lists(&root, options.max_difference)?
            };
        if frames.is_empty() {
            return Err(DatasetError::EmptySequence {
                path: root,
                message: "no associated RGB/depth frame pairs".into(),
            });
        }
        for frame in &frames {
            for image in [&frame.rgb, &frame.depth] {
                if image.path.is_dir() {
                    return Err(DatasetError::NotAFile {
                        path: image.path.clone(),
                        list: image.list.clone(),
                        line: image.line,
                    });
                }
                if !image.path.is_file() {
                    return Err(DatasetError::MissingFile {
                        path: image.path.clone(),
                        list: image.list.clone(),
                        line: image.line,
                    });
                }
            }
        }
        let groundtruth_path = root.join("groundtruth.txt");
        let groundtruth = if groundtruth_path.is_file() {
            Some(read_tum_trajectory(&groundtruth_path)?)
        } else {
            None
        };
        Ok(Self {
            root,
            frames,
            groundtruth,
            options,
            unmatched_rgb,
            unmatched_depth,
        })
    }

    /// The sequence directory.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The directory's name (e.g. `rgbd_dataset_freiburg1_xyz`).
    pub fn name(&self) -> String {
        self.root
            .canonicalize()
            .unwrap_or_else(|_| self.root.clone())
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    }

    /// The options the sequence was opened with.
    pub fn options(&self) -> &TumOptions {
        &self.options
    }

    /// Number of associated frame pairs.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// True when there are no frames (never, for an opened sequence).
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// The associated pairs, in RGB time order.
    pub fn frame_pairs(&self) -> &[FramePair] {
        &self.frames
    }

    /// RGB and depth frames left without a partner by the association (0 and 0 when an
    /// associations file was used).
    pub fn unmatched(&self) -> (usize, usize) {
        (self.unmatched_rgb, self.unmatched_depth)
    }

    /// The ground-truth trajectory (`groundtruth.txt`), if the sequence has one.
    pub fn groundtruth(&self) -> Option<&Trajectory> {
        self.groundtruth.as_ref()
    }

    /// `annotations.json` of the sequence, if present.
    pub fn annotations(&self) -> Result<Option<Annotations>> {
        let path = self.root.join(crate::annotations::ANNOTATIONS_FILE_NAME);
        if path.is_file() {
            Annotations::read(&path).map(Some)
        } else {
            Ok(None)
        }
    }

    /// Loads and decodes frame `index`: RGB (PNG or JPEG) to 8-bit RGB, depth (16-bit PNG).
    pub fn load_frame(&self, index: usize) -> Result<RgbdFrame> {
        let pair = self.frames.get(index).ok_or(DatasetError::FrameIndex {
            index,
            len: self.frames.len(),
        })?;
        let rgb = load_rgb(&pair.rgb)?;
        let depth = load_depth(&pair.depth)?;
        let rgb_size = rgb.dimensions();
        if let Some(expected) = self.options.expected_size {
            if rgb_size != expected {
                return Err(wrong_size(&pair.rgb, expected, rgb_size));
            }
        }
        if depth.dimensions() != rgb_size {
            return Err(wrong_size(&pair.depth, rgb_size, depth.dimensions()));
        }
        Ok(RgbdFrame {
            index,
            timestamp: pair.rgb.timestamp,
            depth_timestamp: pair.depth.timestamp,
            rgb,
            depth: DepthImage::new(depth, self.options.depth_factor),
        })
    }

    /// Iterates over all frames, loading each on demand.
    pub fn frames(&self) -> impl Iterator<Item = Result<RgbdFrame>> + '_ {
        (0..self.frames.len()).map(move |i| self.load_frame(i))
    }
}

fn wrong_size(image: &ImageRef, expected: (u32, u32), got: (u32, u32)) -> DatasetError {
    DatasetError::WrongImageSize {
        path: image.path.clone(),
        list: image.list.clone(),
        line: image.line,
        expected,
        got,
    }
}

fn read_file(image: &ImageRef) -> Result<Vec<u8>> {
    std::fs::read(&image.path).map_err(|e| DatasetError::Image {
        path: image.path.clone(),
        list: image.list.clone(),
        line: image.line,
        message: e.to_string(),
    })
}

fn decode(image: &ImageRef, bytes: &[u8]) -> Result<DynamicImage> {
    image::load_from_memory(bytes).map_err(|e| DatasetError::Image {
        path: image.path.clone(),
        list: image.list.clone(),
        line: image.line,
        message: e.to_string(),
    })
}

/// Loads a colour image (PNG or JPEG, any colour type) as 8-bit RGB. A JPEG without its
/// end-of-image marker ([`is_truncated_jpeg`]) is [`DatasetError::TruncatedImage`].
pub fn load_rgb(image: &ImageRef) -> Result<RgbImage> {
    let bytes = read_file(image)?;
    if is_truncated_jpeg(&bytes) {
        return Err(DatasetError::TruncatedImage {
            path: image.path.clone(),
            list: image.list.clone(),
            line: image.line,
            bytes: bytes.len(),
        });
    }
    Ok(decode(image, &bytes)?.into_rgb8())
}

/// True for JPEG data (starting with the SOI marker `FF D8`) whose end-of-image marker
/// `FF D9` is missing from its last 1024 bytes (writers may pad a few bytes after it; inside
/// the entropy-coded data `FF` is always followed by `00` or a restart marker, so `FF D9` is
/// the marker).
pub fn is_truncated_jpeg(bytes: &[u8]) -> bool {
    if !bytes.starts_with(&[0xFF, 0xD8]) {
        return false;
    }
    let tail = &bytes[bytes.len().saturating_sub(1024).max(2)..];
    !tail.windows(2).any(|w| w == [0xFF, 0xD9])
}

/// Loads a depth image; it must be a single-channel 16-bit PNG.
pub fn load_depth(image: &ImageRef) -> Result<ImageBuffer<Luma<u16>, Vec<u16>>> {
    let bytes = read_file(image)?;
    match decode(image, &bytes)? {
        DynamicImage::ImageLuma16(depth) => Ok(depth),
        other => Err(DatasetError::WrongDepthFormat {
            path: image.path.clone(),
            list: image.list.clone(),
            line: image.line,
            found: format!("{:?}", other.color()),
        }),
    }
}

fn read_list(path: &Path) -> Result<Vec<ListEntry>> {
    let text = std::fs::read_to_string(path).map_err(|e| DatasetError::io(path, e))?;
    parse_list_file(&text, path)
}

type Associated = (Vec<FramePair>, usize, usize);

fn associate_lists(root: &Path, max_difference: f64) -> Result<Associated> {
    let rgb_list = root.join("rgb.txt");
    let depth_list = root.join("depth.txt");
    let rgb = read_list(&rgb_list)?;
    let depth = read_list(&depth_list)?;
    let rgb_times: Vec<f64> = rgb.iter().map(|e| e.timestamp).collect();
    let depth_times: Vec<f64> = depth.iter().map(|e| e.timestamp).collect();
    let matches = associate_timestamps(&rgb_times, &depth_times, max_difference);
    let to_ref = |entry: &ListEntry, list: &Path| ImageRef {
        timestamp: entry.timestamp,
        path: root.join(&entry.relative_path),
        list: list.to_path_buf(),
        line: entry.line,
    };
    let frames: Vec<FramePair> = matches
        .iter()
        .map(|&(i, j)| FramePair {
            rgb: to_ref(&rgb[i], &rgb_list),
            depth: to_ref(&depth[j], &depth_list),
        })
        .collect();
    let (unmatched_rgb, unmatched_depth) = (rgb.len() - frames.len(), depth.len() - frames.len());
    Ok((frames, unmatched_rgb, unmatched_depth))
}

fn read_associations(root: &Path, path: &Path) -> Result<Vec<FramePair>> {
    let text = std::fs::read_to_string(path).map_err(|e| DatasetError::io(path, e))?;
    let mut frames: Vec<FramePair> = Vec::new();
    for (index, line) in text.lines().enumerate() {
        let line_number = index + 1;
        if is_skipped(line) {
            continue;
        }
        let parts: Vec<&str> = fields(line).collect();
        if parts.len() < 4 {
            return Err(DatasetError::parse(
                path,
                line_number,
                format!(
                    "expected `rgb_timestamp rgb_path depth_timestamp depth_path`, found {} fields",
                    parts.len()
                ),
            ));
        }
        let rgb_time = parse_timestamp(parts[0], path, line_number)?;
        let depth_time = parse_timestamp(parts[2], path, line_number)?;
        if let Some(previous) = frames.last() {
            if rgb_time <= previous.rgb.timestamp {
                return Err(DatasetError::parse(
                    path,
                    line_number,
                    format!(
                        "RGB timestamp {rgb_time} is not after the previous line's {}",
                        previous.rgb.timestamp
                    ),
                ));
            }
        }
        let image = |timestamp: f64, relative: &str| ImageRef {
            timestamp,
            path: root.join(relative),
            list: path.to_path_buf(),
            line: line_number,
        };
        frames.push(FramePair {
            rgb: image(rgb_time, parts[1]),
            depth: image(depth_time, parts[3]),
        });
    }
    Ok(frames)
}

/// The camera preset for a sequence named after its TUM camera: `freiburg1`/`fr1`,
/// `freiburg2`/`fr2`, `freiburg3`/`fr3`, or `bonn`, anywhere in the name (case-insensitive).
/// `None` when the name says nothing.
pub fn settings_for_sequence_name(name: &str) -> Option<RgbdCameraSettings> {
    let lower = name.to_ascii_lowercase();
    let has = |needles: &[&str]| needles.iter().any(|n| lower.contains(n));
    if has(&["freiburg1", "fr1"]) {
        Some(RgbdCameraSettings::tum_freiburg1())
    } else if has(&["freiburg2", "fr2"]) {
        Some(RgbdCameraSettings::tum_freiburg2())
    } else if has(&["freiburg3", "fr3"]) {
        Some(RgbdCameraSettings::tum_freiburg3())
    } else if has(&["bonn"]) {
        Some(RgbdCameraSettings::bonn())
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn association_is_greedy_by_difference() {
        // 1.00 could go to 1.005 or 1.012; 1.01 is closer to 1.012 (0.002) than 1.00 to 1.005
        // (0.005), so 1.01-1.012 is taken first, then 1.00-1.005.
        let rgb = [1.00, 1.01, 2.0];
        let depth = [1.005, 1.012, 5.0];
        assert_eq!(
            associate_timestamps(&rgb, &depth, 0.02),
            vec![(0, 0), (1, 1)]
        );
        // Each depth used once: two RGB frames near one depth frame.
        let rgb = [1.000, 1.004];
        let depth = [1.003];
        assert_eq!(associate_timestamps(&rgb, &depth, 0.02), vec![(1, 0)]);
        // The bound is strict.
        assert!(associate_timestamps(&[1.0], &[1.5], 0.5).is_empty());
        assert_eq!(associate_timestamps(&[1.0], &[1.25], 0.5), vec![(0, 0)]);
    }

    #[test]
    fn list_files_report_bad_lines() {
        let err = parse_list_file("# x\n1.0 a.png\nfoo b.png\n", Path::new("rgb.txt")).unwrap_err();
        assert!(err.to_string().starts_with("rgb.txt:3:"), "{err}");
        let err = parse_list_file("1.0\n", Path::new("rgb.txt")).unwrap_err();
        assert!(err.to_string().starts_with("rgb.txt:1:"), "{err}");
        let err = parse_list_file("1.0 a\n2.0 b\n1.0 c\n", Path::new("d.txt")).unwrap_err();
        assert!(err.to_string().starts_with("d.txt:3: duplicate"), "{err}");
    }

    #[test]
    fn truncated_jpegs_are_told_apart_from_whole_ones() {
        let image = RgbImage::from_fn(64, 48, |x, y| image::Rgb([x as u8 * 4, y as u8 * 5, 90]));
        let mut jpeg = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 90)
            .encode_image(&image)
            .expect("encode");
        assert!(!is_truncated_jpeg(&jpeg));
        let mut padded = jpeg.clone();
        padded.extend_from_slice(&[0, 0, 0]);
        assert!(!is_truncated_jpeg(&padded));
        assert!(is_truncated_jpeg(&jpeg[..jpeg.len() * 2 / 3]));
        assert!(is_truncated_jpeg(&jpeg[..jpeg.len() - 2]));
        assert!(!is_truncated_jpeg(b"\x89PNG"));
        // A truncated file is refused by name.
        let dir = std::env::temp_dir().join(format!("sg-dataset-trunc-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("cut.jpg");
        std::fs::write(&path, &jpeg[..jpeg.len() / 2]).expect("write");
        let reference = ImageRef {
            timestamp: 1.0,
            path: path.clone(),
            list: dir.join("rgb.txt"),
            line: 4,
        };
        let err = load_rgb(&reference).expect_err("truncated");
        assert!(matches!(err, DatasetError::TruncatedImage { .. }), "{err}");
        assert!(err.to_string().contains("cut.jpg") && err.to_string().contains("truncated"));
    }

    #[test]
    fn presets_from_names() {
        let fx = |n: &str| settings_for_sequence_name(n).map(|s| s.camera.fx);
        assert_eq!(
            fx("rgbd_dataset_freiburg1_xyz"),
            Some(RgbdCameraSettings::tum_freiburg1().camera.fx)
        );
        assert_eq!(
            fx("fr3_walking_xyz"),
            Some(RgbdCameraSettings::tum_freiburg3().camera.fx)
        );
        assert_eq!(
            settings_for_sequence_name("rgbd_dataset_freiburg2_desk").map(|s| s.depth_map_factor),
            Some(5208.0)
        );
        assert_eq!(
            fx("rgbd_bonn_balloon"),
            Some(RgbdCameraSettings::bonn().camera.fx)
        );
        assert_eq!(fx("my_room"), None);
    }
}
