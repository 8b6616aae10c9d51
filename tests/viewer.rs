//! The viewer driven headless through egui_kittest: the real app, its panels and
//! its render worker, with wgpu on Mesa's lavapipe where there is no GPU.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test
#![cfg(feature = "gui")]

mod common;

use egui::accesskit::Role;
use egui_kittest::kittest::Queryable;
use egui_kittest::Harness;
use furgather::app::ViewerApp;
use furgather::shading::Occlusion;

fn small_preset() -> furgather::Preset {
    let mut p = common::preset("default.toml");
    common::shrink(&mut p, 120, 2);
    p.file.fur.strands = Some(8000);
    p
}

fn harness(compare: bool) -> Harness<'static, ViewerApp> {
    harness_with(small_preset(), compare)
}

fn harness_with(preset: furgather::Preset, compare: bool) -> Harness<'static, ViewerApp> {
    // The app's own repaint requests go to a context of their own: the harness
    // steps frames itself.
    let mut app = ViewerApp::new(&egui::Context::default(), preset);
    app.compare = compare;
    app.max_passes = 3;
    app.post();
    let mut h = Harness::builder()
        .with_size([1100.0, 700.0])
        .build_ui_state(|ui, app: &mut ViewerApp| app.ui_all(ui), app);
    h.run_steps(2);
    h
}

/// Steps the UI until every pane has `passes` passes (the worker renders meanwhile).
fn settle(h: &mut Harness<'static, ViewerApp>, passes: u32) {
    assert!(
        h.state_mut().wait_for_passes(passes, 120.0),
        "the worker did not reach {passes} passes"
    );
    h.run_steps(2);
}

#[test]
fn beta_slider_sets_the_parameter_and_invalidates_only_specular() {
    let mut h = harness(false);
    settle(&mut h, 2);
    h.get_by_role_and_label(Role::Slider, "β_s specular blur °")
        .set_value_accesskit(25.0);
    h.run_steps(2);
    assert_eq!(h.state().preset.file.look.blur_specular_deg, 25.0);
    assert!(h.state().unsaved());
    settle(&mut h, 1);
    let pane = &h.state().snapshot.panes[0];
    assert!(pane.invalidation.specular, "{:?}", pane.invalidation);
    assert!(!pane.invalidation.diffuse && !pane.invalidation.primary && !pane.invalidation.layout);

    // ρ resets both lobes; primary visibility is still kept.
    h.get_by_role_and_label(Role::Slider, "ρ density exponent")
        .set_value_accesskit(4.0);
    h.run_steps(2);
    settle(&mut h, 1);
    let inv = h.state().snapshot.panes[0].invalidation;
    assert!(inv.diffuse && inv.specular && !inv.primary, "{inv:?}");
}

#[test]
fn panes_toggle_and_share_one_camera() {
    let mut h = harness(true);
    settle(&mut h, 1);
    let modes: Vec<Occlusion> = h.state().snapshot.panes.iter().map(|p| p.mode).collect();
    assert_eq!(
        modes,
        vec![
            Occlusion::Skin,
            Occlusion::Volumetric,
            Occlusion::Combined,
            Occlusion::DensityField
        ]
    );
    h.get_by_role_and_label(Role::CheckBox, "density-field pane")
        .click_accesskit();
    h.run_steps(2);
    settle(&mut h, 1);
    assert_eq!(h.state().snapshot.panes.len(), 3);
    h.get_by_role_and_label(Role::CheckBox, "none pane")
        .click_accesskit();
    h.run_steps(2);
    settle(&mut h, 1);
    assert_eq!(h.state().snapshot.panes.len(), 4);
    // A fifth pane cannot be added.
    h.get_by_role_and_label(Role::CheckBox, "true-hair pane")
        .click_accesskit();
    h.run_steps(2);
    assert_eq!(h.state().modes().len(), 4);
    h.get_by_role_and_label(Role::CheckBox, "skin pane")
        .click_accesskit();
    h.run_steps(2);
    settle(&mut h, 1);
    let panes = &h.state().snapshot.panes;
    assert_eq!(panes.len(), 3);
    assert!(panes
        .iter()
        .all(|p| p.width == panes[0].width && p.height == panes[0].height));
}

