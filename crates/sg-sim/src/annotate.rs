//! Ground-truth 2D boxes and visibility of objects and people in a rendered frame.
//!
//! A box is the bounding rectangle of the object's full (amodal) silhouette: the projection of
//! every part's hull (box corners and edges, circumscribed cylinder rims, the exact silhouette
//! circle of spheres), clipped to the near plane and to the image. Coordinates are the camera
//! model's pixel coordinates (pixel centres at integers, as `PinholeCamera::project`), within
//! `[-0.5, width - 0.5] x [-0.5, height - 0.5]`. The visible fraction is the share of the
//! object's in-image silhouette (ray-cast without any other geometry) where the object is the
//! nearest surface, sampled on every second pixel in x and y. For objects cut by the image
//! border the box bounds the part of the silhouette inside the image (each part's projected
//! convex hull is clipped to the image rectangle).

use nalgebra::{Isometry3, Point2, Point3};
use sg_geometry::PinholeCamera;

use crate::render::RenderedFrame;
use crate::shapes::{Primitive, Shape, V3};

/// Near-plane depth used to clip hulls (metres).
const CLIP_NEAR: f64 = 0.01;

/// A box `[x0, y0, x1, y1]` in pixel coordinates.
pub type PixelBox = [f64; 4];

/// The 2D silhouette box of a set of primitives (one object) inside the image, or `None` when
/// nothing of it projects inside the image.
pub fn silhouette_box(
    parts: &[&Primitive],
    camera: &PinholeCamera,
    camera_from_scene: &Isometry3<f64>,
) -> Option<PixelBox> {
    let (w, h) = (f64::from(camera.width), f64::from(camera.height));
    silhouette_box_within(
        parts,
        camera,
        camera_from_scene,
        &[-0.5, -0.5, w - 0.5, h - 0.5],
    )
}

/// The whole silhouette's box, also where it leaves the image (limited to one image size
/// beyond each border), or `None` when nothing of it projects there.
pub fn silhouette_box_beyond_image(
    parts: &[&Primitive],
    camera: &PinholeCamera,
    camera_from_scene: &Isometry3<f64>,
) -> Option<PixelBox> {
    let (w, h) = (f64::from(camera.width), f64::from(camera.height));
    silhouette_box_within(
        parts,
        camera,
        camera_from_scene,
        &[-w, -h, 2.0 * w, 2.0 * h],
    )
}

/// [`silhouette_box`] clipped to `image_rect` instead of the image.
pub fn silhouette_box_within(
    parts: &[&Primitive],
    camera: &PinholeCamera,
    camera_from_scene: &Isometry3<f64>,
    image_rect: &PixelBox,
) -> Option<PixelBox> {
    let image_rect = *image_rect;
    let mut b = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    let distorted = camera.is_distorted();
    for part in parts {
        let mut projected: Vec<[f64; 2]> = Vec::new();
        let mut add = |p: &Point3<f64>| {
            // Points on the near plane project far outside; clamp keeps them finite.
            if let Some(px) = camera.project(p) {
                projected.push([px.x.clamp(-1e7, 1e7), px.y.clamp(-1e7, 1e7)]);
            }
        };
        let mut done = false;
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
                let u = axis
                    .cross(&nalgebra::Vector3::x())
                    .try_normalize(1e-9)
                    .unwrap_or_else(|| axis.cross(&nalgebra::Vector3::y()).normalize());
                let v = axis.cross(&u);
                let n = 256;
                let scale = 1.0 / (std::f64::consts::PI / f64::from(n)).cos();
                for i in 0..n {
                    let a = f64::from(i) / f64::from(n) * std::f64::consts::TAU;
                    add(&Point3::from(
                        centre + (u * a.cos() + v * a.sin()) * radius * scale,
                    ));
                }
                done = true;
            }
        }
        if !done {
            let (points, edges) = part.hull();
            let points: Vec<Point3<f64>> = points
                .iter()
                .map(|p| camera_from_scene * Point3::from(p.cast::<f64>()))
                .collect();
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
        // Each part is convex: its silhouette is the convex hull of its projected hull points
        // (exact for a pinhole; to the sampling for a distorted camera), clipped to the image.
        if let Some(pb) = clipped_hull_box(&projected, &image_rect) {
            b = [
                b[0].min(pb[0]),
                b[1].min(pb[1]),
                b[2].max(pb[2]),
                b[3].max(pb[3]),
            ];
        }
    }
    (b[2] > b[0] && b[3] > b[1]).then_some(b)
}

