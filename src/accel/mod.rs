//! Acceleration structures (obvhs CWBVH) over strand segments and skin triangles, and
//! the ray queries the render passes use: closest hit and occlusion.

pub mod round_cone;
pub mod support;
pub mod triangle;

use std::time::{Duration, Instant};

use glam::{Vec3, Vec3A};
use obvhs::{aabb::Aabb, cwbvh::CwBvh, ray::Ray, BvhBuildParams};

use crate::scene::{Fur, TriMesh};
use round_cone::RoundCone;
use support::{SkinBound, SkinBounds};

/// Strand segments in BVH order, so a leaf's primitive index reads them directly.
pub struct HairBvh {
    bvh: CwBvh,
    cones: Vec<RoundCone>,
    /// Global segment id (index of its first point in `Fur::points`) per BVH slot.
    segment_point: Vec<u32>,
    segment_strand: Vec<u32>,
    segments: usize,
    /// Unit tangent per point index (of the segment starting there); degenerate
    /// segments borrow a neighbour's so a zero vector never reaches shading.
    tangents: Vec<Vec3>,
}

pub struct SkinBvh {
    tris: TriBvh,
    /// Planes no skin point lies above and a ball inside, for rays the geometry
    /// decides; built only for frames whose gather rays meet the skin
    /// (`SceneAccel::build_skin_bounds`).
    bounds: Option<SkinBounds>,
    bounds_built: bool,
}

/// Triangles in BVH order, each with an id (its index in a mesh, or its emitter).
pub struct TriBvh {
    bvh: CwBvh,
    tris: Vec<[Vec3; 3]>,
    ids: Vec<u32>,
}

impl TriBvh {
    /// None when there are no triangles.
    pub fn build(tris: &[[Vec3; 3]], ids: &[u32]) -> Option<Self> {
        if tris.is_empty() {
            return None;
        }
        let prims: Vec<obvhs::triangle::Triangle> = tris
            .iter()
            .map(|t| obvhs::triangle::Triangle {
                v0: t[0].into(),
                v1: t[1].into(),
                v2: t[2].into(),
            })
            .collect();
        let bvh = obvhs::cwbvh::builder::build_cwbvh_from_tris(
            &prims,
            build_params(),
            &mut Duration::default(),
        );
        let order = &bvh.primitive_indices;
        Some(Self {
            tris: order.iter().map(|&i| tris[i as usize]).collect(),
            ids: order.iter().map(|&i| ids[i as usize]).collect(),
            bvh,
        })
    }

    /// Nearest hit and its triangle's id.
    pub fn closest(
        &self,
        origin: Vec3,
        dir: Vec3,
        tmin: f32,
        tmax: f32,
    ) -> Option<(triangle::TriHit, u32)> {
        self.closest_slot(origin, dir, tmin, tmax)
            .map(|(h, slot)| (h, self.ids[slot]))
    }

    /// Nearest hit and where its triangle sits in `tris` (and `ids`).
    fn closest_slot(
        &self,
        origin: Vec3,
        dir: Vec3,
        tmin: f32,
        tmax: f32,
    ) -> Option<(triangle::TriHit, usize)> {
        let ray = Ray::new(Vec3A::from(origin), Vec3A::from(dir), tmin, tmax);
        let mut best = None;
        let mut hit = obvhs::ray::RayHit::none();
        self.bvh.ray_traverse(ray, &mut hit, |r, id| {
            match triangle::intersect(&self.tris[id], origin, dir, r.tmin, r.tmax) {
                Some(h) => {
                    best = Some((h, id));
                    h.t
                }
                None => f32::INFINITY,
            }
        });
        best
    }

    pub fn occluded(&self, origin: Vec3, dir: Vec3, tmin: f32, tmax: f32) -> bool {
        let ray = Ray::new(Vec3A::from(origin), Vec3A::from(dir), tmin, tmax);
        !self.bvh.ray_traverse_miss(ray, |r, id| {
            triangle::intersect(&self.tris[id], origin, dir, r.tmin, r.tmax)
                .map_or(f32::INFINITY, |h| h.t)
        })
    }
}

/// Emissive triangles of every emitter; a triangle's id is its emitter.
pub struct ObjectBvh(TriBvh);

