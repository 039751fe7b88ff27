//! The crate's error type and its [`ErrorKind`] classification.
//!
//! In the spirit of embedded-hal, every error can say what *kind* of failure it is
//! ([`DetectError::kind`]), so generic code (the [`DetectionWorker`](crate::DetectionWorker), the
//! SLAM system) can react to a timeout or an invalid input without knowing which backend failed.
//! Implementors of [`Detector`](crate::Detector) outside this crate report their own failures with
//! [`DetectError::custom`].

use std::path::PathBuf;

/// What kind of failure a [`DetectError`] is, independent of the backend that raised it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum ErrorKind {
    /// The input image (or frame) cannot be used: empty, wrong pixel format, undecodable.
    InvalidInput,
    /// No model files where they were looked for.
    ModelNotFound,
    /// Model files exist but cannot be loaded or do not produce the expected outputs.
    InvalidModel,
    /// A configuration value or file is invalid (class table YAML, thresholds, ...).
    InvalidConfig,
    /// The backend (e.g. OpenCV) failed while running.
    Backend,
    /// The detector did not answer in time.
    Timeout,
    /// The requested backend is not compiled in (cargo feature off).
    Unsupported,
    /// Reading or writing a file failed.
    Io,
    /// Anything else.
    Other,
}

impl std::fmt::Display for ErrorKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let text = match self {
            ErrorKind::InvalidInput => "invalid input",
            ErrorKind::ModelNotFound => "model not found",
            ErrorKind::InvalidModel => "invalid model",
            ErrorKind::InvalidConfig => "invalid configuration",
            ErrorKind::Backend => "backend failure",
            ErrorKind::Timeout => "timeout",
            ErrorKind::Unsupported => "unsupported",
            ErrorKind::Io => "i/o error",
            ErrorKind::Other => "other error",
        };
        f.write_str(text)
    }
}

/// Errors of sg-detect.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DetectError {
    /// No model directory was found; `searched` lists every place looked at, in order.
    #[error("model `{name}` not found; looked in:{}", format_searched(searched))]
    ModelNotFound {
        /// The model name or directory asked for.
        name: String,
        /// Every directory that was tried, in search order.
        searched: Vec<PathBuf>,
    },
    /// A model directory or file exists but cannot be used.
    #[error("invalid model {path}: {reason}")]
    InvalidModel {
        /// The offending file or directory.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// An input image cannot be used.
    #[error("invalid image{}: {reason}", source_suffix(source_name))]
    InvalidImage {
        /// File the image came from, when known.
        source_name: Option<PathBuf>,
        /// What is wrong with it.
        reason: String,
    },
    /// A configuration value or file is invalid.
    #[error("invalid configuration{}: {reason}", source_suffix(source_name))]
    InvalidConfig {
        /// File the configuration came from, when known.
        source_name: Option<PathBuf>,
        /// What is wrong (with line numbers when the parser gives them).
        reason: String,
    },
    /// Reading or writing a file failed.
    #[error("cannot access {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// An OpenCV call failed.
    #[cfg(feature = "opencv")]
    #[error("OpenCV: {context}: {source}")]
    OpenCv {
        /// What was being done.
        context: String,
        /// OpenCV's own error (code and message).
        source: opencv::Error,
    },
    /// A backend was asked for that this build does not contain.
    #[error("{0}")]
    Unsupported(String),
    /// The detector did not answer in time.
    #[error("detector timed out after {0:?}")]
    Timeout(std::time::Duration),
    /// An error raised by a [`Detector`](crate::Detector) implementation outside this crate.
    #[error("{source}")]
    Custom {
        /// Its kind.
        kind: ErrorKind,
        /// The implementation's own error.
        source: Box<dyn std::error::Error + Send + Sync + 'static>,
    },
}

fn format_searched(searched: &[PathBuf]) -> String {
    if searched.is_empty() {
        return " (nowhere: no search location applies)".to_string();
    }
    searched
        .iter()
        .map(|p| format!("\n  - {}", p.display()))
        .collect::<String>()
}

fn source_suffix(source: &Option<PathBuf>) -> String {
    source
        .as_ref()
        .map(|p| format!(" {}", p.display()))
        .unwrap_or_default()
}

impl DetectError {
    /// The kind of this error.
    pub fn kind(&self) -> ErrorKind {
        match self {
            DetectError::ModelNotFound { .. } => ErrorKind::ModelNotFound,
            DetectError::InvalidModel { .. } => ErrorKind::InvalidModel,
            DetectError::InvalidImage { .. } => ErrorKind::InvalidInput,
            DetectError::InvalidConfig { .. } => ErrorKind::InvalidConfig,
            DetectError::Io { .. } => ErrorKind::Io,
            #[cfg(feature = "opencv")]
            DetectError::OpenCv { .. } => ErrorKind::Backend,
            DetectError::Unsupported(_) => ErrorKind::Unsupported,
            DetectError::Timeout(_) => ErrorKind::Timeout,
            DetectError::Custom { kind, .. } => *kind,
        }
    }

    /// Wraps an implementation's own error with a kind (for [`Detector`](crate::Detector)
    /// implementations outside this crate).
    pub fn custom(
        kind: ErrorKind,
        source: impl Into<Box<dyn std::error::Error + Send + Sync + 'static>>,
    ) -> Self {
        DetectError::Custom {
            kind,
            source: source.into(),
        }
    }

    pub(crate) fn image(source_name: Option<&std::path::Path>, reason: impl Into<String>) -> Self {
        DetectError::InvalidImage {
            source_name: source_name.map(|p| p.to_path_buf()),
            reason: reason.into(),
        }
    }

    pub(crate) fn config(source_name: Option<&std::path::Path>, reason: impl Into<String>) -> Self {
        DetectError::InvalidConfig {
            source_name: source_name.map(|p| p.to_path_buf()),
            reason: reason.into(),
        }
    }

    pub(crate) fn model(path: impl Into<PathBuf>, reason: impl Into<String>) -> Self {
        DetectError::InvalidModel {
            path: path.into(),
            reason: reason.into(),
        }
    }

    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        DetectError::Io {
            path: path.into(),
            source,
        }
    }
}
