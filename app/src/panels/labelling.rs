//! The labelling mode's bar (bottom): which queue, its filters, the position, one button per action
//! with its key, the current label and review comment, the competing labels of a disputed entry, and the
//! key settings; plus its dialogs (the annotator's name, asked once, and the reject comment). The logic
//! is in [`crate::app::labelling`].

use lilac_core::session::{LabelState, ReviewOutcome};

use crate::app::labelling::{LabelAction, QueueKind};
use crate::StudioApp;

/// The labelling bar.
pub fn labelling_ui(app: &mut StudioApp, ui: &mut egui::Ui) {
    let mut rebuild = false;
    ui.horizontal(|ui| {
        ui.strong("Labelling");
        for kind in QueueKind::ALL {
            if ui
                .selectable_label(app.labelling.kind == kind, kind.name())
                .clicked()
                && app.labelling.kind != kind
            {
                app.labelling.kind = kind;
                rebuild = true;
            }
        }
        ui.separator();
        rebuild |= filter_combo(
            ui,
            "task",
            &mut app.labelling.task,
            distinct(app.labelling.items.iter().filter_map(|i| i.task.clone())),
        );
        rebuild |= filter_combo(
            ui,
            "pre-label",
            &mut app.labelling.pre_label,
            distinct(
                app.labelling
                    .items
                    .iter()
                    .filter_map(|i| i.pre_label.clone()),
            ),
        );
        if ui.button("Rebuild").clicked() {
            rebuild = true;
        }
        ui.separator();
        let len = app.labelling.queue.len();
        let order = if app.labelling.scores.is_empty() {
            "set order"
        } else {
            "by suspicion"
        };
        match app.labelling.pos {
            Some(p) => ui.label(format!("{} / {len} ({order})", p + 1)),
            None => ui.label(format!("queue empty ({order})")),
        };
        ui.checkbox(&mut app.state.labelling.auto_advance, "auto-advance");
        if ui
            .checkbox(&mut app.state.labelling.show_recorded, "show recorded")
            .on_hover_text(
                "Show the categories recorded with the set (the synthetic benchmark's ground \
                 truth) while labelling. Off: blind labelling, so the check against them and \
                 the honeypots measure the labeller.",
            )
            .changed()
        {
            app.rebuild_queue();
        }
        ui.toggle_value(&mut app.labelling.show_settings, "Keys…");
        ui.label(
            egui::RichText::new(format!("annotator: {}", app.state.labelling.annotator)).weak(),
        );
    });
    if rebuild {
        app.rebuild_queue();
    }

    let review = app.labelling.kind == QueueKind::Review;
    ui.horizontal_wrapped(|ui| {
        let actions: Vec<LabelAction> = LabelAction::ALL
            .into_iter()
            .filter(|a| review || !matches!(a, LabelAction::Accept | LabelAction::Reject))
            .collect();
        for action in actions {
            let text = format!(
                "[{}] {}",
                app.state.labelling.key_text(action),
                action.name()
            );
            let selected = match action {
                LabelAction::Unsure => app.labelling.unsure_next,
                a => a.label().is_some() && a.label() == app.current.as_ref().and_then(|c| c.label),
            };
            if ui.selectable_label(selected, text).clicked() {
                app.labelling_action(action);
            }
        }
    });

    current_entry_ui(app, ui);
    if !app.labelling.message.is_empty() {
        ui.label(egui::RichText::new(&app.labelling.message).color(crate::theme::NOTICE_ORANGE));
    }
    if app.labelling.show_settings {
        settings_ui(app, ui);
    }
}

fn distinct(values: impl Iterator<Item = String>) -> Vec<String> {
    let mut v: Vec<String> = values.collect();
    v.sort();
    v.dedup();
    v
}

