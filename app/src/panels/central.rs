//! The central panel: the image view (episode image, target box, ground-truth and predicted
//! tracks, the editable arrow) beside the 3D view (point cloud, trajectories, robot), side by
//! side when the panel is wide, stacked when it is tall.
//!
//! Linked inspection: hovering the image shows the pixel, its depth and 3D point; hovering the 3D
//! view shows the cloud point under the cursor, its pixel and depth, and marks that pixel in the
//! image. A click on a track in either view selects it in both (see [`crate::panels::track`]);
//! a click on empty space clears it.

use crate::flow_worker::FlowSlot;
use crate::image_view::{image_view_ui, ImageOverlay, TrackOverlay};
use crate::sessions::Change;
use crate::theme;
use crate::StudioApp;

/// The image and 3D views; returns the arrow and box edits made in the image view this frame.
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
        .is_none_or(|d| !d.has_valid())
    {
        ui.colored_label(
            theme::NOTICE_ORANGE,
            "No valid depth in this episode: image only (no point cloud, flow without 3D trajectory).",
        );
    }
    if let Some(w) = &cur.query_warning {
        ui.colored_label(theme::NOTICE_ORANGE, w);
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
        tracks,
        step: app.playback.step,
        selected_track: cur.selected_track,
        marker_px: cur.cloud_hover_px,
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
            if let Some(pick) = out.clicked_track {
                cur.selected_track = pick;
            }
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
            let response = crate::view3d::view3d_ui(ui, &mut app.state.camera, scene);
            app.view3d_rect = Some(response.rect);
            let projector = crate::pick::ScreenProjector::new(&app.state.camera, response.rect);
            cur.cloud_hover_px = None;
            let cloud_shown = app.state.show_point_cloud && !cur.cloud.is_empty();
            if let Some(p) = response
                .hover_pos()
                .filter(|_| cloud_shown && !response.dragged())
            {
                if let Some(i) =
                    crate::pick::pick_cloud_point(&projector, &cur.cloud, p, CLOUD_PICK_RADIUS)
                {
                    let q = cur.cloud.positions_in_camera[i];
                    let camera = &cur.loaded.scene.camera;
                    app.status = crate::inspect::cloud_point_readout(camera, q);
                    cur.cloud_hover_px = camera.project([q[0] as f64, q[1] as f64, q[2] as f64]);
                    if let Some((s, _)) = projector.to_screen(q) {
                        let painter = ui.painter();
                        let rim = egui::Stroke::new(3.5, theme::HOVER_MARKER_RIM);
                        painter.circle_stroke(s, 5.0, rim);
                        painter.circle_stroke(s, 5.0, egui::Stroke::new(1.5, theme::HOVER_MARKER));
                    }
                }
            }
            if response.clicked_by(egui::PointerButton::Primary) {
                if let Some(p) = response.interact_pointer_pos() {
                    cur.selected_track = pick_track_3d(&app.flow, &projector, p);
                }
            }
        });
    });
    if live_drag && app.flow.live {
        app.request_flow(&[FlowSlot::Edited]);
    }
    changes
}

/// How near (screen points) the cursor must be to a cloud point to pick it.
pub const CLOUD_PICK_RADIUS: f32 = 5.0;

