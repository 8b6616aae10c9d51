//! The field's optical depth against closed forms that do not use it: a slab of
//! parallel strands crossed at several angles, a uniform radial coat on a sphere,
//! an isolated strand that must not see itself; the tracked transmittance's mean
//! against the slab's closed form and, ray by ray, the quadrature; and the same
//! bits for any thread count.

use glam::Vec3;

use super::*;
use crate::rng::Rng;

/// Vertical strands (along +Y) of radius `r` on a square grid of `spacing` over
/// [−w/2, w/2]² in x and z, from y = 0 to `height`, `segments` segments each.
fn slab(w: f32, spacing: f32, height: f32, r: f32, segments: usize) -> Fur {
    let n = (w / spacing).round() as i32;
    let mut strands = Vec::new();
    for i in 0..n {
        for j in 0..n {
            let x = -w / 2.0 + (i as f32 + 0.5) * spacing;
            let z = -w / 2.0 + (j as f32 + 0.5) * spacing;
            let points: Vec<Vec3> = (0..=segments)
                .map(|k| Vec3::new(x, height * k as f32 / segments as f32, z))
                .collect();
            let radii = vec![r; points.len()];
            strands.push((points, radii, Vec3::Y, Vec3::ONE));
        }
    }
    Fur::from_polylines(strands)
}

/// Mean of `f` over `n` seeded points in the square of half-width `half` about
/// the origin in x and z.
fn mean_over(n: usize, half: f32, seed: u64, mut f: impl FnMut(f32, f32) -> f32) -> f32 {
    let mut rng = Rng::new(seed);
    let mut sum = 0.0f64;
    for _ in 0..n {
        let x = (rng.next_f32() * 2.0 - 1.0) * half;
        let z = (rng.next_f32() * 2.0 - 1.0) * half;
        sum += f(x, z) as f64;
    }
    (sum / n as f64) as f32
}

/// Mean optical depth of rays crossing the whole slab (of `height`) at `th`
/// from its strands, from below: the mean over many origins smooths the
/// lattice's sampling of a piecewise-trilinear field.
fn slab_crossing(field: &DensityField, th: f32, height: f32, seed: u64) -> f32 {
    let dir = Vec3::new(th.sin(), th.cos(), 0.0);
    mean_over(400, 0.3, seed, |x, z| {
        let o = Vec3::new(x - 0.45 * th.tan() * height, -0.1, z);
        field.optical_depth(o, dir, f32::INFINITY, None)
    })
}

#[test]
fn slab_of_parallel_strands_gives_area_density_times_path_times_sine() {
    // Area density a = 2r / spacing² (strand length per volume is 1/spacing²). A
    // ray entering from below at θ from the strands crosses a path H/cos θ, each
    // strand at sin θ: τ = a H tan θ (docs/model.md §7), zero along them.
    let (w, spacing, height, r) = (2.4f32, 0.015f32, 0.3f32, 0.002f32);
    let field = DensityField::build(&slab(w, spacing, height, r, 3)).unwrap();
    let a = 2.0 * r / (spacing * spacing);
    for theta_deg in [0.0f32, 30.0, 50.0, 70.0] {
        let th = theta_deg.to_radians();
        let tau = slab_crossing(&field, th, height, 7);
        let exact = a * height * th.tan();
        assert!(
            (tau - exact).abs() <= 0.02 * exact + 1e-3,
            "θ {theta_deg}°: τ {tau} against a H tan θ = {exact}"
        );
    }
    // Crossing sideways inside the slab, a path of length s meets a s.
    let dir = Vec3::X;
    let s = 0.5f32;
    let tau = mean_over(400, 0.2, 9, |x, z| {
        let o = Vec3::new(x - 0.25, 0.1 + 0.1 * (z + 0.2), z);
        field.optical_depth(o, dir, s, None)
    });
    assert!(
        (tau - a * s).abs() <= 0.02 * a * s,
        "sideways: τ {tau} against a s = {}",
        a * s
    );
}

/// Radial strands of length `l` and radius `r` on a sphere of radius `big_r`,
/// roots on a Fibonacci lattice (even to within one root's area).
fn radial_coat(count: usize, big_r: f32, l: f32, r: f32) -> Fur {
    let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
    let strands = (0..count)
        .map(|i| {
            let y = 1.0 - 2.0 * (i as f32 + 0.5) / count as f32;
            let ring = (1.0 - y * y).max(0.0).sqrt();
            let phi = golden * i as f32;
            let n = Vec3::new(ring * phi.cos(), y, ring * phi.sin());
            let points: Vec<Vec3> = (0..=4).map(|k| n * (big_r + l * k as f32 / 4.0)).collect();
            (points, vec![r; 5], n, Vec3::ONE)
        })
        .collect();
    Fur::from_polylines(strands)
}

