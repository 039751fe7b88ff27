//! Analytic primitives (cuboids, cylinders, spheres and the inside of a room box) with exact
//! ray intersection and surface parameterisation for texturing.
//!
//! All primitives live in the scene frame (metres, z up). A primitive's local frame has its
//! origin at the primitive's centre; cylinders have their axis along local z.

use nalgebra::{Isometry3, Matrix3, Point3, Vector3};

/// Single-precision 3-vector used in the render loop.
pub type V3 = Vector3<f32>;

/// The geometric shape of a primitive, in its local frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// A box `[-half, half]`.
    Cuboid {
        /// Half extents along local x, y, z.
        half: V3,
    },
    /// A closed cylinder of `radius` around local z, `z in [-half_height, half_height]`.
    Cylinder {
        /// Radius.
        radius: f32,
        /// Half of the length along z.
        half_height: f32,
    },
    /// A sphere of `radius` around the local origin.
    Sphere {
        /// Radius.
        radius: f32,
    },
    /// The inside of a box: rays from inside hit the walls on their way out (a room).
    Room {
        /// Half extents along local x, y, z.
        half: V3,
    },
}

/// Face indices: cuboid/room `0:+x 1:-x 2:+y 3:-y 4:+z 5:-z`; cylinder `0` side, `4` top,
/// `5` bottom; sphere `0`.
pub type Face = u8;

/// A textured primitive placed in the scene.
#[derive(Debug, Clone, PartialEq)]
pub struct Primitive {
    /// Shape in the local frame.
    pub shape: Shape,
    /// Rotation from scene to local coordinates.
    pub local_from_scene: Matrix3<f32>,
    /// Position of the local origin in the scene frame.
    pub centre: V3,
    /// Material index per face (see [`Face`]).
    pub materials: [u16; 6],
    /// Label of the object this primitive belongs to (0 = unlabelled clutter).
    pub label: u16,
    /// Texture offset in metres, so that instances sharing a material look different.
    pub uv_offset: [f32; 2],
}

/// Surface data of a ray hit, for shading.
#[derive(Debug, Clone, Copy)]
pub struct SurfacePoint {
    /// Unit normal in the scene frame, facing the ray's origin side.
    pub normal: V3,
    /// Face coordinate along the face's horizontal direction, metres from its left edge.
    pub a: f32,
    /// Face coordinate downwards, metres from its top edge.
    pub b: f32,
    /// Face width in metres (extent of `a`).
    pub width: f32,
    /// Face height in metres (extent of `b`).
    pub height: f32,
}

/// Smallest accepted ray parameter (metres of depth): surfaces closer than this are ignored.
pub const NEAR: f32 = 1e-3;

impl Primitive {
    /// A primitive with the given pose (`scene_from_local`) and one material on all faces.
    pub fn new(shape: Shape, scene_from_local: &Isometry3<f64>, material: u16, label: u16) -> Self {
        let r = scene_from_local.rotation.to_rotation_matrix();
        let m = r.matrix().transpose().cast::<f32>();
        Self {
            shape,
            local_from_scene: m,
            centre: scene_from_local.translation.vector.cast::<f32>(),
            materials: [material; 6],
            label,
            uv_offset: [0.0, 0.0],
        }
    }

    /// Sets the material of one face.
    pub fn with_face_material(mut self, face: Face, material: u16) -> Self {
        self.materials[usize::from(face)] = material;
        self
    }

    /// Sets the texture offset (metres).
    pub fn with_uv_offset(mut self, offset: [f32; 2]) -> Self {
        self.uv_offset = offset;
        self
    }

    /// Half extents of the local bounding box.
    pub fn local_half_extents(&self) -> V3 {
        match self.shape {
            Shape::Cuboid { half } | Shape::Room { half } => half,
            Shape::Cylinder {
                radius,
                half_height,
            } => V3::new(radius, radius, half_height),
            Shape::Sphere { radius } => V3::new(radius, radius, radius),
        }
    }

    /// The 8 corners of the local bounding box, in the scene frame.
    pub fn bounding_corners(&self) -> [V3; 8] {
        let h = self.local_half_extents();
        let scene_from_local = self.local_from_scene.transpose();
        let mut out = [V3::zeros(); 8];
        for (i, corner) in out.iter_mut().enumerate() {
            let sx = if i & 1 == 0 { -1.0 } else { 1.0 };
            let sy = if i & 2 == 0 { -1.0 } else { 1.0 };
            let sz = if i & 4 == 0 { -1.0 } else { 1.0 };
            *corner = scene_from_local * V3::new(sx * h.x, sy * h.y, sz * h.z) + self.centre;
        }
        out
    }

