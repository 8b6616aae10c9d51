//! Cone-shell gathering through the whole renderer: furnace, plan, progression.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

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
    p.file.look.model = furgather::shading::Model::KajiyaKay;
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

/// The mean luminance over covered pixels of `replicates` independent renders
/// (gather seeds) and the variance of that mean.
fn mean_and_variance(p: &Preset, light: furgather::render::LightSampling) -> (f64, f64) {
    let scene = p.scene().unwrap();
    let cov = common::render(p, Aov::Coverage).0;
    let covered: Vec<usize> = (0..cov.pixels.len())
        .filter(|&i| cov.pixels[i].x > 0.01)
        .collect();
    assert!(covered.len() > 500);
    let replicates = 12;
    let means: Vec<f64> = (0..replicates)
        .map(|r| {
            let mut settings = p.render_settings();
            settings.light = light;
            settings.gather_seed = 1000 + r;
            let mut renderer = Renderer::new(scene.clone(), p.look(), settings);
            let img = renderer.render();
            covered
                .iter()
                .map(|&i| {
                    let c = img.pixels[i];
                    0.2126 * c.x as f64 + 0.7152 * c.y as f64 + 0.0722 * c.z as f64
                })
                .sum::<f64>()
                / covered.len() as f64
        })
        .collect();
    let n = means.len() as f64;
    let mean = means.iter().sum::<f64>() / n;
    let var = means.iter().map(|m| (m - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var / n)
}

/// Light sampling off against on: the same expectation (within 5 standard errors
/// of the difference, read off the renders' own spread), and far less noise.
fn assert_light_sampling_keeps_the_expected_image(p: &Preset) {
    use furgather::render::LightSampling;
    let off = LightSampling {
        sun_split: false,
        skin: false,
        low_discrepancy: false,
        emitters: false,
        table_corners: false,
        node_pool: 1,
        oriented_tables: false,
        env_draws: false,
    };
    let (old, old_se2) = mean_and_variance(p, off);
    let (new, new_se2) = mean_and_variance(p, LightSampling::default());
    let se = (old_se2 + new_se2).sqrt();
    assert!(
        (old - new).abs() < 5.0 * se,
        "{}: old {old} vs new {new} (se of the difference {se})",
        p.file.name
    );
    assert!(
        new_se2 < 0.25 * old_se2,
        "{}: {new_se2} vs {old_se2}",
        p.file.name
    );
}

/// Light sampling (the sun's cap, the skin's MIS, low-discrepancy points) changes
/// the noise, not the expectation, on the sunlit preset, small.
#[test]
fn light_sampling_keeps_the_expected_image_under_a_sun() {
    assert_light_sampling_keeps_the_expected_image(&small_scene("sunlit.toml"));
}

/// And with an emissive quad close to the fur, under a dim constant sky: the
/// emitters sampled by area keep the expectation of the lobes' rays alone.
#[test]
fn light_sampling_keeps_the_expected_image_near_an_emitter() {
    let p = Preset::from_toml(
        "[skin]\nrings = 32\n[fur]\nstrands = 6000\n\
         [camera]\nposition = [0, 0.3, 4.6]\nwidth = 64\nheight = 48\n\
         [environment]\nkind = \"constant\"\ncolor = [0.05, 0.05, 0.06]\n\
         [[emissive]]\nshape = \"quad\"\ncenter = [0.9, 1.1, 0.6]\nnormal = [-0.6, -0.7, -0.4]\n\
         width = 0.5\nheight = 0.5\nradiance = [30, 28, 25]\n\
         [render]\nprimary = \"coverage\"\npasses = 2\n",
        "emitter.toml",
        None,
    )
    .unwrap();
    assert_light_sampling_keeps_the_expected_image(&p);
}

/// Rays shared between neighbouring cache nodes (not on by default) change the
/// noise, not the expectation, of the sunlit preset, small; and the pooled render
/// is the same bits on 1 and 3 threads (a pool is one strand's run of nodes,
/// gathered on one thread from the nodes' own streams).
#[test]
fn shared_node_rays_keep_the_expected_image_under_a_sun() {
    use furgather::render::{LightSampling, SHARED_NODE_POOL};
    let p = small_scene("sunlit.toml");
    let pooled = LightSampling {
        node_pool: SHARED_NODE_POOL,
        ..LightSampling::default()
    };
    assert_same_expectation(&p, pooled, "shared node rays");
    let run = |threads: usize| {
        let mut settings = p.render_settings();
        settings.light = pooled;
        common::on_threads(threads, || {
            Renderer::new(p.scene().unwrap(), p.look(), settings)
                .render()
                .clone()
        })
    };
    let (a, b) = (run(1), run(3));
    assert!(common::same_bits(&a, &b));
}

/// A preset shrunk to 64 px, 6,000 strands and 2 passes, for comparing
/// expectations over many replicas.
fn small_scene(name: &str) -> Preset {
    common::small(name, 64, 6000, 2)
}

/// The default's image and `light`'s have the same expectation, within 5
/// standard errors of the difference read off the renders' own spread.
fn assert_same_expectation(p: &Preset, light: furgather::render::LightSampling, what: &str) {
    let (default, default_se2) = mean_and_variance(p, Default::default());
    let (other, other_se2) = mean_and_variance(p, light);
    let se = (default_se2 + other_se2).sqrt();
    assert!(
        (default - other).abs() < 5.0 * se,
        "{}: default {default} vs {what} {other} (se of the difference {se})",
        p.file.name
    );
}

/// Environment tables oriented by the skin's normal (not on by default) change the
/// noise, not the expectation: under the sky with a sun, and under the forest
/// map, whose light they sample worse.
#[test]
fn oriented_tables_keep_the_expected_image() {
    use furgather::render::LightSampling;
    for name in ["sunlit.toml", "paper.toml"] {
        let oriented = LightSampling {
            oriented_tables: true,
            ..LightSampling::default()
        };
        assert_same_expectation(&small_scene(name), oriented, "oriented tables");
    }
}

/// `kajiya_kay.toml`'s two panes compare like for like, term by term: the
/// image sum of point-lit Kajiya-Kay over the cone-shell's under the emitter
/// calibrated to the distant light (L·Ω = π²·r), with the other terms black,
/// agree within 15%. What is left between them is the models' own difference
/// (the emitter's extent, a cos^p lobe against a tapered ring), a few percent;
/// a point-lit skin without the π of Lambert's (albedo/π)·E reads 0.33, and a
/// ring not normalised by its integral 0.14.
#[test]
fn kajiya_kay_panes_compare_like_for_like() {
    let p = common::small("kajiya_kay.toml", 80, 8000, 4);
    let base = p.file.look.clone();
    let sum = |p: &Preset, model| {
        let mut p = p.clone();
        p.file.look.model = model;
        let (img, _) = common::render(&p, Aov::Beauty);
        img.pixels.iter().map(|c| c.x as f64).sum::<f64>()
    };
    let terms = [
        ("skin", [0.0, 0.0, base.skin_color[0]]),
        ("hair diffuse", [base.hair_color[0], 0.0, 0.0]),
        ("specular", [0.0, base.specular, 0.0]),
    ];
    for (name, [hair, spec, skin]) in terms {
        let mut q = p.clone();
        q.file.look.hair_color = [hair; 3];
        q.file.look.specular = spec;
        q.file.look.skin_color = [skin; 3];
        let kk = sum(&q, furgather::shading::Model::KajiyaKay);
        let cs = sum(&q, furgather::shading::Model::ConeShell);
        assert!(
            kk > 0.0 && (kk / cs - 1.0).abs() < 0.15,
            "{name}: point-lit {kk} against gathered {cs}"
        );
    }
}
