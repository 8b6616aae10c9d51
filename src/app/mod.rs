//! The look-development viewer (feature `gui`). The preset being edited is the one
//! source of truth: panels edit its sections, and its look, settings and camera are
//! posted to the render worker, which drives the same `Renderer` as the CLI. So what
//! is saved renders headless to the same image.

mod bench;
pub mod file_dialog;
pub mod panels;
pub mod worker;

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use crate::preset::{CameraSection, EnvironmentKind, Preset, PresetFile, SkinShape};
use crate::shading::Occlusion;
pub use bench::bench_beta_change;
use worker::{Params, Snapshot, Worker};

/// True when a window can be opened (an X11 or Wayland display is set).
pub fn display_available() -> bool {
    std::env::var_os("DISPLAY").is_some_and(|d| !d.is_empty())
        || std::env::var_os("WAYLAND_DISPLAY").is_some_and(|d| !d.is_empty())
}

/// Take a screenshot of the window once every pane has this many passes, then quit.
#[derive(Clone, Debug)]
pub struct ScreenshotRequest {
    pub path: PathBuf,
    pub after_passes: u32,
}

/// Keys of what the viewer remembers between sessions (eframe's storage; eframe
/// itself keeps the window's size and place).
const LAST_PRESET_KEY: &str = "last_preset";
const PANES_KEY: &str = "panes";
const RECENT_KEY: &str = "recent";
const RHO_FOLLOWS_KEY: &str = "rho_follows_groom";