/// A combo box over `options` plus "any"; returns whether the choice changed.
fn filter_combo(
    ui: &mut egui::Ui,
    name: &str,
    value: &mut Option<String>,
    options: Vec<String>,
) -> bool {
    let before = value.clone();
    egui::ComboBox::from_label(name)
        .selected_text(value.clone().unwrap_or_else(|| "any".into()))
        .show_ui(ui, |ui| {
            ui.selectable_value(value, None, "any");
            for o in options {
                ui.selectable_value(value, Some(o.clone()), o);
            }
        });
    *value != before
}

/// The entry on screen: its state, label, annotator, review comment and competing labels.
fn current_entry_ui(app: &StudioApp, ui: &mut egui::Ui) {
    let (Some(cur), Some(catalog)) = (&app.current, &app.catalog) else {
        return;
    };
    let entry = app
        .sessions
        .session()
        .episode(&catalog.key(), &cur.loaded.episode.id);
    ui.horizontal_wrapped(|ui| {
        ui.label(format!("episode {}", cur.loaded.episode.id));
        let Some(e) = entry else {
            ui.label("state: todo");
            return;
        };
        ui.label(format!("state: {}", e.state.as_str()));
        if let Some(l) = e.error_label {
            let by = if e.annotator.is_empty() {
                String::new()
            } else {
                format!(" by {}", e.annotator)
            };
            let unsure = if e.unsure { " (unsure)" } else { "" };
            ui.label(format!("label: {}{by}{unsure}", l.as_str()));
        }
        if let Some(r) = &e.review {
            match &r.outcome {
                ReviewOutcome::Rejected { comment } if e.state == LabelState::Todo => {
                    ui.colored_label(
                        crate::theme::NOTICE_ORANGE,
                        format!("rejected by {}: {comment}", r.reviewer),
                    );
                }
                ReviewOutcome::Accepted => {
                    ui.label(format!("accepted by {}", r.reviewer));
                }
                ReviewOutcome::Rejected { .. } => {}
            }
        }
    });
    if let Some(e) = entry.filter(|e| !e.competing_labels.is_empty()) {
        ui.horizontal_wrapped(|ui| {
            ui.label("competing labels:");
            for c in &e.competing_labels {
                let unsure = if c.unsure { " (unsure)" } else { "" };
                ui.label(format!("{}: {}{unsure}", c.annotator, c.label.as_str()));
            }
        });
    }
}

/// The key settings: one row per action, click then press a key to remap.
fn settings_ui(app: &mut StudioApp, ui: &mut egui::Ui) {
    ui.separator();
    ui.horizontal_wrapped(|ui| {
        ui.label(
            "Click an action, then press its new key (arrow keys, Tab, Enter, Esc stay reserved):",
        );
        for action in LabelAction::ALL {
            let waiting = app.labelling.remapping == Some(action);
            let text = if waiting {
                format!("{}: press a key…", action.name())
            } else {
                format!(
                    "{}: {}",
                    action.name(),
                    app.state.labelling.key_text(action)
                )
            };
            if ui.selectable_label(waiting, text).clicked() {
                app.labelling.remapping = if waiting { None } else { Some(action) };
            }
        }
        if ui.button("Default keys").clicked() {
            app.state.labelling.keys.clear();
        }
        #[cfg(not(target_arch = "wasm32"))]
        {
            let l = ui.label("ranking (lilac labels rank --json > FILE):");
            ui.text_edit_singleline(&mut app.labelling.ranking_path)
                .labelled_by(l.id);
            if ui.button("Load").clicked() {
                let path = std::path::PathBuf::from(app.labelling.ranking_path.trim());
                app.load_ranking_file(&path);
            }
        }
        if ui.button("Change name…").clicked() {
            app.labelling.annotator_dialog = Some(app.state.labelling.annotator.clone());
        }
    });
}

