//! The reflection cache through the renderer: invalidation by stage shown by ray
//! counts, cancellation, the white furnace through cached nodes, and the layout the
//! plan reports.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

mod common;

use furgather::render::RenderSettings;
use furgather::shading::{Look, Occlusion};
use furgather::Renderer;

fn small() -> (furgather::Scene, Look, RenderSettings) {
    let p = common::small("default.toml", 96, 6000, 2);
    let mut settings = p.render_settings();
    // Long enough strands at 96 px to be cached at these densities.
    settings.cache.min_pixel_length = 1.0;
    settings.cache.diffuse_density = 0.5;
    settings.cache.specular_density = 1.0;
    // Ray counts below are exact stage costs only when every ray is traced: with
    // environment sampling, directions that fall outside a shell are not, and how
    // many do depends on β.
    settings.env_sampling = false;
    // Ray-traced visibility, so the primary pass shows in the ray counts too.
    settings.primary = furgather::render::PrimaryMethod::Rays;
    (p.scene().unwrap(), p.look(), settings)
}

/// Gather rays a change costs until the image is back at the planned passes.
fn rays_after(r: &mut Renderer) -> (u64, u64, u64, u64) {
    let before = r.stats().rays.clone();
    r.render();
    let after = &r.stats().rays;
    (
        after.primary - before.primary,
        after.diffuse - before.diffuse,
        after.specular - before.specular,
        after.skin - before.skin,
    )
}

#[test]
fn invalidation_by_stage_is_shown_by_ray_counts() {
    let (scene, look, settings) = small();
    let mut r = Renderer::new(scene, look.clone(), settings.clone());
    let (primary, d0, s0, k0) = rays_after(&mut r);
    assert!(primary > 0 && d0 > 0 && s0 > 0 && k0 > 0);
    let summary = r.plan().cache.expect("the plan reports the cache");
    assert!(summary.cached_strands > 0 && summary.diffuse_nodes > 0 && summary.specular_nodes > 0);

    // A colour change regathers nothing.
    let mut l = look.clone();
    l.hair_color *= 0.5;
    l.specular = 0.3;
    let inv = r.set_look(l.clone());
    assert!(inv.image && !inv.diffuse && !inv.specular && !inv.layout && !inv.primary);
    assert_eq!(rays_after(&mut r), (0, 0, 0, 0));

    // β_s resets the specular sums only.
    l.blur_specular_rad *= 0.5;
    let inv = r.set_look(l.clone());
    assert!(inv.specular && !inv.diffuse && !inv.primary);
    assert_eq!(rays_after(&mut r), (0, 0, s0, 0));

    // β_d resets the diffuse sums (hair and skin share the diffuse stage).
    l.blur_diffuse_rad *= 0.5;
    let inv = r.set_look(l.clone());
    assert!(inv.diffuse && !inv.specular);
    let (p, d, s, k) = rays_after(&mut r);
    assert_eq!((p, d, s, k), (0, d0, 0, k0));

    // ρ and the occlusion mode reset both lobes; primary visibility stays.
    l.density_rho = 4.0;
    assert_eq!(rays_after_look(&mut r, &l), (0, d0, s0, k0));
    l.occlusion = Occlusion::Volumetric;
    let (p, d, s, k) = rays_after_look(&mut r, &l);
    assert!(p == 0 && d == d0 && s == s0 && k == k0);

    // A specular density change relays the cache: diffuse untouched, and only the
    // specular nodes the new layout adds are gathered.
    let mut st = settings.clone();
    st.cache.specular_density *= 2.0;
    let before = r.plan().cache.unwrap();
    let nodes_before = before.specular_nodes;
    let inv = r.update(l.clone(), st.clone());
    assert!(inv.layout && !inv.diffuse && !inv.specular && !inv.primary);
    let nodes_after = r.plan().cache.unwrap().specular_nodes;
    assert!(nodes_after > nodes_before);
    let (p, d, s, k) = rays_after(&mut r);
    assert_eq!((p, d, k), (0, 0, 0));
    let per_node = (settings.specular_rays * settings.passes) as u64;
    assert!(s > 0 && s < s0, "specular rays {s} of {s0}");
    // Every new node costs one full catch-up; surviving nodes cost nothing.
    let carried_specular = inv.carried_nodes - before.diffuse_nodes;
    assert!(carried_specular > 0);
    assert_eq!(s, (nodes_after - carried_specular) as u64 * per_node);

    // Pixel samples redo primary visibility.
    let mut st2 = st.clone();
    st2.samples_per_pixel = 3;
    let inv = r.update(l.clone(), st2);
    assert!(inv.primary);
    let (p, _, _, _) = rays_after(&mut r);
    assert!(p > 0);
}

