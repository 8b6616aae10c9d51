//! Every shipped preset renders at reduced size, with assertions on the image.

mod common;

use furgather::{Aov, Preset};

#[test]
fn every_preset_renders_a_plausible_image() {
    let files = common::preset_files();
    assert!(
        files.len() >= 3,
        "presets/ should hold default, bunny and paper"
    );
    for path in files {
        let mut p = Preset::load(&path).unwrap();
        common::shrink(&mut p, 96, 2);
        let (beauty, stats) = common::render(&p, Aov::Beauty);
        let name = path.display();
        assert!(
            beauty
                .pixels
                .iter()
                .all(|c| c.is_finite() && c.min_element() >= 0.0),
            "{name}: non-finite or negative"
        );
        let mean = beauty.mean();
        assert!(
            mean.max_element() > 0.02,
            "{name}: black frame (mean {mean})"
        );
        let (cov, _) = common::render(&p, Aov::Coverage);
        let covered = cov.pixels.iter().map(|c| c.x as f64).sum::<f64>() / cov.pixels.len() as f64;
        assert!(
            (0.05..0.98).contains(&covered),
            "{name}: coverage fraction {covered}"
        );
        // The object is not flat: covered pixels vary.
        let lum: Vec<f32> = beauty.pixels.iter().map(|c| c.x + c.y + c.z).collect();
        let m = lum.iter().sum::<f32>() / lum.len() as f32;
        let var = lum.iter().map(|l| (l - m) * (l - m)).sum::<f32>() / lum.len() as f32;
        assert!(var > 1e-4, "{name}: uniform image");
        // Ray-traced visibility traces spp rays a pixel; coverage traces none.
        let expected_primary = match p.file.render.primary {
            furgather::render::PrimaryMethod::Rays => {
                (p.file.camera.width * p.file.camera.height * 2) as u64
            }
            furgather::render::PrimaryMethod::Coverage => 0,
        };
        assert_eq!(stats.rays.primary, expected_primary, "{name}");
    }
}

#[test]
fn embedded_default_is_the_shipped_default_toml() {
    let shipped = std::fs::read_to_string(common::root().join("presets/default.toml")).unwrap();
    assert_eq!(shipped, furgather::preset::DEFAULT_PRESET_TOML);
    // And the embedded one resolves its environment map without files on disk.
    let p = Preset::embedded_default().unwrap();
    assert!(p.environment().is_ok());
}

#[test]
fn paper_preset_is_the_talks_configuration() {
    let p = common::preset("paper.toml");
    assert_eq!((p.file.camera.width, p.file.camera.height), (640, 480));
    let n = p.file.fur.strands.unwrap();
    assert!((50_000..=56_000).contains(&n), "{n} strands");
}

#[test]
fn aovs_of_the_default_preset_are_in_range() {
    let mut p = common::preset("default.toml");
    common::shrink(&mut p, 80, 4);
    p.file.render.ao_samples = 4;
    let (cov, _) = common::render(&p, Aov::Coverage);
    assert!(cov.pixels.iter().all(|c| (0.0..=1.0).contains(&c.x)));
    let (depth, _) = common::render(&p, Aov::Depth);
    // Camera 4.6 units from a unit sphere with 0.22-long fur: hits lie in (3.2, 6).
    for (d, c) in depth.pixels.iter().zip(&cov.pixels) {
        if c.x > 0.0 {
            assert!(d.x > 3.2 && d.x < 6.0, "depth {}", d.x);
        } else {
            assert_eq!(d.x, 0.0);
        }
    }
    let (tan, _) = common::render(&p, Aov::Tangent);
    assert!(tan.pixels.iter().all(|t| t.length() <= 1.0 + 1e-4));
    assert!(tan.pixels.iter().any(|t| t.length() > 0.5));
    let (ao, stats) = common::render(&p, Aov::Ao);
    assert!(ao.pixels.iter().all(|a| (0.0..=1.0).contains(&a.x)));
    // Fur occludes: covered pixels average well below 1, background is exactly 1.
    let covered: Vec<f32> = ao
        .pixels
        .iter()
        .zip(&cov.pixels)
        .filter(|(_, c)| c.x == 1.0)
        .map(|(a, _)| a.x)
        .collect();
    let mean = covered.iter().sum::<f32>() / covered.len() as f32;
    assert!(mean < 0.8 && mean > 0.01, "mean ao on fur {mean}");
    for (a, c) in ao.pixels.iter().zip(&cov.pixels) {
        if c.x == 0.0 {
            assert_eq!(a.x, 1.0);
        }
    }
    assert!(stats.rays.ao > 0 && stats.plan.ao_rays_per_sample == 4);
}
