//! Planes the whole skin lies below, from its support function h(m) = max over its
//! vertices v of m·v: a ray that stays above m·x = h(m) cannot meet the skin, so the
//! skin BVH need not be asked. Gather rays from hair points out in the coat are
//! mostly such rays, and a miss is the BVH's slowest answer (it visits every box the
//! ray crosses; a hit stops at the first triangle).
//!
//! When the skin is closed (every edge shared by an even number of triangles), a
//! ball inside it answers the other way: a ray through the ball must cross the
//! surface, so it is occluded without a search. Hits from a hair point above the
//! skin are the other slow case: the ray skims the boxes of the surface before it
//! meets a triangle.
//!
//! Exact, not an approximation: each test only answers where the geometry decides,
//! with a margin far above rounding. On a convex skin nearly every ray qualifies; on
//! a concave or open one fewer do, and the rest are traced as before.

use glam::Vec3;

use crate::scene::octahedral;

/// Vertices per leaf box of the support search.
const LEAF: usize = 16;

/// Cells per side of the octahedral direction table (16,384 directions, 256 KiB).
const CELLS: usize = 128;

/// Boxes over spatially sorted vertices, paired level by level up to one root,
/// searched by branch and bound.
struct SupportTree {
    points: Vec<Vec3>,
    /// levels[0] bounds runs of LEAF points; levels[k + 1][i] bounds levels[k][2i]
    /// and levels[k][2i + 1]. The last level has one box.
    levels: Vec<Vec<(Vec3, Vec3)>>,
}

/// m·p summed in one fixed order, so a box's bound (below) dominates every point in
/// it term by term: rounding is monotone, so the bound never falls below the value.
#[inline]
fn dot(m: Vec3, p: Vec3) -> f32 {
    m.x * p.x + m.y * p.y + m.z * p.z
}

#[inline]
fn box_support(lo: Vec3, hi: Vec3, m: Vec3) -> f32 {
    (m.x * lo.x).max(m.x * hi.x) + (m.y * lo.y).max(m.y * hi.y) + (m.z * lo.z).max(m.z * hi.z)
}

/// Spreads the low 10 bits of `v` to every third bit (Morton order).
fn spread_bits(v: u32) -> u32 {
    let mut x = v & 0x3ff;
    x = (x | (x << 16)) & 0x030000ff;
    x = (x | (x << 8)) & 0x0300f00f;
    x = (x | (x << 4)) & 0x030c30c3;
    (x | (x << 2)) & 0x09249249
}

impl SupportTree {
    /// `points` must be non-empty and finite.
    fn new(mut points: Vec<Vec3>) -> Self {
        let (lo, hi) = bounds(&points);
        let scale = 1023.0 / (hi - lo).max_element().max(f32::MIN_POSITIVE);
        let key = |p: &Vec3| {
            let q = ((*p - lo) * scale).as_uvec3();
            spread_bits(q.x) | (spread_bits(q.y) << 1) | (spread_bits(q.z) << 2)
        };
        points.sort_by_key(key);
        let leaves: Vec<(Vec3, Vec3)> = points.chunks(LEAF).map(bounds).collect();
        let mut levels = vec![leaves];
        while let Some(last) = levels.last().filter(|l| l.len() > 1) {
            let next = last
                .chunks(2)
                .map(|pair| {
                    pair.iter()
                        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), b| {
                            (lo.min(b.0), hi.max(b.1))
                        })
                })
                .collect();
            levels.push(next);
        }
        Self { points, levels }
    }

    /// max over the points of m·p, exactly.
    fn support(&self, m: Vec3) -> f32 {
        // Depth-first, better child first; a pop pushes at most two, so the stack
        // never holds more than one entry per level plus one.
        let mut stack = [(0u8, 0u32); 66];
        let top = self.levels.len() - 1;
        stack[0] = (top as u8, 0);
        let mut len = 1;
        let mut best = f32::NEG_INFINITY;
        while len > 0 {
            len -= 1;
            let (level, i) = (stack[len].0 as usize, stack[len].1 as usize);
            let (lo, hi) = self.levels[level][i];
            // A NaN bound compares false, so it is searched, never pruned.
            if box_support(lo, hi, m) <= best {
                continue;
            }
            if level == 0 {
                let run = &self.points[i * LEAF..((i + 1) * LEAF).min(self.points.len())];
                for p in run {
                    best = best.max(dot(m, *p));
                }
                continue;
            }
            let below = &self.levels[level - 1];
            let (a, b) = (2 * i, 2 * i + 1);
            if b >= below.len() {
                stack[len] = ((level - 1) as u8, a as u32);
                len += 1;
                continue;
            }
            let (sa, sb) = (
                box_support(below[a].0, below[a].1, m),
                box_support(below[b].0, below[b].1, m),
            );
            let (first, second) = if sa >= sb { (a, b) } else { (b, a) };
            stack[len] = ((level - 1) as u8, second as u32);
            stack[len + 1] = ((level - 1) as u8, first as u32);
            len += 2;
        }
        best
    }
}