impl ObjectBvh {
    pub fn build(emitters: &[crate::scene::Emitter]) -> Option<Self> {
        let mut tris = Vec::new();
        let mut owner = Vec::new();
        for (e, em) in emitters.iter().enumerate() {
            for i in 0..em.mesh.triangle_count() {
                tris.push(em.mesh.triangle(i));
                owner.push(e as u32);
            }
        }
        TriBvh::build(&tris, &owner).map(Self)
    }

    /// Nearest emitter hit: its distance, emitter and the triangle's unit normal.
    pub fn closest(&self, origin: Vec3, dir: Vec3, tmin: f32, tmax: f32) -> Option<ObjectHit> {
        let tris = &self.0;
        tris.closest_slot(origin, dir, tmin, tmax).map(|(h, slot)| {
            let [a, b, c] = tris.tris[slot];
            ObjectHit {
                t: h.t,
                emitter: tris.ids[slot],
                normal: (b - a).cross(c - a).normalize_or_zero(),
            }
        })
    }
}

/// Where a ray meets an emissive object first.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ObjectHit {
    pub t: f32,
    pub emitter: u32,
    pub normal: Vec3,
}

/// What the frame needs, built by the plan: any BVH may be absent.
#[derive(Default)]
pub struct SceneAccel {
    pub hair: Option<HairBvh>,
    pub skin: Option<SkinBvh>,
    pub objects: Option<ObjectBvh>,
    /// The environment's importance table (not a BVH, but built and kept alike).
    pub env: Option<crate::scene::env_sampling::EnvSampler>,
    /// The emitters' area sampler, built with the object BVH.
    pub emitters: Option<crate::scene::emitter_sampling::EmitterSampler>,
    /// The groom's density field, for density-field occlusion only.
    pub density: Option<crate::density::DensityField>,
    pub hair_build_secs: f64,
    pub skin_build_secs: f64,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Hit {
    Strand {
        t: f32,
        strand: u32,
        /// Index in `Fur::points` of the segment's first point.
        point: u32,
        /// Fraction along the segment, 0..=1.
        s: f32,
    },
    Skin {
        t: f32,
        tri: u32,
        u: f32,
        v: f32,
    },
}

impl Hit {
    pub fn t(&self) -> f32 {
        match *self {
            Hit::Strand { t, .. } | Hit::Skin { t, .. } => t,
        }
    }
}

/// Geometry at a hit, as shading needs it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceHit {
    pub position: Vec3,
    /// Strands: the radial normal (perpendicular to the tangent); skin: its normal.
    pub normal: Vec3,
    /// Strands: unit tangent, root to tip; skin: zero.
    pub tangent: Vec3,
    /// Strand id, or u32::MAX on skin.
    pub strand: u32,
    /// Strand parameter (normalised arc length), 0 on skin.
    pub strand_t: f32,
    /// Strand radius at the hit, 0 on skin.
    pub radius: f32,
}

impl SurfaceHit {
    /// No surface: what a background fragment carries.
    pub const NONE: SurfaceHit = SurfaceHit {
        position: Vec3::ZERO,
        normal: Vec3::ZERO,
        tangent: Vec3::ZERO,
        strand: u32::MAX,
        strand_t: 0.0,
        radius: 0.0,
    };
}

fn build_params() -> BvhBuildParams {
    // Measured on paper.toml: very fast to slow builds trace within 10% of each
    // other (closest-hit traversal through dense fur dominates), so build fast.
    BvhBuildParams::fast_build()
}

impl HairBvh {
    pub fn build(fur: &Fur) -> Self {
        let mut cones = Vec::with_capacity(fur.segment_count());
        let mut points = Vec::with_capacity(fur.segment_count());
        let mut strands = Vec::with_capacity(fur.segment_count());
        let mut tangents = vec![Vec3::ZERO; fur.points.len()];
        for s in 0..fur.strand_count() {
            let range = fur.point_range(s);
            for i in range.start..range.end - 1 {
                let (a, b) = (fur.points[i], fur.points[i + 1]);
                cones.push(RoundCone {
                    a,
                    b,
                    ra: fur.radii[i],
                    rb: fur.radii[i + 1],
                });
                points.push(i as u32);
                strands.push(s as u32);
            }
            for (t, w) in tangents[range.start..range.end]
                .iter_mut()
                .zip(fur.points[range.clone()].windows(2))
            {
                *t = (w[1] - w[0]).try_normalize().unwrap_or(Vec3::ZERO);
            }
            fill_degenerate_tangents(
                &mut tangents[range.start..range.end - 1],
                fur.root_normals[s],
            );
            // The tip point owns no segment; give it the last one's tangent.
            tangents[range.end - 1] = tangents[range.end.saturating_sub(2).max(range.start)];
        }
        let aabbs: Vec<Aabb> = cones
            .iter()
            .map(|c| {
                let (lo, hi) = c.bounds();
                Aabb::new(lo.into(), hi.into())
            })
            .collect();
        let bvh =
            obvhs::cwbvh::builder::build_cwbvh(&aabbs, build_params(), &mut Duration::default());
        let order: Vec<usize> = bvh.primitive_indices.iter().map(|&p| p as usize).collect();
        Self {
            cones: order.iter().map(|&i| cones[i]).collect(),
            segment_point: order.iter().map(|&i| points[i]).collect(),
            segment_strand: order.iter().map(|&i| strands[i]).collect(),
            segments: cones.len(),
            tangents,
            bvh,
        }
    }

