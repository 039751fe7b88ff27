//! The ray caster: one ray per pixel through the (undistorted) pixel centre, nearest hit over
//! the primitives binned to the pixel's screen tile, textured with trilinear mip-mapping and
//! lit by a fixed scene light (so static surfaces keep their colour as the camera moves).
//! Silhouette edges get 4x supersampled colour; depth and labels stay those of the pixel centre.

use nalgebra::{Isometry3, Point2};
use rayon::prelude::*;
use sg_geometry::PinholeCamera;

use crate::shapes::{Primitive, V3};
use crate::texture::Texture;

/// How a material maps its texture onto a face.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mapping {
    /// The texture repeats every `metres` along both face directions.
    Tiled {
        /// Surface length of one repeat.
        metres: f32,
    },
    /// The texture is stretched once over the whole face (posters, screens, heads).
    Stretched,
}

/// A surface material: a texture, its mapping and a colour multiplier.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Material {
    /// Index into the texture list.
    pub texture: usize,
    /// Texture mapping.
    pub mapping: Mapping,
    /// Colour multiplier (RGB).
    pub tint: [f32; 3],
}

/// Textures and the materials that use them.
#[derive(Debug, Clone, Default)]
pub struct MaterialLibrary {
    /// Textures.
    pub textures: Vec<Texture>,
    /// Materials, indexed by [`Primitive::materials`].
    pub materials: Vec<Material>,
}

impl MaterialLibrary {
    /// Adds a texture and returns its index.
    pub fn add_texture(&mut self, texture: Texture) -> usize {
        self.textures.push(texture);
        self.textures.len() - 1
    }

    /// Adds a material and returns its index.
    pub fn add_material(&mut self, material: Material) -> u16 {
        self.materials.push(material);
        u16::try_from(self.materials.len() - 1).unwrap_or(u16::MAX)
    }
}

/// One rendered view.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderedFrame {
    /// Image width.
    pub width: usize,
    /// Image height.
    pub height: usize,
    /// RGB8, row-major.
    pub rgb: Vec<u8>,
    /// Depth along the optical axis in metres, 0 where no surface was hit.
    pub depth: Vec<f32>,
    /// Label of the nearest surface's object (0 = unlabelled or nothing).
    pub label: Vec<u16>,
    /// True where no primitive was hit (pixels left for a background image).
    pub empty: Vec<bool>,
}

const TILE: usize = 16;

/// Per-pixel rays and screen tiles of a camera; renders primitive lists from camera poses.
#[derive(Debug, Clone)]
pub struct Renderer {
    camera: PinholeCamera,
    width: usize,
    height: usize,
    /// Normalised undistorted ray `(x/z, y/z)` per pixel centre.
    rays: Vec<[f32; 2]>,
    tiles_x: usize,
    tiles_y: usize,
    /// Per tile: `[min x, min y, max x, max y]` of its pixels' normalised rays.
    tile_bounds: Vec<[f32; 4]>,
    light: V3,
    /// Supersample silhouette edges.
    pub edge_antialiasing: bool,
}

impl Renderer {
    /// A renderer for `camera`. Rays go through the pixel centres at integer pixel coordinates
    /// (OpenCV convention); for a distorted camera each pixel is undistorted first, so the
    /// rendering lines up with the camera's raw (distorted) images.
    pub fn new(camera: PinholeCamera) -> Self {
        let (width, height) = (camera.width as usize, camera.height as usize);
        let mut rays = Vec::with_capacity(width * height);
        for v in 0..height {
            for u in 0..width {
                let p = camera.undistort_pixel(&Point2::new(u as f64, v as f64));
                rays.push([
                    ((p.x - camera.cx) / camera.fx) as f32,
                    ((p.y - camera.cy) / camera.fy) as f32,
                ]);
            }
        }
        let tiles_x = width.div_ceil(TILE);
        let tiles_y = height.div_ceil(TILE);
        let mut tile_bounds = vec![
            [
                f32::INFINITY,
                f32::INFINITY,
                f32::NEG_INFINITY,
                f32::NEG_INFINITY
            ];
            tiles_x * tiles_y
        ];
        // Pad by half a pixel so that supersamples stay inside their tile's bounds.
        let pad_x = (0.5 / camera.fx) as f32;
        let pad_y = (0.5 / camera.fy) as f32;
        for v in 0..height {
            for u in 0..width {
                let r = rays[v * width + u];
                let b = &mut tile_bounds[(v / TILE) * tiles_x + u / TILE];
                b[0] = b[0].min(r[0] - pad_x);
                b[1] = b[1].min(r[1] - pad_y);
                b[2] = b[2].max(r[0] + pad_x);
                b[3] = b[3].max(r[1] + pad_y);
            }
        }
        Self {
            camera,
            width,
            height,
            rays,
            tiles_x,
            tiles_y,
            tile_bounds,
            light: V3::new(0.35, -0.55, 0.76).normalize(),
            edge_antialiasing: true,
        }
    }

    /// The camera.
    pub fn camera(&self) -> &PinholeCamera {
        &self.camera
    }

