//! The inspector (top of the right panel): the episode's id and size, its instruction, the
//! visual prompt (arrow) with reset / undo / redo / draw / remove, the prompt error label, notes,
//! and the session file's state.

use lilac_core::visual_prompt::PromptErrorLabel;

use crate::sessions::Change;
use crate::theme;
use crate::StudioApp;

/// The inspector; returns the edits made in it this frame.
pub fn inspector_ui(app: &mut StudioApp, ui: &mut egui::Ui) -> Vec<Change> {
    let mut changes = Vec::new();
    let blind = app.labelling_is_blind();
    let Some(cur) = &mut app.current else {
        return changes;
    };
    let ep = &cur.loaded.episode;
    ui.heading(&ep.id);
    ui.label(format!(
        "{}×{} px · {} · {} tracked points",
        ep.camera.width,
        ep.camera.height,
        if cur.loaded.scene.depth.is_some() {
            "depth"
        } else {
            "no depth"
        },
        ep.num_points()
    ));
    ui.separator();
    let label = ui.label("Instruction");
    let r = ui
        .add(
            egui::TextEdit::multiline(&mut cur.instruction)
                .desired_rows(2)
                .desired_width(f32::INFINITY),
        )
        .labelled_by(label.id);
    if r.lost_focus() {
        changes.push(Change::Instruction(cur.instruction.clone()));
    }
    ui.separator();
    ui.label("Visual prompt (arrow)");
    let ed = &mut cur.editor;
    match &ed.edited {
        Some(a) => ui.monospace(format!(
            "start ({:.1}, {:.1})  end ({:.1}, {:.1})  {:.1} px",
            a.start[0],
            a.start[1],
            a.end[0],
            a.end[1],
            a.length_px()
        )),
        None => ui.label("none"),
    };
    ui.label(match (&ed.mllm, ed.is_modified()) {
        (None, _) => "The MLLM drew no arrow.",
        (Some(_), false) => "As drawn by the MLLM.",
        (Some(_), true) => "Edited (MLLM arrow shown in orange).",
    });
    for w in crate::inspect::arrow_depth_warnings(cur.depth.as_deref(), ed.edited.as_ref()) {
        ui.colored_label(theme::NOTICE_ORANGE, w);
    }
    ui.horizontal_wrapped(|ui| {
        if ui
            .add_enabled(ed.is_modified(), egui::Button::new("Reset to MLLM"))
            .clicked()
        {
            changes.extend(ed.reset().map(Change::Arrow));
        }
        if ui
            .add_enabled(ed.can_undo(), egui::Button::new("Undo"))
            .clicked()
        {
            changes.extend(ed.undo().map(Change::Undo));
        }
        if ui
            .add_enabled(ed.can_redo(), egui::Button::new("Redo"))
            .clicked()
        {
            changes.extend(ed.redo().map(Change::Arrow));
        }
        ui.toggle_value(&mut app.state.image_view.draw_mode, "Draw new");
        if ui
            .add_enabled(ed.edited.is_some(), egui::Button::new("Remove"))
            .clicked()
        {
            changes.extend(ed.delete().map(Change::Arrow));
        }
    });
    ui.small("Drag the handles; arrow keys nudge the selected handle (Shift: 10 px, Tab: switch); Ctrl+Z / Ctrl+Shift+Z.");
    ui.separator();
    let label_title = ui.label("Prompt error label");
    let label_before = cur.label;
    egui::ComboBox::from_id_salt("error_label")
        .selected_text(cur.label.map_or("unlabelled", |l| l.as_str()))
        .show_ui(ui, |ui| {
            ui.selectable_value(&mut cur.label, None, "unlabelled");
            for l in PromptErrorLabel::ALL {
                ui.selectable_value(&mut cur.label, Some(l), l.as_str());
            }
        })
        .response
        .labelled_by(label_title.id);
    if cur.label != label_before {
        changes.push(Change::Label(cur.label));
    }
    if let Some(truth) = ep.visual_prompt_error.as_deref() {
        if ep.prompt_error_is_automatic() {
            ui.small(format!("Automatic pre-label (lilac prompt): {truth}"));
        } else if !blind {
            ui.small(format!("Recorded in the episode: {truth}"));
        }
    }
    let notes_label = ui.label("Notes");
    if ui
        .add(
            egui::TextEdit::multiline(&mut cur.notes)
                .desired_rows(3)
                .desired_width(f32::INFINITY),
        )
        .labelled_by(notes_label.id)
        .changed()
    {
        changes.push(Change::Notes(cur.notes.clone()));
    }
    ui.separator();
    ui.small(format!(
        "Session: {} ({} saves)",
        app.sessions.location(),
        app.sessions.saves
    ));
    if let Some(e) = &app.sessions.last_error {
        ui.colored_label(theme::ERROR_RED, e);
    }
    if !app.status.is_empty() {
        ui.small(&app.status);
    }
    changes
}
