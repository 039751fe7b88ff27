//! The furnished room: textured walls, floor and ceiling, labelled static objects of PASCAL VOC
//! classes built from boxes and cylinders, unlabelled clutter, and optional posters read from
//! image files.
//!
//! Scene frame: metres, z up, floor at z = 0; the room spans x in [-3, 3], y in [-3, 3],
//! z in [0, 2.8]; the desk stands near the back wall (y = +3) at about (0, 1.6).

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::error::Result;
use crate::photo::PhotoCache;
use crate::render::{Mapping, Material, MaterialLibrary};
use crate::shapes::{Primitive, Shape, V3};
use crate::surfaces::SurfaceMaterials;
use crate::texture::{Pattern, Texture, TextureBuilder};

/// A labelled static object: its class, instance id and exact oriented 3D box.
#[derive(Debug, Clone, PartialEq)]
pub struct StaticObject {
    /// PASCAL VOC class name.
    pub class: String,
    /// Instance id (also the render label of its primitives).
    pub instance_id: u32,
    /// Pose of the box centre in the scene frame (box axes = object axes).
    pub scene_from_box: Isometry3<f64>,
    /// Full box size along the box axes (metres).
    pub size: Vector3<f64>,
    /// Indices of the object's primitives in [`Room::primitives`].
    pub primitives: Vec<usize>,
}

/// The static part of a synthetic scene.
#[derive(Debug, Clone)]
pub struct Room {
    /// Textures and materials of the room and everything in it (people add theirs).
    pub library: MaterialLibrary,
    /// All static primitives (room shell, furniture, clutter).
    pub primitives: Vec<Primitive>,
    /// Labelled objects.
    pub objects: Vec<StaticObject>,
    /// Seats people can sit on: (position of the seat centre on the floor plane, seat height,
    /// yaw the sitter faces).
    pub seats: Vec<([f64; 2], f64, f64)>,
}

/// Material indices of the standard palette.
struct Palette {
    walls: [u16; 4],
    floor: u16,
    ceiling: u16,
    wood: u16,
    dark_wood: u16,
    fabric: u16,
    chair: u16,
    metal: u16,
    screen: u16,
    glass: u16,
    label: u16,
    pot: u16,
    foliage: u16,
    books: Vec<u16>,
    rug: u16,
    posters: Vec<u16>,
    whiteboard: u16,
}

/// One part of an object: shape, pose in the object frame, material, and an optional
/// `(face, material)` override.
type Part = (Shape, Isometry3<f64>, u16, Option<(u8, u16)>);

/// Collects one object's parts in the object frame (origin on the floor under its centre,
/// z up), then places them with one pose and computes the exact box.
struct ObjectParts {
    parts: Vec<Part>,
}

impl ObjectParts {
    fn new() -> Self {
        Self { parts: Vec::new() }
    }

    fn cuboid(&mut self, centre: [f64; 3], size: [f64; 3], material: u16) -> &mut Self {
        let half = V3::new(size[0] as f32, size[1] as f32, size[2] as f32) * 0.5;
        self.parts.push((
            Shape::Cuboid { half },
            Isometry3::translation(centre[0], centre[1], centre[2]),
            material,
            None,
        ));
        self
    }

    fn cuboid_with_face(
        &mut self,
        centre: [f64; 3],
        size: [f64; 3],
        material: u16,
        face: u8,
        face_material: u16,
    ) -> &mut Self {
        self.cuboid(centre, size, material);
        if let Some(last) = self.parts.last_mut() {
            last.3 = Some((face, face_material));
        }
        self
    }

    fn cylinder(&mut self, centre: [f64; 3], radius: f64, height: f64, material: u16) -> &mut Self {
        self.parts.push((
            Shape::Cylinder {
                radius: radius as f32,
                half_height: (height / 2.0) as f32,
            },
            Isometry3::translation(centre[0], centre[1], centre[2]),
            material,
            None,
        ));
        self
    }