    pub fn segment_count(&self) -> usize {
        self.segments
    }

    fn closest(&self, origin: Vec3, dir: Vec3, tmin: f32, tmax: f32) -> Option<Hit> {
        if self.cones.is_empty() {
            return None;
        }
        let ray = Ray::new(Vec3A::from(origin), Vec3A::from(dir), tmin, tmax);
        let mut best: Option<Hit> = None;
        let mut hit = obvhs::ray::RayHit::none();
        self.bvh.ray_traverse(ray, &mut hit, |r, id| {
            match self.cones[id].intersect(origin, dir, r.tmin, r.tmax) {
                Some(h) => {
                    best = Some(Hit::Strand {
                        t: h.t,
                        strand: self.segment_strand[id],
                        point: self.segment_point[id],
                        s: h.s,
                    });
                    h.t
                }
                None => f32::INFINITY,
            }
        });
        best
    }

    fn occluded(&self, origin: Vec3, dir: Vec3, tmin: f32, tmax: f32) -> bool {
        self.occluded_except(origin, dir, tmin, tmax, None)
    }

    /// As `occluded`, with the segments of strand `skip` (if any) left out.
    fn occluded_except(
        &self,
        origin: Vec3,
        dir: Vec3,
        tmin: f32,
        tmax: f32,
        skip: Option<u32>,
    ) -> bool {
        if self.cones.is_empty() {
            return false;
        }
        let ray = Ray::new(Vec3A::from(origin), Vec3A::from(dir), tmin, tmax);
        !self.bvh.ray_traverse_miss(ray, |r, id| {
            if Some(self.segment_strand[id]) == skip {
                return f32::INFINITY;
            }
            self.cones[id]
                .intersect(origin, dir, r.tmin, r.tmax)
                .map_or(f32::INFINITY, |h| h.t)
        })
    }
}

/// Zero tangents (zero-length segments) take the nearest valid one along the strand;
/// a strand with no valid segment at all takes its root normal.
fn fill_degenerate_tangents(tangents: &mut [Vec3], fallback: Vec3) {
    let Some(first) = tangents.iter().position(|t| *t != Vec3::ZERO) else {
        tangents.fill(fallback.try_normalize().unwrap_or(Vec3::Y));
        return;
    };
    let mut last = tangents[first];
    for t in tangents.iter_mut() {
        if *t == Vec3::ZERO {
            *t = last;
        } else {
            last = *t;
        }
    }
}

impl SkinBvh {
    /// None for a mesh without triangles.
    pub fn build(mesh: &TriMesh) -> Option<Self> {
        let tris: Vec<[Vec3; 3]> = (0..mesh.triangle_count())
            .map(|i| mesh.triangle(i))
            .collect();
        let ids: Vec<u32> = (0..tris.len() as u32).collect();
        TriBvh::build(&tris, &ids).map(|tris| Self {
            tris,
            bounds: None,
            bounds_built: false,
        })
    }

    fn closest(&self, origin: Vec3, dir: Vec3, tmin: f32, tmax: f32) -> Option<Hit> {
        self.tris
            .closest(origin, dir, tmin, tmax)
            .map(|(h, tri)| Hit::Skin {
                t: h.t,
                tri,
                u: h.u,
                v: h.v,
            })
    }

    fn occluded(&self, origin: Vec3, dir: Vec3, tmin: f32, tmax: f32) -> bool {
        self.tris.occluded(origin, dir, tmin, tmax)
    }
}

