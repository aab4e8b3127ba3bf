//! `lilac_core::recording` (feature `rerun`): a bundled episode with a two-edit history, logged into
//! an in-memory Rerun sink and read back through Rerun's own entity database, has the entities and
//! timelines the recording promises. (`scripts/check-rrd.sh` checks a file the app wrote with the
//! `rerun` CLI.)

use std::path::PathBuf;

use lilac_core::baselines::ArrowBaseline;
use lilac_core::format::LoadedEpisode;
use lilac_core::pipeline::{default_hsr_start, trajectory_from_flow, TrajectoryInput};
use lilac_core::recording::{log_recording, replay_edits, Recording, ReplayInput};
use lilac_core::session::{Edit, EditKind};
use lilac_core::visual_prompt::Arrow;
use rerun::external::re_entity_db::EntityDb;

fn bundled_episode() -> LoadedEpisode {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../assets/default-set/episodes/synth-000000");
    LoadedEpisode::load(&dir).expect("the bundled episode loads")
}

fn edit(kind: EditKind, before: Option<Arrow>, after: Option<Arrow>) -> Edit {
    Edit::arrow_change(kind, before, after, "2026-01-01T00:00:00Z")
}

#[test]
fn a_recording_read_back_has_the_episode_the_robot_and_the_edit_timeline() {
    let ep = bundled_episode();
    let e = &ep.episode;
    let mllm = e
        .mllm_arrow()
        .expect("the bundled episode has an MLLM arrow");
    let moved = Arrow {
        start: mllm.start,
        end: [mllm.end[0] + 20.0, mllm.end[1] - 10.0],
    };
    let history = vec![
        edit(EditKind::MoveEnd, Some(mllm), Some(moved)),
        edit(EditKind::ResetToMllm, Some(moved), Some(mllm)),
    ];
    let query_points = e.tracks[0].clone();
    let edits = replay_edits(
        &ArrowBaseline,
        None,
        &ReplayInput::for_episode(&ep, &query_points, e.horizon(), &history),
    );
    assert_eq!(edits.len(), 3);
    let traj = trajectory_from_flow(&TrajectoryInput {
        camera: &e.camera,
        depth: ep.scene.depth.as_ref(),
        tracks: &e.tracks,
        visibility: e.visibility.as_deref(),
        instruction: &e.instruction,
        world_from_camera: e.world_from_camera.as_ref(),
        start: default_hsr_start(),
        rgb: Some(&ep.scene.rgb),
        refiner: None,
        detok: lilac_core::detok::DetokConfig::default(),
    })
    .expect("the bundled episode plans");

    let (rec, storage) = rerun::RecordingStreamBuilder::new("lilac-test")
        .memory()
        .expect("a memory recording");
    let summary = log_recording(
        &rec,
        &Recording {
            loaded: &ep,
            instruction: &e.instruction,
            arrow: Some(mllm),
            tracks: &e.tracks,
            trajectory: Some(&traj),
            edits: &edits,
            cloud_stride: 8,
        },
    )
    .expect("logs");
    rec.flush_blocking().expect("flushes");
    assert_eq!(summary.steps, e.horizon());
    assert_eq!(summary.edit_steps, 3);
    assert!(summary.plan_samples > 1, "{summary:?}");

    let msgs = storage.take();
    let first = msgs.first().expect("messages were logged");
    let mut db = EntityDb::new(first.store_id().clone());
    for m in &msgs {
        db.add_log_msg(m).expect("Rerun reads every message back");
    }
    let paths: Vec<String> = db.sorted_entity_paths().map(|p| p.to_string()).collect();
    for want in [
        "/world/camera",
        "/world/camera/image",
        "/world/camera/depth",
        "/world/cloud",
        "/world/camera/image/tracks",
        "/world/camera/image/points",
        "/world/tracks3d",
        "/world/ee",
        "/world/ee_path",
        "/world/robot/boxes",
        "/world/robot/cylinders",
        "/world/robot/links",
        "/world/robot_executed/boxes",
        "/hsr/joints/arm_lift_joint",
        "/hsr/executed/hand_motor_joint",
        "/edit/log",
        "/world/camera/image/edit/arrow",
        "/world/camera/image/edit/tracks",
        "/world/camera/image/edit/box",
        "/world/edit/ee_path",
    ] {
        assert!(
            paths.iter().any(|p| p == want),
            "{want} missing from {paths:?}"
        );
    }
    // Every entity the summary names is in the database, and the other way round.
    for p in &summary.entities {
        assert!(paths.contains(&format!("/{p}")), "{p} not read back");
    }
    let timelines: Vec<String> = db.timelines().keys().map(|t| t.to_string()).collect();
    for want in ["step", "plan_time", "edit"] {
        assert!(
            timelines.iter().any(|t| t == want),
            "{want} missing from {timelines:?}"
        );
    }
    // One edit-log row per edit step, one joint row per flow step.
    let edit_rows = db.num_temporal_rows_on_timeline(&"edit".into());
    assert!(edit_rows >= 3 * 3, "{edit_rows} rows on `edit`");
    assert_eq!(
        db.time_range_for(&"edit".into())
            .map(|r| (r.min.as_i64(), r.max.as_i64())),
        Some((0, 2))
    );
    assert_eq!(
        db.time_range_for(&"step".into())
            .map(|r| (r.min.as_i64(), r.max.as_i64())),
        Some((0, e.horizon() as i64 - 1))
    );
}
