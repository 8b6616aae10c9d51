//! `furgather report` on the default preset at a reduced size and ladder (what CI
//! runs): the files it writes, and what its CSV must show.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

use std::collections::BTreeMap;
use std::process::Command;

fn furgather() -> Command {
    Command::new(env!("CARGO_BIN_EXE_furgather"))
}

struct Row {
    configuration: String,
    budget: u32,
    rrmse: f64,
    rrmse_own: Option<f64>,
    reference_noise: f64,
}

fn read_csv(path: &std::path::Path) -> Vec<Row> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some(furgather::report::summary::CSV_HEADER),
        "CSV header"
    );
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            assert_eq!(f.len(), 13, "{l}");
            Row {
                configuration: f[0].to_string(),
                budget: f[5].parse().unwrap(),
                rrmse: f[8].parse().unwrap(),
                rrmse_own: f[10].parse().ok(),
                reference_noise: f[12].parse().unwrap(),
            }
        })
        .collect()
}

#[test]
fn the_report_on_the_default_preset_shows_error_falling_above_the_reference_noise() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("report");
    let refs = dir.path().join("refs");
    let run = || {
        furgather()
            .args(["report", "presets/default.toml", "-o"])
            .arg(&out)
            .arg("--reference-dir")
            .arg(&refs)
            .args([
                "--width",
                "64",
                "--ladder",
                "1,2,4",
                "--converged-factor",
                "4",
                "--reference-frames",
                "8",
                "--reference-spp",
                "8",
                "--modes",
                "combined,true-hair",
                "--samplers",
                "raised-triangle",
            ])
            .output()
            .unwrap()
    };
    let first = run();
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    for name in [
        "report.md",
        "error_vs_time.csv",
        "error_vs_time.png",
        "images/reference.png",
    ] {
        assert!(out.join(name).is_file(), "{name} missing");
    }
    let rows = read_csv(&out.join("error_vs_time.csv"));
    let mut by_config: BTreeMap<&str, Vec<&Row>> = BTreeMap::new();
    for r in &rows {
        by_config.entry(&r.configuration).or_default().push(r);
    }
    // 2 primaries x 2 cache settings x 2 modes x 1 sampler, 3 budgets each.
    assert_eq!(by_config.len(), 8, "{:?}", by_config.keys());
    for v in by_config.values() {
        let budgets: Vec<u32> = v.iter().map(|r| r.budget).collect();
        assert_eq!(budgets, [1, 2, 4]);
    }

    // The reference's own configuration is unbiased against it: its error falls
    // with budget. From 1 to 4 frames its noise halves; with the reference's noise
    // (well under it) added in quadrature the ratio stays near 0.5, and over a
    // thousand pixels the rRMSE itself varies by a few percent, so 0.75 cannot be
    // crossed by chance.
    let unbiased = &by_config["rays-cache-off-true-hair-raised-triangle"];
    let (e1, e4) = (unbiased[0].rrmse, unbiased[2].rrmse);
    assert!(e4 < 0.75 * e1, "error at 4 frames {e4} vs 1 frame {e1}");
    assert!(unbiased[1].rrmse < e1 && e4 < unbiased[1].rrmse);
    // Noise alone falls as well, for every configuration.
    for (name, v) in &by_config {
        let (n1, n4) = (v[0].rrmse_own.unwrap(), v[2].rrmse_own.unwrap());
        assert!(n4 < 0.75 * n1, "{name}: own error {n4} at 4 vs {n1} at 1");
    }
    // The reference's noise is below every error reported.
    let noise = rows[0].reference_noise;
    assert!(rows.iter().all(|r| r.reference_noise == noise));
    let smallest = rows.iter().map(|r| r.rrmse).fold(f64::INFINITY, f64::min);
    assert!(
        noise > 0.0 && noise < smallest,
        "reference noise {noise} vs {smallest}"
    );

    // A second report reuses the reference kept on disk.
    let second = run();
    assert!(second.status.success());
    let stdout = String::from_utf8_lossy(&second.stdout);
    assert!(stdout.contains("reference reused"), "{stdout}");
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("reused from"), "{md}");
    // The preset's own noise, with its budget and times to 5% and 1%.
    assert!(
        md.contains("## Noise of the preset's own configuration") && md.contains("brightest 1%"),
        "{md}"
    );
}

#[test]
fn bad_report_arguments_are_one_line_errors() {
    for args in [
        &["--ladder", "1,0,4"][..],
        &["--modes", "combined,sideways"],
        &["--max-secs", "nan"],
        &["--reference-frames", "1"],
        &["--caches", "maybe"],
    ] {
        let out = furgather()
            .args(["report", "presets/default.toml", "-o", "/nonexistent/never"])
            .args(args)
            .output()
            .unwrap();
        assert!(!out.status.success(), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}
