//! The trajectory and robot panel (right): which prediction the robot follows, the planned
//! trajectory's summary (refinement, waypoints, reachability, duration, grasp), unreachable
//! waypoints and joint limits, the error against the ground-truth end-effector trajectory, and
//! copy / export of the trajectory as JSON and CSV.

use std::collections::BTreeMap;

use lilac_core::hsr::HsrPlan;

use crate::flow_worker::FlowSlot;
use crate::theme;
use crate::StudioApp;

/// The trajectory and robot panel.
pub fn robot_ui(app: &mut StudioApp, ui: &mut egui::Ui) {
    ui.label("Trajectory and robot");
    let Some(cur) = &app.current else { return };
    if cur.depth.is_none() {
        ui.label("This episode has no depth: the flow cannot be lifted to 3D.");
        return;
    }
    egui::ComboBox::from_label("robot follows")
        .selected_text(app.flow.robot_slot.label())
        .show_ui(ui, |ui| {
            for slot in FlowSlot::ALL {
                ui.selectable_value(&mut app.flow.robot_slot, slot, slot.label());
            }
        });
    let Some(result) = app.flow.results.get(&app.flow.robot_slot) else {
        ui.label("No flow yet.");
        return;
    };
    match &result.trajectory {
        None => {
            ui.label("No trajectory.");
        }
        Some(Err(e)) => {
            ui.colored_label(theme::ERROR_RED, format!("Trajectory failed: {e}"));
        }
        Some(Ok(traj)) => {
            let plan = &traj.plan;
            let timing = if app.state.show_timings {
                format!(" · {:.1} ms", result.trajectory_ms)
            } else {
                String::new()
            };
            let (stage, how) = match (traj.refined, traj.motion) {
                (true, _) => (
                    "refined",
                    "The object's rigid motion fitted to the flow, then corrected by the refinement decoder.",
                ),
                (false, lilac_core::detok::coarse::MotionKind::Planar) => (
                    "planar",
                    "The instruction slides or turns the object on its support (push, slide, drawer, \
                     rotate, turn …), so its motion is fitted as a turn about up and a slide across \
                     it, which fixes how far along the viewing ray it moved; not refined. Reword the \
                     instruction to change this.",
                ),
                (false, _) => (
                    "coarse",
                    "The object's rigid motion fitted to the flow, without refinement.",
                ),
            };
            ui.small(format!(
                "{stage} trajectory · {} waypoints · {:.0} % reachable · {:.1} s · grasp {:?}{timing}",
                plan.waypoints.len(),
                100.0 * plan.reachable_fraction(),
                plan.execution.trajectory.duration_s(),
                traj.grasp,
            ))
            .on_hover_text(how);
            if app.state.show_joint_panel {
                let step = app.playback.step;
                let mut open = true;
                egui::Window::new(format!("Joints at step {step}"))
                    .open(&mut open)
                    .show(ui.ctx(), |ui| {
                        crate::panels::joints::joints_ui(ui, plan, step)
                    });
                app.state.show_joint_panel = open;
            }
            let blocking: Vec<String> = plan
                .execution
                .issues
                .iter()
                .filter(|i| i.reason.blocks_execution())
                .map(|i| i.to_string())
                .collect();
            if !blocking.is_empty() {
                ui.colored_label(
                    theme::UNREACHABLE_ORANGE,
                    format!("Not executable: {} issues (hover)", blocking.len()),
                )
                .on_hover_text(blocking.join("\n"));
            }
            let unreachable = unreachable_steps(plan);
            if !unreachable.is_empty() {
                ui.colored_label(
                    theme::UNREACHABLE_ORANGE,
                    format!("Unreachable waypoints: steps {}", join(&unreachable)),
                );
            }
            for (joint, steps) in limit_hits_by_joint(plan) {
                ui.colored_label(
                    theme::JOINT_LIMIT_YELLOW,
                    format!("{joint} at its limit in steps {}", join(&steps)),
                );
            }
            if let Some(gt) = &cur.loaded.episode.ee_trajectory {
                if let Some(e) = lilac_core::pipeline::ground_truth_error(&traj.ee_poses, gt) {
                    ui.small(format!(
                        "vs ground truth: mean {:.1} mm, {:.2}°",
                        1000.0 * e.mean_translation_m,
                        e.mean_rotation_rad.to_degrees()
                    ));
                }
            }
            let id = cur.loaded.episode.id.clone();
            let json = crate::trajectory_export::to_json(&id, traj);
            let csv = crate::trajectory_export::to_csv(traj);
            ui.horizontal(|ui| {
                if ui.button("Copy JSON").clicked() {
                    ui.ctx().copy_text(json.clone());
                }
                if ui.button("Copy CSV").clicked() {
                    ui.ctx().copy_text(csv.clone());
                }
                #[cfg(target_arch = "wasm32")]
                if ui.button("Download JSON + CSV").clicked() {
                    let ros = crate::trajectory_export::to_joint_trajectory_json(traj);
                    let results = [
                        (format!("{id}-trajectory.json"), "application/json", &json),
                        (format!("{id}-trajectory.csv"), "text/csv", &csv),
                        (
                            format!("{id}-joint_trajectory.json"),
                            "application/json",
                            &ros,
                        ),
                    ]
                    .map(|(name, mime, text)| crate::web_files::download(&name, mime, text));
                    app.status = match results.into_iter().find_map(Result::err) {
                        None => format!(
                            "downloaded {id}-trajectory.json, .csv and {id}-joint_trajectory.json"
                        ),
                        Some(e) => format!("download failed: {e}"),
                    };
                }
                #[cfg(not(target_arch = "wasm32"))]
                if ui.button("Export JSON + CSV").clicked() {
                    let dir = std::path::Path::new(lilac_core::session::DEFAULT_SESSION_DIR);
                    let ros = crate::trajectory_export::to_joint_trajectory_json(traj);
                    app.status = match crate::trajectory_export::write_files(dir, &id, &json, &csv)
                        .and_then(|base| {
                            crate::trajectory_export::write_joint_trajectory(dir, &id, &ros)
                                .map(|ros_path| (base, ros_path))
                        }) {
                        Ok((base, ros_path)) => format!(
                            "wrote {}.json and .csv, and {}",
                            base.display(),
                            ros_path.display()
                        ),
                        Err(e) => format!("export failed: {e}"),
                    };
                }
            });
        }
    }
}

/// Steps whose waypoint the robot cannot reach.
fn unreachable_steps(plan: &HsrPlan) -> Vec<usize> {
    plan.waypoints
        .iter()
        .enumerate()
        .filter(|(_, w)| !w.reachable)
        .map(|(t, _)| t)
        .collect()
}

/// For each joint that hits a limit, the steps where it does (joints in name order).
fn limit_hits_by_joint(plan: &HsrPlan) -> BTreeMap<&str, Vec<usize>> {
    let mut limits: BTreeMap<&str, Vec<usize>> = BTreeMap::new();
    for (t, w) in plan.waypoints.iter().enumerate() {
        for j in &w.limit_hits {
            limits.entry(j.as_str()).or_default().push(t);
        }
    }
    limits
}

/// `0, 1, 2`.
fn join(steps: &[usize]) -> String {
    let steps: Vec<String> = steps.iter().map(|t| t.to_string()).collect();
    steps.join(", ")
}
