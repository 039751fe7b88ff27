//! Mip-mapped RGB textures: procedural (periodic multi-scale noise, patterns, decals) or loaded
//! from image files, sampled with trilinear filtering so that texture detail finer than a pixel
//! is averaged away instead of aliasing (no flicker between frames, consistent optical flow).

use std::path::Path;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{Result, SimError};

/// One level of a mip chain: `width x height` RGB texels, row-major, values in `[0, 1]`.
#[derive(Debug, Clone)]
struct MipLevel {
    width: usize,
    height: usize,
    /// Base-level texels in `[0, 1]` (kept for building coarser levels).
    texels: Vec<[f32; 3]>,
    /// The same texels quantised to 8 bits (compact for sampling).
    packed: Vec<[u8; 4]>,
    /// `width - 1` and `height - 1` when both are powers of two (wrap by masking).
    mask: Option<(i32, i32)>,
}

impl MipLevel {
    fn new(width: usize, height: usize, texels: Vec<[f32; 3]>) -> Self {
        let q = |v: f32| (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
        let packed = texels
            .iter()
            .map(|t| [q(t[0]), q(t[1]), q(t[2]), 0])
            .collect();
        let mask = (width.is_power_of_two() && height.is_power_of_two())
            .then_some((width as i32 - 1, height as i32 - 1));
        Self {
            width,
            height,
            texels,
            packed,
            mask,
        }
    }

    /// Bilinear sample at texture coordinates `u, v` in repeats (1.0 = the whole level).
    #[inline]
    fn bilinear(&self, u: f32, v: f32, wrap: bool) -> [f32; 3] {
        let x = u * self.width as f32 - 0.5;
        let y = v * self.height as f32 - 0.5;
        // Keep coordinates in a range where truncation equals floor and i32 cannot overflow.
        let x = x.clamp(-1.0e6, 1.0e6) + 1.0e6;
        let y = y.clamp(-1.0e6, 1.0e6) + 1.0e6;
        let (xt, yt) = (x as i64, y as i64);
        let fx = x - xt as f32;
        let fy = y - yt as f32;
        let (xi, yi) = ((xt - 1_000_000) as i32, (yt - 1_000_000) as i32);
        let w = self.width as i32;
        let (x0, x1, y0, y1) = match (wrap, self.mask) {
            (true, Some((mx, my))) => (xi & mx, (xi + 1) & mx, yi & my, (yi + 1) & my),
            (true, None) => (
                xi.rem_euclid(w),
                (xi + 1).rem_euclid(w),
                yi.rem_euclid(self.height as i32),
                (yi + 1).rem_euclid(self.height as i32),
            ),
            (false, _) => {
                let (mw, mh) = (w - 1, self.height as i32 - 1);
                (
                    xi.clamp(0, mw),
                    (xi + 1).clamp(0, mw),
                    yi.clamp(0, mh),
                    (yi + 1).clamp(0, mh),
                )
            }
        };
        let a = self.packed[(y0 * w + x0) as usize];
        let b = self.packed[(y0 * w + x1) as usize];
        let c = self.packed[(y1 * w + x0) as usize];
        let d = self.packed[(y1 * w + x1) as usize];
        let (wa, wb, wc, wd) = (
            (1.0 - fx) * (1.0 - fy),
            fx * (1.0 - fy),
            (1.0 - fx) * fy,
            fx * fy,
        );
        let mut out = [0.0; 3];
        for k in 0..3 {
            out[k] = (f32::from(a[k]) * wa
                + f32::from(b[k]) * wb
                + f32::from(c[k]) * wc
                + f32::from(d[k]) * wd)
                * (1.0 / 255.0);
        }
        out
    }

    fn downsample(&self) -> MipLevel {
        let width = (self.width / 2).max(1);
        let height = (self.height / 2).max(1);
        let mut texels = Vec::with_capacity(width * height);
        for y in 0..height {
            for x in 0..width {
                let mut sum = [0.0f32; 3];
                for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                    let sx = (2 * x + dx).min(self.width - 1);
                    let sy = (2 * y + dy).min(self.height - 1);
                    let t = self.texels[sy * self.width + sx];
                    for k in 0..3 {
                        sum[k] += t[k];
                    }
                }
                texels.push([sum[0] / 4.0, sum[1] / 4.0, sum[2] / 4.0]);
            }
        }
        MipLevel::new(width, height, texels)
    }
}

