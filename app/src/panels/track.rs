//! The selected track (right): the track picked by a click in the image view or the 3D view,
//! highlighted in both; per step its 2D position (pixels) and 3D position (metres, the image's
//! camera frame) in the prediction the robot follows. Esc or a click on empty space clears it.

use crate::flow_worker::FlowSlot;
use crate::theme;
use crate::StudioApp;

/// One row of the list: step, pixel, 3D point (`None` where the step has no 3D point).
pub type TrackRow = (usize, [f64; 2], Option<[f64; 3]>);

/// Which prediction's positions the list shows: the robot's slot, else the first shown slot with
/// tracks.
pub fn listed_slot(app: &StudioApp) -> Option<FlowSlot> {
    let has_tracks = |s: &FlowSlot| app.flow.results.get(s).is_some_and(|r| r.tracks.is_ok());
    std::iter::once(app.flow.robot_slot)
        .chain(
            FlowSlot::ALL
                .into_iter()
                .filter(|s| app.flow.show.get(s).copied().unwrap_or(false)),
        )
        .find(has_tracks)
}

/// The per-step positions of track `n` in `slot`'s prediction.
pub fn track_rows(app: &StudioApp, slot: FlowSlot, n: usize) -> Vec<TrackRow> {
    let Some(r) = app.flow.results.get(&slot) else {
        return Vec::new();
    };
    let Ok(tracks) = &r.tracks else {
        return Vec::new();
    };
    let points_3d = match &r.trajectory {
        Some(Ok(t)) => Some(&t.points_in_camera),
        _ => None,
    };
    tracks
        .iter()
        .enumerate()
        .filter_map(|(t, step)| {
            let px = *step.get(n)?;
            let p3 = points_3d.and_then(|p| p.get(t)?.get(n).copied().flatten());
            Some((t, px, p3))
        })
        .collect()
}

/// The selected-track panel; nothing when no track is selected.
pub fn track_ui(app: &mut StudioApp, ui: &mut egui::Ui) {
    let Some(n) = app.current.as_ref().and_then(|c| c.selected_track) else {
        return;
    };
    ui.separator();
    ui.horizontal(|ui| {
        ui.label(egui::RichText::new(format!("Track {n}")).color(theme::SELECTED_TRACK));
        if ui.small_button("Clear").on_hover_text("Esc").clicked() {
            if let Some(c) = &mut app.current {
                c.selected_track = None;
            }
        }
    });
    let Some(slot) = listed_slot(app) else {
        ui.label("No prediction yet.");
        return;
    };
    ui.small(format!(
        "{} prediction; 3D in the camera frame",
        slot.label()
    ));
    let rows = track_rows(app, slot, n);
    egui::Grid::new("selected_track")
        .num_columns(3)
        .striped(true)
        .show(ui, |ui| {
            ui.small("step");
            ui.small("pixel (px)");
            ui.small("camera (m)");
            ui.end_row();
            for (t, px, p3) in rows {
                let current = t == app.playback.step;
                let text = |s: String| {
                    let r = egui::RichText::new(s).monospace().size(10.5);
                    if current {
                        r.strong()
                    } else {
                        r
                    }
                };
                ui.label(text(format!("{t}")));
                ui.label(text(format!("{:7.1} {:7.1}", px[0], px[1])));
                ui.label(text(match p3 {
                    Some(p) => format!("{:6.3} {:6.3} {:6.3}", p[0], p[1], p[2]),
                    None => "no 3D point".into(),
                }));
                ui.end_row();
            }
        });
}
