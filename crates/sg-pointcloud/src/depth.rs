//! Back-projection of registered RGB-D frames into point clouds.
//!
//! A pixel `(u, v)` (integer pixel coordinates, the OpenCV convention) with raw depth `d`
//! becomes the camera-frame point
//!
//! ```text
//! z = d / depth_factor,   x = (u - cx) * z / fx,   y = (v - cy) * z / fy
//! ```
//!
//! which is what ORB-SLAM2's and SG-SLAM's dense point-cloud mapping do: the depth image is
//! registered to the colour image and the raw pixel grid is back-projected with the pinhole
//! intrinsics, **without** undistortion ([`Distortion::Ignore`], the default). With
//! [`Distortion::Undistort`] each pixel is first undistorted with the camera's Brown-Conrady
//! model ([`PinholeCamera::undistort_pixel`]), which is geometrically exact for the distorted
//! freiburg1/2 Kinects; the per-pixel rays are computed once when the projector is built.

use nalgebra::Isometry3;
use rayon::prelude::*;
use sg_geometry::PinholeCamera;

use crate::cloud::PointCloud;
use crate::error::{PointCloudError, Result};

/// An axis-aligned pixel box, `x_min <= u < x_max` and `y_min <= v < y_max` (the convention of
/// detection boxes and `cv::Rect::contains`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PixelBox {
    /// Left edge (inclusive).
    pub x_min: f64,
    /// Top edge (inclusive).
    pub y_min: f64,
    /// Right edge (exclusive).
    pub x_max: f64,
    /// Bottom edge (exclusive).
    pub y_max: f64,
}

impl PixelBox {
    /// A box from its corners (swapped corners are reordered).
    pub fn new(x_min: f64, y_min: f64, x_max: f64, y_max: f64) -> Self {
        Self {
            x_min: x_min.min(x_max),
            y_min: y_min.min(y_max),
            x_max: x_max.max(x_min),
            y_max: y_max.max(y_min),
        }
    }

    /// True when the pixel `(u, v)` is inside.
    pub fn contains(&self, u: f64, v: f64) -> bool {
        u >= self.x_min && u < self.x_max && v >= self.y_min && v < self.y_max
    }

    /// The central part of the box keeping `fraction` of its width and height (SG-SLAM uses the
    /// central 60% of a detection, `fraction = 0.6`).
    pub fn central(&self, fraction: f64) -> Self {
        let cx = 0.5 * (self.x_min + self.x_max);
        let cy = 0.5 * (self.y_min + self.y_max);
        let hw = 0.5 * (self.x_max - self.x_min) * fraction;
        let hh = 0.5 * (self.y_max - self.y_min) * fraction;
        Self::new(cx - hw, cy - hh, cx + hw, cy + hh)
    }
}

impl From<sg_geometry::BoundingBox> for PixelBox {
    fn from(b: sg_geometry::BoundingBox) -> Self {
        Self::new(b.x_min, b.y_min, b.x_max, b.y_max)
    }
}

impl From<&sg_geometry::BoundingBox> for PixelBox {
    fn from(b: &sg_geometry::BoundingBox) -> Self {
        Self::from(*b)
    }
}

/// A borrowed 16-bit depth image, row-major, `0` = no measurement.
#[derive(Debug, Clone, Copy)]
pub struct DepthImage<'a> {
    /// `width * height` raw depth values.
    pub data: &'a [u16],
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
}

/// A borrowed packed RGB8 image, row-major, registered to the depth image.
#[derive(Debug, Clone, Copy)]
pub struct RgbImage<'a> {
    /// `3 * width * height` bytes, R G B per pixel.
    pub data: &'a [u8],
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
}

/// Whether lens distortion is removed before back-projection.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Distortion {
    /// Back-project the raw pixel grid with the pinhole intrinsics (ORB-SLAM2 / SG-SLAM).
    #[default]
    Ignore,
    /// Undistort every pixel with the camera's Brown-Conrady coefficients first.
    Undistort,
}