#[test]
fn save_as_writes_a_preset_that_loads_back_equal() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("look.toml");
    let mut h = harness(false);
    h.get_by_role_and_label(Role::Slider, "β_s specular blur °")
        .set_value_accesskit(17.0);
    h.run_steps(2);
    assert!(h.state().unsaved());
    h.state_mut().save_as_path = path.display().to_string();
    h.get_by_role_and_label(Role::Button, "save as")
        .click_accesskit();
    h.run_steps(2);
    assert!(!h.state().unsaved(), "{}", h.state().message);
    let loaded = furgather::Preset::load(&path).unwrap();
    assert_eq!(loaded.file, h.state().preset.file);
    assert_eq!(loaded.file.look.blur_specular_deg, 17.0);
}

/// The pane renders as a headless render of the viewer's preset at the pane's pass
/// count (a change landing mid-pass can leave the pane a pass ahead of the count
/// waited for), bit for bit.
fn assert_pane_matches_headless(
    h: &Harness<'static, ViewerApp>,
    pane: &furgather::app::worker::PaneFrame,
    what: &str,
) {
    let mut p = h.state().preset.clone();
    p.file.render.passes = pane.passes;
    let (img, _) = common::render(&p, furgather::Aov::Beauty);
    let rgba: Vec<u8> = img
        .to_srgb8(p.file.render.exposure_stops, true)
        .chunks_exact(3)
        .flat_map(|c| [c[0], c[1], c[2], 255])
        .collect();
    assert!(rgba == *pane.rgba, "{what}");
}

/// Saves the viewer's preset through "save as" into `dir`, renders the saved file
/// with the command-line renderer from yet another working folder, and checks the
/// image bits against the viewer's own frame.
fn save_as_then_render_headless(
    mut h: Harness<'static, ViewerApp>,
    dir: &std::path::Path,
) -> Harness<'static, ViewerApp> {
    h.get_by_role_and_label(Role::Slider, "β_s specular blur °")
        .set_value_accesskit(17.0);
    h.run_steps(2);
    let path = dir.join("look.toml");
    h.state_mut().save_as_path = path.display().to_string();
    h.get_by_role_and_label(Role::Button, "save as")
        .click_accesskit();
    h.run_steps(2);
    assert!(!h.state().unsaved(), "{}", h.state().message);
    settle(&mut h, 2);
    let pane = h.state().snapshot.panes[0].clone();
    assert_eq!(pane.passes, 2);

    let cwd = tempfile::tempdir().unwrap();
    let out = cwd.path().join("out.png");
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_furgather"))
        .current_dir(cwd.path())
        .arg("render")
        .arg(&path)
        .arg("-o")
        .arg(&out)
        .args(["--passes", "2"])
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "render of the saved preset failed: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    let png = image::open(&out).unwrap().to_rgba8();
    assert_eq!(
        [png.width() as usize, png.height() as usize],
        [pane.width, pane.height]
    );
    assert!(
        png.as_raw() == &*pane.rgba,
        "the saved preset renders differently from the viewer's frame"
    );
    h
}

#[test]
fn saved_preset_renders_headless_from_another_folder() {
    // A folder outside the repository, two levels from the temporary root, so that
    // `../assets/city.exr` cannot resolve by accident.
    let root = tempfile::tempdir().unwrap();
    let dir = root.path().join("shots").join("sq010");
    std::fs::create_dir_all(&dir).unwrap();
    let h = save_as_then_render_headless(harness(false), &dir);
    // The save moved the preset's folder and rebased its paths: the same files, so
    // the worker neither fails to find them nor reloads the map (which would reset
    // the diffuse sums; the β_s edit resets only specular).
    assert!(
        h.state().snapshot.error.is_none(),
        "{:?}",
        h.state().snapshot.error
    );
    let inv = h.state().snapshot.panes[0].invalidation;
    assert!(!inv.primary && !inv.diffuse, "{inv:?}");
    let text = std::fs::read_to_string(dir.join("look.toml")).unwrap();
    // The shipped preset's comments survive, and only the edited value changed.
    assert!(
        text.contains("# Paths are relative to this file's folder."),
        "{text}"
    );
    assert!(text.contains("blur_specular_deg = 17.0"), "{text}");
}

