//! The octahedral map of unit directions onto a square grid of `side`² cells:
//! |x| + |y| + |z| = 1 projected onto (x, y), the z < 0 half folded over the
//! diamond's edges. Cells are nearly equal in solid angle, and a direction's
//! cell is found in a few operations; the skin bounds' plane table and the
//! environment's oriented tables are both indexed by it.

use glam::Vec3;

/// The cell of a direction (any length but zero) on a grid of `side`² cells.
#[inline]
pub fn cell_of(n: Vec3, side: usize) -> usize {
    let l1 = n.x.abs() + n.y.abs() + n.z.abs();
    let (mut u, mut v) = (n.x / l1, n.y / l1);
    if n.z < 0.0 {
        (u, v) = ((1.0 - v.abs()).copysign(u), (1.0 - u.abs()).copysign(v));
    }
    let at = |w: f32| (((w + 1.0) * 0.5 * side as f32) as usize).min(side - 1);
    at(v) * side + at(u)
}

/// The unit direction at the centre of a cell of a grid of `side`² cells.
pub fn cell_direction(cell: usize, side: usize) -> Vec3 {
    let at = |i: usize| (i as f32 + 0.5) / side as f32 * 2.0 - 1.0;
    let (u, v) = (at(cell % side), at(cell / side));
    let z = 1.0 - u.abs() - v.abs();
    let (x, y) = if z < 0.0 {
        ((1.0 - v.abs()).copysign(u), (1.0 - u.abs()).copysign(v))
    } else {
        (u, v)
    };
    Vec3::new(x, y, z).normalize()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// A cell's centre direction lands back in that cell, on coarse and fine grids.
    #[test]
    fn a_cells_direction_lies_in_the_cell() {
        for side in [1, 2, 8, 128] {
            for cell in 0..side * side {
                assert_eq!(
                    cell_of(cell_direction(cell, side), side),
                    cell,
                    "side {side}"
                );
            }
        }
        let mut rng = Rng::new(3);
        for _ in 0..1000 {
            let n = crate::testing::random_unit(&mut rng);
            assert!(cell_of(n, 8) < 64);
        }
    }
}
