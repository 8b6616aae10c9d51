//! Occlusion modes through the renderer: limits, ordering, the plan, true-hair rays.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

mod common;

use furgather::shading::Occlusion;
use furgather::{Aov, Preset, Renderer};

fn small(occlusion: &str, rho: f32) -> Preset {
    let mut p = common::preset("default.toml");
    common::shrink(&mut p, 48, 2);
    p.file.fur.strands = Some(8000);
    p.file.look.occlusion = furgather::shading::Occlusion::parse(occlusion).unwrap();
    p.file.look.density_rho = rho;
    p.file.render.passes = 1;
    p.validate().unwrap();
    p
}

#[test]
fn volumetric_with_rho_zero_is_bit_identical_to_none() {
    let a = common::render(&small("volumetric", 0.0), Aov::Beauty).0;
    let b = common::render(&small("none", 0.0), Aov::Beauty).0;
    assert_eq!(a, b);
}

#[test]
fn each_mode_only_removes_light() {
    // Same primary pass and gather rays in every mode: V only shrinks from none to
    // skin to combined, and from skin to true-hair, ray by ray, so pixel by pixel.
    let p = small("none", 3.0);
    let mut r = Renderer::new(p.scene().unwrap(), p.look(), p.render_settings());
    let mut img = |mode: Occlusion| {
        let mut l = p.look();
        l.occlusion = mode;
        r.set_look(l);
        r.render().clone()
    };
    let none = img(Occlusion::None);
    let skin = img(Occlusion::Skin);
    let combined = img(Occlusion::Combined);
    let volumetric = img(Occlusion::Volumetric);
    let truth = img(Occlusion::TrueHair);
    let field = img(Occlusion::DensityField);
    let le = |a: &furgather::Image, b: &furgather::Image| {
        a.pixels
            .iter()
            .zip(&b.pixels)
            .all(|(x, y)| x.cmple(*y + glam::Vec3::splat(1e-5)).all())
    };
    assert!(
        le(&skin, &none)
            && le(&combined, &skin)
            && le(&volumetric, &none)
            && le(&combined, &volumetric)
    );
    assert!(le(&truth, &skin));
    // The density field's V is an unbiased estimate per ray (residual ratio
    // tracking, docs/model.md §7.2), which may pass 1 for one ray: pixels stay
    // below skin's but for that noise.
    let over: f32 = field
        .pixels
        .iter()
        .zip(&skin.pixels)
        .map(|(f, s)| (f.x - s.x).max(0.0))
        .sum::<f32>()
        / skin.pixels.iter().map(|s| s.x).sum::<f32>();
    assert!(
        over < 0.01,
        "density field above skin by {over} of its light"
    );
    assert!(
        truth.mean().x < 0.9 * skin.mean().x,
        "fur must shadow itself under true-hair occlusion"
    );
    assert!(
        field.mean().x < 0.9 * skin.mean().x,
        "fur must shadow itself under density-field occlusion"
    );
}

#[test]
fn plan_traces_hair_only_for_true_hair_and_skin_never_in_volumetric_mode() {
    for (mode, skin_rays, hair_rays) in [
        ("none", false, false),
        ("skin", true, false),
        ("volumetric", false, false),
        ("combined", true, false),
        ("true-hair", true, true),
        ("density-field", true, false),
    ] {
        let p = small(mode, 2.0);
        let r = Renderer::new(p.scene().unwrap(), p.look(), p.render_settings());
        assert_eq!(r.plan().skin_occlusion_rays, skin_rays, "{mode}");
        assert_eq!(r.plan().hair_occlusion_rays, hair_rays, "{mode}");
        // The field is built for its own mode only, and no hair BVH for it.
        assert_eq!(r.plan().density_field, mode == "density-field", "{mode}");
        assert_eq!(r.accel().density.is_some(), mode == "density-field");
        assert_eq!(r.accel().hair.is_some(), mode == "true-hair", "{mode}");
    }
}

#[test]
fn rho_must_be_finite_and_non_negative() {
    for bad in ["-1", "nan", "inf"] {
        let text = format!("[fur]\nstrands = 10\n[look]\ndensity_rho = {bad}\n");
        let e = Preset::from_toml(&text, "r.toml", None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("look.density_rho"), "{e}");
    }
}