fn bounds(points: &[Vec3]) -> (Vec3, Vec3) {
    points
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(*p), hi.max(*p))
        })
}

/// Octahedral cell of a direction (any length but zero) in the plane table.
#[inline]
fn cell_of(n: Vec3) -> usize {
    octahedral::cell_of(n, CELLS)
}

/// The unit direction at a plane-table cell's centre.
fn cell_direction(cell: usize) -> Vec3 {
    octahedral::cell_direction(cell, CELLS)
}

/// A half-space holding the whole skin: normal·x ≤ offset for every skin point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SkinBound {
    pub normal: Vec3,
    pub offset: f32,
}

impl SkinBound {
    /// Bounds nothing: every ray is traced.
    pub const NONE: SkinBound = SkinBound {
        normal: Vec3::ZERO,
        offset: f32::INFINITY,
    };

    /// True when the ray provably misses the skin: it starts strictly above the plane
    /// and never moves down along its normal, so every point of it stays above.
    #[inline]
    pub fn clears(&self, origin: Vec3, dir: Vec3) -> bool {
        self.normal.dot(dir) >= 0.0 && self.normal.dot(origin) > self.offset
    }
}

/// The skin's support in a table of directions about the centre of its bounds, and
/// a ball about the same centre inside it.
pub struct SkinBounds {
    centre: Vec3,
    /// Farthest vertex from the centre.
    radius: f32,
    /// A ball about the centre wholly inside a closed skin (0 when the skin is open,
    /// or the centre is outside it or too near it).
    inner_radius: f32,
    /// Per octahedral cell: its direction g and h(g) − g·centre, margin included.
    table: Vec<(Vec3, f32)>,
    /// Relative slack for the rounding of the ray tests (scaled by their reach).
    slack: f32,
}

impl SkinBounds {
    /// None without points, or with a non-finite one: no plane can then be trusted.
    /// Indices out of range leave the inner ball out.
    pub fn new(points: &[Vec3], triangles: &[[u32; 3]]) -> Option<Self> {
        if points.is_empty() || !points.iter().all(|p| p.is_finite()) {
            return None;
        }
        let (lo, hi) = bounds(points);
        let centre = (lo + hi) * 0.5;
        let radius = points.iter().fold(0.0f32, |r, p| r.max(p.distance(centre)));
        let inner_radius = inner_ball(points, triangles, centre).map_or(0.0, |r| {
            r * (1.0 - 1e-4) - 1e-5 * (radius + centre.abs().max_element())
        });
        let tree = SupportTree::new(points.iter().map(|p| *p - centre).collect());
        // ~100 ulp of the largest coordinate: far above the rounding of any dot
        // product here, far below any visible gap between fur and skin.
        let slack = 1e-5;
        let margin = slack * (radius + centre.abs().max_element()).max(f32::MIN_POSITIVE);
        use rayon::prelude::*;
        let table = (0..CELLS * CELLS)
            .into_par_iter()
            .map(|c| {
                let g = cell_direction(c);
                (g, tree.support(g) + margin)
            })
            .collect();
        Some(Self {
            centre,
            radius,
            inner_radius: inner_radius.max(0.0),
            table,
            slack,
        })
    }

    /// The inner ball's radius (0 when there is none).
    pub fn inner_radius(&self) -> f32 {
        self.inner_radius
    }

    /// The farthest vertex's distance from the centre.
    pub fn radius(&self) -> f32 {
        self.radius
    }

