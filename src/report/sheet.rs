//! Contact sheets: images side by side, for comparisons of models and occlusion
//! modes, each pane labelled in a small built-in bitmap font.

use glam::Vec3;

use crate::render::Image;

/// Places `images` left to right with a `gap_px` dark gutter; heights may differ
/// (shorter images are padded at the bottom).
pub fn side_by_side(images: &[Image], gap_px: u32) -> Image {
    let width = images.iter().map(|i| i.width).sum::<u32>()
        + gap_px * images.len().saturating_sub(1) as u32;
    let height = images.iter().map(|i| i.height).max().unwrap_or(0);
    let mut sheet = Image::new(width.max(1), height.max(1));
    sheet.pixels.fill(Vec3::splat(0.02));
    let mut x0 = 0;
    for img in images {
        for y in 0..img.height {
            for x in 0..img.width {
                sheet.pixels[(y * sheet.width + x0 + x) as usize] =
                    img.pixels[(y * img.width + x) as usize];
            }
        }
        x0 += img.width + gap_px;
    }
    sheet
}

/// 5×7 glyphs, one row per byte (bit 4 is the left column), for the characters that
/// labels use: letters, digits, '-', '(', ')', '.', '/', '%'; anything else is a space.
fn glyph(c: char) -> [u8; 7] {
    match c.to_ascii_lowercase() {
        'a' => [
            0b00000, 0b00000, 0b01110, 0b00001, 0b01111, 0b10001, 0b01111,
        ],
        'b' => [
            0b10000, 0b10000, 0b10110, 0b11001, 0b10001, 0b10001, 0b11110,
        ],
        'c' => [
            0b00000, 0b00000, 0b01110, 0b10000, 0b10000, 0b10001, 0b01110,
        ],
        'd' => [
            0b00001, 0b00001, 0b01101, 0b10011, 0b10001, 0b10001, 0b01111,
        ],
        'e' => [
            0b00000, 0b00000, 0b01110, 0b10001, 0b11111, 0b10000, 0b01110,
        ],
        'f' => [
            0b00110, 0b01001, 0b01000, 0b11100, 0b01000, 0b01000, 0b01000,
        ],
        'g' => [
            0b00000, 0b01111, 0b10001, 0b10001, 0b01111, 0b00001, 0b01110,
        ],
        'h' => [
            0b10000, 0b10000, 0b10110, 0b11001, 0b10001, 0b10001, 0b10001,
        ],
        'i' => [
            0b00100, 0b00000, 0b01100, 0b00100, 0b00100, 0b00100, 0b01110,
        ],
        'j' => [
            0b00010, 0b00000, 0b00110, 0b00010, 0b00010, 0b10010, 0b01100,
        ],
        'k' => [
            0b10000, 0b10000, 0b10010, 0b10100, 0b11000, 0b10100, 0b10010,
        ],
        'l' => [
            0b01100, 0b00100, 0b00100, 0b00100, 0b00100, 0b00100, 0b01110,
        ],
        'm' => [
            0b00000, 0b00000, 0b11010, 0b10101, 0b10101, 0b10001, 0b10001,
        ],
        'n' => [
            0b00000, 0b00000, 0b10110, 0b11001, 0b10001, 0b10001, 0b10001,
        ],
        'o' => [
            0b00000, 0b00000, 0b01110, 0b10001, 0b10001, 0b10001, 0b01110,
        ],
        'p' => [
            0b00000, 0b00000, 0b11110, 0b10001, 0b11110, 0b10000, 0b10000,
        ],
        'q' => [
            0b00000, 0b00000, 0b01101, 0b10011, 0b01111, 0b00001, 0b00001,
        ],
        'r' => [
            0b00000, 0b00000, 0b10110, 0b11001, 0b10000, 0b10000, 0b10000,
        ],
        's' => [
            0b00000, 0b00000, 0b01110, 0b10000, 0b01110, 0b00001, 0b11110,
        ],
        't' => [
            0b01000, 0b01000, 0b11100, 0b01000, 0b01000, 0b01001, 0b00110,
        ],
        'u' => [
            0b00000, 0b00000, 0b10001, 0b10001, 0b10001, 0b10011, 0b01101,
        ],
        'v' => [
            0b00000, 0b00000, 0b10001, 0b10001, 0b10001, 0b01010, 0b00100,
        ],
        'w' => [
            0b00000, 0b00000, 0b10001, 0b10001, 0b10101, 0b10101, 0b01010,
        ],
        'x' => [
            0b00000, 0b00000, 0b10001, 0b01010, 0b00100, 0b01010, 0b10001,
        ],
        'y' => [
            0b00000, 0b00000, 0b10001, 0b10001, 0b01111, 0b00001, 0b01110,
        ],
        'z' => [
            0b00000, 0b00000, 0b11111, 0b00010, 0b00100, 0b01000, 0b11111,
        ],
        '-' => [
            0b00000, 0b00000, 0b00000, 0b11111, 0b00000, 0b00000, 0b00000,
        ],
        '0' => [
            0b01110, 0b10001, 0b10011, 0b10101, 0b11001, 0b10001, 0b01110,
        ],
        '1' => [
            0b00100, 0b01100, 0b00100, 0b00100, 0b00100, 0b00100, 0b01110,
        ],
        '2' => [
            0b01110, 0b10001, 0b00001, 0b00010, 0b00100, 0b01000, 0b11111,
        ],
        '3' => [
            0b11111, 0b00010, 0b00100, 0b00010, 0b00001, 0b10001, 0b01110,
        ],
        '4' => [
            0b00010, 0b00110, 0b01010, 0b10010, 0b11111, 0b00010, 0b00010,
        ],
        '5' => [
            0b11111, 0b10000, 0b11110, 0b00001, 0b00001, 0b10001, 0b01110,
        ],
        '6' => [
            0b00110, 0b01000, 0b10000, 0b11110, 0b10001, 0b10001, 0b01110,
        ],
        '7' => [
            0b11111, 0b00001, 0b00010, 0b00100, 0b01000, 0b01000, 0b01000,
        ],
        '8' => [
            0b01110, 0b10001, 0b10001, 0b01110, 0b10001, 0b10001, 0b01110,
        ],
        '9' => [
            0b01110, 0b10001, 0b10001, 0b01111, 0b00001, 0b00010, 0b01100,
        ],
        '(' => [
            0b00010, 0b00100, 0b01000, 0b01000, 0b01000, 0b00100, 0b00010,
        ],
        ')' => [
            0b01000, 0b00100, 0b00010, 0b00010, 0b00010, 0b00100, 0b01000,
        ],
        '.' => [
            0b00000, 0b00000, 0b00000, 0b00000, 0b00000, 0b01100, 0b01100,
        ],
        '/' => [
            0b00001, 0b00010, 0b00010, 0b00100, 0b01000, 0b01000, 0b10000,
        ],
        '%' => [
            0b11001, 0b11010, 0b00010, 0b00100, 0b01000, 0b01011, 0b10011,
        ],
        _ => [0; 7],
    }
}

