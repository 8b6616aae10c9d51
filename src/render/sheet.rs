//! Contact sheets: images side by side, for comparisons (models now, occlusion modes
//! next). The order of the panes is the order of the variants; the CLI prints it.

use glam::Vec3;

use super::image::Image;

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
}
