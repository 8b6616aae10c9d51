//! A file dialog drawn with egui itself: it works wherever the viewer's window does
//! (Linux without a desktop portal, Xvfb, macOS, Windows) and in kittest.

use std::path::{Path, PathBuf};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Purpose {
    Open,
    SaveAs,
}

#[derive(Clone, Debug, PartialEq, Eq)]
struct Entry {
    name: String,
    is_dir: bool,
}

/// What the user did with the dialog this frame.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Choice {
    Picked(PathBuf),
    Cancelled,
}

#[derive(Clone, Debug)]
pub struct FileDialog {
    pub purpose: Purpose,
    /// The folder listed.
    pub dir: PathBuf,
    /// The file name typed or clicked.
    pub name: String,
    entries: Vec<Entry>,
    error: Option<String>,
}

impl FileDialog {
    /// A dialog on `dir` (the current folder where it cannot be read), proposing
    /// `name`.
    pub fn new(purpose: Purpose, dir: &Path, name: &str) -> Self {
        let mut d = FileDialog {
            purpose,
            dir: std::fs::canonicalize(dir)
                .or_else(|_| std::env::current_dir())
                .unwrap_or_else(|_| PathBuf::from(".")),
            name: name.to_string(),
            entries: Vec::new(),
            error: None,
        };
        d.refresh();
        d
    }

    /// Lists the folder: sub-folders first, then the presets (.toml), by name.
    pub fn refresh(&mut self) {
        self.entries.clear();
        match std::fs::read_dir(&self.dir) {
            Ok(read) => {
                self.error = None;
                for e in read.flatten() {
                    let name = e.file_name().to_string_lossy().into_owned();
                    if name.starts_with('.') {
                        continue;
                    }
                    let is_dir = e.file_type().is_ok_and(|t| t.is_dir());
                    if is_dir || name.to_ascii_lowercase().ends_with(".toml") {
                        self.entries.push(Entry { name, is_dir });
                    }
                }
                self.entries
                    .sort_by(|a, b| b.is_dir.cmp(&a.is_dir).then(a.name.cmp(&b.name)));
            }
            Err(e) => self.error = Some(format!("{}: {e}", self.dir.display())),
        }
    }

    /// Moves into `dir` and lists it.
    pub fn enter(&mut self, dir: PathBuf) {
        self.dir = dir;
        self.refresh();
    }

    fn title(&self) -> &'static str {
        match self.purpose {
            Purpose::Open => "open preset",
            Purpose::SaveAs => "save preset as",
        }
    }

    /// Draws the dialog; returns what the user chose, if they chose this frame.
    pub fn ui(&mut self, ctx: &egui::Context) -> Option<Choice> {
        let mut choice = None;
        let mut go_to: Option<PathBuf> = None;
        egui::Window::new(self.title())
            .collapsible(false)
            .default_size([420.0, 360.0])
            .anchor(egui::Align2::CENTER_CENTER, [0.0, 0.0])
            .show(ctx, |ui| {
                ui.horizontal(|ui| {
                    if ui.button("up").clicked() {
                        if let Some(parent) = self.dir.parent() {
                            go_to = Some(parent.to_path_buf());
                        }
                    }
                    ui.label(self.dir.display().to_string());
                });
                if let Some(e) = &self.error {
                    ui.colored_label(egui::Color32::RED, e);
                }
                egui::ScrollArea::vertical()
                    .max_height(240.0)
                    .show(ui, |ui| {
                        for entry in &self.entries {
                            let label = if entry.is_dir {
                                format!("{}/", entry.name)
                            } else {
                                entry.name.clone()
                            };
                            let selected = !entry.is_dir && entry.name == self.name;
                            let r = ui.selectable_label(selected, label);
                            if r.clicked() {
                                if entry.is_dir {
                                    go_to = Some(self.dir.join(&entry.name));
                                } else {
                                    self.name = entry.name.clone();
                                }
                            }
                            if r.double_clicked() && !entry.is_dir {
                                choice = Some(Choice::Picked(self.dir.join(&entry.name)));
                            }
                        }
                    });
                ui.horizontal(|ui| {
                    let label = ui.label("file name");
                    ui.add(egui::TextEdit::singleline(&mut self.name).id_salt("dialog file name"))
                        .labelled_by(label.id);
                });
                ui.horizontal(|ui| {
                    let action = match self.purpose {
                        Purpose::Open => "open file",
                        Purpose::SaveAs => "save file",
                    };
                    let name = self.name.trim();
                    if ui
                        .add_enabled(!name.is_empty(), egui::Button::new(action))
                        .clicked()
                    {
                        let mut path = self.dir.join(name);
                        if self.purpose == Purpose::SaveAs && path.extension().is_none() {
                            path.set_extension("toml");
                        }
                        choice = Some(Choice::Picked(path));
                    }
                    if ui.button("cancel").clicked() {
                        choice = Some(Choice::Cancelled);
                    }
                });
            });
        if let Some(dir) = go_to {
            self.enter(dir);
        }
        choice
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lists_folders_first_then_presets_only() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir(dir.path().join("zeta")).unwrap();
        std::fs::write(dir.path().join("b.toml"), "").unwrap();
        std::fs::write(dir.path().join("a.toml"), "").unwrap();
        std::fs::write(dir.path().join("notes.txt"), "").unwrap();
        std::fs::write(dir.path().join(".hidden.toml"), "").unwrap();
        let d = FileDialog::new(Purpose::Open, dir.path(), "");
        let names: Vec<&str> = d.entries.iter().map(|e| e.name.as_str()).collect();
        assert_eq!(names, ["zeta", "a.toml", "b.toml"]);
        let mut d = FileDialog::new(Purpose::Open, &dir.path().join("missing"), "");
        // An unreadable folder falls back to the working folder rather than failing.
        assert!(d.error.is_none());
        d.enter(dir.path().join("missing"));
        assert!(d.error.as_deref().is_some_and(|e| e.contains("missing")));
    }
}
