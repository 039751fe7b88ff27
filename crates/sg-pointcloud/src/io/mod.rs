//! PCD and PLY files.
//!
//! Readers take a path (the error names it) or bytes with a source name; writers write to a
//! temporary file beside the target and rename it, so an existing file is never left half
//! written.

mod pcd;
mod ply;

use std::io::Write;
use std::path::Path;

pub use pcd::{read_pcd, read_pcd_bytes, write_pcd, write_pcd_to, PcdEncoding};
pub use ply::{read_ply, read_ply_bytes, write_ply, write_ply_to, PlyEncoding};

use crate::error::{PointCloudError, Result};

pub(crate) fn read_file(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|source| PointCloudError::Io {
        path: path.to_path_buf(),
        source,
    })
}

pub(crate) fn write_atomically(
    path: &Path,
    body: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<()> {
    let io_err = |source| PointCloudError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut tmp_name = path
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    tmp_name.push(".partial");
    let tmp = path.with_file_name(tmp_name);
    let result = (|| {
        let file = std::fs::File::create(&tmp)?;
        let mut writer = std::io::BufWriter::new(file);
        body(&mut writer)?;
        writer.flush()?;
        writer
            .into_inner()
            .map_err(|e| e.into_error())?
            .sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(io_err)
}

pub(crate) fn format_error(
    source_name: &str,
    location: impl Into<String>,
    reason: impl Into<String>,
) -> PointCloudError {
    PointCloudError::Format {
        source_name: source_name.to_string(),
        location: location.into(),
        reason: reason.into(),
    }
}

/// Formats an `f32` so that parsing it gives the same value back (shortest round-trip form;
/// `nan`, `inf`, `-inf` for the special values, as PCL writes them).
pub(crate) fn write_f32(w: &mut dyn Write, v: f32) -> std::io::Result<()> {
    if v.is_nan() {
        w.write_all(b"nan")
    } else if v.is_infinite() {
        w.write_all(if v > 0.0 { b"inf" } else { b"-inf" })
    } else {
        write!(w, "{v}")
    }
}

/// Splits the text before `data_start` into lines with 1-based numbers.
pub(crate) fn header_lines(bytes: &[u8]) -> impl Iterator<Item = (usize, &[u8])> {
    bytes
        .split(|&b| b == b'\n')
        .enumerate()
        .map(|(i, l)| (i + 1, l.strip_suffix(b"\r").unwrap_or(l)))
}

/// True when the sub-slice `line` of `body` is followed by a `\n` (or `\r\n`) in `body`.
pub(crate) fn terminated(body: &[u8], line: &[u8]) -> bool {
    let start = line.as_ptr() as usize - body.as_ptr() as usize;
    let end = start + line.len();
    match body.get(end) {
        Some(b'\n') => true,
        Some(b'\r') => body.get(end + 1) == Some(&b'\n'),
        _ => false,
    }
}