    /// Assigns primitives to the screen tiles their bounding boxes may cover.
    fn bin(&self, primitives: &[Primitive], scene_from_camera: &Isometry3<f64>) -> Vec<Vec<u16>> {
        let camera_from_scene = scene_from_camera.inverse();
        let r = camera_from_scene
            .rotation
            .to_rotation_matrix()
            .matrix()
            .cast::<f32>();
        let t = camera_from_scene.translation.vector.cast::<f32>();
        let mut tiles = vec![Vec::new(); self.tiles_x * self.tiles_y];
        for (index, primitive) in primitives.iter().enumerate() {
            let Ok(index) = u16::try_from(index) else {
                break;
            };
            let mut rect = [
                f32::INFINITY,
                f32::INFINITY,
                f32::NEG_INFINITY,
                f32::NEG_INFINITY,
            ];
            let mut behind = 0;
            let mut straddles = matches!(primitive.shape, crate::shapes::Shape::Room { .. });
            for corner in primitive.bounding_corners() {
                let c = r * corner + t;
                if c.z <= 1e-3 {
                    behind += 1;
                    straddles = true;
                    continue;
                }
                let (x, y) = (c.x / c.z, c.y / c.z);
                rect = [
                    rect[0].min(x),
                    rect[1].min(y),
                    rect[2].max(x),
                    rect[3].max(y),
                ];
            }
            if behind == 8 && !matches!(primitive.shape, crate::shapes::Shape::Room { .. }) {
                continue;
            }
            for (tile, bounds) in tiles.iter_mut().zip(&self.tile_bounds) {
                let overlaps = straddles
                    || (rect[0] <= bounds[2]
                        && rect[2] >= bounds[0]
                        && rect[1] <= bounds[3]
                        && rect[3] >= bounds[1]);
                if overlaps {
                    tile.push(index);
                }
            }
        }
        tiles
    }

    /// Renders `primitives` seen from `scene_from_camera` (camera frame x right, y down,
    /// z forward).
    pub fn render(
        &self,
        primitives: &[Primitive],
        library: &MaterialLibrary,
        scene_from_camera: &Isometry3<f64>,
    ) -> RenderedFrame {
        let tiles = self.bin(primitives, scene_from_camera);
        let rotation = scene_from_camera
            .rotation
            .to_rotation_matrix()
            .matrix()
            .cast::<f32>();
        let origin: V3 = scene_from_camera.translation.vector.cast::<f32>();
        let (w, h) = (self.width, self.height);
        let mut frame = RenderedFrame {
            width: w,
            height: h,
            rgb: vec![0; w * h * 3],
            depth: vec![0.0; w * h],
            label: vec![0; w * h],
            empty: vec![true; w * h],
        };
        let mut hit_index = vec![u16::MAX; w * h];
        let focal = (0.5 * (self.camera.fx + self.camera.fy)) as f32;
        // Per primitive: the camera centre in its local frame and the map from camera-frame ray
        // directions to local directions (rotations keep the ray parameter = depth).
        let prepared: Vec<(V3, nalgebra::Matrix3<f32>)> = primitives
            .iter()
            .map(|p| {
                (
                    p.local_from_scene * (origin - p.centre),
                    p.local_from_scene * rotation,
                )
            })
            .collect();
        let shade_ctx = ShadeContext {
            primitives,
            prepared: &prepared,
            library,
            origin,
            light: self.light,
            focal,
        };
        frame
            .rgb
            .par_chunks_mut(w * 3)
            .zip(frame.depth.par_chunks_mut(w))
            .zip(frame.label.par_chunks_mut(w))
            .zip(frame.empty.par_chunks_mut(w))
            .zip(hit_index.par_chunks_mut(w))
            .enumerate()
            .for_each(
                |(v, ((((rgb_row, depth_row), label_row), empty_row), hit_row))| {
                    let tile_row = v / TILE;
                    for u in 0..w {
                        let candidates = &tiles[tile_row * self.tiles_x + u / TILE];
                        let ray = self.rays[v * w + u];
                        let ray_camera = V3::new(ray[0], ray[1], 1.0);
                        if let Some((index, t, face)) =
                            nearest(primitives, &prepared, candidates, &ray_camera)
                        {
                            let direction = rotation * ray_camera;
                            let colour = shade_ctx.shade(index, &direction, t, face);
                            rgb_row[3 * u..3 * u + 3].copy_from_slice(&to_u8(colour));
                            depth_row[u] = t;
                            label_row[u] = primitives[usize::from(index)].label;
                            empty_row[u] = false;
                            hit_row[u] = index;
                        }
                    }
                },
            );
        if self.edge_antialiasing {
            self.antialias_edges(&mut frame, &hit_index, &tiles, &rotation, &shade_ctx);
        }
        frame
    }