/// The fixed settings of a depth-to-cloud conversion (one per camera; build once, reuse for
/// every frame).
#[derive(Debug, Clone)]
pub struct DepthProjector {
    camera: PinholeCamera,
    depth_factor: f32,
    stride: u32,
    min_depth: f64,
    max_depth: f64,
    distortion: Distortion,
    /// Per-pixel normalised ray `(x/z, y/z)`, row-major.
    rays: Vec<[f32; 2]>,
}

/// Per-frame options of [`DepthProjector::project`].
#[derive(Debug, Clone, Default)]
pub struct FrameOptions {
    /// Pixels inside any of these boxes are skipped (dynamic objects).
    pub exclusion_boxes: Vec<PixelBox>,
    /// When set, only pixels inside this box are used (for example the central part of an
    /// object detection).
    pub region: Option<PixelBox>,
    /// When set, points are returned in the world frame (`p_world = world_from_camera * p_cam`).
    pub world_from_camera: Option<Isometry3<f64>>,
}

impl FrameOptions {
    /// No exclusion, whole image, camera frame.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds boxes to skip.
    pub fn exclude(mut self, boxes: impl IntoIterator<Item = PixelBox>) -> Self {
        self.exclusion_boxes.extend(boxes);
        self
    }

    /// Restricts to a pixel region.
    pub fn region(mut self, region: PixelBox) -> Self {
        self.region = Some(region);
        self
    }

    /// Transforms the points to the world frame.
    pub fn world_from_camera(mut self, world_from_camera: Isometry3<f64>) -> Self {
        self.world_from_camera = Some(world_from_camera);
        self
    }
}

impl DepthProjector {
    /// A projector with SG-SLAM's defaults: stride 1, valid depth `[0.5, 5.0]` m, no
    /// undistortion. `depth_factor` is raw units per metre (5000 for TUM, 5208 for freiburg2).
    pub fn new(camera: PinholeCamera, depth_factor: f64) -> Result<Self> {
        camera.validate()?;
        if !(depth_factor.is_finite() && depth_factor > 0.0) {
            return Err(PointCloudError::InvalidParameter {
                name: "depth_factor",
                reason: format!("must be finite and positive, got {depth_factor}"),
            });
        }
        let mut projector = Self {
            camera,
            depth_factor: depth_factor as f32,
            stride: 1,
            min_depth: 0.5,
            max_depth: 5.0,
            distortion: Distortion::Ignore,
            rays: Vec::new(),
        };
        projector.rays = projector.compute_rays();
        Ok(projector)
    }

    /// Uses every `stride`-th pixel in both directions (`stride >= 1`).
    pub fn with_stride(mut self, stride: u32) -> Result<Self> {
        if stride == 0 {
            return Err(PointCloudError::InvalidParameter {
                name: "stride",
                reason: "must be at least 1".into(),
            });
        }
        self.stride = stride;
        Ok(self)
    }

    /// Valid depth range in metres, both ends inclusive (`0 <= min <= max`, finite).
    pub fn with_depth_range(mut self, min_depth: f64, max_depth: f64) -> Result<Self> {
        if !(min_depth.is_finite()
            && max_depth.is_finite()
            && min_depth >= 0.0
            && min_depth <= max_depth)
        {
            return Err(PointCloudError::InvalidParameter {
                name: "depth_range",
                reason: format!("need finite 0 <= min <= max, got [{min_depth}, {max_depth}]"),
            });
        }
        self.min_depth = min_depth;
        self.max_depth = max_depth;
        Ok(self)
    }

    /// Chooses whether pixels are undistorted before back-projection.
    pub fn with_distortion(mut self, distortion: Distortion) -> Self {
        self.distortion = distortion;
        self.rays = self.compute_rays();
        self
    }

