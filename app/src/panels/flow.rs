//! The flow panel (right): Generate, live regeneration while dragging, the model's name, and
//! per prediction (no arrow / MLLM arrow / edited arrow) a show toggle, its ADE against the
//! ground-truth tracks and its inference time.

use crate::flow_worker::FlowSlot;
use crate::theme;
use crate::StudioApp;

/// The flow panel.
pub fn flow_ui(app: &mut StudioApp, ui: &mut egui::Ui) {
    ui.label("Flow");
    let Some(worker) = &app.flow.worker else {
        ui.label("No flow predictor.");
        return;
    };
    let busy = worker.busy();
    let name = worker.name().to_string();
    ui.horizontal(|ui| {
        if ui
            .button("Generate")
            .on_hover_text("Regenerate the flow for the current arrows and instruction")
            .clicked()
        {
            app.request_flow(&FlowSlot::ALL);
        }
        ui.checkbox(&mut app.flow.live, "live while dragging");
        if busy {
            ui.spinner();
        }
    });
    ui.small(format!("model: {name}"));
    if app
        .current
        .as_ref()
        .is_some_and(|c| c.query_points.is_empty())
    {
        ui.colored_label(
            theme::NOTICE_ORANGE,
            "No query points (no tracks, box or arrow).",
        );
    }
    egui::Grid::new("flow_slots").num_columns(3).show(ui, |ui| {
        for slot in FlowSlot::ALL {
            let mut on = app.flow.show.get(&slot).copied().unwrap_or(false);
            let text = egui::RichText::new(slot.label()).color(theme::slot_color(slot));
            if ui.checkbox(&mut on, text).changed() {
                app.flow.show.insert(slot, on);
            }
            match app.slot_ade(slot) {
                Some(ade) => ui.monospace(format!("ADE {ade:6.2} px")),
                None => ui.label(""),
            };
            match app.flow.results.get(&slot) {
                Some(r) if app.state.show_timings => ui.small(format!("{:.1} ms", r.duration_ms)),
                _ => ui.label(""),
            };
            ui.end_row();
        }
    });
    for (slot, r) in &app.flow.results {
        if let Err(e) = &r.tracks {
            ui.colored_label(theme::NOTICE_ORANGE, format!("{}: {e}", slot.label()));
        }
    }
    if let Some(failure) = app.flow.worker.as_ref().and_then(|w| w.last_failure()) {
        ui.colored_label(theme::NOTICE_ORANGE, failure.to_string())
            .on_hover_text("The worker caught the failure and runs on; Generate tries again.");
    }
    if app
        .current
        .as_ref()
        .is_some_and(|c| !c.loaded.episode.tracks.is_empty())
    {
        ui.small("ADE against the episode's ground-truth tracks (δ = 1 px).");
    }
}