fn rays_after_look(r: &mut Renderer, l: &Look) -> (u64, u64, u64, u64) {
    r.set_look(l.clone());
    rays_after(r)
}

#[test]
fn a_cancelled_pass_completes_later_to_the_same_bits() {
    let (scene, look, settings) = small();
    let mut plain = Renderer::new(scene.clone(), look.clone(), settings.clone());
    let expected = plain.render().clone();

    let mut r = Renderer::new(scene, look, settings);
    r.run_pass();
    let cancel = std::sync::atomic::AtomicBool::new(true);
    let out = r.run_pass_cancellable(Some(&cancel)).unwrap();
    assert_eq!(out.rays.total(), 0, "a cancelled pass traces nothing");
    assert!(out.behind > 0);
    assert_eq!(r.passes_done(), 1);
    let img = r.render().clone();
    assert_eq!(r.passes_done(), 2);
    assert!(
        img.pixels == expected.pixels,
        "cancellation changed the image"
    );
}

#[test]
fn white_furnace_through_the_cache() {
    // Uniform white light, no occlusion: every node and hit gathers exactly 1, so a
    // hair pixel is k_d·tint + k_s wherever it reads the cache.
    let (mut scene, mut look, settings) = small();
    scene.environment = furgather::scene::env::Environment::constant(glam::Vec3::ONE);
    look.occlusion = Occlusion::None;
    let mut r = Renderer::new(scene.clone(), look.clone(), settings);
    let img = r.render().clone();
    assert!(r.plan().cache.unwrap().cached_strands > 0);
    let (frame, layout, sums) = r.shading_state().unwrap();
    let mut checked = 0;
    for (f, s) in frame.fragments.iter().zip(sums) {
        if f.kind == furgather::render::primary::FragmentKind::Strand {
            let c = furgather::render::resolve::fragment_radiance(&scene, &look, layout, f, s);
            let tint = scene.fur.colors[f.surface.strand as usize];
            let expected = look.hair_color * tint + glam::Vec3::splat(look.specular);
            assert!(
                (c - expected).abs().max_element() < 1e-5,
                "{c} vs {expected}"
            );
            checked += 1;
        }
    }
    assert!(checked > 100);
    assert!(img.pixels.iter().all(|p| p.is_finite()));
}

#[test]
fn cache_off_gathers_at_every_hit_and_lays_out_nothing() {
    let (scene, look, mut settings) = small();
    settings.cache.enabled = false;
    let mut r = Renderer::new(scene, look, settings);
    r.render();
    let c = r.plan().cache.unwrap();
    assert_eq!(c.diffuse_nodes + c.specular_nodes, 0);
    assert!(r.plan().cache_mode == "off");
}

/// Lattices against nodes placed per frame, on a short orbit: the shading at fixed
/// visibility changes far less from frame to frame with the lattices.
#[test]
fn lattices_flicker_less_than_per_frame_nodes() {
    use furgather::scene::CameraMove;
    use furgather::study::flicker::{animate, mean_flicker};
    let mut p = common::preset("default.toml");
    common::shrink(&mut p, 200, 2);
    p.file.render.passes = 1;
    let mv = CameraMove {
        frames: 4,
        orbit_deg: 3.0,
        dolly: 0.97,
    };
    let figure = |lattice: bool| {
        let mut settings = p.render_settings();
        settings.cache.lattice = lattice;
        let mut r = Renderer::new(p.scene().unwrap(), p.look(), settings);
        let figures = animate(&mut r, mv, |_, _, _, _| Ok::<(), ()>(())).unwrap();
        assert_eq!(figures.len(), 3);
        mean_flicker(&figures)
    };
    let on = figure(true);
    let off = figure(false);
    assert!(on.pixels > 1000 && off.pixels > 1000);
    assert!(
        on.shading_abs * 3.0 <= off.shading_abs,
        "lattice {} vs per-frame {}",
        on.shading_abs,
        off.shading_abs
    );
}

