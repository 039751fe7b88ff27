//! A closed camera loop through the furnished room, for loop-closing checks: the camera
//! circles the room's centre at eye height, looking inwards and pitched down, and comes back
//! to where it started. [`RoomLoop::write_groundtruth`] writes it as the TUM ground-truth file
//! a preset replays (see [`SimOptions::groundtruth_dir`](crate::SimOptions)): the file's
//! first pose is the `static` preset's start, so the replay is the loop itself, exactly.

use std::f64::consts::TAU;
use std::path::Path;

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use sg_geometry::trajectory::{StampedPose, Trajectory};

use crate::error::{Result, SimError};
use crate::preset::Preset;

/// A circular loop in the room (scene frame: z up, the `static` preset's start at
/// `(0, -1)` looking along +y).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoomLoop {
    /// Circle radius, metres (1.59 m: a 10 m lap).
    pub radius: f64,
    /// Time for one lap, seconds.
    pub lap_seconds: f64,
    /// What the camera goes on for after the lap, as a fraction of a lap.
    pub extra_laps: f64,
    /// Camera height, metres.
    pub height: f64,
    /// Downward pitch, degrees.
    pub pitch_deg: f64,
}

impl Default for RoomLoop {
    fn default() -> Self {
        Self {
            radius: 1.59,
            lap_seconds: 10.0,
            extra_laps: 0.05,
            height: 1.4,
            pitch_deg: 10.0,
        }
    }
}

impl RoomLoop {
    /// Length of one lap, metres.
    pub fn lap_length(&self) -> f64 {
        TAU * self.radius
    }

    /// Duration of the whole path (lap and extra), seconds.
    pub fn duration(&self) -> f64 {
        self.lap_seconds * (1.0 + self.extra_laps)
    }

    /// Scene-frame `world_from_camera` (camera x right, y down, z forward) at time `t`:
    /// at `t = 0` and `t = lap_seconds` the camera is at the start.
    pub fn pose(&self, t: f64) -> Isometry3<f64> {
        let theta = TAU * t / self.lap_seconds;
        let centre = Vector3::new(0.0, -1.0 + self.radius, self.height);
        let position = centre + self.radius * Vector3::new(theta.sin(), -theta.cos(), 0.0);
        let look = Vector3::new(-theta.sin(), theta.cos(), 0.0);
        let pitch = self.pitch_deg.to_radians();
        let forward = look * pitch.cos() - Vector3::z() * pitch.sin();
        let right = look.cross(&Vector3::z()).normalize();
        let down = forward.cross(&right);
        let rotation =
            Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[right, down, forward]));
        Isometry3::from_parts(
            Translation3::from(position),
            UnitQuaternion::from_rotation_matrix(&rotation),
        )
    }

    /// The path sampled at `rate_hz`, timestamps from `start_time`.
    pub fn trajectory(&self, rate_hz: f64, start_time: f64) -> Trajectory {
        let samples = (rate_hz * self.duration()).round() as usize;
        let poses = (0..=samples)
            .map(|k| {
                let t = k as f64 / rate_hz;
                StampedPose {
                    timestamp: start_time + t,
                    pose: self.pose(t),
                }
            })
            .collect();
        Trajectory { poses }
    }

    /// Writes the path (100 Hz) into `dir` under the ground-truth file name of `preset`
    /// (use [`Preset::Static`] for a loop without people), so that a simulation with
    /// `groundtruth_dir = dir` replays it.
    pub fn write_groundtruth(&self, dir: &Path, preset: Preset) -> Result<()> {
        std::fs::create_dir_all(dir).map_err(|source| SimError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        sg_dataset::write_tum_trajectory(
            dir.join(preset.groundtruth_file()),
            &self.trajectory(100.0, 1000.0),
            Some("sg-sim room loop"),
        )?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_loop_closes_on_the_presets_start() {
        let path = RoomLoop::default();
        let start = path.pose(0.0);
        let back = path.pose(path.lap_seconds);
        assert!((start.translation.vector - Vector3::new(0.0, -1.0, 1.4)).norm() < 1e-12);
        assert!((back.translation.vector - start.translation.vector).norm() < 1e-9);
        assert!(back.rotation.angle_to(&start.rotation) < 1e-9);
        // Looking along +y, pitched down.
        let forward = start.rotation * Vector3::z();
        assert!(
            (forward - Vector3::new(0.0, 10f64.to_radians().cos(), -10f64.to_radians().sin()))
                .norm()
                < 1e-12
        );
        // Half-way: opposite side of the circle, looking back at -y.
        let half = path.pose(path.lap_seconds / 2.0);
        assert!((half.translation.vector.y - (-1.0 + 2.0 * path.radius)).abs() < 1e-9);
        // The sampled path is as long as the lap (plus the extra).
        let trajectory = path.trajectory(100.0, 0.0);
        let length: f64 = trajectory
            .poses
            .windows(2)
            .map(|w| (w[1].pose.translation.vector - w[0].pose.translation.vector).norm())
            .sum();
        let expected = path.lap_length() * (1.0 + path.extra_laps);
        assert!(
            (length - expected).abs() < 1e-3 * expected,
            "{length} vs {expected}"
        );
    }
}