    /// A plane near unit `normal` (its table direction) that no skin point lies above.
    pub fn plane(&self, normal: Vec3) -> SkinBound {
        if !normal.is_finite() || normal == Vec3::ZERO {
            return SkinBound::NONE;
        }
        let (g, centred) = self.table[cell_of(normal)];
        SkinBound {
            normal: g,
            offset: centred + g.dot(self.centre),
        }
    }

    /// Whether the ray (unit `dir`) meets the skin within (0, tmax), where the bounds
    /// decide it: `Some(false)` when it keeps above the plane facing its closest
    /// approach to the centre, `Some(true)` when it passes through the inner ball and
    /// `tmax` reaches past the skin; None otherwise. For a unit m with table
    /// direction g, h(m) ≤ h(g) + |m − g|·radius about the centre, so the table bounds
    /// every direction, not only its own.
    #[inline]
    pub fn decide(&self, origin: Vec3, dir: Vec3, tmax: f32) -> Option<bool> {
        let from_centre = origin - self.centre;
        let t = (-from_centre.dot(dir)).max(0.0);
        let q = from_centre + dir * t;
        let len = q.length();
        // The skin lies within `radius` of the centre, so only t ≤ reach can meet it.
        let reach = (from_centre.length() + self.radius) * 1.001;
        // A closed surface separates the ball from everything outside it and is
        // bounded, so a ray with a point in the ball crosses it at some t in (0,
        // reach], whichever side it starts on.
        if len < self.inner_radius && tmax > reach {
            return Some(true);
        }
        if len.is_nan() || len <= 0.0 {
            return None;
        }
        let m = q / len;
        // Over t ∈ [0, reach] m·(x − c) is linear in t, lowest at one end.
        let lowest = m.dot(from_centre) + m.dot(dir).min(0.0) * reach;
        let (g, centred) = self.table[cell_of(m)];
        let highest = centred + (m - g).length() * self.radius;
        (lowest > highest + self.slack * reach).then_some(false)
    }
}

/// The distance from `centre` to the nearest triangle, if the triangles close a
/// surface (every edge, by exact vertex position, shared an even number of times)
/// and `centre` is inside it (an odd number of crossings, on a ray that passes
/// clear of every edge). None otherwise.
fn inner_ball(points: &[Vec3], triangles: &[[u32; 3]], centre: Vec3) -> Option<f32> {
    if triangles.is_empty() {
        return None;
    }
    let mut ids = std::collections::HashMap::new();
    let mut welded = Vec::with_capacity(points.len());
    for p in points {
        let key = [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()];
        let next = ids.len() as u32;
        welded.push(*ids.entry(key).or_insert(next));
    }
    let mut edges = Vec::with_capacity(triangles.len() * 3);
    let mut tris = Vec::with_capacity(triangles.len());
    for t in triangles {
        let [a, b, c] = t.map(|i| welded.get(i as usize).copied());
        let (Some(a), Some(b), Some(c)) = (a, b, c) else {
            return None;
        };
        for (u, v) in [(a, b), (b, c), (c, a)] {
            if u != v {
                edges.push((u.min(v), u.max(v)));
            }
        }
        tris.push(t.map(|i| points[i as usize]));
    }
    edges.sort_unstable();
    let closed = edges.chunk_by(|x, y| x == y).all(|run| run.len() % 2 == 0);
    if !closed {
        return None;
    }
    // Parity along a few fixed, unremarkable directions; a crossing within 1e-4 of
    // a triangle's edge could be counted twice or not at all, so such a ray is not
    // trusted and the next is tried.
    let directions = [
        Vec3::new(0.5377, 0.8031, 0.2571),
        Vec3::new(-0.3113, 0.1859, 0.9319),
        Vec3::new(0.7072, -0.4471, -0.5476),
    ];
    let inside = directions.iter().find_map(|d| {
        let d = d.normalize();
        let mut crossings = 0u32;
        for t in &tris {
            match crossing(t, centre, d) {
                Crossing::Clear => {}
                Crossing::Through => crossings += 1,
                Crossing::NearEdge => return None,
            }
        }
        Some(crossings % 2 == 1)
    })?;
    if !inside {
        return None;
    }
    let nearest = tris
        .iter()
        .map(|t| closest_on_triangle(t, centre).distance(centre))
        .fold(f32::INFINITY, f32::min);
    (nearest > 0.0 && nearest.is_finite()).then_some(nearest)
}

