//! A robot base on the other side of ROS, as an [`sg_robot::Base`]: commands go out as
//! `geometry_msgs/Twist` (sg-robot's planar body twist: `linear.x` forward, `linear.y` left,
//! `angular.z` yaw rate, REP 103), odometry comes in as `nav_msgs/Odometry` (pose in the
//! odometry frame, yaw from the quaternion; twist in the base frame). So sg-robot's planner
//! and path follower ([`sg_robot::nav::follow_path`]) drive any ROS base (a Mecanum base's
//! driver node, a simulator) exactly as they drive the simulated one.
//!
//! The middleware is behind [`TwistTransport`] (a ROS 1 publisher, a ROS 2 writer, a test
//! recorder) and a channel of raw odometry messages, so this module has no middleware
//! dependency. Bad input is counted, never a panic: an odometry message that does not decode
//! or carries non-finite numbers is skipped and counted ([`BaseStatus::rejected_frames`]); no
//! odometry within [`RosBaseConfig::first_odometry_timeout`], or none newer than
//! [`RosBaseConfig::max_odometry_age`], is an [`ErrorKind::Timeout`]; a non-finite command is
//! an [`ErrorKind::InvalidCommand`] and is not sent.

use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

use sg_robot::base::{Base, BaseStatus, ErrorKind, ErrorType, Odometry};
use sg_robot::{Pose2, Twist};

use crate::msg::{self, Decode};
use crate::node::Encoding;

/// Where a [`RosBase`]'s commands go.
pub trait TwistTransport {
    /// Sends one command.
    fn send_twist(&mut self, twist: &msg::Twist) -> crate::Result<()>;
}

impl<F: FnMut(&msg::Twist) -> crate::Result<()>> TwistTransport for F {
    fn send_twist(&mut self, twist: &msg::Twist) -> crate::Result<()> {
        self(twist)
    }
}

/// One raw `nav_msgs/Odometry` as received.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawOdometry {
    /// How it is serialised.
    pub encoding: Encoding,
    /// The bytes.
    pub bytes: Vec<u8>,
}

/// Timeouts of a [`RosBase`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RosBaseConfig {
    /// How long [`Base::odometry`] waits for the first odometry message.
    pub first_odometry_timeout: Duration,
    /// Odometry older than this (by arrival) is an error: the base's driver stopped.
    pub max_odometry_age: Duration,
}

impl Default for RosBaseConfig {
    fn default() -> Self {
        Self {
            first_odometry_timeout: Duration::from_secs(5),
            max_odometry_age: Duration::from_secs(1),
        }
    }
}

/// An error of a [`RosBase`]: its [`ErrorKind`] and what happened.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("ROS base: {kind}: {message}")]
pub struct RosBaseError {
    /// The generic kind.
    pub kind: ErrorKind,
    /// What happened.
    pub message: String,
}

impl sg_robot::base::Error for RosBaseError {
    fn kind(&self) -> ErrorKind {
        self.kind
    }
}

/// A base driven over ROS (see the [module docs](self)).
pub struct RosBase<T> {
    transport: T,
    odometry: Receiver<RawOdometry>,
    config: RosBaseConfig,
    latest: Option<(Odometry, Instant)>,
    commanded: Twist,
    rejected: u64,
    sent: u64,
}

impl<T: TwistTransport> RosBase<T> {
    /// A base sending commands through `transport` and reading odometry from `odometry`.
    pub fn new(transport: T, odometry: Receiver<RawOdometry>, config: RosBaseConfig) -> Self {
        Self {
            transport,
            odometry,
            config,
            latest: None,
            commanded: Twist::default(),
            rejected: 0,
            sent: 0,
        }
    }

    /// Commands sent so far.
    pub fn commands_sent(&self) -> u64 {
        self.sent
    }

    /// The transport (a ROS 1 link, say, to ask for its subscribers).
    pub fn transport(&self) -> &T {
        &self.transport
    }

    /// Takes every odometry message that has arrived; the newest valid one is kept.
    fn drain(&mut self) {
        while let Ok(raw) = self.odometry.try_recv() {
            self.accept(raw);
        }
    }

    fn accept(&mut self, raw: RawOdometry) {
        match odometry_from_raw(&raw) {
            Ok(odometry) => self.latest = Some((odometry, Instant::now())),
            Err(e) => {
                self.rejected += 1;
                if self.rejected.is_power_of_two() {
                    tracing::warn!("odometry message skipped ({} so far): {e}", self.rejected);
                }
            }
        }
    }
}

