//! The step bar (bottom panel): first / back / play-pause / forward / last, the step slider, one
//! marker per step coloured by the plan's feasibility (red: blocks execution, yellow: at a joint
//! limit; the reasons on hover, a click seeks), loop, speed 0.25×–4× and real-time or evenly
//! spaced playback. Keys: `,` and `.` step back and forward.

use lilac_core::hsr::HsrPlan;

use crate::theme;
use crate::StudioApp;

/// The speeds offered.
pub const SPEEDS: [f32; 5] = [0.25, 0.5, 1.0, 2.0, 4.0];

/// The whole step bar; advances playback while playing.
pub fn step_bar_ui(app: &mut StudioApp, ui: &mut egui::Ui) {
    let h = app.horizon();
    let times = app.step_times_s();
    let mut seek = None;
    if !ui.ctx().egui_wants_keyboard_input() {
        let (back, forward) = ui.input_mut(|i| {
            (
                i.consume_key(egui::Modifiers::NONE, egui::Key::Comma),
                i.consume_key(egui::Modifiers::NONE, egui::Key::Period),
            )
        });
        if back {
            seek = Some(app.playback.step.saturating_sub(1));
        }
        if forward {
            seek = Some((app.playback.step + 1).min(h - 1));
        }
    }
    ui.horizontal(|ui| {
        if ui.button("|<").on_hover_text("First step").clicked() {
            seek = Some(0);
        }
        if ui.button("<").on_hover_text("Step back (,)").clicked() {
            seek = Some(app.playback.step.saturating_sub(1));
        }
        let label = if app.playback.playing {
            "Pause"
        } else {
            "Play"
        };
        if ui.button(label).clicked() {
            if !app.playback.playing && !app.state.play_loop && app.playback.step + 1 >= h {
                app.playback.seek(0, times.as_deref());
            }
            app.playback.playing = !app.playback.playing;
        }
        if ui.button(">").on_hover_text("Step forward (.)").clicked() {
            seek = Some((app.playback.step + 1).min(h - 1));
        }
        if ui.button(">|").on_hover_text("Last step").clicked() {
            seek = Some(h - 1);
        }
        let mut step = app.playback.step.min(h - 1);
        ui.add(egui::Slider::new(&mut step, 0..=h - 1).text("step"));
        if step != app.playback.step {
            seek = Some(step);
        }
        if let Some(s) = step_markers_ui(ui, app.robot_plan(), h, app.playback.step) {
            seek = Some(s);
        }
        ui.separator();
        ui.checkbox(&mut app.state.play_loop, "loop");
        egui::ComboBox::from_id_salt("play-speed")
            .width(60.0)
            .selected_text(format!("{}×", app.state.play_speed))
            .show_ui(ui, |ui| {
                for s in SPEEDS {
                    ui.selectable_value(&mut app.state.play_speed, s, format!("{s}×"));
                }
            })
            .response
            .on_hover_text("Playback speed");
        ui.checkbox(&mut app.state.play_real_time, "real time")
            .on_hover_text("Steps at the plan's own timing (else evenly spaced)");
        if !app.state.play_real_time {
            ui.add(egui::Slider::new(&mut app.state.play_rate_hz, 0.5..=12.0).text("steps/s"));
        }
    });
    if let Some(s) = seek {
        app.playback.seek(s, times.as_deref());
    }
    let dt_s = ui.input(|i| i.stable_dt as f64);
    if app.advance_playback(dt_s) {
        ui.ctx().request_repaint();
    }
}

/// One small square per step: red when an issue of the step's waypoints blocks execution
/// (unreachable, beyond a limit, not timed), yellow when a joint is at its limit, grey otherwise;
/// the current step is outlined. Hover gives the reasons; returns the step clicked.
pub fn step_markers_ui(
    ui: &mut egui::Ui,
    plan: Option<&HsrPlan>,
    horizon: usize,
    current: usize,
) -> Option<usize> {
    let mut clicked = None;
    ui.horizontal(|ui| {
        ui.spacing_mut().item_spacing.x = 2.0;
        for t in 0..horizon {
            let issues: Vec<String> = plan
                .map(|p| {
                    p.execution
                        .issues_of_step(t)
                        .map(|i| i.reason.to_string())
                        .collect()
                })
                .unwrap_or_default();
            let blocking = plan.is_some_and(|p| {
                p.execution
                    .issues_of_step(t)
                    .any(|i| i.reason.blocks_execution())
            });
            let fill = if blocking {
                theme::ERROR_RED
            } else if !issues.is_empty() {
                theme::JOINT_LIMIT_YELLOW
            } else {
                ui.visuals().widgets.inactive.bg_fill
            };
            let (rect, r) = ui.allocate_exact_size(egui::vec2(12.0, 12.0), egui::Sense::click());
            ui.painter().rect_filled(rect, 2.0, fill);
            if t == current {
                ui.painter().rect_stroke(
                    rect.expand(1.0),
                    2.0,
                    egui::Stroke::new(1.5, ui.visuals().strong_text_color()),
                    egui::StrokeKind::Outside,
                );
            }
            let text = if issues.is_empty() {
                format!("step {t}: no issue")
            } else {
                format!("step {t}:\n{}", issues.join("\n"))
            };
            let r = r.on_hover_text(text);
            if r.clicked() {
                clicked = Some(t);
            }
        }
    });
    clicked
}

#[cfg(test)]
mod tests {
    use crate::app::Playback;

    #[test]
    fn evenly_spaced_playback_loops_or_stops_at_the_last_step() {
        let mut p = Playback {
            playing: true,
            ..Default::default()
        };
        // 2 steps/s: 1.6 s is three steps on.
        p.advance(1.6, 4, 2.0, None, true);
        assert_eq!(p.step, 3);
        p.advance(0.5, 4, 2.0, None, true);
        assert_eq!(p.step, 0, "wraps");
        let mut p = Playback {
            playing: true,
            step: 2,
            ..Default::default()
        };
        p.advance(5.0, 4, 2.0, None, false);
        assert_eq!(p.step, 3);
        assert!(!p.playing, "stops at the end without loop");
    }

    #[test]
    fn real_time_playback_follows_the_plan_clock() {
        let times = [10.0, 11.0, 11.5, 14.0];
        let mut p = Playback {
            playing: true,
            ..Default::default()
        };
        p.advance(0.9, 4, 99.0, Some(&times), true);
        assert_eq!(p.step, 0);
        p.advance(0.2, 4, 99.0, Some(&times), true);
        assert_eq!(p.step, 1);
        p.advance(0.5, 4, 99.0, Some(&times), true);
        assert_eq!(p.step, 2, "1.6 s after step 0");
        p.advance(2.5, 4, 99.0, Some(&times), true);
        assert_eq!(p.step, 3, "4.1 s: the last step");
        p.advance(0.2, 4, 99.0, Some(&times), true);
        assert_eq!(p.step, 3, "4.3 s: held (the hold ends at 4.5 s)");
        p.advance(0.3, 4, 99.0, Some(&times), true);
        assert_eq!(p.step, 0, "loops after the hold");
        p.seek(2, Some(&times));
        assert_eq!((p.step, p.time_s, p.playing), (2, 1.5, false));
        // Times of the wrong length fall back to evenly spaced.
        let mut p = Playback {
            playing: true,
            ..Default::default()
        };
        p.advance(1.0, 4, 2.0, Some(&times[..2]), true);
        assert_eq!(p.step, 2);
    }
}