    /// The camera.
    pub fn camera(&self) -> &PinholeCamera {
        &self.camera
    }

    /// The depth factor (raw units per metre).
    pub fn depth_factor(&self) -> f64 {
        f64::from(self.depth_factor)
    }

    fn compute_rays(&self) -> Vec<[f32; 2]> {
        let (w, h) = (self.camera.width as usize, self.camera.height as usize);
        let c = &self.camera;
        let mut rays = Vec::with_capacity(w * h);
        for v in 0..h {
            for u in 0..w {
                let (x, y) = match self.distortion {
                    Distortion::Ignore => ((u as f64 - c.cx) / c.fx, (v as f64 - c.cy) / c.fy),
                    Distortion::Undistort => {
                        let p = c.undistort_pixel(&nalgebra::Point2::new(u as f64, v as f64));
                        ((p.x - c.cx) / c.fx, (p.y - c.cy) / c.fy)
                    }
                };
                rays.push([x as f32, y as f32]);
            }
        }
        rays
    }

    /// Back-projects one frame. Pixels with depth `0`, outside the valid range, outside
    /// `options.region` or inside an exclusion box are skipped (never placed at the origin).
    /// Points come in row-major pixel order. With `rgb` the cloud is coloured.
    ///
    /// # Errors
    /// [`PointCloudError::ImageSize`] when the depth image (or the colour image) does not have
    /// the camera's size or its buffer is too short.
    pub fn project(
        &self,
        depth: DepthImage<'_>,
        rgb: Option<RgbImage<'_>>,
        options: &FrameOptions,
    ) -> Result<PointCloud> {
        self.project_impl(depth, rgb, options, false)
            .map(|(cloud, _)| cloud)
    }

    /// Like [`project`](Self::project), also returning the `(u, v)` pixel of every point (to
    /// relate clusters back to the image).
    pub fn project_with_pixels(
        &self,
        depth: DepthImage<'_>,
        rgb: Option<RgbImage<'_>>,
        options: &FrameOptions,
    ) -> Result<(PointCloud, Vec<[u32; 2]>)> {
        self.project_impl(depth, rgb, options, true)
    }

    fn check_sizes(&self, depth: &DepthImage<'_>, rgb: Option<&RgbImage<'_>>) -> Result<()> {
        let (w, h) = (self.camera.width, self.camera.height);
        if depth.width != w || depth.height != h {
            return Err(PointCloudError::ImageSize(format!(
                "depth image is {}x{}, the camera is {w}x{h}",
                depth.width, depth.height
            )));
        }
        let n = w as usize * h as usize;
        if depth.data.len() < n {
            return Err(PointCloudError::ImageSize(format!(
                "depth buffer has {} values, {w}x{h} needs {n}",
                depth.data.len()
            )));
        }
        if let Some(rgb) = rgb {
            if rgb.width != w || rgb.height != h {
                return Err(PointCloudError::ImageSize(format!(
                    "colour image is {}x{}, the registered depth image is {w}x{h}",
                    rgb.width, rgb.height
                )));
            }
            if rgb.data.len() < 3 * n {
                return Err(PointCloudError::ImageSize(format!(
                    "colour buffer has {} bytes, {w}x{h} RGB needs {}",
                    rgb.data.len(),
                    3 * n
                )));
            }
        }
        Ok(())
    }

