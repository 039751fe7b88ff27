//! Timestamped trajectories and their evaluation against ground truth (APE / RPE as evo
//! computes them).
//!
//! A [`Trajectory`] is a list of [`StampedPose`]s: `world_from_camera` poses with their
//! timestamps in seconds. File IO (TUM format) lives in `sg-dataset`; this module is pure math.

use nalgebra::Isometry3;

/// One pose with its timestamp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StampedPose {
    /// Time in seconds (e.g. a TUM timestamp, seconds since the epoch).
    pub timestamp: f64,
    /// The pose, `world_from_camera` by the project's convention.
    pub pose: Isometry3<f64>,
}

impl StampedPose {
    /// Pairs a timestamp with a pose.
    pub fn new(timestamp: f64, pose: Isometry3<f64>) -> Self {
        Self { timestamp, pose }
    }
}

/// A timestamped pose sequence, in file order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trajectory {
    /// The poses, in the order they were given (normally increasing time).
    pub poses: Vec<StampedPose>,
}

impl Trajectory {
    /// A trajectory from stamped poses.
    pub fn new(poses: Vec<StampedPose>) -> Self {
        Self { poses }
    }

    /// Number of poses.
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    /// True when there are no poses.
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// The timestamps, in order.
    pub fn timestamps(&self) -> Vec<f64> {
        self.poses.iter().map(|p| p.timestamp).collect()
    }

    /// Appends a pose.
    pub fn push(&mut self, timestamp: f64, pose: Isometry3<f64>) {
        self.poses.push(StampedPose { timestamp, pose });
    }

    /// The pose nearest in time to `timestamp`, if one lies within `max_difference` seconds.
    /// Ties go to the earlier pose. Linear in the length when the trajectory is unsorted,
    /// logarithmic when it is sorted by time.
    pub fn nearest(&self, timestamp: f64, max_difference: f64) -> Option<&StampedPose> {
        let sorted = self
            .poses
            .windows(2)
            .all(|w| w[0].timestamp <= w[1].timestamp);
        let best = if sorted {
            let split = self.poses.partition_point(|p| p.timestamp < timestamp);
            [split.checked_sub(1), Some(split)]
                .into_iter()
                .flatten()
                .filter_map(|i| self.poses.get(i))
                .min_by(|a, b| {
                    (a.timestamp - timestamp)
                        .abs()
                        .total_cmp(&(b.timestamp - timestamp).abs())
                })
        } else {
            self.poses.iter().min_by(|a, b| {
                (a.timestamp - timestamp)
                    .abs()
                    .total_cmp(&(b.timestamp - timestamp).abs())
            })
        };
        best.filter(|p| (p.timestamp - timestamp).abs() <= max_difference)
    }
}

impl FromIterator<StampedPose> for Trajectory {
    fn from_iter<I: IntoIterator<Item = StampedPose>>(iter: I) -> Self {
        Self {
            poses: iter.into_iter().collect(),
        }
    }
}
