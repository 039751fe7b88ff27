#![doc = include_str!("../README.md")]

/// True when this build links libpcl (the `pcl` feature is on).
pub const AVAILABLE: bool = cfg!(feature = "pcl");

/// Errors of the PCL binding.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PclError {
    /// The crate was built without the `pcl` feature, so libpcl is not linked.
    Unavailable,
    /// PCL (or the shim) reported a failure; the message comes from PCL or the exception.
    Failed(String),
    /// An argument cannot be passed to PCL (for example a path with an interior NUL byte, or
    /// colours whose count differs from the point count).
    InvalidArgument(String),
}

impl std::fmt::Display for PclError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Unavailable => write!(f, "pcl-sys was built without the `pcl` feature"),
            Self::Failed(message) => write!(f, "PCL failed: {message}"),
            Self::InvalidArgument(message) => write!(f, "invalid argument for PCL: {message}"),
        }
    }
}

impl std::error::Error for PclError {}

/// How [`Cloud::save_pcd`] encodes the data section (PCL's `PCDWriter` modes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PcdMode {
    /// `DATA ascii`.
    Ascii,
    /// `DATA binary`.
    Binary,
    /// `DATA binary_compressed` (LZF).
    BinaryCompressed,
}

#[cfg(feature = "pcl")]
mod ffi;

#[cfg(feature = "pcl")]
mod safe;
#[cfg(feature = "pcl")]
pub use safe::Cloud;

#[cfg(not(feature = "pcl"))]
mod unavailable;
#[cfg(not(feature = "pcl"))]
pub use unavailable::Cloud;
