//! Keyboard shortcuts of the whole window: undo (Ctrl+Z) and redo (Ctrl+Shift+Z, Ctrl+Y) of
//! arrow and box edits, Esc to clear the selected track; ignored while a text field has the
//! keyboard. (The arrow keys that nudge a handle
//! belong to the image view, see [`crate::image_view`].)

use crate::sessions::Change;
use crate::StudioApp;

/// Consumes the undo / redo shortcuts and applies them to the arrow editor.
pub fn shortcuts(app: &mut StudioApp, ctx: &egui::Context) -> Vec<Change> {
    let mut changes = Vec::new();
    let Some(cur) = &mut app.current else {
        return changes;
    };
    let typing = ctx.egui_wants_keyboard_input();
    if typing {
        return changes;
    }
    let (undo, redo) = ctx.input_mut(|i| {
        let redo = i.consume_shortcut(&egui::KeyboardShortcut::new(
            egui::Modifiers::COMMAND | egui::Modifiers::SHIFT,
            egui::Key::Z,
        )) || i.consume_shortcut(&egui::KeyboardShortcut::new(
            egui::Modifiers::COMMAND,
            egui::Key::Y,
        ));
        let undo = i.consume_shortcut(&egui::KeyboardShortcut::new(
            egui::Modifiers::COMMAND,
            egui::Key::Z,
        ));
        (undo, redo)
    });
    if cur.selected_track.is_some()
        && ctx.input_mut(|i| i.consume_key(egui::Modifiers::NONE, egui::Key::Escape))
    {
        cur.selected_track = None;
    }
    if undo {
        changes.extend(cur.editor.undo().map(Change::Undo));
    }
    if redo {
        changes.extend(cur.editor.redo().map(Change::Arrow));
    }
    changes
}
