//! Mecanum-wheel kinematics, wheel-speed saturation and planar odometry.
//!
//! # Frames and signs
//!
//! The body frame has x forward, y to the left and z up; a [`Twist`] is the body velocity
//! `(vx, vy, wz)` in m/s and rad/s. Wheels are numbered front-left, front-right, rear-left,
//! rear-right, with rollers at 45 degrees in the usual "X" arrangement seen from above, and a
//! positive wheel speed (rad/s) drives its contact point forward.
//!
//! With wheel radius `r`, half wheelbase `lx` (centre to front axle) and half track `ly`
//! (centre to the left wheels) and `k = lx + ly`, the inverse kinematics is
//!
//! ```text
//! w_fl = (vx - vy - k wz) / r        w_fr = (vx + vy + k wz) / r
//! w_rl = (vx + vy - k wz) / r        w_rr = (vx - vy + k wz) / r
//! ```
//!
//! and the forward kinematics (its exact left inverse, the least-squares solution for four
//! wheels that need not agree) is
//!
//! ```text
//! vx = r/4 ( w_fl + w_fr + w_rl + w_rr)
//! vy = r/4 (-w_fl + w_fr + w_rl - w_rr)
//! wz = r/(4k) (-w_fl + w_fr - w_rl + w_rr)
//! ```
//!
//! # Odometry
//!
//! [`Pose2::integrate`] moves a pose by a body twist held constant for `dt` seconds using the
//! exponential map of SE(2) (an exact arc, not an Euler step), and [`Pose2::twist_to`] is its
//! inverse (the logarithm), so integrating and recovering a twist round-trips to rounding.

use serde::{Deserialize, Serialize};

/// A planar body velocity: `vx` forward and `vy` left in m/s, `wz` counter-clockwise in rad/s.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Twist {
    /// Forward velocity, m/s.
    pub vx: f64,
    /// Leftward velocity, m/s.
    pub vy: f64,
    /// Yaw rate (counter-clockwise seen from above), rad/s.
    pub wz: f64,
}

impl Twist {
    /// The zero twist (standing still).
    pub const ZERO: Twist = Twist {
        vx: 0.0,
        vy: 0.0,
        wz: 0.0,
    };

    /// A twist from its three components.
    pub const fn new(vx: f64, vy: f64, wz: f64) -> Self {
        Self { vx, vy, wz }
    }

    /// This twist multiplied by `factor` (all three components).
    pub fn scaled(self, factor: f64) -> Self {
        Self::new(self.vx * factor, self.vy * factor, self.wz * factor)
    }

    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.vx.is_finite() && self.vy.is_finite() && self.wz.is_finite()
    }
}

/// Angular speeds of the four wheels in rad/s.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct WheelSpeeds {
    /// Front-left wheel, rad/s.
    pub front_left: f64,
    /// Front-right wheel, rad/s.
    pub front_right: f64,
    /// Rear-left wheel, rad/s.
    pub rear_left: f64,
    /// Rear-right wheel, rad/s.
    pub rear_right: f64,
}

impl WheelSpeeds {
    /// The speeds as an array `[front_left, front_right, rear_left, rear_right]`.
    pub fn to_array(self) -> [f64; 4] {
        [
            self.front_left,
            self.front_right,
            self.rear_left,
            self.rear_right,
        ]
    }

    /// Speeds from an array `[front_left, front_right, rear_left, rear_right]`.
    pub fn from_array(speeds: [f64; 4]) -> Self {
        Self {
            front_left: speeds[0],
            front_right: speeds[1],
            rear_left: speeds[2],
            rear_right: speeds[3],
        }
    }

    /// The largest absolute wheel speed.
    pub fn max_abs(&self) -> f64 {
        self.to_array().iter().fold(0.0_f64, |m, w| m.max(w.abs()))
    }

    /// All four speeds multiplied by `factor`.
    pub fn scaled(self, factor: f64) -> Self {
        Self::from_array(self.to_array().map(|w| w * factor))
    }

