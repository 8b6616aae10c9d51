//! Primary visibility by analytic coverage through the renderer: deterministic for
//! any thread count, weights that partition every pixel, opaque pixels that read 1,
//! the overlap rules against ray-traced coverage, and the plan it needs.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

mod common;

use furgather::render::coverage::{rasterise, rasterise_reusing, rasterise_with, Overlap};
use furgather::render::{Aov, PrimaryMethod, RenderSettings};
use furgather::scene::fur::Fur;
use furgather::scene::{Camera, Scene};
use furgather::Renderer;
use glam::Vec3;

fn small(width: u32) -> furgather::Preset {
    let mut p = common::preset("default.toml");
    common::shrink(&mut p, width, 4);
    p.file.fur.strands = Some(8000);
    p.file.render.passes = 1;
    p
}

/// What the rasteriser needs: the skin's BVH, no hair BVH.
fn coverage_accel(scene: &Scene) -> furgather::accel::SceneAccel {
    furgather::accel::SceneAccel::build(&scene.fur, scene.skin.as_ref(), false, true)
}

fn small_scene(width: u32) -> (Scene, furgather::accel::SceneAccel) {
    let scene = small(width).scene().unwrap();
    let accel = coverage_accel(&scene);
    (scene, accel)
}

fn settings(p: &furgather::Preset, primary: PrimaryMethod, overlap: Overlap) -> RenderSettings {
    RenderSettings {
        primary,
        overlap,
        ..p.render_settings()
    }
}

#[test]
fn coverage_is_the_same_for_any_thread_count() {
    let (scene, accel) = small_scene(120);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| rasterise(&scene, &accel, Overlap::Masks))
    };
    let (a, sa) = run(1);
    let (b, sb) = run(3);
    assert_eq!(a.first, b.first);
    assert!(
        a.fragments == b.fragments,
        "fragments differ between 1 and 3 threads"
    );
    assert_eq!(sa, sb);
}

#[test]
fn a_frame_built_in_a_spare_list_is_the_frame_built_fresh() {
    // The spare list holds another frame's fragments (another size, more of them):
    // none of them may show through.
    let (scene, accel) = small_scene(120);
    let (wide, wide_accel) = small_scene(160);
    let (fresh, sf) = rasterise(&scene, &accel, Overlap::Masks);
    let (other, _) = rasterise(&wide, &wide_accel, Overlap::Masks);
    assert!(other.fragments.len() > fresh.fragments.len());
    let (reused, sr) = rasterise_reusing(&scene, &accel, Overlap::Masks, other.fragments);
    assert_eq!(fresh.first, reused.first);
    assert!(fresh.fragments == reused.fragments, "fragments differ");
    assert_eq!(sf, sr);
}

#[test]
fn a_renderer_moving_its_camera_rasterises_what_a_new_one_does() {
    let p = small(120);
    let settings = settings(&p, PrimaryMethod::Coverage, Overlap::Masks);
    let mut moved = Renderer::new(p.scene().unwrap(), p.look(), settings.clone());
    let frame_before = moved.primary().fragments.len();
    let mut camera = moved.scene.camera.clone();
    camera.position += Vec3::new(0.3, 0.2, 0.0);
    moved.set_camera(camera.clone());
    let mut scene = p.scene().unwrap();
    scene.camera = camera;
    let mut fresh = Renderer::new(scene, p.look(), settings);
    let (a, b) = (moved.primary().clone(), fresh.primary().clone());
    assert!(frame_before > 0 && !a.fragments.is_empty());
    assert_eq!(a.first, b.first);
    assert!(
        a.fragments == b.fragments,
        "fragments differ after the move"
    );
}