impl SceneAccel {
    /// Builds the BVHs that are asked for (and that have something in them).
    pub fn build(fur: &Fur, skin: Option<&TriMesh>, want_hair: bool, want_skin: bool) -> Self {
        let mut accel = SceneAccel::default();
        if want_hair && !fur.is_empty() {
            let t = Instant::now();
            accel.hair = Some(HairBvh::build(fur));
            accel.hair_build_secs = t.elapsed().as_secs_f64();
        }
        if let (true, Some(mesh)) = (want_skin, skin) {
            if mesh.triangle_count() > 0 {
                let t = Instant::now();
                accel.skin = SkinBvh::build(mesh);
                accel.skin_build_secs = t.elapsed().as_secs_f64();
            }
        }
        accel
    }

    /// Builds the skin's bounds from `mesh` (the one the skin BVH was built from)
    /// unless they are built already; the seconds it took, or None when there was
    /// nothing to do.
    pub fn build_skin_bounds(&mut self, mesh: &TriMesh) -> Option<f64> {
        let skin = self.skin.as_mut().filter(|s| !s.bounds_built)?;
        let t = Instant::now();
        skin.bounds = SkinBounds::new(&mesh.positions, &mesh.indices);
        skin.bounds_built = true;
        Some(t.elapsed().as_secs_f64())
    }

    /// The skin bounds' inner ball and bounding radius (the ball's is 0 when the
    /// skin is open or its centre outside it); None without bounds.
    pub fn skin_bounds_summary(&self) -> Option<(f32, f32)> {
        let b = self.skin.as_ref()?.bounds.as_ref()?;
        Some((b.inner_radius(), b.radius()))
    }

    /// A plane near unit `normal` that the whole skin lies below (`SkinBound::NONE`
    /// without skin): rays leaving above it skip the skin BVH.
    pub fn skin_plane(&self, normal: Vec3) -> SkinBound {
        self.skin
            .as_ref()
            .and_then(|s| s.bounds.as_ref())
            .map_or(SkinBound::NONE, |b| b.plane(normal))
    }

    /// Closest hit on skin or hair. Skin is traced first so its distance culls
    /// every strand behind it.
    pub fn closest(&self, origin: Vec3, dir: Vec3, tmin: f32, tmax: f32) -> Option<Hit> {
        let skin = self
            .skin
            .as_ref()
            .and_then(|s| s.closest(origin, dir, tmin, tmax));
        let limit = skin.map_or(tmax, |h| h.t());
        let hair = self
            .hair
            .as_ref()
            .and_then(|h| h.closest(origin, dir, tmin, limit));
        hair.or(skin)
    }

    /// True if anything (skin or hair) lies on the ray within (tmin, tmax).
    pub fn occluded(&self, origin: Vec3, dir: Vec3, tmin: f32, tmax: f32) -> bool {
        self.skin
            .as_ref()
            .is_some_and(|s| s.occluded(origin, dir, tmin, tmax))
            || self
                .hair
                .as_ref()
                .is_some_and(|h| h.occluded(origin, dir, tmin, tmax))
    }

    /// Nearest skin hit, ignoring hair.
    pub fn skin_closest(&self, origin: Vec3, dir: Vec3) -> Option<Hit> {
        self.skin
            .as_ref()
            .and_then(|s| s.closest(origin, dir, 0.0, f32::INFINITY))
    }

    /// The BVH alone, without the skin's bounds: the reference they are tested
    /// against (passes ask `skin_occluded_beyond`).
    #[cfg(test)]
    pub fn skin_occluded(&self, origin: Vec3, dir: Vec3, tmin: f32, tmax: f32) -> bool {
        self.skin
            .as_ref()
            .is_some_and(|s| s.occluded(origin, dir, tmin, tmax))
    }

    /// Whether the skin blocks unit `dir` from `origin` within (0, tmax), the BVH
    /// skipped where `plane` (from `skin_plane`) or the skin's bounds decide it.
    #[inline]
    pub fn skin_occluded_beyond(
        &self,
        plane: &SkinBound,
        origin: Vec3,
        dir: Vec3,
        tmax: f32,
    ) -> bool {
        let Some(skin) = &self.skin else {
            return false;
        };
        if plane.clears(origin, dir) {
            return false;
        }
        skin.bounds
            .as_ref()
            .and_then(|b| b.decide(origin, dir, tmax))
            .unwrap_or_else(|| skin.occluded(origin, dir, 0.0, tmax))
    }

