//! Subcommands of the `sg-slam` binary, one module each.

pub mod demo;
pub mod detect;
pub mod eval;
pub mod goto;
pub mod ros1;
pub mod ros2;
pub mod run;
pub mod sim;
