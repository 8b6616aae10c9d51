//! The command line as a user meets it: outputs on disk, one-line errors, exit code 2.

mod common;

use std::process::Command;

fn furgather() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_furgather"));
    c.current_dir(common::root());
    c
}

fn one_line_failure(out: &std::process::Output, expect: &str) {
    assert_eq!(
        out.status.code(),
        Some(2),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    assert!(err.contains(expect), "{err}");
}

#[test]
fn render_writes_png_exr_and_stats() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("r.png");
    let exr = dir.path().join("r.exr");
    let stats = dir.path().join("s.json");
    let out = furgather()
        .args([
            "render",
            "--width",
            "48",
            "--spp",
            "1",
            "--primary",
            "rays",
            "-o",
        ])
        .arg(&png)
        .arg("--exr")
        .arg(&exr)
        .arg("--stats")
        .arg(&stats)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("plan:") && stdout.contains("primary"),
        "{stdout}"
    );
    let img = image::open(&png).unwrap();
    assert_eq!(img.width(), 48);
    assert!(image::open(&exr)
        .unwrap()
        .into_rgb32f()
        .pixels()
        .all(|p| p.0.iter().all(|v| v.is_finite())));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    assert_eq!(json["plan"]["hair_bvh"], true);
    assert_eq!(json["rays"]["primary"].as_u64().unwrap(), 48 * 36);
    // The embedded default renders by coverage: no hair BVH, no primary rays.
    let out = furgather()
        .args(["render", "--width", "48", "-o"])
        .arg(&png)
        .arg("--stats")
        .arg(&stats)
        .output()
        .unwrap();
    assert!(out.status.success());
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    assert_eq!(json["plan"]["hair_bvh"], false, "{json}");
    assert_eq!(json["rays"]["primary"].as_u64().unwrap(), 0);
}

#[test]
fn every_aov_renders_from_the_cli() {
    let dir = tempfile::tempdir().unwrap();
    for aov in ["coverage", "depth", "tangent", "ao"] {
        let png = dir.path().join(format!("{aov}.png"));
        let out = furgather()
            .args([
                "render",
                "presets/bunny.toml",
                "--width",
                "40",
                "--spp",
                "1",
                "--ao-samples",
                "2",
                "--aov",
                aov,
                "-o",
            ])
            .arg(&png)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{aov}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(png.exists());
    }
}

