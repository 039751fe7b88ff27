//! Processing modules: the frame tracker (with its keyframe inserter).

pub mod tracker;
