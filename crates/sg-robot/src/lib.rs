#![doc = include_str!("../README.md")]

pub mod astar;
pub mod base;
pub mod grid;
pub mod kinematics;
pub mod mapio;
pub mod mission;
pub mod nav;
pub mod octree;
pub mod plot;
pub mod protocol;
pub mod serial;
pub mod sim;

pub use base::{Base, BaseStatus, ErrorKind, Odometry};
pub use grid::{GridExt, InflatedGrid, InflationConfig, OccupancyGrid2D};
pub use kinematics::{MecanumGeometry, Pose2, Twist, WheelSpeeds};
pub use nav::{GoalQuery, NavGoalObject, NavPlan, PlanError};
pub use sim::{SimConfig, SimulatedBase};
