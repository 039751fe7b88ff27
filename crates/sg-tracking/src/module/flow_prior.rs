//! A pose prior from the optical flow between the last frame and this one.
//!
//! The constant-velocity model predicts this frame's pose from the last two; when the camera
//! accelerates or turns fast (TUM's rpy sequences, a sequence played at two or three times its
//! speed) that prediction is off by several degrees, tens of pixels, more than the motion-model
//! search window, and the matches found around it are wrong. The dynamic-feature rejection
//! stage has already tracked every keypoint of this frame into the last image with pyramidal
//! Lucas-Kanade, which finds the true displacement whatever the motion model says. With this
//! frame's depth each tracked keypoint is a 3D point in this camera, `X_c`, observed at the
//! pixel `p_l` in the last image; the pose `T_lc` (this camera to the last) minimises
//!
//! ```text
//! Σ ρ(‖π(T_lc X_c) − p_l‖² / σ²)
//! ```
//!
//! with the robust pose optimiser ([`optimize_pose`], Huber kernel, 4 rounds with outlier
//! classification), started from the constant-velocity guess. The prior is
//! `T_cw = T_lc⁻¹ T_lw`. Flow that is wrong (occlusions, moving objects the rejection kept)
//! ends as outliers; a fit with too few inliers, or too small a share of them, gives no prior
//! and the tracker keeps the constant-velocity model.

use nalgebra::{Isometry3, Point2};

use crate::data::Frame;
use crate::optimize::pose::{
    optimize_pose, PoseObservation, PoseOptimizerSettings, StereoIntrinsics,
};

/// Acceptance of a flow prior.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlowPriorSettings {
    /// Inliers the fit needs (30).
    pub min_inliers: usize,
    /// Share of the flow pairs with depth that must be inliers (0.5).
    pub min_inlier_ratio: f64,
    /// Flow pairs with depth used at most: above it every k-th pair is kept, evenly over the
    /// keypoints (300; the pose has 6 degrees of freedom, the cost grows with the pairs).
    pub max_pairs: usize,
}

impl Default for FlowPriorSettings {
    fn default() -> Self {
        Self {
            min_inliers: 30,
            min_inlier_ratio: 0.5,
            max_pairs: 300,
        }
    }
}

/// A fitted flow prior.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlowPrior {
    /// The predicted `T_cw` of this frame.
    pub camera_from_world: Isometry3<f64>,
    /// Flow pairs with depth that fitted.
    pub inliers: usize,
    /// Flow pairs with depth given to the fit.
    pub pairs: usize,
}