/// sg-robot's odometry from a raw `nav_msgs/Odometry`.
pub fn odometry_from_raw(raw: &RawOdometry) -> crate::Result<Odometry> {
    let m = match raw.encoding {
        Encoding::Ros1 => msg::Odometry::from_ros1(&raw.bytes)?,
        Encoding::Cdr => msg::Odometry::from_cdr(&raw.bytes)?,
    };
    odometry_from_msg(&m)
}

/// sg-robot's odometry from `nav_msgs/Odometry`: `(x, y)` and the yaw of the orientation
/// (the rotation about z of the quaternion, normalised first), the twist's `linear.x`,
/// `linear.y` and `angular.z`, the header stamp as time.
pub fn odometry_from_msg(m: &msg::Odometry) -> crate::Result<Odometry> {
    let (p, q) = (m.pose.position, m.pose.orientation);
    let t = m.twist;
    let values = [
        p.x,
        p.y,
        q.x,
        q.y,
        q.z,
        q.w,
        t.linear.x,
        t.linear.y,
        t.angular.z,
    ];
    let norm = (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w).sqrt();
    if values.iter().any(|v| !v.is_finite()) || norm < 1e-9 {
        return Err(crate::error::RosError::Unsupported(
            "nav_msgs/Odometry with non-finite numbers or a zero quaternion".into(),
        ));
    }
    let (x, y, z, w) = (q.x / norm, q.y / norm, q.z / norm, q.w / norm);
    let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
    Ok(Odometry {
        pose: Pose2::new(p.x, p.y, yaw),
        twist: Twist::new(t.linear.x, t.linear.y, t.angular.z),
        time: m.header.stamp.as_secs_f64(),
    })
}

impl<T> ErrorType for RosBase<T> {
    type Error = RosBaseError;
}

fn error(kind: ErrorKind, message: impl Into<String>) -> RosBaseError {
    RosBaseError {
        kind,
        message: message.into(),
    }
}

impl<T: TwistTransport> Base for RosBase<T> {
    fn set_twist(&mut self, twist: Twist) -> Result<(), RosBaseError> {
        if ![twist.vx, twist.vy, twist.wz].iter().all(|v| v.is_finite()) {
            return Err(error(
                ErrorKind::InvalidCommand,
                format!("non-finite twist {twist:?}"),
            ));
        }
        self.transport
            .send_twist(&crate::convert::twist(&twist))
            .map_err(|e| error(ErrorKind::Communication, e.to_string()))?;
        self.commanded = twist;
        self.sent += 1;
        Ok(())
    }

    fn odometry(&mut self) -> Result<Odometry, RosBaseError> {
        self.drain();
        if self.latest.is_none() {
            let deadline = Instant::now() + self.config.first_odometry_timeout;
            while self.latest.is_none() {
                let left = deadline.saturating_duration_since(Instant::now());
                match self.odometry.recv_timeout(left) {
                    Ok(raw) => self.accept(raw),
                    Err(RecvTimeoutError::Timeout) => {
                        return Err(error(
                            ErrorKind::Timeout,
                            format!(
                                "no odometry within {:.1} s ({} messages rejected)",
                                self.config.first_odometry_timeout.as_secs_f64(),
                                self.rejected
                            ),
                        ))
                    }
                    Err(RecvTimeoutError::Disconnected) => {
                        return Err(error(ErrorKind::Communication, "odometry input closed"))
                    }
                }
            }
            self.drain();
        }
        let (odometry, arrived) = self.latest.ok_or_else(|| error(ErrorKind::Timeout, ""))?;
        if arrived.elapsed() > self.config.max_odometry_age {
            return Err(error(
                ErrorKind::Timeout,
                format!(
                    "the last odometry came {:.2} s ago",
                    arrived.elapsed().as_secs_f64()
                ),
            ));
        }
        Ok(odometry)
    }

    fn stop(&mut self) -> Result<(), RosBaseError> {
        self.set_twist(Twist::default())
    }

    fn status(&mut self) -> Result<BaseStatus, RosBaseError> {
        self.drain();
        Ok(BaseStatus {
            commanded: self.commanded,
            rejected_frames: self.rejected,
            ..BaseStatus::default()
        })
    }
}

#[cfg(test)]
mod tests {
    use std::sync::mpsc::channel;

    use super::*;
    use crate::msg::{Header, Message, Quaternion, Time, Vector3};