/// The annotator-name and reject-comment dialogs.
pub fn labelling_dialogs_ui(app: &mut StudioApp, ctx: &egui::Context) {
    if let Some(mut name) = app.labelling.annotator_dialog.take() {
        let mut open = true;
        let mut done = false;
        egui::Window::new("Annotator")
            .collapsible(false)
            .resizable(false)
            .show(ctx, |ui| {
                let l = ui.label("Your name, recorded with every label and review:");
                let r = ui.text_edit_singleline(&mut name).labelled_by(l.id);
                r.request_focus();
                let enter = r.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
                ui.horizontal(|ui| {
                    done = (ui.button("OK").clicked() || enter) && !name.trim().is_empty();
                    if ui.button("Cancel").clicked() {
                        open = false;
                    }
                });
            });
        if done {
            app.state.labelling.annotator = name.trim().to_string();
            app.labelling.message.clear();
        } else if open {
            app.labelling.annotator_dialog = Some(name);
        }
    }
    if let Some(mut comment) = app.labelling.reject_comment.take() {
        let mut open = true;
        let mut done = false;
        egui::Window::new("Reject label")
            .collapsible(false)
            .resizable(false)
            .show(ctx, |ui| {
                let l = ui.label("Why is the label wrong? (shown to the next annotator)");
                ui.text_edit_multiline(&mut comment)
                    .labelled_by(l.id)
                    .request_focus();
                ui.horizontal(|ui| {
                    done = ui.button("Reject").clicked();
                    if ui.button("Cancel").clicked() {
                        open = false;
                    }
                });
            });
        if done {
            app.review(ReviewOutcome::Rejected { comment });
        } else if open {
            app.labelling.reject_comment = Some(comment);
        }
    }
}

#[cfg(test)]
mod tests {
    use egui_kittest::kittest::Queryable;
    use egui_kittest::Harness;
    use lilac_core::session::LabelState;
    use lilac_core::visual_prompt::PromptErrorLabel;

    use crate::app::labelling::{LabelAction, QueueKind};
    use crate::app::PersistedState;
    use crate::sessions::SessionStore;
    use crate::StudioApp;

    /// The bundled scenes in labelling mode, with a session file of its own and a named annotator.
    fn app(name: &str) -> (StudioApp, std::path::PathBuf) {
        let path = std::env::temp_dir().join(format!(
            "lilac-labelling-{name}-{}.json",
            std::process::id()
        ));
        let _ = std::fs::remove_file(&path);
        let mut state = PersistedState::default();
        state.labelling.annotator = "ann".into();
        let mut app = StudioApp::with_state(state, SessionStore::open(&path));
        app.open_bundled();
        assert!(app.errors.is_empty(), "{:?}", app.errors);
        app.set_labelling(true);
        (app, path)
    }

