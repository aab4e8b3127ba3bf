//! The flow panel (right): Generate, live regeneration while dragging, the arrow triage of the
//! MLLM's arrow, the model's name, and per prediction (no arrow / MLLM arrow / edited arrow) a show
//! toggle, its ADE against the ground-truth tracks, what the triage did and its inference time.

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
    if ui
        .checkbox(&mut app.state.triage_mllm, "triage the MLLM arrow")
        .on_hover_text(
            "Before the MLLM arrow's flow is predicted, score the arrow's suspicion: a likely wrong \
             arrow is dropped (the flow without it), a likely right one is trusted, the rest is \
             used as given (`lilac eval --triage chosen`, core/src/triage.rs). Costs two or three \
             predictions instead of one.",
        )
        .changed()
    {
        app.request_flow(&[FlowSlot::Mllm]);
    }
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
    egui::Grid::new("flow_slots").num_columns(4).show(ui, |ui| {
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
            match app.flow.results.get(&slot).and_then(|r| r.triage) {
                Some(d) => ui.small(triage_word(d)).on_hover_text(
                    "What the arrow triage did with the MLLM arrow before predicting its flow",
                ),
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

/// The triage's decision as the flow panel shows it.
pub fn triage_word(d: lilac_core::triage::TriageDecision) -> &'static str {
    use lilac_core::triage::TriageDecision;
    match d {
        TriageDecision::Dropped => "arrow dropped",
        TriageDecision::Trusted => "arrow trusted",
        TriageDecision::AsGiven => "arrow as given",
    }
}

#[cfg(test)]
mod tests {
    use egui_kittest::kittest::Queryable;
    use egui_kittest::Harness;
    use lilac_core::triage::TriageDecision;

    use super::*;
    use crate::app::PersistedState;
    use crate::flow_worker::FlowWorker;
    use crate::sessions::SessionStore;

    /// Steps until the flow worker is idle (at most ~60 s).
    fn wait_for_flow(h: &mut Harness<'_, StudioApp>) {
        for _ in 0..3000 {
            h.step();
            if !h.state().flow.worker.as_ref().is_some_and(|w| w.busy()) {
                h.step();
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        panic!("the flow worker did not finish");
    }

    /// The first bundled episode's MLLM arrow starts far outside its target box: with the triage on,
    /// the MLLM slot's flow is the flow without the arrow and the panel says the arrow was dropped.
    #[test]
    fn the_triage_checkbox_regenerates_the_mllm_flow_triaged() {
        let session =
            std::env::temp_dir().join(format!("lilac-flow-triage-{}.json", std::process::id()));
        let _ = std::fs::remove_file(&session);
        let mut app =
            StudioApp::with_state(PersistedState::default(), SessionStore::open(&session));
        let (predictor, _) = crate::app::default_predictor();
        app.flow.worker = Some(FlowWorker::new(predictor, || {}));
        app.open_bundled();
        assert!(app.errors.is_empty(), "{:?}", app.errors);
        let mut h = Harness::builder()
            .with_size(egui::vec2(320.0, 400.0))
            .build_ui_state(
                |ui, app: &mut StudioApp| {
                    app.poll_flow();
                    flow_ui(app, ui);
                },
                app,
            );
        wait_for_flow(&mut h);
        let untriaged = h.state().flow.results.get(&FlowSlot::Mllm).cloned();
        let untriaged = untriaged.expect("the MLLM slot's flow");
        assert_eq!(untriaged.triage, None);
        h.get_by_label("triage the MLLM arrow").click();
        h.step();
        assert!(h.state().state.triage_mllm);
        wait_for_flow(&mut h);
        let r = h.state().flow.results.get(&FlowSlot::Mllm).cloned();
        let r = r.expect("the triaged MLLM flow");
        assert_eq!(r.triage, Some(TriageDecision::Dropped));
        let no_arrow = h.state().flow.results.get(&FlowSlot::NoArrow).cloned();
        let no_arrow = no_arrow.expect("the no-arrow flow");
        assert_eq!(r.tracks, no_arrow.tracks);
        assert_ne!(r.tracks, untriaged.tracks);
        h.get_by_label("arrow dropped");
        let _ = std::fs::remove_file(&session);
    }
}