/// Opens the viewer on `preset`; with `restore_last`, on the preset open when the
/// viewer last closed instead, where it still loads.
pub fn run(
    preset: Preset,
    screenshot: Option<ScreenshotRequest>,
    restore_last: bool,
) -> Result<(), String> {
    if !display_available() {
        return Err(
            "no display to open the viewer on (DISPLAY and WAYLAND_DISPLAY are unset); \
                    render headless with `furgather render PRESET -o out.png`"
                .into(),
        );
    }
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_inner_size([1280.0, 760.0])
            .with_title("furgather"),
        // A screenshot run (tests, CI) leaves the user's remembered state alone.
        persist_window: screenshot.is_none(),
        ..Default::default()
    };
    let failed: Arc<std::sync::Mutex<Option<String>>> = Default::default();
    let failed_in_app = failed.clone();
    eframe::run_native(
        "furgather",
        options,
        Box::new(move |cc| {
            let storage = cc.storage.filter(|_| screenshot.is_none());
            let last = storage
                .filter(|_| restore_last)
                .and_then(|s| eframe::get_value::<PathBuf>(s, LAST_PRESET_KEY))
                .and_then(|p| Preset::load(&p).ok());
            let mut app = ViewerApp::new(&cc.egui_ctx, last.unwrap_or(preset));
            if let Some(recent) =
                storage.and_then(|s| eframe::get_value::<Vec<PathBuf>>(s, RECENT_KEY))
            {
                app.recent = recent;
            }
            if let Some(follows) =
                storage.and_then(|s| eframe::get_value::<bool>(s, RHO_FOLLOWS_KEY))
            {
                app.rho_follows_groom = follows;
            }
            if let Some((compare, modes)) =
                storage.and_then(|s| eframe::get_value::<(bool, [bool; 6])>(s, PANES_KEY))
            {
                let on = modes.iter().filter(|m| **m).count();
                if (2..=4).contains(&on) {
                    app.compare = compare;
                    app.compare_modes = modes;
                    app.post();
                }
            }
            app.screenshot = screenshot.map(|r| ScreenshotState {
                request: r,
                taken: Arc::new(AtomicBool::new(false)),
                requested: false,
                failure: failed_in_app,
            });
            Ok(Box::new(app))
        }),
    )
    .map_err(|e| format!("cannot open the viewer window: {e}"))?;
    match failed.lock().ok().and_then(|f| f.clone()) {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

struct ScreenshotState {
    request: ScreenshotRequest,
    taken: Arc<AtomicBool>,
    requested: bool,
    failure: Arc<std::sync::Mutex<Option<String>>>,
}

/// The modes a pane can show, in the order the panel lists them.
pub const PANE_MODES: [Occlusion; 6] = [
    Occlusion::Skin,
    Occlusion::Volumetric,
    Occlusion::Combined,
    Occlusion::DensityField,
    Occlusion::None,
    Occlusion::TrueHair,
];

pub struct ViewerApp {
    /// The preset as edited.
    pub preset: Preset,
    /// The preset as last saved or opened (for the unsaved-changes marker).
    pub saved: PresetFile,
    /// Where Save writes; None for the embedded default until Save as.
    pub path: Option<PathBuf>,
    pub save_as_path: String,
    /// Several occlusion modes side by side, or one pane in the preset's mode.
    pub compare: bool,
    pub compare_modes: [bool; 6],
    pub max_passes: u32,
    /// Stop refining under this estimated error, in percent (None: only the pass limit).
    pub target_error_pct: Option<f64>,
    pub message: String,
    worker: Worker,
    textures: Vec<(Occlusion, u64, egui::TextureHandle)>,
    pub snapshot: Snapshot,
    screenshot: Option<ScreenshotState>,
    /// Seconds the last UI frames took (CPU side of `ui`), newest last.
    pub frame_secs: Vec<f64>,
    /// Whole-frame CPU seconds as eframe reports them, newest last.
    pub frame_cpu_secs: Vec<f64>,
    /// Edits to undo and redo.
    pub history: History,
    /// A save-as that would replace an existing file, waiting for the user's word.
    pub confirm_overwrite: Option<PathBuf>,
    /// The camera as the preset was opened ("reset camera" goes back to it).
    pub camera_opened: CameraSection,
    /// Where "save image" writes pane 0's image.
    pub image_path: String,
    /// The window was asked to close with unsaved changes: waiting for the user.
    pub confirm_close: bool,
    /// The user chose to close (saved or discarded): the next close goes through.
    pub allow_close: bool,
    /// The open or save-as dialog, while it is up.
    pub dialog: Option<file_dialog::FileDialog>,
    /// Presets opened or saved, most recent first.
    pub recent: Vec<PathBuf>,
    /// "ρ follows the groom": a groom edit scales ρ as fit-rho's fits scale.
    pub rho_follows_groom: bool,
}

/// Recent presets kept.
const RECENT: usize = 8;

/// Undo and redo over preset edits. An edit is committed once no pointer button
/// is held, so one slider drag (or one orbit) is one step.
#[derive(Clone, Debug, Default)]
pub struct History {
    pub undo: Vec<PresetFile>,
    pub redo: Vec<PresetFile>,
    /// The state the last step ended in.
    committed: PresetFile,
}

/// Steps of undo kept.
const UNDO_STEPS: usize = 200;

impl History {
    fn new(file: &PresetFile) -> Self {
        Self {
            undo: Vec::new(),
            redo: Vec::new(),
            committed: file.clone(),
        }
    }

    /// Records `file` as a step if it differs from the last one.
    fn commit(&mut self, file: &PresetFile) {
        if *file != self.committed {
            let before = std::mem::replace(&mut self.committed, file.clone());
            self.undo.push(before);
            if self.undo.len() > UNDO_STEPS {
                self.undo.remove(0);
            }
            self.redo.clear();
        }
    }

    fn undo(&mut self, file: &mut PresetFile) -> bool {
        self.commit(file);
        let Some(previous) = self.undo.pop() else {
            return false;
        };
        self.redo.push(std::mem::replace(file, previous));
        self.committed = file.clone();
        true
    }

    fn redo(&mut self, file: &mut PresetFile) -> bool {
        self.commit(file);
        let Some(next) = self.redo.pop() else {
            return false;
        };
        self.undo.push(std::mem::replace(file, next));
        self.committed = file.clone();
        true
    }
}

impl ViewerApp {
    /// The panes the viewer opens with: skin, volumetric and combined.
    pub const DEFAULT_COMPARE: [bool; 6] = [true, true, true, true, false, false];

    pub fn new(ctx: &egui::Context, preset: Preset) -> Self {
        let path = preset
            .base_dir
            .as_ref()
            .map(|_| PathBuf::from(&preset.origin));
        let saved = preset.file.clone();
        let history = History::new(&preset.file);
        let camera_opened = preset.file.camera.clone();
        let app = Self {
            save_as_path: path
                .as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or_else(|| "presets/my_look.toml".into()),
            path,
            saved,
            compare: true,
            compare_modes: Self::DEFAULT_COMPARE,
            max_passes: 256,
            target_error_pct: None,
            message: String::new(),
            worker: {
                let ctx = ctx.clone();
                Worker::start(preset.clone(), Params::default_for(&preset), move || {
                    ctx.request_repaint()
                })
            },
            preset,
            textures: Vec::new(),
            snapshot: Snapshot::default(),
            screenshot: None,
            frame_secs: Vec::new(),
            frame_cpu_secs: Vec::new(),
            history,
            confirm_overwrite: None,
            camera_opened,
            image_path: "render.png".into(),
            confirm_close: false,
            allow_close: false,
            dialog: None,
            recent: Vec::new(),
            rho_follows_groom: false,
        };
        app.post();
        app
    }

    /// The occlusion modes of the panes, left to right.
    pub fn modes(&self) -> Vec<Occlusion> {
        if self.compare {
            PANE_MODES
                .iter()
                .zip(self.compare_modes)
                .filter(|(_, on)| *on)
                .map(|(m, _)| *m)
                .collect()
        } else {
            vec![self.preset.look().occlusion]
        }
    }

    pub fn params(&self) -> Params {
        Params {
            look: self.preset.look(),
            settings: self.preset.render_settings(),
            camera: self.preset.camera(),
            modes: self.modes(),
            max_passes: self.max_passes,
            target_error: self.target_error_pct.map(|pct| pct / 100.0),
            groom: self.preset.file.fur.clone(),
            environment: self.preset.file.environment.clone(),
            base_dir: self.preset.base_dir.clone(),
        }
    }

    /// Sends the current parameters to the worker (it ignores repeats).
    pub fn post(&self) {
        self.worker.post(&self.params());
    }

    pub fn unsaved(&self) -> bool {
        self.preset.file != self.saved
    }

    pub fn save_to(&mut self, path: PathBuf) {
        match self.preset.save_as(&path) {
            Ok(saved) => {
                self.message = format!("saved {}", path.display());
                for asset in &saved.assets_written {
                    self.message += &format!(" and {}", asset.display());
                }
                // The saved preset's paths are rebased onto its folder; the worker's
                // copy resolves the same files from the old one, so nothing rebuilds.
                self.preset = saved.preset;
                self.saved = self.preset.file.clone();
                self.save_as_path = path.display().to_string();
                self.remember(&path);
                self.path = Some(path);
            }
            Err(e) => self.message = format!("not saved: {e}"),
        }
    }

    /// Save as, asking first where it would replace a file other than the preset's own.
    pub fn request_save_as(&mut self, path: PathBuf) {
        if path.exists() && self.path.as_ref() != Some(&path) {
            self.confirm_overwrite = Some(path);
        } else {
            self.save_to(path);
        }
    }

    /// Puts `path` first among the recent presets.
    pub fn remember(&mut self, path: &std::path::Path) {
        let path = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
        self.recent.retain(|p| *p != path);
        self.recent.insert(0, path);
        self.recent.truncate(RECENT);
    }

    /// Opens the file dialog: to open a preset from the current preset's folder, or
    /// to save as the typed save-as path.
    pub fn show_dialog(&mut self, purpose: file_dialog::Purpose) {
        let typed = PathBuf::from(self.save_as_path.trim());
        let (dir, name) = match purpose {
            file_dialog::Purpose::Open => (
                self.preset
                    .base_dir
                    .clone()
                    .unwrap_or_else(|| PathBuf::from("presets")),
                String::new(),
            ),
            file_dialog::Purpose::SaveAs => (
                typed
                    .parent()
                    .filter(|p| !p.as_os_str().is_empty())
                    .map(|p| p.to_path_buf())
                    .unwrap_or_else(|| PathBuf::from(".")),
                typed
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default(),
            ),
        };
        self.dialog = Some(file_dialog::FileDialog::new(purpose, &dir, &name));
    }

    fn dialog_step(&mut self, ctx: &egui::Context) {
        let Some(dialog) = self.dialog.as_mut() else {
            return;
        };
        let purpose = dialog.purpose;
        match dialog.ui(ctx) {
            Some(file_dialog::Choice::Picked(path)) => {
                self.dialog = None;
                match purpose {
                    file_dialog::Purpose::Open => self.open(path),
                    file_dialog::Purpose::SaveAs => {
                        self.save_as_path = path.display().to_string();
                        self.request_save_as(path);
                    }
                }
            }
            Some(file_dialog::Choice::Cancelled) => self.dialog = None,
            None => {}
        }
    }

    /// Closes the window without asking again.
    pub fn close_now(&mut self, ctx: &egui::Context) {
        self.confirm_close = false;
        self.allow_close = true;
        ctx.send_viewport_cmd(egui::ViewportCommand::Close);
    }

    pub fn undo(&mut self) {
        if !self.history.undo(&mut self.preset.file) {
            self.message = "nothing to undo".into();
        }
    }

    pub fn redo(&mut self) {
        if !self.history.redo(&mut self.preset.file) {
            self.message = "nothing to redo".into();
        }
    }

    /// Writes the first pane's image as shown (sRGB, exposure applied) to `path`
    /// (PNG), atomically.
    pub fn save_image(&mut self, path: PathBuf) {
        let Some(pane) = self.snapshot.panes.first() else {
            self.message = "not saved: no image yet".into();
            return;
        };
        let exr = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("exr"));
        // An .exr is the pane's linear image (no exposure); anything else a PNG as shown.
        let result = if exr {
            pane.linear.save_exr(&path).map_err(|e| e.to_string())
        } else {
            crate::io::write_png(&path, pane.width as u32, pane.height as u32, 4, &pane.rgba)
                .map_err(|e| format!("{}: {e}", path.display()))
        };
        self.message = match result {
            Ok(()) => format!(
                "saved {} ({} passes, {})",
                path.display(),
                pane.passes,
                pane.mode.name()
            ),
            Err(e) => format!("not saved: {e}"),
        };
    }

    /// A file dropped on the window, by its extension: a preset opens; a skin
    /// mesh, a .hair file or an environment map goes into the current look. A file
    /// that does not load leaves the look as it was and says why.
    pub fn open_dropped(&mut self, path: PathBuf) {
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase())
            .unwrap_or_default();
        if ext == "toml" {
            self.open(path);
            return;
        }
        let mut edited = self.preset.clone();
        let rel = edited.path_for(&path);
        let f = &mut edited.file;
        let check = match ext.as_str() {
            "glb" | "gltf" => {
                f.skin.shape = SkinShape::Mesh;
                f.skin.mesh = Some(rel);
                edited.skin().map(|_| ())
            }
            "hair" => {
                f.fur.hair_file = Some(rel);
                f.fur.usd = None;
                f.fur.usd_prim = None;
                edited.fur(None).map(|_| ())
            }
            "usd" | "usda" | "usdc" | "usdz" => {
                // A USD file brings a groom if it has curves, else a skin.
                let groom = crate::scene::usd::has_curves(&path);
                if groom {
                    f.fur.usd = Some(rel);
                    f.fur.usd_prim = None;
                    f.fur.hair_file = None;
                    edited
                        .skin()
                        .and_then(|skin| edited.fur(skin.as_ref()))
                        .map(|_| ())
                } else {
                    f.skin.shape = SkinShape::Mesh;
                    f.skin.mesh = Some(rel);
                    f.skin.mesh_prim = None;
                    edited.skin().map(|_| ())
                }
            }
            "exr" | "hdr" => {
                f.environment.kind = EnvironmentKind::Map;
                f.environment.map = Some(rel);
                edited.environment().map(|_| ())
            }
            _ => {
                self.message = format!(
                    "not opened: {}: not a preset (.toml), skin (.glb, .gltf, .usd*), fur (.hair, .usd*) or environment (.exr, .hdr)",
                    path.display()
                );
                return;
            }
        };
        match check.and_then(|()| edited.validate()) {
            Ok(()) => {
                let new_skin = edited.file.skin != self.preset.file.skin;
                self.preset = edited;
                if new_skin {
                    // The skin is the one thing the worker cannot swap in place.
                    self.textures.clear();
                    self.worker.open(self.preset.clone(), &self.params());
                }
                self.message = format!("dropped {}", path.display());
            }
            Err(e) => self.message = format!("not opened: {e}"),
        }
    }

    pub fn open(&mut self, path: PathBuf) {
        match Preset::load(&path) {
            Ok(p) => {
                self.history = History::new(&p.file);
                self.camera_opened = p.file.camera.clone();
                self.saved = p.file.clone();
                self.preset = p;
                self.path = Some(path.clone());
                self.save_as_path = path.display().to_string();
                self.textures.clear();
                self.worker.open(self.preset.clone(), &self.params());
                self.message = format!("opened {}", path.display());
                self.remember(&path);
            }
            Err(e) => self.message = format!("not opened: {e}"),
        }
    }

    /// Waits (tests and benchmarks only) until the worker has published a frame of
    /// the current parameters with at least `passes` passes in every pane.
    pub fn wait_for_passes(&mut self, passes: u32, timeout_secs: f64) -> bool {
        let t = Instant::now();
        let generation = self.worker.generation();
        while t.elapsed().as_secs_f64() < timeout_secs {
            let s = self.worker.snapshot();
            if s.generation == generation
                && !s.panes.is_empty()
                && s.panes.iter().all(|p| p.passes >= passes)
            {
                self.snapshot = s;
                return true;
            }
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        false
    }

    /// Uploads the panes the worker has finished since the last frame.
    fn upload(&mut self, ctx: &egui::Context) {
        self.snapshot = self.worker.snapshot();
        let panes = &self.snapshot.panes;
        self.textures
            .retain(|(m, _, _)| panes.iter().any(|p| p.mode == *m));
        for pane in panes {
            let fresh = |t: &&mut (Occlusion, u64, egui::TextureHandle)| t.0 == pane.mode;
            let image =
                || egui::ColorImage::from_rgba_unmultiplied([pane.width, pane.height], &pane.rgba);
            match self.textures.iter_mut().find(fresh) {
                Some(t) if t.1 == pane.version && t.2.size() == [pane.width, pane.height] => {}
                Some(t) => {
                    t.2.set(image(), egui::TextureOptions::LINEAR);
                    t.1 = pane.version;
                }
                None => {
                    let tex = ctx.load_texture(
                        format!("pane {}", pane.mode.name()),
                        image(),
                        egui::TextureOptions::LINEAR,
                    );
                    self.textures.push((pane.mode, pane.version, tex));
                }
            }
        }
    }

    fn texture(&self, mode: Occlusion) -> Option<&egui::TextureHandle> {
        self.textures.iter().find(|t| t.0 == mode).map(|t| &t.2)
    }

    fn screenshot_step(&mut self, ctx: &egui::Context) {
        let Some(state) = &mut self.screenshot else {
            return;
        };
        if state.taken.load(Ordering::Relaxed) {
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            return;
        }
        let ready = !self.snapshot.panes.is_empty()
            && self
                .snapshot
                .panes
                .iter()
                .all(|p| p.passes >= state.request.after_passes)
            && self.textures.len() == self.snapshot.panes.len();
        if ready && !state.requested {
            state.requested = true;
            let path = state.request.path.clone();
            let taken = state.taken.clone();
            let failure = state.failure.clone();
            let repaint = ctx.clone();
            ctx.request_screenshot(move |image| {
                let [w, h] = image.size;
                let rgba: Vec<u8> = image.pixels.iter().flat_map(|c| c.to_array()).collect();
                let result = image::RgbaImage::from_raw(w as u32, h as u32, rgba)
                    .ok_or_else(|| "screenshot has the wrong size".to_string())
                    .and_then(|img| {
                        let mut png = Vec::new();
                        img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
                            .map_err(|e| e.to_string())?;
                        crate::io::write_atomically(&path, &png).map_err(|e| e.to_string())
                    });
                if let Err(e) = result {
                    if let Ok(mut f) = failure.lock() {
                        *f = Some(format!("{}: {e}", path.display()));
                    }
                }
                taken.store(true, Ordering::Relaxed);
                repaint.request_repaint();
            });
        }
        ctx.request_repaint_after(std::time::Duration::from_millis(20));
    }

    /// The whole window (also what the kittest tests drive).
    pub fn ui_all(&mut self, ui: &mut egui::Ui) {
        let started = Instant::now();
        let ctx = ui.ctx().clone();
        self.upload(&ctx);
        self.shortcuts(&ctx);
        let before = self.params();
        let file_before = self.preset.file.clone();
        // Dropped files edit the look like any control (posted below).
        let dropped: Vec<PathBuf> = ctx.input(|i| {
            i.raw
                .dropped_files
                .iter()
                .map(|f| f.path().to_path_buf())
                .collect()
        });
        for path in dropped {
            self.open_dropped(path);
        }
        egui::Panel::left("controls")
            .resizable(false)
            .default_size(300.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| {
                    panels::preset_ui(ui, self);
                    ui.separator();
                    panels::look_ui(ui, &mut self.preset);
                    ui.separator();
                    panels::groom_ui(ui, &mut self.preset, &mut self.rho_follows_groom);
                    ui.separator();
                    panels::view_ui(ui, self);
                    ui.separator();
                    panels::cache_ui(ui, &mut self.preset);
                    ui.separator();
                    panels::rays_ui(ui, &mut self.preset);
                    ui.separator();
                    panels::panes_ui(ui, self);
                });
            });
        egui::Panel::bottom("status")
            .resizable(false)
            .show(ui, |ui| {
                panels::status_ui(ui, self);
            });
        egui::CentralPanel::default().show(ui, |ui| {
            panels::viewport_ui(ui, self);
        });
        if self.preset.file != file_before {
            // An edit the preset refuses (a zero bend direction, too many strands
            // for the skin) is undone and named; the look stays as it was.
            if let Err(e) = self.preset.validate() {
                self.message = format!("not applied: {e}");
                self.preset.file = file_before;
            }
        }
        self.dialog_step(&ctx);
        panels::confirm_overwrite_ui(&ctx, self);
        if ctx.input(|i| i.viewport().close_requested()) && self.unsaved() && !self.allow_close {
            ctx.send_viewport_cmd(egui::ViewportCommand::CancelClose);
            self.confirm_close = true;
        }
        panels::confirm_close_ui(&ctx, self);
        if !ctx.input(|i| i.pointer.any_down()) {
            self.history.commit(&self.preset.file);
        }
        if self.params() != before {
            self.post();
        }
        self.screenshot_step(&ctx);
        if !self.snapshot.idle {
            // Refining: look again soon even if no input arrives.
            ctx.request_repaint_after(std::time::Duration::from_millis(30));
        }
        self.frame_secs.push(started.elapsed().as_secs_f64());
        if self.frame_secs.len() > 600 {
            self.frame_secs.drain(..300);
        }
    }
}

