//! Clothes, skin, hair and faces cut from real photographs, dressed onto the articulated body.
//!
//! Each body part samples a crop of a real photo (see [`crate::photo`]): jackets, sweaters and
//! shirts on the torso and sleeves, jeans and dark trousers on the pelvis and legs, boots on the
//! feet, and a head texture composed of a real face pasted onto real hair (sphere mapping, the
//! face looking along the person's +x). Skin of hands and neck is the blurred colour field of
//! the same face. A person draws one torso, trousers, face and hair independently from its
//! seed, with a mild colour gain, so outfits vary.
//!
//! Sources and licences are listed in the crate README.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::Result;
use crate::photo::{Crop, Patch, PhotoCache, Root};
use crate::render::{Mapping, Material, MaterialLibrary};

/// Materials of every body part. Torso and pelvis have one material per cuboid face
/// (`0:+x front 1:-x back 2:+y 3:-y 4:top 5:bottom`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyMaterials {
    /// Torso faces.
    pub torso: [u16; 6],
    /// Pelvis faces.
    pub pelvis: [u16; 6],
    /// Upper arms.
    pub upper_arm: u16,
    /// Forearms.
    pub forearm: u16,
    /// Hands.
    pub hand: u16,
    /// Neck.
    pub neck: u16,
    /// Head (sphere mapping).
    pub head: u16,
    /// Thighs.
    pub thigh: u16,
    /// Shins.
    pub shin: u16,
    /// Feet.
    pub shoes: u16,
}

/// A torso garment: where it is and whether its sleeves reach the wrists.
struct Garment {
    crop: Crop,
    long_sleeves: bool,
}

const fn crop(root: Root, file: &'static str, rect: [u32; 4]) -> Crop {
    Crop { root, file, rect }
}

/// Torso garments (front views where the photo has one).
const GARMENTS: [Garment; 5] = [
    // Blue hooded jacket (back view), `yf_person.jpg`.
    Garment {
        crop: crop(Root::SharedImages, "yf_person.jpg", [200, 148, 246, 232]),
        long_sleeves: true,
    },
    // Red turtleneck sweater, `v2_000181.jpg`.
    Garment {
        crop: crop(Root::SharedImages, "v2_000181.jpg", [38, 205, 108, 278]),
        long_sleeves: true,
    },
    // Striped football shirt, OpenCV's `messi5.jpg`.
    Garment {
        crop: crop(Root::OpencvSamples, "messi5.jpg", [218, 150, 290, 232]),
        long_sleeves: false,
    },
    // Orange flight suit, scikit-image's `astronaut.png`.
    Garment {
        crop: crop(Root::Skimage, "astronaut.png", [20, 300, 180, 470]),
        long_sleeves: true,
    },
    // White T-shirt, the person behind the desk in TUM fr1/xyz's first frame.
    Garment {
        crop: crop(Root::Fr1Xyz, "1305031102.175304.jpg", [245, 5, 345, 60]),
        long_sleeves: false,
    },
];

/// Trousers: black (`yf_person.jpg`), blue jeans (`v2_000181.jpg`).
const TROUSERS: [Crop; 2] = [
    crop(Root::SharedImages, "yf_person.jpg", [210, 262, 238, 318]),
    crop(Root::SharedImages, "v2_000181.jpg", [175, 300, 255, 355]),
];

/// Faces (with some hair and forehead): scikit-image's astronaut, the man of `v2_000181.jpg`.
const FACES: [Crop; 2] = [
    crop(Root::Skimage, "astronaut.png", [165, 40, 290, 190]),
    crop(Root::SharedImages, "v2_000181.jpg", [52, 128, 95, 192]),
];

/// Hair: the astronaut's, the dark hair of the woman in `v2_000181.jpg`.
const HAIR: [Crop; 2] = [
    crop(Root::Skimage, "astronaut.png", [180, 28, 290, 60]),
    crop(Root::SharedImages, "v2_000181.jpg", [128, 160, 160, 200]),
];

/// Boots, `yf_person.jpg`.
const SHOES: Crop = crop(Root::SharedImages, "yf_person.jpg", [214, 332, 238, 358]);

/// Every crop the wardrobe reads (for listing sources).
pub fn crops() -> Vec<Crop> {
    let mut all: Vec<Crop> = GARMENTS.iter().map(|g| g.crop).collect();
    all.extend(TROUSERS);
    all.extend(FACES);
    all.extend(HAIR);
    all.push(SHOES);
    all
}

/// The photo crops that could be read, ready to dress people.
#[derive(Debug, Clone, Default)]
pub struct Wardrobe {
    garments: Vec<(Patch, bool)>,
    trousers: Vec<Patch>,
    faces: Vec<Patch>,
    hair: Vec<Patch>,
    shoes: Vec<Patch>,
}

impl Wardrobe {
    /// Reads every crop through `cache` (missing files are recorded there).
    pub fn load(cache: &mut PhotoCache) -> Self {
        let garments = GARMENTS
            .iter()
            .filter_map(|g| cache.crop(&g.crop).map(|p| (p, g.long_sleeves)))
            .collect();
        let mut load =
            |crops: &[Crop]| -> Vec<Patch> { crops.iter().filter_map(|c| cache.crop(c)).collect() };
        let trousers = load(&TROUSERS);
        let faces = load(&FACES);
        let hair = load(&HAIR);
        let shoes = load(&[SHOES]);
        Self {
            garments,
            trousers,
            faces,
            hair,
            shoes,
        }
    }