/// One straight isolated strand under a constant white environment, white hair,
/// no specular: its own shadowing is already in the cone-shell weight, so every
/// occlusion mode, true hair included, reads k_d = 1 on the strand, and every
/// pixel (strand or background) reads 1 to rounding.
#[test]
fn an_isolated_strand_reads_one_in_a_white_furnace_in_every_mode() {
    let mut p = Preset::from_toml(
        "[skin]\nshape = \"sphere\"\n[fur]\nstrands = 10\n[camera]\nposition = [0, 0, 3]\nwidth = 48\nheight = 36\n\
         [environment]\nkind = \"constant\"\ncolor = [1, 1, 1]\n\
         [look]\nhair_color = [1, 1, 1]\nspecular = 0.0\n\
         [cache]\nenabled = false\n\
         [render]\nprimary = \"rays\"\nsamples_per_pixel = 2\npasses = 2\n",
        "strand.toml",
        None,
    )
    .unwrap();
    p.file.fur.color_variation = 0.0;
    let mut scene = p.scene().unwrap();
    scene.skin = None;
    let points: Vec<glam::Vec3> = (0..9)
        .map(|i| glam::Vec3::new(-0.8 + 0.2 * i as f32, 0.05 * i as f32 - 0.2, 0.0))
        .collect();
    scene.fur = furgather::scene::fur::Fur::from_polylines(vec![(
        points,
        vec![0.03; 9],
        glam::Vec3::Y,
        glam::Vec3::ONE,
    )]);
    // The density field takes the strand's own smear out with a Gaussian
    // stand-in for the splat kernel, which leaves a part of it (docs/model.md
    // §7.3): a few percent of the light, where the other modes are exact.
    for (mode, tolerance) in [
        ("none", 1e-4),
        ("skin", 1e-4),
        ("volumetric", 1e-4),
        ("combined", 1e-4),
        ("true-hair", 1e-4),
        ("density-field", 0.08),
    ] {
        let mut look = p.look();
        look.occlusion = Occlusion::parse(mode).unwrap();
        // ρ = 0: the volumetric model's coat is not there (one strand, no fur).
        look.density_rho = 0.0;
        let mut r = Renderer::new(scene.clone(), look, p.render_settings());
        let img = r.render().clone();
        let covered = r.coverage().pixels.iter().filter(|c| c.x > 0.5).count();
        assert!(covered > 20, "{mode}: the strand covers {covered} pixels");
        for c in &img.pixels {
            assert!((c.x - 1.0).abs() < tolerance, "{mode}: {c}");
        }
    }
}