#[test]
fn the_embedded_default_saved_anywhere_renders_headless() {
    let mut p = furgather::Preset::embedded_default().unwrap();
    common::shrink(&mut p, 120, 2);
    p.file.fur.strands = Some(8000);
    let root = tempfile::tempdir().unwrap();
    save_as_then_render_headless(harness_with(p, false), root.path());
    assert!(root.path().join("city.exr").exists());
}

#[test]
fn a_pane_matches_the_headless_render_of_the_same_preset() {
    let mut h = harness(false);
    settle(&mut h, 2);
    let pane = h.state().snapshot.panes[0].clone();
    assert_eq!(pane.passes, 2);
    let mut p = h.state().preset.clone();
    p.file.render.passes = 2;
    let (img, _) = common::render(&p, furgather::Aov::Beauty);
    let rgba: Vec<u8> = img
        .to_srgb8(p.file.render.exposure_stops, true)
        .chunks_exact(3)
        .flat_map(|c| [c[0], c[1], c[2], 255])
        .collect();
    assert!(
        rgba == *pane.rgba,
        "the viewer's pane differs from `render`"
    );
    // And it shows fur, not a blank pane.
    let distinct: std::collections::HashSet<&[u8]> = pane.rgba.chunks(4).collect();
    assert!(distinct.len() > 500);
}

#[test]
fn look_panel_snapshot() {
    let mut preset = small_preset();
    preset.file.look.blur_specular_deg = 12.0;
    let mut h = Harness::builder().with_size([320.0, 330.0]).build_ui_state(
        |ui, p: &mut furgather::Preset| furgather::app::panels::look_ui(ui, p),
        preset,
    );
    h.run();
    h.snapshot("look_panel");
}

#[test]
fn opening_a_preset_leaves_it_unchanged() {
    let h = harness(true);
    let app = h.state();
    assert!(
        !app.unsaved(),
        "{:#?}\nvs\n{:#?}",
        app.preset.file,
        app.saved
    );
}

#[test]
fn a_colour_change_after_convergence_shows_at_once_without_new_rays() {
    let mut h = harness(false);
    settle(&mut h, 3);
    let before = h.state().snapshot.panes[0].clone();
    h.get_by_role_and_label(Role::Slider, "k_s specular")
        .set_value_accesskit(0.5);
    h.run_steps(2);
    assert!(
        h.state_mut().wait_for_passes(3, 60.0),
        "the converged pane never showed the new colour"
    );
    let after = &h.state().snapshot.panes[0];
    assert!(after.invalidation.image && !after.invalidation.specular);
    assert_eq!(
        after.gather_rays, before.gather_rays,
        "a colour regathers nothing"
    );
    assert!(after.rgba != before.rgba);
}

#[test]
fn a_density_change_regrows_the_fur_and_matches_the_headless_render() {
    let mut h = harness(false);
    settle(&mut h, 2);
    let before = h.state().snapshot.panes[0].rgba.clone();
    h.get_by_role_and_label(Role::Slider, "strands")
        .set_value_accesskit(12000.0);
    h.run_steps(2);
    assert_eq!(h.state().preset.file.fur.strands, Some(12000));
    assert!(h.state().unsaved());
    settle(&mut h, 2);
    let pane = h.state().snapshot.panes[0].clone();
    let inv = pane.invalidation;
    assert!(inv.primary && inv.diffuse && inv.specular, "{inv:?}");
    assert!(
        pane.rgba != before,
        "the image did not change with the groom"
    );
    assert_pane_matches_headless(
        &h,
        &pane,
        "the regrown pane differs from a headless render of the edited preset",
    );
}

