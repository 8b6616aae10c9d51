//! Cone-shell gathering through the whole renderer: furnace, plan, progression.

mod common;

use furgather::{Aov, Preset, Renderer};

fn furnace_preset(occlusion: &str) -> Preset {
    Preset::from_toml(
        &format!(
            "[skin]\nrings = 32\n[fur]\nstrands = 3000\ncolor_variation = 0.0\n\
             [camera]\nposition = [0, 0.5, 4.6]\nwidth = 48\nheight = 36\n\
             [environment]\nkind = \"constant\"\ncolor = [1, 1, 1]\n\
             [look]\nhair_color = [0.5, 0.5, 0.5]\nspecular = 0.2\nskin_color = [0.7, 0.7, 0.7]\nocclusion = \"{occlusion}\"\n\
             [render]\nsamples_per_pixel = 4\npasses = 2\ndiffuse_rays = 3\nspecular_rays = 2\nskin_rays = 2\n"
        ),
        "furnace.toml",
        None,
    )
    .unwrap()
}

#[test]
fn white_furnace_render_gives_kd_plus_ks_everywhere() {
    let p = furnace_preset("none");
    let (img, stats) = common::render(&p, Aov::Beauty);
    // Hair reflects k_d + k_s = 0.7, skin its albedo 0.7, the background is 1: every
    // pixel is 0.7·coverage + 1·(1 − coverage), to float rounding.
    let (cov, _) = common::render(&p, Aov::Coverage);
    for (c, k) in img.pixels.iter().zip(&cov.pixels) {
        let expect = 0.7 * k.x + (1.0 - k.x);
        assert!(
            (c.x - expect).abs() < 1e-5 && (c.y - expect).abs() < 1e-5,
            "{c} vs {expect}"
        );
    }
    assert!(stats.rays.diffuse > 0 && stats.rays.specular > 0 && stats.rays.skin > 0);
    assert!(!stats.plan.skin_occlusion_rays && !stats.plan.env_lookups);
}

#[test]
fn skin_occlusion_darkens_fur_and_never_brightens_it() {
    let open = common::render(&furnace_preset("none"), Aov::Beauty).0;
    let shut = common::render(&furnace_preset("skin"), Aov::Beauty).0;
    let mut darker = 0;
    for (a, b) in open.pixels.iter().zip(&shut.pixels) {
        assert!(b.x <= a.x + 1e-5);
        if b.x < a.x - 0.05 {
            darker += 1;
        }
    }
    assert!(
        darker > 100,
        "skin should occlude much of the gather: {darker} pixels darker"
    );
}

#[test]
fn plan_leaves_out_specular_rays_when_ks_is_zero() {
    let mut p = furnace_preset("skin");
    p.file.look.specular = 0.0;
    let (_, stats) = common::render(&p, Aov::Beauty);
    assert_eq!(stats.rays.specular, 0);
    assert_eq!(stats.plan.specular_rays, 0);
    assert!(stats.rays.diffuse > 0);
    assert!(!stats.plan.object_bvh, "no emissive objects, no object BVH");
}

#[test]
fn progressive_passes_add_rays_and_match_a_single_long_render() {
    let p = furnace_preset("skin");
    let make = || Renderer::new(p.scene().unwrap(), p.look(), p.render_settings());
    let mut a = make();
    a.run_pass();
    let one = a.stats().rays.gather();
    a.run_pass();
    assert_eq!(
        a.stats().rays.gather(),
        2 * one,
        "each pass adds the same rays"
    );
    let stepped = a.resolve().clone();
    let mut b = make();
    let whole = b.render().clone();
    assert_eq!(
        stepped, whole,
        "two passes stepped = a two-pass render, bit for bit"
    );
}

#[test]
fn emissive_quad_lights_fur_in_a_black_environment() {
    let p = Preset::from_toml(
        "[skin]\nrings = 32\n[fur]\nstrands = 3000\n[camera]\nposition = [0, 0, 4.6]\nwidth = 40\nheight = 30\n\
         [environment]\nkind = \"constant\"\ncolor = [0, 0, 0]\n\
         [[emissive]]\nshape = \"quad\"\ncenter = [0, 3, 2]\nnormal = [0, -1, -0.6]\nwidth = 2\nheight = 2\nradiance = [5, 5, 5]\n\
         [look]\nocclusion = \"none\"\n[render]\npasses = 1\n",
        "lit.toml",
        None,
    )
    .unwrap();
    let (img, stats) = common::render(&p, Aov::Beauty);
    assert!(stats.plan.object_bvh && stats.plan.emitters == 1);
    assert!(
        img.mean().x > 0.01,
        "the quad must light the fur: mean {}",
        img.mean()
    );
}

#[test]
fn kajiya_kay_model_gathers_no_rays() {
    let mut p = furnace_preset("skin");
    p.file.look.model = "kajiya-kay".into();
    p.file.lights = vec![furgather::preset::LightSection {
        direction: [0.0, 1.0, 0.0],
        radiance: [1.0; 3],
    }];
    let (img, stats) = common::render(&p, Aov::Beauty);
    assert_eq!(stats.rays.gather(), 0);
    assert!(img.pixels.iter().all(|c| c.is_finite()));
}

#[test]
fn emissive_mesh_from_gltf_lights_fur() {
    let p = Preset::from_toml(
        "[skin]\nrings = 32\n[fur]\nstrands = 2000\n[camera]\nposition = [0, 0, 4.6]\nwidth = 32\nheight = 24\n\
         [environment]\nkind = \"constant\"\ncolor = [0, 0, 0]\n\
         [[emissive]]\nshape = \"mesh\"\nmesh = \"../assets/suzanne.glb\"\ncenter = [0, 3, 0]\nradiance = [4, 4, 4]\n\
         [look]\nocclusion = \"none\"\n[render]\npasses = 1\n",
        "mesh-lit.toml",
        Some(common::root().join("presets")),
    )
    .unwrap();
    let scene = p.scene().unwrap();
    assert_eq!(scene.emitters[0].mesh.triangle_count(), 14842);
    let (img, stats) = common::render(&p, Aov::Beauty);
    assert!(stats.plan.object_bvh);
    // Black environment: without the emitter every pixel is exactly 0, so any light
    // seen is the mesh's.
    let mut dark = p.clone();
    dark.file.emissive.clear();
    assert_eq!(
        common::render(&dark, Aov::Beauty).0.mean(),
        glam::Vec3::ZERO
    );
    assert!(img.mean().x > 1e-3, "mean {}", img.mean());
}
