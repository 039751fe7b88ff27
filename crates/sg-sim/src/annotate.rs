//! Ground-truth 2D boxes and visibility of objects and people in a rendered frame.
//!
//! A box is the bounding rectangle of the object's full (amodal) silhouette: the projection of
//! every part's hull (box corners and edges, circumscribed cylinder rims, the exact silhouette
//! circle of spheres), clipped to the near plane and to the image. Coordinates are the camera
//! model's pixel coordinates (pixel centres at integers, as `PinholeCamera::project`), clipped
//! to `[-0.5, width - 0.5] x [-0.5, height - 0.5]`. The visible fraction is the share of the
//! object's in-image silhouette (ray-cast without any other geometry) where the object is the
//! nearest surface, sampled on every second pixel in x and y.

use nalgebra::{Isometry3, Point2, Point3};
use sg_geometry::PinholeCamera;

use crate::render::RenderedFrame;
use crate::shapes::{Primitive, Shape, V3};

/// Near-plane depth used to clip hulls (metres).
const CLIP_NEAR: f64 = 0.01;

/// A box `[x0, y0, x1, y1]` in pixel coordinates.
pub type PixelBox = [f64; 4];

/// The clipped 2D silhouette box of a set of primitives (one object), or `None` when nothing of
/// it projects inside the image.
pub fn silhouette_box(
    parts: &[&Primitive],
    camera: &PinholeCamera,
    camera_from_scene: &Isometry3<f64>,
) -> Option<PixelBox> {
    let mut b = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
    let distorted = camera.is_distorted();
    let mut add = |p: &Point3<f64>| {
        // Points on the near plane project far outside; clamp keeps the box finite.
        let Some(px) = camera.project(p) else { return };
        let x = px.x.clamp(-1e6, 1e6);
        let y = px.y.clamp(-1e6, 1e6);
        b = [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)];
    };
    for part in parts {
        if let Shape::Sphere { radius } = part.shape {
            let c = camera_from_scene * Point3::from(part.centre.cast::<f64>());
            let r = f64::from(radius);
            let d2 = c.coords.norm_squared();
            if c.z - r > CLIP_NEAR && d2 > r * r {
                // Silhouette circle: centre c (1 - r^2/|c|^2), radius r sqrt(1 - r^2/|c|^2),
                // in the plane perpendicular to c. Sampled with a circumscribed polygon.
                let k = 1.0 - r * r / d2;
                let centre = c.coords * k;
                let radius = r * k.sqrt();
                let axis = c.coords.normalize();
                let u = axis.cross(&nalgebra::Vector3::x()).try_normalize(1e-9).unwrap_or_else(|| axis.cross(&nalgebra::Vector3::y()).normalize());
                let v = axis.cross(&u);
                let n = 128;
                let scale = 1.0 / (std::f64::consts::PI / f64::from(n)).cos();
                for i in 0..n {
                    let a = f64::from(i) / f64::from(n) * std::f64::consts::TAU;
                    add(&Point3::from(centre + (u * a.cos() + v * a.sin()) * radius * scale));
                }
                continue;
            }
        }
        let (points, edges) = part.hull();
        let points: Vec<Point3<f64>> =
            points.iter().map(|p| camera_from_scene * Point3::from(p.cast::<f64>())).collect();
        for &(i, j) in &edges {
            let (mut a, mut c) = (points[i], points[j]);
            if a.z < CLIP_NEAR && c.z < CLIP_NEAR {
                continue;
            }
            if a.z < CLIP_NEAR {
                std::mem::swap(&mut a, &mut c);
            }
            if c.z < CLIP_NEAR {
                let f = (a.z - CLIP_NEAR) / (a.z - c.z);
                c = a + (c - a) * f;
            }
            // Straight edges stay straight under a pinhole; sample them under distortion.
            let samples = if distorted { 16 } else { 1 };
            for s in 0..=samples {
                add(&(a + (c - a) * (f64::from(s) / f64::from(samples))));
            }
        }
    }
    let (w, h) = (f64::from(camera.width), f64::from(camera.height));
    let clipped = [b[0].max(-0.5), b[1].max(-0.5), b[2].min(w - 0.5), b[3].min(h - 0.5)];
    (clipped[2] > clipped[0] && clipped[3] > clipped[1]).then_some(clipped)
}

/// Counts, on every second pixel of `pixel_box`, the samples whose ray hits any of `parts`
/// (the unoccluded silhouette) and those where additionally `frame.label == label` (visible).
/// `rays` are the renderer's normalised undistorted rays per pixel.
pub fn visibility(
    parts: &[&Primitive],
    label: u16,
    frame: &RenderedFrame,
    camera: &PinholeCamera,
    scene_from_camera: &Isometry3<f64>,
    pixel_box: &PixelBox,
) -> (usize, usize) {
    let rotation = scene_from_camera.rotation.to_rotation_matrix().matrix().cast::<f32>();
    let origin: V3 = scene_from_camera.translation.vector.cast::<f32>();
    let (w, h) = (frame.width as i64, frame.height as i64);
    let x0 = (pixel_box[0].ceil() as i64).clamp(0, w - 1);
    let x1 = (pixel_box[2].floor() as i64).clamp(0, w - 1);
    let y0 = (pixel_box[1].ceil() as i64).clamp(0, h - 1);
    let y1 = (pixel_box[3].floor() as i64).clamp(0, h - 1);
    let mut total = 0;
    let mut visible = 0;
    let mut y = y0 - y0.rem_euclid(2);
    while y <= y1 {
        let mut x = x0 - x0.rem_euclid(2);
        while x <= x1 {
            if x >= 0 && y >= 0 {
                let p = camera.undistort_pixel(&Point2::new(x as f64, y as f64));
                let ray = V3::new(((p.x - camera.cx) / camera.fx) as f32, ((p.y - camera.cy) / camera.fy) as f32, 1.0);
                let direction = rotation * ray;
                if parts.iter().any(|part| part.intersect(&origin, &direction, f32::INFINITY).is_some()) {
                    total += 1;
                    if frame.label[(y * w + x) as usize] == label {
                        visible += 1;
                    }
                }
            }
            x += 2;
        }
        y += 2;
    }
    (total, visible)
}