/// Two long parallel strands side by side under a white furnace, white hair, no
/// specular, true-hair occlusion: the gather from strand A is blocked by strand B
/// alone (A's own shadowing is in the cone-shell weight). For an infinite cylinder
/// of radius r whose axis is D′ from the ray origin (in the cross-section), a
/// direction is blocked iff its azimuth about the axis lies within ±α of B's,
/// α = asin(r / D′). The diffuse weight sin(T, L) integrates over the polar angle
/// to π/2 for every azimuth, so the blocked share of the lobe is exactly α/π, and
/// a pixel on A reads 1 − α/π: the quadrature of the blocked solid angle in closed
/// form. D′ is taken from each pixel's own fragments (their gather origins, 0.01·r
/// off the camera-facing point). The pixels' spread gives the standard error.
#[test]
fn two_parallel_strands_shadow_each_other_by_the_angle_they_subtend() {
    let mut p = Preset::from_toml(
        "[skin]\nshape = \"sphere\"\n[fur]\nstrands = 10\n[camera]\nposition = [0, 0, 1.2]\nfov_deg = 20\nwidth = 64\nheight = 48\n\
         [environment]\nkind = \"constant\"\ncolor = [1, 1, 1]\n\
         [look]\nhair_color = [1, 1, 1]\nspecular = 0.0\nocclusion = \"true-hair\"\n\
         [cache]\nenabled = false\n\
         [render]\nprimary = \"coverage\"\nsamples_per_pixel = 1\npasses = 24\ndiffuse_rays = 8\n",
        "two.toml",
        None,
    )
    .unwrap();
    p.file.fur.color_variation = 0.0;
    let (r, d, half) = (0.01f32, 0.05f32, 20.0f32);
    let mut scene = p.scene().unwrap();
    scene.skin = None;
    let strand = |y: f32| {
        (
            vec![
                glam::Vec3::new(-half, y, 0.0),
                glam::Vec3::new(half, y, 0.0),
            ],
            vec![r; 2],
            glam::Vec3::Z,
            glam::Vec3::ONE,
        )
    };
    scene.fur = furgather::scene::fur::Fur::from_polylines(vec![strand(-0.5 * d), strand(0.5 * d)]);
    let mut renderer = Renderer::new(scene, p.look(), p.render_settings());
    let img = renderer.render().clone();
    let frame = renderer.primary().clone();
    let (mut got, mut want) = (Vec::new(), Vec::new());
    for i in 0..frame.pixel_count() {
        let frags = frame.pixel(i);
        let covered: f32 = frags
            .iter()
            .filter(|f| f.kind == furgather::render::primary::FragmentKind::Strand)
            .map(|f| f.weight)
            .sum();
        if covered < 0.999 {
            continue;
        }
        let mut reference = 0.0f64;
        for f in frags {
            let s = &f.surface;
            let origin = furgather::accel::offset_origin(s.position, s.normal, s.radius, 1.0);
            let other_y = if s.strand == 0 { 0.5 * d } else { -0.5 * d };
            let to_axis = glam::DVec2::new((other_y - origin.y) as f64, -origin.z as f64);
            let alpha = (r as f64 / to_axis.length()).asin();
            reference += f.weight as f64 * (1.0 - alpha / std::f64::consts::PI);
        }
        got.push(img.pixels[i].x as f64);
        want.push(reference);
    }
    assert!(got.len() > 60, "{} fully covered pixels", got.len());
    let n = got.len() as f64;
    let diff: Vec<f64> = got.iter().zip(&want).map(|(g, w)| g - w).collect();
    let mean = diff.iter().sum::<f64>() / n;
    let se = (diff.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0) / n).sqrt();
    let reference = want.iter().sum::<f64>() / n;
    // The test resolves a shadow far smaller than B's own (α/π ≈ 0.06).
    assert!(4.0 * se < 0.01, "4σ = {:.4}", 4.0 * se);
    // 1e-3 on top of the noise for the self-normalised estimator's O(1/N) bias
    // (192 rays a pixel).
    assert!(
        mean.abs() < 4.0 * se + 1e-3,
        "pixels on the strands read {:.4} on average, the quadrature {reference:.4} (σ {se:.4})",
        reference + mean
    );
}

#[test]
fn density_field_renders_the_same_bits_for_any_thread_count() {
    let p = small("density-field", 2.0);
    let run = |threads: usize| common::on_threads(threads, || common::render(&p, Aov::Beauty).0);
    let (a, b) = (run(1), run(3));
    assert!(common::same_bits(&a, &b));
    assert!(a.pixels.iter().all(|c| c.is_finite()));
}

/// Stiff grooms: flattened fur lying on the skin (`flattened.toml`, bend 0.85),
/// long sparse fur (default's strands at twice the length and a quarter the
/// count) and the bunny's concave skin. On each, converged and with both noises
/// removed (`study::fidelity`), density-field occlusion over 8×8-px blocks is at
/// most half combined's distance from true hair, and its mean within 5% of it.
#[test]
fn density_field_follows_true_hair_on_stiff_grooms() {
    use furgather::study::fidelity::fidelity_study;
    let long_sparse = |p: &mut Preset| {
        p.file.fur.length *= 2.0;
        p.file.fur.strands = p.file.fur.strands.map(|n| n / 4);
    };
    type Edit<'a> = &'a dyn Fn(&mut Preset);
    let grooms: [(&str, Edit); 3] = [
        ("flattened.toml", &|_| {}),
        ("default.toml", &long_sparse),
        ("bunny.toml", &|_| {}),
    ];
    for (name, edit) in grooms {
        let mut p = common::preset(name);
        common::shrink(&mut p, 96, 2);
        edit(&mut p);
        let scene = p.scene().unwrap();
        let study = fidelity_study(
            &scene,
            &p.look(),
            &p.render_settings(),
            &[Occlusion::Combined, Occlusion::DensityField],
            6,
        );
        let of = |m: Occlusion| study.row(m).unwrap().fidelity;
        let (combined, field) = (of(Occlusion::Combined), of(Occlusion::DensityField));
        eprintln!("{name}: combined {combined:?}, density-field {field:?}");
        assert!(
            field.block8 <= 0.5 * combined.block8,
            "{name}: density-field {} against combined {} over 8-px blocks",
            field.block8,
            combined.block8
        );
        assert!(
            (field.mean_ratio - 1.0).abs() < 0.05,
            "{name}: density-field mean / true hair {}",
            field.mean_ratio
        );
    }
}
