//! The menu bar: File (open, save the session as, Record / Stream to Rerun, bundled scenes, quit)
//! and View (what the views show, resetting the image zoom and the 3D camera), and the open source's
//! label.

use crate::StudioApp;

/// The menu bar across the top of the window.
pub fn menu_ui(app: &mut StudioApp, ui: &mut egui::Ui) {
    egui::MenuBar::new().ui(ui, |ui| {
        ui.menu_button("File", |ui| {
            if ui.button("Open…").clicked() {
                app.open_dialog = Some(
                    app.state
                        .last_path
                        .as_ref()
                        .map(|p| p.display().to_string())
                        .unwrap_or_default(),
                );
                ui.close();
            }
            #[cfg(target_arch = "wasm32")]
            {
                if ui.button("Open your image… (or drop it here)").clicked() {
                    if let Err(e) = crate::web_files::pick_files() {
                        app.errors.push(format!("cannot open the file picker: {e}"));
                    }
                    ui.close();
                }
                if ui.button("Download session").clicked() {
                    app.download_session();
                    ui.close();
                }
            }
            #[cfg(not(target_arch = "wasm32"))]
            if ui.button("Save session as…").clicked() {
                app.save_as_dialog = Some(app.sessions.location());
                ui.close();
            }
            #[cfg(all(feature = "rerun", not(target_arch = "wasm32")))]
            {
                let record = ui.button("Record to Rerun…").on_hover_text(
                    "The episode, flow, plan, robot and edit history as an .rrd file",
                );
                let stream = ui
                    .button("Stream to Rerun…")
                    .on_hover_text("The same, sent to a running Rerun viewer");
                if record.clicked() || stream.clicked() {
                    app.open_rerun_window();
                    ui.close();
                }
            }
            if ui.button("Open bundled default scenes").clicked() {
                app.open_bundled();
                ui.close();
            }
            #[cfg(not(target_arch = "wasm32"))]
            if ui.button("Quit").clicked() {
                ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
            }
        });
        ui.menu_button("View", |ui| {
            ui.checkbox(&mut app.state.show_ground_truth, "Ground-truth tracks");
            ui.checkbox(&mut app.state.show_point_cloud, "Point cloud");
            ui.checkbox(&mut app.state.show_robot, "Robot");
            ui.checkbox(&mut app.state.show_timings, "Timings");
            ui.checkbox(&mut app.state.show_joint_panel, "Joint panel");
            ui.horizontal(|ui| {
                ui.label("Ghost trail: every");
                ui.add(egui::DragValue::new(&mut app.state.ghost_every).range(0..=8));
                ui.label("steps (0 = off)");
            });
            let mut labelling = app.labelling.enabled;
            if ui.checkbox(&mut labelling, "Labelling mode").changed() {
                app.set_labelling(labelling);
            }
            ui.checkbox(&mut app.labelling.show_stats, "Label statistics");
            if ui.button("Reset image zoom").clicked() {
                app.state.image_view.zoom = 1.0;
                app.state.image_view.pan = [0.0, 0.0];
            }
            if ui.button("Reset 3D camera").clicked() {
                app.state.camera = crate::render::OrbitCamera::default();
            }
        });
        ui.separator();
        if let Some(c) = &app.catalog {
            ui.label(egui::RichText::new(c.label()).weak());
        }
    });
}