/// Writes `text` into the image's top-left corner, white on a dark box, at `scale`
/// pixels per font pixel.
pub fn label(img: &mut Image, s: &str, scale: u32) {
    let (cw, ch) = (6 * scale, 9 * scale);
    let box_w = (s.chars().count() as u32 * cw + 2 * scale).min(img.width);
    let box_h = ch.min(img.height);
    for y in 0..box_h {
        for x in 0..box_w {
            let p = &mut img.pixels[(y * img.width + x) as usize];
            *p *= 0.25;
        }
    }
    text(img, scale, scale, s, scale, Vec3::ONE);
}

/// Draws `s` with its top-left corner at (x0, y0), clipped to the image.
pub fn text(img: &mut Image, x0: u32, y0: u32, s: &str, scale: u32, color: Vec3) {
    let cw = 6 * scale;
    for (i, c) in s.chars().enumerate() {
        let rows = glyph(c);
        for (ry, bits) in rows.iter().enumerate() {
            for rx in 0..5u32 {
                if bits & (1 << (4 - rx)) == 0 {
                    continue;
                }
                for sy in 0..scale {
                    for sx in 0..scale {
                        let x = x0 + i as u32 * cw + rx * scale + sx;
                        let y = y0 + ry as u32 * scale + sy;
                        if x < img.width && y < img.height {
                            img.pixels[(y * img.width + x) as usize] = color;
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn panes_land_where_expected() {
        let mut a = Image::new(2, 2);
        a.pixels.fill(Vec3::ONE);
        let mut b = Image::new(3, 1);
        b.pixels.fill(Vec3::splat(0.5));
        let s = side_by_side(&[a, b], 1);
        assert_eq!((s.width, s.height), (6, 2));
        assert_eq!(s.pixels[0], Vec3::ONE);
        assert_eq!(s.pixels[2], Vec3::splat(0.02));
        assert_eq!(s.pixels[3], Vec3::splat(0.5));
        assert_eq!(
            s.pixels[6 + 3],
            Vec3::splat(0.02),
            "padding below the shorter pane"
        );
    }

    #[test]
    fn every_label_character_has_its_own_glyph() {
        // What study labels print: "rays 4 spp", "coverage (masks)", "rho 0.25".
        let chars: Vec<char> = ('a'..='z')
            .chain('0'..='9')
            .chain("-()./%".chars())
            .collect();
        for &c in &chars {
            assert!(glyph(c).iter().any(|&row| row != 0), "{c:?} has no glyph");
        }
        for (i, &a) in chars.iter().enumerate() {
            for &b in &chars[i + 1..] {
                assert_ne!(glyph(a), glyph(b), "{a:?} and {b:?} look the same");
            }
        }
        assert_eq!(glyph(' '), [0; 7]);
    }
}
