//! The command line as a user meets it: outputs on disk, one-line errors, exit codes
//! (2 usage, 3 bad input, 4 output not writable).
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

mod common;

use std::process::Command;

fn furgather() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_furgather"));
    c.current_dir(common::root());
    c
}

fn one_line_failure(out: &std::process::Output, expect: &str) {
    failure_with_code(out, 2, expect);
}

fn failure_with_code(out: &std::process::Output, code: i32, expect: &str) {
    assert_eq!(
        out.status.code(),
        Some(code),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    assert!(err.contains(expect), "{err}");
}

/// A failure after the passes ran: the exit code, and the last line of stderr names
/// what is wrong (progress lines may come before it).
fn last_line_failure(out: &std::process::Output, code: i32, expect: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(code), "stderr: {err}");
    let last = err.trim_end().lines().last().unwrap_or_default();
    assert!(
        last.starts_with("furgather: ") && last.contains(expect),
        "{err}"
    );
}

#[test]
fn a_target_error_or_a_time_limit_stops_the_passes_and_says_why() {
    let dir = tempfile::tempdir().unwrap();
    let (png, stats) = (dir.path().join("t.png"), dir.path().join("t.json"));
    let out = furgather()
        .args([
            "render",
            "presets/default.toml",
            "--width",
            "48",
            "--strands",
            "4000",
            "--target-error",
            "12",
            "-o",
        ])
        .arg(&png)
        .arg("--stats")
        .arg(&stats)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    assert_eq!(json["schema_version"], 2);
    assert_eq!(json["tool"]["name"], "furgather");
    assert_eq!(json["preset_hash"].as_str().unwrap().len(), 16);
    assert_eq!(json["stop"]["stopped_by"], "target_error", "{json}");
    let e = json["estimated_error"].as_f64().unwrap();
    assert!(e <= 0.12 && e > 0.0, "{e}");
    assert!(json["passes"].as_u64().unwrap() >= 4);
    assert!(
        json["timings_secs"]["gather"].as_f64().unwrap() > 0.0,
        "{json}"
    );

    // Out of time before the preset's passes: the image is written, exit code 5.
    std::fs::remove_file(&png).unwrap();
    let out = furgather()
        .args([
            "render",
            "presets/default.toml",
            "--width",
            "48",
            "--strands",
            "4000",
            "--passes",
            "100000",
            "--max-secs",
            "0.05",
            "-o",
        ])
        .arg(&png)
        .arg("--stats")
        .arg(&stats)
        .output()
        .unwrap();
    last_line_failure(&out, 5, "--max-secs 0.05");
    assert!(image::open(&png).is_ok());
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    assert_eq!(json["stop"]["stopped_by"], "max_secs");
    assert!(json["passes"].as_u64().unwrap() < 100000);

    let out = furgather()
        .args(["render", "--target-error", "0"])
        .output()
        .unwrap();
    one_line_failure(&out, "--target-error 0");
}