    /// Scales all four wheels by one common factor so that none exceeds `max_speed` (rad/s).
    ///
    /// Because the kinematics is linear, scaling every wheel by the same factor scales the
    /// resulting twist by that factor too: the direction of motion (and the ratio of turning to
    /// translation) is kept and only the speed drops. Speeds already within the limit are
    /// returned unchanged. A non-finite wheel speed, or a non-finite or non-positive `max_speed`,
    /// gives all zeros.
    pub fn saturated(self, max_speed: f64) -> Self {
        if !(max_speed.is_finite() && max_speed > 0.0) {
            return Self::default();
        }
        let peak = self.max_abs();
        if !self.to_array().iter().all(|w| w.is_finite()) {
            return Self::default();
        }
        if peak <= max_speed {
            self
        } else {
            self.scaled(max_speed / peak)
        }
    }
}

/// Geometry of a four-wheel Mecanum base.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MecanumGeometry {
    /// Wheel radius `r`, metres.
    pub wheel_radius: f64,
    /// Half the wheelbase `lx`: distance from the centre to the front (or rear) axle, metres.
    pub half_wheelbase: f64,
    /// Half the track `ly`: distance from the centre to the left (or right) wheels, metres.
    pub half_track: f64,
}

impl Default for MecanumGeometry {
    /// A small indoor base: r = 0.05 m, lx = 0.15 m, ly = 0.17 m.
    fn default() -> Self {
        Self {
            wheel_radius: 0.05,
            half_wheelbase: 0.15,
            half_track: 0.17,
        }
    }
}

impl MecanumGeometry {
    /// A geometry from wheel radius, half wheelbase and half track (metres).
    pub const fn new(wheel_radius: f64, half_wheelbase: f64, half_track: f64) -> Self {
        Self {
            wheel_radius,
            half_wheelbase,
            half_track,
        }
    }

    fn lever(&self) -> f64 {
        self.half_wheelbase + self.half_track
    }

    /// Inverse kinematics: the wheel speeds (rad/s) that produce `twist`.
    pub fn wheel_speeds(&self, twist: Twist) -> WheelSpeeds {
        let r = self.wheel_radius;
        let k = self.lever();
        WheelSpeeds {
            front_left: (twist.vx - twist.vy - k * twist.wz) / r,
            front_right: (twist.vx + twist.vy + k * twist.wz) / r,
            rear_left: (twist.vx + twist.vy - k * twist.wz) / r,
            rear_right: (twist.vx - twist.vy + k * twist.wz) / r,
        }
    }

    /// Forward kinematics: the body twist produced by `wheels` (least squares when the four
    /// wheels are inconsistent, exact when they come from [`Self::wheel_speeds`]).
    pub fn twist(&self, wheels: WheelSpeeds) -> Twist {
        let r = self.wheel_radius;
        let k = self.lever();
        let WheelSpeeds {
            front_left: fl,
            front_right: fr,
            rear_left: rl,
            rear_right: rr,
        } = wheels;
        Twist {
            vx: r / 4.0 * (fl + fr + rl + rr),
            vy: r / 4.0 * (-fl + fr + rl - rr),
            wz: r / (4.0 * k) * (-fl + fr - rl + rr),
        }
    }

    /// The twist that `twist` becomes when its wheel speeds are limited to `max_wheel_speed`
    /// (rad/s) by [`WheelSpeeds::saturated`]: a non-negative multiple of `twist`.
    pub fn saturate_twist(&self, twist: Twist, max_wheel_speed: f64) -> Twist {
        self.twist(self.wheel_speeds(twist).saturated(max_wheel_speed))
    }
}

/// A planar pose: position `(x, y)` in metres and heading `theta` in radians.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose2 {
    /// x, metres.
    pub x: f64,
    /// y, metres.
    pub y: f64,
    /// Heading, radians, counter-clockwise from the x axis, kept in (-pi, pi].
    pub theta: f64,
}

/// Wraps an angle to (-pi, pi].
pub fn wrap_angle(angle: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut a = angle % two_pi;
    if a > std::f64::consts::PI {
        a -= two_pi;
    } else if a <= -std::f64::consts::PI {
        a += two_pi;
    }
    a
}

impl Pose2 {
    /// A pose from position and heading (the heading is wrapped to (-pi, pi]).
    pub fn new(x: f64, y: f64, theta: f64) -> Self {
        Self {
            x,
            y,
            theta: wrap_angle(theta),
        }
    }

    /// The pose reached by holding the body twist `twist` for `dt` seconds from this pose
    /// (exponential map of SE(2): straight line when `wz = 0`, circular arc otherwise).
    pub fn integrate(&self, twist: Twist, dt: f64) -> Pose2 {
        let (dx, dy, dtheta) = se2_exp(twist.vx * dt, twist.vy * dt, twist.wz * dt);
        let (s, c) = self.theta.sin_cos();
        Pose2 {
            x: self.x + c * dx - s * dy,
            y: self.y + s * dx + c * dy,
            theta: wrap_angle(self.theta + dtheta),
        }
    }