impl ViewerApp {
    /// Ctrl+O open, Ctrl+S save, Ctrl+Shift+S save as, Ctrl+Z undo, Ctrl+Shift+Z (or Ctrl+Y)
    /// redo. The more specific shortcut is matched first: egui ignores an extra
    /// Shift when matching.
    fn shortcuts(&mut self, ctx: &egui::Context) {
        use egui::{Key, KeyboardShortcut, Modifiers};
        let shift = Modifiers::COMMAND | Modifiers::SHIFT;
        let pressed = |m: Modifiers, k: Key| {
            ctx.input_mut(|i| i.consume_shortcut(&KeyboardShortcut::new(m, k)))
        };
        if pressed(shift, Key::S) {
            let p = PathBuf::from(self.save_as_path.trim());
            self.request_save_as(p);
        } else if pressed(Modifiers::COMMAND, Key::S) {
            match self.path.clone() {
                Some(p) => self.save_to(p),
                None => {
                    self.message = "not saved: the embedded default has no file; use save as".into()
                }
            }
        }
        if pressed(Modifiers::COMMAND, Key::O) {
            self.show_dialog(file_dialog::Purpose::Open);
        }
        if pressed(shift, Key::Z) || pressed(Modifiers::COMMAND, Key::Y) {
            self.redo();
        } else if pressed(Modifiers::COMMAND, Key::Z) {
            self.undo();
        }
    }
}

