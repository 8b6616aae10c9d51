//! One function per panel. Each edits the preset (or the viewer's own state) and
//! nothing else; `ViewerApp::ui_all` posts whatever changed to the worker.

use super::{ViewerApp, PANE_MODES};
use crate::preset::{EnvironmentKind, Named, Preset};

/// Open, save, save as, and the unsaved-changes marker.
pub fn preset_ui(ui: &mut egui::Ui, app: &mut ViewerApp) {
    let name = app
        .path
        .as_ref()
        .map(|p| p.display().to_string())
        .unwrap_or_else(|| "embedded default".into());
    ui.horizontal(|ui| {
        ui.strong("preset");
        ui.label(&name);
        if app.unsaved() {
            ui.colored_label(egui::Color32::from_rgb(230, 160, 60), "* unsaved")
                .on_hover_text("the look differs from the preset on disk");
        }
    });
    let mut open = None;
    egui::ComboBox::from_label("open")
        .selected_text("presets/…")
        .show_ui(ui, |ui| {
            for path in app.recent.iter() {
                let name = path
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default();
                if ui
                    .selectable_label(false, format!("recent: {name}"))
                    .on_hover_text(path.display().to_string())
                    .clicked()
                {
                    open = Some(path.clone());
                }
            }
            if !app.recent.is_empty() {
                ui.separator();
            }
            for path in preset_files() {
                if ui
                    .selectable_label(false, path.display().to_string())
                    .clicked()
                {
                    open = Some(path);
                }
            }
        });
    if let Some(path) = open {
        app.open(path);
    }
    ui.horizontal_wrapped(|ui| {
        let can_save = app.path.is_some();
        if ui
            .add_enabled(can_save, egui::Button::new("save"))
            .clicked()
        {
            if let Some(p) = app.path.clone() {
                app.save_to(p);
            }
        }
        if ui.button("save as").clicked() {
            let p = std::path::PathBuf::from(app.save_as_path.trim());
            app.request_save_as(p);
        }
        if ui.button("open…").on_hover_text("Ctrl+O").clicked() {
            app.show_dialog(super::file_dialog::Purpose::Open);
        }
        if ui.button("save as…").clicked() {
            app.show_dialog(super::file_dialog::Purpose::SaveAs);
        }
        if ui
            .add_enabled(!app.history.undo.is_empty(), egui::Button::new("undo"))
            .on_hover_text("Ctrl+Z")
            .clicked()
        {
            app.undo();
        }
        if ui
            .add_enabled(!app.history.redo.is_empty(), egui::Button::new("redo"))
            .on_hover_text("Ctrl+Shift+Z")
            .clicked()
        {
            app.redo();
        }
    });
    ui.add(
        egui::TextEdit::singleline(&mut app.save_as_path)
            .hint_text("path for save as")
            .id_salt("save as path"),
    )
    .labelled_by(ui.label("save as path").id);
    if !app.message.is_empty() {
        ui.small(&app.message);
    }
}

