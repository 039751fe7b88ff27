//! A time-stepped simulated Mecanum base with seeded wheel slip and encoder noise.
//!
//! The simulation keeps two poses: the *true* pose (where the robot really is, what a collision
//! check or a localisation system sees) and the *odometry* pose (what the wheel encoders
//! dead-reckon). Each step of [`SimulatedBase::advance`]:
//!
//! 1. the commanded twist becomes wheel speeds, saturated to `max_wheel_speed` with one common
//!    factor (so the direction is kept);
//! 2. each wheel turns at that speed plus Gaussian motor noise (`wheel_noise_std`, rad/s) – the
//!    encoders measure this rotation and odometry integrates it;
//! 3. each wheel's contact with the floor loses a random fraction of that rotation, uniform in
//!    `[0, slip]` – the true pose integrates the twist of these slipped speeds.
//!
//! Every random draw comes from a ChaCha8 generator seeded at construction.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::base::{Base, BaseStatus, Error, ErrorKind, ErrorType, Odometry};
use crate::kinematics::{MecanumGeometry, OdometryIntegrator, Pose2, Twist, WheelSpeeds};

/// Parameters of a [`SimulatedBase`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimConfig {
    /// Wheel geometry.
    pub geometry: MecanumGeometry,
    /// Largest wheel speed the motors reach, rad/s.
    pub max_wheel_speed: f64,
    /// Largest fraction of a wheel's rotation lost to slip in one step (0 = no slip).
    pub slip: f64,
    /// Standard deviation of the motor speed noise, rad/s (0 = none).
    pub wheel_noise_std: f64,
    /// Where the robot starts (both true and odometry pose).
    pub start: Pose2,
    /// Battery voltage reported by [`Base::status`], volts.
    pub battery_voltage: f64,
}

impl SimConfig {
    /// No slip, no noise, the default geometry, 20 rad/s wheels, starting at the origin.
    pub fn ideal() -> Self {
        Self {
            geometry: MecanumGeometry::default(),
            max_wheel_speed: 20.0,
            slip: 0.0,
            wheel_noise_std: 0.0,
            start: Pose2::default(),
            battery_voltage: 12.0,
        }
    }

    /// The ideal configuration with `slip` and `wheel_noise_std` set.
    pub fn with_disturbances(slip: f64, wheel_noise_std: f64) -> Self {
        Self {
            slip,
            wheel_noise_std,
            ..Self::ideal()
        }
    }
}

/// Error of the simulated base.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum SimError {
    /// The commanded twist has a NaN or infinite component.
    #[error("commanded twist is not finite")]
    NonFiniteTwist,
}

impl Error for SimError {
    fn kind(&self) -> ErrorKind {
        match self {
            SimError::NonFiniteTwist => ErrorKind::InvalidCommand,
        }
    }
}

/// A simulated Mecanum base; call [`SimulatedBase::advance`] to let time pass.
#[derive(Debug, Clone)]
pub struct SimulatedBase {
    config: SimConfig,
    rng: ChaCha8Rng,
    commanded: Twist,
    true_pose: Pose2,
    odometry: OdometryIntegrator,
    measured_twist: Twist,
    time: f64,
}

impl SimulatedBase {
    /// A simulated base with `config`, all randomness drawn from `seed`.
    pub fn new(config: SimConfig, seed: u64) -> Self {
        Self {
            config,
            rng: ChaCha8Rng::seed_from_u64(seed),
            commanded: Twist::ZERO,
            true_pose: config.start,
            odometry: OdometryIntegrator::new(config.start),
            measured_twist: Twist::ZERO,
            time: 0.0,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// Where the robot really is (ground truth, as a localisation system would see it).
    pub fn true_pose(&self) -> Pose2 {
        self.true_pose
    }

    /// Simulated time, seconds.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Moves the robot for `dt` seconds under the current command (see the module docs).
    /// A non-finite or non-positive `dt` does nothing.
    pub fn advance(&mut self, dt: f64) {
        if !(dt.is_finite() && dt > 0.0) {
            return;
        }
        let geometry = self.config.geometry;
        let commanded = geometry
            .wheel_speeds(self.commanded)
            .saturated(self.config.max_wheel_speed);
        let mut turning = commanded.to_array();
        if self.config.wheel_noise_std > 0.0 {
            if let Ok(normal) = Normal::new(0.0, self.config.wheel_noise_std) {
                for w in &mut turning {
                    *w += normal.sample(&mut self.rng);
                }
            }
        }
        let mut gripping = turning;
        if self.config.slip > 0.0 {
            let slip = self.config.slip.min(1.0);
            for w in &mut gripping {
                *w *= 1.0 - self.rng.random_range(0.0..=slip);
            }
        }
        let turning = WheelSpeeds::from_array(turning);
        self.measured_twist = geometry.twist(turning);
        self.odometry.integrate_twist(self.measured_twist, dt);
        self.true_pose = self
            .true_pose
            .integrate(geometry.twist(WheelSpeeds::from_array(gripping)), dt);
        self.time += dt;
    }

    /// Teleports the robot (true and odometry pose) to `pose`.
    pub fn reset(&mut self, pose: Pose2) {
        self.true_pose = pose;
        self.odometry.reset(pose);
    }
}

impl ErrorType for SimulatedBase {
    type Error = SimError;
}

impl Base for SimulatedBase {
    fn set_twist(&mut self, twist: Twist) -> Result<(), SimError> {
        if !twist.is_finite() {
            return Err(SimError::NonFiniteTwist);
        }
        self.commanded = self
            .config
            .geometry
            .saturate_twist(twist, self.config.max_wheel_speed);
        Ok(())
    }

    fn odometry(&mut self) -> Result<Odometry, SimError> {
        Ok(Odometry {
            pose: self.odometry.pose(),
            twist: self.measured_twist,
            time: self.time,
        })
    }

    fn stop(&mut self) -> Result<(), SimError> {
        self.commanded = Twist::ZERO;
        Ok(())
    }

    fn status(&mut self) -> Result<BaseStatus, SimError> {
        Ok(BaseStatus {
            battery_voltage: Some(self.config.battery_voltage),
            motor_fault: false,
            emergency_stop: false,
            commanded: self.commanded,
            rejected_frames: 0,
        })
    }
}
