//! Headless snapshot tests through egui_kittest's wgpu renderer (lavapipe on CI).
//! Update the PNGs under `tests/snapshots` with `UPDATE_SNAPSHOTS=1 scripts/test.sh`.

use std::sync::Arc;

use egui_kittest::kittest::Queryable;
use egui_kittest::{Harness, SnapshotOptions};
use lilac_core::geometry::PointCloud;
use lilac_core::visual_prompt::Arrow;
use lilac_studio::editor::ArrowEditor;
use lilac_studio::image_view::{image_view_ui, ImageOverlay, ImageViewState, TrackOverlay};
use lilac_studio::render::{OrbitCamera, ViewScene};

fn options() -> SnapshotOptions {
    SnapshotOptions::new()
        .output_path(concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/snapshots"))
        .threshold(2.0)
        .max_failed_pixels(400)
}

/// A 96×64 test card: a gradient with a dark "object" square.
fn test_card() -> egui::ColorImage {
    let (w, h) = (96usize, 64usize);
    let mut px = Vec::with_capacity(w * h * 3);
    for y in 0..h {
        for x in 0..w {
            let obj = (20..36).contains(&x) && (24..40).contains(&y);
            let (r, g, b) = if obj {
                (40, 40, 200)
            } else {
                ((x * 2) as u8 + 60, (y * 3) as u8 + 50, 90)
            };
            px.extend_from_slice(&[r, g, b]);
        }
    }
    egui::ColorImage::from_rgb([w, h], &px)
}

#[test]
fn image_view_with_arrow_and_tracks() {
    let tracks: lilac_core::flow::Tracks = (0..8)
        .map(|t| {
            (0..4)
                .map(|n| {
                    [
                        22.0 + 4.0 * n as f64 + 6.0 * t as f64,
                        30.0 - 1.5 * t as f64,
                    ]
                })
                .collect()
        })
        .collect();
    let mut editor = ArrowEditor::new(Some(Arrow::new([28.0, 32.0], [70.0, 20.0])), None);
    editor.nudge(lilac_studio::editor::Handle::End, [6.0, 4.0]);
    editor.bbox = Some([20.0, 24.0, 35.0, 39.0]);
    let mut state = ImageViewState::default();
    let mut texture = None;
    let mut harness = Harness::builder()
        .with_size(egui::vec2(480.0, 320.0))
        .wgpu()
        .build_ui(|ui| {
            let tex = texture
                .get_or_insert_with(|| {
                    ui.ctx()
                        .load_texture("card", test_card(), egui::TextureOptions::NEAREST)
                })
                .clone();
            let overlay = ImageOverlay {
                tracks: vec![TrackOverlay {
                    tracks: &tracks,
                    color: egui::Color32::from_rgb(60, 160, 255),
                    dashed: false,
                }],
                step: 3,
                selected_track: None,
                marker_px: None,
            };
            image_view_ui(ui, &tex, [96, 64], &mut state, &mut editor, &overlay);
        });
    harness.run();
    harness.snapshot_options("image_view_arrow", &options());
}

/// A tilted, coloured plane of points 1–2 m in front of the camera.
fn plane_cloud(w: usize, h: usize) -> PointCloud {
    let mut c = PointCloud::default();
    for y in 0..h {
        for x in 0..w {
            let u = x as f32 / w as f32 - 0.5;
            let v = y as f32 / h as f32 - 0.5;
            c.positions_in_camera
                .push([u * 1.2, v * 0.9, 1.5 + v * 0.6]);
            c.colors
                .push([(x * 255 / w) as u8, (y * 255 / h) as u8, 160]);
        }
    }
    c
}

#[test]
fn view3d_point_cloud() {
    let cloud = Arc::new(plane_cloud(160, 120));
    let camera_model = lilac_core::PinholeCamera::centred(160, 120, 140.0);
    let mut camera = OrbitCamera::default();
    let render_state = egui_kittest::wgpu::create_render_state(
        egui_kittest::wgpu::default_wgpu_setup(),
        egui_wgpu::RendererOptions::PREDICTABLE,
    );
    lilac_studio::render::install(&render_state);
    let renderer = egui_kittest::wgpu::WgpuTestRenderer::from_render_state(render_state);
    let mut harness = Harness::builder()
        .with_size(egui::vec2(400.0, 300.0))
        .renderer(renderer)
        .build_ui(|ui| {
            let mut scene = ViewScene {
                point_cloud: Some((1, cloud.clone())),
                ..Default::default()
            };
            scene
                .lines
                .extend(lilac_studio::view3d::frustum_lines(&camera_model, 0.3));
            scene.lines.extend(lilac_studio::view3d::axes_lines(0.1));
            lilac_studio::view3d::view3d_ui(ui, &mut camera, scene);
        });
    harness.run();
    harness.snapshot_options("view3d_point_cloud", &options());
}

/// Steps the app until its flow worker is idle (predictions arrive asynchronously), at most 60 s.
fn wait_for_flow_worker(harness: &mut Harness<'_, lilac_studio::StudioApp>) {
    let start = std::time::Instant::now();
    while harness
        .state()
        .flow
        .worker
        .as_ref()
        .is_some_and(|w| w.busy())
    {
        assert!(start.elapsed().as_secs() < 60, "flow worker did not finish");
        std::thread::sleep(std::time::Duration::from_millis(20));
        harness.step();
    }
}

#[test]
fn whole_window_on_bundled_scene() {
    // A fresh session file, so earlier runs do not change what the window shows. A fixed name: the
    // path is shown in the window (a process id in it made the snapshot differ from run to run).
    let session = std::env::temp_dir().join("lilac-snapshot-session.json");
    let _ = std::fs::remove_file(&session);
    std::env::set_var("LILAC_SESSION", &session);
    let mut harness = Harness::builder()
        .with_size(egui::vec2(1280.0, 760.0))
        .wgpu()
        .build_eframe(|cc| lilac_studio::StudioApp::new(cc, None));
    harness.state_mut().state.show_timings = false;
    // Not `run()`: the busy spinner keeps requesting repaints until the worker is done.
    harness.run_steps(3);
    // Wait for the flow worker (predictions arrive asynchronously), so the snapshot is deterministic.
    wait_for_flow_worker(&mut harness);
    harness.run();
    assert!(
        harness.state().errors.is_empty(),
        "errors: {:?}",
        harness.state().errors
    );
    assert_eq!(
        harness.state().flow.results.len(),
        3,
        "no arrow, MLLM and edited predictions"
    );
    assert!(
        harness.state().current.is_some(),
        "the bundled default scene did not open"
    );
    harness.snapshot_options("whole_window", &options());
}

#[test]
fn joint_panel_with_a_limit_hit() {
    use lilac_core::hsr::{ik, plan_from_camera_trajectory, pose_from_isometry};
    use lilac_core::hsr::{HsrConfiguration, HsrFk, IkConfig};
    let start = HsrConfiguration {
        head_tilt: -0.6,
        ..Default::default()
    };
    let cam = HsrFk::new(&start).odom_from_camera();
    // Step 1 is the highest hand pose there is: arm_lift at its upper limit (red), arm_flex at 0.
    let poses: Vec<_> = [[0.3, -1.5, -0.3], [0.69, 0.0, 0.0]]
        .iter()
        .map(|[lift, flex, wrist]| {
            let q = [0.3, 0.0, 0.0, *lift, *flex, 0.0, *wrist, 1.0];
            pose_from_isometry(&(cam.inverse() * ik::forward(&q)))
        })
        .collect();
    let plan = plan_from_camera_trajectory(&poses, &start, &IkConfig::default());
    let mut harness = Harness::builder()
        .with_size(egui::vec2(360.0, 240.0))
        .wgpu()
        .build_ui(|ui| lilac_studio::panels::joints::joints_ui(ui, &plan, 1));
    harness.run();
    harness.snapshot_options("joint_panel_limit", &options());
}

/// The step bar's markers over a plan whose step 2 is out of the HSR's reach (red, with the reason
/// on hover), the current step outlined.
#[test]
fn step_bar_with_a_red_waypoint() {
    use lilac_core::hsr::{ik, plan_from_camera_trajectory, pose_from_isometry};
    use lilac_core::hsr::{HsrConfiguration, HsrFk, IkConfig};
    let start = HsrConfiguration {
        head_tilt: -0.6,
        ..Default::default()
    };
    let cam = HsrFk::new(&start).odom_from_camera();
    let q = [0.3, 0.0, 0.0, 0.3, -1.5, 0.0, -0.3, 1.0];
    let hand = ik::forward(&q);
    let poses: Vec<_> = [0.0, 0.02, 4.0, 0.04]
        .iter()
        .map(|dz| {
            let goal = nalgebra::Translation3::new(0.0, 0.0, *dz) * hand;
            pose_from_isometry(&(cam.inverse() * goal))
        })
        .collect();
    let plan = plan_from_camera_trajectory(&poses, &start, &IkConfig::default());
    assert!(
        plan.execution
            .issues_of_step(2)
            .any(|i| i.reason.blocks_execution()),
        "step 2 (4 m up) is flagged"
    );
    let mut harness = Harness::builder()
        .with_size(egui::vec2(120.0, 30.0))
        .wgpu()
        .build_ui(|ui| {
            lilac_studio::panels::step_bar::step_markers_ui(ui, Some(&plan), 4, 1);
        });
    harness.run();
    harness.snapshot_options("step_bar_red_waypoint", &options());
}

/// A copy of the default set whose episodes have no depth (`"depth"` removed) or an all-invalid
/// depth map (every reading 0).
fn set_with_broken_depth(case: &str, all_invalid: bool) -> std::path::PathBuf {
    let src = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/default-set");
    let root = std::env::temp_dir().join(format!("lilac-depthless-{}-{case}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(root.join("episodes")).unwrap();
    std::fs::copy(src.join("dataset.json"), root.join("dataset.json")).unwrap();
    for entry in std::fs::read_dir(src.join("episodes")).unwrap() {
        let from = entry.unwrap().path();
        let to = root.join("episodes").join(from.file_name().unwrap());
        std::fs::create_dir_all(&to).unwrap();
        std::fs::copy(from.join("rgb.png"), to.join("rgb.png")).unwrap();
        let text = std::fs::read_to_string(from.join("episode.json")).unwrap();
        let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
        if all_invalid {
            let depth = image::open(from.join("depth.png")).unwrap().into_luma16();
            let zeros = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::new(
                depth.width(),
                depth.height(),
            );
            zeros.save(to.join("depth.png")).unwrap();
        } else {
            v.as_object_mut().unwrap().remove("depth");
        }
        std::fs::write(to.join("episode.json"), v.to_string()).unwrap();
    }
    root
}

fn opens_image_only(case: &str, all_invalid: bool) {
    let set = set_with_broken_depth(case, all_invalid);
    let session = std::env::temp_dir().join(format!("lilac-depthless-session-{case}.json"));
    let _ = std::fs::remove_file(&session);
    std::env::set_var("LILAC_SESSION", &session);
    let mut harness = Harness::builder()
        .with_size(egui::vec2(1280.0, 760.0))
        .wgpu()
        .build_eframe(|cc| lilac_studio::StudioApp::new(cc, Some(set)));
    harness.run_steps(3);
    wait_for_flow_worker(&mut harness);
    // Back to step 0, so what is shown does not depend on how many frames the wait took.
    harness.state_mut().playback = lilac_studio::app::Playback::default();
    harness.run_steps(1);
    let app = harness.state();
    assert!(app.errors.is_empty(), "errors: {:?}", app.errors);
    let cur = app.current.as_ref().expect("the episode did not open");
    assert!(cur.cloud.is_empty(), "no depth, so no point cloud");
    harness.get_by_label_contains("No valid depth in this episode: image only");
}

#[test]
fn episode_without_depth_opens_image_only_with_a_notice() {
    opens_image_only("missing", false);
}

#[test]
fn episode_with_all_invalid_depth_opens_image_only_with_a_notice() {
    opens_image_only("all-invalid", true);
}

#[test]
fn kiosk_first_screen() {
    // A fresh session file (kiosk mode neither restores nor saves edits, but the app opens one).
    let session = std::env::temp_dir().join("lilac-kiosk-snapshot-session.json");
    let _ = std::fs::remove_file(&session);
    std::env::set_var("LILAC_SESSION", &session);
    let mut harness = Harness::builder()
        .with_size(egui::vec2(1280.0, 760.0))
        .wgpu()
        .build_eframe(|cc| {
            let mut app = lilac_studio::StudioApp::new(cc, None);
            app.enable_kiosk(lilac_studio::kiosk::KioskConfig::default(), None);
            app
        });
    harness.state_mut().state.show_timings = false;
    harness.run_steps(3);
    wait_for_flow_worker(&mut harness);
    // The robot plays all the time in kiosk mode: back to step 0, so the snapshot does not depend
    // on how many frames the wait took.
    harness.state_mut().playback = lilac_studio::app::Playback::default();
    harness.run_steps(1);
    let app = harness.state();
    assert!(app.errors.is_empty(), "errors: {:?}", app.errors);
    assert_eq!(
        app.kiosk.as_ref().map(|k| k.phase),
        Some(lilac_studio::kiosk::KioskPhase::Visitor)
    );
    assert_eq!(app.current.as_ref().map(|c| c.index), Some(0));
    assert!(app.state.image_view.touch_mode, "big touch handles");
    // The one line for a stranger and the scene carousel are on screen; the menus are not.
    harness.get_by_label_contains("Drag the big red dot");
    harness.get_by_label("Next");
    assert!(
        harness.query_by_label("File").is_none(),
        "no menus in kiosk mode"
    );
    harness.snapshot_options("kiosk_first_screen", &options());
}