/// A mip-mapped RGB texture. Coordinates are in repeats: `(0, 0)` is the top-left corner and
/// `(1, 1)` the bottom-right corner of the base image.
#[derive(Debug, Clone)]
pub struct Texture {
    levels: Vec<MipLevel>,
    wrap: bool,
}

impl Texture {
    /// Builds a texture (and its full mip chain) from base-level RGB texels in `[0, 1]`.
    /// `wrap` selects periodic tiling (procedural textures) or edge clamping (posters).
    pub fn from_texels(
        width: usize,
        height: usize,
        texels: Vec<[f32; 3]>,
        wrap: bool,
    ) -> Result<Self> {
        if width == 0 || height == 0 || texels.len() != width * height {
            return Err(SimError::InvalidParameter(format!(
                "texture needs width*height texels, got {}x{} and {}",
                width,
                height,
                texels.len()
            )));
        }
        let mut levels = vec![MipLevel::new(width, height, texels)];
        while let Some(last) = levels.last() {
            if last.width == 1 && last.height == 1 {
                break;
            }
            let next = last.downsample();
            levels.push(next);
        }
        Ok(Self { levels, wrap })
    }

    /// Loads an image file (any format the `image` crate reads with the enabled features) as a
    /// clamped (non-tiling) texture.
    pub fn from_image_file(path: &Path) -> Result<Self> {
        let image = image::open(path)
            .map_err(|source| SimError::Image {
                path: path.to_path_buf(),
                source,
            })?
            .to_rgb8();
        let (w, h) = (image.width() as usize, image.height() as usize);
        let texels = image
            .pixels()
            .map(|p| {
                [
                    f32::from(p[0]) / 255.0,
                    f32::from(p[1]) / 255.0,
                    f32::from(p[2]) / 255.0,
                ]
            })
            .collect();
        Self::from_texels(w, h, texels, false)
    }

    /// Width of the base level in texels.
    pub fn width(&self) -> usize {
        self.levels[0].width
    }

    /// Height of the base level in texels.
    pub fn height(&self) -> usize {
        self.levels[0].height
    }

    /// Trilinear sample at `(u, v)` (repeats) for a screen pixel whose footprint spans
    /// `footprint` repeats of the texture (the pixel's size on the surface divided by the
    /// surface length of one repeat). The mip level is `log2(footprint * base width)`.
    #[inline]
    pub fn sample(&self, u: f32, v: f32, footprint: f32) -> [f32; 3] {
        let texels_per_pixel = footprint * self.levels[0].width.max(self.levels[0].height) as f32;
        let lod = if texels_per_pixel > 1.0 {
            fast_log2(texels_per_pixel)
        } else {
            0.0
        };
        let max_level = (self.levels.len() - 1) as f32;
        let lod = lod.min(max_level);
        let l0 = lod.floor() as usize;
        let frac = lod - l0 as f32;
        let a = self.levels[l0].bilinear(u, v, self.wrap);
        if frac <= 1e-3 || l0 + 1 >= self.levels.len() {
            return a;
        }
        let b = self.levels[l0 + 1].bilinear(u, v, self.wrap);
        [
            a[0] + (b[0] - a[0]) * frac,
            a[1] + (b[1] - a[1]) * frac,
            a[2] + (b[2] - a[2]) * frac,
        ]
    }
}

/// A continuous, monotone approximation of `log2(x)` for `x > 0` (exponent plus linear
/// mantissa; error < 0.09), enough to pick and blend mip levels smoothly.
#[inline]
fn fast_log2(x: f32) -> f32 {
    let bits = x.to_bits();
    let exponent = ((bits >> 23) & 0xff) as i32 - 127;
    let mantissa = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000);
    exponent as f32 + (mantissa - 1.0)
}

