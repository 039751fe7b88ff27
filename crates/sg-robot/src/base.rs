//! The [`Base`] trait: one interface for every mobile base, in the spirit of `embedded-hal`.
//!
//! A base takes body velocity commands ([`Twist`]) and reports where it thinks it is
//! ([`Odometry`]) and how it is doing ([`BaseStatus`]). Every method takes `&mut self` and is
//! fallible; each implementation has its own error type, and every error can be classified by a
//! [`ErrorKind`] so that generic code (a path follower, a teleoperation loop) can react without
//! knowing the driver.
//!
//! # For users
//!
//! Write code generic over `B: Base` and it runs on the simulated base, on the serial STM32
//! board, or on any base someone writes later. React to errors through [`Error::kind`]:
//!
//! ```
//! use sg_robot::base::{Base, Error as _, ErrorKind};
//! use sg_robot::kinematics::Twist;
//! use sg_robot::sim::{SimConfig, SimulatedBase};
//!
//! /// Drives forward slowly; stops (best effort) and reports the kind of any failure.
//! fn creep<B: Base>(base: &mut B) -> Result<f64, ErrorKind> {
//!     if let Err(e) = base.set_twist(Twist::new(0.1, 0.0, 0.0)) {
//!         let _ = base.stop();
//!         return Err(e.kind());
//!     }
//!     let odometry = base.odometry().map_err(|e| e.kind())?;
//!     Ok(odometry.pose.x)
//! }
//!
//! let mut sim = SimulatedBase::new(SimConfig::ideal(), 1);
//! creep(&mut sim).unwrap();
//! sim.advance(1.0);
//! let x = creep(&mut sim).unwrap();
//! assert!((x - 0.1).abs() < 1e-9);
//! // A `&mut B` is a `Base` too, so helpers can borrow instead of taking ownership.
//! let borrowed: &mut SimulatedBase = &mut sim;
//! creep(borrowed).unwrap();
//! ```
//!
//! # For implementors
//!
//! Implement [`ErrorType`] (choose the error type), make the error implement [`Error`] (map each
//! failure to an [`ErrorKind`]; use [`ErrorKind::Other`] when nothing fits), then implement
//! [`Base`]. `stop` must be safe to call at any time and should command zero velocity even when
//! a previous command failed. [`ErrorKind`] is `#[non_exhaustive]`, so matching on it needs a
//! wildcard arm and new kinds can be added without breaking drivers.
//!
//! ```
//! use sg_robot::base::{Base, BaseStatus, Error, ErrorKind, ErrorType, Odometry};
//! use sg_robot::kinematics::{Pose2, Twist};
//!
//! /// A base that cannot move (say, a bench fixture) and rejects any non-zero command.
//! struct Bolted;
//!
//! #[derive(Debug)]
//! struct Refused;
//!
//! impl Error for Refused {
//!     fn kind(&self) -> ErrorKind {
//!         ErrorKind::InvalidCommand
//!     }
//! }
//!
//! impl ErrorType for Bolted {
//!     type Error = Refused;
//! }
//!
//! impl Base for Bolted {
//!     fn set_twist(&mut self, twist: Twist) -> Result<(), Refused> {
//!         if twist == Twist::ZERO { Ok(()) } else { Err(Refused) }
//!     }
//!     fn odometry(&mut self) -> Result<Odometry, Refused> {
//!         Ok(Odometry { pose: Pose2::default(), twist: Twist::ZERO, time: 0.0 })
//!     }
//!     fn stop(&mut self) -> Result<(), Refused> {
//!         Ok(())
//!     }
//!     fn status(&mut self) -> Result<BaseStatus, Refused> {
//!         Ok(BaseStatus::default())
//!     }
//! }
//!
//! let mut base = Bolted;
//! assert_eq!(base.set_twist(Twist::new(1.0, 0.0, 0.0)).unwrap_err().kind(), ErrorKind::InvalidCommand);
//! assert!(base.stop().is_ok());
//! ```

use crate::kinematics::{Pose2, Twist};

/// What went wrong, independent of the driver.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum ErrorKind {
    /// The link to the base failed (I/O error, port closed).
    Communication,
    /// The base did not answer in time.
    Timeout,
    /// The command cannot be executed (not finite, out of the encodable range, ...).
    InvalidCommand,
    /// The base reports a motor or driver fault.
    MotorFault,
    /// The battery is too low to move.
    LowBattery,
    /// The emergency stop is engaged.
    EmergencyStop,
    /// Anything else.
    Other,
}

impl std::fmt::Display for ErrorKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let text = match self {
            ErrorKind::Communication => "communication with the base failed",
            ErrorKind::Timeout => "the base did not answer in time",
            ErrorKind::InvalidCommand => "invalid command",
            ErrorKind::MotorFault => "motor fault",
            ErrorKind::LowBattery => "battery too low",
            ErrorKind::EmergencyStop => "emergency stop engaged",
            ErrorKind::Other => "other base error",
        };
        f.write_str(text)
    }
}

/// An error of a [`Base`] driver: any type that can say which [`ErrorKind`] it is.
pub trait Error: std::fmt::Debug {
    /// The generic kind of this error.
    fn kind(&self) -> ErrorKind;
}

impl Error for std::convert::Infallible {
    fn kind(&self) -> ErrorKind {
        match *self {}
    }
}

impl Error for ErrorKind {
    fn kind(&self) -> ErrorKind {
        *self
    }
}

/// Names the error type of a driver (shared by all its traits, as in embedded-hal).
pub trait ErrorType {
    /// The driver's error type.
    type Error: Error;
}

impl<T: ErrorType + ?Sized> ErrorType for &mut T {
    type Error = T::Error;
}

/// What a base believes about its own motion.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Odometry {
    /// Dead-reckoned pose in the odometry frame (where the base was when it started).
    pub pose: Pose2,
    /// Measured body twist.
    pub twist: Twist,
    /// Time of the measurement in seconds on the base's clock.
    pub time: f64,
}

/// Health of a base.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BaseStatus {
    /// Battery voltage in volts, when the base reports it.
    pub battery_voltage: Option<f64>,
    /// A motor or driver fault is active.
    pub motor_fault: bool,
    /// The emergency stop is engaged.
    pub emergency_stop: bool,
    /// The last commanded twist (after any saturation the driver applied).
    pub commanded: Twist,
    /// Feedback frames (or messages) rejected so far as corrupt, truncated or garbage.
    pub rejected_frames: u64,
}

/// A mobile base driven by body twists.
pub trait Base: ErrorType {
    /// Commands a body twist, held until the next command. Drivers may saturate it (keeping its
    /// direction) to respect wheel limits; [`BaseStatus::commanded`] tells what was sent.
    fn set_twist(&mut self, twist: Twist) -> Result<(), Self::Error>;

    /// The latest odometry.
    fn odometry(&mut self) -> Result<Odometry, Self::Error>;

    /// Commands zero velocity.
    fn stop(&mut self) -> Result<(), Self::Error>;

    /// The base's health.
    fn status(&mut self) -> Result<BaseStatus, Self::Error>;
}

impl<T: Base + ?Sized> Base for &mut T {
    fn set_twist(&mut self, twist: Twist) -> Result<(), Self::Error> {
        T::set_twist(self, twist)
    }

    fn odometry(&mut self) -> Result<Odometry, Self::Error> {
        T::odometry(self)
    }

    fn stop(&mut self) -> Result<(), Self::Error> {
        T::stop(self)
    }

    fn status(&mut self) -> Result<BaseStatus, Self::Error> {
        T::status(self)
    }
}