fn preset_files() -> Vec<std::path::PathBuf> {
    let mut v: Vec<_> = std::fs::read_dir("presets")
        .map(|d| {
            d.filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|e| e == "toml"))
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// Blur angles, density exponent, colours, occlusion mode, sampler.
pub fn look_ui(ui: &mut egui::Ui, preset: &mut Preset) {
    ui.strong("look");
    let l = &mut preset.file.look;
    ui.add(egui::Slider::new(&mut l.blur_specular_deg, 0.0..=90.0).text("β_s specular blur °"));
    ui.add(egui::Slider::new(&mut l.blur_diffuse_deg, 0.0..=90.0).text("β_d diffuse blur °"));
    ui.add(
        egui::Slider::new(&mut l.density_rho, 0.0..=RHO_MAX)
            .logarithmic(true)
            .text("ρ density exponent"),
    );
    ui.add(
        egui::Slider::new(&mut l.field_rho, 0.0..=RHO_MAX)
            .logarithmic(true)
            .text("ρ_f density-field scale"),
    );
    colour_ui(ui, &mut l.hair_color, "k_d hair colour");
    ui.add(egui::Slider::new(&mut l.specular, 0.0..=1.0).text("k_s specular"));
    colour_ui(ui, &mut l.skin_color, "skin colour");
    named_ui(ui, "occlusion", &mut l.occlusion);
    named_ui(ui, "sampler", &mut preset.file.render.sampler);
}

/// A menu of every value of an enumerated preset field, by its preset name.
fn named_ui<T: Named>(ui: &mut egui::Ui, label: &str, value: &mut T) {
    egui::ComboBox::from_label(label)
        .selected_text(value.name())
        .show_ui(ui, |ui| {
            for &v in T::ALL {
                ui.selectable_value(value, v, v.name());
            }
        });
}

/// A colour button that writes back only when the user changes the colour: the
/// button's own colour-space round trip would otherwise nudge the preset's values
/// and mark it unsaved.
fn colour_ui(ui: &mut egui::Ui, rgb: &mut [f32; 3], label: &str) {
    ui.horizontal(|ui| {
        let mut edit = *rgb;
        if ui.color_edit_button_rgb(&mut edit).changed() {
            *rgb = edit;
        }
        ui.label(label);
    });
}

/// Asks before a save-as replaces a file (a window over the viewer).
pub fn confirm_overwrite_ui(ctx: &egui::Context, app: &mut ViewerApp) {
    let Some(path) = app.confirm_overwrite.clone() else {
        return;
    };
    egui::Window::new("replace file?")
        .collapsible(false)
        .resizable(false)
        .anchor(egui::Align2::CENTER_CENTER, [0.0, 0.0])
        .show(ctx, |ui| {
            ui.label(format!("{} exists. Replace it?", path.display()));
            ui.horizontal(|ui| {
                if ui.button("replace").clicked() {
                    app.confirm_overwrite = None;
                    app.save_to(path.clone());
                }
                if ui.button("cancel").clicked() {
                    app.confirm_overwrite = None;
                    app.message = format!("not saved: {} kept", path.display());
                }
            });
        });
}

/// Asks what to do with unsaved changes when the window is closed.
pub fn confirm_close_ui(ctx: &egui::Context, app: &mut ViewerApp) {
    if !app.confirm_close {
        return;
    }
    egui::Window::new("unsaved changes")
        .collapsible(false)
        .resizable(false)
        .anchor(egui::Align2::CENTER_CENTER, [0.0, 0.0])
        .show(ctx, |ui| {
            ui.label("The look has changes that are not saved.");
            ui.horizontal(|ui| {
                let save = app.path.clone();
                if ui
                    .add_enabled(save.is_some(), egui::Button::new("save and close"))
                    .clicked()
                {
                    if let Some(p) = save {
                        app.save_to(p);
                    }
                    if !app.unsaved() {
                        app.close_now(ctx);
                    }
                }
                if ui.button("discard and close").clicked() {
                    app.close_now(ctx);
                }
                if ui.button("keep editing").clicked() {
                    app.confirm_close = false;
                }
            });
        });
}

/// Exposure, the environment (map, rotation, intensity), field of view, camera
/// reset, and saving the shown image.
pub fn view_ui(ui: &mut egui::Ui, app: &mut ViewerApp) {
    ui.strong("view and light");
    let f = &mut app.preset.file;
    ui.add(egui::Slider::new(&mut f.render.exposure_stops, -8.0..=8.0).text("exposure stops"));
    let e = &mut f.environment;
    if e.kind == EnvironmentKind::Map {
        let maps = sibling_maps(&app.preset);
        let e = &mut app.preset.file.environment;
        let current = e.map.clone().unwrap_or_default();
        egui::ComboBox::from_label("environment map")
            .selected_text(
                std::path::Path::new(&current)
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default(),
            )
            .show_ui(ui, |ui| {
                for rel in maps {
                    let name = std::path::Path::new(&rel)
                        .file_name()
                        .map(|n| n.to_string_lossy().into_owned())
                        .unwrap_or_default();
                    ui.selectable_value(&mut e.map, Some(rel.clone()), name);
                }
            });
    }
    let f = &mut app.preset.file;
    let e = &mut f.environment;
    ui.add(egui::Slider::new(&mut e.rotation_deg, -180.0..=180.0).text("environment rotation °"));
    ui.add(
        egui::Slider::new(&mut e.intensity, 0.01..=16.0)
            .logarithmic(true)
            .text("environment intensity"),
    );
    ui.add(egui::Slider::new(&mut f.camera.fov_deg, 5.0..=120.0).text("field of view °"));
    if ui.button("reset camera").clicked() {
        let c = &mut app.preset.file.camera;
        let opened = &app.camera_opened;
        c.position = opened.position;
        c.target = opened.target;
        c.up = opened.up;
        c.fov_deg = opened.fov_deg;
    }
    ui.horizontal(|ui| {
        if ui.button("save image").clicked() {
            let p = std::path::PathBuf::from(app.image_path.trim());
            app.save_image(p);
        }
        let label = ui.label("image path");
        ui.add(egui::TextEdit::singleline(&mut app.image_path).id_salt("image path"))
            .labelled_by(label.id);
    });
}

/// The environment maps beside the preset's current one (same folder), as paths
/// the preset can hold.
fn sibling_maps(preset: &Preset) -> Vec<String> {
    let Some(rel) = preset.file.environment.map.as_deref() else {
        return Vec::new();
    };
    let Some(base) = preset.base_dir.as_ref() else {
        return vec![rel.to_string()];
    };
    let rel_dir = std::path::Path::new(rel)
        .parent()
        .map(|p| p.to_path_buf())
        .unwrap_or_default();
    let mut v: Vec<String> = std::fs::read_dir(base.join(&rel_dir))
        .map(|d| {
            d.filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    p.extension().is_some_and(|e| {
                        e.eq_ignore_ascii_case("exr") || e.eq_ignore_ascii_case("hdr")
                    })
                })
                .filter_map(|p| {
                    let name = p.file_name()?.to_string_lossy().into_owned();
                    Some(rel_dir.join(name).to_string_lossy().replace('\\', "/"))
                })
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    if !v.iter().any(|m| m == rel) {
        v.insert(0, rel.to_string());
    }
    v
}

/// The largest ρ the look panel's slider offers (and "ρ follows the groom" sets).
pub const RHO_MAX: f32 = 32.0;

/// The groom: how many strands and how they grow. A change regrows the fur.
/// With "ρ follows the groom" on, a change to the strand count
/// or density, length or radii scales ρ as `fit-rho`'s fits do
/// (`FurSection::fitted_rho_scale`), so a ρ fitted to one groom stays near the
/// fit as the groom changes; the same edit (and undo step) carries both.
pub fn groom_ui(ui: &mut egui::Ui, preset: &mut Preset, rho_follows: &mut bool) {
    ui.strong("groom");
    if let Some(file) = preset.file.fur.strand_file() {
        ui.label(format!("strands read from {file}: not grown here"));
        return;
    }
    let scale_before = preset.file.fur.fitted_rho_scale();
    fur_controls_ui(ui, &mut preset.file.fur);
    ui.checkbox(rho_follows, "ρ follows the groom")
        .on_hover_text("scale ρ with the strands, their width and length as fit-rho's fits do");
    if *rho_follows {
        if let (Some(before), Some(after)) = (scale_before, preset.file.fur.fitted_rho_scale()) {
            let look = &mut preset.file.look;
            if after != before {
                let rho = look.density_rho as f64 * after / before;
                look.density_rho = (rho as f32).clamp(0.0, RHO_MAX);
            }
        }
    }
}

/// Every control of a grown groom.
fn fur_controls_ui(ui: &mut egui::Ui, f: &mut crate::preset::FurSection) {
    match (&mut f.strands, &mut f.density) {
        (_, Some(d)) => {
            ui.add(
                egui::Slider::new(d, 10.0..=200_000.0)
                    .logarithmic(true)
                    .text("density strands / unit²"),
            );
        }
        (n, None) => {
            let mut count = n.unwrap_or(0);
            if ui
                .add(
                    egui::Slider::new(&mut count, 0..=1_000_000)
                        .logarithmic(true)
                        .text("strands"),
                )
                .changed()
            {
                *n = Some(count);
            }
        }
    }
    ui.add(
        egui::Slider::new(&mut f.length, 0.005..=2.0)
            .logarithmic(true)
            .text("length"),
    );
    ui.add(egui::Slider::new(&mut f.length_variation, 0.0..=1.0).text("length variation"));
    ui.add(
        egui::Slider::new(&mut f.root_radius, 0.0001..=0.05)
            .logarithmic(true)
            .text("root radius"),
    );
    ui.add(
        egui::Slider::new(&mut f.tip_radius, 0.0..=0.05)
            .logarithmic(true)
            .text("tip radius"),
    );
    ui.add(egui::Slider::new(&mut f.segments, 1..=32).text("segments"));
    ui.add(egui::Slider::new(&mut f.bend, 0.0..=1.0).text("bend"));
    ui.horizontal(|ui| {
        let d = &mut f.bend_direction;
        for (v, axis) in d.iter_mut().zip(["x", "y", "z"]) {
            ui.add(
                egui::DragValue::new(v)
                    .speed(0.02)
                    .range(-1.0..=1.0)
                    .prefix(format!("{axis} ")),
            );
        }
        ui.label("bend direction");
    });
    ui.add(egui::Slider::new(&mut f.curl_radius, 0.0..=0.1).text("curl radius"));
    ui.add(egui::Slider::new(&mut f.curl_turns, 0.0..=20.0).text("curl turns"));
    ui.add(egui::Slider::new(&mut f.jitter_deg, 0.0..=90.0).text("jitter °"));
    ui.add(egui::Slider::new(&mut f.color_variation, 0.0..=1.0).text("colour variation"));
    ui.horizontal(|ui| {
        let label = ui.label("seed");
        ui.add(egui::DragValue::new(&mut f.seed).speed(1.0))
            .labelled_by(label.id);
    });
}

/// Cache densities, lattices, on/off.
pub fn cache_ui(ui: &mut egui::Ui, preset: &mut Preset) {
    ui.strong("reflection cache");
    let c = &mut preset.file.cache;
    ui.checkbox(&mut c.enabled, "cache on");
    ui.add_enabled_ui(c.enabled, |ui| {
        ui.add(
            egui::Slider::new(&mut c.diffuse_density, 0.0..=8.0)
                .logarithmic(true)
                .text("diffuse cache density /px"),
        );
        ui.add(
            egui::Slider::new(&mut c.specular_density, 0.0..=8.0)
                .logarithmic(true)
                .text("specular cache density /px"),
        );
        ui.add(
            egui::Slider::new(&mut c.min_pixel_length, 0.0..=64.0)
                .text("shade strands under px directly"),
        );
        ui.checkbox(&mut c.lattice, "fixed nested lattices");
    });
}

/// Rays per pass.
pub fn rays_ui(ui: &mut egui::Ui, preset: &mut Preset) {
    use crate::render::coverage::Overlap;
    use crate::render::PrimaryMethod;
    let r = &mut preset.file.render;
    ui.strong("primary visibility");
    egui::ComboBox::from_label("primary")
        .selected_text(r.primary.name())
        .show_ui(ui, |ui| {
            for m in PrimaryMethod::ALL {
                ui.selectable_value(&mut r.primary, m, m.name());
            }
        });
    match r.primary {
        PrimaryMethod::Rays => {
            ui.add(egui::Slider::new(&mut r.samples_per_pixel, 1..=64).text("samples / pixel"));
        }
        PrimaryMethod::Coverage => {
            egui::ComboBox::from_label("overlap")
                .selected_text(r.overlap.name())
                .show_ui(ui, |ui| {
                    for o in Overlap::ALL {
                        ui.selectable_value(&mut r.overlap, o, o.name());
                    }
                });
        }
    }
    ui.strong("rays per pass");
    ui.add(egui::Slider::new(&mut r.diffuse_rays, 0..=64).text("diffuse rays / pass"));
    ui.add(egui::Slider::new(&mut r.specular_rays, 0..=64).text("specular rays / pass"));
    ui.add(egui::Slider::new(&mut r.skin_rays, 0..=64).text("skin rays / pass"));
}

/// Which occlusion modes are shown side by side.
pub fn panes_ui(ui: &mut egui::Ui, app: &mut ViewerApp) {
    ui.strong("panes");
    ui.checkbox(&mut app.compare, "compare occlusion modes");
    ui.add_enabled_ui(app.compare, |ui| {
        let on = app.compare_modes.iter().filter(|b| **b).count();
        for (i, mode) in PANE_MODES.iter().enumerate() {
            let mut v = app.compare_modes[i];
            // Two to four panes: a fifth cannot be added, the last two not removed.
            let locked = (v && on <= 2) || (!v && on >= 4);
            if ui
                .add_enabled(
                    !locked,
                    egui::Checkbox::new(&mut v, format!("{} pane", mode.name())),
                )
                .changed()
            {
                app.compare_modes[i] = v;
            }
        }
    });
    ui.add(egui::Slider::new(&mut app.max_passes, 1..=4096).text("stop after passes"));
    ui.horizontal(|ui| {
        let mut on = app.target_error_pct.is_some();
        ui.checkbox(&mut on, "stop at est. error");
        let mut pct = app.target_error_pct.unwrap_or(2.0);
        ui.add_enabled(
            on,
            egui::Slider::new(&mut pct, 0.1..=20.0)
                .logarithmic(true)
                .suffix(" %")
                .text("target error"),
        );
        app.target_error_pct = on.then_some(pct);
    });
}

/// Passes, rays/s, elapsed time, estimated error, the error plot and the plan.
pub fn status_ui(ui: &mut egui::Ui, app: &ViewerApp) {
    let s = &app.snapshot;
    if let Some(e) = &s.error {
        ui.colored_label(egui::Color32::RED, e);
    }
    ui.horizontal_wrapped(|ui| {
        for p in &s.panes {
            let rays_per_sec = p.gather_rays as f64 / p.gather_secs.max(1e-9);
            let err = p
                .estimated_error
                .map_or("–".to_string(), |e| format!("{:.2}%", 100.0 * e));
            ui.label(format!(
                "{}: {} passes, {:.2} M rays/s, est. error {err}",
                p.mode.name(),
                p.passes,
                rays_per_sec / 1e6
            ));
            ui.separator();
        }
        ui.label(format!("{:.1} s since the last change", s.elapsed_secs));
        if let Some(l) = s.update_latency_secs {
            ui.label(format!("first update {:.0} ms", 1e3 * l));
        }
        if s.idle {
            ui.label("done");
        }
    });
    ui.horizontal(|ui| {
        error_plot_ui(ui, &s.panes);
        egui::CollapsingHeader::new("plan")
            .default_open(false)
            .show(ui, |ui| {
                ui.monospace(&s.plan);
            });
    });
}

/// Estimated error against time since the last change, one line per pane, on
/// log–log axes (the values are plotted as log10 and the axes labelled in linear
/// units); hovering a line shows its pane, time and error.
pub fn error_plot_ui(ui: &mut egui::Ui, panes: &[super::worker::PaneFrame]) {
    use egui_plot::{HoverPosition, Legend, Line, Plot, PlotPoints};
    let linear = |v: f64| 10f64.powf(v);
    Plot::new("error vs time")
        .width(320.0)
        .height(110.0)
        .legend(Legend::default())
        .x_axis_label("s since the change")
        .y_axis_label("est. error")
        .x_axis_formatter(move |mark, _| format!("{:.2}", linear(mark.value)))
        .y_axis_formatter(move |mark, _| format!("{:.2}%", 100.0 * linear(mark.value)))
        .label_formatter(move |pos| {
            let (name, p) = match pos {
                HoverPosition::NearDataPoint {
                    plot_name,
                    position,
                    ..
                } => (*plot_name, position),
                HoverPosition::Elsewhere { position } => ("", position),
            };
            Some(format!(
                "{name}\n{:.2} s, {:.2}%",
                linear(p.x),
                100.0 * linear(p.y)
            ))
        })
        .allow_scroll(false)
        .show(ui, |plot| {
            for pane in panes {
                let points: Vec<[f64; 2]> = pane
                    .error_history
                    .iter()
                    .filter(|(t, e)| *t > 0.0 && *e > 0.0)
                    .map(|(t, e)| [t.log10(), e.log10()])
                    .collect();
                if !points.is_empty() {
                    plot.line(Line::new(pane.mode.name(), PlotPoints::from(points)));
                }
            }
        });
}

/// The panes side by side; drag to orbit, scroll to zoom (one camera for all).
pub fn viewport_ui(ui: &mut egui::Ui, app: &mut ViewerApp) {
    let modes = app.modes();
    let n = modes.len().max(1) as f32;
    let avail = ui.available_size();
    let (w, h) = (
        app.preset.file.camera.width as f32,
        app.preset.file.camera.height as f32,
    );
    let cols = if n <= 2.0 { n } else { 2.0 };
    let rows = (n / cols).ceil();
    let scale = ((avail.x / cols - 8.0) / w)
        .min((avail.y / rows - 24.0) / h)
        .max(0.05);
    let size = egui::vec2(w * scale, h * scale);
    let mut drag = egui::Vec2::ZERO;
    let mut zoom = 1.0f32;
    egui::Grid::new("panes").spacing([6.0, 4.0]).show(ui, |ui| {
        for (i, mode) in modes.iter().enumerate() {
            ui.vertical(|ui| {
                ui.label(mode.name());
                let response = match app.texture(*mode) {
                    Some(tex) => ui.add(
                        egui::Image::new((tex.id(), size)).sense(egui::Sense::click_and_drag()),
                    ),
                    None => {
                        let (rect, r) = ui.allocate_exact_size(size, egui::Sense::click_and_drag());
                        ui.painter()
                            .rect_filled(rect, 0.0, egui::Color32::from_gray(24));
                        ui.painter().text(
                            rect.center(),
                            egui::Align2::CENTER_CENTER,
                            "rendering…",
                            egui::FontId::proportional(14.0),
                            egui::Color32::GRAY,
                        );
                        r
                    }
                };
                if response.dragged() {
                    drag += response.drag_delta();
                }
                if response.hovered() {
                    let scroll = ui.input(|i| i.smooth_scroll_delta.y);
                    if scroll != 0.0 {
                        zoom *= (-scroll * 0.002).exp();
                    }
                }
            });
            if (i + 1) % cols as usize == 0 {
                ui.end_row();
            }
        }
    });
    if drag != egui::Vec2::ZERO || zoom != 1.0 {
        orbit(&mut app.preset, drag.x * 0.4, drag.y * 0.4, zoom);
    }
}

/// Orbits the preset's camera about its target (yaw about up, pitch about the
/// camera's right axis) and scales its distance.
pub fn orbit(preset: &mut Preset, yaw_deg: f32, pitch_deg: f32, zoom: f32) {
    use glam::{Quat, Vec3};
    let c = &mut preset.file.camera;
    let target = Vec3::from(c.target);
    let up = Vec3::from(c.up).normalize_or(Vec3::Y);
    let offset = Vec3::from(c.position) - target;
    let right = offset.cross(up).normalize_or(Vec3::X);
    let q = Quat::from_axis_angle(up, (-yaw_deg).to_radians())
        * Quat::from_axis_angle(right, pitch_deg.to_radians());
    let mut next = q * offset * zoom.clamp(0.2, 5.0);
    // Never through the pole: keep the view off the up axis.
    if next.normalize_or(up).dot(up).abs() > 0.995 {
        next = offset * zoom.clamp(0.2, 5.0);
    }
    let len = next.length();
    if len.is_finite() && len > 1e-4 {
        c.position = (target + next).to_array();
    }
}
