//! The joint panel: at the current step, each of the eight whole-body joints and the gripper
//! (`hand_motor_joint`) with its value, its limits and a bar whose colour goes from green through
//! yellow to red as the joint nears a limit ([`theme::joint_limit_colour`]). The base joints have
//! no position limit and show their value only. Values are the executed plan's, never clamped.

use egui::{Color32, Sense, Vec2};
use lilac_core::hsr::smooth::executed_joint_names;
use lilac_core::hsr::HsrPlan;

use crate::theme;

/// One joint of the panel.
#[derive(Clone, Debug, PartialEq)]
pub struct JointRow {
    pub name: &'static str,
    pub value: f64,
    /// `None` for the base's unlimited joints.
    pub limits: Option<(f64, f64)>,
    /// Distance to the nearer limit as a fraction of the range (negative beyond a limit).
    pub margin_fraction: Option<f64>,
}

/// The rows at end-effector step `step` (the executed plan's waypoint for it); empty when the plan
/// has no such step.
pub fn joint_rows(plan: &HsrPlan, step: usize) -> Vec<JointRow> {
    let ex = &plan.execution;
    let Some(w) = ex.waypoint_of_step(step).and_then(|k| ex.waypoints.get(k)) else {
        return Vec::new();
    };
    executed_joint_names()
        .iter()
        .enumerate()
        .map(|(j, name)| {
            let (lo, hi) = (ex.limits.lower[j], ex.limits.upper[j]);
            let value = w.positions[j];
            let bounded = lo.is_finite() && hi.is_finite() && hi > lo;
            JointRow {
                name,
                value,
                limits: bounded.then_some((lo, hi)),
                margin_fraction: bounded.then(|| (value - lo).min(hi - value) / (hi - lo)),
            }
        })
        .collect()
}

/// Draws the joint rows of `step`.
pub fn joints_ui(ui: &mut egui::Ui, plan: &HsrPlan, step: usize) {
    let rows = joint_rows(plan, step);
    if rows.is_empty() {
        ui.small(format!("No plan waypoint for step {step}."));
        return;
    }
    egui::Grid::new("joint_panel")
        .num_columns(3)
        .striped(true)
        .show(ui, |ui| {
            for r in &rows {
                ui.monospace(r.name);
                ui.monospace(format!("{:>7.3}", r.value));
                match (r.limits, r.margin_fraction) {
                    (Some((lo, hi)), Some(m)) => {
                        let (rect, resp) =
                            ui.allocate_exact_size(Vec2::new(120.0, 12.0), Sense::hover());
                        let painter = ui.painter();
                        painter.rect_filled(rect, 2.0, Color32::from_gray(50));
                        let t = ((r.value - lo) / (hi - lo)).clamp(0.0, 1.0) as f32;
                        let x = rect.left() + t * rect.width();
                        let colour = theme::joint_limit_colour(m);
                        let fill = egui::Rect::from_min_max(
                            rect.left_top(),
                            egui::pos2(x.max(rect.left() + 2.0), rect.bottom()),
                        );
                        painter.rect_filled(fill, 2.0, colour);
                        painter.vline(x, rect.y_range(), egui::Stroke::new(2.0, Color32::WHITE));
                        resp.on_hover_text(format!(
                            "{}: {:.3} in [{lo:.3}, {hi:.3}]{}",
                            r.name,
                            r.value,
                            if m < 0.0 { " — beyond its limit" } else { "" }
                        ));
                    }
                    _ => {
                        ui.small("no limit");
                    }
                }
                ui.end_row();
            }
        });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limit_colours_run_green_yellow_red() {
        assert_eq!(theme::joint_limit_colour(0.5), theme::JOINT_FREE_GREEN);
        assert_eq!(theme::joint_limit_colour(0.125), theme::JOINT_LIMIT_YELLOW);
        assert_eq!(theme::joint_limit_colour(0.0), theme::JOINT_AT_LIMIT_RED);
        assert_eq!(theme::joint_limit_colour(-0.2), theme::JOINT_AT_LIMIT_RED);
        assert_eq!(
            theme::joint_limit_colour(f64::NAN),
            theme::JOINT_AT_LIMIT_RED
        );
        let mid = theme::joint_limit_colour(0.06);
        assert!(mid.r() > 235 && mid.g() > 60 && mid.g() < 210, "{mid:?}");
    }

    #[test]
    fn rows_follow_the_plan_with_the_gripper_last() {
        use lilac_core::hsr::{ik, plan_from_camera_trajectory, pose_from_isometry};
        use lilac_core::hsr::{HsrConfiguration, HsrFk, IkConfig};
        let start = HsrConfiguration {
            head_tilt: -0.6,
            ..Default::default()
        };
        let cam = HsrFk::new(&start).odom_from_camera();
        // Step 1 is the highest hand pose there is (lift at 0.69, arm and wrist straight up): only
        // arm_lift at its upper limit reaches it.
        let poses: Vec<_> = [[0.3, -1.5, -0.3], [0.69, 0.0, 0.0]]
            .iter()
            .map(|[lift, flex, wrist]| {
                let q = [0.3, 0.0, 0.0, *lift, *flex, 0.0, *wrist, 0.2];
                pose_from_isometry(&(cam.inverse() * ik::forward(&q)))
            })
            .collect();
        let plan = plan_from_camera_trajectory(&poses, &start, &IkConfig::default());
        let rows = joint_rows(&plan, 1);
        assert_eq!(rows.len(), 9);
        assert_eq!(rows[8].name, "hand_motor_joint");
        assert_eq!(rows[0].limits, None);
        let lift = &rows[3];
        assert_eq!(lift.name, "arm_lift_joint");
        assert!(
            lift.margin_fraction.is_some_and(|m| m.abs() < 0.01),
            "{lift:?}"
        );
        assert_eq!(
            joint_rows(&plan, 0)[8].value,
            1.2,
            "the gripper is open at the grasp"
        );
        assert!(joint_rows(&plan, 5).is_empty());
    }
}