/// The track whose 3D polyline (of any shown prediction with a trajectory) passes nearest `p`.
fn pick_track_3d(
    flow: &crate::app::FlowPanel,
    projector: &crate::pick::ScreenProjector,
    p: egui::Pos2,
) -> Option<usize> {
    flow.results
        .iter()
        .filter(|(slot, _)| flow.show.get(slot).copied().unwrap_or(false))
        .filter_map(|(_, r)| match &r.trajectory {
            Some(Ok(t)) => Some(t),
            _ => None,
        })
        .filter_map(|t| {
            let lines = crate::pick::track_polylines_3d(projector, &t.points_in_camera);
            crate::pick::nearest_polyline(&lines, p, crate::image_view::TRACK_PICK_RADIUS)
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(n, _)| n)
}

#[cfg(test)]
mod tests {
    use egui_kittest::Harness;

    use super::*;
    use crate::app::PersistedState;
    use crate::flow_worker::FlowWorker;
    use crate::sessions::SessionStore;

    /// The bundled scene in the image and 3D views, with the frame loop's polling and recording.
    fn harness(session: &std::path::Path) -> Harness<'static, StudioApp> {
        let _ = std::fs::remove_file(session);
        let mut app = StudioApp::with_state(PersistedState::default(), SessionStore::open(session));
        let (predictor, _) = crate::app::default_predictor();
        app.flow.worker = Some(FlowWorker::new(predictor, || {}));
        app.open_bundled();
        assert!(app.errors.is_empty(), "{:?}", app.errors);
        Harness::builder()
            .with_size(egui::vec2(900.0, 420.0))
            .build_ui_state(
                |ui, app: &mut StudioApp| {
                    app.poll_flow();
                    let mut changes = crate::panels::shortcuts::shortcuts(app, &ui.ctx().clone());
                    changes.extend(central_ui(app, ui));
                    app.record(changes);
                },
                app,
            )
    }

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

    /// Presses at `from`, moves to `to` in a few steps and releases there.
    fn drag(h: &mut Harness<'_, StudioApp>, from: egui::Pos2, to: egui::Pos2) {
        h.hover_at(from);
        h.step();
        h.drag_at(from);
        h.step();
        for k in 1..=4 {
            h.hover_at(from + (to - from) * (k as f32 / 4.0));
            h.step();
        }
        h.drop_at(to);
        h.step();
    }

    /// A finger that rests on the end handle for over a second (five frames of 0.25 s) and then
    /// moves a few pixels per frame drags it: no long press cancels the drag.
    #[test]
    fn a_finger_that_rests_on_a_handle_before_it_moves_still_drags_it() {
        let session =
            std::env::temp_dir().join(format!("lilac-touch-rest-{}.json", std::process::id()));
        let mut h = harness(&session);
        crate::app::touch_friendly_input(&h.ctx);
        wait_for_flow(&mut h);
        let cur = h.state().current.as_ref().expect("the bundled scene");
        let old_end = cur.editor.edited.expect("an arrow").end;
        let handles = h
            .state()
            .state
            .image_view
            .handles_on_screen
            .expect("the handles are drawn");
        let from = egui::pos2(handles[1][0], handles[1][1]);
        // A finger as eframe's web runner reports it: a touch event and the pointer event it maps to.
        let finger = |h: &mut Harness<'_, StudioApp>, phase, pos| {
            h.event(egui::Event::Touch {
                device_id: egui::TouchDeviceId(1),
                id: egui::TouchId(1),
                phase,
                pos,
                force: None,
            });
            h.event(match phase {
                egui::TouchPhase::Move => egui::Event::PointerMoved(pos),
                _ => egui::Event::PointerButton {
                    pos,
                    button: egui::PointerButton::Primary,
                    pressed: phase == egui::TouchPhase::Start,
                    modifiers: Default::default(),
                },
            });
        };
        finger(&mut h, egui::TouchPhase::Start, from);
        for _ in 0..5 {
            h.step();
        }
        let mut to = from;
        for _ in 0..6 {
            to += egui::vec2(-4.0, 3.0);
            finger(&mut h, egui::TouchPhase::Move, to);
            h.step();
        }
        finger(&mut h, egui::TouchPhase::End, to);
        h.step();
        h.step();
        let cur = h.state().current.as_ref().expect("still open");
        let new_end = cur.editor.edited.expect("an arrow").end;
        let moved_px =
            ((new_end[0] - old_end[0]).powi(2) + (new_end[1] - old_end[1]).powi(2)).sqrt();
        assert!(
            moved_px > 5.0 && new_end[0] < old_end[0] && new_end[1] > old_end[1],
            "the end handle did not follow the finger: {old_end:?} -> {new_end:?}"
        );
        let _ = std::fs::remove_file(&session);
    }

    #[test]
    fn dragging_a_box_corner_resamples_the_query_points_and_regenerates_the_flow() {
        let session =
            std::env::temp_dir().join(format!("lilac-box-drag-{}.json", std::process::id()));
        let mut h = harness(&session);
        wait_for_flow(&mut h);
        let cur = h.state().current.as_ref().expect("the bundled scene");
        let old_box = cur.editor.bbox.expect("the bundled scene has a target box");
        let old_points = cur.query_points.clone();
        let generation = h.state().flow.generation;
        let on_screen = h
            .state()
            .state
            .image_view
            .box_on_screen
            .expect("the box is drawn");
        // The top-left corner handle, dragged up and left.
        let corner = egui::pos2(on_screen[0], on_screen[1]);
        drag(&mut h, corner, corner + egui::vec2(-25.0, -15.0));
        let cur = h.state().current.as_ref().expect("still open");
        let b = cur.editor.bbox.expect("a box");
        assert!(
            b[0] < old_box[0] - 5.0 && b[1] < old_box[1] - 5.0,
            "{old_box:?} -> {b:?}"
        );
        assert_eq!(
            (b[2], b[3]),
            (old_box[2], old_box[3]),
            "the opposite corner stays"
        );
        assert!(cur.query_warning.is_none(), "{:?}", cur.query_warning);
        assert_eq!(cur.query_points.len(), old_points.len(), "N stays");
        assert_ne!(cur.query_points, old_points);
        let depth = cur.depth.clone().expect("the bundled scene has depth");
        for p in &cur.query_points {
            assert!(
                (b[0]..=b[2]).contains(&p[0]) && (b[1]..=b[3]).contains(&p[1]),
                "{p:?}"
            );
            assert!(
                depth.get(p[0] as i64, p[1] as i64).is_some(),
                "{p:?} on invalid depth"
            );
        }
        let points = cur.query_points.clone();
        assert!(
            h.state().flow.generation > generation,
            "no flow was requested"
        );
        wait_for_flow(&mut h);
        for (slot, r) in &h.state().flow.results {
            assert!(r.generation > generation, "{slot:?} not regenerated");
            let tracks = r.tracks.as_ref().expect("a prediction");
            assert_eq!(tracks[0], points, "{slot:?} predicted from the old points");
        }
        // Saved in the session, and one undo step (Ctrl+Z) puts the box and the points back.
        let saved = lilac_core::session::Session::load(&session).expect("saved");
        assert_eq!(saved.episodes[0].edited_bbox, Some(b));
        h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
        h.step();
        let cur = h.state().current.as_ref().expect("still open");
        assert_eq!(cur.editor.bbox, Some(old_box));
        assert_eq!(cur.query_points, old_points);
        let _ = std::fs::remove_file(&session);
    }

    /// A primary click (press and release without moving) at `p`.
    fn click(h: &mut Harness<'_, StudioApp>, p: egui::Pos2) {
        h.hover_at(p);
        h.step();
        h.drag_at(p);
        h.step();
        h.event(egui::Event::PointerButton {
            pos: p,
            button: egui::PointerButton::Primary,
            pressed: false,
            modifiers: egui::Modifiers::NONE,
        });
        h.step();
    }

    /// Of `lines` (screen polylines per track), the track and point of it farthest from every
    /// other track's polyline, so a click there picks that track alone.
    fn isolated_point(lines: &[Vec<egui::Pos2>]) -> (usize, egui::Pos2) {
        let mut best = (0, egui::Pos2::ZERO, -1.0f32);
        for (n, pts) in lines.iter().enumerate() {
            for p in pts {
                let others: Vec<Vec<egui::Pos2>> = lines
                    .iter()
                    .enumerate()
                    .map(|(i, l)| if i == n { Vec::new() } else { l.clone() })
                    .collect();
                let d = crate::pick::nearest_polyline(&others, *p, f32::INFINITY)
                    .map_or(f32::INFINITY, |(_, d)| d);
                if d > best.2 {
                    best = (n, *p, d);
                }
            }
        }
        assert!(best.2 > 1.0, "no track apart from the others");
        (best.0, best.1)
    }

    #[test]
    fn a_track_clicked_in_either_view_is_selected_in_both() {
        let session =
            std::env::temp_dir().join(format!("lilac-track-select-{}.json", std::process::id()));
        let mut h = harness(&session);
        // Only the edited arrow's prediction, so one set of polylines per view.
        for slot in FlowSlot::ALL {
            h.state_mut()
                .flow
                .show
                .insert(slot, slot == FlowSlot::Edited);
        }
        h.state_mut().state.show_ground_truth = false;
        wait_for_flow(&mut h);
        let app = h.state();
        let r = &app.flow.results[&FlowSlot::Edited];
        let tracks = r.tracks.clone().expect("a prediction");
        let traj = match &r.trajectory {
            Some(Ok(t)) => t.clone(),
            other => panic!("no trajectory: {other:?}"),
        };

        // In the image view.
        let m = app
            .state
            .image_view
            .mapping
            .expect("the image view was drawn");
        let lines_2d: Vec<Vec<egui::Pos2>> = (0..tracks[0].len())
            .map(|n| tracks.iter().map(|step| m.to_screen(step[n])).collect())
            .collect();
        let (n, p) = isolated_point(&lines_2d);
        click(&mut h, p);
        let app = h.state();
        let cur = app.current.as_ref().expect("open");
        assert_eq!(
            cur.selected_track,
            Some(n),
            "the image click did not select track {n}"
        );
        let scene = crate::scene3d::build_view_scene(cur, app.playback.step, &app.state, &app.flow);
        let highlight = crate::scene3d::selected_track_line(&traj.points_in_camera, n)
            .expect("track with 3D points");
        assert!(
            scene.lines.contains(&highlight),
            "the 3D view does not highlight track {n}"
        );
        let rows = crate::panels::track::track_rows(app, FlowSlot::Edited, n);
        assert_eq!(rows.len(), tracks.len(), "one row per step");
        assert_eq!(rows[0].1, tracks[0][n]);
        assert_eq!(rows[0].2, traj.points_in_camera[0][n]);

        // In the 3D view: another track.
        let rect = app.view3d_rect.expect("the 3D view was drawn");
        let projector = crate::pick::ScreenProjector::new(&app.state.camera, rect);
        let lines_3d = crate::pick::track_polylines_3d(&projector, &traj.points_in_camera);
        let (k, q) = isolated_point(&lines_3d);
        click(&mut h, q);
        assert_eq!(
            h.state().current.as_ref().and_then(|c| c.selected_track),
            Some(k),
            "the 3D click did not select track {k}"
        );
        // Esc clears; so does a click on empty space in the image view (its top-left corner).
        h.key_press(egui::Key::Escape);
        h.step();
        assert_eq!(
            h.state().current.as_ref().and_then(|c| c.selected_track),
            None
        );
        click(&mut h, q);
        assert!(h
            .state()
            .current
            .as_ref()
            .and_then(|c| c.selected_track)
            .is_some());
        click(&mut h, m.to_screen([0.0, 0.0]));
        assert_eq!(
            h.state().current.as_ref().and_then(|c| c.selected_track),
            None
        );
        let _ = std::fs::remove_file(&session);
    }
}
