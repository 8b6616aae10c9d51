//! Ambient occlusion against references that do not use the ray tracer: closed
//! forms for a strand above an infinite plane and for a point beside a parallel
//! strand, and a quadrature with an independent ray–round-cone test for a point
//! on a sphere under a shell of strands. Every comparison is at 1e-3 absolute,
//! with stratified samples in independent replicas: the replicas' spread gives the
//! standard error, and each test first checks that 4 standard errors fit in 1e-3
//! (so noise cannot fail it, and a bias of 1e-3 cannot pass it).
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

use furgather::accel::offset_origin;
use furgather::accel::SceneAccel;
use furgather::render::aov::open_directions;
use furgather::rng::Rng;
use furgather::scene::{Fur, TriMesh};
use furgather::shading::sampling::cosine_hemisphere;
use glam::Vec3;

const TOLERANCE: f64 = 1e-3;
const REPLICAS: u32 = 8;

/// Jittered samples on a side × side grid of the unit square, one replica.
fn stratified(side: u32, rng: &mut Rng) -> Vec<(f32, f32)> {
    let mut out = Vec::with_capacity((side * side) as usize);
    for j in 0..side {
        for i in 0..side {
            out.push((
                (i as f32 + rng.next_f32()) / side as f32,
                (j as f32 + rng.next_f32()) / side as f32,
            ));
        }
    }
    out
}

/// Mean and standard error over replicas of the open fraction `f(samples)`.
fn replicated(side: u32, seed: u64, mut f: impl FnMut(&[(f32, f32)]) -> f64) -> (f64, f64) {
    let mut rng = Rng::new(seed);
    let values: Vec<f64> = (0..REPLICAS)
        .map(|_| f(&stratified(side, &mut rng)))
        .collect();
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (var / n).sqrt())
}

/// The AO estimator's open fraction at a surface point (the real path: the
/// renderer's ray offset, hemisphere sampler and occlusion query).
fn ao(
    accel: &SceneAccel,
    p: Vec3,
    n: Vec3,
    radius: f32,
    extent: f32,
    side: u32,
    seed: u64,
) -> (f64, f64) {
    let origin = offset_origin(p, n, radius, extent);
    replicated(side, seed, |s| {
        open_directions(accel, origin, n, s.iter().copied()) as f64 / s.len() as f64
    })
}

fn check(what: &str, (mean, se): (f64, f64), reference: f64, reference_se: f64) {
    let sigma = (se * se + reference_se * reference_se).sqrt();
    assert!(
        4.0 * sigma <= TOLERANCE,
        "{what}: 4σ = {:.2e} does not resolve {TOLERANCE:e}; take more samples",
        4.0 * sigma
    );
    assert!(
        (mean - reference).abs() <= TOLERANCE,
        "{what}: AO {mean:.5} ± {se:.1e}, reference {reference:.5} ± {reference_se:.1e}"
    );
}

fn one_strand(points: Vec<Vec3>, radius: f32) -> (Vec<Vec3>, Vec<f32>, Vec3, Vec3) {
    let n = points.len();
    (points, vec![radius; n], Vec3::Y, Vec3::ONE)
}

#[test]
fn a_strand_above_an_infinite_plane_sees_the_upper_half_space() {
    // The plane blocks every downward direction, whatever the height, so the open
    // cosine-weighted fraction about n is the part of n's hemisphere above the
    // horizon: (1 + n·Y)/2. The strand's own round surface never blocks (it lies
    // below the tangent plane at the point). A 2000-unit plane leaves open below
    // the horizon a band under 1e-4 rad wide, well inside the tolerance.
    let r = 0.01;
    let h = 0.1;
    let skin = TriMesh::plane(Vec3::ZERO, 2000.0, 1);
    let fur = Fur::from_polylines(vec![one_strand(
        vec![Vec3::new(-1.0, h, 0.0), Vec3::new(1.0, h, 0.0)],
        r,
    )]);
    let accel = SceneAccel::build(&fur, Some(&skin), true, true);
    for deg in [0.0f32, 45.0, 90.0, 135.0, 180.0] {
        let a = deg.to_radians();
        let n = Vec3::new(0.0, a.cos(), a.sin());
        let p = Vec3::new(0.0, h, 0.0) + r * n;
        let est = ao(&accel, p, n, r, 1.0, 96, 1 + deg as u64);
        check(
            &format!("{deg}° from up"),
            est,
            0.5 * (1.0 + n.y as f64),
            0.0,
        );
    }
}

