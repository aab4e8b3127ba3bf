//! The MLLM arrow's suspicion (under "Ask MLLM"): the score the ranking gives it, scored by the app
//! from the flows it already has ([`crate::StudioApp::current_suspicion`]), its strongest reasons,
//! and the suggested correction (the no-arrow flow's own arrow) with a button to accept it — key S
//! in the labelling mode, remappable there. A line under it says what the arrow triage
//! ([`lilac_core::triage`]) would do with the arrow.

use crate::app::labelling::LabelAction;
use crate::theme;
use crate::StudioApp;

/// The arrow triage's decision for a suspicion `score`, in words.
pub fn triage_text(score: f64, has_arrow: bool) -> String {
    use lilac_core::triage::{TriageConfig, TriageDecision};
    let t = TriageConfig::CHOSEN;
    match t.decide(score, has_arrow) {
        TriageDecision::Dropped if !has_arrow => {
            "Triage: no arrow, flow from the instruction".into()
        }
        TriageDecision::Dropped => format!(
            "Triage: dropped (≥ {}), flow predicted without it",
            t.drop_above
        ),
        TriageDecision::Trusted => format!("Triage: trusted (≤ {}), followed", t.trust_below),
        TriageDecision::AsGiven => "Triage: kept as given (untrusted)".into(),
    }
}

/// The suspicion row; accepting the suggestion goes through [`StudioApp::accept_suggestion`].
pub fn suspicion_ui(app: &mut StudioApp, ui: &mut egui::Ui) {
    let Some(s) = app.current_suspicion() else {
        return;
    };
    let colour = if s.score >= 0.5 {
        theme::NOTICE_ORANGE
    } else {
        ui.visuals().text_color()
    };
    let reasons: Vec<String> = s.reasons.iter().map(|r| r.detail.clone()).collect();
    ui.colored_label(colour, format!("Suspicion {:.2}", s.score))
        .on_hover_text(if reasons.is_empty() {
            "nothing suspicious measured".to_string()
        } else {
            reasons.join("\n")
        });
    if let Some(first) = reasons.first() {
        ui.small(first);
    }
    let has_arrow = app.current.as_ref().and_then(|c| c.editor.mllm).is_some();
    ui.small(triage_text(s.score, has_arrow)).on_hover_text(
        "What the arrow triage (`lilac eval --triage chosen`, core/src/triage.rs) does with this \
         MLLM arrow at the thresholds chosen on val for the bundled model",
    );
    if let Some(a) = s.suggestion {
        let key = app.state.labelling.key_text(LabelAction::AcceptSuggestion);
        ui.horizontal(|ui| {
            ui.small(format!(
                "Suggested: ({:.0}, {:.0}) -> ({:.0}, {:.0})",
                a.start[0], a.start[1], a.end[0], a.end[1]
            ));
            let already = app.current.as_ref().and_then(|c| c.editor.edited) == Some(a);
            if ui
                .add_enabled(!already, egui::Button::new(format!("Accept [{key}]")))
                .on_hover_text("Make it the edited arrow (undoable); the flow regenerates")
                .clicked()
            {
                app.accept_suggestion();
            }
        });
    }
}
