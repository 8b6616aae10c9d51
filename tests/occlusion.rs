//! Occlusion modes through the renderer: limits, ordering, the plan, true-hair rays.

mod common;

use furgather::shading::Occlusion;
use furgather::{Aov, Preset, Renderer};

fn small(occlusion: &str, rho: f32) -> Preset {
    let mut p = common::preset("default.toml");
    common::shrink(&mut p, 48, 2);
    p.file.fur.strands = Some(8000);
    p.file.look.occlusion = occlusion.into();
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
    assert!(
        truth.mean().x < 0.9 * skin.mean().x,
        "fur must shadow itself under true-hair occlusion"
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
    ] {
        let p = small(mode, 2.0);
        let r = Renderer::new(p.scene().unwrap(), p.look(), p.render_settings());
        assert_eq!(r.plan().skin_occlusion_rays, skin_rays, "{mode}");
        assert_eq!(r.plan().hair_occlusion_rays, hair_rays, "{mode}");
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
    for mode in ["none", "skin", "volumetric", "combined", "true-hair"] {
        let mut look = p.look();
        look.occlusion = Occlusion::parse(mode).unwrap();
        // ρ = 0: the volumetric model's coat is not there (one strand, no fur).
        look.density_rho = 0.0;
        let mut r = Renderer::new(scene.clone(), look, p.render_settings());
        let img = r.render().clone();
        let covered = r.coverage().pixels.iter().filter(|c| c.x > 0.5).count();
        assert!(covered > 20, "{mode}: the strand covers {covered} pixels");
        for c in &img.pixels {
            assert!((c.x - 1.0).abs() < 1e-4, "{mode}: {c}");
        }
    }
}
