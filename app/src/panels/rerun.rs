//! The Rerun window (File → Record to Rerun… / Stream to Rerun…): the `.rrd` file to write or the
//! viewer to send to, the recording in flight, and its outcome or error inline. The work is in
//! [`crate::app::rerun_record`].

use std::path::PathBuf;

use lilac_core::recording::{RecordTarget, DEFAULT_VIEWER_URL};

use crate::theme;
use crate::StudioApp;

/// The Rerun window, while [`crate::app::rerun_record::RerunRecorder::open`].
pub fn rerun_window_ui(app: &mut StudioApp, ctx: &egui::Context) {
    if !app.rerun.open {
        return;
    }
    let mut open = true;
    let mut start = None;
    egui::Window::new("Rerun")
        .collapsible(false)
        .open(&mut open)
        .show(ctx, |ui| {
            ui.label(
                "The episode, the flow and plan of the arrow in use, the robot, and the \
                 session's edits (timeline `edit`, each with its flow).",
            );
            ui.separator();
            ui.label("Record to Rerun: the .rrd file to write (created or replaced):");
            ui.horizontal(|ui| {
                let r = ui.add(
                    egui::TextEdit::singleline(&mut app.rerun.path)
                        .desired_width(360.0)
                        .hint_text("recordings/episode.rrd"),
                );
                let enter = r.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
                if ui.button("Record").clicked() || enter {
                    start = Some(RecordTarget::File(PathBuf::from(app.rerun.path.trim())));
                }
            });
            ui.small("Open it with `rerun FILE.rrd`.");
            ui.separator();
            ui.label("Stream to Rerun: a running viewer's address (start one with `rerun`):");
            ui.horizontal(|ui| {
                ui.add(
                    egui::TextEdit::singleline(&mut app.rerun.url)
                        .desired_width(360.0)
                        .hint_text(DEFAULT_VIEWER_URL),
                );
                if ui.button("Stream").clicked() {
                    start = Some(RecordTarget::Viewer {
                        url: app.rerun.url.trim().to_string(),
                    });
                }
            });
            ui.separator();
            if let Some(target) = app.rerun.busy() {
                ui.horizontal(|ui| {
                    ui.spinner();
                    ui.label(format!("recording to {target}…"));
                });
            }
            match &app.rerun.outcome {
                Some(Ok(line)) => {
                    ui.label(line.as_str());
                }
                Some(Err(e)) => {
                    ui.colored_label(theme::ERROR_RED, format!("Error: {e}"));
                }
                None => {}
            }
        });
    if let Some(target) = start {
        let repaint = ctx.clone();
        app.start_rerun(target, move || repaint.request_repaint());
    }
    if !open {
        app.rerun.open = false;
    }
}
