//! Every shipped preset renders at reduced size, with assertions on the image.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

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

/// `sunlit.toml` is the stiff case #25 asks for: a sun of angular radius ≤ 3° that
/// carries ≥ 75% of the irradiance on an upward-facing surface. The sun's part in
/// closed form (a cap wholly above the horizon: L_s·π sin² r·(s·Y)); the sky's by
/// a midpoint quadrature over the upper hemisphere, the cap left out (it is 0.006
/// sr, a few tenths of a percent of the sky's part).
#[test]
fn sunlit_preset_has_a_small_sun_with_most_of_the_light() {
    let p = common::preset("sunlit.toml");
    let e = &p.file.environment;
    assert!(
        e.kind == furgather::preset::EnvironmentKind::Sky && e.sun_angle_deg <= 3.0,
        "{e:?}"
    );
    let env = p.environment().unwrap();
    let s = glam::Vec3::from(e.sun_direction).normalize();
    let r = (e.sun_angle_deg as f64).to_radians();
    assert!(
        s.y as f64 > r.sin(),
        "the sun's disc lies above the horizon"
    );
    let sun = e.sun_intensity as f64
        * env.intensity as f64
        * std::f64::consts::PI
        * r.sin().powi(2)
        * s.y as f64;
    let lum = |c: glam::Vec3| 0.2126 * c.x as f64 + 0.7152 * c.y as f64 + 0.0722 * c.z as f64;
    let (nt, np) = (1000, 2000);
    let mut sky = 0.0f64;
    for i in 0..nt {
        let th = std::f64::consts::FRAC_PI_2 * (i as f64 + 0.5) / nt as f64;
        for j in 0..np {
            let ph = std::f64::consts::TAU * (j as f64 + 0.5) / np as f64;
            let d = glam::DVec3::new(th.sin() * ph.cos(), th.cos(), th.sin() * ph.sin()).as_vec3();
            if (d.dot(s) as f64) < r.cos() {
                sky += lum(env.radiance(d)) * th.cos() * th.sin();
            }
        }
    }
    sky *= std::f64::consts::FRAC_PI_2 / nt as f64 * std::f64::consts::TAU / np as f64;
    let share = sun / (sun + sky);
    assert!(
        share >= 0.75,
        "the sun holds {share:.3} of the irradiance (sky {sky:.3}, sun {sun:.3})"
    );
}
