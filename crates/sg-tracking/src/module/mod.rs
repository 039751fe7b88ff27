//! Processing modules: the frame tracker (with its keyframe inserter) and its optical-flow
//! pose prior.

pub mod flow_prior;
pub mod tracker;