    /// The labelling bar and its dialogs, with the app's keys read each frame as in the window.
    fn harness(app: StudioApp) -> Harness<'static, StudioApp> {
        Harness::builder()
            .with_size(egui::vec2(1000.0, 220.0))
            .build_ui_state(
                |ui, app: &mut StudioApp| {
                    let ctx = ui.ctx().clone();
                    app.labelling_keys(&ctx);
                    super::labelling_ui(app, ui);
                    super::labelling_dialogs_ui(app, &ctx);
                },
                app,
            )
    }

    fn current_id(app: &StudioApp) -> String {
        app.current
            .as_ref()
            .map(|c| c.loaded.episode.id.clone())
            .unwrap_or_default()
    }

    fn entry(app: &StudioApp, id: &str) -> lilac_core::session::EpisodeSession {
        let key = app.catalog.as_ref().expect("a set is open").key();
        app.sessions
            .session()
            .episode(&key, id)
            .cloned()
            .expect("the episode has a session entry")
    }

    #[test]
    fn a_key_labels_through_the_session_and_advances() {
        let (app, path) = app("key");
        let mut h = harness(app);
        h.run();
        let first = current_id(h.state());
        assert_eq!(h.state().labelling.pos, Some(0));
        h.get_by_label_contains("[1] incorrect end point");
        h.key_press(egui::Key::Num2);
        h.run();
        let e = entry(h.state(), &first);
        assert_eq!(e.error_label, Some(PromptErrorLabel::OverlyShort));
        assert_eq!(e.state, LabelState::Labelled);
        assert_eq!(e.annotator, "ann");
        assert!(!e.labelled_at.is_empty());
        assert_eq!(h.state().labelling.pos, Some(1));
        assert_ne!(current_id(h.state()), first);
        // U then Space: the next one is correct and unsure; the file on disk has both.
        let second = current_id(h.state());
        h.key_press(egui::Key::U);
        h.run();
        h.key_press(egui::Key::Space);
        h.run();
        h.state_mut().sessions.flush();
        let saved = lilac_core::session::Session::load(&path).expect("autosaved");
        let key = h.state().catalog.as_ref().expect("open").key();
        let e = saved.episode(&key, &second).expect("saved entry");
        assert_eq!(e.error_label, Some(PromptErrorLabel::Ok));
        assert!(e.unsure);
        // P goes back; with auto-advance off a label stays put.
        h.key_press(egui::Key::P);
        h.run();
        assert_eq!(h.state().labelling.pos, Some(1));
        h.state_mut().state.labelling.auto_advance = false;
        h.key_press(egui::Key::Num6);
        h.run();
        assert_eq!(h.state().labelling.pos, Some(1));
        assert_eq!(
            entry(h.state(), &second).error_label,
            Some(PromptErrorLabel::NoVisualPrompt)
        );
        // With Ctrl held a digit does nothing (browser combos stay the browser's).
        h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Num3);
        h.run();
        assert_eq!(
            entry(h.state(), &second).error_label,
            Some(PromptErrorLabel::NoVisualPrompt)
        );
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn the_annotator_is_asked_once_and_labels_wait_for_the_name() {
        let path =
            std::env::temp_dir().join(format!("lilac-labelling-name-{}.json", std::process::id()));
        let _ = std::fs::remove_file(&path);
        let mut app = StudioApp::with_state(PersistedState::default(), SessionStore::open(&path));
        app.open_bundled();
        app.set_labelling(true);
        let mut h = harness(app);
        h.run();
        let first = current_id(h.state());
        h.key_press(egui::Key::Num1);
        h.run();
        assert_eq!(h.state().labelling.pos, Some(0), "no label without a name");
        h.get_by_role(egui::accesskit::Role::TextInput)
            .type_text("dana");
        h.run();
        h.get_by_label("OK").click();
        h.run();
        assert_eq!(h.state().state.labelling.annotator, "dana");
        assert!(h.state().labelling.annotator_dialog.is_none());
        h.key_press(egui::Key::Num1);
        h.run();
        assert_eq!(entry(h.state(), &first).annotator, "dana");
        let persisted = serde_json::to_string(&h.state().state).expect("the state serializes");
        let back: PersistedState = serde_json::from_str(&persisted).expect("and parses back");
        assert_eq!(back.labelling.annotator, "dana");
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn a_remapped_key_works_and_its_button_shows_it() {
        let (mut app, path) = app("remap");
        app.state
            .labelling
            .bind(LabelAction::ReversedDirection, egui::Key::K)
            .expect("K is free");
        let mut h = harness(app);
        h.run();
        h.get_by_label_contains("[K] reversed direction");
        let first = current_id(h.state());
        h.key_press(egui::Key::Num5);
        h.run();
        assert_eq!(h.state().labelling.pos, Some(0), "5 is no longer bound");
        h.key_press(egui::Key::K);
        h.run();
        assert_eq!(
            entry(h.state(), &first).error_label,
            Some(PromptErrorLabel::ReversedDirection)
        );
        assert_eq!(h.state().labelling.pos, Some(1));
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn review_accepts_and_a_rejected_label_returns_with_its_comment() {
        let (app, path) = app("review");
        let mut h = harness(app);
        h.run();
        let first = current_id(h.state());
        h.key_press(egui::Key::Num1);
        h.run();
        let second = current_id(h.state());
        h.key_press(egui::Key::Num4);
        h.run();
        h.state_mut().labelling.kind = QueueKind::Review;
        h.state_mut().rebuild_queue();
        h.run();
        assert_eq!(h.state().labelling.queue.len(), 2);
        assert_eq!(current_id(h.state()), first);
        h.key_press(egui::Key::A);
        h.run();
        assert_eq!(entry(h.state(), &first).state, LabelState::Reviewed);
        assert_eq!(current_id(h.state()), second);
        h.key_press(egui::Key::R);
        h.run();
        assert!(h.state().labelling.reject_comment.is_some());
        h.get_by_role(egui::accesskit::Role::MultilineTextInput)
            .type_text("start point is on the table");
        h.run();
        h.get_by_label("Reject").click();
        h.run();
        let e = entry(h.state(), &second);
        assert_eq!(e.state, LabelState::Todo);
        assert_eq!(e.error_label, Some(PromptErrorLabel::Invalid));
        h.state_mut().labelling.kind = QueueKind::Todo;
        h.state_mut().rebuild_queue();
        h.run();
        assert_eq!(
            current_id(h.state()),
            second,
            "back first in the to-do queue"
        );
        h.get_by_label_contains("rejected by ann: start point is on the table");
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn the_disputed_queue_shows_disputed_items_and_their_competing_labels() {
        let (mut app, path) = app("disputed");
        let id = app.catalog.as_ref().expect("open").entries[3].id.clone();
        let key = app.catalog.as_ref().expect("open").key();
        let e = app
            .sessions
            .session_mut()
            .episode_or_insert(&key, &id, None, "");
        e.label_as(PromptErrorLabel::Invalid, "bob", false);
        e.state = LabelState::Disputed;
        e.competing_labels = vec![lilac_core::session::LabelRecord {
            label: PromptErrorLabel::OverlyShort,
            annotator: "carol".into(),
            labelled_at: String::new(),
            unsure: true,
            source: String::new(),
        }];
        app.labelling.kind = QueueKind::Disputed;
        app.rebuild_queue();
        let mut h = harness(app);
        h.run();
        assert_eq!(h.state().labelling.queue, vec![3]);
        assert_eq!(current_id(h.state()), id);
        h.get_by_label_contains("state: disputed");
        h.get_by_label_contains("carol: overly_short (unsure)");
        h.key_press(egui::Key::Num2);
        h.run();
        let e = entry(h.state(), &id);
        assert_eq!(
            e.state,
            LabelState::Labelled,
            "a label resolves the dispute"
        );
        assert_eq!(e.error_label, Some(PromptErrorLabel::OverlyShort));
        let _ = std::fs::remove_file(&path);
    }

    /// A set of `n` synthetic 640×480 episodes (640 px squares squeezed to 480 rows, y coordinates scaled)
    /// in a temporary folder.
    fn set_640x480(n: u64) -> std::path::PathBuf {
        use lilac_core::synth::generate::{write_set, SynthConfig};
        let root = std::env::temp_dir().join(format!("lilac-labelling-640-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let cfg = SynthConfig {
            size_px: 640,
            ..SynthConfig::default()
        };
        write_set(&root, n, 11, &cfg, 0.0, 0.0, |_, _| {}).expect("the synthetic set is written");
        for i in 0..n {
            let dir = root
                .join("episodes")
                .join(lilac_core::synth::generate::episode_id(i));
            for name in ["rgb.png", "depth.png"] {
                let img = image::open(dir.join(name)).expect("a written image");
                img.resize_exact(640, 480, image::imageops::FilterType::Nearest)
                    .save(dir.join(name))
                    .expect("the resized image is written");
            }
            let json_path = dir.join("episode.json");
            let text = std::fs::read_to_string(&json_path).expect("episode.json");
            let mut v: serde_json::Value = serde_json::from_str(&text).expect("valid JSON");
            // Every image y coordinate (and fy, cy) scales by 480 / 640.
            let scale = |x: &mut serde_json::Value| {
                if let Some(f) = x.as_f64() {
                    *x = serde_json::json!(f * 0.75);
                }
            };
            v["camera"]["height"] = serde_json::json!(480);
            scale(&mut v["camera"]["fy"]);
            scale(&mut v["camera"]["cy"]);
            for b in ["target_bbox", "mllm_bbox"] {
                scale(&mut v[b][1]);
                scale(&mut v[b][3]);
            }
            scale(&mut v["visual_prompt"]["start"][1]);
            scale(&mut v["visual_prompt"]["end"][1]);
            if let Some(steps) = v["tracks"].as_array_mut() {
                for p in steps
                    .iter_mut()
                    .flat_map(|s| s.as_array_mut().into_iter().flatten())
                {
                    scale(&mut p[1]);
                }
            }
            std::fs::write(&json_path, v.to_string()).expect("episode.json is written");
        }
        root
    }

    /// Key → next episode shown, per scripted key press through kittest (median and max over the
    /// presses); reported, not asserted. `cargo test -p lilac-studio key_to_next -- --ignored --nocapture`.
    #[test]
    #[ignore = "measurement; run by hand"]
    fn key_to_next_episode_timing() {
        fn measure(mut app: StudioApp, what: &str, presses: usize) {
            app.state.labelling.annotator = "ann".into();
            app.set_labelling(true);
            // The labelling bar under the central image and 3D views, as in the window (texture upload
            // included; nothing is rasterised).
            let mut h = Harness::builder()
                .with_size(egui::vec2(1280.0, 800.0))
                .build_ui_state(
                    |ui, app: &mut StudioApp| {
                        let ctx = ui.ctx().clone();
                        app.labelling_keys(&ctx);
                        egui::Panel::bottom("labelling")
                            .show(ui, |ui| super::labelling_ui(app, ui));
                        egui::CentralPanel::default()
                            .show(ui, |ui| crate::panels::central::central_ui(app, ui));
                    },
                    app,
                );
            h.run();
            let mut ms = Vec::new();
            for k in 0..presses {
                let before = current_id(h.state());
                // Alternate N and P so a short queue never runs out.
                let key = if k % 2 == 0 {
                    egui::Key::N
                } else {
                    egui::Key::P
                };
                let t0 = web_time::Instant::now();
                h.key_press(key);
                h.run();
                ms.push(t0.elapsed().as_secs_f64() * 1e3);
                assert_ne!(current_id(h.state()), before, "the key moved on");
            }
            ms.sort_by(f64::total_cmp);
            let shape = h
                .state()
                .current
                .as_ref()
                .map(|c| (c.rgb.width(), c.rgb.height()))
                .unwrap_or_default();
            println!(
                "{what} ({}×{} px): key → next episode median {:.1} ms, max {:.1} ms over {presses} presses",
                shape.0,
                shape.1,
                ms[ms.len() / 2],
                ms[ms.len() - 1]
            );
        }
        let path = std::env::temp_dir().join(format!(
            "lilac-labelling-timing-{}.json",
            std::process::id()
        ));
        let _ = std::fs::remove_file(&path);
        let mut app = StudioApp::with_state(PersistedState::default(), SessionStore::open(&path));
        app.open_bundled();
        measure(app, "bundled scene", 20);
        let root = set_640x480(2);
        let mut app = StudioApp::with_state(PersistedState::default(), SessionStore::open(&path));
        app.open_path(root.clone());
        assert!(app.errors.is_empty(), "{:?}", app.errors);
        measure(app, "generated set", 20);
        let _ = std::fs::remove_dir_all(&root);
        let _ = std::fs::remove_file(&path);
    }
}