#[test]
fn a_study_flag_of_another_study_is_refused_not_ignored() {
    for args in [
        &["compare", "--cache", "--visibility"][..],
        &["compare", "--cache", "--modes", "none,skin"],
        &["bench", "--viewer", "--samplers"],
        &["bench", "--noise", "--viewer"],
        &["compare", "--models", "cone-shell", "--cache"],
    ] {
        let out = furgather().args(args).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("cannot be used with"), "{args:?}: {err}");
    }
    // A study's own flag without its study.
    for args in [
        &["compare", "--ladder", "1,2"][..],
        &["compare", "--reference-passes", "8"],
    ] {
        let out = furgather().args(args).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("required"), "{args:?}: {err}");
    }
    let out = furgather().args(["render", "--help"]).output().unwrap();
    let help = String::from_utf8_lossy(&out.stdout);
    assert!(
        help.contains("beauty, coverage, depth, tangent, ao"),
        "{help}"
    );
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
fn bad_inputs_fail_in_one_line_with_their_exit_code() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[look]\nspecular = 7\n[fur]\nstrands = 10\n").unwrap();
    let out = furgather().arg("render").arg(&bad).output().unwrap();
    failure_with_code(&out, 3, "look.specular = 7: must be within 0..=1");

    std::fs::write(&bad, "[fur]\nstrands = 10\ncolour = 3\n").unwrap();
    let out = furgather().arg("info").arg(&bad).output().unwrap();
    failure_with_code(&out, 3, "colour");

    std::fs::write(&bad, "[fur\n").unwrap();
    let out = furgather().arg("info").arg(&bad).output().unwrap();
    failure_with_code(&out, 3, "bad.toml");

    let out = furgather()
        .args(["render", "does/not/exist.toml"])
        .output()
        .unwrap();
    failure_with_code(&out, 3, "does/not/exist.toml");

    let hair = dir.path().join("broken.hair");
    std::fs::write(&hair, b"HAIR\x05\x00\x00\x00").unwrap();
    std::fs::write(&bad, "[fur]\nhair_file = \"broken.hair\"\n").unwrap();
    let out = furgather().arg("render").arg(&bad).output().unwrap();
    failure_with_code(&out, 3, "broken.hair");

    let out = furgather()
        .args(["render", "--aov", "normals"])
        .output()
        .unwrap();
    one_line_failure(&out, "'normals' for '--aov");

    let out = furgather()
        .args(["render", "--width", "100000"])
        .output()
        .unwrap();
    one_line_failure(&out, "camera.width");

    // An output that cannot be written: 4, naming the path (after any progress
    // lines of the passes).
    let out = furgather()
        .args(["render", "--width", "16", "-o"])
        .arg(dir.path().join("no/such/dir/out.png"))
        .output()
        .unwrap();
    last_line_failure(&out, 4, "no/such/dir/out.png");
    let out = furgather()
        .args(["render", "--width", "16", "-o"])
        .arg(dir.path().join("ok.png"))
        .arg("--stats")
        .arg(dir.path().join("missing/stats.json"))
        .output()
        .unwrap();
    last_line_failure(&out, 4, "missing/stats.json");
    // An unknown layer is a usage error.
    let out = furgather()
        .args(["render", "--width", "16", "--layers", "normals"])
        .output()
        .unwrap();
    one_line_failure(&out, "--layers normals");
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
    failure_with_code(&out, 3, "fur.segments");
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
            "skin,combined,true-hair,density-field",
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
    assert_eq!(image::open(&sheet).unwrap().width(), 4 * 32 + 3 * 4);
    let table = std::fs::read_to_string(sheet.with_extension("md")).unwrap();
    assert!(
        table.contains("| combined |")
            && table.contains("| true-hair |")
            && table.contains("| density-field |")
            && table.contains("bias 8×8 px"),
        "{table}"
    );
    // One ratio map per mode against true hair, of the sheet's pane size.
    for mode in ["skin", "combined", "density-field"] {
        let map = dir.path().join(format!("modes-ratio-{mode}.png"));
        assert_eq!(image::open(&map).unwrap().width(), 32, "{}", map.display());
    }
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
        .args([
            "render",
            "--frames",
            "3",
            "--flicker",
            "--orbit",
            "2",
            "--dolly",
            "0.95",
        ])
        .args(["--width", "64", "--passes", "1", "-o"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("flicker over 2 frame pairs"), "{stdout}");
    for k in 0..3 {
        assert!(dir.path().join(format!("anim.{k:04}.png")).exists());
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

type ExrImage =
    exr::image::Image<exr::image::Layer<exr::image::AnyChannels<exr::image::FlatSamples>>>;

/// Every channel of the multi-layer EXR as f32 (id as its integer value).
fn exr_channels(
    path: &std::path::Path,
) -> (std::collections::BTreeMap<String, Vec<f32>>, ExrImage) {
    use exr::prelude::*;
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_file(path)
        .unwrap();
    let channels = image
        .layer_data
        .channel_data
        .list
        .iter()
        .map(|c| {
            (
                c.name.to_string(),
                c.sample_data.values_as_f32().collect::<Vec<f32>>(),
            )
        })
        .collect();
    (channels, image)
}

/// A beauty EXR holds what was asked: ambient occlusion traces its own rays
/// against a hair BVH the coverage render does not need, so without
/// `--layers ao` neither the layer, nor its rays, nor the BVH are made.
#[test]
fn beauty_exr_traces_ambient_occlusion_only_when_asked() {
    let dir = tempfile::tempdir().unwrap();
    let run = |layers: &str, name: &str| {
        let (exr_path, stats) = (
            dir.path().join(format!("{name}.exr")),
            dir.path().join(format!("{name}.json")),
        );
        let mut cmd = furgather();
        cmd.args([
            "render",
            "presets/default.toml",
            "--width",
            "48",
            "--strands",
            "3000",
            "--passes",
            "1",
            "-o",
        ])
        .arg(dir.path().join(format!("{name}.png")))
        .arg("--exr")
        .arg(&exr_path)
        .arg("--stats")
        .arg(&stats);
        if !layers.is_empty() {
            cmd.args(["--layers", layers]);
        }
        let out = cmd.output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
        (exr_channels(&exr_path).0, json)
    };
    let (plain, plain_stats) = run("", "plain");
    assert!(!plain.contains_key("ao.Y"), "{:?}", plain.keys());
    assert!(plain.contains_key("Z") && plain.contains_key("diffuse.R"));
    assert_eq!(plain_stats["rays"]["ao"].as_u64().unwrap(), 0);
    assert!(plain_stats["timings_secs"].get("hair bvh").is_none());
    let (with_ao, ao_stats) = run("ao", "ao");
    assert!(with_ao.contains_key("ao.Y"));
    assert!(ao_stats["rays"]["ao"].as_u64().unwrap() > 0);
    assert!(ao_stats["timings_secs"].get("hair bvh").is_some());
    // The layers both files share are the same bits.
    assert_eq!(plain["R"], with_ao["R"]);
}

#[test]
fn render_writes_one_multilayer_exr_whose_light_paths_sum_to_the_beauty() {
    let dir = tempfile::tempdir().unwrap();
    let (png, exr_path, stats) = (
        dir.path().join("r.png"),
        dir.path().join("r.exr"),
        dir.path().join("s.json"),
    );
    let out = furgather()
        .args([
            "render",
            "presets/default.toml",
            "--width",
            "64",
            "--strands",
            "6000",
            "--passes",
            "3",
            "--layers",
            "ao,coverage,id",
            "-o",
        ])
        .arg(&png)
        .arg("--exr")
        .arg(&exr_path)
        .arg("--stats")
        .arg(&stats)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (ch, image) = exr_channels(&exr_path);
    let names: Vec<&str> = ch.keys().map(|s| s.as_str()).collect();
    for want in [
        "R",
        "G",
        "B",
        "A",
        "Z",
        "tangent.X",
        "tangent.Y",
        "tangent.Z",
        "ao.Y",
        "diffuse.R",
        "diffuse.G",
        "diffuse.B",
        "specular.R",
        "specular.G",
        "specular.B",
        "skin.R",
        "skin.G",
        "skin.B",
        "background.R",
        "background.G",
        "background.B",
        "coverage.Y",
        "id",
    ] {
        assert!(names.contains(&want), "{want} missing from {names:?}");
    }
    let n = ch["R"].len();
    assert_eq!(n, 64 * 48);
    let (mut covered, mut empty) = (0, 0);
    for name in ["R", "G", "B"] {
        let layer = |l: &str| &ch[&format!("{l}.{name}")];
        let (d, s, k) = (layer("diffuse"), layer("specular"), layer("skin"));
        for (i, &beauty) in ch[name].iter().enumerate() {
            let sum = d[i] + s[i] + k[i];
            assert!(
                (sum - beauty).abs() <= 1e-5 * beauty.abs().max(1e-3),
                "{name} at {i}: layers sum to {sum}, beauty {beauty}"
            );
        }
    }
    for (i, &a) in ch["A"].iter().enumerate() {
        assert_eq!(a, ch["coverage.Y"][i]);
        assert!((0.0..=1.0 + 1e-5).contains(&a));
        let z = ch["Z"][i];
        if a == 0.0 {
            empty += 1;
            assert!(z.is_infinite() && z > 0.0, "Z {z} where nothing was hit");
            assert_eq!(ch["id"][i], 0.0);
            assert_eq!(ch["R"][i], 0.0);
        } else {
            covered += 1;
            assert!(z.is_finite() && z > 0.0);
        }
    }
    assert!(
        covered > 200 && empty > 200,
        "{covered} covered, {empty} empty"
    );
    assert!(ch["id"].iter().any(|&v| v > 0.0));
    // The PNG is the beauty over the environment: RGB + background, 8-bit sRGB.
    let png = image::open(&png).unwrap().to_rgb8();
    let encode = |v: f32| {
        let v = v.clamp(0.0, 1.0);
        let s = if v <= 0.003_130_8 {
            12.92 * v
        } else {
            1.055 * v.powf(1.0 / 2.4) - 0.055
        };
        s * 255.0
    };
    for (i, p) in png.pixels().enumerate() {
        for (c, name) in ["R", "G", "B"].iter().enumerate() {
            let want = encode(ch[*name][i] + ch[&format!("background.{name}")][i]);
            assert!(
                (p.0[c] as f32 - want).abs() <= 1.01,
                "pixel {i} {name}: {} vs {want}",
                p.0[c]
            );
        }
    }
    // The header: software, preset hash, passes, samples, estimated error, matrices.
    let attrs = &image.layer_data.attributes;
    assert!(attrs
        .software_name
        .as_ref()
        .unwrap()
        .to_string()
        .starts_with("furgather "));
    let Some(exr::meta::attribute::AttributeValue::Text(ours)) = attrs
        .other
        .get(&exr::meta::attribute::Text::from("furgather"))
    else {
        panic!("no furgather attribute: {:?}", attrs.other.keys())
    };
    let ours = ours.to_string();
    let field = |k: &str| {
        ours.split("; ")
            .find_map(|f| f.strip_prefix(&format!("{k}=")))
            .unwrap_or_else(|| panic!("{k} missing from {ours}"))
            .to_string()
    };
    assert_eq!(field("passes"), "3");
    assert_eq!(field("samplesPerPixel"), "4");
    assert_eq!(field("presetHash").len(), 16);
    let err: f64 = field("estimatedError").parse().unwrap();
    assert!(err > 0.0 && err < 1.0, "{err}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    assert!((json["estimated_error"].as_f64().unwrap() - err).abs() < 1e-6);
    assert_eq!(json["preset_hash"].as_str().unwrap(), field("presetHash"));
    // worldToCamera (row vectors) takes the camera to the origin and the target
    // onto −Z at its distance; worldToNDC takes the target to the image centre.
    let preset = common::preset("default.toml");
    let c = &preset.file.camera;
    let m = attrs.world_to_camera.unwrap();
    let apply = |m: &[f32; 16], p: [f32; 3]| {
        let v = [p[0], p[1], p[2], 1.0];
        let mut out = [0.0f32; 4];
        for (col, o) in out.iter_mut().enumerate() {
            *o = (0..4).map(|row| v[row] * m[4 * row + col]).sum();
        }
        out
    };
    let at_eye = apply(&m, c.position);
    assert!(at_eye[..3].iter().all(|v| v.abs() < 1e-4), "{at_eye:?}");
    let dist = glam::Vec3::from(c.position).distance(glam::Vec3::from(c.target));
    let at_target = apply(&m, c.target);
    assert!(
        at_target[0].abs() < 1e-4
            && at_target[1].abs() < 1e-4
            && (at_target[2] + dist).abs() < 1e-4,
        "{at_target:?}"
    );
    let ndc = apply(&attrs.world_to_normalized_device.unwrap(), c.target);
    assert!(
        (ndc[0] / ndc[3]).abs() < 1e-4 && (ndc[1] / ndc[3]).abs() < 1e-4,
        "{ndc:?}"
    );
}

#[test]
fn transparent_png_has_straight_alpha_from_coverage() {
    let dir = tempfile::tempdir().unwrap();
    let (png, exr_path) = (dir.path().join("t.png"), dir.path().join("t.exr"));
    let out = furgather()
        .args([
            "render",
            "presets/default.toml",
            "--width",
            "48",
            "--strands",
            "4000",
            "--passes",
            "1",
            "--transparent",
            "-o",
        ])
        .arg(&png)
        .arg("--exr")
        .arg(&exr_path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (ch, _) = exr_channels(&exr_path);
    let img = image::open(&png).unwrap();
    assert!(img.color().has_alpha());
    for (i, p) in img.to_rgba8().pixels().enumerate() {
        let a = ch["A"][i];
        assert!(
            (p.0[3] as f32 - a * 255.0).abs() <= 0.51,
            "alpha at {i}: {} vs {a}",
            p.0[3]
        );
    }
}

#[test]
fn a_frame_range_renders_each_frame_on_its_own_with_numbered_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let run = |sub: &str, range: &str| {
        let d = dir.path().join(sub);
        std::fs::create_dir_all(&d).unwrap();
        let o = furgather()
            .args([
                "render",
                "presets/default.toml",
                "--frames",
                "4",
                "--orbit",
                "30",
            ])
            .args([
                "--frame-range",
                range,
                "--width",
                "40",
                "--strands",
                "3000",
                "--passes",
                "2",
                "-o",
            ])
            .arg(d.join("shot.png"))
            .arg("--exr")
            .arg(d.join("shot.exr"))
            .arg("--stats")
            .arg(d.join("shot.json"))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        d
    };
    let all = run("all", "0-3");
    let one = run("one", "2");
    for k in 0..4 {
        for ext in ["png", "exr", "json"] {
            assert!(
                all.join(format!("shot.{k:04}.{ext}")).exists(),
                "frame {k} .{ext}"
            );
        }
    }
    assert!(!one.join("shot.0001.png").exists());
    // Frame 2 alone, in another process, is frame 2 of the whole range, bit for bit.
    for ext in ["png", "exr"] {
        let name = format!("shot.0002.{ext}");
        assert!(
            std::fs::read(all.join(&name)).unwrap() == std::fs::read(one.join(&name)).unwrap(),
            "{name} differs"
        );
    }
    // The camera moves between frames.
    assert!(
        std::fs::read(all.join("shot.0001.png")).unwrap()
            != std::fs::read(all.join("shot.0002.png")).unwrap()
    );
    let o = furgather()
        .args([
            "render",
            "--frames",
            "4",
            "--frame-range",
            "3-9",
            "--width",
            "16",
        ])
        .output()
        .unwrap();
    one_line_failure(&o, "--frame-range 3-9");
}

#[cfg(unix)]
#[test]
fn an_interrupted_render_writes_its_image_and_exits_5() {
    let dir = tempfile::tempdir().unwrap();
    let (png, stats) = (dir.path().join("i.png"), dir.path().join("i.json"));
    let child = furgather()
        .args([
            "render",
            "presets/default.toml",
            "--width",
            "64",
            "--passes",
            "100000",
            "-o",
        ])
        .arg(&png)
        .arg("--stats")
        .arg(&stats)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Let it load the scene and run a few passes, then interrupt it as Ctrl+C does.
    std::thread::sleep(std::time::Duration::from_secs(3));
    let killed = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let out = child.wait_with_output().unwrap();
    last_line_failure(&out, 5, "interrupted");
    assert!(image::open(&png).is_ok());
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    assert_eq!(json["stop"]["stopped_by"], "interrupted");
}

#[test]
fn export_hair_to_an_unwritable_place_is_an_output_error() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["fur.hair", "fur.usda"] {
        let target = dir.path().join("no such folder").join(name);
        let out = furgather()
            .args(["export-hair", "-o"])
            .arg(&target)
            .output()
            .unwrap();
        failure_with_code(&out, 4, "no such folder");
    }
}

/// The documented exit codes, subcommand by subcommand: 2 for a flag it does
/// not take, 3 for a preset that is invalid, 4 where an output cannot be
/// written (for those that write files), each on one line naming what is
/// wrong. (0 and 5 are covered by the tests that render; the viewer's
/// missing display is a usage error, tested above.)
#[test]
fn every_subcommand_exits_with_its_documented_code() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[look]\nspecular = 7\n[fur]\nstrands = 10\n").unwrap();
    let commands = [
        "view",
        "render",
        "compare",
        "fit-rho",
        "report",
        "export-hair",
        "info",
        "bench",
    ];
    for sub in commands {
        let out = furgather().args([sub, "--no-such-flag"]).output().unwrap();
        failure_with_code(&out, 2, "--no-such-flag");
        let out = furgather()
            .arg(sub)
            .arg(&bad)
            .env_remove("DISPLAY")
            .env_remove("WAYLAND_DISPLAY")
            .output()
            .unwrap();
        failure_with_code(&out, 3, "look.specular = 7");
    }
    // Outputs in a folder that does not exist (a file where the folder should
    // be, for report's directory).
    let blocker = dir.path().join("a file");
    std::fs::write(&blocker, "").unwrap();
    let nowhere = dir.path().join("no such folder");
    let tiny = [
        "--width",
        "12",
        "--passes",
        "1",
        "--spp",
        "1",
        "--strands",
        "200",
    ];
    let cases: Vec<(&str, Vec<String>)> = vec![
        (
            "render",
            vec!["-o".into(), nowhere.join("a.png").display().to_string()],
        ),
        (
            "export-hair",
            vec!["-o".into(), nowhere.join("f.usdc").display().to_string()],
        ),
        (
            "compare",
            vec!["-o".into(), nowhere.join("c.png").display().to_string()],
        ),
        (
            "report",
            vec![
                "-o".into(),
                blocker.join("report").display().to_string(),
                "--ladder".into(),
                "1".into(),
            ],
        ),
    ];
    for (sub, args) in cases {
        let mut c = furgather();
        c.arg(sub).args(&args);
        if sub != "export-hair" {
            c.args(tiny);
        }
        let out = c.output().unwrap();
        last_line_failure(
            &out,
            4,
            if sub == "report" {
                "a file"
            } else {
                "no such folder"
            },
        );
    }
}
