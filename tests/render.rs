//! Whole-render properties: analytic coverage, determinism, the plan.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

mod common;

use furgather::{Aov, Preset, Renderer};

fn furless_sphere(width: u32, spp: u32) -> Preset {
    Preset::from_toml(
        &format!(
            "[skin]\nshape = \"sphere\"\nradius = 1.0\nrings = 512\n[fur]\nstrands = 0\n\
             [camera]\nposition = [0, 0, 5]\ntarget = [0, 0, 0]\nfov_deg = 40\nwidth = {width}\nheight = {width}\n\
             [render]\nsamples_per_pixel = {spp}\n"
        ),
        "furless.toml",
        None,
    )
    .unwrap()
}

#[test]
fn coverage_of_a_furless_sphere_matches_the_analytic_disc() {
    let p = furless_sphere(256, 16);
    let (cov, stats) = common::render(&p, Aov::Coverage);
    assert!(!stats.plan.hair_bvh, "no fur, so no hair BVH");
    let measured: f64 = cov.pixels.iter().map(|c| c.x as f64).sum();
    // The silhouette of a sphere of radius R seen from distance D on the axis is a
    // circle of angular radius asin(R/D): on the image plane, radius f·tan(asin(R/D)).
    let (r, d) = (1.0f64, 5.0f64);
    let focal_px = 128.0 / (20.0f64.to_radians()).tan();
    let radius_px = focal_px * (r / (d * d - r * r).sqrt());
    let exact = std::f64::consts::PI * radius_px * radius_px;
    let rel = (measured / exact - 1.0).abs();
    eprintln!(
        "furless sphere: coverage {measured:.1} px² vs disc {exact:.1} px² ({:.4}%)",
        rel * 100.0
    );
    assert!(
        rel < 0.005,
        "coverage {measured:.1} px² vs disc {exact:.1} px² ({:.3}%)",
        rel * 100.0
    );
}

#[test]
fn traced_fragments_see_along_their_pixels_rays() {
    // A fragment keeps its position only; its view direction and distance follow
    // from the eye. Traced with jittered samples, each must look through its own
    // pixel: within half its diagonal (in angle) of the pixel centre's ray, hits
    // and background alike, and a hit lies on the sphere (|p| = 1) at the distance
    // its position gives.
    use furgather::render::primary::{trace, FragmentKind};
    let p = furless_sphere(64, 4);
    let scene = p.scene().unwrap();
    let accel = furgather::accel::SceneAccel::build(&scene.fur, scene.skin.as_ref(), false, true);
    let frame = trace(&scene, &accel, 4, 1);
    let rays = scene.camera.rays();
    let eye = rays.origin;
    let half_diagonal = std::f32::consts::FRAC_1_SQRT_2 / rays.focal_px;
    let (mut hits, mut misses) = (0, 0);
    for y in 0..frame.height {
        for x in 0..frame.width {
            let centre = rays.direction(x as f32 + 0.5, y as f32 + 0.5);
            for f in frame.pixel((y * frame.width + x) as usize) {
                let d = f.view_dir(eye);
                assert!((d.length() - 1.0).abs() < 1e-5, "pixel ({x}, {y}): {d}");
                let angle = d.dot(centre).clamp(-1.0, 1.0).acos();
                assert!(
                    angle < 1.01 * half_diagonal + 1e-4,
                    "pixel ({x}, {y}): {angle} rad off"
                );
                match f.kind {
                    FragmentKind::Background => {
                        misses += 1;
                        assert_eq!(f.distance(eye), f32::INFINITY);
                    }
                    _ => {
                        hits += 1;
                        assert!((f.surface.position.length() - 1.0).abs() < 1e-4);
                        let t = f.distance(eye);
                        assert!((eye + d * t - f.surface.position).length() < 1e-4);
                    }
                }
            }
        }
    }
    assert!(hits > 1000 && misses > 1000, "{hits} hits, {misses} misses");
}

#[test]
fn render_is_bit_identical_for_any_thread_count() {
    // A map (city) and the sky with its sun split off (sunlit): light sampling,
    // low-discrepancy streams and the skin's MIS are keyed by point, not thread.
    for name in ["default.toml", "sunlit.toml"] {
        let mut p = common::preset(name);
        common::shrink(&mut p, 64, 4);
        p.file.fur.strands = Some(8000);
        p.file.render.ao_samples = 2;
        let run =
            |threads: usize, aov: Aov| common::on_threads(threads, || common::render(&p, aov).0);
        for aov in [Aov::Beauty, Aov::Ao] {
            let (a, b) = (run(1, aov), run(3, aov));
            assert!(common::same_bits(&a, &b), "{name} {aov:?}");
        }
    }
}

