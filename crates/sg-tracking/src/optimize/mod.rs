//! Optimisation: motion-only pose optimisation (bundle adjustment comes with local mapping).

pub mod pose;

pub use pose::{
    optimize_pose, renormalized, PoseObservation, PoseOptimizerSettings, PoseResult,
    StereoIntrinsics,
};
