//! The central panel: the image view (episode image, target box, ground-truth and predicted
//! tracks, the editable arrow) beside the 3D view (point cloud, trajectories, robot), side by
//! side when the panel is wide, stacked when it is tall.

use crate::flow_worker::FlowSlot;
use crate::image_view::{image_view_ui, ImageOverlay, TrackOverlay};
use crate::sessions::Change;
use crate::theme;
use crate::StudioApp;

/// The image and 3D views; returns the arrow edits made in the image view this frame.
pub fn central_ui(app: &mut StudioApp, ui: &mut egui::Ui) -> Vec<Change> {
    let mut changes = Vec::new();
    let Some(cur) = &mut app.current else {
        ui.centered_and_justified(|ui| ui.label("Open a set or an episode: File → Open…"));
        return changes;
    };
    let rgb = &cur.loaded.scene.rgb;
    let size = [rgb.width(), rgb.height()];
    let max_side = ui.ctx().input(|i| i.max_texture_side);
    let texture = cur.texture.get_or_insert_with(|| {
        let (img, _) = crate::image_view::display_image(rgb, max_side);
        ui.ctx().load_texture(
            format!("episode-{}", cur.loaded.episode.id),
            img,
            egui::TextureOptions::NEAREST,
        )
    });
    let texture = texture.clone();
    let shown = texture.size();
    if shown[0] < size[0] as usize {
        ui.colored_label(
            theme::NOTICE_ORANGE,
            format!(
                "Image shown at {}x{} (the GPU's texture limit is {max_side} px); the model and the 3D view use the full {}x{}.",
                shown[0], shown[1], size[0], size[1]
            ),
        );
    }
    if cur
        .loaded
        .scene
        .depth
        .as_ref()
        .is_none_or(|d| d.valid_count() == 0)
    {
        ui.colored_label(
            theme::NOTICE_ORANGE,
            "No valid depth in this episode: image only (no point cloud, flow without 3D trajectory).",
        );
    }
    let gt = cur.loaded.episode.tracks.clone();
    let mut tracks = Vec::new();
    if app.state.show_ground_truth && !gt.is_empty() {
        tracks.push(TrackOverlay {
            tracks: &gt,
            color: theme::GROUND_TRUTH,
            dashed: true,
        });
    }
    let predicted: Vec<(FlowSlot, lilac_core::flow::Tracks)> = app
        .flow
        .results
        .iter()
        .filter(|(slot, _)| app.flow.show.get(slot).copied().unwrap_or(false))
        .filter_map(|(slot, r)| r.tracks.as_ref().ok().map(|t| (*slot, t.clone())))
        .collect();
    for (slot, t) in &predicted {
        tracks.push(TrackOverlay {
            tracks: t,
            color: theme::slot_color(*slot),
            dashed: false,
        });
    }
    let mut live_drag = false;
    let overlay = ImageOverlay {
        target_bbox: cur.loaded.episode.target_bbox,
        tracks,
        step: app.playback.step,
    };
    let avail = ui.available_size();
    let wide = avail.x >= avail.y * 0.9;
    let layout = if wide {
        egui::Layout::left_to_right(egui::Align::Min)
    } else {
        egui::Layout::top_down(egui::Align::Min)
    };
    let half = if wide {
        egui::vec2(avail.x / 2.0 - 4.0, avail.y)
    } else {
        egui::vec2(avail.x, avail.y / 2.0 - 4.0)
    };
    ui.with_layout(layout, |ui| {
        ui.allocate_ui(half, |ui| {
            let out = image_view_ui(
                ui,
                &texture,
                size,
                &mut app.state.image_view,
                &mut cur.editor,
                &overlay,
            );
            changes.extend(out.edit.map(Change::Arrow));
            live_drag = out.dragging;
            if let Some(px) = out.hover_px {
                app.status = crate::inspect::hover_readout(
                    cur.depth.as_deref(),
                    &cur.loaded.scene.camera,
                    px,
                );
            }
        });
        ui.allocate_ui(half, |ui| {
            let scene =
                crate::scene3d::build_view_scene(cur, app.playback.step, &app.state, &app.flow);
            crate::view3d::view3d_ui(ui, &mut app.state.camera, scene);
        });
    });
    if live_drag && app.flow.live {
        app.request_flow(&[FlowSlot::Edited]);
    }
    changes
}