#[test]
fn a_preview_after_a_change_leaves_the_render_bit_identical() {
    let (scene, look, settings) = small();
    let mut l = look.clone();
    l.blur_specular_rad *= 0.5;
    let mut plain = Renderer::new(scene.clone(), look.clone(), settings.clone());
    plain.render();
    plain.set_look(l.clone());
    let expected = plain.render().clone();

    let mut r = Renderer::new(scene, look, settings);
    r.render();
    r.set_look(l);
    let before = r.stats().rays.specular;
    let preview = r.preview(1, [6, 3], None).expect("a reset lobe is behind");
    assert!(r.stats().rays.specular > before, "the preview gathers");
    assert_eq!(r.passes_done(), 0);
    assert!(preview.pixels.iter().all(|p| p.is_finite()));
    assert!(preview.pixels != expected.pixels);
    assert!(
        r.render().pixels == expected.pixels,
        "the preview leaked into the sums"
    );
}

/// A fresh frame (a regrown groom) previews at a third of the resolution per
/// axis, enlarged to the camera's; the renderer is then exactly one that never
/// previewed, camera included.
#[test]
fn a_coarse_preview_of_a_fresh_frame_leaves_the_render_bit_identical() {
    let (scene, look, settings) = small();
    let camera = scene.camera.clone();
    let mut plain = Renderer::new(scene.clone(), look.clone(), settings.clone());
    let expected = plain.render().clone();

    let mut r = Renderer::new(scene, look, settings);
    let preview = r
        .preview_coarse(3, 2, 1, [6, 3], None)
        .expect("a fresh frame is behind");
    assert_eq!(
        (preview.width, preview.height),
        (camera.width, camera.height)
    );
    assert!(preview.pixels.iter().all(|p| p.is_finite()));
    assert!(preview.mean().length() > 0.0, "the preview shows the fur");
    assert_eq!(r.scene.camera, camera);
    assert_eq!(r.passes_done(), 0);
    assert!(
        r.render().pixels == expected.pixels,
        "the coarse preview leaked into the render"
    );
}

/// A fresh frame's preview of one strand in two, twice as wide (coverage
/// visibility: nothing traces hair, so the fur may be simplified): the renderer
/// gets its whole fur back and renders exactly as one that never previewed.
#[test]
fn a_simplified_coarse_preview_leaves_the_render_bit_identical() {
    let mut p = common::preset("default.toml");
    common::shrink(&mut p, 192, 2);
    p.file.render.passes = 1;
    let scene = p.scene().unwrap();
    let (look, settings) = (p.look(), p.render_settings());
    assert_eq!(settings.primary, furgather::render::PrimaryMethod::Coverage);
    let expected = Renderer::new(scene.clone(), look.clone(), settings.clone())
        .render()
        .clone();
    let mut r = Renderer::new(scene.clone(), look, settings);
    let preview = r
        .preview_coarse(3, 2, 1, [6, 3], None)
        .expect("fresh frame");
    assert!(preview.pixels.iter().all(|c| c.is_finite()));
    assert!(preview.mean().length() > 0.0, "the preview shows the fur");
    assert!(r.scene.fur == scene.fur, "the whole fur is back");
    assert!(
        r.render().pixels == expected.pixels,
        "the simplified preview leaked into the render"
    );
}

