//! Suspicious input, flagged in the log and counted in `summary.json` (`input_checks`):
//!
//! - colour images cut short (a JPEG without its end-of-image marker, see
//!   [`sg_dataset::DatasetError::TruncatedImage`]): the frame is skipped and the file named;
//! - depth pixels above `Tracking.maxDepth` or saturated (raw 65535, 13.1 m at the TUM scale):
//!   treated as no measurement (raw 0) before tracking and mapping see them;
//! - a detector whose test forward pass gives NaN or infinite outputs (damaged weights).

use std::path::PathBuf;

use super::SystemSettings;

/// The raw depth value a saturated sensor reports.
pub const SATURATED_DEPTH: u16 = u16::MAX;

/// What a run found suspicious in its input.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct InputChecks {
    /// Colour images that end before their end-of-image marker (skipped), by path.
    pub truncated_images: Vec<PathBuf>,
    /// Frames with at least one depth pixel above `Tracking.maxDepth` or saturated.
    pub frames_with_invalid_depth: usize,
    /// Depth pixels above `Tracking.maxDepth` or saturated, treated as no measurement.
    pub invalid_depth_pixels: u64,
    /// Warnings of the detector about itself (e.g. NaN outputs from damaged weights).
    pub detector_warnings: Vec<String>,
}

/// The largest raw depth value kept for `max_depth` metres at `depth_factor` raw units per
/// metre (never the saturated value).
pub fn max_raw_depth(max_depth: f64, depth_factor: f64) -> u16 {
    let raw = (max_depth * depth_factor).floor();
    if raw.is_finite() && raw < f64::from(SATURATED_DEPTH) {
        raw.max(0.0) as u16
    } else {
        SATURATED_DEPTH - 1
    }
}

/// Sets every raw depth above `max_raw` (and every saturated value) to 0 (no measurement);
/// returns how many were changed.
pub fn invalidate_far_depth(depth: &mut [u16], max_raw: u16) -> usize {
    let limit = max_raw.min(SATURATED_DEPTH - 1);
    let mut changed = 0;
    for d in depth.iter_mut() {
        if *d > limit {
            *d = 0;
            changed += 1;
        }
    }
    changed
}

impl InputChecks {
    /// Applies [`invalidate_far_depth`] to frame `frame_id`, counts and (for the first such
    /// frame) logs what it changed.
    pub fn check_depth(&mut self, frame_id: u64, depth: &mut [u16], max_raw: u16, max_depth: f64) {
        let changed = invalidate_far_depth(depth, max_raw);
        if changed == 0 {
            return;
        }
        if self.frames_with_invalid_depth == 0 {
            tracing::warn!(
                "frame {frame_id}: {changed} depth pixels above Tracking.maxDepth ({max_depth} m) \
                 or saturated (raw {SATURATED_DEPTH}) are treated as no measurement (further \
                 frames counted in summary.json)"
            );
        } else {
            tracing::debug!("frame {frame_id}: {changed} invalid depth pixels");
        }
        self.frames_with_invalid_depth += 1;
        self.invalid_depth_pixels += changed as u64;
    }
}

/// The first frame's colour image against the settings' image size: a mismatch would skip
/// every frame, so it stops the run before tracking, naming the keys and the settings file.
pub(super) fn check_first_frame_size(
    sequence: &sg_dataset::TumSequence,
    settings: &SystemSettings,
) -> anyhow::Result<()> {
    let Some(first) = sequence.frame_pairs().first() else {
        return Ok(());
    };
    let rgb = sg_dataset::sequence::load_rgb(&first.rgb);
    if let Ok(image) = rgb {
        let (w, h) = image.dimensions();
        let c = &settings.camera.camera;
        if (w, h) != (c.width, c.height) {
            anyhow::bail!(
                "the first image {} is {w}x{h} but the settings say Camera.width x \
                 Camera.height = {}x{} ({}); no frame could be tracked. Set Camera.width: {w} \
                 and Camera.height: {h} (and the intrinsics of that resolution)",
                first.rgb.path.display(),
                c.width,
                c.height,
                settings.source_name()
            );
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn far_and_saturated_depth_becomes_no_measurement() {
        // 5 m at the TUM scale is raw 25000.
        let max_raw = max_raw_depth(5.0, 5000.0);
        assert_eq!(max_raw, 25000);
        let mut depth = vec![0, 1, 25000, 25001, 40000, SATURATED_DEPTH];
        assert_eq!(invalidate_far_depth(&mut depth, max_raw), 3);
        assert_eq!(depth, [0, 1, 25000, 0, 0, 0]);
        // A limit beyond the 16-bit range still drops the saturated value.
        let max_raw = max_raw_depth(100.0, 5000.0);
        assert_eq!(max_raw, SATURATED_DEPTH - 1);
        let mut depth = vec![SATURATED_DEPTH - 1, SATURATED_DEPTH];
        assert_eq!(invalidate_far_depth(&mut depth, max_raw), 1);
        assert_eq!(depth, [SATURATED_DEPTH - 1, 0]);
        let mut checks = InputChecks::default();
        let mut depth = vec![SATURATED_DEPTH; 4];
        checks.check_depth(3, &mut depth, 25000, 5.0);
        checks.check_depth(4, &mut [10; 4], 25000, 5.0);
        assert_eq!(
            (
                checks.frames_with_invalid_depth,
                checks.invalid_depth_pixels
            ),
            (1, 4)
        );
    }
}