/// The procedural texture kinds the built-in room uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pattern {
    /// Painted plaster: multi-scale noise with blotches and scattered marks.
    Plaster,
    /// Wooden planks with grain.
    Planks,
    /// Square tiles with grout lines and speckles.
    Tiles,
    /// Woven fabric with a coarse check and noise.
    Fabric,
    /// Dense confetti of small coloured shapes (books, clutter, carpets).
    Confetti,
    /// A screen showing windows and text lines.
    Screen,
    /// Printed clothing: stripes or checks with noise.
    Clothing,
    /// Skin with hair on top and a face on the front (sphere mapping of a head).
    Head,
    /// Leaves: dark and light green blobs.
    Foliage,
    /// A poster: large coloured shapes and text-like blocks.
    Poster,
    /// Brushed metal / plastic: fine streaks with a few marks.
    Metal,
}

/// Procedural texture generator: periodic value noise plus pattern layers, all seeded.
pub struct TextureBuilder {
    size: usize,
    rng: ChaCha8Rng,
}

fn smooth(t: f32) -> f32 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

/// Periodic 2D value noise on a `period x period` lattice.
struct ValueNoise {
    period: usize,
    values: Vec<f32>,
}

impl ValueNoise {
    fn new(period: usize, rng: &mut ChaCha8Rng) -> Self {
        let values = (0..period * period).map(|_| rng.random::<f32>()).collect();
        Self { period, values }
    }

    /// `u, v` in repeats; returns a value in `[0, 1]`.
    fn at(&self, u: f32, v: f32) -> f32 {
        let p = self.period as f32;
        let x = u.rem_euclid(1.0) * p;
        let y = v.rem_euclid(1.0) * p;
        let (x0, y0) = (
            x.floor() as usize % self.period,
            y.floor() as usize % self.period,
        );
        let (x1, y1) = ((x0 + 1) % self.period, (y0 + 1) % self.period);
        let fx = smooth(x - x.floor());
        let fy = smooth(y - y.floor());
        let g = |xx: usize, yy: usize| self.values[yy * self.period + xx];
        let top = g(x0, y0) + (g(x1, y0) - g(x0, y0)) * fx;
        let bottom = g(x0, y1) + (g(x1, y1) - g(x0, y1)) * fx;
        top + (bottom - top) * fy
    }
}

/// Fractal noise: octaves with periods `base, 2 base, ...` and gain 0.55; result in about `[0, 1]`.
struct Fbm {
    octaves: Vec<ValueNoise>,
}

impl Fbm {
    fn new(base_period: usize, octaves: usize, rng: &mut ChaCha8Rng) -> Self {
        Self {
            octaves: (0..octaves)
                .map(|i| ValueNoise::new(base_period << i, rng))
                .collect(),
        }
    }

    fn at(&self, u: f32, v: f32) -> f32 {
        let mut sum = 0.0;
        let mut weight = 1.0;
        let mut total = 0.0;
        for octave in &self.octaves {
            sum += octave.at(u, v) * weight;
            total += weight;
            weight *= 0.6;
        }
        sum / total
    }
}

