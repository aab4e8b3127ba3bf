//! "Record to Rerun" / "Stream to Rerun" through the app's own code (feature `rerun`): the bundled
//! scene with two arrow edits and a box edit is recorded off the UI thread into an `.rrd` file, and streaming to
//! an address where no viewer listens ends in an inline error.
//!
//! The file is written to `$LILAC_RRD_OUT` when set (`scripts/check-rrd.sh` sets it and then checks
//! the file with the `rerun` CLI of the SDK's version), else to the temporary directory.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use egui_kittest::kittest::Queryable;
use lilac_core::recording::RecordTarget;
use lilac_studio::app::PersistedState;
use lilac_studio::editor::{BoxGrip, EditKind, Handle};
use lilac_studio::flow_worker::FlowWorker;
use lilac_studio::sessions::{Change, SessionStore};
use lilac_studio::StudioApp;

/// The app on the bundled scene with the bundled flow model, a fresh session, the first flows in.
fn app_on_bundled_scene(name: &str) -> StudioApp {
    let session = std::env::temp_dir().join(format!("lilac-{name}-{}.json", std::process::id()));
    let _ = std::fs::remove_file(&session);
    let mut app = StudioApp::with_state(PersistedState::default(), SessionStore::open(&session));
    let (predictor, _) = lilac_studio::app::default_predictor();
    app.flow.worker = Some(FlowWorker::new(predictor, || {}));
    app.open_bundled();
    assert!(app.errors.is_empty(), "{:?}", app.errors);
    wait_for_flow(&mut app);
    app
}

fn wait_for_flow(app: &mut StudioApp) {
    let start = Instant::now();
    while app.flow.worker.as_ref().is_some_and(|w| w.busy()) {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "the flow worker did not finish"
        );
        std::thread::sleep(Duration::from_millis(20));
        app.poll_flow();
    }
    app.poll_flow();
}

fn wait_for_recording(app: &mut StudioApp) {
    let start = Instant::now();
    while app.rerun.busy().is_some() {
        assert!(
            start.elapsed() < Duration::from_secs(300),
            "the recording did not finish"
        );
        std::thread::sleep(Duration::from_millis(20));
        app.poll_rerun();
    }
}

#[test]
fn record_to_rerun_writes_the_episode_the_robot_and_each_edit() {
    let mut app = app_on_bundled_scene("rerun-record");
    for delta in [[12.0, -6.0], [-4.0, 9.0]] {
        let cur = app.current.as_mut().expect("the bundled scene opens");
        let edit = cur
            .editor
            .nudge(Handle::End, delta)
            .expect("the first bundled episode has an arrow");
        app.record(vec![Change::Arrow(edit)]);
        wait_for_flow(&mut app);
    }
    // A box edit: the replay moves the query points into the moved box.
    let cur = app.current.as_mut().expect("the bundled scene opens");
    let size = [cur.rgb.width(), cur.rgb.height()];
    cur.editor.drag_box(BoxGrip::Move, [-10.0, 6.0], size);
    let edit = cur
        .editor
        .end_box_drag(EditKind::MoveBox)
        .expect("the first bundled episode has a target box");
    app.record(vec![Change::Arrow(edit)]);
    wait_for_flow(&mut app);
    let out = std::env::var_os("LILAC_RRD_OUT")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            std::env::temp_dir().join(format!("lilac-app-{}.rrd", std::process::id()))
        });
    if let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir).expect("the output folder");
    }
    let _ = std::fs::remove_file(&out);
    app.open_rerun_window();
    assert!(app.rerun.path.ends_with(".rrd"), "{}", app.rerun.path);
    app.start_rerun(RecordTarget::File(out.clone()), || {});
    assert!(app.rerun.busy().is_some(), "{:?}", app.rerun.outcome);
    wait_for_recording(&mut app);
    let line = match &app.rerun.outcome {
        Some(Ok(line)) => line.clone(),
        other => panic!("the recording failed: {other:?}"),
    };
    assert!(line.contains("4 edit steps"), "{line}");
    let summary = app.rerun.last_summary.as_ref().expect("a summary");
    assert_eq!(summary.edit_steps, 4);
    assert!(summary.plan_samples > 1);
    for want in [
        "world/camera/image",
        "world/cloud",
        "world/robot/boxes",
        "hsr/executed/hand_motor_joint",
        "edit/log",
        "world/camera/image/edit/tracks",
        "world/camera/image/edit/box",
    ] {
        assert!(
            summary.entities.iter().any(|e| e == want),
            "{want} missing from {:?}",
            summary.entities
        );
    }
    let bytes = std::fs::metadata(&out).expect("the .rrd was written").len();
    // The colour image, the depth image and the full cloud alone are several hundred kB.
    assert!(bytes > 300_000, "{bytes} bytes");
    if std::env::var_os("LILAC_RRD_OUT").is_none() {
        let _ = std::fs::remove_file(&out);
    }
}

#[test]
fn stream_to_rerun_without_a_viewer_says_so_inline() {
    let mut app = app_on_bundled_scene("rerun-stream");
    // Nothing listens on port 9 (discard) of the loopback address here.
    app.start_rerun(
        RecordTarget::Viewer {
            url: "rerun+http://127.0.0.1:9/proxy".into(),
        },
        || {},
    );
    wait_for_recording(&mut app);
    match &app.rerun.outcome {
        Some(Err(e)) => assert!(e.contains("no Rerun viewer"), "{e}"),
        other => panic!("streaming without a viewer should fail: {other:?}"),
    }
    assert!(app.errors.is_empty(), "{:?}", app.errors);
}

#[test]
fn a_recording_without_a_file_name_is_refused_inline() {
    let mut app = app_on_bundled_scene("rerun-no-name");
    app.start_rerun(RecordTarget::File(PathBuf::new()), || {});
    assert!(app.rerun.busy().is_none());
    assert!(
        matches!(&app.rerun.outcome, Some(Err(e)) if e.contains("type the .rrd file")),
        "{:?}",
        app.rerun.outcome
    );
}

#[test]
fn the_rerun_window_shows_a_refusal_inline() {
    let session =
        std::env::temp_dir().join(format!("lilac-rerun-window-{}.json", std::process::id()));
    let _ = std::fs::remove_file(&session);
    let mut app = StudioApp::with_state(PersistedState::default(), SessionStore::open(&session));
    app.open_bundled();
    app.open_rerun_window();
    assert!(
        app.rerun.path.ends_with("synth-000000.rrd"),
        "{}",
        app.rerun.path
    );
    app.rerun.path.clear();
    let mut harness = egui_kittest::Harness::new_ui_state(
        |ui, app: &mut StudioApp| lilac_studio::panels::rerun::rerun_window_ui(app, ui.ctx()),
        app,
    );
    harness.run();
    harness.get_by_label("Record").click();
    harness.run();
    harness.get_by_label_contains("Error: type the .rrd file to write");
    assert!(harness.state().rerun.busy().is_none());
}