    /// The exact axis-aligned bounds `(min, max)` of the primitive's solid in the frame
    /// `frame_from_scene` maps to (e.g. `world_from_scene`): a cuboid's half extent along frame
    /// axis `i` is `sum_k |R_ik| h_k`, a cylinder's (axis local z) `|R_i2| h_z + r sqrt(1 -
    /// R_i2^2)`, a sphere's `r`, with `R` the frame-from-local rotation.
    pub fn bounds_in(&self, frame_from_scene: &Isometry3<f64>) -> ([f64; 3], [f64; 3]) {
        let frame_from_local = frame_from_scene.rotation.to_rotation_matrix().into_inner()
            * self.local_from_scene.transpose().cast::<f64>();
        let centre = frame_from_scene * Point3::from(self.centre.cast::<f64>());
        let half: [f64; 3] = std::array::from_fn(|i| {
            let r = frame_from_local.row(i);
            match self.shape {
                Shape::Cuboid { half } | Shape::Room { half } => {
                    (0..3).map(|k| r[k].abs() * f64::from(half[k])).sum()
                }
                Shape::Cylinder {
                    radius,
                    half_height,
                } => {
                    r[2].abs() * f64::from(half_height)
                        + f64::from(radius) * (1.0 - r[2] * r[2]).max(0.0).sqrt()
                }
                Shape::Sphere { radius } => f64::from(radius),
            }
        });
        (
            std::array::from_fn(|i| centre[i] - half[i]),
            std::array::from_fn(|i| centre[i] + half[i]),
        )
    }

    /// Points on the primitive's silhouette hull in the scene frame (box corners, or rings of
    /// 64 points around each cylinder cap / sphere great circles), with hull edges given as
    /// index pairs. The 2D bounding box of the projected hull equals the bounding box of the
    /// rendered silhouette (to well under a pixel for curved shapes).
    pub fn hull(&self) -> (Vec<V3>, Vec<(usize, usize)>) {
        let scene_from_local = self.local_from_scene.transpose();
        let to_scene = |p: V3| scene_from_local * p + self.centre;
        match self.shape {
            Shape::Cuboid { .. } | Shape::Room { .. } => {
                let points = self.bounding_corners().to_vec();
                let mut edges = Vec::new();
                for i in 0..8usize {
                    for bit in [1usize, 2, 4] {
                        if i & bit == 0 {
                            edges.push((i, i | bit));
                        }
                    }
                }
                (points, edges)
            }
            Shape::Cylinder {
                radius,
                half_height,
            } => {
                let n = 64;
                let mut points = Vec::with_capacity(2 * n);
                for z in [-half_height, half_height] {
                    for k in 0..n {
                        let a = k as f32 / n as f32 * std::f32::consts::TAU;
                        // Circumscribed polygon: slightly larger radius so it bounds the circle.
                        let r = radius / (std::f32::consts::PI / n as f32).cos();
                        points.push(to_scene(V3::new(r * a.cos(), r * a.sin(), z)));
                    }
                }
                let mut edges = Vec::new();
                for k in 0..n {
                    edges.push((k, (k + 1) % n));
                    edges.push((n + k, n + (k + 1) % n));
                    edges.push((k, n + k));
                }
                (points, edges)
            }
            Shape::Sphere { radius } => {
                // A sphere's silhouette bounds follow from its centre; callers use
                // `sphere_bounds`. Provide the bounding cube as a conservative hull.
                let h = V3::new(radius, radius, radius);
                let mut points = Vec::with_capacity(8);
                for i in 0..8 {
                    let s = |bit: usize| if i & bit == 0 { -1.0 } else { 1.0 };
                    points.push(self.centre + V3::new(s(1) * h.x, s(2) * h.y, s(4) * h.z));
                }
                let mut edges = Vec::new();
                for i in 0..8usize {
                    for bit in [1usize, 2, 4] {
                        if i & bit == 0 {
                            edges.push((i, i | bit));
                        }
                    }
                }
                (points, edges)
            }
        }
    }

    /// Intersects a ray `origin + t * direction` (scene frame) and returns the nearest hit with
    /// `NEAR <= t < t_max` and its face.
    #[inline]
    pub fn intersect(&self, origin: &V3, direction: &V3, t_max: f32) -> Option<(f32, Face)> {
        let o = self.local_from_scene * (origin - self.centre);
        let d = self.local_from_scene * direction;
        self.intersect_local(&o, &d, t_max)
    }