/// "ρ follows the groom": off, a groom edit leaves ρ alone; on, twice the strands
/// scale ρ by 2^0.57 and 1.5 times the length by 1.5^0.21 (the fit's law, written
/// out here rather than read from the code), and one undo takes back an edit
/// together with the ρ it brought.
#[test]
fn rho_follows_the_groom_when_asked_and_undoes_with_it() {
    let mut h = harness(false);
    let rho = |h: &Harness<'static, ViewerApp>| h.state().preset.file.look.density_rho;
    let start = rho(&h);
    h.get_by_role_and_label(Role::Slider, "strands")
        .set_value_accesskit(16000.0);
    h.run_steps(2);
    assert_eq!(h.state().preset.file.fur.strands, Some(16000));
    assert_eq!(rho(&h), start, "off: a groom edit leaves ρ");

    h.get_by_role_and_label(Role::CheckBox, "ρ follows the groom")
        .click_accesskit();
    h.run_steps(2);
    assert!(h.state().rho_follows_groom);
    h.get_by_role_and_label(Role::Slider, "strands")
        .set_value_accesskit(32000.0);
    h.run_steps(2);
    let doubled = start * 2f32.powf(0.57);
    assert!(
        (rho(&h) - doubled).abs() < 1e-4 * doubled,
        "twice the strands: ρ {} against {doubled}",
        rho(&h)
    );

    let length = h.state().preset.file.fur.length;
    h.get_by_role_and_label(Role::Slider, "length")
        .set_value_accesskit(1.5 * length as f64);
    h.run_steps(2);
    let ratio = h.state().preset.file.fur.length / length;
    assert!((ratio - 1.5).abs() < 1e-3, "length ratio {ratio}");
    let longer = doubled * ratio.powf(0.21);
    assert!(
        (rho(&h) - longer).abs() < 1e-4 * longer,
        "1.5 times the length: ρ {} against {longer}",
        rho(&h)
    );

    h.get_by_role_and_label(Role::Button, "undo")
        .click_accesskit();
    h.run_steps(2);
    assert_eq!(h.state().preset.file.fur.length, length);
    assert!((rho(&h) - doubled).abs() < 1e-4 * doubled);
}

#[test]
fn the_groom_panel_lists_every_groom_control() {
    let h = harness(false);
    for label in [
        "strands",
        "length",
        "length variation",
        "root radius",
        "tip radius",
        "segments",
        "bend",
        "curl radius",
        "curl turns",
        "jitter °",
        "colour variation",
    ] {
        h.get_by_role_and_label(Role::Slider, label);
    }
    h.get_by_label("bend direction");
    h.get_by_label("seed");
    h.get_by_role_and_label(Role::CheckBox, "ρ follows the groom");
}

#[test]
fn undo_and_redo_step_over_slider_changes_by_button_and_shortcut() {
    let mut h = harness(false);
    let start = h.state().preset.file.look.blur_specular_deg;
    h.get_by_role_and_label(Role::Slider, "β_s specular blur °")
        .set_value_accesskit(25.0);
    h.run_steps(2);
    h.get_by_role_and_label(Role::Slider, "ρ density exponent")
        .set_value_accesskit(5.0);
    h.run_steps(2);
    h.get_by_role_and_label(Role::Button, "undo")
        .click_accesskit();
    h.run_steps(2);
    assert_eq!(h.state().preset.file.look.density_rho, 2.0);
    assert_eq!(h.state().preset.file.look.blur_specular_deg, 25.0);
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.run_steps(2);
    assert_eq!(h.state().preset.file.look.blur_specular_deg, start);
    assert!(!h.state().unsaved());
    h.key_press_modifiers(
        egui::Modifiers::COMMAND | egui::Modifiers::SHIFT,
        egui::Key::Z,
    );
    h.run_steps(2);
    assert_eq!(h.state().preset.file.look.blur_specular_deg, 25.0);
    h.get_by_role_and_label(Role::Button, "redo")
        .click_accesskit();
    h.run_steps(2);
    assert_eq!(h.state().preset.file.look.density_rho, 5.0);
    // The worker follows the undone state like any other edit.
    settle(&mut h, 1);
    assert_eq!(h.state().params().look.density_rho, 5.0);
}