    fn odometry_message(x: f64, y: f64, yaw: f64, t: f64) -> msg::Odometry {
        msg::Odometry {
            header: Header::new(Time::from_secs_f64(t), "odom"),
            child_frame_id: "base_link".into(),
            pose: msg::Pose {
                position: Vector3::new(x, y, 0.0),
                orientation: Quaternion {
                    x: 0.0,
                    y: 0.0,
                    z: (yaw / 2.0).sin(),
                    w: (yaw / 2.0).cos(),
                },
            },
            twist: msg::Twist {
                linear: Vector3::new(0.3, -0.1, 0.0),
                angular: Vector3::new(0.0, 0.0, 0.2),
            },
            ..msg::Odometry::default()
        }
    }

    #[test]
    fn commands_go_out_as_twists_and_odometry_comes_in() {
        let (odom_sender, odom) = channel();
        let mut sent = Vec::new();
        {
            let mut base = RosBase::new(
                |t: &msg::Twist| {
                    sent.push(*t);
                    Ok(())
                },
                odom,
                RosBaseConfig::default(),
            );
            base.set_twist(Twist::new(0.2, -0.1, 0.5)).expect("sent");
            // Malformed, non-finite, then good ones in both encodings: the newest good one
            // counts.
            odom_sender
                .send(RawOdometry {
                    encoding: Encoding::Ros1,
                    bytes: vec![1, 2, 3],
                })
                .unwrap();
            let nan = odometry_message(f64::NAN, 0.0, 0.0, 1.0);
            odom_sender
                .send(RawOdometry {
                    encoding: Encoding::Ros1,
                    bytes: nan.to_ros1(),
                })
                .unwrap();
            odom_sender
                .send(RawOdometry {
                    encoding: Encoding::Ros1,
                    bytes: odometry_message(1.0, 2.0, 0.3, 2.0).to_ros1(),
                })
                .unwrap();
            odom_sender
                .send(RawOdometry {
                    encoding: Encoding::Cdr,
                    bytes: odometry_message(1.5, -0.5, -2.5, 3.0).to_cdr(),
                })
                .unwrap();
            let o = base.odometry().expect("odometry");
            assert_eq!((o.pose.x, o.pose.y), (1.5, -0.5));
            assert!((o.pose.theta + 2.5).abs() < 1e-12, "{}", o.pose.theta);
            assert_eq!(o.twist, Twist::new(0.3, -0.1, 0.2));
            assert!((o.time - 3.0).abs() < 1e-9);
            let status = base.status().expect("status");
            assert_eq!(status.rejected_frames, 2);
            assert_eq!(status.commanded, Twist::new(0.2, -0.1, 0.5));
            // A non-finite command is refused and not sent.
            let e = base.set_twist(Twist::new(f64::NAN, 0.0, 0.0)).unwrap_err();
            assert_eq!(e.kind, ErrorKind::InvalidCommand);
            base.stop().expect("stop");
            assert_eq!(base.commands_sent(), 2);
        }
        assert_eq!(sent.len(), 2);
        assert_eq!(sent[0].linear, Vector3::new(0.2, -0.1, 0.0));
        assert_eq!(sent[0].angular, Vector3::new(0.0, 0.0, 0.5));
        assert_eq!(sent[1], msg::Twist::default());
    }

    #[test]
    fn missing_or_stale_odometry_is_a_timeout() {
        let (odom_sender, odom) = channel();
        let config = RosBaseConfig {
            first_odometry_timeout: Duration::from_millis(50),
            max_odometry_age: Duration::from_millis(50),
        };
        let mut base = RosBase::new(|_: &msg::Twist| Ok(()), odom, config);
        assert_eq!(base.odometry().unwrap_err().kind, ErrorKind::Timeout);
        odom_sender
            .send(RawOdometry {
                encoding: Encoding::Ros1,
                bytes: odometry_message(0.0, 0.0, 0.0, 1.0).to_ros1(),
            })
            .unwrap();
        assert!(base.odometry().is_ok());
        std::thread::sleep(Duration::from_millis(80));
        assert_eq!(base.odometry().unwrap_err().kind, ErrorKind::Timeout);
        drop(odom_sender);
        let mut closed = RosBase::new(
            |_: &msg::Twist| Ok(()),
            channel().1,
            RosBaseConfig::default(),
        );
        assert_eq!(
            closed.odometry().unwrap_err().kind,
            ErrorKind::Communication
        );
    }

    #[test]
    fn a_failing_transport_is_a_communication_error() {
        let mut base = RosBase::new(
            |_: &msg::Twist| Err(crate::error::RosError::Config("no master".into())),
            channel().1,
            RosBaseConfig::default(),
        );
        let e = base.set_twist(Twist::new(0.1, 0.0, 0.0)).unwrap_err();
        assert_eq!(e.kind, ErrorKind::Communication);
        assert_eq!(base.status().expect("status").commanded, Twist::default());
    }
}