    pub fn hair_occluded(&self, origin: Vec3, dir: Vec3, tmin: f32, tmax: f32) -> bool {
        self.hair
            .as_ref()
            .is_some_and(|h| h.occluded(origin, dir, tmin, tmax))
    }

    /// As `hair_occluded`, ignoring the segments of strand `skip`.
    pub fn hair_occluded_except(
        &self,
        origin: Vec3,
        dir: Vec3,
        tmin: f32,
        tmax: f32,
        skip: Option<u32>,
    ) -> bool {
        self.hair
            .as_ref()
            .is_some_and(|h| h.occluded_except(origin, dir, tmin, tmax, skip))
    }

    /// Shading geometry of a hit along (origin, dir).
    pub fn surface(
        &self,
        hit: &Hit,
        origin: Vec3,
        dir: Vec3,
        fur: &Fur,
        skin: Option<&TriMesh>,
    ) -> SurfaceHit {
        let position = origin + dir * hit.t();
        match *hit {
            Hit::Strand {
                strand, point, s, ..
            } => {
                let i = point as usize;
                let tangent = self.hair.as_ref().map_or(Vec3::Y, |h| h.tangents[i]);
                let cone = RoundCone {
                    a: fur.points[i],
                    b: fur.points[i + 1],
                    ra: fur.radii[i],
                    rb: fur.radii[i + 1],
                };
                let n = cone.normal_at(position);
                let radial = (n - tangent * n.dot(tangent))
                    .try_normalize()
                    .unwrap_or_else(|| tangent.any_orthonormal_vector());
                SurfaceHit {
                    position,
                    normal: radial,
                    tangent,
                    strand,
                    strand_t: fur.arc_t[i] + s * (fur.arc_t[i + 1] - fur.arc_t[i]),
                    radius: fur.radii[i] + s * (fur.radii[i + 1] - fur.radii[i]),
                }
            }
            Hit::Skin { tri, u, v, .. } => {
                let normal = skin.map_or(Vec3::Y, |m| m.normal_at(tri as usize, u, v));
                SurfaceHit {
                    position,
                    normal,
                    tangent: Vec3::ZERO,
                    strand: u32::MAX,
                    strand_t: 0.0,
                    radius: 0.0,
                }
            }
        }
    }
}

