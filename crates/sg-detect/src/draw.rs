//! Drawing detections onto an image (pure Rust): a 2-pixel box per detection in a colour per
//! class, and a label `class score` on a filled strip above the box, in a built-in 5x7 font.
//!
//! ```
//! use sg_detect::{draw::draw_detections, BoundingBox, Detection, RgbImage};
//!
//! let mut image = RgbImage::new(64, 48);
//! let person = Detection::new(14, "person", 0.9, BoundingBox::new(10.0, 20.0, 30.0, 20.0));
//! draw_detections(&mut image, &[person]);
//! assert_ne!(image.get_pixel(10, 30).0, [0, 0, 0]); // left edge of the box
//! assert_eq!(image.get_pixel(25, 30).0, [0, 0, 0]); // inside stays untouched
//! ```

use image::{Rgb, RgbImage};

use crate::Detection;

/// A distinct, saturated colour for class `class_id` (golden-angle hue steps).
pub fn class_colour(class_id: usize) -> Rgb<u8> {
    let hue = (class_id as f64 * 137.508) % 360.0;
    let (s, v) = (0.85, 0.95);
    let c = v * s;
    let h = hue / 60.0;
    let x = c * (1.0 - (h % 2.0 - 1.0).abs());
    let (r, g, b) = match h as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    let to_u8 = |f: f64| ((f + m) * 255.0).round().clamp(0.0, 255.0) as u8;
    Rgb([to_u8(r), to_u8(g), to_u8(b)])
}

/// Draws every detection onto `image` (boxes clipped to the image).
pub fn draw_detections(image: &mut RgbImage, detections: &[Detection]) {
    for detection in detections {
        let colour = class_colour(detection.class_id);
        let b = &detection.bbox;
        if !b.is_finite() {
            continue;
        }
        let (x0, y0) = (b.x.round() as i64, b.y.round() as i64);
        let (x1, y1) = (b.right().round() as i64, b.bottom().round() as i64);
        for t in 0..2 {
            draw_hline(image, x0, x1, y0 + t, colour);
            draw_hline(image, x0, x1, y1 - t, colour);
            draw_vline(image, x0 + t, y0, y1, colour);
            draw_vline(image, x1 - t, y0, y1, colour);
        }
        let label = format!("{} {:.2}", detection.label, detection.score);
        let text_w = label.chars().count() as i64 * (GLYPH_W + 1) + 2;
        let text_h = GLYPH_H + 3;
        let strip_y = if y0 - text_h >= 0 { y0 - text_h } else { y0 };
        fill_rect(image, x0, strip_y, x0 + text_w, strip_y + text_h, colour);
        draw_text(image, x0 + 2, strip_y + 2, &label, Rgb([0, 0, 0]));
    }
}

fn put(image: &mut RgbImage, x: i64, y: i64, colour: Rgb<u8>) {
    if x >= 0
        && y >= 0
        && (x as u64) < u64::from(image.width())
        && (y as u64) < u64::from(image.height())
    {
        image.put_pixel(x as u32, y as u32, colour);
    }
}

fn draw_hline(image: &mut RgbImage, x0: i64, x1: i64, y: i64, colour: Rgb<u8>) {
    let max_x = i64::from(image.width());
    for x in x0.max(0)..=x1.min(max_x - 1) {
        put(image, x, y, colour);
    }
}

fn draw_vline(image: &mut RgbImage, x: i64, y0: i64, y1: i64, colour: Rgb<u8>) {
    let max_y = i64::from(image.height());
    for y in y0.max(0)..=y1.min(max_y - 1) {
        put(image, x, y, colour);
    }
}

fn fill_rect(image: &mut RgbImage, x0: i64, y0: i64, x1: i64, y1: i64, colour: Rgb<u8>) {
    for y in y0..y1 {
        draw_hline(image, x0, x1 - 1, y, colour);
    }
}

const GLYPH_W: i64 = 5;
const GLYPH_H: i64 = 7;