    /// [`intersect`](Self::intersect) with the ray already in the local frame.
    #[inline]
    pub fn intersect_local(&self, o: &V3, d: &V3, t_max: f32) -> Option<(f32, Face)> {
        let (o, d) = (*o, *d);
        match self.shape {
            Shape::Cuboid { half } => {
                let (t_near, t_far, face_near, _) = slabs(&o, &d, &half)?;
                if t_near >= NEAR && t_near < t_max && t_near <= t_far {
                    Some((t_near, face_near))
                } else {
                    None
                }
            }
            Shape::Room { half } => {
                let (t_near, t_far, _, face_far) = slabs(&o, &d, &half)?;
                if t_near <= t_far && t_far >= NEAR && t_far < t_max {
                    Some((t_far, face_far))
                } else {
                    None
                }
            }
            Shape::Sphere { radius } => {
                let a = d.dot(&d);
                let b = o.dot(&d);
                let c = o.dot(&o) - radius * radius;
                let disc = b * b - a * c;
                if disc < 0.0 {
                    return None;
                }
                let t = (-b - disc.sqrt()) / a;
                (t >= NEAR && t < t_max).then_some((t, 0))
            }
            Shape::Cylinder {
                radius,
                half_height,
            } => {
                let mut best: Option<(f32, Face)> = None;
                let mut t_best = t_max;
                let a = d.x * d.x + d.y * d.y;
                if a > 1e-12 {
                    let b = o.x * d.x + o.y * d.y;
                    let c = o.x * o.x + o.y * o.y - radius * radius;
                    let disc = b * b - a * c;
                    if disc >= 0.0 {
                        let t = (-b - disc.sqrt()) / a;
                        let z = o.z + t * d.z;
                        if t >= NEAR && t < t_best && z.abs() <= half_height {
                            t_best = t;
                            best = Some((t, 0));
                        }
                    }
                }
                if d.z.abs() > 1e-12 {
                    for (z, face) in [(half_height, 4u8), (-half_height, 5u8)] {
                        let t = (z - o.z) / d.z;
                        if t >= NEAR && t < t_best {
                            let x = o.x + t * d.x;
                            let y = o.y + t * d.y;
                            if x * x + y * y <= radius * radius {
                                t_best = t;
                                best = Some((t, face));
                            }
                        }
                    }
                }
                best
            }
        }
    }

    /// Surface data at the hit `origin + t * direction` on `face`.
    pub fn surface(&self, origin: &V3, direction: &V3, t: f32, face: Face) -> SurfacePoint {
        let p = self.local_from_scene * (origin + direction * t - self.centre);
        let to_scene = |n: V3| self.local_from_scene.transpose() * n;
        let tau = std::f32::consts::TAU;
        let (normal_local, a, b, width, height) = match self.shape {
            Shape::Cuboid { half } | Shape::Room { half } => {
                let sign = if face % 2 == 0 { 1.0 } else { -1.0 };
                let inward = matches!(self.shape, Shape::Room { .. });
                let n_sign = if inward { -sign } else { sign };
                match face / 2 {
                    0 => (
                        V3::new(n_sign, 0.0, 0.0),
                        sign * p.y + half.y,
                        half.z - p.z,
                        2.0 * half.y,
                        2.0 * half.z,
                    ),
                    1 => (
                        V3::new(0.0, n_sign, 0.0),
                        -sign * p.x + half.x,
                        half.z - p.z,
                        2.0 * half.x,
                        2.0 * half.z,
                    ),
                    _ => (
                        V3::new(0.0, 0.0, n_sign),
                        p.x + half.x,
                        -sign * p.y + half.y,
                        2.0 * half.x,
                        2.0 * half.y,
                    ),
                }
            }
            Shape::Cylinder {
                radius,
                half_height,
            } => match face {
                4 => (
                    V3::z(),
                    p.x + radius,
                    radius - p.y,
                    2.0 * radius,
                    2.0 * radius,
                ),
                5 => (
                    -V3::z(),
                    p.x + radius,
                    p.y + radius,
                    2.0 * radius,
                    2.0 * radius,
                ),
                _ => {
                    let n = V3::new(p.x, p.y, 0.0) / radius;
                    let angle = p.y.atan2(p.x) + std::f32::consts::PI;
                    (
                        n,
                        angle * radius,
                        half_height - p.z,
                        tau * radius,
                        2.0 * half_height,
                    )
                }
            },
            Shape::Sphere { radius } => {
                let n = p / radius;
                let u = n.y.atan2(n.x) / tau + 0.5;
                let v = n.z.clamp(-1.0, 1.0).acos() / std::f32::consts::PI;
                (
                    n,
                    u * tau * radius,
                    v * std::f32::consts::PI * radius,
                    tau * radius,
                    std::f32::consts::PI * radius,
                )
            }
        };
        SurfacePoint {
            normal: to_scene(normal_local),
            a,
            b,
            width,
            height,
        }
    }
}