/// The simplified preview shows what the whole fur's preview shows, at the
/// viewer's size (default.toml, 480 px, previewed at 160): the hair's mean
/// coverage of the coarse frame (raster, no noise: only the simplification
/// differs; 1.3% more here, as two strands drawn as one overlap a little less)
/// within 2%, and the previews' mean luminance within that 2% plus four standard
/// errors of their one-ray noise, over three gather seeds each.
#[test]
fn a_simplified_coarse_preview_keeps_the_furs_coverage_and_brightness() {
    use furgather::render::primary::FragmentKind;
    let p = common::preset("default.toml");
    let scene = p.scene().unwrap();
    let (look, settings) = (p.look(), p.render_settings());
    let hair = |stride: usize| {
        let mut s = scene.clone();
        s.fur = s.fur.simplified(stride);
        s.camera.width = s.camera.width.div_ceil(3);
        s.camera.height = s.camera.height.div_ceil(3);
        let mut r = Renderer::new(s, look.clone(), settings.clone());
        let frame = r.primary();
        let pixels = (frame.width * frame.height) as f64;
        frame
            .fragments
            .iter()
            .filter(|f| f.kind == FragmentKind::Strand)
            .map(|f| f.weight as f64)
            .sum::<f64>()
            / pixels
    };
    let (whole, simplified) = (hair(1), hair(2));
    assert!(whole > 0.3, "the fur covers the frame: {whole}");
    assert!(
        (simplified / whole - 1.0).abs() < 0.02,
        "hair coverage {simplified} simplified vs {whole} whole"
    );

    let seeds = 3u64;
    let mean = |stride: usize| {
        let means: Vec<f64> = (0..seeds)
            .map(|seed| {
                let mut s = settings.clone();
                s.gather_seed = 100 + seed;
                let mut r = Renderer::new(scene.clone(), look.clone(), s);
                let img = r.preview_coarse(3, stride, 1, [6, 3], None).unwrap();
                img.pixels
                    .iter()
                    .map(|&c| furgather::render::metrics::luminance(c))
                    .sum::<f64>()
                    / img.pixels.len() as f64
            })
            .collect();
        let n = seeds as f64;
        let m = means.iter().sum::<f64>() / n;
        let var = means.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0);
        (m, var / n)
    };
    let ((mw, vw), (ms, vs)) = (mean(1), mean(2));
    let tolerance = 0.02 * mw + 4.0 * (vw + vs).sqrt();
    assert!(
        (ms - mw).abs() < tolerance,
        "preview mean {ms} simplified vs {mw} whole (tolerance {tolerance})"
    );
}

#[test]
fn only_hits_shaded_at_the_hit_hold_sums_across_relayouts() {
    // A β change resets the sums of the hits shaded at the hit only; that is right
    // only if a hit reading the cache never holds sums of its own (a read of nodes
    // not yet gathered falls back to them). Relayouts move strands in and out of
    // the cache: check after each.
    let (scene, look, settings) = small();
    let mut r = Renderer::new(scene, look.clone(), settings.clone());
    r.render();
    let check = |r: &Renderer, when: &str| {
        let (frame, layout, sums) = r.shading_state().expect("rendered");
        let mut cached = 0;
        for (f, s) in frame.fragments.iter().zip(sums) {
            if f.kind != furgather::render::primary::FragmentKind::Strand {
                continue;
            }
            for lobe in furgather::cache::CacheLobe::BOTH {
                if layout.is_cached(f.surface.strand, lobe) {
                    cached += 1;
                    let own = match lobe {
                        furgather::cache::CacheLobe::Diffuse => s.diffuse,
                        furgather::cache::CacheLobe::Specular => s.specular,
                    };
                    assert_eq!(own.passes, 0, "{when}: a cached hit holds sums");
                }
            }
        }
        assert!(cached > 0, "{when}: some hits read the cache");
    };
    check(&r, "first layout");
    for min_px in [6.0, 1.0] {
        let mut s = settings.clone();
        s.cache.min_pixel_length = min_px;
        let inv = r.update(look.clone(), s);
        assert!(inv.layout, "min_pixel_length {min_px} relays the cache");
        r.render();
        check(&r, &format!("min_pixel_length {min_px}"));
    }
}
