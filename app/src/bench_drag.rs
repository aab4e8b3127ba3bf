//! From an arrow drag to the updated robot pose and joint panel, stage by stage, on the bundled
//! scene (`lilac-studio --bench-drag N`).
//!
//! Each of N simulated drags moves the edited arrow's end to a new place on a 12 px circle around
//! where it was (deterministic), then runs what the app runs for it, on the calling thread:
//! the flow worker's job ([`crate::flow_worker::run_job`]: the flow model, then lifting to 3D, the
//! end-effector trajectory and the robot's plan, each timed by
//! [`lilac_core::pipeline::trajectory_from_flow_timed`]) and one UI frame with the new result (the
//! image and 3D views' CPU side, which builds the robot at the current step; the robot panel and
//! the joint panel; the step bar; egui's tessellation). The GPU's drawing of the 3D view is not in
//! it: `--bench-view` measures that. Stages are reported as p50 / p95 over the drags, and the
//! total as the p50 / p95 of each drag's sum.

use std::fmt;

use web_time::Instant;

use crate::app::PersistedState;
use crate::flow_worker::FlowSlot;
use crate::sessions::SessionStore;
use crate::StudioApp;

/// Radius of the circle the arrow's end is dragged around, pixels.
pub const DRAG_RADIUS_PX: f64 = 12.0;

/// One stage's times over the drags.
#[derive(Clone, Debug, PartialEq)]
pub struct StageTimes {
    pub name: &'static str,
    pub p50_ms: f64,
    pub p95_ms: f64,
}

/// What the benchmark measured.
#[derive(Clone, Debug, PartialEq)]
pub struct DragBenchReport {
    pub episode_id: String,
    pub model: String,
    pub query_points: usize,
    pub drags: usize,
    /// Drags whose trajectory failed (their later stages are not counted).
    pub failed: usize,
    pub stages: Vec<StageTimes>,
    pub total: StageTimes,
}

impl fmt::Display for DragBenchReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "arrow drag -> robot pose and joint panel on bundled episode {} ({}, {} query points): {} drags, {} without a trajectory",
            self.episode_id, self.model, self.query_points, self.drags, self.failed
        )?;
        for s in self.stages.iter().chain(std::iter::once(&self.total)) {
            writeln!(
                f,
                "  {:<28} p50 {:7.2} ms   p95 {:7.2} ms",
                s.name, s.p50_ms, s.p95_ms
            )?;
        }
        Ok(())
    }
}

fn percentile(values: &[f64], q: f64) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let i = ((v.len() - 1) as f64 * q).round() as usize;
    v[i.min(v.len() - 1)]
}

fn stage(name: &'static str, values: &[f64]) -> StageTimes {
    StageTimes {
        name,
        p50_ms: percentile(values, 0.5),
        p95_ms: percentile(values, 0.95),
    }
}

/// One UI frame of the app's main panels (no window, no GPU).
fn ui_frame(app: &mut StudioApp, ctx: &egui::Context) {
    let input = egui::RawInput {
        screen_rect: Some(egui::Rect::from_min_size(
            egui::Pos2::ZERO,
            egui::vec2(1400.0, 860.0),
        )),
        ..Default::default()
    };
    let mut out = ctx.run_ui(input, |ui| {
        egui::Panel::bottom("steps").show(ui, |ui| crate::panels::step_bar::step_bar_ui(app, ui));
        egui::Panel::right("inspector")
            .default_size(300.0)
            .show(ui, |ui| {
                crate::panels::robot::robot_ui(app, ui);
                if let Some(plan) = app.robot_plan().cloned() {
                    crate::panels::joints::joints_ui(ui, &plan, app.playback.step);
                }
            });
        egui::CentralPanel::default().show(ui, |ui| crate::panels::central::central_ui(app, ui));
    });
    // No renderer takes the texture updates (the fonts' atlas); dropping them unapplied panics.
    out.textures_delta.clear();
    let primitives = ctx.tessellate(std::mem::take(&mut out.shapes), out.pixels_per_point);
    std::hint::black_box(primitives);
}

/// Runs `drags` simulated drags (see the module docs).
pub fn run_drag_bench(drags: usize) -> anyhow::Result<DragBenchReport> {
    anyhow::ensure!(drags > 0, "--bench-drag needs at least one drag");
    let session =
        std::env::temp_dir().join(format!("lilac-bench-drag-{}.json", std::process::id()));
    let state = PersistedState {
        show_timings: false,
        ..PersistedState::default()
    };
    let mut app = StudioApp::with_state(state, SessionStore::open(&session));
    app.open_bundled();
    anyhow::ensure!(app.errors.is_empty(), "{}", app.errors.join("; "));
    let (predictor, warning) = crate::app::default_predictor();
    if let Some(w) = warning {
        log::warn!("{w}");
    }
    let refiner = crate::flow_worker::load_refiner();
    let horizon = app.horizon();
    let cur = app
        .current
        .as_ref()
        .ok_or_else(|| anyhow::anyhow!("the bundled scene did not open"))?;
    let arrow0 = cur
        .editor
        .edited
        .ok_or_else(|| anyhow::anyhow!("the bundled episode has no arrow to drag"))?;
    let (episode_id, query_points) = (cur.loaded.episode.id.clone(), cur.query_points.len());
    let ctx = egui::Context::default();
    ui_frame(&mut app, &ctx);

    let mut times: [Vec<f64>; 5] = Default::default();
    let mut totals = Vec::with_capacity(drags);
    let mut failed = 0;
    for k in 0..drags {
        let angle = std::f64::consts::TAU * k as f64 / drags as f64;
        let end = [
            arrow0.end[0] + DRAG_RADIUS_PX * angle.cos(),
            arrow0.end[1] + DRAG_RADIUS_PX * angle.sin(),
        ];
        let Some(cur) = &mut app.current else {
            anyhow::bail!("the episode closed");
        };
        cur.editor.drag_handle(crate::editor::Handle::End, end);
        cur.editor.end_drag(crate::editor::EditKind::MoveEnd);
        let job = crate::app::flow_job(cur, FlowSlot::Edited, k as u64 + 1, horizon, false);
        let result = crate::flow_worker::run_job(predictor.as_ref(), refiner.as_ref(), job);
        if !matches!(result.trajectory, Some(Ok(_))) {
            failed += 1;
            continue;
        }
        let st = result.stage_times;
        let flow_ms = result.duration_ms;
        app.flow.results.insert(FlowSlot::Edited, result);
        let t = Instant::now();
        ui_frame(&mut app, &ctx);
        let ui_ms = t.elapsed().as_secs_f64() * 1e3;
        let stage_ms = [flow_ms, st.lift_ms, st.trajectory_ms, st.plan_ms, ui_ms];
        for (v, ms) in times.iter_mut().zip(stage_ms) {
            v.push(ms);
        }
        totals.push(stage_ms.iter().sum());
    }
    let _ = std::fs::remove_file(&session);
    let names = [
        "flow prediction",
        "lift to 3D + rigid fits",
        "trajectory (+ refinement)",
        "plan / IK",
        "UI update (CPU)",
    ];
    Ok(DragBenchReport {
        episode_id,
        model: predictor.name(),
        query_points,
        drags,
        failed,
        stages: names.iter().zip(&times).map(|(n, v)| stage(n, v)).collect(),
        total: stage("total", &totals),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_pick_from_the_sorted_values() {
        let v = [5.0, 1.0, 3.0, 2.0, 4.0];
        assert_eq!(percentile(&v, 0.5), 3.0);
        assert_eq!(percentile(&v, 0.95), 5.0);
        assert!(percentile(&[], 0.5).is_nan());
    }
}