#[test]
fn a_point_beside_a_parallel_strand_loses_the_angle_it_subtends() {
    // Strands along z, radius r, axes at x = 0 and x = D. Seen along the axis, a
    // direction of azimuth φ is blocked iff φ lies within ±α of the direction φ₀
    // from the point to the other axis, α = asin(r / D′) (an infinite cylinder
    // stops every ray whose projection points at its circle). With the normal n in
    // the cross-section at azimuth φn, the cosine-weighted measure of the
    // directions of azimuth in a set A is ½ ∫_A max(0, cos(φ − φn)) dφ (the polar
    // factor ∫ sin²ψ dψ = π/2 over the 1/π normalisation), so the open fraction is
    // 1 − ½ [sin(u) ]  over A ∩ [φn − π/2, φn + π/2] in u = φ − φn.
    // Strands 400·D long are infinite to ~1e-8 (escaping rays have ψ < D′/L).
    let r = 0.01f32;
    let d = 0.05f32;
    let half_length = 10.0;
    let fur = Fur::from_polylines(vec![
        one_strand(
            vec![
                Vec3::new(0.0, 0.0, -half_length),
                Vec3::new(0.0, 0.0, half_length),
            ],
            r,
        ),
        one_strand(
            vec![
                Vec3::new(d, 0.0, -half_length),
                Vec3::new(d, 0.0, half_length),
            ],
            r,
        ),
    ]);
    let accel = SceneAccel::build(&fur, None, true, false);
    for deg in [0.0f64, 30.0, 60.0, 85.0, 120.0] {
        let phi_n = deg.to_radians();
        let n = Vec3::new(phi_n.cos() as f32, phi_n.sin() as f32, 0.0);
        let p = r * n;
        let c = glam::DVec2::new(d as f64 - p.x as f64, -p.y as f64);
        let phi0 = c.y.atan2(c.x);
        let alpha = (r as f64 / c.length()).asin();
        let lo = (phi0 - alpha - phi_n).max(-std::f64::consts::FRAC_PI_2);
        let hi = (phi0 + alpha - phi_n).min(std::f64::consts::FRAC_PI_2);
        let blocked = if hi > lo {
            0.5 * (hi.sin() - lo.sin())
        } else {
            0.0
        };
        let est = ao(&accel, p, n, r, 1.0, 160, 7 + deg as u64);
        check(
            &format!("normal {deg}° from the neighbour"),
            est,
            1.0 - blocked,
            0.0,
        );
    }
}

/// Distance from a point to the half-line o + t·d, t ≥ 0 (d unit).
fn distance_to_ray(c: Vec3, o: Vec3, d: Vec3) -> f32 {
    let t = (c - o).dot(d).max(0.0);
    (o + d * t - c).length()
}

/// Does the half-line meet the round cone (convex hull of the spheres (a, ra) and
/// (b, rb))? The cone is the union over s ∈ [0, 1] of spheres at a + s(b − a) with
/// radius ra + s(rb − ra); the distance from the half-line to that centre is convex
/// in s and the radius linear, so g(s) = distance − radius is convex and the ray
/// hits iff min g ≤ 0, found by ternary search. Nothing of the renderer's
/// intersection code is used.
fn hits_round_cone(o: Vec3, d: Vec3, a: Vec3, ra: f32, b: Vec3, rb: f32) -> bool {
    let bound = 0.5 * (b - a).length() + ra.max(rb);
    if distance_to_ray(0.5 * (a + b), o, d) > bound {
        return false;
    }
    let g = |s: f32| distance_to_ray(a + (b - a) * s, o, d) - (ra + (rb - ra) * s);
    let (mut lo, mut hi) = (0.0f32, 1.0f32);
    for _ in 0..60 {
        let m1 = lo + (hi - lo) / 3.0;
        let m2 = hi - (hi - lo) / 3.0;
        if g(m1) < g(m2) {
            hi = m2;
        } else {
            lo = m1;
        }
    }
    g(0.5 * (lo + hi)).min(g(0.0)).min(g(1.0)) <= 0.0
}