#[test]
fn radial_coat_on_a_sphere_matches_its_closed_form() {
    // n strands per unit area of skin: length density λ(ρ) = n (R/ρ)² at radius
    // ρ. A ray leaving radius r0 at right angles to the radius, at s along it,
    // is at ρ = sqrt(r0² + s²) and meets the radial strands at sin = r0/ρ, so
    // τ = 2 r n R² ∫ r0 / ρ³ ds = 2 r n R² s_max / (r0 (R + L)) up to the coat's
    // top, s_max = sqrt((R + L)² − r0²). Radially out, τ = 0.
    let (count, big_r, l, r) = (60_000usize, 1.0f32, 0.3f32, 0.0015f32);
    let field = DensityField::build(&radial_coat(count, big_r, l, r)).unwrap();
    let n = count as f32 / (4.0 * std::f32::consts::PI * big_r * big_r);
    let mut rng = Rng::new(3);
    for r0 in [1.08f32, 1.15, 1.22] {
        let s_max = ((big_r + l) * (big_r + l) - r0 * r0).sqrt();
        let exact = 2.0 * r * n * big_r * big_r * s_max / (r0 * (big_r + l));
        let (mut sum, mut radial) = (0.0f64, 0.0f64);
        let rays = 300;
        for _ in 0..rays {
            let p = crate::testing::random_unit(&mut rng);
            // Any direction at right angles to p.
            let q = crate::testing::random_unit(&mut rng);
            let side = (q - p * q.dot(p)).normalize();
            sum += field.optical_depth(p * r0, side, f32::INFINITY, None) as f64;
            radial += field.optical_depth(p * r0, p, f32::INFINITY, None) as f64;
        }
        let tau = (sum / rays as f64) as f32;
        assert!(
            (tau - exact).abs() <= 0.03 * exact,
            "r0 {r0}: τ {tau} against {exact}"
        );
        assert!(
            ((radial / rays as f64) as f32) < 0.02 * exact,
            "radial rays run along the strands: τ {}",
            radial / rays as f64
        );
    }
}

#[test]
fn an_isolated_strand_does_not_occlude_itself() {
    // One strand alone: every ray leaving it sees nothing (docs/model.md §4).
    // Without the exclusion the field's own smear would give τ ≈ r / (√(2π) σ_k)
    // to a ray across it; with it, what remains must be a small part of that.
    let points: Vec<Vec3> = (0..=8)
        .map(|k| Vec3::new(0.0, k as f32 * 0.04, 0.0))
        .collect();
    let fur = Fur::from_polylines(vec![(points, vec![0.003; 9], Vec3::Y, Vec3::ONE)]);
    let field = DensityField::build(&fur).unwrap();
    let mut rng = Rng::new(11);
    for t in [0.0f32, 0.3, 0.5, 0.9, 1.0] {
        let origin = Vec3::new(0.003, 0.32 * t, 0.0);
        let own = OwnStrand::new(&field, fur.strand_length(0), t, Vec3::Y, 0.003);
        let (mut with, mut without) = (0.0f64, 0.0f64);
        for _ in 0..500 {
            let d = crate::testing::random_unit(&mut rng);
            with += field.optical_depth(origin, d, f32::INFINITY, Some(&own)) as f64;
            without += field.optical_depth(origin, d, f32::INFINITY, None) as f64;
        }
        assert!(without > 0.0);
        // The Gaussian stand-in for the splat kernel takes out most of the
        // strand's smear, not all of it (at the root, where the strand is a
        // half-line and the lattice's offset matters most, about 2/3).
        assert!(
            with.abs() < 0.4 * without,
            "t {t}: τ with the exclusion {} against {} without",
            with / 500.0,
            without / 500.0
        );
    }
}

