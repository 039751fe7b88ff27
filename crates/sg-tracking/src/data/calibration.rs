//! The RGB-D calibration every frame of a sequence shares.

use nalgebra::Point2;
use sg_geometry::{PinholeCamera, RgbdCameraSettings};

use crate::error::{Result, TrackingError};
use crate::feature::ScalePyramid;

/// Camera, virtual-stereo and pyramid constants of one sequence, shared by its frames and
/// keyframes (behind an `Arc`).
#[derive(Debug, Clone, PartialEq)]
pub struct RgbdCalibration {
    /// Intrinsics and distortion of the colour camera (depth is registered to it).
    pub camera: PinholeCamera,
    /// Raw depth units per metre.
    pub depth_map_factor: f64,
    /// Virtual baseline times fx (px·m): the virtual right coordinate is `u_r = u - bf / z`.
    pub bf: f64,
    /// Virtual baseline `bf / fx` (metres).
    pub baseline: f64,
    /// Depth (metres) below which a point is "close": `th_depth * bf / fx`.
    pub close_depth: f64,
    /// The extractor's scale pyramid.
    pub pyramid: ScalePyramid,
    /// Bounds `(min_x, max_x, min_y, max_y)` of the undistorted image: the undistorted image
    /// corners' extent, as ORB-SLAM2 computes it.
    pub bounds: (f64, f64, f64, f64),
}

impl RgbdCalibration {
    /// Builds the calibration from settings and the extractor's pyramid; fails on a camera that
    /// does not validate or non-positive depth factor / bf / th_depth.
    pub fn new(settings: &RgbdCameraSettings, pyramid: ScalePyramid) -> Result<Self> {
        settings.camera.validate()?;
        for (name, value) in [
            ("depth_map_factor", settings.depth_map_factor),
            ("bf", settings.bf),
            ("th_depth", settings.th_depth),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(TrackingError::InvalidParameter {
                    name,
                    reason: format!("must be finite and positive, got {value}"),
                });
            }
        }
        let camera = settings.camera;
        let (w, h) = (f64::from(camera.width), f64::from(camera.height));
        let bounds = if camera.is_distorted() {
            let corners = [(0.0, 0.0), (w, 0.0), (0.0, h), (w, h)]
                .map(|(x, y)| camera.undistort_pixel(&Point2::new(x, y)));
            let min_x = corners[0].x.min(corners[2].x);
            let max_x = corners[1].x.max(corners[3].x);
            let min_y = corners[0].y.min(corners[1].y);
            let max_y = corners[2].y.max(corners[3].y);
            if !(min_x.is_finite() && max_x > min_x && min_y.is_finite() && max_y > min_y) {
                return Err(TrackingError::InvalidParameter {
                    name: "distortion",
                    reason: "undistorted image corners are degenerate".into(),
                });
            }
            (min_x, max_x, min_y, max_y)
        } else {
            (0.0, w, 0.0, h)
        };
        Ok(Self {
            camera,
            depth_map_factor: settings.depth_map_factor,
            bf: settings.bf,
            baseline: settings.bf / camera.fx,
            close_depth: settings.close_depth_threshold(),
            pyramid,
            bounds,
        })
    }

    /// True when an undistorted pixel lies inside [`bounds`](Self::bounds).
    pub fn in_bounds(&self, u: f64, v: f64) -> bool {
        let (min_x, max_x, min_y, max_y) = self.bounds;
        u >= min_x && u < max_x && v >= min_y && v < max_y
    }
}