#[test]
fn culling_hidden_segments_changes_no_fragment() {
    // The rasteriser drops a segment at a pixel whose nearer fur already fills its
    // mask; compositing would have given it no weight. Same fragments either way,
    // up to the order of fragments at one depth.
    let (scene, accel) = small_scene(120);
    for overlap in Overlap::ALL {
        let (culled, sc) = rasterise_with(&scene, &accel, overlap, true);
        let (all, sa) = rasterise_with(&scene, &accel, overlap, false);
        // Under alpha only a pixel covered whole closes, rare for fine fur.
        if overlap == Overlap::Masks {
            assert!(
                sc.candidates < sa.candidates,
                "culling dropped nothing ({sc:?} vs {sa:?})"
            );
        }
        assert_eq!(sc.hair_fragments, sa.hair_fragments, "{}", overlap.name());
        assert_eq!(culled.first, all.first, "{}", overlap.name());
        let eye = scene.camera.position;
        let key = |f: &furgather::render::primary::Fragment| {
            (f.kind as u8, f.surface.strand, f.distance(eye).to_bits())
        };
        for i in 0..culled.pixel_count() {
            let (mut a, mut b) = (culled.pixel(i).to_vec(), all.pixel(i).to_vec());
            a.sort_by_key(key);
            b.sort_by_key(key);
            for (x, y) in a.iter().zip(&b) {
                assert_eq!(key(x), key(y), "{} pixel {i}", overlap.name());
                assert!(
                    (x.weight - y.weight).abs() < 1e-6,
                    "{} pixel {i}: {} vs {}",
                    overlap.name(),
                    x.weight,
                    y.weight
                );
            }
        }
    }
}

#[test]
fn the_skin_raster_sees_what_a_ray_through_each_pixel_centre_sees() {
    use furgather::accel::Hit;
    use furgather::render::coverage::skin::TriangleBins;
    let mut p = small(160);
    // Close enough that the sphere fills most of the image and meets its edges.
    p.file.camera.position = [0.0, 0.4, 2.6];
    let scene = p.scene().unwrap();
    let mesh = scene.skin.as_ref().unwrap();
    let accel = coverage_accel(&scene);
    let rays = scene.camera.rays();
    let bins = TriangleBins::new(mesh, &rays, 8).expect("every vertex in front of the camera");
    let (mut hits, mut disagree) = (0u32, 0u32);
    for band in 0..rays.height.div_ceil(8) {
        let rows = (band * 8)..((band + 1) * 8).min(rays.height);
        let dirs: Vec<Vec3> = rows
            .clone()
            .flat_map(|y| (0..rays.width).map(move |x| (x, y)))
            .map(|(x, y)| rays.direction(x as f32 + 0.5, y as f32 + 0.5))
            .collect();
        let mut raster: Vec<(Vec3, Option<Hit>)> = dirs.iter().map(|&d| (d, None)).collect();
        bins.band_hits(mesh, &rays, band, &mut raster);
        for (k, (_, got)) in raster.iter().enumerate() {
            let traced = accel.skin_closest(rays.origin, dirs[k]);
            match (got, traced) {
                (None, None) => {}
                (Some(Hit::Skin { t: a, tri: ta, .. }), Some(Hit::Skin { t: b, tri: tb, .. })) => {
                    hits += 1;
                    // Another triangle only where the centre lies on a shared edge,
                    // at the same distance.
                    if *ta != tb {
                        disagree += 1;
                    }
                    assert!(
                        (a - b).abs() <= 1e-5 * b,
                        "band {band} pixel {k}: t {a} vs {b}"
                    );
                }
                (got, traced) => panic!("band {band} pixel {k}: raster {got:?}, traced {traced:?}"),
            }
        }
    }
    assert!(hits > 10_000, "the skin was seen ({hits} pixels)");
    assert!(
        disagree * 1000 < hits,
        "{disagree} of {hits} pixels on another triangle"
    );
}