#[test]
fn save_as_asks_before_replacing_a_file_and_ctrl_s_saves() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("taken.toml");
    std::fs::write(&path, "someone's notes").unwrap();
    let mut h = harness(false);
    h.get_by_role_and_label(Role::Slider, "k_s specular")
        .set_value_accesskit(0.3);
    h.run_steps(2);
    h.state_mut().save_as_path = path.display().to_string();
    h.get_by_role_and_label(Role::Button, "save as")
        .click_accesskit();
    h.run_steps(2);
    h.get_by_label_contains("Replace it?");
    h.get_by_role_and_label(Role::Button, "cancel")
        .click_accesskit();
    h.run_steps(2);
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "someone's notes");
    assert!(h.state().unsaved());
    // Ctrl+Shift+S is save as, and asks the same.
    h.key_press_modifiers(
        egui::Modifiers::COMMAND | egui::Modifiers::SHIFT,
        egui::Key::S,
    );
    h.run_steps(2);
    h.get_by_role_and_label(Role::Button, "replace")
        .click_accesskit();
    h.run_steps(2);
    assert!(!h.state().unsaved(), "{}", h.state().message);
    assert_eq!(
        furgather::Preset::load(&path).unwrap().file.look.specular,
        0.3
    );
    // Ctrl+S writes to the file now open, without asking.
    h.get_by_role_and_label(Role::Slider, "k_s specular")
        .set_value_accesskit(0.4);
    h.run_steps(2);
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::S);
    h.run_steps(2);
    assert!(!h.state().unsaved(), "{}", h.state().message);
    assert_eq!(
        furgather::Preset::load(&path).unwrap().file.look.specular,
        0.4
    );
}

#[test]
fn an_environment_rotation_keeps_visibility_and_matches_the_headless_render() {
    let mut h = harness(false);
    settle(&mut h, 2);
    h.get_by_role_and_label(Role::Slider, "environment rotation °")
        .set_value_accesskit(75.0);
    h.run_steps(2);
    settle(&mut h, 2);
    let pane = h.state().snapshot.panes[0].clone();
    let inv = pane.invalidation;
    assert!(inv.diffuse && inv.specular && !inv.primary, "{inv:?}");
    assert_eq!(h.state().preset.file.environment.rotation_deg, 75.0);
    assert_pane_matches_headless(
        &h,
        &pane,
        "the rotated pane differs from a headless render of the edited preset",
    );
}

