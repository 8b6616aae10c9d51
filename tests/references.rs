//! Every shipped preset against its stored reference image, so that a change
//! which moves the images is seen, while the renderer's own noise never fails.
//!
//! A reference (`tests/references/<preset>.exr`, 160 pixels wide) is the mean of
//! `REFERENCE_REPLICAS` independent renders at the test's budget (`PASSES`
//! passes, seeds 10_000 + k): the expectation of exactly the estimator the test
//! runs, the progressive estimator's small-sample bias included. Beside it,
//! `<preset>.json` keeps, per statistic, the mean and the standard deviation of
//! one replica over those 64 (63 degrees of freedom). The statistics are the
//! mean luminance of each tile of a 4 × 3 grid and of the whole image; taking
//! them per replica makes their spread honest whatever the correlation between
//! pixels through the cache.
//!
//! The test renders `REPLICAS` replicas (seeds 1 + k) and fails a statistic
//! beyond 4.5 standard errors of the difference of the two means, the spread
//! being the larger of the stored one and today's (a noisier renderer widens its
//! own tolerance rather than failing on noise). The whole-image comparison must
//! resolve 0.5%, so a 2% change of the hair colour fails it
//! (`a_two_percent_hair_colour_change_fails`).
//!
//! Regenerate after a deliberate change to the images (and say why in the
//! commit):
//!
//!     cargo test --release --test references -- --ignored regenerate
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

mod common;

use std::path::PathBuf;

use furgather::{Aov, Image, Preset};

const WIDTH: u32 = 160;
const PASSES: u32 = 4;
const REPLICAS: u32 = 6;
const REFERENCE_REPLICAS: u32 = 64;
const TILES: (u32, u32) = (4, 3);
const SIGMAS: f64 = 4.5;

fn reference_path(preset: &std::path::Path) -> PathBuf {
    let stem = preset.file_stem().unwrap().to_string_lossy().to_string();
    common::root()
        .join("tests/references")
        .join(format!("{stem}.exr"))
}

/// The preset at the test's size and budget, with replica seed `seed`.
fn at_budget(path: &std::path::Path, seed: u64) -> Preset {
    let mut p = Preset::load(path).unwrap();
    let spp = p.file.render.samples_per_pixel.min(4);
    common::shrink(&mut p, WIDTH, spp);
    p.file.render.passes = PASSES;
    p.file.render.seed = seed;
    p.validate().unwrap();
    p
}

fn luminance(c: glam::Vec3) -> f64 {
    (0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z) as f64
}

/// Mean luminance of each tile (row-major), then of the whole image.
fn statistics(img: &Image) -> Vec<f64> {
    let (tx, ty) = TILES;
    let mut sums = vec![0.0f64; (tx * ty) as usize + 1];
    let mut counts = vec![0.0f64; sums.len()];
    for y in 0..img.height {
        for x in 0..img.width {
            let v = luminance(img.pixels[(y * img.width + x) as usize]);
            let tile = ((y * ty / img.height) * tx + x * tx / img.width) as usize;
            sums[tile] += v;
            counts[tile] += 1.0;
            sums[(tx * ty) as usize] += v;
            counts[(tx * ty) as usize] += 1.0;
        }
    }
    sums.iter().zip(&counts).map(|(s, n)| s / n).collect()
}

/// Per statistic: mean over the replicas and the standard deviation of one.
fn replicated(
    path: &std::path::Path,
    seeds: impl Iterator<Item = u64>,
    edit: &dyn Fn(&mut Preset),
) -> Vec<(f64, f64)> {
    let runs: Vec<Vec<f64>> = seeds
        .map(|seed| {
            let mut p = at_budget(path, seed);
            edit(&mut p);
            statistics(&common::render(&p, Aov::Beauty).0)
        })
        .collect();
    spread(&runs)
}

/// Per statistic over replicas (one row of statistics each): the mean and the
/// standard deviation of one replica.
fn spread(runs: &[Vec<f64>]) -> Vec<(f64, f64)> {
    let k = runs.len() as f64;
    (0..runs[0].len())
        .map(|i| {
            let mean = runs.iter().map(|r| r[i]).sum::<f64>() / k;
            let var = runs.iter().map(|r| (r[i] - mean).powi(2)).sum::<f64>() / (k - 1.0);
            (mean, var.sqrt())
        })
        .collect()
}