    fn sphere(&mut self, centre: [f64; 3], radius: f64, material: u16) -> &mut Self {
        self.parts.push((
            Shape::Sphere {
                radius: radius as f32,
            },
            Isometry3::translation(centre[0], centre[1], centre[2]),
            material,
            None,
        ));
        self
    }

    /// Axis-aligned bounds of all parts in the object frame.
    fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for (shape, pose, _, _) in &self.parts {
            let h = match *shape {
                Shape::Cuboid { half } | Shape::Room { half } => half.cast::<f64>(),
                Shape::Cylinder {
                    radius,
                    half_height,
                } => Vector3::new(f64::from(radius), f64::from(radius), f64::from(half_height)),
                Shape::Sphere { radius } => Vector3::repeat(f64::from(radius)),
            };
            let c = pose.translation.vector;
            for k in 0..3 {
                lo[k] = lo[k].min(c[k] - h[k]);
                hi[k] = hi[k].max(c[k] + h[k]);
            }
        }
        (lo, hi)
    }
}

fn yaw_pose(x: f64, y: f64, z: f64, yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
    )
}

/// Options of the room builder.
#[derive(Debug, Clone, Default)]
pub struct RoomOptions {
    /// Image files used as posters on the walls (missing or unreadable files are skipped and
    /// counted in [`Room`]-building's return value); procedural posters fill the remaining
    /// frames.
    pub poster_images: Vec<PathBuf>,
    /// Put the two desk chairs (the seats) in front of the desk instead of behind it.
    pub chairs_in_front: bool,
}

impl Room {
    /// Builds the furnished room. All colours and texture details derive from `seed`.
    /// Returns the room and the number of poster images that could not be read (they are
    /// replaced by procedural posters).
    pub fn build(seed: u64, options: &RoomOptions) -> Result<(Self, usize)> {
        Self::build_with_photos(seed, options, &mut PhotoCache::default())
    }