#[test]
fn field_of_view_reset_camera_exposure_and_save_image() {
    let dir = tempfile::tempdir().unwrap();
    let mut h = harness(false);
    settle(&mut h, 1);
    let opened = h.state().preset.file.camera.clone();
    h.get_by_role_and_label(Role::Slider, "field of view °")
        .set_value_accesskit(50.0);
    h.run_steps(2);
    panels_orbit(&mut h);
    assert_eq!(h.state().preset.file.camera.fov_deg, 50.0);
    assert_ne!(h.state().preset.file.camera.position, opened.position);
    h.get_by_role_and_label(Role::Button, "reset camera")
        .click_accesskit();
    h.run_steps(2);
    assert_eq!(h.state().preset.file.camera, opened);
    h.get_by_role_and_label(Role::Slider, "exposure stops")
        .set_value_accesskit(1.5);
    h.run_steps(2);
    assert_eq!(h.state().preset.file.render.exposure_stops, 1.5);
    settle(&mut h, 1);
    let out = dir.path().join("shot.png");
    h.state_mut().image_path = out.display().to_string();
    h.get_by_role_and_label(Role::Button, "save image")
        .click_accesskit();
    h.run_steps(2);
    let png = image::open(&out).unwrap().to_rgba8();
    let pane = &h.state().snapshot.panes[0];
    assert_eq!(
        [png.width() as usize, png.height() as usize],
        [pane.width, pane.height]
    );
    // An .exr is the pane's linear image: the PNG's pixels are its sRGB encoding
    // at the exposure (1.5 stops here).
    let exr_path = dir.path().join("shot.exr");
    h.state_mut().image_path = exr_path.display().to_string();
    h.get_by_role_and_label(Role::Button, "save image")
        .click_accesskit();
    h.run_steps(2);
    let exr = image::open(&exr_path).unwrap().to_rgb32f();
    assert_eq!([exr.width(), exr.height()], [png.width(), png.height()]);
    let pane = &h.state().snapshot.panes[0];
    assert_eq!(*pane.linear, {
        let mut img = furgather::Image::new(exr.width(), exr.height());
        for (p, q) in img.pixels.iter_mut().zip(exr.pixels()) {
            *p = glam::Vec3::new(q.0[0], q.0[1], q.0[2]);
        }
        img
    });
    assert_eq!(pane.linear.to_srgba8(1.5, true), *pane.rgba);
    // A path that cannot be written says so and loses nothing.
    h.state_mut().image_path = dir.path().join("no/such/dir/x.png").display().to_string();
    h.get_by_role_and_label(Role::Button, "save image")
        .click_accesskit();
    h.run_steps(2);
    assert!(
        h.state().message.starts_with("not saved"),
        "{}",
        h.state().message
    );
    assert!(out.exists());
}

/// Orbits the camera as a drag would.
fn panels_orbit(h: &mut Harness<'static, ViewerApp>) {
    furgather::app::panels::orbit(&mut h.state_mut().preset, 20.0, 0.0, 1.0);
    h.run_steps(2);
}

#[test]
fn another_environment_map_is_read_and_matches_the_headless_render() {
    let mut h = harness(false);
    settle(&mut h, 1);
    // The map list shows the maps beside the current one.
    h.get_by_role_and_label(Role::ComboBox, "environment map")
        .click_accesskit();
    h.run_steps(2);
    h.get_by_label("forest.exr").click_accesskit();
    h.run_steps(2);
    assert_eq!(
        h.state().preset.file.environment.map.as_deref(),
        Some("../assets/forest.exr")
    );
    settle(&mut h, 2);
    let pane = h.state().snapshot.panes[0].clone();
    assert_pane_matches_headless(&h, &pane, "the pane under forest.exr differs from `render`");
}