/// The visible (modal) box of one label in a per-pixel label image (row-major, `width`
/// pixels per row): the bounding rectangle of the pixels where `label` is the nearest surface,
/// each pixel `(u, v)` covering `[u - 0.5, u + 0.5] x [v - 0.5, v + 0.5]` (the same pixel
/// convention as [`silhouette_box`]). This is what a 2D detector reports: the extent of what
/// it sees, not of the occluded parts. `None` when no pixel has the label.
pub fn visible_box(labels: &[u16], width: usize, label: u16) -> Option<PixelBox> {
    if width == 0 {
        return None;
    }
    let (mut u0, mut v0, mut u1, mut v1) = (usize::MAX, usize::MAX, 0usize, 0usize);
    for (v, row) in labels.chunks(width).enumerate() {
        let mut first = None;
        let mut last = 0;
        for (u, &l) in row.iter().enumerate() {
            if l == label {
                first.get_or_insert(u);
                last = u;
            }
        }
        if let Some(first) = first {
            u0 = u0.min(first);
            u1 = u1.max(last);
            v0 = v0.min(v);
            v1 = v1.max(v);
        }
    }
    (u0 != usize::MAX).then_some([
        u0 as f64 - 0.5,
        v0 as f64 - 0.5,
        u1 as f64 + 0.5,
        v1 as f64 + 0.5,
    ])
}