/// Moves a ray origin off the surface along its normal: by 1% of the strand radius
/// on hair (a neighbour strand closer than that is touching), by 1e-5 of the scene on
/// skin, and always by more than the position's own rounding error.
pub fn offset_origin(p: Vec3, n: Vec3, radius: f32, extent: f32) -> Vec3 {
    let scale = if radius > 0.0 {
        0.01 * radius
    } else {
        1e-5 * extent
    };
    let rounding = 16.0 * f32::EPSILON * p.abs().max_element();
    p + n * (scale + rounding)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::fur::GrowParams;

    fn straight_fur() -> Fur {
        // Two parallel strands along +Y, 0.1 apart in x.
        Fur::from_polylines(vec![
            (
                vec![
                    Vec3::ZERO,
                    Vec3::new(0.0, 0.5, 0.0),
                    Vec3::new(0.0, 1.0, 0.0),
                ],
                vec![0.02, 0.015, 0.01],
                Vec3::Y,
                Vec3::ONE,
            ),
            (
                vec![
                    Vec3::new(0.1, 0.0, 0.0),
                    Vec3::new(0.1, 0.5, 0.0),
                    Vec3::new(0.1, 1.0, 0.0),
                ],
                vec![0.02, 0.015, 0.01],
                Vec3::Y,
                Vec3::ONE,
            ),
        ])
    }

    #[test]
    fn bvh_finds_the_strand_a_ray_goes_through_and_misses_beside_it() {
        let fur = straight_fur();
        let accel = SceneAccel::build(&fur, None, true, true);
        let hit = accel
            .closest(Vec3::new(0.1, 0.75, 2.0), Vec3::NEG_Z, 0.0, f32::INFINITY)
            .unwrap();
        let Hit::Strand { strand, s, t, .. } = hit else {
            panic!("{hit:?}")
        };
        assert_eq!(strand, 1);
        assert!((s - 0.5).abs() < 1e-3);
        let r = 0.0125f32;
        assert!((t - (2.0 - r)).abs() < 1e-4, "{t}");
        let surf = accel.surface(&hit, Vec3::new(0.1, 0.75, 2.0), Vec3::NEG_Z, &fur, None);
        assert!((surf.strand_t - 0.75).abs() < 1e-3);
        assert!(surf.normal.dot(Vec3::Z) > 0.999);
        assert!(surf.tangent.dot(Vec3::Y) > 0.999);
        assert!(accel
            .closest(Vec3::new(0.05, 0.75, 2.0), Vec3::NEG_Z, 0.0, f32::INFINITY)
            .is_none());
        assert!(accel.occluded(Vec3::new(0.0, 0.2, 2.0), Vec3::NEG_Z, 0.0, f32::INFINITY));
        assert!(!accel.occluded(Vec3::new(0.0, 0.2, 2.0), Vec3::NEG_Z, 0.0, 1.5));
    }

    /// Two meshes as one skin.
    fn merged(a: &TriMesh, b: &TriMesh) -> TriMesh {
        let mut m = a.clone();
        let n = a.positions.len() as u32;
        m.positions.extend(&b.positions);
        m.normals.extend(&b.normals);
        m.indices.extend(b.indices.iter().map(|t| t.map(|i| i + n)));
        m
    }

    #[test]
    fn the_skin_bounds_answer_as_the_bvh_does_where_they_answer() {
        let sphere = TriMesh::sphere(Vec3::ZERO, 1.0, 48);
        // Closed but not convex: two overlapping balls (their inner faces included).
        let pair = merged(&sphere, &TriMesh::sphere(Vec3::new(1.2, 0.5, 0.0), 0.8, 32));
        // Open: the sphere less a band of triangles.
        let mut open = sphere.clone();
        open.indices.drain(2000..2400);
        let mut rng = crate::rng::Rng::new(17);
        for (name, mesh, min_decided) in [
            ("convex", &sphere, 0.8),
            ("concave", &pair, 0.4),
            ("open", &open, 0.3),
        ] {
            let mut accel = SceneAccel::build(&Fur::default(), Some(mesh), false, true);
            accel.build_skin_bounds(mesh);
            let bounds = accel.skin.as_ref().and_then(|s| s.bounds.as_ref()).unwrap();
            let (mut decided, mut hits, n) = (0, 0, 40_000);
            for i in 0..n {
                // Fur-like origins: over a random face, up to 0.3 out along its normal.
                let tri = (rng.next_u32() as usize) % mesh.triangle_count();
                let [a, b, c] = mesh.triangle(tri);
                let (u, v) = (rng.next_f32(), rng.next_f32());
                let (u, v) = if u + v > 1.0 {
                    (1.0 - u, 1.0 - v)
                } else {
                    (u, v)
                };
                let normal = mesh.face_normal(tri);
                let origin = a + (b - a) * u + (c - a) * v + normal * (0.3 * rng.next_f32());
                let dir = crate::testing::random_unit(&mut rng);
                let tmax = if i % 4 == 0 {
                    0.5 * rng.next_f32()
                } else {
                    f32::INFINITY
                };
                let plane = accel.skin_plane(normal);
                let truth = accel.skin_occluded(origin, dir, 0.0, tmax);
                let fast = accel.skin_occluded_beyond(&plane, origin, dir, tmax);
                assert_eq!(fast, truth, "{name}: origin {origin} dir {dir} tmax {tmax}");
                if plane.clears(origin, dir) || bounds.decide(origin, dir, tmax).is_some() {
                    decided += 1;
                }
                hits += truth as u32;
            }
            // Not vacuous: both answers occur, and the bounds decide most rays.
            assert!(hits > n / 10 && hits < n * 9 / 10, "{name}: {hits} hits");
            let share = decided as f64 / n as f64;
            assert!(share > min_decided, "{name}: bounds decided {share}");
        }
    }

    #[test]
    fn closest_hit_matches_brute_force_over_all_segments() {
        let skin = TriMesh::sphere(Vec3::ZERO, 1.0, 24);
        let fur = Fur::grow(
            &skin,
            &GrowParams {
                strands: 3000,
                segments: 6,
                length: 0.3,
                length_variation: 0.2,
                root_radius: 0.01,
                tip_radius: 0.002,
                bend_direction: Vec3::NEG_Y,
                bend: 0.3,
                curl_radius: 0.02,
                curl_turns: 1.0,
                jitter_rad: 0.1,
                color_variation: 0.0,
                seed: 1,
            },
        );
        let accel = SceneAccel::build(&fur, Some(&skin), true, true);
        let mut rng = crate::rng::Rng::new(3);
        let mut hits = 0;
        for _ in 0..500 {
            let o = Vec3::new(rng.next_f32() * 3.0 - 1.5, rng.next_f32() * 3.0 - 1.5, 4.0);
            let d =
                (Vec3::new(rng.next_f32() - 0.5, rng.next_f32() - 0.5, 0.0) * 2.0 - o).normalize();
            let got = accel.closest(o, d, 0.0, f32::INFINITY);
            let mut brute: Option<(f32, u32)> = None;
            for s in 0..fur.strand_count() {
                let r = fur.point_range(s);
                for i in r.start..r.end - 1 {
                    let c = RoundCone {
                        a: fur.points[i],
                        b: fur.points[i + 1],
                        ra: fur.radii[i],
                        rb: fur.radii[i + 1],
                    };
                    if let Some(h) = c.intersect(o, d, 0.0, f32::INFINITY) {
                        if brute.is_none_or(|b| h.t < b.0) {
                            brute = Some((h.t, s as u32));
                        }
                    }
                }
            }
            for ti in 0..skin.triangle_count() {
                if let Some(h) = triangle::intersect(&skin.triangle(ti), o, d, 0.0, f32::INFINITY) {
                    if brute.is_none_or(|b| h.t < b.0) {
                        brute = Some((h.t, u32::MAX));
                    }
                }
            }
            match (got, brute) {
                (Some(g), Some((bt, _))) => {
                    hits += 1;
                    assert_eq!(g.t(), bt);
                }
                (None, None) => {}
                other => panic!("{other:?}"),
            }
        }
        assert!(hits > 200);
    }

    #[test]
    fn rays_leaving_a_strand_are_not_occluded_by_it_but_are_by_a_neighbour() {
        let fur = straight_fur();
        let accel = SceneAccel::build(&fur, None, true, false);
        let mut rng = crate::rng::Rng::new(12);
        let o = Vec3::new(0.05, 0.5, 2.0);
        let hit = accel
            .closest(Vec3::new(0.0, 0.5, 2.0), Vec3::NEG_Z, 0.0, f32::INFINITY)
            .unwrap();
        let surf = accel.surface(&hit, Vec3::new(0.0, 0.5, 2.0), Vec3::NEG_Z, &fur, None);
        let origin = super::offset_origin(surf.position, surf.normal, surf.radius, 1.0);
        let mut blocked = 0;
        for _ in 0..5000 {
            // Cosine-weighted about the normal: the normal plus a uniform unit
            // vector, normalised, has density cos θ / π.
            let d = (surf.normal + crate::testing::random_unit(&mut rng)).normalize();
            // Strand 0's own surface never stops it; strand 1 (0.1 away along +x) may.
            if accel.hair_occluded(origin, d, 0.0, f32::INFINITY) {
                blocked += 1;
                let h = accel.closest(origin, d, 0.0, f32::INFINITY).unwrap();
                assert!(matches!(h, Hit::Strand { strand: 1, .. }), "{h:?}");
            }
        }
        let _ = o;
        // Toward +x the neighbour fills a real solid angle, so some rays are blocked.
        let toward = (Vec3::new(0.1, 0.5, 0.0) - origin).normalize();
        assert!(accel.hair_occluded(origin, toward, 0.0, f32::INFINITY));
        assert!(blocked < 5000);
    }

    #[test]
    fn degenerate_segments_get_a_neighbours_tangent() {
        let fur = Fur::from_polylines(vec![(
            vec![
                Vec3::ZERO,
                Vec3::ZERO,
                Vec3::new(0.0, 0.0, 1.0),
                Vec3::new(0.0, 0.0, 1.0),
            ],
            vec![0.01; 4],
            Vec3::Y,
            Vec3::ONE,
        )]);
        let hair = HairBvh::build(&fur);
        for t in &hair.tangents {
            assert!(
                (t.length() - 1.0).abs() < 1e-6 && t.dot(Vec3::Z) > 0.999,
                "{t}"
            );
        }
        let point = Fur::from_polylines(vec![(
            vec![Vec3::ONE; 3],
            vec![0.01; 3],
            Vec3::X,
            Vec3::ONE,
        )]);
        let hair = HairBvh::build(&point);
        assert!(hair.tangents.iter().all(|t| *t == Vec3::X));
    }
}
