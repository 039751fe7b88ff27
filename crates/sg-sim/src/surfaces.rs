//! Room surfaces from photographs of real surfaces: painted wall, wooden floor planks, a white
//! desk top and a wooden panel from TUM fr1/xyz frames (a real office), chair fabric, book
//! covers, a sofa's corduroy for the rug, and posters from sample photos without people (so
//! that a detector finds no person on the walls).
//!
//! Each crop becomes a seamless tile (mirrored 2x2) repeated every few decimetres, scaled to a
//! target colour where the room wants several variants (the four walls, the book spines).
//! Materials whose photo is missing keep their procedural texture.

use crate::error::Result;
use crate::photo::{Crop, Patch, PhotoCache, Root};
use crate::render::{Mapping, Material, MaterialLibrary};

const fn crop(root: Root, file: &'static str, rect: [u32; 4]) -> Crop {
    Crop { root, file, rect }
}

/// fr1/xyz frame 200: a white painted brick wall.
const WALL: Crop = crop(Root::Fr1Xyz, "1305031108.843264.jpg", [560, 0, 600, 80]);
/// fr1/xyz frame 650: the wooden floor planks under the desk.
const FLOOR: Crop = crop(Root::Fr1Xyz, "1305031123.851444.jpg", [250, 292, 600, 400]);
/// fr1/xyz frame 650: the white desk top.
const DESK: Crop = crop(Root::Fr1Xyz, "1305031123.851444.jpg", [440, 165, 630, 230]);
/// fr1/xyz frame 0: a wooden wall panel.
const PANEL: Crop = crop(Root::Fr1Xyz, "1305031102.175304.jpg", [355, 0, 425, 45]);
/// fr1/xyz frame 0: the dark blue office chair.
const CHAIR: Crop = crop(Root::Fr1Xyz, "1305031102.175304.jpg", [0, 10, 60, 80]);
/// `v2_000181.jpg`: the corduroy of a sofa.
const CORDUROY: Crop = crop(Root::SharedImages, "v2_000181.jpg", [20, 320, 130, 370]);
/// fr1/xyz frames 0 and 650: book covers on the desk.
const BOOKS: [Crop; 3] = [
    crop(Root::Fr1Xyz, "1305031102.175304.jpg", [25, 262, 125, 335]),
    crop(Root::Fr1Xyz, "1305031102.175304.jpg", [40, 185, 145, 245]),
    crop(Root::Fr1Xyz, "1305031123.851444.jpg", [15, 0, 120, 60]),
];
/// Posters: sample photos without people (OpenCV's and scikit-image's).
const POSTERS: [Crop; 6] = [
    crop(Root::OpencvSamples, "starry_night.jpg", [0, 0, 752, 600]),
    crop(Root::OpencvSamples, "home.jpg", [0, 0, 512, 384]),
    crop(Root::OpencvSamples, "building.jpg", [0, 0, 868, 600]),
    crop(Root::Skimage, "coffee.png", [0, 0, 600, 400]),
    crop(Root::OpencvSamples, "fruits.jpg", [0, 0, 512, 480]),
    crop(Root::OpencvSamples, "leuvenA.jpg", [0, 0, 751, 563]),
];

/// Every crop the room reads (for listing sources).
pub fn crops() -> Vec<Crop> {
    let mut all = vec![WALL, FLOOR, DESK, PANEL, CHAIR, CORDUROY];
    all.extend(BOOKS);
    all.extend(POSTERS);
    all
}

/// Photo materials of the room; `None` where the photo could not be read.
#[derive(Debug, Clone, Default)]
pub struct SurfaceMaterials {
    /// The four walls, each scaled to its colour.
    pub walls: Option<[u16; 4]>,
    /// Floor.
    pub floor: Option<u16>,
    /// Light wood (desk top, door, cabinet).
    pub wood: Option<u16>,
    /// Dark wood (legs, shelf, frames).
    pub dark_wood: Option<u16>,
    /// Chair fabric.
    pub chair: Option<u16>,
    /// Sofa fabric.
    pub fabric: Option<u16>,
    /// Rug.
    pub rug: Option<u16>,
    /// Book covers, one per requested colour.
    pub books: Option<Vec<u16>>,
    /// Posters (stretched photos).
    pub posters: Vec<u16>,
}

/// `patch` scaled so that its mean colour becomes `target`.
fn recoloured(patch: &Patch, target: [f32; 3]) -> Patch {
    let mean = patch.mean();
    let gain = std::array::from_fn(|k| target[k] / mean[k].max(1e-3));
    patch.clone().tinted(gain)
}

fn tile_material(library: &mut MaterialLibrary, patch: &Patch, metres: f32) -> Result<u16> {
    let texture = library.add_texture(patch.mirrored_tile().texture(true)?);
    Ok(library.add_material(Material {
        texture,
        mapping: Mapping::Tiled { metres },
        tint: [1.0; 3],
    }))
}

impl SurfaceMaterials {
    /// Reads the photos through `cache` and adds their materials to `library`; `wall_colours`
    /// and `book_colours` are the mean colours wanted for the wall and book variants.
    pub fn load(
        cache: &mut PhotoCache,
        library: &mut MaterialLibrary,
        wall_colours: &[[f32; 3]; 4],
        book_colours: &[[f32; 3]],
    ) -> Result<Self> {
        let mut out = Self::default();
        if let Some(wall) = cache.crop(&WALL) {
            let mut walls = [0u16; 4];
            for (w, &colour) in walls.iter_mut().zip(wall_colours) {
                *w = tile_material(library, &recoloured(&wall, colour), 1.4)?;
            }
            out.walls = Some(walls);
        }
        let mut single = |c: &Crop, metres: f32, colour: Option<[f32; 3]>| -> Result<Option<u16>> {
            match cache.crop(c) {
                Some(p) => {
                    let p = colour.map_or(p.clone(), |target| recoloured(&p, target));
                    Ok(Some(tile_material(library, &p, metres)?))
                }
                None => Ok(None),
            }
        };
        out.floor = single(&FLOOR, 1.4, None)?;
        out.wood = single(&DESK, 0.9, None)?;
        out.dark_wood = single(&PANEL, 0.6, Some([0.36, 0.24, 0.15]))?;
        out.chair = single(&CHAIR, 0.35, None)?;
        out.fabric = single(&CHAIR, 0.45, Some([0.3, 0.36, 0.5]))?;
        out.rug = single(&CORDUROY, 0.5, Some([0.55, 0.3, 0.25]))?;
        let covers: Vec<Patch> = BOOKS.iter().filter_map(|c| cache.crop(c)).collect();
        if !covers.is_empty() {
            let mut books = Vec::new();
            for (i, &colour) in book_colours.iter().enumerate() {
                let cover = recoloured(&covers[i % covers.len()], colour);
                let texture = library.add_texture(cover.texture(false)?);
                books.push(library.add_material(Material {
                    texture,
                    mapping: Mapping::Stretched,
                    tint: [1.0; 3],
                }));
            }
            out.books = Some(books);
        }
        for c in &POSTERS {
            if let Some(p) = cache.crop(c) {
                let p = p.resized(512, 512 * p.height / p.width.max(1));
                let texture = library.add_texture(p.texture(false)?);
                out.posters.push(library.add_material(Material {
                    texture,
                    mapping: Mapping::Stretched,
                    tint: [1.0; 3],
                }));
            }
        }
        Ok(out)
    }
}