#[test]
fn export_hair_round_trips_through_a_preset() {
    let dir = tempfile::tempdir().unwrap();
    let hair = dir.path().join("fur.hair");
    let out = furgather()
        .args(["export-hair", "-o"])
        .arg(&hair)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let fur = furgather::scene::hair_file::read(&hair).unwrap();
    let grown = furgather::Preset::embedded_default()
        .unwrap()
        .scene()
        .unwrap()
        .fur;
    assert_eq!(fur.points, grown.points);
    assert_eq!(fur.radii, grown.radii);
    // A preset that loads those strands instead of growing them renders.
    let preset = dir.path().join("loaded.toml");
    std::fs::write(
        &preset,
        "[fur]\nhair_file = \"fur.hair\"\n[camera]\nposition = [0, 0.6, 4.6]\nwidth = 40\nheight = 30\n",
    )
    .unwrap();
    let out = furgather()
        .arg("render")
        .arg(&preset)
        .arg("-o")
        .arg(dir.path().join("l.png"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn bad_inputs_fail_in_one_line_with_exit_code_2() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[look]\nspecular = 7\n[fur]\nstrands = 10\n").unwrap();
    let out = furgather().arg("render").arg(&bad).output().unwrap();
    one_line_failure(&out, "look.specular = 7: must be within 0..=1");

    std::fs::write(&bad, "[fur]\nstrands = 10\ncolour = 3\n").unwrap();
    let out = furgather().arg("info").arg(&bad).output().unwrap();
    one_line_failure(&out, "colour");

    std::fs::write(&bad, "[fur\n").unwrap();
    let out = furgather().arg("info").arg(&bad).output().unwrap();
    one_line_failure(&out, "bad.toml");

    let out = furgather()
        .args(["render", "does/not/exist.toml"])
        .output()
        .unwrap();
    one_line_failure(&out, "does/not/exist.toml");

    let hair = dir.path().join("broken.hair");
    std::fs::write(&hair, b"HAIR\x05\x00\x00\x00").unwrap();
    std::fs::write(&bad, "[fur]\nhair_file = \"broken.hair\"\n").unwrap();
    let out = furgather().arg("render").arg(&bad).output().unwrap();
    one_line_failure(&out, "broken.hair");

    let out = furgather()
        .args(["render", "--aov", "normals"])
        .output()
        .unwrap();
    one_line_failure(&out, "--aov normals");

    let out = furgather()
        .args(["render", "--width", "100000"])
        .output()
        .unwrap();
    one_line_failure(&out, "camera.width");
}

#[test]
fn a_failed_write_keeps_the_old_file() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("keep.png");
    std::fs::write(&png, b"old").unwrap();
    // An invalid preset fails before anything is written.
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[fur]\nstrands = 10\nsegments = 0\n").unwrap();
    let out = furgather()
        .arg("render")
        .arg(&bad)
        .arg("-o")
        .arg(&png)
        .output()
        .unwrap();
    one_line_failure(&out, "fur.segments");
    assert_eq!(std::fs::read(&png).unwrap(), b"old");
}

#[test]
fn compare_writes_one_pane_per_model() {
    let dir = tempfile::tempdir().unwrap();
    let sheet = dir.path().join("sheet.png");
    let out = furgather()
        .args([
            "compare",
            "presets/kajiya_kay.toml",
            "--width",
            "40",
            "--spp",
            "1",
            "--passes",
            "1",
            "-o",
        ])
        .arg(&sheet)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let img = image::open(&sheet).unwrap();
    assert_eq!(img.width(), 2 * 40 + 4, "two panes and a gutter");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("9.53°"), "prints the p ↔ β match: {stdout}");
    let out = furgather()
        .args(["compare", "--models", "phong"])
        .output()
        .unwrap();
    one_line_failure(&out, "--models phong");
}

#[test]
fn compare_modes_writes_a_sheet_and_a_table_and_fit_rho_prints_a_curve() {
    let dir = tempfile::tempdir().unwrap();
    let sheet = dir.path().join("modes.png");
    let out = furgather()
        .args([
            "compare",
            "--modes",
            "skin,combined,true-hair",
            "--width",
            "32",
            "--spp",
            "1",
            "--passes",
            "1",
            "-o",
        ])
        .arg(&sheet)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(image::open(&sheet).unwrap().width(), 3 * 32 + 2 * 4);
    let table = std::fs::read_to_string(sheet.with_extension("md")).unwrap();
    assert!(
        table.contains("| combined |") && table.contains("| true-hair |"),
        "{table}"
    );
    let out = furgather()
        .args([
            "fit-rho", "--width", "24", "--spp", "1", "--passes", "1", "--steps", "4",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("best rho"));
    let out = furgather()
        .args(["compare", "--modes", "fog"])
        .output()
        .unwrap();
    one_line_failure(&out, "--modes fog");
}

#[test]
fn animation_writes_a_numbered_sequence_and_a_flicker_figure() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("anim.png");
    let o = furgather()
        .args(["render", "--frames", "3", "--orbit", "2", "--dolly", "0.95"])
        .args(["--width", "64", "--passes", "1", "-o"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("flicker over 2 frame pairs"), "{stdout}");
    for k in 0..3 {
        assert!(dir.path().join(format!("anim_{k:04}.png")).exists());
    }
    for (flag, value, expect) in [
        ("--frames", "0", "--frames 0"),
        ("--dolly", "-1", "--dolly -1"),
    ] {
        let o = furgather()
            .args(["render", flag, value, "--width", "32", "-o"])
            .arg(&out)
            .output()
            .unwrap();
        one_line_failure(&o, expect);
    }
    let o = furgather()
        .args(["render", "--lattice", "maybe"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
}

#[cfg(feature = "gui")]
#[test]
fn the_viewer_without_a_display_says_so_in_one_line() {
    let out = furgather()
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .unwrap();
    one_line_failure(&out, "no display");
    assert!(String::from_utf8_lossy(&out.stderr).contains("furgather render"));
}