enum Crossing {
    Clear,
    Through,
    NearEdge,
}

/// Whether the ray from `o` along `d` crosses triangle `v`, Möller–Trumbore with a
/// band of doubt about its edges.
fn crossing(v: &[Vec3; 3], o: Vec3, d: Vec3) -> Crossing {
    const DOUBT: f32 = 1e-4;
    let (e1, e2) = (v[1] - v[0], v[2] - v[0]);
    let p = d.cross(e2);
    let det = e1.dot(p);
    let scale = e1.length() * e2.length();
    if det.abs() <= 1e-6 * scale {
        // In the ray's plane: no crossing, unless the ray runs through it.
        let n = e1.cross(e2);
        return if n.dot(o - v[0]).abs() <= DOUBT * scale.sqrt() {
            Crossing::NearEdge
        } else {
            Crossing::Clear
        };
    }
    let inv = 1.0 / det;
    let s = o - v[0];
    let u = s.dot(p) * inv;
    let q = s.cross(e1);
    let w = d.dot(q) * inv;
    let t = e2.dot(q) * inv;
    let inner = u.min(w).min(1.0 - u - w);
    if t < 0.0 || inner < -DOUBT {
        Crossing::Clear
    } else if inner <= DOUBT || t <= DOUBT * scale.sqrt() {
        Crossing::NearEdge
    } else {
        Crossing::Through
    }
}