fn stored_spread(path: &std::path::Path) -> Vec<(f64, f64)> {
    let json = reference_path(path).with_extension("json");
    let text = std::fs::read_to_string(&json).unwrap_or_else(|e| {
        panic!(
            "{}: {e} (regenerate: see tests/references.rs)",
            json.display()
        )
    });
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(
        (
            v["width"].as_u64(),
            v["passes"].as_u64(),
            v["replicas"].as_u64()
        ),
        (
            Some(WIDTH as u64),
            Some(PASSES as u64),
            Some(REFERENCE_REPLICAS as u64)
        ),
        "{}: made for another budget: regenerate (see tests/references.rs)",
        json.display()
    );
    v["statistics"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| (s["mean"].as_f64().unwrap(), s["sd"].as_f64().unwrap()))
        .collect()
}

fn load_reference(path: &std::path::Path) -> Image {
    let img = image::open(path)
        .unwrap_or_else(|e| {
            panic!(
                "{}: {e} (regenerate: see tests/references.rs)",
                path.display()
            )
        })
        .to_rgb32f();
    Image {
        width: img.width(),
        height: img.height(),
        pixels: img
            .pixels()
            .map(|p| glam::Vec3::new(p.0[0], p.0[1], p.0[2]))
            .collect(),
    }
}

/// Compares a preset's replicas (after `edit`) with its reference; returns the
/// failures, one line each.
fn compare(path: &std::path::Path, edit: &dyn Fn(&mut Preset)) -> Vec<String> {
    let reference = statistics(&load_reference(&reference_path(path)));
    let stored = stored_spread(path);
    let today = replicated(path, (0..REPLICAS as u64).map(|k| 1 + k), edit);
    let name = path.file_name().unwrap().to_string_lossy();
    let mut failures = Vec::new();
    let mut whole_sigma = 0.0;
    for (i, (((mean, sd), r), (_, stored_sd))) in
        today.iter().zip(&reference).zip(&stored).enumerate()
    {
        // Standard error of (today's mean − the reference's), from one replica's
        // spread; a floor of 1e-5 relative for statistics no sample moves (the
        // background), which only rounding can.
        let spread = sd.max(*stored_sd);
        let sigma = (spread * spread / REPLICAS as f64
            + stored_sd * stored_sd / REFERENCE_REPLICAS as f64)
            .sqrt()
            .max(1e-5 * r.abs());
        let whole = i == reference.len() - 1;
        let what = if whole {
            "whole image".to_owned()
        } else {
            format!("tile {i}")
        };
        if whole {
            whole_sigma = sigma;
        }
        if (mean - r).abs() > SIGMAS * sigma {
            failures.push(format!(
                "{name} {what}: luminance {mean:.5}, reference {r:.5} ({:+.2}%, {:.1}σ)",
                100.0 * (mean / r - 1.0),
                (mean - r).abs() / sigma
            ));
        }
    }
    let whole = reference[reference.len() - 1];
    assert!(
        4.0 * whole_sigma < 0.005 * whole,
        "{name}: the whole image's standard error {:.3}% cannot resolve 0.5%",
        100.0 * whole_sigma / whole
    );
    failures
}

#[test]
fn every_shipped_preset_matches_its_stored_reference() {
    let mut failures = Vec::new();
    for path in common::preset_files() {
        failures.extend(compare(&path, &|_| {}));
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn a_two_percent_hair_colour_change_fails() {
    let path = common::root().join("presets/default.toml");
    let failures = compare(&path, &|p| {
        for c in &mut p.file.look.hair_color {
            *c *= 1.02;
        }
    });
    assert!(
        failures.iter().any(|f| f.contains("whole image")),
        "a 2% brighter hair colour passed: {failures:?}"
    );
}

#[test]
#[ignore = "writes tests/references/*.exr; run on purpose after a deliberate change"]
fn regenerate() {
    for path in common::preset_files() {
        let mut sum = furgather::render::image::ImageSum::default();
        let mut runs = Vec::new();
        for k in 0..REFERENCE_REPLICAS as u64 {
            let img = common::render(&at_budget(&path, 10_000 + k), Aov::Beauty).0;
            runs.push(statistics(&img));
            sum.add(&img);
        }
        let out = reference_path(&path);
        std::fs::create_dir_all(out.parent().unwrap()).unwrap();
        sum.mean().save_exr(&out).unwrap();
        let stats: Vec<serde_json::Value> = spread(&runs)
            .into_iter()
            .map(|(mean, sd)| serde_json::json!({ "mean": mean, "sd": sd }))
            .collect();
        let json = serde_json::json!({
            "preset": path.file_name().unwrap().to_string_lossy(),
            "width": WIDTH,
            "passes": PASSES,
            "replicas": REFERENCE_REPLICAS,
            "tiles": [TILES.0, TILES.1],
            "statistics": stats,
        });
        std::fs::write(
            out.with_extension("json"),
            serde_json::to_string_pretty(&json).unwrap(),
        )
        .unwrap();
        println!("wrote {}", out.display());
    }
}
