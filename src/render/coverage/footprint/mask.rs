//! The A-buffer mask of a footprint: its 64 sub-pixel positions, and the table
//! of the positions on the inside of an edge, by the edge's direction and
//! distance from the pixel centre (read per crossing edge by `Edges::mask_at`).

use std::sync::OnceLock;

use glam::Vec2;

/// Sub-pixel positions of a coverage mask: 8 rows of 8, row r at y = (r + ½)/8 and
/// shifted in x by its own eighth of a column (`ROW_SHIFT`), so the 64 positions have
/// 64 distinct x and 8 distinct y (n-rooks in x).
pub const MASK_ROWS: usize = 8;
const ROW_SHIFT: [f32; MASK_ROWS] = [
    0.0625, 0.5625, 0.3125, 0.8125, 0.1875, 0.6875, 0.4375, 0.9375,
];

/// Directions in the table of edge masks (`mask_table`), over half a turn: the
/// other half reads the complement.
pub(super) const MASK_ANGLES: usize = 256;
/// Signed distances from the pixel centre in the table, over ±`MASK_REACH`.
pub(super) const MASK_DISTANCES: usize = 128;
/// The farthest an edge crossing a pixel lies from its centre (half its diagonal).
pub(super) const MASK_REACH: f32 = 0.707_2;
/// How far from an edge a mask position may fall on the wrong side of it: the
/// table's direction (within half a bin, ≤ 0.0078 rad at the coarsest, over ≤ 0.62
/// px from the centre) and distance (within half a step of 0.0111 px).
pub const MASK_RESOLUTION: f32 = 0.0105;

/// The mask of the positions on the inside of an edge, for every direction (as the
/// pseudo-angle of `mask_direction`) and distance: looked up per crossing edge
/// and combined with AND, it costs a load where the row-by-row test cost ~230
/// instructions per pixel.
pub(super) fn mask_table() -> &'static [u64] {
    static TABLE: OnceLock<Vec<u64>> = OnceLock::new();
    TABLE.get_or_init(|| {
        let mut table = Vec::with_capacity(MASK_ANGLES * MASK_DISTANCES);
        for a in 0..MASK_ANGLES {
            let t = 1.0 - (2 * a + 1) as f32 / MASK_ANGLES as f32;
            let n = Vec2::new(t, 1.0 - t.abs()).normalize();
            for i in 0..MASK_DISTANCES {
                let d = -MASK_REACH + 2.0 * MASK_REACH * i as f32 / (MASK_DISTANCES - 1) as f32;
                let inside =
                    (0..64).filter(|&bit| n.dot(mask_position(bit) - Vec2::splat(0.5)) + d >= 0.0);
                table.push(inside.fold(0u64, |m, bit| m | 1 << bit));
            }
        }
        table
    })
}

/// Where an edge of unit normal `n` reads the mask table: its row, and whether it
/// reads it flipped (negated distance, complemented mask) since the table holds
/// the half turn of normals with y > 0 (or y = 0, x > 0). Directions are binned
/// by the pseudo-angle x/(|x| + y), which needs no trigonometry.
#[cfg(test)]
pub(super) fn mask_direction(n: Vec2) -> (u32, bool) {
    let flip = n.y < 0.0 || (n.y == 0.0 && n.x < 0.0);
    let n = if flip { -n } else { n };
    let t = n.x / (n.x.abs() + n.y);
    let a = (((1.0 - t) * 0.5 * MASK_ANGLES as f32) as usize).min(MASK_ANGLES - 1);
    ((a * MASK_DISTANCES) as u32, flip)
}

/// The pixel-local position of mask bit `8·row + column`.
pub fn mask_position(bit: u32) -> Vec2 {
    let (row, column) = ((bit / 8) as usize, bit % 8);
    Vec2::new(
        (column as f32 + ROW_SHIFT[row]) / 8.0,
        (row as f32 + 0.5) / 8.0,
    )
}