/// 5x7 glyphs, one byte per row, bit 4 = leftmost column.
fn glyph(c: char) -> [u8; 7] {
    match c.to_ascii_lowercase() {
        'a' => [0x00, 0x00, 0x0E, 0x01, 0x0F, 0x11, 0x0F],
        'b' => [0x10, 0x10, 0x16, 0x19, 0x11, 0x11, 0x1E],
        'c' => [0x00, 0x00, 0x0E, 0x10, 0x10, 0x11, 0x0E],
        'd' => [0x01, 0x01, 0x0D, 0x13, 0x11, 0x11, 0x0F],
        'e' => [0x00, 0x00, 0x0E, 0x11, 0x1F, 0x10, 0x0E],
        'f' => [0x06, 0x09, 0x08, 0x1C, 0x08, 0x08, 0x08],
        'g' => [0x00, 0x0F, 0x11, 0x11, 0x0F, 0x01, 0x0E],
        'h' => [0x10, 0x10, 0x16, 0x19, 0x11, 0x11, 0x11],
        'i' => [0x04, 0x00, 0x0C, 0x04, 0x04, 0x04, 0x0E],
        'j' => [0x02, 0x00, 0x06, 0x02, 0x02, 0x12, 0x0C],
        'k' => [0x10, 0x10, 0x12, 0x14, 0x18, 0x14, 0x12],
        'l' => [0x0C, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E],
        'm' => [0x00, 0x00, 0x1A, 0x15, 0x15, 0x11, 0x11],
        'n' => [0x00, 0x00, 0x16, 0x19, 0x11, 0x11, 0x11],
        'o' => [0x00, 0x00, 0x0E, 0x11, 0x11, 0x11, 0x0E],
        'p' => [0x00, 0x00, 0x1E, 0x11, 0x1E, 0x10, 0x10],
        'q' => [0x00, 0x00, 0x0D, 0x13, 0x0F, 0x01, 0x01],
        'r' => [0x00, 0x00, 0x16, 0x19, 0x10, 0x10, 0x10],
        's' => [0x00, 0x00, 0x0E, 0x10, 0x0E, 0x01, 0x1E],
        't' => [0x08, 0x08, 0x1C, 0x08, 0x08, 0x09, 0x06],
        'u' => [0x00, 0x00, 0x11, 0x11, 0x11, 0x13, 0x0D],
        'v' => [0x00, 0x00, 0x11, 0x11, 0x11, 0x0A, 0x04],
        'w' => [0x00, 0x00, 0x11, 0x11, 0x15, 0x15, 0x0A],
        'x' => [0x00, 0x00, 0x11, 0x0A, 0x04, 0x0A, 0x11],
        'y' => [0x00, 0x00, 0x11, 0x11, 0x0F, 0x01, 0x0E],
        'z' => [0x00, 0x00, 0x1F, 0x02, 0x04, 0x08, 0x1F],
        '0' => [0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E],
        '1' => [0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E],
        '2' => [0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F],
        '3' => [0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E],
        '4' => [0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02],
        '5' => [0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E],
        '6' => [0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E],
        '7' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08],
        '8' => [0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E],
        '9' => [0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C],
        '.' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x0C, 0x0C],
        '-' => [0x00, 0x00, 0x00, 0x1F, 0x00, 0x00, 0x00],
        '_' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x1F],
        ' ' => [0x00; 7],
        _ => [0x1F, 0x11, 0x11, 0x11, 0x11, 0x11, 0x1F],
    }
}

fn draw_text(image: &mut RgbImage, x: i64, y: i64, text: &str, colour: Rgb<u8>) {
    for (i, c) in text.chars().enumerate() {
        let rows = glyph(c);
        let gx = x + i as i64 * (GLYPH_W + 1);
        for (dy, bits) in rows.iter().enumerate() {
            for dx in 0..GLYPH_W {
                if bits & (0x10 >> dx) != 0 {
                    put(image, gx + dx, y + dy as i64, colour);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::BoundingBox;

    #[test]
    fn boxes_are_drawn_at_their_edges_and_clipped() {
        let mut image = RgbImage::new(40, 40);
        let d = Detection::new(3, "boat", 0.5, BoundingBox::new(-10.0, 5.0, 30.0, 30.0));
        draw_detections(&mut image, &[d]);
        let colour = class_colour(3);
        assert_eq!(*image.get_pixel(20, 20), colour); // right edge x = 20
        assert_eq!(*image.get_pixel(10, 35), colour); // bottom edge y = 35
        assert_eq!(*image.get_pixel(10, 20), Rgb([0, 0, 0])); // inside
        assert_eq!(*image.get_pixel(30, 20), Rgb([0, 0, 0])); // outside
    }

    #[test]
    fn class_colours_differ() {
        let colours: std::collections::HashSet<[u8; 3]> =
            (0..20).map(|i| class_colour(i).0).collect();
        assert_eq!(colours.len(), 20);
    }
}