#[test]
fn a_target_error_stops_refining_and_every_pane_plots_its_error() {
    let mut h = harness(true);
    h.state_mut().max_passes = 64;
    h.run_steps(1);
    h.get_by_role_and_label(Role::CheckBox, "stop at est. error")
        .click_accesskit();
    h.run_steps(2);
    h.get_by_role_and_label(Role::Slider, "target error")
        .set_value_accesskit(15.0);
    h.run_steps(2);
    assert_eq!(h.state().target_error_pct, Some(15.0));
    let t = std::time::Instant::now();
    loop {
        h.run_steps(1);
        if h.state().snapshot.idle || t.elapsed().as_secs() > 120 {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let panes = &h.state().snapshot.panes;
    assert!(h.state().snapshot.idle, "the panes did not stop");
    for p in panes {
        let e = p.estimated_error.unwrap();
        assert!(
            p.passes >= 4 && p.passes < 64,
            "{}: {} passes",
            p.mode.name(),
            p.passes
        );
        assert!(e <= 0.15, "{}: stopped at {e}", p.mode.name());
        assert!(
            !p.error_history.is_empty(),
            "{}: nothing to plot",
            p.mode.name()
        );
    }
}

/// A file dropped on the window, as the windowing layer hands it over.
#[derive(Debug)]
struct Dropped(std::path::PathBuf);

impl egui::DroppedFile for Dropped {
    fn path(&self) -> &std::path::Path {
        &self.0
    }
    fn bytes(&self) -> Result<Vec<u8>, String> {
        std::fs::read(&self.0).map_err(|e| e.to_string())
    }
}

fn drop_file(h: &mut Harness<'static, ViewerApp>, path: std::path::PathBuf) {
    h.input_mut()
        .dropped_files
        .push(std::sync::Arc::new(Dropped(path)));
    h.run_steps(2);
}

#[test]
fn dropped_files_open_a_preset_or_replace_skin_fur_and_map_and_bad_ones_change_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let mut h = harness(false);
    settle(&mut h, 1);
    let assets = common::root().join("assets");

    // An environment map: the look takes it, relative to the preset's folder.
    drop_file(&mut h, assets.join("park.exr"));
    assert_eq!(
        h.state().preset.file.environment.map.as_deref(),
        Some("../assets/park.exr"),
        "{}",
        h.state().message
    );
    settle(&mut h, 1);
    assert_eq!(
        h.state().params().environment.map.as_deref(),
        Some("../assets/park.exr")
    );

    // A corrupt map and a file of no known kind leave the look as it was.
    let bad = dir.path().join("broken.exr");
    std::fs::write(&bad, b"not an exr").unwrap();
    let before = h.state().preset.file.clone();
    drop_file(&mut h, bad);
    assert!(
        h.state().message.starts_with("not opened"),
        "{}",
        h.state().message
    );
    assert!(
        h.state().message.contains("broken.exr"),
        "{}",
        h.state().message
    );
    drop_file(&mut h, dir.path().join("notes.txt"));
    assert!(
        h.state().message.contains("notes.txt"),
        "{}",
        h.state().message
    );
    assert_eq!(h.state().preset.file, before);

    // A skin mesh: the scene is rebuilt on it.
    drop_file(&mut h, assets.join("bunny.glb"));
    assert_eq!(
        h.state().preset.file.skin.shape,
        furgather::preset::SkinShape::Mesh,
        "{}",
        h.state().message
    );
    assert!(h.state_mut().wait_for_passes(1, 120.0));
    h.run_steps(1);
    assert!(
        h.state().snapshot.error.is_none(),
        "{:?}",
        h.state().snapshot.error
    );

    // Fur from a .hair file.
    let hair = dir.path().join("fur.hair");
    let p = h.state().preset.clone();
    let skin = p.skin().unwrap();
    furgather::scene::hair_file::write(&hair, &p.fur(skin.as_ref()).unwrap()).unwrap();
    drop_file(&mut h, hair.clone());
    let stored = h.state().preset.file.fur.hair_file.clone().unwrap();
    assert!(
        std::path::Path::new(&stored).is_absolute() || stored.starts_with(".."),
        "{stored}"
    );
    settle(&mut h, 1);

    // A USD groom replaces the .hair fur; a USD file without curves is a skin.
    let groom = dir.path().join("groom.usdc");
    let p = h.state().preset.clone();
    let skin = p.skin().unwrap();
    furgather::scene::usd::write_fur(&groom, &p.fur(skin.as_ref()).unwrap(), 1.0).unwrap();
    drop_file(&mut h, groom);
    let f = &h.state().preset.file.fur;
    assert!(
        f.usd.is_some() && f.hair_file.is_none(),
        "{}",
        h.state().message
    );
    settle(&mut h, 1);
    assert!(
        h.state().snapshot.error.is_none(),
        "{:?}",
        h.state().snapshot.error
    );
    let skin_usd = dir.path().join("skin.usda");
    std::fs::write(
        &skin_usd,
        "#usda 1.0\ndef Mesh \"Skin\"\n{\n    int[] faceVertexCounts = [4]\n    int[] faceVertexIndices = [0, 3, 2, 1]\n    point3f[] points = [(-1,0,-1), (1,0,-1), (1,0,1), (-1,0,1)]\n}\n",
    )
    .unwrap();
    drop_file(&mut h, skin_usd);
    let s = &h.state().preset.file.skin;
    assert!(
        s.shape == furgather::preset::SkinShape::Mesh
            && s.mesh.as_deref().is_some_and(|m| m.ends_with("skin.usda")),
        "{}",
        h.state().message
    );

    // A preset opens.
    drop_file(&mut h, common::root().join("presets").join("bunny.toml"));
    assert_eq!(h.state().preset.file.name, "bunny", "{}", h.state().message);
}

fn request_close(h: &mut Harness<'static, ViewerApp>) {
    h.input_mut()
        .viewports
        .entry(egui::ViewportId::ROOT)
        .or_default()
        .events
        .push(egui::ViewportEvent::Close);
    h.run_steps(2);
}

#[test]
fn closing_with_unsaved_changes_asks_first() {
    let dir = tempfile::tempdir().unwrap();
    let mut h = harness(false);
    // Nothing unsaved: the close goes through without a question.
    request_close(&mut h);
    assert!(!h.state().confirm_close);
    h.get_by_role_and_label(Role::Slider, "k_s specular")
        .set_value_accesskit(0.3);
    h.run_steps(2);
    request_close(&mut h);
    assert!(h.state().confirm_close);
    h.get_by_role_and_label(Role::Button, "keep editing")
        .click_accesskit();
    h.run_steps(2);
    assert!(!h.state().confirm_close && !h.state().allow_close);
    // Save and close writes the preset where it is open.
    let path = dir.path().join("look.toml");
    h.state_mut().save_as_path = path.display().to_string();
    h.get_by_role_and_label(Role::Button, "save as")
        .click_accesskit();
    h.run_steps(2);
    h.get_by_role_and_label(Role::Slider, "k_s specular")
        .set_value_accesskit(0.4);
    h.run_steps(2);
    request_close(&mut h);
    h.get_by_role_and_label(Role::Button, "save and close")
        .click_accesskit();
    h.run_steps(2);
    assert!(h.state().allow_close);
    assert_eq!(
        furgather::Preset::load(&path).unwrap().file.look.specular,
        0.4
    );
}

#[test]
fn the_file_dialog_opens_and_saves_presets_and_remembers_them() {
    let dir = tempfile::tempdir().unwrap();
    let mut h = harness(false);
    // Ctrl+O opens the dialog on the preset's folder, which lists the presets.
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::O);
    h.run_steps(2);
    assert!(h.state().dialog.is_some());
    h.get_by_label("bunny.toml").click_accesskit();
    h.run_steps(2);
    h.get_by_role_and_label(Role::Button, "open file")
        .click_accesskit();
    h.run_steps(2);
    assert!(h.state().dialog.is_none());
    assert_eq!(h.state().preset.file.name, "bunny", "{}", h.state().message);
    assert!(h.state().recent[0].ends_with("presets/bunny.toml"));

    // Save as through the dialog, into another folder, under a typed name.
    h.get_by_role_and_label(Role::Button, "save as…")
        .click_accesskit();
    h.run_steps(2);
    h.state_mut()
        .dialog
        .as_mut()
        .unwrap()
        .enter(dir.path().to_path_buf());
    h.run_steps(1);
    h.get_by_role_and_label(Role::TextInput, "file name")
        .focus();
    h.run_steps(1);
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::A);
    h.run_steps(1);
    h.get_by_role_and_label(Role::TextInput, "file name")
        .type_text("mine");
    h.run_steps(2);
    h.get_by_role_and_label(Role::Button, "save file")
        .click_accesskit();
    h.run_steps(2);
    let saved = dir.path().join("mine.toml");
    assert!(saved.exists(), "{}", h.state().message);
    assert_eq!(furgather::Preset::load(&saved).unwrap().file.name, "bunny");
    assert_eq!(
        h.state().recent[0],
        std::fs::canonicalize(dir.path()).unwrap().join("mine.toml")
    );
    // Cancel closes without doing anything.
    h.get_by_role_and_label(Role::Button, "open…")
        .click_accesskit();
    h.run_steps(2);
    h.get_by_role_and_label(Role::Button, "cancel")
        .click_accesskit();
    h.run_steps(2);
    assert!(h.state().dialog.is_none());
}
