//! Camera paths: replayed TUM ground truth (interpolated to the frame times, relative to the
//! first pose and placed in the room with the real gravity direction), or built-in analytic
//! paths with the speeds, ranges and durations of the TUM fr3 sequences plus smooth
//! motion-capture-like jitter.

use std::f64::consts::PI;
use std::path::Path;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sg_geometry::trajectory::Trajectory;

use crate::error::{Result, SimError};

/// A camera path: `scene_from_camera` as a function of time since the start (seconds).
#[derive(Debug, Clone)]
pub enum CameraPath {
    /// Replayed samples (time since start, `scene_from_camera`), sorted by time; played back
    /// and forth (ping-pong) beyond its end.
    Samples(Vec<(f64, Isometry3<f64>)>),
    /// An analytic path.
    Analytic(AnalyticPath),
}

/// Motion styles of the built-in analytic paths.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MotionStyle {
    /// Translation along x, y and z while looking at the target (fr3 `*_xyz`).
    Xyz,
    /// Nearly still, hand-held tremor (fr3 `*_static`).
    Static,
    /// Rotation about roll, pitch and yaw at a nearly fixed position (fr3 `*_rpy`).
    Rpy,
    /// Moving on a half sphere around the target while looking at it (fr3 `*_halfsphere`).
    Halfsphere,
}

/// A smooth analytic camera path looking at a target, with seeded jitter.
#[derive(Debug, Clone)]
pub struct AnalyticPath {
    style: MotionStyle,
    start: Point3<f64>,
    target: Point3<f64>,
    jitter: Vec<(f64, f64, f64, usize)>,
}

impl AnalyticPath {
    /// A path of `style` starting at `start` and looking at `target` (scene frame, z up).
    pub fn new(style: MotionStyle, start: Point3<f64>, target: Point3<f64>, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x007a_11e7);
        // Jitter: sinusoids of 1-5 Hz, per axis (0-2 translation, 3-5 rotation).
        let jitter = (0..18)
            .map(|i| {
                let axis = i % 6;
                let amplitude = if axis < 3 { 0.0012 } else { 0.0015 };
                (
                    rng.random_range(1.0..5.0),
                    rng.random_range(0.0..2.0 * PI),
                    amplitude * rng.random_range(0.5..1.0),
                    axis,
                )
            })
            .collect();
        Self {
            style,
            start,
            target,
            jitter,
        }
    }

    /// `scene_from_camera` at time `t` (s).
    pub fn pose(&self, t: f64) -> Isometry3<f64> {
        let forward0 = (self.target - self.start).normalize();
        let up = Vector3::z();
        let right0 = forward0.cross(&up).normalize();
        let up0 = right0.cross(&forward0);
        let s = |amplitude: f64, period: f64, phase: f64| {
            amplitude * (2.0 * PI * t / period + phase).sin()
        };
        // Smooth start: motion amplitudes ramp in over the first 2 s.
        let ramp = (t / 2.0).clamp(0.0, 1.0);
        let ramp = ramp * ramp * (3.0 - 2.0 * ramp);
        let (offset, look_offset, roll, extra_pitch, extra_yaw) = match self.style {
            MotionStyle::Xyz => {
                let d = right0 * s(0.47, 14.0, 0.0)
                    + up0 * s(0.4, 11.0, 0.8)
                    + forward0 * s(0.55, 17.0, 1.9);
                (d, right0 * s(0.25, 9.0, 0.4), s(0.06, 7.0, 0.2), 0.0, 0.0)
            }
            MotionStyle::Static => {
                let d = right0 * s(0.05, 6.0, 0.0)
                    + up0 * s(0.025, 5.0, 1.0)
                    + forward0 * s(0.025, 7.0, 2.0);
                (
                    d,
                    Vector3::zeros(),
                    s(0.02, 3.0, 0.3),
                    s(0.03, 4.0, 0.0),
                    s(0.04, 5.0, 1.0),
                )
            }
            MotionStyle::Rpy => {
                let d = right0 * s(0.35, 15.0, 0.0)
                    + up0 * s(0.22, 12.0, 1.0)
                    + forward0 * s(0.07, 9.0, 2.0);
                (
                    d,
                    Vector3::zeros(),
                    s(0.35, 6.0, 0.0),
                    s(0.3, 5.0, 1.2),
                    s(0.45, 7.0, 2.1),
                )
            }
            MotionStyle::Halfsphere => (
                Vector3::zeros(),
                Vector3::zeros(),
                s(0.05, 8.0, 0.0),
                0.0,
                0.0,
            ),
        };
        let position = match self.style {
            MotionStyle::Halfsphere => {
                // On a sphere of the start distance around the target: azimuth +-50 deg,
                // elevation 0..30 deg.
                let radius = (self.start - self.target).norm();
                let back = -forward0;
                let azimuth = ramp * s(0.87, 24.0, 0.0);
                let elevation = ramp * (0.25 + s(0.25, 13.0, -PI / 2.0)) - 0.0;
                let horizontal =
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), azimuth) * back;
                let axis = horizontal.cross(&up);
                let dir = match nalgebra::Unit::try_new(axis, 1e-9) {
                    Some(axis) => UnitQuaternion::from_axis_angle(&axis, elevation) * horizontal,
                    None => horizontal,
                };
                self.target + dir * radius
            }
            _ => self.start + offset * ramp,
        };
        let look_at = self.target + look_offset * ramp;
        let camera_z = (look_at - position).normalize();
        let camera_x = camera_z.cross(&up).normalize();
        let camera_y = camera_z.cross(&camera_x);
        let base =
            UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(
                nalgebra::Matrix3::from_columns(&[camera_x, camera_y, camera_z]),
            ));
        let mut rotation_jitter = Vector3::zeros();
        let mut translation_jitter = Vector3::zeros();
        for &(frequency, phase, amplitude, axis) in &self.jitter {
            let v = amplitude * (2.0 * PI * frequency * t + phase).sin();
            if axis < 3 {
                translation_jitter[axis] += v;
            } else {
                rotation_jitter[axis - 3] += v;
            }
        }
        // Camera-frame rotations: roll about z, pitch about x, yaw about y.
        let local = UnitQuaternion::from_scaled_axis(
            Vector3::new(extra_pitch, extra_yaw, roll) * ramp + rotation_jitter,
        );
        Isometry3::from_parts(
            Translation3::from(position.coords + translation_jitter),
            base * local,
        )
    }
}

