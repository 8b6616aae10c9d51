//! Nearest point on a triangle mesh, for giving loaded strands the skin normal at
//! their roots (N_O of docs/model.md §4) when their file carries none.
//!
//! A uniform grid over the mesh's bounds holds every triangle in each cell its box
//! touches; a query visits shells of cells around the point's cell outward and
//! stops once the nearest triangle found is closer than anything in the next
//! shell can be. The point-triangle distance is Ericson's region test (Real-Time
//! Collision Detection, §5.1.5), which returns barycentrics directly.

use glam::{IVec3, Vec3};

use super::mesh::TriMesh;

pub struct ClosestPoint<'a> {
    mesh: &'a TriMesh,
    lo: Vec3,
    cell: f32,
    dims: IVec3,
    /// Cell c's triangles are `items[starts[c] .. starts[c + 1]]`.
    starts: Vec<u32>,
    items: Vec<u32>,
}

/// The nearest point of a mesh: its triangle, barycentrics (of vertices b and c)
/// and squared distance.
#[derive(Clone, Copy, Debug)]
pub struct Nearest {
    pub triangle: usize,
    pub u: f32,
    pub v: f32,
    pub distance_sq: f32,
}

impl<'a> ClosestPoint<'a> {
    pub fn new(mesh: &'a TriMesh) -> Self {
        let mut lo = Vec3::splat(f32::INFINITY);
        let mut hi = Vec3::splat(f32::NEG_INFINITY);
        for p in &mesh.positions {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        let n = mesh.triangle_count().max(1);
        let size = (hi - lo).max(Vec3::splat(1e-6));
        // About two triangles per cell on a surface: cells ~ n, spread over the
        // box's volume.
        let cell = ((size.x * size.y * size.z) / n as f32).cbrt().max(1e-6);
        let dims = ((size / cell).ceil().as_ivec3()).clamp(IVec3::ONE, IVec3::splat(256));
        let cell = (size / dims.as_vec3()).max_element();
        let cells = (dims.x * dims.y * dims.z) as usize;
        let mut counts = vec![0u32; cells + 1];
        let range = |g: &Self, t: usize| {
            let [a, b, c] = mesh.triangle(t);
            (g.cell_of(a.min(b).min(c)), g.cell_of(a.max(b).max(c)))
        };
        let mut grid = Self {
            mesh,
            lo,
            cell,
            dims,
            starts: Vec::new(),
            items: Vec::new(),
        };
        for t in 0..mesh.triangle_count() {
            let (a, b) = range(&grid, t);
            grid.for_cells(a, b, |c| counts[c] += 1);
        }
        let mut starts = vec![0u32; cells + 1];
        for c in 0..cells {
            starts[c + 1] = starts[c] + counts[c];
        }
        let mut fill = starts.clone();
        let mut items = vec![0u32; starts[cells] as usize];
        for t in 0..mesh.triangle_count() {
            let (a, b) = range(&grid, t);
            grid.for_cells(a, b, |c| {
                items[fill[c] as usize] = t as u32;
                fill[c] += 1;
            });
        }
        grid.starts = starts;
        grid.items = items;
        grid
    }

    fn cell_of(&self, p: Vec3) -> IVec3 {
        ((p - self.lo) / self.cell)
            .floor()
            .as_ivec3()
            .clamp(IVec3::ZERO, self.dims - 1)
    }

    fn index(&self, c: IVec3) -> usize {
        ((c.z * self.dims.y + c.y) * self.dims.x + c.x) as usize
    }

    fn for_cells(&self, a: IVec3, b: IVec3, mut f: impl FnMut(usize)) {
        for z in a.z..=b.z {
            for y in a.y..=b.y {
                for x in a.x..=b.x {
                    f(self.index(IVec3::new(x, y, z)));
                }
            }
        }
    }

    /// The mesh's nearest point to `p`, or None for a mesh without triangles.
    pub fn nearest(&self, p: Vec3) -> Option<Nearest> {
        if self.mesh.triangle_count() == 0 || !p.is_finite() {
            return None;
        }
        let home = self.cell_of(p);
        let mut best: Option<Nearest> = None;
        let max_ring = self.dims.max_element();
        for ring in 0..=max_ring {
            let lo = home - IVec3::splat(ring);
            let hi = home + IVec3::splat(ring);
            for z in lo.z..=hi.z {
                for y in lo.y..=hi.y {
                    for x in lo.x..=hi.x {
                        let c = IVec3::new(x, y, z);
                        let on_shell = (c - home).abs().max_element() == ring;
                        if !on_shell || c.cmplt(IVec3::ZERO).any() || c.cmpge(self.dims).any() {
                            continue;
                        }
                        let i = self.index(c);
                        for &t in &self.items[self.starts[i] as usize..self.starts[i + 1] as usize]
                        {
                            let hit = closest_on_triangle(p, self.mesh.triangle(t as usize));
                            if best.is_none_or(|b| hit.2 < b.distance_sq) {
                                best = Some(Nearest {
                                    triangle: t as usize,
                                    u: hit.0,
                                    v: hit.1,
                                    distance_sq: hit.2,
                                });
                            }
                        }
                    }
                }
            }
            // Everything beyond this shell is at least the distance from p to the
            // shell's outer faces away (p may lie outside the grid: then the
            // clamped home cell gives a bound from inside, so keep a margin of 0).
            if let Some(b) = best {
                let inner = p - self.lo - (home - IVec3::splat(ring)).as_vec3() * self.cell;
                let outer = (home + IVec3::splat(ring + 1)).as_vec3() * self.cell - (p - self.lo);
                let margin = inner.min(outer).min_element().max(0.0);
                if b.distance_sq <= margin * margin {
                    break;
                }
            }
        }
        best
    }
}

/// Barycentrics (of b and c) and squared distance of the point of triangle abc
/// nearest to p.
fn closest_on_triangle(p: Vec3, [a, b, c]: [Vec3; 3]) -> (f32, f32, f32) {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    let at = |u: f32, v: f32| (u, v, (a + ab * u + ac * v - p).length_squared());
    if d1 <= 0.0 && d2 <= 0.0 {
        return at(0.0, 0.0);
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return at(1.0, 0.0);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let u = d1 / (d1 - d3);
        return at(u, 0.0);
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return at(0.0, 1.0);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let v = d2 / (d2 - d6);
        return at(0.0, v);
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return at(1.0 - w, w);
    }
    let denom = va + vb + vc;
    // Degenerate (zero-area or NaN) triangles answer their first vertex.
    if denom.is_nan() || denom.abs() <= 0.0 {
        return at(0.0, 0.0);
    }
    at(vb / denom, vc / denom)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn brute_force(mesh: &TriMesh, p: Vec3) -> f32 {
        (0..mesh.triangle_count())
            .map(|t| closest_on_triangle(p, mesh.triangle(t)).2)
            .fold(f32::INFINITY, f32::min)
    }

    #[test]
    fn grid_answers_what_every_triangle_answers() {
        let mesh = TriMesh::sphere(Vec3::new(0.3, -0.2, 0.1), 1.0, 24);
        let grid = ClosestPoint::new(&mesh);
        let mut rng = Rng::new(5);
        for _ in 0..400 {
            // Near the surface, deep inside and far outside.
            let p = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * 6.0 - 3.0;
            let got = grid.nearest(p).unwrap();
            let want = brute_force(&mesh, p);
            assert!(
                (got.distance_sq - want).abs() <= 1e-5 * want.max(1.0),
                "{p}: grid {} brute {want}",
                got.distance_sq
            );
        }
    }

    #[test]
    fn triangle_regions_give_the_nearest_feature() {
        let tri = [Vec3::ZERO, Vec3::X, Vec3::Y];
        let (u, v, d) = closest_on_triangle(Vec3::new(0.25, 0.25, 2.0), tri);
        assert_eq!((u, v, d), (0.25, 0.25, 4.0));
        let (u, v, _) = closest_on_triangle(Vec3::new(-1.0, -1.0, 0.0), tri);
        assert_eq!((u, v), (0.0, 0.0));
        let (u, v, d) = closest_on_triangle(Vec3::new(1.0, 1.0, 0.0), tri);
        assert!((u - 0.5).abs() < 1e-6 && (v - 0.5).abs() < 1e-6 && (d - 0.5).abs() < 1e-6);
    }
}