#[test]
fn extinction_is_exact_for_parallel_strands_and_close_for_isotropic_ones() {
    // One tangent: σ = a |sin|.
    let t = Vec3::new(0.3, 0.8, -0.52).normalize();
    let a = 5.0f32;
    let s = [
        a * t.x * t.x,
        a * t.y * t.y,
        a * t.z * t.z,
        a * t.x * t.y,
        a * t.x * t.z,
        a * t.y * t.z,
    ];
    let mut rng = Rng::new(5);
    for _ in 0..100 {
        let w = crate::testing::random_unit(&mut rng);
        let sin = (1.0 - w.dot(t).powi(2)).max(0.0).sqrt();
        assert!((extinction_of(&s, w) - a * sin).abs() < 1e-4 * a);
    }
    // Isotropic tangents: S = a/3 I, σ = a sqrt(2/3) against ⟨|sin|⟩ = π/4.
    let iso = [a / 3.0, a / 3.0, a / 3.0, 0.0, 0.0, 0.0];
    let sigma = extinction_of(&iso, Vec3::X);
    assert!((sigma - a * (2.0f32 / 3.0).sqrt()).abs() < 1e-5);
    assert!(sigma / (a * std::f32::consts::FRAC_PI_4) < 1.04);
    // Nothing is never negative or NaN.
    assert_eq!(extinction_of(&[0.0; 6], Vec3::Y), 0.0);
    assert_eq!(extinction_of(&[f32::NAN; 6], Vec3::Y), 0.0);
}

#[test]
fn normal_cdf_matches_its_values() {
    for (x, p) in [
        (0.0f32, 0.5f32),
        (1.0, 0.841_344_7),
        (-1.0, 0.158_655_3),
        (2.5, 0.993_790_3),
        (-4.0, 3.167e-5),
    ] {
        assert!((own::normal_cdf(x) - p).abs() < 2e-6, "Φ({x})");
    }
}

#[test]
fn the_field_is_the_same_bits_for_any_thread_count() {
    let fur = radial_coat(5000, 1.0, 0.3, 0.002);
    let build = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| DensityField::build(&fur).unwrap())
    };
    let (one, two) = (build(1), build(3));
    let (a, b) = (&one.lattice, &two.lattice);
    assert_eq!(a.dims, b.dims);
    assert!(a
        .values
        .iter()
        .zip(&b.values)
        .all(|(x, y)| x.map(f32::to_bits) == y.map(f32::to_bits)));
    assert!(one.blocks.iter().zip(&two.blocks).all(|(x, y)| {
        x.control.map(f32::to_bits) == y.control.map(f32::to_bits)
            && x.residual.to_bits() == y.residual.to_bits()
    }));
}

#[test]
fn no_fur_gives_no_field_and_a_ray_outside_meets_nothing() {
    assert!(DensityField::build(&Fur::default()).is_none());
    let field = DensityField::build(&radial_coat(500, 1.0, 0.3, 0.002)).unwrap();
    let far = Vec3::new(10.0, 0.0, 0.0);
    assert_eq!(field.optical_depth(far, Vec3::X, f32::INFINITY, None), 0.0);
    assert_eq!(field.optical_depth(far, Vec3::NEG_X, 0.5, None), 0.0);
    // Non-finite directions never make NaN.
    let tau = field.optical_depth(Vec3::ZERO, Vec3::splat(f32::NAN), 1.0, None);
    assert!(!tau.is_nan());
}

/// Mean and standard error of `n` draws of `f`.
fn mean_and_error(n: usize, mut f: impl FnMut(usize) -> f64) -> (f64, f64) {
    let (mut sum, mut sq) = (0.0f64, 0.0f64);
    for i in 0..n {
        let x = f(i);
        sum += x;
        sq += x * x;
    }
    let mean = sum / n as f64;
    let var = (sq / n as f64 - mean * mean).max(0.0) * n as f64 / (n - 1) as f64;
    (mean, (var / n as f64).sqrt())
}

#[test]
fn tracked_transmittance_is_the_slabs_closed_form_in_expectation() {
    // Through the whole slab at θ from the strands, V = exp(−ρ a H tan θ). The
    // tracked estimate is noisy per ray; its mean over many rays must meet the
    // closed form within 4 standard errors, plus the field's own 2% of τ (the
    // quadrature's test above), at densities that track (ρ ≤ 1) and that fall
    // back to the quadrature in the densest blocks (ρ = 8).
    let (w, spacing, height, r) = (2.4f32, 0.015f32, 0.3f32, 0.002f32);
    let field = DensityField::build(&slab(w, spacing, height, r, 3)).unwrap();
    let a = 2.0 * r / (spacing * spacing);
    let mut rng = Rng::new(21);
    for (theta_deg, rho) in [(30.0f32, 1.0f32), (50.0, 0.5), (70.0, 1.0), (50.0, 8.0)] {
        let th = theta_deg.to_radians();
        let dir = Vec3::new(th.sin(), th.cos(), 0.0);
        let tau = a * height * th.tan();
        let exact = (-(rho * tau) as f64).exp();
        let (mean, se) = mean_and_error(20_000, |_| {
            let x = (rng.next_f32() * 2.0 - 1.0) * 0.3;
            let z = (rng.next_f32() * 2.0 - 1.0) * 0.3;
            let o = Vec3::new(x - 0.45 * th.tan() * height, -0.1, z);
            field.transmittance(o, dir, f32::INFINITY, None, rho, point_key(o)) as f64
        });
        let model = exact * (rho * tau) as f64 * 0.02;
        assert!(
            (mean - exact).abs() <= 4.0 * se + model + 1e-4,
            "θ {theta_deg}°, ρ {rho}: mean V {mean} ± {se} against exp(−ρ a H tan θ) = {exact}"
        );
    }
}