#[test]
fn a_point_on_a_sphere_under_a_shell_of_strands_matches_quadrature() {
    // Grown fur (tapered, bent, jittered round cones) on a unit sphere, kept within
    // 0.45 rad of a skin point; the point is a facet's centroid with the facet's
    // normal, so the convex skin itself blocks nothing of its hemisphere and the
    // reference needs only the strands.
    let skin = TriMesh::sphere(Vec3::ZERO, 1.0, 32);
    let grown = Fur::grow(
        &skin,
        &furgather::scene::GrowParams {
            strands: 12_000,
            segments: 6,
            length: 0.25,
            length_variation: 0.2,
            root_radius: 0.006,
            tip_radius: 0.0015,
            bend_direction: Vec3::NEG_Y,
            bend: 0.3,
            curl_radius: 0.0,
            curl_turns: 0.0,
            jitter_rad: 0.07,
            color_variation: 0.0,
            seed: 4,
        },
    );
    let tri = (0..skin.triangle_count())
        .find(|&t| {
            let [a, b, c] = skin.triangle(t);
            let centroid = (a + b + c) / 3.0;
            centroid.y > 0.93 && centroid.y < 0.96
        })
        .unwrap();
    let [a, b, c] = skin.triangle(tri);
    let p = (a + b + c) / 3.0;
    let n = skin.face_normal(tri);
    let near: Vec<_> = (0..grown.strand_count())
        .filter(|&s| {
            grown.points[grown.point_range(s).start]
                .normalize()
                .dot(p.normalize())
                > 0.45f32.cos()
        })
        .map(|s| {
            let r = grown.point_range(s);
            (
                grown.points[r.clone()].to_vec(),
                grown.radii[r].to_vec(),
                grown.root_normals[s],
                Vec3::ONE,
            )
        })
        .collect();
    assert!(near.len() > 300, "{} strands", near.len());
    let fur = Fur::from_polylines(near);
    let accel = SceneAccel::build(&fur, Some(&skin), true, true);
    let extent = 1.25;

    let segments: Vec<(Vec3, f32, Vec3, f32)> = (0..fur.strand_count())
        .flat_map(|s| {
            let r = fur.point_range(s);
            (r.start..r.end - 1)
                .map(|i| {
                    (
                        fur.points[i],
                        fur.radii[i],
                        fur.points[i + 1],
                        fur.radii[i + 1],
                    )
                })
                .collect::<Vec<_>>()
        })
        // Only what reaches above the point's tangent plane can block its hemisphere.
        .filter(|&(a, ra, b, rb)| {
            let bound = 0.5 * (b - a).length() + ra.max(rb);
            (0.5 * (a + b) - p).dot(n) > -bound
        })
        .collect();
    // The estimator and the quadrature see the same directions, so their
    // difference is the difference of the two occlusion tests alone, with a
    // standard error from its own spread over the replicas; the sampler itself is
    // checked against the closed forms above.
    let origin = offset_origin(p, n, 0.0, extent);
    let mut absolute = (0.0, 0.0);
    let diff = replicated(96, 21, |samples| {
        let est = open_directions(&accel, origin, n, samples.iter().copied()) as f64;
        let reference = samples
            .iter()
            .filter(|&&(u1, u2)| {
                let d = cosine_hemisphere(n, u1, u2);
                !segments
                    .iter()
                    .any(|&(a, ra, b, rb)| hits_round_cone(origin, d, a, ra, b, rb))
            })
            .count() as f64;
        absolute = (est / samples.len() as f64, reference / samples.len() as f64);
        (est - reference) / samples.len() as f64
    });
    // The shell is a real occluder, not an empty sky.
    assert!(absolute.1 < 0.9, "reference AO {}", absolute.1);
    check(
        &format!(
            "under the shell (AO {:.4}, quadrature {:.4})",
            absolute.0, absolute.1
        ),
        diff,
        0.0,
        0.0,
    );
}