#[test]
fn plan_builds_only_what_the_scene_needs() {
    // No skin: no skin BVH, and no fur can grow.
    let p = Preset::from_toml(
        "[skin]\nshape = \"none\"\n[environment]\nkind = \"constant\"\n",
        "x.toml",
        None,
    )
    .unwrap();
    let scene = p.scene().unwrap();
    let r = Renderer::new(scene, p.look(), p.render_settings());
    let plan = r.plan();
    assert!(!plan.skin_bvh && !plan.hair_bvh && !plan.object_bvh);
    assert!(!plan.env_lookups, "constant environment needs no lookups");
    assert!(r.accel().skin.is_none() && r.accel().hair.is_none());
    // Fur on a sphere under a map: both BVHs and lookups; k_s = 0 drops specular.
    let mut p = common::preset("default.toml");
    common::shrink(&mut p, 32, 1);
    p.file.look.specular = 0.0;
    // Coverage (the shipped default) needs no hair BVH; ray-traced visibility does.
    let r = Renderer::new(p.scene().unwrap(), p.look(), p.render_settings());
    assert!(r.plan().skin_bvh && !r.plan().hair_bvh && r.accel().hair.is_none());
    p.file.render.primary = furgather::render::PrimaryMethod::Rays;
    let r = Renderer::new(p.scene().unwrap(), p.look(), p.render_settings());
    let plan = r.plan();
    assert!(plan.skin_bvh && plan.hair_bvh && plan.env_lookups && !plan.specular);
    assert_eq!(
        plan.ao_rays_per_sample, 0,
        "no ao rays unless the ao output is asked for"
    );
    let text = plan.to_string();
    assert!(text.contains("object BVH   skip"), "{text}");
}

#[test]
fn beauty_render_traces_no_ao_rays() {
    let mut p = common::preset("default.toml");
    common::shrink(&mut p, 32, 2);
    let (_, stats) = common::render(&p, Aov::Beauty);
    assert_eq!(stats.rays.ao, 0);
    assert!(stats.secs("primary").is_some() && stats.secs("skin bvh").is_some());
}

#[test]
fn skin_bounds_are_built_only_for_frames_whose_gather_rays_meet_the_skin() {
    let mut p = common::preset("default.toml");
    common::shrink(&mut p, 32, 1);
    p.file.render.passes = 2;
    // Combined occlusion traces the skin: built once, on the first pass.
    let (_, stats) = common::render(&p, Aov::Beauty);
    assert!(
        stats.secs("skin bounds").is_some(),
        "{:?}",
        stats.timings_secs
    );
    // Volumetric occlusion never asks the skin; the depth output never gathers.
    let mut volumetric = p.clone();
    volumetric.file.look.occlusion = furgather::shading::Occlusion::Volumetric;
    let (_, stats) = common::render(&volumetric, Aov::Beauty);
    assert!(
        stats.secs("skin bounds").is_none(),
        "{:?}",
        stats.timings_secs
    );
    let (_, stats) = common::render(&p, Aov::Depth);
    assert!(
        stats.secs("skin bounds").is_none(),
        "{:?}",
        stats.timings_secs
    );
}

/// A renderer whose environment (or fur) is replaced renders the same bits as one
/// built on the new scene: nothing the old one gathered survives.
#[test]
fn replacing_the_environment_or_the_fur_renders_as_a_fresh_renderer() {
    let p = common::small("default.toml", 96, 5000, 2);
    let mut r = Renderer::new(p.scene().unwrap(), p.look(), p.render_settings());
    r.render();
    let mut q = p.clone();
    q.file.environment.map = Some("../assets/forest.exr".into());
    q.file.environment.rotation_deg = 40.0;
    r.set_environment(q.environment().unwrap());
    let (fresh, _) = common::render(&q, Aov::Beauty);
    let replaced = r.render().clone();
    assert!(
        fresh.pixels == replaced.pixels,
        "a new environment renders differently from a fresh renderer"
    );
    q.file.fur.strands = Some(7000);
    let skin = q.skin().unwrap();
    r.set_fur(q.fur(skin.as_ref()).unwrap());
    let (fresh, _) = common::render(&q, Aov::Beauty);
    assert!(
        fresh.pixels == r.render().pixels,
        "a regrown fur renders differently from a fresh renderer"
    );
}
