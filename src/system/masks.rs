//! Ground-truth dynamic masks of a sequence (`masks.txt`, as sg-sim writes it), for scoring
//! the rejection of a run against them.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use sg_tracking::rejection::MaskScore;

use super::FrameRecord;

/// The masks listed in a sequence's `masks.txt` (`timestamp masks/<file>.png` per line).
#[derive(Debug, Default)]
pub(super) struct DynamicMasks {
    /// Sorted by timestamp.
    entries: Vec<(f64, PathBuf)>,
    unreadable: AtomicUsize,
}

/// Largest difference between a frame's and its mask's timestamps, seconds.
const MATCH_TOLERANCE: f64 = 1e-4;

impl DynamicMasks {
    /// The masks of the sequence in `dir`; none when it has no `masks.txt`, or a logged
    /// warning and none when that file cannot be read.
    pub(super) fn open(dir: &Path) -> Self {
        let list = dir.join("masks.txt");
        let text = match std::fs::read_to_string(&list) {
            Ok(text) => text,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Self::default(),
            Err(e) => {
                tracing::warn!("{}: {e}; the rejection is not scored", list.display());
                return Self::default();
            }
        };
        let mut entries = Vec::new();
        for (number, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let mut fields = line.split_whitespace();
            match (fields.next().map(str::parse::<f64>), fields.next()) {
                (Some(Ok(t)), Some(file)) if t.is_finite() => entries.push((t, dir.join(file))),
                _ => tracing::warn!(
                    "{} line {}: not `timestamp file`; skipped",
                    list.display(),
                    number + 1
                ),
            }
        }
        entries.sort_by(|a, b| a.0.total_cmp(&b.0));
        Self {
            entries,
            unreadable: AtomicUsize::new(0),
        }
    }

    /// The mask of the frame at `timestamp` (`None` when there is none or it cannot be read;
    /// the first unreadable one is logged).
    pub(super) fn load(&self, timestamp: f64) -> Option<image::GrayImage> {
        let i = self
            .entries
            .partition_point(|e| e.0 < timestamp - MATCH_TOLERANCE);
        let (t, path) = self.entries.get(i)?;
        if (t - timestamp).abs() > MATCH_TOLERANCE {
            return None;
        }
        match image::open(path) {
            Ok(mask) => Some(mask.to_luma8()),
            Err(e) => {
                if self.unreadable.fetch_add(1, Ordering::Relaxed) == 0 {
                    tracing::warn!("mask {}: {e}; the frame is not scored", path.display());
                }
                None
            }
        }
    }
}

/// Dynamic-keypoint precision and recall of a run against ground-truth masks
/// ([`MaskScore`] summed over the frames with a mask).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct MaskTotals {
    /// Frames scored.
    pub frames: usize,
    /// Rejected keypoints on a mask.
    pub true_positives: usize,
    /// Rejected keypoints off every mask (silhouette corners apart).
    pub false_positives: usize,
    /// Of which: put on a dynamic object by the depth segmentation (the others were rejected
    /// by the epipolar test or for lacking a flow inside a dynamic box).
    pub false_positives_on_object: usize,
    /// Kept keypoints on a mask.
    pub false_negatives: usize,
    /// Of which: labelled unknown (their flow failed outside every region).
    pub false_negatives_unknown: usize,
    /// `tp / (tp + fp)`.
    pub precision: f64,
    /// `tp / (tp + fn)`.
    pub recall: f64,
}

impl MaskTotals {
    pub(super) fn of(records: &[FrameRecord]) -> Option<Self> {
        let mut total = MaskScore::default();
        let mut frames = 0;
        for score in records.iter().filter_map(|r| r.mask_score.as_ref()) {
            total.merge(score);
            frames += 1;
        }
        (frames > 0).then(|| Self {
            frames,
            true_positives: total.true_positives,
            false_positives: total.false_positives,
            false_positives_on_object: total.false_positives_on_object,
            false_negatives: total.false_negatives,
            false_negatives_unknown: total.false_negatives_unknown,
            precision: total.precision(),
            recall: total.recall(),
        })
    }
}
