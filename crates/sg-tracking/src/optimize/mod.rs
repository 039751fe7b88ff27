//! Optimisation: motion-only pose optimisation ([`pose`]) and local bundle adjustment
//! ([`local_ba`]).

pub mod local_ba;
pub mod pose;
pub mod synthetic;

pub use local_ba::{
    local_bundle_adjustment, BundleObservation, BundlePose, BundleProblem, BundleResult,
    LocalBaSettings, SchurLm,
};
pub use pose::{
    optimize_pose, renormalized, PoseObservation, PoseOptimizerSettings, PoseResult,
    StereoIntrinsics,
};
