//! "Ask MLLM": the button (shortcut M), the spinner while waiting, the answer or the error inline,
//! the pre-label to confirm; and the settings window that picks the endpoint. The logic is in
//! [`crate::app::ask`].

use lilac_core::mllm::{CoordConvention, EndpointConfig};

use crate::app::ask::AskStatus;
use crate::sessions::Change;
use crate::theme;
use crate::StudioApp;

/// The ask row of the inspector; returns the confirmation of a pre-label when one is clicked.
pub fn ask_ui(app: &mut StudioApp, ui: &mut egui::Ui) -> Vec<Change> {
    let mut changes = Vec::new();
    let has_episode = app.current.is_some();
    ui.horizontal(|ui| {
        let waiting = app.ask.is_waiting();
        let source = if app.state.ask.use_endpoint {
            format!(
                "{} at {}",
                app.state.ask.endpoint.model, app.state.ask.endpoint.url
            )
        } else {
            "the offline proposer (the bundled flow model, no arrow)".to_string()
        };
        let r = ui
            .add_enabled(has_episode && !waiting, egui::Button::new("Ask MLLM (M)"))
            .on_hover_text(format!("Ask {source} for this episode's arrow"));
        if r.clicked() {
            let ctx = ui.ctx().clone();
            app.ask_mllm(&ctx);
        }
        if ui
            .button("Settings…")
            .on_hover_text("Which MLLM to ask")
            .clicked()
        {
            app.ask.show_settings = !app.ask.show_settings;
        }
        if let Some(s) = app.ask.waiting_s() {
            ui.spinner();
            ui.label(format!("{s:.1} s"));
            if ui.small_button("Cancel").clicked() {
                app.ask.cancel();
            }
        }
    });
    match &app.ask.status {
        AskStatus::Idle | AskStatus::Waiting => {}
        AskStatus::Answered { message, answer_ms } => {
            ui.label(format!(
                "{message} (answer {answer_ms:.0} ms; regenerating the flow…)"
            ));
        }
        AskStatus::Done {
            message,
            answer_ms,
            flow_ms,
        } => {
            ui.label(format!(
                "{message} (answer {answer_ms:.0} ms, flow regenerated at {flow_ms:.0} ms)"
            ));
        }
        AskStatus::Failed(e) => {
            ui.colored_label(theme::ERROR_RED, e);
        }
    }
    if let Some(l) = app.ask.pre_label {
        ui.horizontal(|ui| {
            ui.label(format!("Pre-label: {}", l.as_str()));
            if ui.small_button("Confirm").clicked() {
                if let Some(cur) = &mut app.current {
                    cur.label = Some(l);
                }
                changes.push(Change::Label(Some(l)));
                app.ask.pre_label = None;
            }
            if ui.small_button("Dismiss").clicked() {
                app.ask.pre_label = None;
            }
        });
    }
    changes
}

/// The settings window (the Settings… button beside "Ask MLLM").
pub fn ask_settings_ui(app: &mut StudioApp, ctx: &egui::Context) {
    let mut open = app.ask.show_settings;
    egui::Window::new("Ask MLLM: settings")
        .open(&mut open)
        .resizable(false)
        .show(ctx, |ui| {
            let s = &mut app.state.ask;
            ui.radio_value(
                &mut s.use_endpoint,
                false,
                "Offline proposer (bundled flow model, no network)",
            );
            ui.radio_value(&mut s.use_endpoint, true, "OpenAI-compatible endpoint");
            ui.add_enabled_ui(s.use_endpoint, |ui| {
                if !app.ask.named.is_empty() {
                    ui.horizontal(|ui| {
                        ui.label("From lilac.toml:");
                        for (name, ep) in &app.ask.named {
                            if ui.button(name).clicked() {
                                s.endpoint = ep.clone();
                            }
                        }
                    });
                }
                if let Some(e) = &app.ask.config_error {
                    ui.colored_label(theme::ERROR_RED, format!("lilac.toml: {e}"));
                }
                endpoint_fields_ui(ui, &mut s.endpoint, &mut app.ask.api_key);
                if let Err(e) = s.endpoint.check("this endpoint") {
                    ui.colored_label(theme::ERROR_RED, e.to_string());
                }
                let where_cached = match &app.ask.cache_dir {
                    Some(dir) => format!("in {} and in memory", dir.display()),
                    None => "in memory while the app runs".to_string(),
                };
                ui.checkbox(&mut s.use_cache, "Answer from the cache")
                    .on_hover_text(format!(
                    "the same image, instruction, model and prompt answered before is not asked \
                     again (answers are kept {where_cached}); off: always ask the endpoint"
                ));
            });
        });
    app.ask.show_settings = open;
}

fn endpoint_fields_ui(ui: &mut egui::Ui, ep: &mut EndpointConfig, api_key: &mut String) {
    egui::Grid::new("ask-endpoint")
        .num_columns(2)
        .show(ui, |ui| {
            ui.label("URL");
            ui.add(egui::TextEdit::singleline(&mut ep.url).desired_width(300.0));
            ui.end_row();
            ui.label("Model");
            ui.text_edit_singleline(&mut ep.model);
            ui.end_row();
            ui.label("Coordinates");
            egui::ComboBox::from_id_salt("ask-coords")
                .selected_text(ep.coords.as_str())
                .show_ui(ui, |ui| {
                    for c in [
                        CoordConvention::Pixels,
                        CoordConvention::Normalized,
                        CoordConvention::Normalized1000,
                    ] {
                        ui.selectable_value(&mut ep.coords, c, c.as_str());
                    }
                });
            ui.end_row();
            ui.label("JSON schema");
            ui.checkbox(&mut ep.json_schema, "the server honours response_format");
            ui.end_row();
            ui.label("Timeout");
            ui.add(
                egui::DragValue::new(&mut ep.timeout_ms)
                    .range(100..=600_000)
                    .suffix(" ms"),
            );
            ui.end_row();
            ui.label("Retries");
            ui.add(egui::DragValue::new(&mut ep.retries).range(0..=10));
            ui.end_row();
            ui.label("API key");
            ui.add(
                egui::TextEdit::singleline(api_key)
                    .password(true)
                    .hint_text("kept in memory only, never saved"),
            );
            ui.end_row();
            #[cfg(not(target_arch = "wasm32"))]
            {
                ui.label("or key from env");
                let mut var = ep.api_key_env.clone().unwrap_or_default();
                if ui
                    .add(egui::TextEdit::singleline(&mut var).hint_text("e.g. OPENAI_API_KEY"))
                    .changed()
                {
                    ep.api_key_env = (!var.trim().is_empty()).then(|| var.trim().to_string());
                }
                ui.end_row();
            }
        });
}