fn mix(a: [f32; 3], b: [f32; 3], t: f32) -> [f32; 3] {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

fn scale(a: [f32; 3], s: f32) -> [f32; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}

impl TextureBuilder {
    /// A builder for `size x size` textures seeded by `seed`.
    pub fn new(size: usize, seed: u64) -> Self {
        Self {
            size: size.max(8),
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    fn random_colour(&mut self, base: [f32; 3], spread: f32) -> [f32; 3] {
        let mut c = base;
        for channel in &mut c {
            *channel =
                (*channel + (self.rng.random::<f32>() - 0.5) * 2.0 * spread).clamp(0.02, 0.98);
        }
        c
    }

    /// Generates a texture of `pattern` around the colour `base` (RGB in `[0, 1]`).
    pub fn build(&mut self, pattern: Pattern, base: [f32; 3]) -> Result<Texture> {
        let n = self.size;
        let mut texels = vec![base; n * n];
        let fbm = Fbm::new(4, 6, &mut self.rng);
        let fine = Fbm::new(32, 3, &mut self.rng);
        let uv = |i: usize| ((i % n) as f32 + 0.5) / n as f32;
        let vv = |i: usize| ((i / n) as f32 + 0.5) / n as f32;
        match pattern {
            Pattern::Plaster | Pattern::Metal => {
                let dark = scale(base, 0.55);
                let light = mix(base, [1.0; 3], 0.35);
                for (i, t) in texels.iter_mut().enumerate() {
                    let (u, v) = (uv(i), vv(i));
                    let mut n1 = fbm.at(u, v);
                    if pattern == Pattern::Metal {
                        n1 = 0.5 * n1 + 0.5 * fine.at(u * 0.05, v);
                    }
                    *t = mix(dark, light, (n1 - 0.2) * 1.6);
                }
                let marks = if pattern == Pattern::Plaster { 90 } else { 30 };
                self.decals(&mut texels, marks, 0.01, 0.06, base, 0.45);
            }
            Pattern::Planks => {
                let planks = 6;
                let colours: Vec<[f32; 3]> = (0..planks)
                    .map(|_| self.random_colour(base, 0.12))
                    .collect();
                let offsets: Vec<f32> = (0..planks).map(|_| self.rng.random::<f32>()).collect();
                for (i, t) in texels.iter_mut().enumerate() {
                    let (u, v) = (uv(i), vv(i));
                    let p = ((v * planks as f32) as usize).min(planks - 1);
                    let along = (u + offsets[p]).rem_euclid(1.0);
                    let grain = fine.at(along * 0.25, v * 4.0) * 0.5 + fbm.at(along, v) * 0.5;
                    let rings = ((grain * 18.0).sin() * 0.5 + 0.5) * 0.25;
                    let mut c = scale(colours[p], 0.75 + rings + 0.2 * grain);
                    let in_plank = (v * planks as f32).fract();
                    let joint = (along * 2.0).fract();
                    if !(0.04..=0.96).contains(&in_plank) || joint < 0.006 {
                        c = scale(c, 0.35);
                    }
                    *t = c;
                }
                self.decals(&mut texels, 25, 0.005, 0.02, scale(base, 0.5), 0.3);
            }
            Pattern::Tiles => {
                let count = 4;
                let colours: Vec<[f32; 3]> = (0..count * count)
                    .map(|_| self.random_colour(base, 0.15))
                    .collect();
                for (i, t) in texels.iter_mut().enumerate() {
                    let (u, v) = (uv(i), vv(i));
                    let (tx, ty) = (
                        (u * count as f32) as usize % count,
                        (v * count as f32) as usize % count,
                    );
                    let (fx, fy) = ((u * count as f32).fract(), (v * count as f32).fract());
                    let speck = fine.at(u, v);
                    let mut c = scale(colours[ty * count + tx], 0.7 + 0.6 * fbm.at(u, v) * speck);
                    if !(0.03..=0.97).contains(&fx) || !(0.03..=0.97).contains(&fy) {
                        c = [0.25, 0.24, 0.22];
                    }
                    *t = c;
                }
                self.decals(&mut texels, 60, 0.004, 0.012, [0.1; 3], 0.6);
            }
            Pattern::Fabric => {
                let other = self.random_colour(base, 0.35);
                for (i, t) in texels.iter_mut().enumerate() {
                    let (u, v) = (uv(i), vv(i));
                    let check = (((u * 8.0) as i32 + (v * 8.0) as i32) % 2) as f32;
                    let weave =
                        (((u * n as f32 * 0.5) as i32 + (v * n as f32 * 0.5) as i32) % 2) as f32;
                    let c = mix(base, other, 0.6 * check);
                    *t = scale(c, 0.7 + 0.15 * weave + 0.35 * fbm.at(u, v));
                }
                self.decals(&mut texels, 40, 0.008, 0.03, other, 0.5);
            }
            Pattern::Confetti => {
                for (i, t) in texels.iter_mut().enumerate() {
                    *t = scale(base, 0.6 + 0.6 * fbm.at(uv(i), vv(i)));
                }
                self.decals(&mut texels, 500, 0.01, 0.06, base, 0.8);
            }
            Pattern::Screen => {
                for (i, t) in texels.iter_mut().enumerate() {
                    *t = mix([0.05, 0.1, 0.25], [0.15, 0.35, 0.6], fbm.at(uv(i), vv(i)));
                }
                for _ in 0..6 {
                    let (x0, y0) = (
                        self.rng.random::<f32>() * 0.6,
                        self.rng.random::<f32>() * 0.6,
                    );
                    let (w, h) = (
                        0.2 + self.rng.random::<f32>() * 0.35,
                        0.2 + self.rng.random::<f32>() * 0.35,
                    );
                    let bg = self.random_colour([0.85; 3], 0.1);
                    self.fill_rect(&mut texels, x0, y0, w, h, bg, false);
                    self.fill_rect(&mut texels, x0, y0, w, 0.04, [0.2, 0.3, 0.7], false);
                    let mut y = y0 + 0.07;
                    while y < y0 + h - 0.03 {
                        let len = w * (0.3 + 0.6 * self.rng.random::<f32>());
                        self.fill_rect(
                            &mut texels,
                            x0 + 0.02,
                            y,
                            len - 0.02,
                            0.012,
                            [0.1; 3],
                            false,
                        );
                        y += 0.03;
                    }
                }
            }
            Pattern::Clothing => {
                let other = self.random_colour(base, 0.45);
                let stripes = 3 + (self.rng.random::<u32>() % 6) as usize;
                let checks = self.rng.random::<bool>();
                for (i, t) in texels.iter_mut().enumerate() {
                    let (u, v) = (uv(i), vv(i));
                    let s = ((v * stripes as f32 * 2.0) as usize % 2) as f32;
                    let s2 = if checks {
                        ((u * stripes as f32 * 2.0) as usize % 2) as f32
                    } else {
                        0.0
                    };
                    let c = mix(base, other, (s + s2).min(1.0) * 0.8);
                    *t = scale(c, 0.65 + 0.55 * fbm.at(u, v));
                }
                self.decals(&mut texels, 60, 0.01, 0.05, other, 0.6);
            }
            Pattern::Head => {
                let skin = base;
                let hair = self.random_colour([0.2, 0.14, 0.08], 0.1);
                for (i, t) in texels.iter_mut().enumerate() {
                    let (u, v) = (uv(i), vv(i));
                    // v = 0 top of the head, 1 bottom; u = 0.5 the face (looking along +x).
                    let mut c = scale(skin, 0.85 + 0.3 * fbm.at(u, v));
                    let back = (u - 0.5).abs() > 0.28;
                    if v < 0.32 || (back && v < 0.62) {
                        c = scale(hair, 0.6 + 0.8 * fine.at(u * 2.0, v));
                    }
                    let eye = |cu: f32, cv: f32| {
                        ((u - cu) * 6.0).powi(2) + ((v - cv) * 8.0).powi(2) < 0.02
                    };
                    if eye(0.45, 0.45) || eye(0.55, 0.45) {
                        c = [0.05; 3];
                    }
                    if (u - 0.5).abs() < 0.05 && (v - 0.68).abs() < 0.012 {
                        c = [0.5, 0.15, 0.15];
                    }
                    *t = c;
                }
            }
            Pattern::Foliage => {
                for (i, t) in texels.iter_mut().enumerate() {
                    *t = scale(base, 0.4 + 0.8 * fbm.at(uv(i), vv(i)));
                }
                self.decals(&mut texels, 400, 0.01, 0.04, base, 0.35);
            }
            Pattern::Poster => {
                for (i, t) in texels.iter_mut().enumerate() {
                    *t = mix([0.9; 3], base, 0.3 * fbm.at(uv(i), vv(i)));
                }
                for _ in 0..14 {
                    let c = self.random_colour([0.5; 3], 0.5);
                    let (x0, y0) = (
                        self.rng.random::<f32>() * 0.8,
                        self.rng.random::<f32>() * 0.8,
                    );
                    let (w, h) = (
                        0.05 + self.rng.random::<f32>() * 0.3,
                        0.05 + self.rng.random::<f32>() * 0.3,
                    );
                    let round = self.rng.random::<bool>();
                    self.fill_rect(&mut texels, x0, y0, w, h, c, round);
                }
                let mut y = 0.08;
                while y < 0.95 {
                    let mut x = 0.05;
                    while x < 0.9 {
                        let w = 0.02 + self.rng.random::<f32>() * 0.08;
                        if self.rng.random::<f32>() < 0.5 {
                            self.fill_rect(&mut texels, x, y, w, 0.018, [0.08; 3], false);
                        }
                        x += w + 0.015;
                    }
                    y += 0.1 + self.rng.random::<f32>() * 0.05;
                }
            }
        }
        for t in &mut texels {
            for c in t.iter_mut() {
                *c = c.clamp(0.0, 1.0);
            }
        }
        Texture::from_texels(n, n, texels, true)
    }

    /// Draws `count` random discs and rectangles (sizes `min..max` repeats) with colours around
    /// `base` (spread `spread`), wrapping across the texture border.
    fn decals(
        &mut self,
        texels: &mut [[f32; 3]],
        count: usize,
        min: f32,
        max: f32,
        base: [f32; 3],
        spread: f32,
    ) {
        for _ in 0..count {
            let colour = self.random_colour(base, spread);
            let x0 = self.rng.random::<f32>();
            let y0 = self.rng.random::<f32>();
            let size = min + (max - min) * self.rng.random::<f32>().powi(2);
            let aspect = 0.4 + self.rng.random::<f32>() * 1.2;
            let round = self.rng.random::<bool>();
            self.fill_rect(texels, x0, y0, size * aspect, size / aspect, colour, round);
        }
    }

    /// Fills an axis-aligned rectangle (or the ellipse inscribed in it) given in repeats.
    #[allow(clippy::too_many_arguments)]
    fn fill_rect(
        &self,
        texels: &mut [[f32; 3]],
        x0: f32,
        y0: f32,
        w: f32,
        h: f32,
        colour: [f32; 3],
        round: bool,
    ) {
        let n = self.size;
        let (px0, py0) = ((x0 * n as f32) as i64, (y0 * n as f32) as i64);
        let (pw, ph) = (
            ((w * n as f32) as i64).max(1),
            ((h * n as f32) as i64).max(1),
        );
        for dy in 0..ph {
            for dx in 0..pw {
                if round {
                    let ex = (dx as f32 + 0.5) / pw as f32 - 0.5;
                    let ey = (dy as f32 + 0.5) / ph as f32 - 0.5;
                    if ex * ex + ey * ey > 0.25 {
                        continue;
                    }
                }
                let x = (px0 + dx).rem_euclid(n as i64) as usize;
                let y = (py0 + dy).rem_euclid(n as i64) as usize;
                texels[y * n + x] = colour;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mip_chain_averages_exactly() {
        let texels = vec![
            [0.0, 0.5, 1.0],
            [1.0, 0.5, 0.0],
            [0.0, 0.5, 1.0],
            [1.0, 0.5, 0.0],
        ];
        let t = Texture::from_texels(2, 2, texels, true).expect("valid texture");
        assert_eq!(t.levels.len(), 2);
        assert_eq!(t.levels[1].texels[0], [0.5, 0.5, 0.5]);
        // A huge footprint selects the coarsest level: the mean colour (8-bit quantised).
        let s = t.sample(0.3, 0.7, 100.0);
        assert!((s[0] - 0.5).abs() < 0.5 / 255.0 + 1e-6 && (s[2] - 0.5).abs() < 0.5 / 255.0 + 1e-6);
    }

    #[test]
    fn same_seed_same_texture() {
        let a = TextureBuilder::new(64, 7)
            .build(Pattern::Plaster, [0.6, 0.5, 0.4])
            .expect("build");
        let b = TextureBuilder::new(64, 7)
            .build(Pattern::Plaster, [0.6, 0.5, 0.4])
            .expect("build");
        let c = TextureBuilder::new(64, 8)
            .build(Pattern::Plaster, [0.6, 0.5, 0.4])
            .expect("build");
        assert_eq!(a.levels[0].texels, b.levels[0].texels);
        assert_ne!(a.levels[0].texels, c.levels[0].texels);
    }

    #[test]
    fn bad_texel_count_is_an_error() {
        assert!(Texture::from_texels(3, 3, vec![[0.0; 3]; 8], true).is_err());
    }
}
