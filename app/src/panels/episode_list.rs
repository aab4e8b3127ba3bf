//! The episode list (left panel): Prev / Next buttons and one row per episode of the open set,
//! with its split; clicking a row selects the episode.

use crate::StudioApp;

/// The list of the catalog's episodes; selects the one clicked.
pub fn episode_list_ui(app: &mut StudioApp, ui: &mut egui::Ui) {
    let Some(catalog) = &app.catalog else {
        ui.label("Nothing open. File → Open…");
        return;
    };
    let current = app.current.as_ref().map(|c| c.index);
    let mut chosen = None;
    ui.horizontal(|ui| {
        if ui.button("< Prev").clicked() {
            chosen = current.map(|i| i.saturating_sub(1));
        }
        if ui.button("Next >").clicked() {
            chosen = current.map(|i| (i + 1).min(catalog.entries.len().saturating_sub(1)));
        }
    });
    ui.label(format!("{} episodes", catalog.entries.len()));
    egui::ScrollArea::vertical().show_rows(ui, 18.0, catalog.entries.len(), |ui, range| {
        for i in range {
            let e = &catalog.entries[i];
            let text = if e.split.is_empty() {
                e.id.clone()
            } else {
                format!("{}  ({})", e.id, e.split)
            };
            if ui.selectable_label(current == Some(i), text).clicked() {
                chosen = Some(i);
            }
        }
    });
    if let Some(i) = chosen {
        if Some(i) != current {
            app.select(i);
        }
    }
}
