//! The error type of sg-dataset. Every variant names the file, and the line when there is one.

use std::path::PathBuf;

use thiserror::Error;

/// Everything that can go wrong reading or writing sequences, trajectories and annotations.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum DatasetError {
    /// A file or directory could not be read, written or created.
    #[error("{}: {error}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The operating-system error (its message is part of this error's message).
        error: std::io::Error,
    },
    /// A text line could not be parsed.
    #[error("{}:{line}: {message}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// A file named by a list file (rgb.txt, depth.txt, associations.txt) does not exist.
    #[error("{}:{line}: referenced file {} does not exist", list.display(), path.display())]
    MissingFile {
        /// The missing file.
        path: PathBuf,
        /// The list file that names it.
        list: PathBuf,
        /// 1-based line of the list file.
        line: usize,
    },
    /// A name in a list file (rgb.txt, depth.txt, associations.txt) is a folder, not an image.
    #[error("{}:{line}: referenced path {} is a folder, not an image file", list.display(), path.display())]
    NotAFile {
        /// The folder.
        path: PathBuf,
        /// The list file that names it.
        list: PathBuf,
        /// 1-based line of the list file.
        line: usize,
    },
    /// A JPEG that ends before its end-of-image marker (cut short while copying or writing):
    /// its last rows would decode as flat grey.
    #[error(
        "{} (listed at {}:{line}): truncated JPEG ({bytes} bytes, no end-of-image marker)",
        path.display(), list.display()
    )]
    TruncatedImage {
        /// The image file.
        path: PathBuf,
        /// The list file that names it.
        list: PathBuf,
        /// 1-based line of the list file.
        line: usize,
        /// Size of the file.
        bytes: usize,
    },
    /// An image could not be decoded or encoded.
    #[error("{} (listed at {}:{line}): {message}", path.display(), list.display())]
    Image {
        /// The image file.
        path: PathBuf,
        /// The list file that names it (or the image itself when written directly).
        list: PathBuf,
        /// 1-based line of the list file (0 when not from a list).
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// An image has an unexpected size.
    #[error(
        "{} (listed at {}:{line}): image is {}x{}, expected {}x{}",
        path.display(), list.display(), got.0, got.1, expected.0, expected.1
    )]
    WrongImageSize {
        /// The image file.
        path: PathBuf,
        /// The list file that names it.
        list: PathBuf,
        /// 1-based line of the list file.
        line: usize,
        /// Expected `(width, height)`.
        expected: (u32, u32),
        /// Actual `(width, height)`.
        got: (u32, u32),
    },
    /// A depth image is not a single-channel 16-bit image (e.g. 8-bit or colour).
    #[error(
        "{} (listed at {}:{line}): depth must be a 16-bit single-channel PNG, found {found}",
        path.display(), list.display()
    )]
    WrongDepthFormat {
        /// The image file.
        path: PathBuf,
        /// The list file that names it.
        list: PathBuf,
        /// 1-based line of the list file.
        line: usize,
        /// The pixel format found.
        found: String,
    },
    /// A sequence has no usable frames (empty lists, or nothing associates).
    #[error("{}: {message}", path.display())]
    EmptySequence {
        /// The sequence directory.
        path: PathBuf,
        /// Why there are no frames.
        message: String,
    },
    /// A frame index out of range.
    #[error("frame index {index} out of range: the sequence has {len} frames")]
    FrameIndex {
        /// The index asked for.
        index: usize,
        /// Number of frames.
        len: usize,
    },
    /// A JSON file is malformed (the serde_json message carries line and column).
    #[error("{}: {error}", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// The parser error (with line and column; part of this error's message).
        error: serde_json::Error,
    },
    /// A JSON file parses but breaks the schema (bad value, wrong format tag or version).
    #[error("{}: {location}: {message}", path.display())]
    Schema {
        /// The file.
        path: PathBuf,
        /// Where in the document, e.g. `frames[3].detections[1].score`.
        location: String,
        /// What is wrong.
        message: String,
    },
    /// An invalid argument given to a writer or reader.
    #[error("invalid argument {name}: {reason}")]
    InvalidArgument {
        /// Argument name.
        name: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// An error from sg-geometry (camera settings files).
    #[error(transparent)]
    Geometry(#[from] sg_geometry::GeometryError),
}

impl DatasetError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            error: source,
        }
    }

    pub(crate) fn parse(path: impl Into<PathBuf>, line: usize, message: impl Into<String>) -> Self {
        Self::Parse {
            path: path.into(),
            line,
            message: message.into(),
        }
    }
}

/// Short alias for results of this crate.
pub type Result<T, E = DatasetError> = std::result::Result<T, E>;
