//! The camera on a robot base: the TF tree `map -> base -> camera` (REP 105's `map ->
//! base_link`, with the camera's mounting as the static `base -> camera`), instead of the
//! direct `map -> camera` of a hand-held camera.
//!
//! The mounting is given as a URDF joint gives it: `x, y, z, roll, pitch, yaw` of the camera's
//! body frame (REP 103: x forward, y left, z up) in the base frame, metres and radians (fixed
//! axes, roll about x first). The optical frame the poses are tracked in (x right, y down,
//! z forward) is the body frame turned by the fixed rotation of camera drivers
//! ([`crate::map_from_world`]'s rotation: `body_from_optical`).

use nalgebra::{Isometry3, Translation3, UnitQuaternion};

use crate::convert::{map_from_world, pose_from_isometry, Frames};
use crate::error::{Result, RosError};
use crate::msg::{Header, Time, TransformStamped};

/// A camera mounted on a base.
#[derive(Debug, Clone, PartialEq)]
pub struct Mounting {
    /// The base's frame id (e.g. `base_link`).
    pub base_frame: String,
    /// The camera's optical frame in the base frame.
    pub base_from_optical: Isometry3<f64>,
}

impl Mounting {
    /// A mounting from `x,y,z,roll,pitch,yaw` (the camera body frame in the base frame).
    pub fn from_xyz_rpy(base_frame: &str, text: &str) -> Result<Self> {
        crate::msg::check_frame_id(base_frame)?;
        let values: Vec<f64> = text
            .split(',')
            .map(|v| v.trim().parse::<f64>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|e| RosError::Config(format!("camera mounting {text:?}: {e}")))?;
        let [x, y, z, roll, pitch, yaw] = values[..] else {
            return Err(RosError::Config(format!(
                "camera mounting {text:?}: expected x,y,z,roll,pitch,yaw (6 numbers), got {}",
                values.len()
            )));
        };
        if values.iter().any(|v| !v.is_finite()) {
            return Err(RosError::Config(format!(
                "camera mounting {text:?} is not finite"
            )));
        }
        let base_from_body = Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_euler_angles(roll, pitch, yaw),
        );
        Ok(Self {
            base_frame: base_frame.to_string(),
            base_from_optical: base_from_body * map_from_world(),
        })
    }

    /// The TF `map -> base` at `stamp` for the tracked camera pose `world_from_camera`.
    pub fn base_transform(
        &self,
        world_from_camera: &Isometry3<f64>,
        stamp: Time,
        frames: &Frames,
    ) -> TransformStamped {
        let map_from_base = map_from_world() * world_from_camera * self.base_from_optical.inverse();
        transform(&map_from_base, stamp, &frames.map, &self.base_frame)
    }

    /// The static TF `base -> camera` (the mounting).
    pub fn camera_transform(&self, stamp: Time, frames: &Frames) -> TransformStamped {
        transform(
            &self.base_from_optical,
            stamp,
            &self.base_frame,
            &frames.camera,
        )
    }
}

fn transform(
    parent_from_child: &Isometry3<f64>,
    stamp: Time,
    parent: &str,
    child: &str,
) -> TransformStamped {
    let pose = pose_from_isometry(parent_from_child);
    TransformStamped {
        header: Header::new(stamp, parent),
        child_frame_id: child.to_string(),
        translation: pose.position,
        rotation: pose.orientation,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::convert::isometry_from_pose;
    use crate::msg::Pose;
    use nalgebra::Vector3;

    fn iso(t: &TransformStamped) -> Isometry3<f64> {
        isometry_from_pose(&Pose {
            position: t.translation,
            orientation: t.rotation,
        })
        .expect("rotation")
    }

    #[test]
    fn map_to_base_to_camera_is_the_tracked_camera_pose() {
        let mounting = Mounting::from_xyz_rpy("base_link", "0.1, 0, 0.5, 0, 0.2, 0").expect("ok");
        let frames = Frames::default();
        let world_from_camera = Isometry3::from_parts(
            Translation3::new(0.3, -0.1, 1.2),
            UnitQuaternion::from_euler_angles(0.1, -0.4, 0.05),
        );
        let t = Time::from_secs_f64(12.5);
        let to_base = mounting.base_transform(&world_from_camera, t, &frames);
        let to_camera = mounting.camera_transform(t, &frames);
        assert_eq!(
            (
                to_base.header.frame_id.as_str(),
                to_base.child_frame_id.as_str()
            ),
            ("map", "base_link")
        );
        assert_eq!(
            (
                to_camera.header.frame_id.as_str(),
                to_camera.child_frame_id.as_str()
            ),
            ("base_link", "camera_rgb_optical_frame")
        );
        let composed = iso(&to_base) * iso(&to_camera);
        let direct = map_from_world() * world_from_camera;
        assert!((composed.translation.vector - direct.translation.vector).norm() < 1e-12);
        assert!(composed.rotation.angle_to(&direct.rotation) < 1e-12);
        // The mounting: the optical axis (z) points along the body's x, pitched 0.2 rad down
        // (a positive pitch about y turns x towards -z), from 0.5 m above the base.
        let axis = mounting.base_from_optical.rotation * Vector3::z();
        assert!((axis - Vector3::new(0.2f64.cos(), 0.0, -(0.2f64.sin()))).norm() < 1e-12);
        assert!((mounting.base_from_optical.translation.vector.z - 0.5).abs() < 1e-12);
    }

    #[test]
    fn bad_mountings_are_clear_errors() {
        for text in ["1,2,3", "a,0,0,0,0,0", "0,0,0,0,0,inf"] {
            let err = Mounting::from_xyz_rpy("base_link", text).expect_err(text);
            assert!(err.to_string().contains("camera mounting"), "{err}");
        }
        assert!(Mounting::from_xyz_rpy("/base_link", "0,0,0,0,0,0").is_err());
    }
}