    /// [`build`](Self::build) with surfaces and posters from real photos read through `photos`
    /// (see [`crate::surfaces`]; materials whose photo is missing stay procedural). Photo
    /// posters come before `options.poster_images` and the procedural ones.
    pub fn build_with_photos(
        seed: u64,
        options: &RoomOptions,
        photos: &mut PhotoCache,
    ) -> Result<(Self, usize)> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_0000_7007);
        // Procedural textures are specified first and built in parallel (each from its own
        // seed, so the result does not depend on scheduling); material i uses texture i.
        let mut specs: Vec<(Pattern, [f32; 3], usize, Mapping, u64)> = Vec::new();
        let mut texture_seed = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15);
        let mut add = |pattern: Pattern, base: [f32; 3], size: usize, mapping: Mapping| -> u16 {
            texture_seed = texture_seed.wrapping_add(0x632b_e59b_d9b4_e019);
            specs.push((pattern, base, size, mapping, texture_seed));
            u16::try_from(specs.len() - 1).unwrap_or(u16::MAX)
        };
        let tiled = |metres: f32| Mapping::Tiled { metres };
        let wall_colours = [
            [0.78, 0.74, 0.62],
            [0.62, 0.70, 0.76],
            [0.80, 0.68, 0.58],
            [0.66, 0.74, 0.62],
        ];
        let mut walls = [0u16; 4];
        for (wall, colour) in walls.iter_mut().zip(wall_colours) {
            *wall = add(Pattern::Plaster, colour, 512, tiled(1.6));
        }
        let floor = add(Pattern::Planks, [0.55, 0.38, 0.22], 512, tiled(1.8));
        let ceiling = add(Pattern::Tiles, [0.85, 0.85, 0.82], 512, tiled(2.4));
        let wood = add(Pattern::Planks, [0.62, 0.45, 0.28], 256, tiled(0.9));
        let dark_wood = add(Pattern::Planks, [0.35, 0.22, 0.14], 256, tiled(0.8));
        let fabric = add(Pattern::Fabric, [0.25, 0.35, 0.55], 256, tiled(0.6));
        let chair = add(Pattern::Fabric, [0.55, 0.15, 0.12], 256, tiled(0.4));
        let metal = add(Pattern::Metal, [0.55, 0.56, 0.58], 256, tiled(0.5));
        let screen = add(Pattern::Screen, [0.2, 0.3, 0.5], 512, Mapping::Stretched);
        let glass = add(Pattern::Confetti, [0.2, 0.5, 0.3], 256, tiled(0.12));
        let label = add(Pattern::Poster, [0.9, 0.8, 0.2], 256, Mapping::Stretched);
        let pot = add(Pattern::Tiles, [0.7, 0.35, 0.2], 256, tiled(0.3));
        let foliage = add(Pattern::Foliage, [0.2, 0.45, 0.15], 256, tiled(0.35));
        let book_colours = [
            [0.6, 0.15, 0.1],
            [0.1, 0.3, 0.6],
            [0.15, 0.5, 0.2],
            [0.7, 0.6, 0.1],
            [0.4, 0.2, 0.5],
        ];
        let mut books = Vec::new();
        for base in book_colours {
            books.push(add(Pattern::Confetti, base, 256, tiled(0.35)));
        }
        let rug = add(Pattern::Confetti, [0.6, 0.25, 0.2], 512, tiled(1.2));
        let whiteboard = add(Pattern::Poster, [0.95, 0.95, 0.95], 512, Mapping::Stretched);
        let mut procedural_posters = Vec::new();
        for base in [
            [0.9, 0.3, 0.2],
            [0.2, 0.5, 0.9],
            [0.3, 0.8, 0.4],
            [0.9, 0.8, 0.2],
            [0.6, 0.3, 0.8],
        ] {
            procedural_posters.push(add(Pattern::Poster, base, 512, Mapping::Stretched));
        }
        let textures: Vec<Result<Texture>> = specs
            .par_iter()
            .map(|&(pattern, base, size, _, seed)| {
                TextureBuilder::new(size, seed).build(pattern, base)
            })
            .collect();
        let mut library = MaterialLibrary::default();
        for (texture, &(_, _, _, mapping, _)) in textures.into_iter().zip(&specs) {
            let texture = library.add_texture(texture?);
            library.add_material(Material {
                texture,
                mapping,
                tint: [1.0; 3],
            });
        }
        let real = SurfaceMaterials::load(photos, &mut library, &wall_colours, &book_colours)?;
        let mut posters = real.posters.clone();
        let mut unreadable = 0usize;
        for path in &options.poster_images {
            match Texture::from_image_file(path) {
                Ok(texture) => {
                    let texture = library.add_texture(texture);
                    posters.push(library.add_material(Material {
                        texture,
                        mapping: Mapping::Stretched,
                        tint: [1.0; 3],
                    }));
                }
                Err(_) => unreadable += 1,
            }
        }
        posters.extend(procedural_posters);
        let palette = Palette {
            walls: real.walls.unwrap_or(walls),
            floor: real.floor.unwrap_or(floor),
            ceiling,
            wood: real.wood.unwrap_or(wood),
            dark_wood: real.dark_wood.unwrap_or(dark_wood),
            fabric: real.fabric.unwrap_or(fabric),
            chair: real.chair.unwrap_or(chair),
            metal,
            screen,
            glass,
            label,
            pot,
            foliage,
            books: real.books.unwrap_or(books),
            rug: real.rug.unwrap_or(rug),
            posters,
            whiteboard,
        };
        let mut room = Room {
            library,
            primitives: Vec::new(),
            objects: Vec::new(),
            seats: Vec::new(),
        };
        room.furnish(&palette, options.chairs_in_front, &mut rng);
        Ok((room, unreadable))
    }

    /// Adds a labelled (or, with `class = None`, unlabelled) object built from `parts`, placed
    /// at `(x, y)` on the floor (or at height `z`) with heading `yaw`.
    fn place(
        &mut self,
        class: Option<&str>,
        parts: &ObjectParts,
        x: f64,
        y: f64,
        z: f64,
        yaw: f64,
        rng: &mut ChaCha8Rng,
    ) {
        let scene_from_object = yaw_pose(x, y, z, yaw);
        let label = match class {
            Some(_) => u16::try_from(self.objects.len() + 1).unwrap_or(u16::MAX),
            None => 0,
        };
        let first = self.primitives.len();
        for (shape, object_from_part, material, face) in &parts.parts {
            let mut primitive = Primitive::new(
                *shape,
                &(scene_from_object * object_from_part),
                *material,
                label,
            )
            .with_uv_offset([rng.random::<f32>() * 3.0, rng.random::<f32>() * 3.0]);
            if let Some((face, face_material)) = face {
                primitive = primitive.with_face_material(*face, *face_material);
            }
            self.primitives.push(primitive);
        }
        if let Some(class) = class {
            let (lo, hi) = parts.bounds();
            let centre = Vector3::new(
                (lo[0] + hi[0]) / 2.0,
                (lo[1] + hi[1]) / 2.0,
                (lo[2] + hi[2]) / 2.0,
            );
            let size = Vector3::new(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]);
            self.objects.push(StaticObject {
                class: class.to_string(),
                instance_id: u32::from(label),
                scene_from_box: scene_from_object
                    * Isometry3::translation(centre.x, centre.y, centre.z),
                size,
                primitives: (first..self.primitives.len()).collect(),
            });
        }
    }

    fn furnish(&mut self, p: &Palette, chairs_in_front: bool, rng: &mut ChaCha8Rng) {
        // Room shell: faces +x, -x, +y, -y walls, +z ceiling, -z floor.
        let shell = Primitive::new(
            Shape::Room {
                half: V3::new(3.0, 3.0, 1.4),
            },
            &Isometry3::translation(0.0, 0.0, 1.4),
            p.walls[0],
            0,
        )
        .with_face_material(1, p.walls[1])
        .with_face_material(2, p.walls[2])
        .with_face_material(3, p.walls[3])
        .with_face_material(4, p.ceiling)
        .with_face_material(5, p.floor);
        self.primitives.push(shell);

        // Desk (diningtable): the top covers the whole footprint and the legs are flush with its
        // corners, so the desk's silhouette is exactly its 3D box's.
        let mut desk = ObjectParts::new();
        desk.cuboid([0.0, 0.0, 0.74], [1.6, 0.8, 0.04], p.wood);
        for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
            desk.cuboid(
                [sx * 0.77, sy * 0.37, 0.36],
                [0.06, 0.06, 0.72],
                p.dark_wood,
            );
        }
        self.place(Some("diningtable"), &desk, 0.0, 1.6, 0.0, 0.0, rng);

        // Monitor on the desk, turned a little toward the room's centre.
        let mut monitor = ObjectParts::new();
        monitor.cuboid_with_face([0.0, 0.0, 0.34], [0.6, 0.05, 0.38], p.metal, 3, p.screen);
        monitor.cuboid([0.0, 0.02, 0.10], [0.05, 0.03, 0.20], p.metal);
        monitor.cuboid([0.0, 0.02, 0.01], [0.26, 0.20, 0.02], p.metal);
        self.place(Some("tvmonitor"), &monitor, 0.3, 1.8, 0.76, 0.15, rng);

        // Keyboard, books and a lamp on the desk (unlabelled clutter).
        let mut keyboard = ObjectParts::new();
        keyboard.cuboid([0.0, 0.0, 0.012], [0.44, 0.15, 0.024], p.books[4]);
        self.place(None, &keyboard, 0.25, 1.45, 0.76, 0.1, rng);
        let mut books = ObjectParts::new();
        let mut z = 0.0;
        for (i, &m) in p.books.iter().enumerate().take(4) {
            let h = 0.03 + 0.01 * i as f64;
            books.cuboid(
                [0.01 * i as f64, 0.0, z + h / 2.0],
                [0.26 - 0.02 * i as f64, 0.19, h],
                m,
            );
            z += h;
        }
        self.place(None, &books, -0.5, 1.75, 0.76, -0.3, rng);

        // Bottle on the desk.
        let mut bottle = ObjectParts::new();
        bottle.cylinder([0.0, 0.0, 0.11], 0.04, 0.22, p.glass);
        bottle.cylinder([0.0, 0.0, 0.255], 0.016, 0.07, p.label);
        self.place(Some("bottle"), &bottle, -0.2, 1.45, 0.76, 0.0, rng);

        // Two chairs behind the desk facing the room (-y), one beside the sofa.
        let chair_parts = |p: &Palette| {
            let mut chair = ObjectParts::new();
            chair.cuboid([0.0, 0.0, 0.45], [0.46, 0.46, 0.05], p.chair);
            chair.cuboid([0.0, 0.21, 0.72], [0.46, 0.04, 0.50], p.chair);
            for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
                chair.cylinder([sx * 0.205, sy * 0.205, 0.2125], 0.02, 0.425, p.metal);
            }
            chair
        };
        // Chair frame: back at +y; yaw 0 = sitter faces -y (toward the camera side). Behind the
        // desk by default; with `chairs_in_front` the two chairs stand in front of it, turned a
        // little toward each other, so the sitters are seen whole (the sitting preset).
        let seats = if chairs_in_front {
            [(-0.5, 0.92, 0.25), (0.5, 0.97, -0.25)]
        } else {
            [(-0.45, 2.25, 0.0), (0.45, 2.3, 0.1)]
        };
        for (x, y, yaw) in seats {
            self.place(Some("chair"), &chair_parts(p), x, y, 0.0, yaw, rng);
            // The sitter faces -y rotated by yaw: heading angle of -y is -pi/2.
            self.seats
                .push(([x, y], 0.475, -std::f64::consts::FRAC_PI_2 + yaw));
        }
        self.place(Some("chair"), &chair_parts(p), -1.9, -0.7, 0.0, 2.4, rng);

        // Sofa against the left wall (x = -3), facing +x.
        let mut sofa = ObjectParts::new();
        sofa.cuboid([0.0, 0.0, 0.21], [0.9, 2.0, 0.42], p.fabric);
        sofa.cuboid([-0.35, 0.0, 0.62], [0.2, 2.0, 0.4], p.fabric);
        sofa.cuboid([0.0, -0.9, 0.52], [0.9, 0.2, 0.2], p.fabric);
        sofa.cuboid([0.0, 0.9, 0.52], [0.9, 0.2, 0.2], p.fabric);
        self.place(Some("sofa"), &sofa, -2.5, 0.9, 0.0, 0.0, rng);

        // Potted plant in the right back corner, another by the sofa.
        let plant = |p: &Palette, scale: f64| {
            let mut plant = ObjectParts::new();
            plant.cylinder([0.0, 0.0, 0.15 * scale], 0.16 * scale, 0.3 * scale, p.pot);
            plant.cylinder(
                [0.0, 0.0, 0.4 * scale],
                0.025 * scale,
                0.2 * scale,
                p.dark_wood,
            );
            plant.sphere([0.0, 0.0, 0.7 * scale], 0.3 * scale, p.foliage);
            plant
        };
        self.place(Some("pottedplant"), &plant(p, 1.0), 2.4, 2.4, 0.0, 0.0, rng);
        self.place(
            Some("pottedplant"),
            &plant(p, 0.8),
            -2.55,
            2.45,
            0.0,
            0.0,
            rng,
        );

        // Bookshelf on the right wall (x = +3) with rows of books (clutter).
        let mut shelf = ObjectParts::new();
        shelf.cuboid([0.0, 0.0, 0.9], [0.35, 1.2, 0.03], p.dark_wood);
        for k in 0..4 {
            let zb = 0.05 + 0.45 * k as f64;
            shelf.cuboid([0.0, 0.0, zb], [0.35, 1.2, 0.03], p.dark_wood);
            let mut yb = -0.55;
            let mut i = k;
            while yb < 0.5 {
                let w = 0.04 + 0.03 * ((i * 7) % 5) as f64 / 4.0;
                let h = 0.25 + 0.12 * ((i * 3) % 4) as f64 / 3.0;
                shelf.cuboid(
                    [0.0, yb + w / 2.0, zb + 0.015 + h / 2.0],
                    [0.25, w, h],
                    p.books[i % p.books.len()],
                );
                yb += w + 0.005;
                i += 1;
            }
        }
        shelf.cuboid([0.0, -0.61, 0.9], [0.35, 0.02, 1.8], p.dark_wood);
        shelf.cuboid([0.0, 0.61, 0.9], [0.35, 0.02, 1.8], p.dark_wood);
        self.place(None, &shelf, 2.8, 0.6, 0.0, 0.0, rng);

        // Rug under the walking area.
        let mut rug = ObjectParts::new();
        rug.cuboid([0.0, 0.0, 0.004], [2.6, 1.8, 0.008], p.rug);
        self.place(None, &rug, 0.2, 0.4, 0.0, 0.05, rng);

        // Posters and a whiteboard on the walls (thin boxes, picture on the room-facing face).
        let wall_items: [(f64, f64, f64, f64, f64, f64); 7] = [
            // (x, y, z, yaw, width, height): yaw 0 = picture faces -y (on the back wall).
            (-1.2, 2.99, 1.55, 0.0, 0.9, 0.65),
            (1.3, 2.99, 1.6, 0.0, 0.7, 0.9),
            (-2.99, -0.9, 1.5, -std::f64::consts::FRAC_PI_2, 0.8, 0.6),
            (-2.99, 1.0, 1.75, -std::f64::consts::FRAC_PI_2, 1.2, 0.5),
            (2.99, -1.3, 1.5, std::f64::consts::FRAC_PI_2, 0.9, 0.7),
            (1.0, -2.99, 1.5, std::f64::consts::PI, 1.0, 0.7),
            (-1.0, -2.99, 1.3, std::f64::consts::PI, 0.7, 0.9),
        ];
        for (i, (x, y, z, yaw, w, h)) in wall_items.into_iter().enumerate() {
            let material = p.posters[i % p.posters.len()];
            let mut poster = ObjectParts::new();
            poster.cuboid_with_face([0.0, 0.0, 0.0], [w, 0.02, h], p.dark_wood, 3, material);
            self.place(None, &poster, x, y, z, yaw, rng);
        }
        let mut board = ObjectParts::new();
        board.cuboid_with_face([0.0, 0.0, 0.0], [1.6, 0.02, 0.9], p.metal, 3, p.whiteboard);
        self.place(None, &board, 0.2, 2.99, 1.6, 0.0, rng);
        let mut door = ObjectParts::new();
        door.cuboid([0.0, 0.0, 1.0], [0.9, 0.03, 2.0], p.wood);
        door.cuboid([0.35, -0.03, 1.0], [0.12, 0.04, 0.03], p.metal);
        self.place(
            None,
            &door,
            2.99,
            2.0,
            0.0,
            std::f64::consts::FRAC_PI_2,
            rng,
        );
        // A low cabinet against the back wall right of the desk.
        let mut cabinet = ObjectParts::new();
        cabinet.cuboid([0.0, 0.0, 0.4], [0.9, 0.45, 0.8], p.wood);
        cabinet.cuboid([-0.2, -0.23, 0.55], [0.3, 0.01, 0.3], p.books[1]);
        cabinet.cuboid([0.2, -0.23, 0.25], [0.3, 0.01, 0.3], p.books[3]);
        self.place(None, &cabinet, 1.6, 2.7, 0.0, 0.0, rng);
    }

    /// Poster image files in a directory (`*.jpg`, `*.jpeg`, `*.png`, sorted by name).
    pub fn poster_images_in(dir: &Path) -> Vec<PathBuf> {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return Vec::new();
        };
        let mut files: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                    matches!(e.to_ascii_lowercase().as_str(), "jpg" | "jpeg" | "png")
                })
            })
            .collect();
        files.sort();
        files
    }
}