/// The point of triangle `v` nearest `p` (Ericson, Real-Time Collision Detection
/// §5.1.5, by Voronoi regions).
fn closest_on_triangle(v: &[Vec3; 3], p: Vec3) -> Vec3 {
    let [a, b, c] = *v;
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = va + vb + vc;
    if denom == 0.0 {
        // Degenerate (zero-area) triangle: its nearest vertex stands in.
        return [a, b, c]
            .into_iter()
            .min_by(|x, y| x.distance_squared(p).total_cmp(&y.distance_squared(p)))
            .unwrap_or(a);
    }
    a + ab * (vb / denom) + ac * (vc / denom)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use crate::testing::random_unit;

    #[test]
    fn support_is_the_brute_force_maximum() {
        let mut rng = Rng::new(11);
        // Clustered runs and a few far outliers, 1003 points: not a multiple of the
        // leaf size, so the last leaf and the unpaired boxes are reached.
        let mut points = Vec::new();
        for c in 0..50 {
            let centre = random_unit(&mut rng) * (1.0 + c as f32 * 0.02);
            for _ in 0..20 {
                points.push(centre + random_unit(&mut rng) * 0.05);
            }
        }
        points.push(Vec3::new(0.0, 7.0, 0.0));
        points.push(Vec3::new(-3.0, -2.0, 5.0));
        points.push(Vec3::new(1.0, 1.0, 1.0));
        let tree = SupportTree::new(points.clone());
        for _ in 0..2000 {
            let m = random_unit(&mut rng);
            let brute = points
                .iter()
                .map(|p| dot(m, *p))
                .fold(f32::NEG_INFINITY, f32::max);
            assert_eq!(tree.support(m), brute, "m {m}");
        }
        let one = SupportTree::new(vec![Vec3::new(1.0, 2.0, 3.0)]);
        assert_eq!(one.support(Vec3::Z), 3.0);
        assert_eq!(one.support(Vec3::NEG_X), -1.0);
    }

    #[test]
    fn octahedral_cells_hold_their_directions() {
        let mut rng = Rng::new(5);
        let mut worst = 0.0f32;
        for _ in 0..20_000 {
            let n = random_unit(&mut rng);
            let g = cell_direction(cell_of(n));
            worst = worst.max((n - g).length());
        }
        // Cells are 2/128 wide in the octahedral square, so a cell's half-diagonal is
        // 0.011; the map stretches that by up to ~3× where the square folds (0.032
        // measured here). Exactness never depends on it, only how often planes clear.
        assert!(worst < 0.04, "a direction {worst} from its cell's centre");
        for axis in [
            Vec3::X,
            Vec3::NEG_X,
            Vec3::Y,
            Vec3::NEG_Y,
            Vec3::Z,
            Vec3::NEG_Z,
        ] {
            assert!(cell_direction(cell_of(axis)).dot(axis) > 0.999, "{axis}");
        }
    }

    #[test]
    fn bad_points_build_nothing_and_bad_normals_clear_nothing() {
        assert!(SkinBounds::new(&[], &[]).is_none());
        let nan = vec![Vec3::ZERO, Vec3::new(f32::NAN, 0.0, 0.0)];
        assert!(SkinBounds::new(&nan, &[]).is_none());
        let bounds = SkinBounds::new(&[Vec3::ZERO, Vec3::ONE], &[[0, 1, 7]]).unwrap();
        assert_eq!(bounds.inner_radius, 0.0, "indices out of range: no ball");
        for n in [Vec3::new(f32::NAN, 0.0, 1.0), Vec3::ZERO] {
            assert!(!bounds.plane(n).clears(Vec3::splat(10.0), Vec3::Z));
        }
        assert!(!SkinBound::NONE.clears(Vec3::splat(1e30), Vec3::Z));
        let inf = f32::INFINITY;
        assert_eq!(bounds.decide(Vec3::splat(f32::NAN), Vec3::Z, inf), None);
        assert_eq!(
            bounds.decide(Vec3::splat(3.0), Vec3::splat(f32::NAN), inf),
            None
        );
        // A plain bound: above it and leaving, cleared; below it, or descending, not.
        let b = bounds.plane(Vec3::Y);
        assert!(b.clears(Vec3::new(0.0, 1.05, 0.0), Vec3::new(0.3, 0.0, 0.95)));
        assert!(!b.clears(Vec3::new(0.0, 1.05, 0.0), Vec3::new(0.0, -0.01, 1.0)));
        assert!(!b.clears(Vec3::new(0.0, 0.99, 0.0), Vec3::Y));
    }

    #[test]
    fn the_inner_ball_needs_a_closed_skin_around_its_centre() {
        use crate::scene::TriMesh;
        let sphere = TriMesh::sphere(Vec3::new(0.3, -0.2, 0.1), 2.0, 24);
        let closed = SkinBounds::new(&sphere.positions, &sphere.indices).unwrap();
        // The faces' nearest approach to the centre: 2·cos of half a band's angle,
        // less a little more where the bands narrow towards the poles.
        assert!(
            closed.inner_radius > 1.98 && closed.inner_radius < 2.0,
            "{}",
            closed.inner_radius
        );
        // One triangle fewer opens a hole: no ball.
        let open = &sphere.indices[1..];
        let bounds = SkinBounds::new(&sphere.positions, open).unwrap();
        assert_eq!(bounds.inner_radius, 0.0);
        // A closed skin whose bounds' centre is outside it (two spheres apart): no ball.
        let a = TriMesh::sphere(Vec3::new(-3.0, 0.0, 0.0), 1.0, 12);
        let b = TriMesh::sphere(Vec3::new(3.0, 0.0, 0.0), 1.0, 12);
        let mut points = a.positions.clone();
        points.extend(&b.positions);
        let n = a.positions.len() as u32;
        let mut tris = a.indices.clone();
        tris.extend(b.indices.iter().map(|t| t.map(|i| i + n)));
        let apart = SkinBounds::new(&points, &tris).unwrap();
        assert_eq!(apart.inner_radius, 0.0);
    }

    #[test]
    fn closest_points_on_a_triangle_match_a_dense_search() {
        let mut rng = Rng::new(9);
        for _ in 0..300 {
            let v = [0; 3].map(|_| random_unit(&mut rng) * 2.0);
            let p = random_unit(&mut rng) * 3.0 * rng.next_f32();
            let got = closest_on_triangle(&v, p).distance(p);
            let mut best = f32::INFINITY;
            let n = 200;
            for i in 0..=n {
                for j in 0..=n - i {
                    let (a, b) = (i as f32 / n as f32, j as f32 / n as f32);
                    let x = v[0] + (v[1] - v[0]) * a + (v[2] - v[0]) * b;
                    best = best.min(x.distance(p));
                }
            }
            // The grid's points are within 4/200·√2/2 of any point of the triangle.
            assert!(got <= best + 1e-5, "{got} > grid {best}");
            assert!(got >= best - 0.03, "{got} far below grid {best}");
        }
    }
}