/// Convex hull of 2D points (Andrew's monotone chain).
fn convex_hull(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut p = points.to_vec();
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let ordered: Vec<[f64; 2]> = if pass == 0 {
            p.clone()
        } else {
            p.iter().rev().copied().collect()
        };
        for q in ordered {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0
            {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

/// Bounding box of (convex hull of `points`) intersected with `rect` `[x0, y0, x1, y1]`
/// (Sutherland-Hodgman clipping), or `None` when they do not overlap.
pub fn clipped_hull_box(points: &[[f64; 2]], rect: &PixelBox) -> Option<PixelBox> {
    let mut polygon = convex_hull(points);
    if polygon.is_empty() {
        return None;
    }
    let planes = [
        (0usize, rect[0], true),
        (0, rect[2], false),
        (1, rect[1], true),
        (1, rect[3], false),
    ];
    for (axis, bound, keep_greater) in planes {
        let inside = |p: &[f64; 2]| {
            if keep_greater {
                p[axis] >= bound
            } else {
                p[axis] <= bound
            }
        };
        let mut out = Vec::with_capacity(polygon.len() + 4);
        for i in 0..polygon.len() {
            let current = polygon[i];
            let previous = polygon[(i + polygon.len() - 1) % polygon.len()];
            let (ci, pi) = (inside(&current), inside(&previous));
            if ci != pi {
                let f = (bound - previous[axis]) / (current[axis] - previous[axis]);
                let mut x = [
                    previous[0] + (current[0] - previous[0]) * f,
                    previous[1] + (current[1] - previous[1]) * f,
                ];
                x[axis] = bound;
                out.push(x);
            }
            if ci {
                out.push(current);
            }
        }
        polygon = out;
        if polygon.is_empty() {
            return None;
        }
    }
    let mut b = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    for p in &polygon {
        b = [
            b[0].min(p[0]),
            b[1].min(p[1]),
            b[2].max(p[0]),
            b[3].max(p[1]),
        ];
    }
    Some(b)
}

/// Counts, on every second pixel of `pixel_box`, the samples whose ray hits any of `parts`
/// (the unoccluded silhouette) and those where additionally `frame.label == label` (visible).
/// Samples outside the image count in the silhouette and never as visible (a person cut by the
/// image border is partly invisible); their rays are the pinhole model's.
pub fn visibility(
    parts: &[&Primitive],
    label: u16,
    frame: &RenderedFrame,
    camera: &PinholeCamera,
    scene_from_camera: &Isometry3<f64>,
    pixel_box: &PixelBox,
) -> (usize, usize) {
    let rotation = scene_from_camera
        .rotation
        .to_rotation_matrix()
        .matrix()
        .cast::<f32>();
    let origin: V3 = scene_from_camera.translation.vector.cast::<f32>();
    let (w, h) = (frame.width as i64, frame.height as i64);
    let x0 = (pixel_box[0].ceil() as i64).clamp(-w, 2 * w);
    let x1 = (pixel_box[2].floor() as i64).clamp(-w, 2 * w);
    let y0 = (pixel_box[1].ceil() as i64).clamp(-h, 2 * h);
    let y1 = (pixel_box[3].floor() as i64).clamp(-h, 2 * h);
    let mut total = 0;
    let mut visible = 0;
    let mut y = y0 - y0.rem_euclid(2);
    while y <= y1 {
        let mut x = x0 - x0.rem_euclid(2);
        while x <= x1 {
            let inside = x >= 0 && y >= 0 && x < w && y < h;
            {
                let pixel = Point2::new(x as f64, y as f64);
                let p = if inside {
                    camera.undistort_pixel(&pixel)
                } else {
                    pixel
                };
                let ray = V3::new(
                    ((p.x - camera.cx) / camera.fx) as f32,
                    ((p.y - camera.cy) / camera.fy) as f32,
                    1.0,
                );
                let direction = rotation * ray;
                if parts
                    .iter()
                    .any(|part| part.intersect(&origin, &direction, f32::INFINITY).is_some())
                {
                    total += 1;
                    if inside && frame.label[(y * w + x) as usize] == label {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn visible_box_bounds_the_labelled_pixels() {
        // 6 x 4 image: label 7 at (1, 1), (4, 1) and (2, 3); label 9 nowhere.
        let mut labels = vec![0u16; 24];
        for (u, v) in [(1, 1), (4, 1), (2, 3)] {
            labels[v * 6 + u] = 7;
        }
        assert_eq!(visible_box(&labels, 6, 7), Some([0.5, 0.5, 4.5, 3.5]));
        assert_eq!(visible_box(&labels, 6, 9), None);
        assert_eq!(visible_box(&labels, 0, 7), None);
    }

    #[test]
    fn hull_clipping_of_a_circle_cut_by_the_border() {
        // Circle of radius 50 centred at (680, 240): inside x <= 639.5 lies a cap of width 9.5.
        let points: Vec<[f64; 2]> = (0..720)
            .map(|i| {
                let a = f64::from(i) / 720.0 * std::f64::consts::TAU;
                [680.0 + 50.0 * a.cos(), 240.0 + 50.0 * a.sin()]
            })
            .collect();
        let b = clipped_hull_box(&points, &[-0.5, -0.5, 639.5, 479.5]).expect("overlap");
        let half_chord = (50.0f64.powi(2) - 40.5f64.powi(2)).sqrt();
        assert!(
            (b[0] - 630.0).abs() < 0.01 && (b[2] - 639.5).abs() < 1e-9,
            "{b:?}"
        );
        assert!(
            (b[1] - (240.0 - half_chord)).abs() < 0.05
                && (b[3] - (240.0 + half_chord)).abs() < 0.05,
            "{b:?}"
        );
        assert!(clipped_hull_box(&points, &[0.0, 0.0, 600.0, 100.0]).is_none());
    }
}
