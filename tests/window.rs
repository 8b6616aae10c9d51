//! The viewer in a real window (run the suite under `xvfb-run -a`, as the README and
//! `.ci/run` do): it renders, takes a screenshot after a few passes, and quits.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test
#![cfg(feature = "gui")]

mod common;

#[test]
fn viewer_window_screenshot_shows_the_fur() {
    assert!(
        furgather::app::display_available(),
        "this test opens a window: run the suite under `xvfb-run -a cargo test`"
    );
    let dir = tempfile::tempdir().unwrap();
    let shot = dir.path().join("window.png");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_furgather"))
        .current_dir(common::root())
        .args([
            "view",
            "presets/default.toml",
            "--after-passes",
            "2",
            "--screenshot",
        ])
        .arg(&shot)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "viewer failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    println!("{}", String::from_utf8_lossy(&out.stdout));
    let img = image::open(&shot).unwrap().to_rgba8();
    assert!(
        img.width() >= 640 && img.height() >= 400,
        "{:?}",
        img.dimensions()
    );
    // The panes sit right of the controls: there the fur's browns must show, in many
    // shades, not a blank or black window.
    let mut brown = 0usize;
    let mut shades = std::collections::HashSet::new();
    for (x, _, p) in img.enumerate_pixels() {
        if x < img.width() / 3 {
            continue;
        }
        let [r, g, b, _] = p.0;
        if r > g && g > b && r as i32 - b as i32 > 20 {
            brown += 1;
            shades.insert([r / 4, g / 4, b / 4]);
        }
    }
    assert!(brown > 20_000, "only {brown} fur-coloured pixels");
    assert!(shades.len() > 200, "only {} shades", shades.len());
}
