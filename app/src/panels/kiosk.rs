//! The kiosk screen (a demo booth's touch screen): one line of text telling a stranger what to do,
//! the image with big handles beside the 3D view, and a scene carousel; no menus, file dialogs,
//! side panels or paths. The idle timer and the attract loop are in [`crate::kiosk`] and
//! `app/kiosk.rs`.

use egui::RichText;

use crate::flow_worker::FlowSlot;
use crate::kiosk::{instruction_line, KioskInput, KioskPhase};
use crate::StudioApp;

/// Size of the kiosk's text and buttons, in points.
const LINE_TEXT_PT: f32 = 24.0;
const BUTTON_PT: f32 = 56.0;

/// The whole kiosk frame.
pub fn kiosk_ui(app: &mut StudioApp, ui: &mut egui::Ui) {
    let ctx = ui.ctx().clone();
    // The frame's wall time and input: the idle timer and the attract loop run on wall time only.
    let (now_s, input, dt_s) =
        ctx.input(|i| (i.time, KioskInput::from_egui(i), i.stable_dt as f64));
    app.poll_flow();
    app.kiosk_tick(now_s, input);
    let Some(phase) = app.kiosk.as_ref().map(|k| k.phase) else {
        return;
    };
    let has_arrow = app
        .current
        .as_ref()
        .is_some_and(|c| c.editor.edited.is_some());

    egui::Panel::top("kiosk-line").show(ui, |ui| {
        ui.add_space(8.0);
        ui.vertical_centered(|ui| {
            ui.label(
                RichText::new(instruction_line(phase, has_arrow))
                    .size(LINE_TEXT_PT)
                    .strong(),
            );
        });
        ui.add_space(8.0);
    });
    egui::Panel::bottom("kiosk-scenes").show(ui, |ui| carousel_ui(app, ui));
    let changes = egui::CentralPanel::default()
        .show(ui, |ui| super::central::central_ui(app, ui))
        .inner;
    // Kiosk edits are not saved (the next visitor starts afresh), but they regenerate the flow.
    if !changes.is_empty() {
        app.request_flow(&[FlowSlot::Edited]);
    }
    if app.advance_playback(dt_s) {
        ctx.request_repaint();
    }
    let busy = app.flow.worker.as_ref().is_some_and(|w| w.busy());
    match phase {
        // On the web a queued prediction runs in the next frame: ask for it.
        _ if busy => ctx.request_repaint(),
        KioskPhase::Attract { .. } => ctx.request_repaint(),
        // A frame when the attract loop is due (and at least every second), whatever the input.
        KioskPhase::Visitor => {
            let wait_s = app
                .kiosk
                .as_ref()
                .map_or(1.0, |k| k.seconds_until_attract(now_s, input.held))
                .clamp(0.05, 1.0);
            ctx.request_repaint_after(std::time::Duration::from_secs_f64(wait_s));
        }
    }
}

/// Previous / next buttons, one numbered button per bundled scene and the scene's instruction.
fn carousel_ui(app: &mut StudioApp, ui: &mut egui::Ui) {
    let n = app.catalog.as_ref().map_or(0, |c| c.entries.len());
    let current = app.current.as_ref().map(|c| c.index);
    let mut pick = None;
    ui.add_space(6.0);
    if let Some(cur) = &app.current {
        ui.vertical_centered(|ui| {
            ui.label(RichText::new(format!("Task: {}", cur.instruction)).size(LINE_TEXT_PT * 0.75));
        });
    }
    ui.horizontal_wrapped(|ui| {
        let big = |text: String| egui::Button::new(RichText::new(text).size(LINE_TEXT_PT));
        if n > 0 {
            let i = current.unwrap_or(0);
            if ui
                .add_sized([BUTTON_PT * 2.5, BUTTON_PT], big("Previous".into()))
                .clicked()
            {
                pick = Some((i + n - 1) % n);
            }
            for s in 0..n {
                let b = big(format!("{}", s + 1)).selected(current == Some(s));
                if ui.add_sized([BUTTON_PT, BUTTON_PT], b).clicked() {
                    pick = Some(s);
                }
            }
            if ui
                .add_sized([BUTTON_PT * 2.5, BUTTON_PT], big("Next".into()))
                .clicked()
            {
                pick = Some((i + 1) % n);
            }
        }
    });
    ui.add_space(6.0);
    if let Some(s) = pick {
        app.kiosk_select(s);
    }
}