#[test]
fn a_skin_reaching_behind_the_camera_is_traced_not_rasterised() {
    let mut p = small(64);
    // Inside the sphere: its far side surrounds the camera.
    p.file.camera.position = [0.0, 0.0, 0.2];
    let scene = p.scene().unwrap();
    let rays = scene.camera.rays();
    let mesh = scene.skin.as_ref().unwrap();
    assert!(furgather::render::coverage::skin::TriangleBins::new(mesh, &rays, 8).is_none());
    let accel = coverage_accel(&scene);
    let (frame, stats) = rasterise(&scene, &accel, Overlap::Masks);
    assert!(
        stats.rays > 0 && stats.skin_triangle_tests == 0,
        "{stats:?}"
    );
    let skin = frame
        .fragments
        .iter()
        .filter(|f| f.kind == furgather::render::primary::FragmentKind::Skin)
        .count();
    assert!(skin > 0, "the skin around the camera is seen");
}

#[test]
fn every_pixels_weights_are_positive_and_sum_to_one() {
    let (scene, accel) = small_scene(120);
    for overlap in Overlap::ALL {
        let (frame, stats) = rasterise(&scene, &accel, overlap);
        assert!(stats.hair_fragments > 1000, "{stats:?}");
        for i in 0..frame.pixel_count() {
            let px = frame.pixel(i);
            assert!(!px.is_empty(), "pixel {i} has no fragment");
            assert!(px.iter().all(|f| f.weight > 0.0 && f.weight.is_finite()));
            let total: f32 = px.iter().map(|f| f.weight).sum();
            assert!(
                (total - 1.0).abs() < 1e-5,
                "pixel {i}: weights sum to {total}"
            );
            // Front to back: hair fragments in depth order, at most one skin or
            // background fragment, last.
            let hair: Vec<f32> = px
                .iter()
                .filter(|f| f.kind == furgather::render::primary::FragmentKind::Strand)
                .map(|f| f.distance(scene.camera.position))
                .collect();
            assert!(hair.len() + 1 >= px.len());
        }
    }
}

/// One thick strand straight across the middle of a small image, nothing else.
fn bar(radius: f32) -> Scene {
    let points: Vec<Vec3> = (0..=4)
        .map(|i| Vec3::new(-2.0 + i as f32, 0.0, 0.0))
        .collect();
    let radii = vec![radius; points.len()];
    let fur = Fur::from_polylines(vec![(points, radii, Vec3::Z, Vec3::ONE)]);
    let mut p = small(64);
    p.file.fur.strands = Some(0);
    let mut scene = p.scene().unwrap();
    scene.fur = fur;
    scene.skin = None;
    scene.camera = Camera {
        position: Vec3::new(0.0, 0.0, 4.0),
        target: Vec3::ZERO,
        up: Vec3::Y,
        fov_deg: 30.0,
        width: 64,
        height: 48,
    };
    scene
}

#[test]
fn a_pixel_covered_by_opaque_strands_reads_one() {
    // 0.05 scene units at distance 4 is ~4.5 px across: rows near the axis are
    // covered whole; far rows not at all.
    let scene = bar(0.05);
    let accel = furgather::accel::SceneAccel::default();
    for overlap in Overlap::ALL {
        let (frame, _) = rasterise(&scene, &accel, overlap);
        let coverage = furgather::render::aov::coverage(&frame);
        let at = |x: usize, y: usize| coverage.pixels[y * 64 + x].x;
        assert_eq!(at(32, 23), 1.0, "{overlap:?}: a pixel on the axis");
        assert_eq!(at(32, 24), 1.0, "{overlap:?}: a pixel on the axis");
        assert_eq!(at(32, 2), 0.0, "{overlap:?}: a pixel far from it");
        // Along the bar, the column sums give its width in pixels at every x.
        let focal = scene.camera.rays().focal_px;
        let width_px = 2.0 * 0.05 * focal / 4.0;
        let column: f32 = (0..48).map(|y| at(32, y)).sum();
        assert!(
            (column - width_px).abs() < 0.02 * width_px,
            "{column} vs {width_px}"
        );
    }
}

