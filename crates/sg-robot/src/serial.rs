//! A [`Base`] that drives the STM32 motor board over a serial port (the `serialport` crate),
//! speaking the frame protocol of [`crate::protocol`].
//!
//! Commands are saturated with the Mecanum kinematics (so the direction is kept), rounded to
//! mm/s and mrad/s and sent as one `0x01` frame. Feedback is read without blocking whenever
//! [`Base::odometry`] or [`Base::status`] is called (or [`SerialBase::poll`]): each `0x81` frame
//! carries the mean body velocity over the interval since the board's previous report, and the
//! host integrates it over the board's clock (`dt` = difference of the wrapping millisecond
//! stamps) with the exact SE(2) exponential. The first report only sets the clock. Corrupt,
//! truncated and stray bytes are rejected and counted by the [`FrameDecoder`].
//!
//! ```no_run
//! use sg_robot::base::Base;
//! use sg_robot::kinematics::Twist;
//! use sg_robot::serial::{SerialBase, SerialConfig};
//!
//! let mut base = SerialBase::open("/dev/ttyUSB0", 115_200, SerialConfig::default())?;
//! base.set_twist(Twist::new(0.2, 0.0, 0.0))?;
//! std::thread::sleep(std::time::Duration::from_millis(500));
//! println!("{:?}", base.odometry()?);
//! base.stop()?;
//! # Ok::<(), sg_robot::serial::SerialError>(())
//! ```

use std::io::ErrorKind as IoErrorKind;
use std::time::{Duration, Instant};

use serialport::SerialPort;

use crate::base::{Base, BaseStatus, Error, ErrorKind, ErrorType, Odometry};
use crate::kinematics::{MecanumGeometry, OdometryIntegrator, Pose2, Twist};
use crate::protocol::{
    encode, BatteryFeedback, DecoderStats, FrameDecoder, Message, OutOfRange, VelocityCommand,
    FLAG_EMERGENCY_STOP, FLAG_MOTOR_FAULT,
};

/// The platform's native serial port type.
#[cfg(unix)]
pub type NativePort = serialport::TTYPort;
/// The platform's native serial port type.
#[cfg(windows)]
pub type NativePort = serialport::COMPort;

/// Parameters of a [`SerialBase`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SerialConfig {
    /// Wheel geometry (used to saturate commands).
    pub geometry: MecanumGeometry,
    /// Largest wheel speed, rad/s.
    pub max_wheel_speed: f64,
    /// Where odometry starts.
    pub start: Pose2,
}

impl Default for SerialConfig {
    fn default() -> Self {
        Self {
            geometry: MecanumGeometry::default(),
            max_wheel_speed: 20.0,
            start: Pose2::default(),
        }
    }
}

/// Error of the serial base.
#[derive(Debug, thiserror::Error)]
pub enum SerialError {
    /// Reading or writing the port failed.
    #[error("serial I/O failed: {0}")]
    Io(#[from] std::io::Error),
    /// Opening or configuring the port failed.
    #[error("serial port: {0}")]
    Port(#[from] serialport::Error),
    /// The command does not fit the protocol.
    #[error(transparent)]
    OutOfRange(#[from] OutOfRange),
    /// The twist has a NaN or infinite component.
    #[error("commanded twist is not finite")]
    NonFiniteTwist,
    /// The board reports a motor fault; motion commands are refused until it clears.
    #[error("the motor board reports a motor fault")]
    MotorFault,
    /// The board reports the emergency stop; motion commands are refused until it clears.
    #[error("the motor board reports the emergency stop")]
    EmergencyStop,
    /// No odometry frame arrived in time.
    #[error("no odometry feedback within {0:?}")]
    NoFeedback(Duration),
}

impl Error for SerialError {
    fn kind(&self) -> ErrorKind {
        match self {
            SerialError::Io(e) if e.kind() == IoErrorKind::TimedOut => ErrorKind::Timeout,
            SerialError::Io(_) | SerialError::Port(_) => ErrorKind::Communication,
            SerialError::OutOfRange(_) | SerialError::NonFiniteTwist => ErrorKind::InvalidCommand,
            SerialError::MotorFault => ErrorKind::MotorFault,
            SerialError::EmergencyStop => ErrorKind::EmergencyStop,
            SerialError::NoFeedback(_) => ErrorKind::Timeout,
        }
    }
}

/// A Mecanum base behind the STM32 motor board's serial protocol.
pub struct SerialBase<P> {
    port: P,
    config: SerialConfig,
    decoder: FrameDecoder,
    odometry: OdometryIntegrator,
    measured: Twist,
    board_clock_ms: Option<u32>,
    board_time: f64,
    odometry_frames: u64,
    battery: Option<BatteryFeedback>,
    commanded: Twist,
}

impl<P> std::fmt::Debug for SerialBase<P> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SerialBase")
            .field("config", &self.config)
            .field("decoder", &self.decoder.stats())
            .field("pose", &self.odometry.pose())
            .field("battery", &self.battery)
            .finish_non_exhaustive()
    }
}

impl SerialBase<NativePort> {
    /// Opens `path` at `baud` (8N1, no flow control) with a short read timeout.
    pub fn open(path: &str, baud: u32, config: SerialConfig) -> Result<Self, SerialError> {
        let port = serialport::new(path, baud)
            .timeout(Duration::from_millis(10))
            .open_native()?;
        Ok(Self::new(port, config))
    }
}

impl<P: SerialPort> SerialBase<P> {
    /// Wraps an open port.
    pub fn new(port: P, config: SerialConfig) -> Self {
        Self {
            port,
            config,
            decoder: FrameDecoder::new(),
            odometry: OdometryIntegrator::new(config.start),
            measured: Twist::ZERO,
            board_clock_ms: None,
            board_time: 0.0,
            odometry_frames: 0,
            battery: None,
            commanded: Twist::ZERO,
        }
    }