/// Fits the prior of `frame` (module docs). `previous_positions[i]` is where keypoint `i` of
/// `frame` lies in the last image (raw pixels), `last_from_world` the last frame's `T_cw` and
/// `guess` this frame's constant-velocity `T_cw` (the last frame's pose when there is no
/// velocity). `None` when the pairs are too few or the fit is not accepted.
pub fn fit_flow_prior(
    frame: &Frame,
    previous_positions: &[Option<Point2<f64>>],
    last_from_world: &Isometry3<f64>,
    guess: &Isometry3<f64>,
    settings: &FlowPriorSettings,
    optimizer: &PoseOptimizerSettings,
) -> Option<FlowPrior> {
    let camera = &frame.calibration.camera;
    let sigma2 = &frame.calibration.pyramid.level_sigma2;
    let mut observations: Vec<PoseObservation> = previous_positions
        .iter()
        .enumerate()
        .filter_map(|(i, previous)| {
            let previous = (*previous)?;
            let z = *frame.depths.get(i)?;
            if !(z > 0.0 && z.is_finite()) {
                return None;
            }
            let kp = frame.keypoints_undistorted.get(i)?;
            let point = camera.back_project_undistorted(&Point2::new(kp.x, kp.y), z);
            let observed = camera.undistort_pixel(&previous);
            let inv_sigma2 = 1.0 / sigma2.get(kp.octave).copied().unwrap_or(1.0);
            Some(PoseObservation {
                point,
                u: observed.x,
                v: observed.y,
                right_u: None,
                inv_sigma2,
            })
        })
        .collect();
    if settings.max_pairs > 0 && observations.len() > settings.max_pairs {
        let stride = observations.len().div_ceil(settings.max_pairs);
        observations = observations.into_iter().step_by(stride).collect();
    }
    if observations.len() < settings.min_inliers {
        return None;
    }
    let intrinsics = StereoIntrinsics {
        fx: camera.fx,
        fy: camera.fy,
        cx: camera.cx,
        cy: camera.cy,
        bf: frame.calibration.bf,
    };
    let initial = last_from_world * guess.inverse();
    let fit = optimize_pose(&initial, &observations, &intrinsics, optimizer);
    let ratio = fit.inlier_count as f64 / observations.len() as f64;
    if fit.inlier_count < settings.min_inliers || ratio < settings.min_inlier_ratio {
        return None;
    }
    let last_from_current = fit.camera_from_world;
    Some(FlowPrior {
        camera_from_world: last_from_current.inverse() * last_from_world,
        inliers: fit.inlier_count,
        pairs: observations.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::RgbdCalibration;
    use crate::feature::{Features, KeyPoint, ScalePyramid};
    use nalgebra::{Translation3, UnitQuaternion, Vector3};
    use sg_geometry::RgbdCameraSettings;
    use std::sync::Arc;

    /// A frame whose keypoints see points on a slanted plane, and where they were in a last
    /// camera `last_from_current` away; a share of the flow is corrupted.
    fn scene(
        last_from_current: &Isometry3<f64>,
        corrupt_every: usize,
    ) -> (Frame, Vec<Option<Point2<f64>>>) {
        let settings = RgbdCameraSettings::tum_freiburg3();
        let calibration =
            Arc::new(RgbdCalibration::new(&settings, ScalePyramid::new(8, 1.2)).expect("cal"));
        let camera = &calibration.camera;
        let mut keypoints = Vec::new();
        let mut depths = Vec::new();
        for row in 0..20 {
            for col in 0..25 {
                let (u, v) = (20.0 + 24.0 * col as f64, 20.0 + 22.0 * row as f64);
                keypoints.push(KeyPoint {
                    x: u,
                    y: v,
                    angle: 0.0,
                    octave: 0,
                    response: 1.0,
                });
                depths.push(1.5 + 0.002 * u + 0.001 * v);
            }
        }
        let n = keypoints.len();
        let features = Features {
            keypoints,
            descriptors: vec![Default::default(); n],
        };
        let mut frame = Frame::new(0, 0.0, features, None, calibration.clone());
        frame.depths = depths;
        let positions = (0..n)
            .map(|i| {
                let kp = frame.keypoints_undistorted[i];
                let p = camera.back_project_undistorted(&Point2::new(kp.x, kp.y), frame.depths[i]);
                let q = camera.project(&(last_from_current * p))?;
                Some(if corrupt_every > 0 && i % corrupt_every == 0 {
                    Point2::new(q.x + 25.0, q.y - 17.0)
                } else {
                    q
                })
            })
            .collect();
        (frame, positions)
    }

    fn motion() -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(0.04, -0.02, 0.03),
            UnitQuaternion::from_scaled_axis(Vector3::new(0.03, -0.06, 0.02)),
        )
    }

    #[test]
    fn recovers_a_fast_motion_from_a_far_guess_with_a_third_of_the_flow_wrong() {
        let last_from_current = motion();
        let (frame, positions) = scene(&last_from_current, 3);
        let last_from_world = Isometry3::from_parts(
            Translation3::new(0.3, 0.1, -0.2),
            UnitQuaternion::from_scaled_axis(Vector3::new(0.1, 0.2, -0.1)),
        );
        let truth = last_from_current.inverse() * last_from_world;
        // The guess: no motion at all (about 4 degrees and 5 cm off).
        let prior = fit_flow_prior(
            &frame,
            &positions,
            &last_from_world,
            &last_from_world,
            &FlowPriorSettings::default(),
            &PoseOptimizerSettings::default(),
        )
        .expect("a prior");
        let error = truth.inverse() * prior.camera_from_world;
        assert!(error.translation.vector.norm() < 1e-6, "{error:?}");
        assert!(error.rotation.angle() < 1e-6, "{error:?}");
        // 500 pairs, every 2nd kept; a third of those corrupted.
        assert_eq!(prior.pairs, 250);
        assert!(
            prior.inliers >= 160 && prior.inliers <= 170,
            "{}",
            prior.inliers
        );
    }

    #[test]
    fn refuses_flow_that_does_not_fit_one_motion() {
        let (frame, positions) = scene(&motion(), 2);
        let identity = Isometry3::identity();
        // Every pair, so that half of those fitted are wrong.
        let settings = FlowPriorSettings {
            min_inlier_ratio: 0.6,
            max_pairs: 0,
            ..FlowPriorSettings::default()
        };
        let prior = fit_flow_prior(
            &frame,
            &positions,
            &identity,
            &identity,
            &settings,
            &PoseOptimizerSettings::default(),
        );
        assert!(prior.is_none(), "{prior:?}");
    }

    #[test]
    fn needs_pairs_with_depth() {
        let (mut frame, positions) = scene(&motion(), 0);
        frame.depths.iter_mut().for_each(|z| *z = 0.0);
        let identity = Isometry3::identity();
        assert!(fit_flow_prior(
            &frame,
            &positions,
            &identity,
            &identity,
            &FlowPriorSettings::default(),
            &PoseOptimizerSettings::default(),
        )
        .is_none());
    }
}
