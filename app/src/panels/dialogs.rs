//! The error banner (each error with a Dismiss button) and the two small windows: "Open a set or
//! an episode" and "Save session as".

use std::path::PathBuf;

use crate::theme;
use crate::StudioApp;

/// The "Open a set or an episode" window, while [`StudioApp::open_dialog`] holds its text.
pub fn open_dialog_ui(app: &mut StudioApp, ctx: &egui::Context) {
    let Some(text) = &mut app.open_dialog else {
        return;
    };
    let mut open = true;
    let mut chosen = None;
    egui::Window::new("Open a set or an episode")
        .collapsible(false)
        .open(&mut open)
        .show(ctx, |ui| {
            ui.label("Folder with dataset.json (a set) or episode.json (one episode):");
            let r = ui.add(
                egui::TextEdit::singleline(text)
                    .desired_width(420.0)
                    .hint_text("/path/to/set"),
            );
            let enter = r.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
            if ui.button("Open").clicked() || enter {
                chosen = Some(PathBuf::from(text.trim()));
            }
        });
    if let Some(p) = chosen {
        app.open_dialog = None;
        app.open_path(p);
    } else if !open {
        app.open_dialog = None;
    }
}

/// The "Save session as" window, while the menu's "Save session as…" left it open.
pub fn save_as_dialog_ui(app: &mut StudioApp, ctx: &egui::Context) {
    let Some(text) = &mut app.save_as_dialog else {
        return;
    };
    let mut open = true;
    let mut chosen = None;
    egui::Window::new("Save session as")
        .collapsible(false)
        .open(&mut open)
        .show(ctx, |ui| {
            ui.label("Session file (JSON); an unreadable file there is never overwritten:");
            ui.add(egui::TextEdit::singleline(text).desired_width(420.0));
            if ui.button("Save").clicked() {
                chosen = Some(PathBuf::from(text.trim()));
            }
        });
    if let Some(_p) = chosen {
        app.save_as_dialog = None;
        #[cfg(not(target_arch = "wasm32"))]
        app.sessions.save_as(&_p);
    } else if !open {
        app.save_as_dialog = None;
    }
}

/// The error banner: one line per error in [`StudioApp::errors`], each dismissable.
pub fn errors_ui(app: &mut StudioApp, ui: &mut egui::Ui) {
    let mut dismiss = None;
    for (i, e) in app.errors.iter().enumerate() {
        ui.horizontal(|ui| {
            ui.colored_label(theme::ERROR_RED, format!("Error: {e}"));
            if ui.small_button("Dismiss").clicked() {
                dismiss = Some(i);
            }
        });
    }
    if let Some(i) = dismiss {
        app.errors.remove(i);
    }
}