    /// The decoder's counters (frames decoded, rejected by cause, garbage bytes).
    pub fn decoder_stats(&self) -> DecoderStats {
        self.decoder.stats()
    }

    /// Odometry frames received so far.
    pub fn odometry_frames(&self) -> u64 {
        self.odometry_frames
    }

    /// The latest battery report, if any arrived.
    pub fn battery(&self) -> Option<BatteryFeedback> {
        self.battery
    }

    /// The underlying port.
    pub fn port_mut(&mut self) -> &mut P {
        &mut self.port
    }

    /// Reads every byte already waiting on the port (never blocks) and processes the frames.
    /// Returns the number of messages decoded.
    pub fn poll(&mut self) -> Result<usize, SerialError> {
        let mut decoded = 0;
        let mut chunk = [0u8; 256];
        loop {
            let waiting = self.port.bytes_to_read()? as usize;
            if waiting == 0 {
                break;
            }
            let want = waiting.min(chunk.len());
            let got = match self.port.read(&mut chunk[..want]) {
                Ok(n) => n,
                Err(e) if e.kind() == IoErrorKind::Interrupted => continue,
                Err(e)
                    if e.kind() == IoErrorKind::TimedOut || e.kind() == IoErrorKind::WouldBlock =>
                {
                    break
                }
                Err(e) => return Err(e.into()),
            };
            if got == 0 {
                break;
            }
            for message in self.decoder.push(&chunk[..got]) {
                self.handle(message);
                decoded += 1;
            }
        }
        Ok(decoded)
    }

    /// Polls until at least `frames` odometry frames have arrived in total, or `timeout` passes.
    pub fn wait_for_odometry(&mut self, frames: u64, timeout: Duration) -> Result<(), SerialError> {
        let deadline = Instant::now() + timeout;
        while self.odometry_frames < frames {
            if Instant::now() >= deadline {
                return Err(SerialError::NoFeedback(timeout));
            }
            if self.poll()? == 0 {
                std::thread::sleep(Duration::from_millis(1));
            }
        }
        Ok(())
    }

    fn handle(&mut self, message: Message) {
        match message {
            Message::Odometry(feedback) => {
                let twist = feedback.velocity.to_twist();
                if let Some(previous) = self.board_clock_ms {
                    let dt = f64::from(feedback.time_ms.wrapping_sub(previous)) / 1000.0;
                    self.odometry.integrate_twist(twist, dt);
                    self.board_time += dt;
                }
                self.board_clock_ms = Some(feedback.time_ms);
                self.measured = twist;
                self.odometry_frames += 1;
            }
            Message::Battery(battery) => self.battery = Some(battery),
            // Commands are host-to-board; a board echoing them is ignored.
            Message::Velocity(_) | Message::Stop => {}
        }
    }

    fn send(&mut self, message: &Message) -> Result<(), SerialError> {
        self.port.write_all(&encode(message))?;
        self.port.flush()?;
        Ok(())
    }
}

impl<P: SerialPort> ErrorType for SerialBase<P> {
    type Error = SerialError;
}

impl<P: SerialPort> Base for SerialBase<P> {
    fn set_twist(&mut self, twist: Twist) -> Result<(), SerialError> {
        if !twist.is_finite() {
            return Err(SerialError::NonFiniteTwist);
        }
        self.poll()?;
        if let Some(battery) = self.battery {
            if battery.flags & FLAG_EMERGENCY_STOP != 0 {
                return Err(SerialError::EmergencyStop);
            }
            if battery.flags & FLAG_MOTOR_FAULT != 0 {
                return Err(SerialError::MotorFault);
            }
        }
        let limited = self
            .config
            .geometry
            .saturate_twist(twist, self.config.max_wheel_speed);
        let command = VelocityCommand::from_twist(limited)?;
        self.send(&Message::Velocity(command))?;
        self.commanded = command.to_twist();
        Ok(())
    }

    fn odometry(&mut self) -> Result<Odometry, SerialError> {
        self.poll()?;
        Ok(Odometry {
            pose: self.odometry.pose(),
            twist: self.measured,
            time: self.board_time,
        })
    }

    fn stop(&mut self) -> Result<(), SerialError> {
        self.send(&Message::Stop)?;
        self.commanded = Twist::ZERO;
        Ok(())
    }

    fn status(&mut self) -> Result<BaseStatus, SerialError> {
        self.poll()?;
        let flags = self.battery.map_or(0, |b| b.flags);
        Ok(BaseStatus {
            battery_voltage: self.battery.map(|b| f64::from(b.millivolts) / 1000.0),
            motor_fault: flags & FLAG_MOTOR_FAULT != 0,
            emergency_stop: flags & FLAG_EMERGENCY_STOP != 0,
            commanded: self.commanded,
            rejected_frames: self.decoder.stats().rejected_frames(),
        })
    }
}