impl Params {
    fn default_for(p: &Preset) -> Self {
        Params {
            look: p.look(),
            settings: p.render_settings(),
            camera: p.camera(),
            modes: vec![p.look().occlusion],
            max_passes: 256,
            target_error: None,
            groom: p.file.fur.clone(),
            environment: p.file.environment.clone(),
            base_dir: p.base_dir.clone(),
        }
    }
}

impl eframe::App for ViewerApp {
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        // eframe's figure covers the whole previous frame on the CPU (UI, layout,
        // tessellation, upload), not just `ui_all`.
        if let Some(secs) = frame.info().cpu_usage {
            self.frame_cpu_secs.push(secs as f64);
            if self.frame_cpu_secs.len() > 4000 {
                self.frame_cpu_secs.drain(..2000);
            }
        }
        self.ui_all(ui);
    }

    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        if self.screenshot.is_some() {
            return;
        }
        if let Some(path) = &self.path {
            let absolute = std::path::absolute(path).unwrap_or_else(|_| path.clone());
            eframe::set_value(storage, LAST_PRESET_KEY, &absolute);
        }
        eframe::set_value(storage, PANES_KEY, &(self.compare, self.compare_modes));
        eframe::set_value(storage, RECENT_KEY, &self.recent);
        eframe::set_value(storage, RHO_FOLLOWS_KEY, &self.rho_follows_groom);
    }

    fn on_exit(&mut self) {
        if self.screenshot.is_some() {
            for (what, v) in [
                ("ui code", &self.frame_secs),
                ("whole frame (eframe cpu_usage)", &self.frame_cpu_secs),
            ] {
                let mut t = v.clone();
                if t.is_empty() {
                    continue;
                }
                t.sort_by(f64::total_cmp);
                println!(
                    "{what} time over {} frames while rendering: median {:.2} ms, p95 {:.2} ms, max {:.2} ms",
                    t.len(),
                    1e3 * t[t.len() / 2],
                    1e3 * t[t.len() * 95 / 100],
                    1e3 * t[t.len() - 1]
                );
            }
        }
    }
}
