//! Pinhole cameras with Brown-Conrady distortion.
//!
//! Pixel coordinates `(u, v)` have their origin at the centre of the top-left pixel, `u` to the
//! right and `v` down; camera coordinates are x right, y down, z forward (metres).
//!
//! Distortion follows OpenCV's five-parameter Brown-Conrady model (`k1 k2 p1 p2 k3`): for a
//! normalised point `(x, y)` with `r² = x² + y²`,
//!
//! ```text
//! x_d = x (1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2 x²)
//! y_d = y (1 + k1 r² + k2 r⁴ + k3 r⁶) + p1 (r² + 2 y²) + 2 p2 x y
//! u = fx x_d + cx,   v = fy y_d + cy
//! ```

use nalgebra::{Matrix3, Point2, Point3};
use serde::{Deserialize, Serialize};

use crate::error::{GeometryError, Result};

/// Brown-Conrady radial (k1, k2, k3) and tangential (p1, p2) distortion, OpenCV order.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct BrownConrady {
    /// First radial coefficient.
    pub k1: f64,
    /// Second radial coefficient.
    pub k2: f64,
    /// First tangential coefficient.
    pub p1: f64,
    /// Second tangential coefficient.
    pub p2: f64,
    /// Third radial coefficient.
    pub k3: f64,
}

impl BrownConrady {
    /// No distortion.
    pub const NONE: Self = Self {
        k1: 0.0,
        k2: 0.0,
        p1: 0.0,
        p2: 0.0,
        k3: 0.0,
    };

    /// True when every coefficient is zero.
    pub fn is_identity(&self) -> bool {
        *self == Self::NONE
    }

    /// Applies the distortion to a normalised image point.
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        let xd = x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y;
        (xd, yd)
    }

    /// Inverts [`distort`](Self::distort) by fixed-point iteration (the scheme of OpenCV's
    /// `undistortPoints`), stopping when the update is below 1e-12 or after 50 iterations.
    pub fn undistort(&self, xd: f64, yd: f64) -> (f64, f64) {
        if self.is_identity() {
            return (xd, yd);
        }
        let (mut x, mut y) = (xd, yd);
        for _ in 0..50 {
            let r2 = x * x + y * y;
            let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
            if !(radial.is_finite() && radial.abs() > 1e-12) {
                break;
            }
            let dx = 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x);
            let dy = self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y;
            let nx = (xd - dx) / radial;
            let ny = (yd - dy) / radial;
            let step = (nx - x).abs() + (ny - y).abs();
            x = nx;
            y = ny;
            if step < 1e-12 {
                break;
            }
        }
        (x, y)
    }
}

/// A pinhole camera with optional Brown-Conrady distortion and an image size.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PinholeCamera {
    /// Focal length in x (pixels).
    pub fx: f64,
    /// Focal length in y (pixels).
    pub fy: f64,
    /// Principal point x (pixels).
    pub cx: f64,
    /// Principal point y (pixels).
    pub cy: f64,
    /// Lens distortion.
    pub distortion: BrownConrady,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
}

impl PinholeCamera {
    /// A camera without distortion. Fails when a focal length is not finite and positive, the
    /// principal point is not finite, or the image is empty.
    pub fn new(fx: f64, fy: f64, cx: f64, cy: f64, width: u32, height: u32) -> Result<Self> {
        Self::with_distortion(fx, fy, cx, cy, BrownConrady::NONE, width, height)
    }

    /// A camera with distortion; validates like [`new`](Self::new).
    pub fn with_distortion(
        fx: f64,
        fy: f64,
        cx: f64,
        cy: f64,
        distortion: BrownConrady,
        width: u32,
        height: u32,
    ) -> Result<Self> {
        let camera = Self {
            fx,
            fy,
            cx,
            cy,
            distortion,
            width,
            height,
        };
        camera.validate()?;
        Ok(camera)
    }