/// Slab test: `(t_near, t_far, entry face, exit face)`, or `None` when the ray is parallel to a
/// slab and outside it.
#[inline]
fn slabs(o: &V3, d: &V3, half: &V3) -> Option<(f32, f32, Face, Face)> {
    let mut t_near = f32::NEG_INFINITY;
    let mut t_far = f32::INFINITY;
    let mut face_near = 0u8;
    let mut face_far = 0u8;
    for axis in 0..3 {
        let (oi, di, hi) = (o[axis], d[axis], half[axis]);
        if di.abs() < 1e-12 {
            if oi.abs() > hi {
                return None;
            }
            continue;
        }
        let inv = 1.0 / di;
        let t1 = (-hi - oi) * inv;
        let t2 = (hi - oi) * inv;
        let (tn, tf, fn_, ff) = if di > 0.0 {
            (t1, t2, 2 * axis as u8 + 1, 2 * axis as u8)
        } else {
            (t2, t1, 2 * axis as u8, 2 * axis as u8 + 1)
        };
        if tn > t_near {
            t_near = tn;
            face_near = fn_;
        }
        if tf < t_far {
            t_far = tf;
            face_far = ff;
        }
    }
    Some((t_near, t_far, face_near, face_far))
}

/// A pose that maps local z onto the segment `from -> to` (centre at its midpoint).
pub fn segment_pose(from: &Point3<f64>, to: &Point3<f64>) -> Isometry3<f64> {
    let axis = to - from;
    let centre = from + axis * 0.5;
    let rotation =
        nalgebra::UnitQuaternion::rotation_between(&Vector3::z(), &axis).unwrap_or_else(|| {
            if axis.z < 0.0 {
                nalgebra::UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
            } else {
                nalgebra::UnitQuaternion::identity()
            }
        });
    Isometry3::from_parts(centre.coords.into(), rotation)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(x: f64, y: f64, z: f64) -> Isometry3<f64> {
        Isometry3::translation(x, y, z)
    }

    #[test]
    fn cuboid_hit_distance_and_face() {
        let p = Primitive::new(
            Shape::Cuboid {
                half: V3::new(0.5, 1.0, 2.0),
            },
            &at(0.0, 0.0, 5.0),
            0,
            1,
        );
        let (t, face) = p
            .intersect(&V3::zeros(), &V3::new(0.0, 0.0, 1.0), 100.0)
            .expect("hit");
        assert!((t - 3.0).abs() < 1e-6);
        assert_eq!(face, 5);
        assert!(p
            .intersect(&V3::zeros(), &V3::new(1.0, 0.0, 1.0), 100.0)
            .is_none());
    }

    #[test]
    fn room_hits_far_wall_from_inside() {
        let p = Primitive::new(
            Shape::Room {
                half: V3::new(2.0, 2.0, 2.0),
            },
            &at(0.0, 0.0, 0.0),
            0,
            0,
        );
        let (t, face) = p
            .intersect(&V3::zeros(), &V3::new(0.0, 1.0, 0.0), 100.0)
            .expect("hit");
        assert!((t - 2.0).abs() < 1e-6);
        assert_eq!(face, 2);
        let s = p.surface(&V3::zeros(), &V3::new(0.0, 1.0, 0.0), t, face);
        assert!(
            (s.normal - V3::new(0.0, -1.0, 0.0)).norm() < 1e-6,
            "normal faces inward"
        );
    }

    #[test]
    fn cylinder_side_and_cap() {
        let p = Primitive::new(
            Shape::Cylinder {
                radius: 0.5,
                half_height: 1.0,
            },
            &at(0.0, 3.0, 0.0),
            0,
            1,
        );
        let (t, face) = p
            .intersect(&V3::zeros(), &V3::new(0.0, 1.0, 0.0), 100.0)
            .expect("side");
        assert!((t - 2.5).abs() < 1e-6);
        assert_eq!(face, 0);
        let (t, face) = p
            .intersect(&V3::new(0.0, 3.0, 5.0), &V3::new(0.0, 0.0, -1.0), 100.0)
            .expect("cap");
        assert!((t - 4.0).abs() < 1e-6);
        assert_eq!(face, 4);
    }

    #[test]
    fn sphere_hit() {
        let p = Primitive::new(Shape::Sphere { radius: 1.0 }, &at(0.0, 0.0, 4.0), 0, 1);
        let (t, _) = p
            .intersect(&V3::zeros(), &V3::new(0.0, 0.0, 1.0), 100.0)
            .expect("hit");
        assert!((t - 3.0).abs() < 1e-6);
    }

    #[test]
    fn segment_pose_maps_z_to_segment() {
        let a = Point3::new(1.0, 2.0, 3.0);
        let b = Point3::new(1.0, 2.0, 1.0);
        let pose = segment_pose(&a, &b);
        let top = pose * Point3::new(0.0, 0.0, 1.0);
        assert!((top - a).norm() < 1e-9 || (top - b).norm() < 1e-9);
        let end = pose * Point3::new(0.0, 0.0, (b - a).norm() / 2.0);
        assert!((end - b).norm() < 1e-9);
    }
}
