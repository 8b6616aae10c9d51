//! The scene matrix (`bench --noise --matrix`) at CI size: a regression check on
//! its variance, no timings.
//!
//! Five cells, one per groom, each under a different stiff light, at `WIDTH`
//! pixels with a quarter of the strands. The figure is `noise::measure`'s
//! error·√pass after `PASSES` passes (the spread of 4 renders with independent
//! gather seeds, over covered pixels). Beside it, `tests/matrix_noise.json`
//! keeps, per cell, the figure's mean and standard deviation over
//! `STORED_REPLICAS` base seeds; the test fails a cell whose figure today lies
//! beyond `SIGMAS` standard deviations of the stored mean (either way: a drop
//! that large is as much a change to look at as a rise).
//!
//! Regenerate after a deliberate change to the noise (and say why in the
//! commit):
//!
//!     cargo test --release --test matrix -- --ignored regenerate
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

mod common;

use furgather::report::matrix::{self, Cell, Groom, Light};
use furgather::report::noise;

const WIDTH: u32 = 64;
const PASSES: u32 = 4;
const STORED_REPLICAS: u64 = 8;
const SIGMAS: f64 = 4.5;

fn cells() -> [Cell; 5] {
    [
        Cell {
            groom: Groom::Paper,
            light: Light::Sun {
                radius_deg: 0.5,
                share: 0.9,
            },
        },
        Cell {
            groom: Groom::ShortDense,
            light: Light::MadeSunMap,
        },
        Cell {
            groom: Groom::Flattened,
            light: Light::NearEmitter,
        },
        Cell {
            groom: Groom::LongSparse,
            light: Light::Map("studio.exr"),
        },
        Cell {
            groom: Groom::Bunny,
            light: Light::Map("park.exr"),
        },
    ]
}

fn inputs() -> matrix::Inputs {
    let scratch =
        std::env::temp_dir().join(format!("furgather-matrix-test-{}", std::process::id()));
    matrix::Inputs::new(&common::root(), &scratch).unwrap()
}

/// The cell at test size with base seed `seed`: its error·√pass.
fn figure(inputs: &matrix::Inputs, cell: Cell, seed: u64) -> f64 {
    let mut p = matrix::preset(cell, inputs, WIDTH).unwrap();
    let fur = &mut p.file.fur;
    fur.strands = fur.strands.map(|n| n / 4);
    fur.density = fur.density.map(|d| d / 4.0);
    p.file.render.seed = seed;
    p.validate().unwrap();
    let run = noise::measure(&p, PASSES, None).unwrap();
    assert!(run.error_sqrt_pass.is_finite() && run.error_sqrt_pass > 0.0);
    run.error_sqrt_pass
}

fn stored_path() -> std::path::PathBuf {
    common::root().join("tests/matrix_noise.json")
}

#[test]
fn matrix_noise_has_not_moved() {
    let text = std::fs::read_to_string(stored_path()).unwrap_or_else(|e| {
        panic!(
            "{}: {e} (regenerate: see tests/matrix.rs)",
            stored_path().display()
        )
    });
    let stored: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(
        (stored["width"].as_u64(), stored["passes"].as_u64()),
        (Some(WIDTH as u64), Some(PASSES as u64)),
        "made for another budget: regenerate (see tests/matrix.rs)"
    );
    let inputs = inputs();
    let mut failures = Vec::new();
    for cell in cells() {
        let name = cell.name();
        let s = &stored["cells"][&name];
        let (mean, sd) = (s["mean"].as_f64().unwrap(), s["sd"].as_f64().unwrap());
        let today = figure(&inputs, cell, 1);
        // A spread of at least 2% of the mean: eight replicas estimate the
        // standard deviation itself only to about a quarter.
        let tolerance = SIGMAS * sd.max(0.02 * mean);
        if (today - mean).abs() > tolerance {
            failures.push(format!(
                "{name}: error·√pass {today:.4}, stored {mean:.4} ± {sd:.4}"
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
#[ignore = "writes tests/matrix_noise.json; run after a deliberate change to the noise"]
fn regenerate() {
    let inputs = inputs();
    let mut cells_json = serde_json::Map::new();
    for cell in cells() {
        let figures: Vec<f64> = (0..STORED_REPLICAS)
            .map(|k| figure(&inputs, cell, 1000 + k))
            .collect();
        let n = figures.len() as f64;
        let mean = figures.iter().sum::<f64>() / n;
        let sd = (figures.iter().map(|f| (f - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        eprintln!("{}: {mean:.4} ± {sd:.4}", cell.name());
        cells_json.insert(cell.name(), serde_json::json!({ "mean": mean, "sd": sd }));
    }
    let v = serde_json::json!({
        "width": WIDTH,
        "passes": PASSES,
        "replicas": STORED_REPLICAS,
        "cells": cells_json,
    });
    std::fs::write(
        stored_path(),
        serde_json::to_string_pretty(&v).unwrap() + "\n",
    )
    .unwrap();
}