    /// True when every kind of part has at least one photo (otherwise people are procedural).
    pub fn is_complete(&self) -> bool {
        !self.garments.is_empty()
            && !self.trousers.is_empty()
            && !self.faces.is_empty()
            && !self.hair.is_empty()
    }

    /// Dresses one person from `seed`, adding its textures to `library`; `None` when the
    /// wardrobe is incomplete.
    pub fn dress(&self, seed: u64, library: &mut MaterialLibrary) -> Result<Option<BodyMaterials>> {
        if !self.is_complete() {
            return Ok(None);
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x77a2_d40b_e5c1_0f13);
        let gain = |rng: &mut ChaCha8Rng, spread: f32| -> [f32; 3] {
            let g = rng.random_range(1.0 - spread..1.0 + spread);
            std::array::from_fn(|_| g * rng.random_range(0.96..1.04))
        };
        let (garment, long_sleeves) = &self.garments[rng.random_range(0..self.garments.len())];
        let garment = garment.clone().tinted(gain(&mut rng, 0.12));
        let trousers = self.trousers[rng.random_range(0..self.trousers.len())]
            .clone()
            .tinted(gain(&mut rng, 0.15));
        let face = &self.faces[rng.random_range(0..self.faces.len())];
        let hair = &self.hair[rng.random_range(0..self.hair.len())];
        let shoes = match self.shoes.first() {
            Some(s) => s.clone().tinted(gain(&mut rng, 0.2)),
            None => Patch::filled(8, 8, [0.12, 0.1, 0.08]),
        };
        // Skin: the mean colour of the face's cheeks (no features).
        let skin = Patch::filled(8, 8, face.columns(0.25, 0.75).rows(0.5, 0.8).mean());

        let mut add = |patch: &Patch, wrap: bool, mapping: Mapping| -> Result<u16> {
            let texture = library.add_texture(patch.texture(wrap)?);
            Ok(library.add_material(Material {
                texture,
                mapping,
                tint: [1.0; 3],
            }))
        };
        let stretched = Mapping::Stretched;
        let front = add(&garment, false, stretched)?;
        let side = add(&garment.columns(0.0, 0.3), false, stretched)?;
        let top = add(&garment.rows(0.0, 0.25), false, stretched)?;
        let sleeve = add(&garment.columns(0.0, 0.4).mirrored_wide(), true, stretched)?;
        let skin_material = add(&skin, true, Mapping::Tiled { metres: 0.12 })?;
        let hips = trousers.rows(0.0, 0.35);
        let pelvis_front = add(&hips, false, stretched)?;
        let pelvis_side = add(&hips.columns(0.0, 0.3), false, stretched)?;
        let thigh = add(&trousers.rows(0.0, 0.6).mirrored_wide(), true, stretched)?;
        let shin = add(&trousers.rows(0.4, 1.0).mirrored_wide(), true, stretched)?;
        let shoes = add(
            &shoes.mirrored_tile(),
            true,
            Mapping::Tiled { metres: 0.15 },
        )?;
        let head = add(&head_texture(face, hair), true, stretched)?;
        Ok(Some(BodyMaterials {
            torso: [front, front, side, side, top, top],
            pelvis: [
                pelvis_front,
                pelvis_front,
                pelvis_side,
                pelvis_side,
                pelvis_front,
                pelvis_front,
            ],
            upper_arm: sleeve,
            forearm: if *long_sleeves { sleeve } else { skin_material },
            hand: skin_material,
            neck: skin_material,
            head,
            thigh,
            shin,
            shoes,
        }))
    }
}

/// A head's sphere texture (u = azimuth, 0.5 = the face direction; v = 0 top, 1 bottom): real
/// hair all around, the real face pasted on the front with a feathered edge.
fn head_texture(face: &Patch, hair: &Patch) -> Patch {
    let (w, h) = (256usize, 128usize);
    let tile = hair.mirrored_tile();
    let mut head = Patch::filled(w, h, [0.0; 3]);
    for y in 0..h {
        for x in 0..w {
            // Two mirrored hair tiles around, one from crown to nape.
            let u = ((x as f32 + 0.5) / w as f32 * 2.0).fract();
            let v = (y as f32 + 0.5) / h as f32;
            head.texels[y * w + x] = tile.sample(u, v);
        }
    }
    head.paste_ellipse(face, [0.31, 0.1, 0.69, 1.0], 0.35);
    head
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::photo::PhotoSources;

    #[test]
    fn no_photos_no_outfit() {
        let mut cache = PhotoCache::new(PhotoSources::none());
        let wardrobe = Wardrobe::load(&mut cache);
        assert!(!wardrobe.is_complete());
        let mut library = MaterialLibrary::default();
        assert!(wardrobe.dress(1, &mut library).expect("dress").is_none());
        assert!(cache.missing().is_empty());
    }
}