    fn project_impl(
        &self,
        depth: DepthImage<'_>,
        rgb: Option<RgbImage<'_>>,
        options: &FrameOptions,
        with_pixels: bool,
    ) -> Result<(PointCloud, Vec<[u32; 2]>)> {
        self.check_sizes(&depth, rgb.as_ref())?;
        let w = self.camera.width as usize;
        let h = self.camera.height as usize;
        let stride = self.stride as usize;
        // Row range from the region (rows outside it contribute nothing).
        let (row_lo, row_hi, col_lo, col_hi) = match options.region {
            Some(r) => (
                r.y_min.max(0.0).ceil().min(h as f64) as usize,
                r.y_max.max(0.0).ceil().min(h as f64) as usize,
                r.x_min.max(0.0).ceil().min(w as f64) as usize,
                r.x_max.max(0.0).ceil().min(w as f64) as usize,
            ),
            None => (0, h, 0, w),
        };
        // Rows on the stride grid (the grid is anchored at pixel 0, not at the region).
        let first_row = row_lo.div_ceil(stride) * stride;
        let first_col = col_lo.div_ceil(stride) * stride;
        let rows: Vec<usize> = (first_row..row_hi).step_by(stride).collect();
        // The valid range in raw units, exact: `min <= raw / factor <= max`.
        let factor = f64::from(self.depth_factor);
        let min_raw = (self.min_depth * factor).ceil().max(1.0);
        let max_raw = (self.max_depth * factor).floor().min(f64::from(u16::MAX));
        let (min_raw, max_raw) = (min_raw as u16, max_raw.max(0.0) as u16);
        let transform = options.world_from_camera.map(|t| {
            let m = t.to_homogeneous();
            m.fixed_view::<3, 4>(0, 0).into_owned()
        });
        let boxes = &options.exclusion_boxes;
        let colored = rgb.is_some();

        struct Rows {
            points: Vec<[f32; 3]>,
            colors: Vec<[u8; 3]>,
            pixels: Vec<[u32; 2]>,
        }
        let cols = (first_col..col_hi).step_by(stride).len();
        let per_row: Vec<Rows> = rows
            .par_chunks(32)
            .map(|chunk| {
                let capacity = chunk.len() * cols;
                let mut out = Rows {
                    points: Vec::with_capacity(capacity),
                    colors: Vec::with_capacity(if colored { capacity } else { 0 }),
                    pixels: Vec::with_capacity(if with_pixels { capacity } else { 0 }),
                };
                let mut row_boxes: Vec<(f64, f64)> = Vec::new();
                for &v in chunk {
                    // Exclusion boxes that intersect this row, as column intervals.
                    let vf = v as f64;
                    row_boxes.clear();
                    row_boxes.extend(
                        boxes
                            .iter()
                            .filter(|b| vf >= b.y_min && vf < b.y_max)
                            .map(|b| (b.x_min, b.x_max)),
                    );
                    let depth_row = &depth.data[v * w..(v + 1) * w];
                    let ray_row = &self.rays[v * w..(v + 1) * w];
                    for u in (first_col..col_hi).step_by(stride) {
                        let raw = depth_row[u];
                        if raw == 0 {
                            continue;
                        }
                        if raw < min_raw || raw > max_raw {
                            continue;
                        }
                        let z = f32::from(raw) / self.depth_factor;
                        if !row_boxes.is_empty() {
                            let uf = u as f64;
                            if row_boxes.iter().any(|&(lo, hi)| uf >= lo && uf < hi) {
                                continue;
                            }
                        }
                        let [rx, ry] = ray_row[u];
                        let mut p = [rx * z, ry * z, z];
                        if let Some(m) = &transform {
                            let (x, y, zz) = (f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
                            p = [
                                (m[(0, 0)] * x + m[(0, 1)] * y + m[(0, 2)] * zz + m[(0, 3)]) as f32,
                                (m[(1, 0)] * x + m[(1, 1)] * y + m[(1, 2)] * zz + m[(1, 3)]) as f32,
                                (m[(2, 0)] * x + m[(2, 1)] * y + m[(2, 2)] * zz + m[(2, 3)]) as f32,
                            ];
                        }
                        out.points.push(p);
                        if let Some(rgb) = &rgb {
                            let o = 3 * (v * w + u);
                            out.colors
                                .push([rgb.data[o], rgb.data[o + 1], rgb.data[o + 2]]);
                        }
                        if with_pixels {
                            out.pixels.push([u as u32, v as u32]);
                        }
                    }
                }
                out
            })
            .collect();
        let total: usize = per_row.iter().map(|r| r.points.len()).sum();
        let mut points = Vec::with_capacity(total);
        let mut colors = colored.then(|| Vec::with_capacity(total));
        let mut pixels = Vec::with_capacity(if with_pixels { total } else { 0 });
        for row in per_row {
            points.extend_from_slice(&row.points);
            if let Some(c) = &mut colors {
                c.extend_from_slice(&row.colors);
            }
            pixels.extend_from_slice(&row.pixels);
        }
        Ok((PointCloud::from_parts(points, colors)?, pixels))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera() -> PinholeCamera {
        PinholeCamera::new(500.0, 400.0, 3.5, 2.0, 8, 6).expect("valid camera")
    }

    #[test]
    fn back_projection_is_the_pinhole_inverse_and_skips_invalid_pixels() {
        let cam = camera();
        let mut depth = vec![0u16; 48];
        depth[8 + 1] = 5000; // (u=1, v=1) at 1 m
        depth[3 * 8 + 6] = 10000; // (6, 3) at 2 m
        depth[5 * 8 + 7] = 30000; // 6 m: out of range
        depth[4 * 8 + 2] = 2000; // 0.4 m: out of range
        let projector = DepthProjector::new(cam, 5000.0).expect("valid");
        let img = DepthImage {
            data: &depth,
            width: 8,
            height: 6,
        };
        let (cloud, pixels) = projector
            .project_with_pixels(img, None, &FrameOptions::new())
            .expect("sizes match");
        assert_eq!(pixels, vec![[1, 1], [6, 3]]);
        let expect = |u: f64, v: f64, z: f64| {
            [
                ((u - 3.5) / 500.0 * z) as f32,
                ((v - 2.0) / 400.0 * z) as f32,
                z as f32,
            ]
        };
        for (p, e) in cloud
            .points()
            .iter()
            .zip([expect(1.0, 1.0, 1.0), expect(6.0, 3.0, 2.0)])
        {
            for k in 0..3 {
                assert!((p[k] - e[k]).abs() < 1e-6, "{p:?} vs {e:?}");
            }
            // Projecting back lands on the pixel.
        }
        for (p, px) in cloud.points().iter().zip(&pixels) {
            let q = cam
                .project_undistorted(&nalgebra::Point3::new(
                    f64::from(p[0]),
                    f64::from(p[1]),
                    f64::from(p[2]),
                ))
                .expect("in front");
            assert!((q.x - f64::from(px[0])).abs() < 1e-4 && (q.y - f64::from(px[1])).abs() < 1e-4);
        }
        assert!(cloud.points().iter().all(|p| p != &[0.0, 0.0, 0.0]));
        // Both ends of the range are inclusive, exactly (0.5 m = 2500, 5 m = 25000 raw).
        let mut edges = vec![0u16; 48];
        edges[0] = 2500;
        edges[1] = 25000;
        edges[2] = 2499;
        edges[3] = 25001;
        let img = DepthImage {
            data: &edges,
            width: 8,
            height: 6,
        };
        let (_, px) = projector
            .project_with_pixels(img, None, &FrameOptions::new())
            .expect("ok");
        assert_eq!(px, vec![[0, 0], [1, 0]]);
    }

    #[test]
    fn undistortion_follows_the_camera_model() {
        let cam = PinholeCamera::tum_freiburg1();
        let depth = vec![10000u16; 640 * 480]; // 2 m everywhere
        let img = DepthImage {
            data: &depth,
            width: 640,
            height: 480,
        };
        let raw = DepthProjector::new(cam, 5000.0).expect("valid");
        let undistorted = raw.clone().with_distortion(Distortion::Undistort);
        let options = FrameOptions::new();
        let (a, pixels) = raw.project_with_pixels(img, None, &options).expect("ok");
        let b = undistorted.project(img, None, &options).expect("ok");
        let mut moved = 0;
        for ((p, q), px) in a.points().iter().zip(b.points()).zip(&pixels).step_by(997) {
            let pixel = nalgebra::Point2::new(f64::from(px[0]), f64::from(px[1]));
            let ideal = cam.back_project_undistorted(&pixel, 2.0);
            let exact = cam.back_project(&pixel, 2.0);
            for k in 0..3 {
                assert!((f64::from(p[k]) - ideal[k]).abs() < 1e-5);
                assert!((f64::from(q[k]) - exact[k]).abs() < 1e-5);
            }
            moved += usize::from((ideal - exact).norm() > 1e-3);
        }
        assert!(moved > 0, "fr1 distortion moves off-centre rays");
    }

    #[test]
    fn detection_boxes_convert() {
        let b = sg_geometry::BoundingBox::new(1.0, 2.0, 3.0, 4.0);
        assert_eq!(PixelBox::from(&b), PixelBox::new(1.0, 2.0, 3.0, 4.0));
        assert_eq!(
            PixelBox::new(0.0, 0.0, 10.0, 20.0).central(0.6),
            PixelBox::new(2.0, 4.0, 8.0, 16.0)
        );
    }

    #[test]
    fn exclusion_region_stride_and_transform() {
        let cam = camera();
        let depth = vec![5000u16; 48];
        let projector = DepthProjector::new(cam, 5000.0).expect("valid");
        let img = DepthImage {
            data: &depth,
            width: 8,
            height: 6,
        };
        let all = projector
            .project(img, None, &FrameOptions::new())
            .expect("ok");
        assert_eq!(all.len(), 48);
        let excluded = projector
            .project(
                img,
                None,
                &FrameOptions::new().exclude([PixelBox::new(0.0, 0.0, 4.0, 3.0)]),
            )
            .expect("ok");
        assert_eq!(excluded.len(), 48 - 12);
        let region = projector
            .project(
                img,
                None,
                &FrameOptions::new().region(PixelBox::new(2.0, 1.0, 5.0, 3.0)),
            )
            .expect("ok");
        assert_eq!(region.len(), 6);
        let strided = projector
            .clone()
            .with_stride(3)
            .expect("ok")
            .project(img, None, &FrameOptions::new())
            .expect("ok");
        assert_eq!(strided.len(), 3 * 2); // u in {0,3,6}, v in {0,3}
        let t = Isometry3::translation(1.0, -2.0, 0.5);
        let moved = projector
            .project(img, None, &FrameOptions::new().world_from_camera(t))
            .expect("ok");
        for (a, b) in all.points().iter().zip(moved.points()) {
            assert!(
                (b[0] - a[0] - 1.0).abs() < 1e-6
                    && (b[1] - a[1] + 2.0).abs() < 1e-6
                    && (b[2] - a[2] - 0.5).abs() < 1e-6
            );
        }
        let rgb: Vec<u8> = (0..48 * 3).map(|i| i as u8).collect();
        let colored = projector
            .project(
                img,
                Some(RgbImage {
                    data: &rgb,
                    width: 8,
                    height: 6,
                }),
                &FrameOptions::new(),
            )
            .expect("ok");
        assert_eq!(colored.color(9), Some([27, 28, 29]));
        assert!(projector
            .project(
                DepthImage {
                    data: &depth[..10],
                    width: 8,
                    height: 6
                },
                None,
                &FrameOptions::new()
            )
            .is_err());
        assert!(projector
            .project(
                DepthImage {
                    data: &depth,
                    width: 6,
                    height: 8
                },
                None,
                &FrameOptions::new()
            )
            .is_err());
        assert!(DepthProjector::new(cam, 0.0).is_err());
        assert!(projector.clone().with_stride(0).is_err());
        assert!(projector.clone().with_depth_range(2.0, 1.0).is_err());
    }
}