#[test]
fn tracked_transmittance_agrees_with_the_quadrature_ray_by_ray_on_a_coat() {
    // On the radial coat, from inside it, in random directions and up to random
    // tmax: the mean of V̂ − exp(−ρ τ_quadrature) over the same rays is zero
    // within 4 standard errors (plus 0.5% of V for the quadrature's own error
    // on a field that is not smooth at the voxel scale).
    let field = DensityField::build(&radial_coat(20_000, 1.0, 0.3, 0.0015)).unwrap();
    let mut rng = Rng::new(23);
    let mut rays = Vec::new();
    for _ in 0..4000 {
        let p = crate::testing::random_unit(&mut rng) * (1.02 + 0.26 * rng.next_f32());
        let d = crate::testing::random_unit(&mut rng);
        let tmax = if rng.next_f32() < 0.5 {
            f32::INFINITY
        } else {
            0.6 * rng.next_f32()
        };
        rays.push((p, d, tmax));
    }
    for rho in [0.3f32, 1.0, 2.0] {
        let mut reference = 0.0f64;
        let (diff, se) = mean_and_error(rays.len() * 4, |i| {
            let (p, d, tmax) = rays[i / 4];
            // Four estimates a ray: distinct bits of the origin give each its
            // own random numbers.
            let o = p + d * (i % 4) as f32 * 1e-6;
            let q = (-(rho * field.optical_depth(o, d, tmax, None)) as f64).exp();
            reference += q;
            field.transmittance(o, d, tmax, None, rho, point_key(o)) as f64 - q
        });
        let reference = reference / (rays.len() * 4) as f64;
        assert!(
            diff.abs() <= 4.0 * se + 0.005 * reference,
            "ρ {rho}: mean V̂ − V {diff} ± {se} (mean V {reference})"
        );
    }
}

#[test]
fn transmittance_is_one_where_nothing_is_crossed_and_never_nan() {
    let field = DensityField::build(&radial_coat(500, 1.0, 0.3, 0.002)).unwrap();
    let far = Vec3::new(10.0, 0.0, 0.0);
    assert_eq!(
        field.transmittance(far, Vec3::X, f32::INFINITY, None, 1.0, 1),
        1.0
    );
    let inside = Vec3::new(0.0, 1.1, 0.0);
    assert_eq!(field.transmittance(inside, Vec3::X, 0.5, None, 0.0, 2), 1.0);
    let v = field.transmittance(Vec3::ZERO, Vec3::splat(f32::NAN), 1.0, None, 1.0, 3);
    assert!(!v.is_nan());
    let v = field.transmittance(inside, Vec3::X, f32::INFINITY, None, 1e30, 4);
    assert!(v.is_finite());
}

#[test]
fn a_preview_field_has_an_eighth_of_the_points_and_the_same_optical_depth() {
    // `build_at` at half the lattice points per length (the viewer's preview
    // fur): the slab's τ across it still meets a H tan θ.
    let (w, spacing, height, r) = (2.4f32, 0.015f32, 0.3f32, 0.002f32);
    let fur = slab(w, spacing, height, r, 3);
    let full = DensityField::build(&fur).unwrap();
    let coarse = DensityField::build_at(&fur, 0.5 * VOXELS_PER_LENGTH).unwrap();
    let points = |f: &DensityField| f.lattice.values.len() as f32;
    let ratio = points(&coarse) / points(&full);
    assert!((0.09..0.2).contains(&ratio), "points ratio {ratio}");
    let a = 2.0 * r / (spacing * spacing);
    let th = 50f32.to_radians();
    let tau = slab_crossing(&coarse, th, height, 13);
    let exact = a * height * th.tan();
    assert!(
        (tau - exact).abs() <= 0.03 * exact,
        "τ {tau} against {exact}"
    );
}
