//! The step bar (bottom panel): Play / Pause, the step slider and the playback rate.

use crate::StudioApp;

/// Play / Pause, the step slider and the steps-per-second slider; advances playback while playing.
pub fn step_bar_ui(app: &mut StudioApp, ui: &mut egui::Ui) {
    let h = app.horizon();
    ui.horizontal(|ui| {
        let label = if app.playback.playing {
            "Pause"
        } else {
            "Play"
        };
        if ui.button(label).clicked() {
            app.playback.playing = !app.playback.playing;
        }
        let mut step = app.playback.step.min(h - 1);
        ui.add(egui::Slider::new(&mut step, 0..=h - 1).text("step"));
        if step != app.playback.step {
            app.playback.step = step;
            app.playback.playing = false;
        }
        ui.add(egui::Slider::new(&mut app.state.play_rate_hz, 0.5..=12.0).text("steps/s"));
    });
    let dt_s = ui.input(|i| i.stable_dt as f64);
    if app.advance_playback(dt_s) {
        ui.ctx().request_repaint();
    }
}