    /// The constant body twist that moves this pose to `target` in `dt` seconds: the inverse of
    /// [`Self::integrate`] (logarithm of SE(2)), unique for rotations within (-pi, pi].
    pub fn twist_to(&self, target: &Pose2, dt: f64) -> Twist {
        let (s, c) = self.theta.sin_cos();
        let wx = target.x - self.x;
        let wy = target.y - self.y;
        let dx = c * wx + s * wy;
        let dy = -s * wx + c * wy;
        let dtheta = wrap_angle(target.theta - self.theta);
        let (ux, uy) = se2_log_translation(dx, dy, dtheta);
        Twist::new(ux / dt, uy / dt, dtheta / dt)
    }

    /// Euclidean distance between the positions of two poses.
    pub fn distance(&self, other: &Pose2) -> f64 {
        (self.x - other.x).hypot(self.y - other.y)
    }

    /// Transforms a point given in this pose's body frame to the world frame.
    pub fn transform_point(&self, bx: f64, by: f64) -> (f64, f64) {
        let (s, c) = self.theta.sin_cos();
        (self.x + c * bx - s * by, self.y + s * bx + c * by)
    }

    /// The pose as a parry/nalgebra isometry.
    pub fn to_isometry(&self) -> nalgebra::Isometry2<f64> {
        nalgebra::Isometry2::new(nalgebra::Vector2::new(self.x, self.y), self.theta)
    }
}

/// `(sin t / t, (1 - cos t) / t)` with series expansions near zero.
fn se2_v_coefficients(t: f64) -> (f64, f64) {
    if t.abs() < 1e-6 {
        let t2 = t * t;
        (1.0 - t2 / 6.0, t / 2.0 - t * t2 / 24.0)
    } else {
        (t.sin() / t, (1.0 - t.cos()) / t)
    }
}

/// Exponential of the se(2) element `(ux, uy, t)`: the relative motion `(dx, dy, dtheta)`.
fn se2_exp(ux: f64, uy: f64, t: f64) -> (f64, f64, f64) {
    let (a, b) = se2_v_coefficients(t);
    (a * ux - b * uy, b * ux + a * uy, t)
}

/// Inverse of the translation part of [`se2_exp`] for a known rotation `t`.
fn se2_log_translation(dx: f64, dy: f64, t: f64) -> (f64, f64) {
    let (a, b) = se2_v_coefficients(t);
    // V = [[a, -b], [b, a]], V^-1 = [[a, b], [-b, a]] / (a^2 + b^2)
    let det = a * a + b * b;
    ((a * dx + b * dy) / det, (-b * dx + a * dy) / det)
}

/// Dead-reckoning odometry: integrates wheel-speed or twist measurements into a pose.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OdometryIntegrator {
    pose: Pose2,
    distance: f64,
}

impl OdometryIntegrator {
    /// Starts at `pose`.
    pub fn new(pose: Pose2) -> Self {
        Self {
            pose,
            distance: 0.0,
        }
    }

    /// Integrates a body twist held for `dt` seconds and returns the new pose.
    pub fn integrate_twist(&mut self, twist: Twist, dt: f64) -> Pose2 {
        if twist.is_finite() && dt.is_finite() && dt > 0.0 {
            self.pose = self.pose.integrate(twist, dt);
            self.distance += twist.vx.hypot(twist.vy) * dt;
        }
        self.pose
    }

    /// Integrates measured wheel speeds held for `dt` seconds and returns the new pose.
    pub fn integrate_wheels(
        &mut self,
        geometry: &MecanumGeometry,
        wheels: WheelSpeeds,
        dt: f64,
    ) -> Pose2 {
        self.integrate_twist(geometry.twist(wheels), dt)
    }

    /// The current pose.
    pub fn pose(&self) -> Pose2 {
        self.pose
    }

    /// Total path length travelled (integral of the translational speed), metres.
    pub fn distance_travelled(&self) -> f64 {
        self.distance
    }

    /// Resets the pose (the travelled distance is kept).
    pub fn reset(&mut self, pose: Pose2) {
        self.pose = pose;
    }
}