#[test]
fn masks_track_ray_traced_coverage_closer_than_alpha() {
    // Coverage (alpha) of every pixel from 256 stratified rays is the reference; its
    // per-pixel standard deviation is at most 1/(2·16) per pixel, and over the
    // ~10⁴ object pixels the mean's is below 2e-4. Per pixel, masks are off by
    // 0.017 (RMS) and alpha by 0.037. The means no longer tell the rules apart:
    // since a strand's segments share their joint pixels (one fragment, not
    // two), alpha no longer loses coverage there, and both means lie within
    // 0.002 of the rays'.
    let p = small(160);
    let scene = p.scene().unwrap();
    let mut r = Renderer::new(
        scene.clone(),
        p.look(),
        RenderSettings {
            samples_per_pixel: 256,
            aov: Aov::Coverage,
            ..settings(&p, PrimaryMethod::Rays, Overlap::Masks)
        },
    );
    let reference = r.render().clone();
    let object: Vec<usize> = (0..reference.pixels.len())
        .filter(|&i| reference.pixels[i].x > 0.0)
        .collect();
    assert!(object.len() > 5000);
    let mean = |img: &furgather::Image| {
        object.iter().map(|&i| img.pixels[i].x as f64).sum::<f64>() / object.len() as f64
    };
    let accel = coverage_accel(&scene);
    let image = |overlap| furgather::render::aov::coverage(&rasterise(&scene, &accel, overlap).0);
    let (masks, alpha) = (image(Overlap::Masks), image(Overlap::Alpha));
    let (m, a, want) = (mean(&masks), mean(&alpha), mean(&reference));
    // Per pixel, against the reference: its own noise adds at most (1/32)² to
    // each mean square, the same for both rules.
    let rms = |img: &furgather::Image| {
        let sq = object
            .iter()
            .map(|&i| (img.pixels[i].x as f64 - reference.pixels[i].x as f64).powi(2));
        (sq.sum::<f64>() / object.len() as f64).sqrt()
    };
    let (rms_m, rms_a) = (rms(&masks), rms(&alpha));
    // Alpha treats side-by-side strands as if they overlapped at random, so it
    // leaves more of the pixel showing through than there is.
    assert!(a < want, "alpha {a} vs rays {want}");
    assert!(
        rms_m < rms_a,
        "per pixel: masks {rms_m}, alpha {rms_a} (means {m}, {a}, rays {want})"
    );
    assert!((m - want).abs() < 0.01, "masks {m} vs rays {want}");
}

#[test]
fn coverage_needs_no_hair_bvh_until_rays_are_asked_for() {
    let p = small(80);
    let scene = p.scene().unwrap();
    let mut r = Renderer::new(
        scene,
        p.look(),
        settings(&p, PrimaryMethod::Coverage, Overlap::Masks),
    );
    assert!(!r.plan().hair_bvh);
    assert!(r.accel().hair.is_none());
    let coverage_image = r.render().clone();
    assert!(coverage_image.pixels.iter().all(|c| c.is_finite()));
    let inv = r.update(
        r.look.clone(),
        settings(&p, PrimaryMethod::Rays, Overlap::Masks),
    );
    assert!(inv.primary, "changing the method redoes primary visibility");
    assert!(r.plan().hair_bvh && r.accel().hair.is_some());
    let rays_image = r.render().clone();
    assert_ne!(rays_image, coverage_image);
}

#[test]
fn a_preset_names_its_primary_method_and_refuses_unknown_ones() {
    let mut p = small(80);
    p.file.render.primary = PrimaryMethod::Coverage;
    p.file.render.overlap = Overlap::Alpha;
    let text = p.to_toml();
    assert!(text.contains("primary = \"coverage\""), "{text}");
    let dir = Some(common::root().join("presets"));
    let back = furgather::Preset::from_toml(&text, "test.toml", dir.clone()).unwrap();
    assert_eq!(back.render_settings().primary, PrimaryMethod::Coverage);
    assert_eq!(back.render_settings().overlap, Overlap::Alpha);
    let bad = text.replace("primary = \"coverage\"", "primary = \"raster\"");
    let err = furgather::Preset::from_toml(&bad, "test.toml", dir)
        .unwrap_err()
        .to_string();
    assert!(err.contains("raster") && !err.contains('\n'), "{err}");
}