    /// Re-shades pixels whose right or lower neighbour shows another primitive with the mean of
    /// 4 rotated-grid subsamples (empty subsamples keep the centre colour).
    fn antialias_edges(
        &self,
        frame: &mut RenderedFrame,
        hit_index: &[u16],
        tiles: &[Vec<u16>],
        rotation: &nalgebra::Matrix3<f32>,
        ctx: &ShadeContext<'_>,
    ) {
        let (w, h) = (self.width, self.height);
        let is_edge = |u: usize, v: usize| {
            let here = hit_index[v * w + u];
            (u + 1 < w && hit_index[v * w + u + 1] != here)
                || (v + 1 < h && hit_index[(v + 1) * w + u] != here)
                || (u > 0 && hit_index[v * w + u - 1] != here)
                || (v > 0 && hit_index[(v - 1) * w + u] != here)
        };
        let (sx, sy) = ((1.0 / self.camera.fx) as f32, (1.0 / self.camera.fy) as f32);
        let offsets = [
            (-0.125f32, -0.375f32),
            (0.375, -0.125),
            (0.125, 0.375),
            (-0.375, 0.125),
        ];
        frame
            .rgb
            .par_chunks_mut(w * 3)
            .enumerate()
            .for_each(|(v, rgb_row)| {
                for u in 0..w {
                    if !is_edge(u, v) {
                        continue;
                    }
                    let candidates = &tiles[(v / TILE) * self.tiles_x + u / TILE];
                    let ray = self.rays[v * w + u];
                    let centre = [
                        f32::from(rgb_row[3 * u]) / 255.0,
                        f32::from(rgb_row[3 * u + 1]) / 255.0,
                        f32::from(rgb_row[3 * u + 2]) / 255.0,
                    ];
                    let mut sum = [0.0f32; 3];
                    for (ox, oy) in offsets {
                        // Local linearisation of the (possibly distorted) ray map around the centre.
                        let ray_camera = V3::new(ray[0] + ox * sx, ray[1] + oy * sy, 1.0);
                        let c = match nearest(ctx.primitives, ctx.prepared, candidates, &ray_camera)
                        {
                            Some((index, t, face)) => {
                                ctx.shade(index, &(rotation * ray_camera), t, face)
                            }
                            None => centre,
                        };
                        for k in 0..3 {
                            sum[k] += c[k] * 0.25;
                        }
                    }
                    rgb_row[3 * u..3 * u + 3].copy_from_slice(&to_u8(sum));
                }
            });
    }
}

#[inline]
fn to_u8(c: [f32; 3]) -> [u8; 3] {
    [
        (c[0] * 255.0 + 0.5).clamp(0.0, 255.0) as u8,
        (c[1] * 255.0 + 0.5).clamp(0.0, 255.0) as u8,
        (c[2] * 255.0 + 0.5).clamp(0.0, 255.0) as u8,
    ]
}

#[inline]
fn nearest(
    primitives: &[Primitive],
    prepared: &[(V3, nalgebra::Matrix3<f32>)],
    candidates: &[u16],
    ray_camera: &V3,
) -> Option<(u16, f32, u8)> {
    let mut best_t = f32::INFINITY;
    let mut best = None;
    for &index in candidates {
        let i = usize::from(index);
        let (o, m) = &prepared[i];
        let d = m * ray_camera;
        if let Some((t, face)) = primitives[i].intersect_local(o, &d, best_t) {
            best_t = t;
            best = Some((index, t, face));
        }
    }
    best
}

struct ShadeContext<'a> {
    primitives: &'a [Primitive],
    prepared: &'a [(V3, nalgebra::Matrix3<f32>)],
    library: &'a MaterialLibrary,
    origin: V3,
    light: V3,
    focal: f32,
}

impl ShadeContext<'_> {
    #[inline]
    fn shade(&self, index: u16, direction: &V3, t: f32, face: u8) -> [f32; 3] {
        let primitive = &self.primitives[usize::from(index)];
        let surface = primitive.surface(&self.origin, direction, t, face);
        let Some(material) = self
            .library
            .materials
            .get(usize::from(primitive.materials[usize::from(face)]))
        else {
            return [1.0, 0.0, 1.0];
        };
        let Some(texture) = self.library.textures.get(material.texture) else {
            return [1.0, 0.0, 1.0];
        };
        let length = direction.norm();
        let cos = (surface.normal.dot(direction) / length).abs().max(0.3);
        let pixel_size = t * length / self.focal / cos.sqrt();
        let (u, v, footprint) = match material.mapping {
            Mapping::Tiled { metres } => (
                (surface.a + primitive.uv_offset[0]) / metres,
                (surface.b + primitive.uv_offset[1]) / metres,
                pixel_size / metres,
            ),
            Mapping::Stretched => (
                surface.a / surface.width.max(1e-6),
                surface.b / surface.height.max(1e-6),
                pixel_size / surface.width.max(surface.height).max(1e-6),
            ),
        };
        let albedo = texture.sample(u, v, footprint);
        let lambert = surface.normal.dot(&self.light).max(0.0);
        let light = 0.62 + 0.38 * lambert;
        [
            albedo[0] * material.tint[0] * light,
            albedo[1] * material.tint[1] * light,
            albedo[2] * material.tint[2] * light,
        ]
    }
}