    /// Checks the invariants [`new`](Self::new) enforces (useful after deserialising).
    pub fn validate(&self) -> Result<()> {
        for (name, value) in [("fx", self.fx), ("fy", self.fy)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(GeometryError::InvalidParameter {
                    name: if name == "fx" { "fx" } else { "fy" },
                    reason: format!("focal length must be finite and positive, got {value}"),
                });
            }
        }
        if !(self.cx.is_finite() && self.cy.is_finite()) {
            return Err(GeometryError::InvalidParameter {
                name: "cx/cy",
                reason: format!(
                    "principal point must be finite, got ({}, {})",
                    self.cx, self.cy
                ),
            });
        }
        let d = self.distortion;
        if ![d.k1, d.k2, d.p1, d.p2, d.k3].iter().all(|c| c.is_finite()) {
            return Err(GeometryError::InvalidParameter {
                name: "distortion",
                reason: "coefficients must be finite".into(),
            });
        }
        if self.width == 0 || self.height == 0 {
            return Err(GeometryError::InvalidParameter {
                name: "width/height",
                reason: format!(
                    "image size must be positive, got {}x{}",
                    self.width, self.height
                ),
            });
        }
        Ok(())
    }

    /// TUM RGB-D freiburg1 Kinect (ORB-SLAM2's `TUM1.yaml`), 640x480, with distortion.
    pub fn tum_freiburg1() -> Self {
        Self {
            fx: 517.306408,
            fy: 516.469215,
            cx: 318.643040,
            cy: 255.313989,
            distortion: BrownConrady {
                k1: 0.262383,
                k2: -0.953104,
                p1: -0.005358,
                p2: 0.002628,
                k3: 1.163314,
            },
            width: 640,
            height: 480,
        }
    }

    /// TUM RGB-D freiburg2 Kinect (ORB-SLAM2's `TUM2.yaml` intrinsics), 640x480. Depth factor
    /// for these sequences is 5208.
    pub fn tum_freiburg2() -> Self {
        Self {
            fx: 520.908620,
            fy: 521.007327,
            cx: 325.141442,
            cy: 249.701764,
            distortion: BrownConrady {
                k1: 0.231222,
                k2: -0.784899,
                p1: -0.003257,
                p2: -0.000105,
                k3: 0.917205,
            },
            width: 640,
            height: 480,
        }
    }

    /// TUM RGB-D freiburg3 (Asus Xtion, factory-rectified images), 640x480, no distortion.
    /// The Bonn RGB-D Dynamic dataset uses the same model and values.
    pub fn tum_freiburg3() -> Self {
        Self {
            fx: 535.4,
            fy: 539.2,
            cx: 320.1,
            cy: 247.6,
            distortion: BrownConrady::NONE,
            width: 640,
            height: 480,
        }
    }

    /// The intrinsic matrix `K`.
    pub fn intrinsic_matrix(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    /// True when this camera has non-zero distortion.
    pub fn is_distorted(&self) -> bool {
        !self.distortion.is_identity()
    }

    /// Projects a point in the camera frame to (distorted) pixel coordinates, as the real image
    /// shows it. `None` when the point is not in front of the camera (z <= 0) or not finite.
    pub fn project(&self, point_camera: &Point3<f64>) -> Option<Point2<f64>> {
        if !(point_camera.z > 0.0 && point_camera.coords.iter().all(|c| c.is_finite())) {
            return None;
        }
        let x = point_camera.x / point_camera.z;
        let y = point_camera.y / point_camera.z;
        let (xd, yd) = self.distortion.distort(x, y);
        Some(Point2::new(self.fx * xd + self.cx, self.fy * yd + self.cy))
    }

    /// Projects a point in the camera frame with the ideal pinhole model (no distortion): the
    /// coordinates that [`undistort_pixel`](Self::undistort_pixel) produces.
    pub fn project_undistorted(&self, point_camera: &Point3<f64>) -> Option<Point2<f64>> {
        if !(point_camera.z > 0.0 && point_camera.coords.iter().all(|c| c.is_finite())) {
            return None;
        }
        Some(Point2::new(
            self.fx * point_camera.x / point_camera.z + self.cx,
            self.fy * point_camera.y / point_camera.z + self.cy,
        ))
    }

    /// Back-projects an undistorted pixel with a depth (metres, along z) to the camera frame.
    pub fn back_project_undistorted(&self, pixel: &Point2<f64>, depth: f64) -> Point3<f64> {
        Point3::new(
            (pixel.x - self.cx) / self.fx * depth,
            (pixel.y - self.cy) / self.fy * depth,
            depth,
        )
    }

    /// Back-projects a raw (distorted) pixel with a depth to the camera frame: undistorts it
    /// first, then applies [`back_project_undistorted`](Self::back_project_undistorted).
    pub fn back_project(&self, pixel: &Point2<f64>, depth: f64) -> Point3<f64> {
        self.back_project_undistorted(&self.undistort_pixel(pixel), depth)
    }

    /// Removes lens distortion from a raw pixel: returns the pixel an ideal pinhole camera with
    /// the same `K` would see (OpenCV's `undistortPoints(.., K, dist, noArray(), K)`).
    pub fn undistort_pixel(&self, pixel: &Point2<f64>) -> Point2<f64> {
        if self.distortion.is_identity() {
            return *pixel;
        }
        let xd = (pixel.x - self.cx) / self.fx;
        let yd = (pixel.y - self.cy) / self.fy;
        let (x, y) = self.distortion.undistort(xd, yd);
        Point2::new(self.fx * x + self.cx, self.fy * y + self.cy)
    }

    /// Applies lens distortion to an ideal pinhole pixel (inverse of
    /// [`undistort_pixel`](Self::undistort_pixel)).
    pub fn distort_pixel(&self, pixel: &Point2<f64>) -> Point2<f64> {
        let x = (pixel.x - self.cx) / self.fx;
        let y = (pixel.y - self.cy) / self.fy;
        let (xd, yd) = self.distortion.distort(x, y);
        Point2::new(self.fx * xd + self.cx, self.fy * yd + self.cy)
    }

    /// True when a pixel lies inside the image `[0, width) x [0, height)`.
    pub fn contains(&self, pixel: &Point2<f64>) -> bool {
        pixel.x >= 0.0
            && pixel.y >= 0.0
            && pixel.x < f64::from(self.width)
            && pixel.y < f64::from(self.height)
    }

    /// True when a pixel lies at least `margin` pixels inside the image border.
    pub fn contains_with_margin(&self, pixel: &Point2<f64>, margin: f64) -> bool {
        pixel.x >= margin
            && pixel.y >= margin
            && pixel.x < f64::from(self.width) - margin
            && pixel.y < f64::from(self.height) - margin
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn project_back_project_round_trip() {
        let camera = PinholeCamera::tum_freiburg1();
        for &(x, y, z) in &[(0.1, -0.2, 1.5), (-0.4, 0.3, 2.0), (0.0, 0.0, 0.7)] {
            let p = Point3::new(x, y, z);
            let pixel = camera.project(&p).unwrap();
            let back = camera.back_project(&pixel, z);
            assert_relative_eq!(back, p, epsilon = 1e-9);
        }
    }

    #[test]
    fn undistort_inverts_distort_over_the_image() {
        let camera = PinholeCamera::tum_freiburg1();
        for u in (0..640).step_by(40) {
            for v in (0..480).step_by(40) {
                let ideal = Point2::new(f64::from(u), f64::from(v));
                let raw = camera.distort_pixel(&ideal);
                let again = camera.undistort_pixel(&raw);
                assert!((again - ideal).norm() < 1e-7, "{ideal} -> {raw} -> {again}");
            }
        }
    }

    #[test]
    fn distortion_matches_hand_computed_value() {
        // x = 0.2, y = -0.1: r2 = 0.05.
        let d = BrownConrady {
            k1: 0.1,
            k2: 0.01,
            p1: 0.001,
            p2: 0.002,
            k3: 0.001,
        };
        let (xd, yd) = d.distort(0.2, -0.1);
        let r2: f64 = 0.05;
        let radial = 1.0 + 0.1 * r2 + 0.01 * r2 * r2 + 0.001 * r2 * r2 * r2;
        assert_relative_eq!(
            xd,
            0.2 * radial + 2.0 * 0.001 * 0.2 * -0.1 + 0.002 * (r2 + 2.0 * 0.04),
            epsilon = 1e-15
        );
        assert_relative_eq!(
            yd,
            -0.1 * radial + 0.001 * (r2 + 2.0 * 0.01) + 2.0 * 0.002 * 0.2 * -0.1,
            epsilon = 1e-15
        );
    }

    #[test]
    fn rejects_invalid_intrinsics() {
        assert!(PinholeCamera::new(0.0, 500.0, 320.0, 240.0, 640, 480).is_err());
        assert!(PinholeCamera::new(500.0, f64::NAN, 320.0, 240.0, 640, 480).is_err());
        assert!(PinholeCamera::new(500.0, 500.0, 320.0, 240.0, 0, 480).is_err());
        assert!(PinholeCamera::new(500.0, 500.0, 320.0, 240.0, 640, 480).is_ok());
    }

    #[test]
    fn points_behind_the_camera_do_not_project() {
        let camera = PinholeCamera::tum_freiburg3();
        assert!(camera.project(&Point3::new(0.0, 0.0, -1.0)).is_none());
        assert!(camera.project(&Point3::new(f64::NAN, 0.0, 1.0)).is_none());
    }
}