impl CameraPath {
    /// Replays a ground-truth trajectory: `scene_from_camera(t) = scene_from_mocap *
    /// mocap_from_camera(t0 + t)`, where `scene_from_mocap` keeps the mocap's z axis as up
    /// (TUM's motion-capture frame is z up) and places the first camera at `start` (x, y; its
    /// height stays the real one) with its horizontal view direction along `heading` (a
    /// direction in the scene's floor plane).
    pub fn from_groundtruth(
        groundtruth: &Trajectory,
        start: [f64; 2],
        heading: [f64; 2],
        source: &Path,
    ) -> Result<Self> {
        let mut poses: Vec<(f64, Isometry3<f64>)> = groundtruth
            .poses
            .iter()
            .map(|p| (p.timestamp, p.pose))
            .collect();
        if poses.len() < 2 {
            return Err(SimError::Trajectory {
                path: source.to_path_buf(),
                reason: "needs at least two poses".into(),
            });
        }
        poses.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (t0, first) = poses[0];
        let forward = first.rotation * Vector3::z();
        let heading_mocap = forward.y.atan2(forward.x);
        if forward.x.hypot(forward.y) < 1e-3 {
            return Err(SimError::Trajectory {
                path: source.to_path_buf(),
                reason: "the first camera looks straight up or down; no heading".into(),
            });
        }
        let heading_scene = heading[1].atan2(heading[0]);
        let yaw =
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), heading_scene - heading_mocap);
        let rotated_first = yaw * first.translation.vector;
        let shift = Vector3::new(start[0] - rotated_first.x, start[1] - rotated_first.y, 0.0);
        let scene_from_mocap = Isometry3::from_parts(Translation3::from(shift), yaw);
        let samples = poses
            .into_iter()
            .map(|(t, pose)| (t - t0, scene_from_mocap * pose))
            .collect();
        Ok(CameraPath::Samples(samples))
    }

    /// Duration of the replayed samples (analytic paths: infinite).
    pub fn duration(&self) -> f64 {
        match self {
            CameraPath::Samples(s) => s.last().map_or(0.0, |l| l.0),
            CameraPath::Analytic(_) => f64::INFINITY,
        }
    }

    /// `scene_from_camera` at `t` seconds after the start.
    pub fn pose(&self, t: f64) -> Isometry3<f64> {
        match self {
            CameraPath::Analytic(path) => path.pose(t),
            CameraPath::Samples(samples) => {
                let duration = self.duration();
                let t = if duration > 0.0 {
                    // Ping-pong beyond the end, so motion stays continuous.
                    let period = 2.0 * duration;
                    let m = t.rem_euclid(period);
                    if m > duration {
                        period - m
                    } else {
                        m
                    }
                } else {
                    0.0
                };
                let i = samples.partition_point(|s| s.0 <= t);
                if i == 0 {
                    return samples[0].1;
                }
                if i >= samples.len() {
                    return samples[samples.len() - 1].1;
                }
                let (ta, a) = samples[i - 1];
                let (tb, b) = samples[i];
                let f = if tb > ta { (t - ta) / (tb - ta) } else { 0.0 };
                let translation = a.translation.vector.lerp(&b.translation.vector, f);
                let rotation = a.rotation.slerp(&b.rotation, f);
                Isometry3::from_parts(Translation3::from(translation), rotation)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn analytic_paths_are_smooth_and_start_at_start() {
        for style in [
            MotionStyle::Xyz,
            MotionStyle::Static,
            MotionStyle::Rpy,
            MotionStyle::Halfsphere,
        ] {
            let path = AnalyticPath::new(
                style,
                Point3::new(0.0, -1.0, 1.4),
                Point3::new(0.0, 1.6, 0.8),
                1,
            );
            let p0 = path.pose(0.0);
            assert!(
                (p0.translation.vector - Vector3::new(0.0, -1.0, 1.4)).norm() < 0.01,
                "{style:?}"
            );
            let forward = p0.rotation * Vector3::z();
            assert!(forward.y > 0.9, "{style:?} looks at the target");
            let mut last = p0;
            for k in 1..900 {
                let p = path.pose(k as f64 / 30.0);
                let step = (p.translation.vector - last.translation.vector).norm();
                let turn = (p.rotation * last.rotation.inverse()).angle();
                assert!(
                    step < 0.04 && turn < 0.06,
                    "{style:?} frame {k}: step {step} turn {turn}"
                );
                last = p;
            }
        }
    }

    #[test]
    fn replay_places_first_camera_and_keeps_relative_motion() {
        let mut gt = Trajectory::default();
        let a = Isometry3::from_parts(
            Translation3::new(1.0, 2.0, 1.5),
            UnitQuaternion::from_euler_angles(-1.8, 0.1, 0.7),
        );
        let b = a * Isometry3::translation(0.1, -0.05, 0.2);
        gt.push(100.0, a);
        gt.push(101.0, b);
        let path = CameraPath::from_groundtruth(&gt, [0.0, -1.0], [0.0, 1.0], Path::new("gt"))
            .expect("path");
        let p0 = path.pose(0.0);
        assert!((p0.translation.vector - Vector3::new(0.0, -1.0, 1.5)).norm() < 1e-9);
        let f = p0.rotation * Vector3::z();
        assert!(f.x.abs() < 1e-9 && f.y > 0.0);
        let relative = p0.inverse() * path.pose(1.0);
        assert!((relative.translation.vector - Vector3::new(0.1, -0.05, 0.2)).norm() < 1e-9);
        // Ping-pong: t = 1.5 mirrors t = 0.5.
        let mid = path.pose(0.5);
        assert!((path.pose(1.5).translation.vector - mid.translation.vector).norm() < 1e-12);
    }
}
