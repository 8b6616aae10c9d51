//! The viewer (feature `gui`). For now it shows the preview render of a preset; the
//! look-development panels arrive with the viewer issue. It drives the same
//! `Renderer` as the CLI, on a worker thread, and never renders inside UI code.

use std::sync::mpsc;

use crate::preset::Preset;
use crate::render::Renderer;

struct ViewerApp {
    title: String,
    result: mpsc::Receiver<Result<(crate::render::Image, String), String>>,
    texture: Option<egui::TextureHandle>,
    status: String,
}

/// True when a window can be opened (an X11 or Wayland display is set).
pub fn display_available() -> bool {
    std::env::var_os("DISPLAY").is_some_and(|d| !d.is_empty())
        || std::env::var_os("WAYLAND_DISPLAY").is_some_and(|d| !d.is_empty())
}

pub fn run(preset: Preset) -> Result<(), String> {
    if !display_available() {
        return Err(
            "no display to open the viewer on (DISPLAY and WAYLAND_DISPLAY are unset); \
                    render headless with `furgather render PRESET -o out.png`"
                .into(),
        );
    }
    let (tx, rx) = mpsc::channel();
    let title = format!("furgather — {}", preset.origin);
    std::thread::spawn(move || {
        let result = (|| {
            let scene = preset.scene().map_err(|e| e.to_string())?;
            let mut renderer = Renderer::new(scene, preset.look(), preset.render_settings());
            let exposure = renderer.settings.exposure_stops;
            let mut img = renderer.render().clone();
            let scale = exposure.exp2();
            for p in &mut img.pixels {
                *p *= scale;
            }
            Ok((img, renderer.stats().summary().replace('\n', "  ")))
        })();
        let _ = tx.send(result);
    });
    let options = eframe::NativeOptions::default();
    eframe::run_native(
        "furgather",
        options,
        Box::new(move |_cc| {
            Ok(Box::new(ViewerApp {
                title,
                result: rx,
                texture: None,
                status: "rendering…".into(),
            }))
        }),
    )
    .map_err(|e| format!("cannot open the viewer window: {e}"))
}

fn image_ui(ui: &mut egui::Ui, texture: Option<&egui::TextureHandle>) {
    if let Some(tex) = texture {
        ui.add(egui::Image::new(tex).shrink_to_fit());
    }
}

impl eframe::App for ViewerApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        if let Ok(result) = self.result.try_recv() {
            match result {
                Ok((img, summary)) => {
                    let rgba: Vec<u8> = img
                        .to_srgb8(0.0, true)
                        .chunks_exact(3)
                        .flat_map(|c| [c[0], c[1], c[2], 255])
                        .collect();
                    let color = egui::ColorImage::from_rgba_unmultiplied(
                        [img.width as usize, img.height as usize],
                        &rgba,
                    );
                    self.texture = Some(ui.ctx().load_texture(
                        "render",
                        color,
                        egui::TextureOptions::LINEAR,
                    ));
                    self.status = summary;
                }
                Err(e) => self.status = format!("error: {e}"),
            }
        } else if self.texture.is_none() {
            ui.ctx()
                .request_repaint_after(std::time::Duration::from_millis(50));
        }
        ui.heading(&self.title);
        ui.label(&self.status);
        image_ui(ui, self.texture.as_ref());
    }
}
