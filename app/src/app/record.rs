//! Recording the user's edits (arrow, target box, instruction, notes, error label) in the session
//! file: [`StudioApp::record`] applies the panels' [`Change`]s to the episode's session entry,
//! autosaves, and asks for the predictions the edits made stale. A box edit (or its undo) first
//! resamples the query points inside the new box ([`StudioApp::resample_query_points`]), which
//! makes every prediction stale.

use super::StudioApp;
use crate::flow_worker::FlowSlot;
use crate::sessions::{session_kind, Change};

impl StudioApp {
    /// Records changes in the session and autosaves.
    pub fn record(&mut self, changes: Vec<Change>) {
        if changes.is_empty() {
            return;
        }
        let box_edited = changes
            .iter()
            .any(|c| matches!(c, Change::Arrow(e) | Change::Undo(e) if e.kind.is_box_edit()));
        if box_edited {
            self.resample_query_points();
        }
        let (Some(cur), Some(catalog)) = (&self.current, &self.catalog) else {
            return;
        };
        let own_bbox = cur.loaded.episode.target_bbox;
        let key = catalog.key();
        let entry = self.sessions.session_mut().episode_or_insert(
            &key,
            &cur.loaded.episode.id,
            cur.editor.mllm,
            &cur.loaded.episode.instruction,
        );
        let mut regenerate = Vec::new();
        for c in &changes {
            match c {
                Change::Arrow(e) | Change::Undo(e) if e.kind.is_box_edit() => {
                    regenerate = FlowSlot::ALL.to_vec()
                }
                Change::Arrow(_) | Change::Undo(_) if !regenerate.contains(&FlowSlot::Edited) => {
                    regenerate.push(FlowSlot::Edited)
                }
                Change::Asked(_) => {
                    for slot in [FlowSlot::Mllm, FlowSlot::Edited] {
                        if !regenerate.contains(&slot) {
                            regenerate.push(slot);
                        }
                    }
                }
                Change::Instruction(_) => regenerate = FlowSlot::ALL.to_vec(),
                _ => {}
            }
        }
        for c in changes {
            match c {
                Change::Arrow(e) | Change::Undo(e) if e.kind.is_box_edit() => {
                    let after = if matches!(c, Change::Undo(_)) {
                        e.box_before
                    } else {
                        e.box_after
                    };
                    if let Some(after) = after {
                        entry.edit_bbox(session_kind(e.kind), own_bbox, after);
                    }
                }
                Change::Arrow(e) => entry.edit_arrow(session_kind(e.kind), e.after),
                Change::Undo(e) => entry.edit_arrow(session_kind(e.kind), e.before),
                Change::Instruction(t) => entry.edit_instruction(&t),
                Change::Notes(t) => entry.set_notes(&t),
                Change::Label(l) => entry.set_error_label(l),
                Change::Asked(a) => entry.set_asked(a),
            }
        }
        self.sessions.save();
        self.request_flow(&regenerate);
    }

    /// Query points for the current target box: the episode's own when the box is its own (the
    /// ground-truth points, so the error against the ground truth still means something), else as
    /// many as before resampled inside the box on valid depth
    /// ([`lilac_core::query_points::resample_in_box`]). When the box holds too few valid-depth
    /// pixels the previous points stay and [`crate::app::CurrentEpisode::query_warning`] says why.
    pub fn resample_query_points(&mut self) {
        let Some(cur) = &mut self.current else { return };
        let Some(bbox) = cur.editor.bbox else { return };
        if Some(bbox) == cur.loaded.episode.target_bbox {
            cur.query_points = lilac_core::flow::default_query_points(&cur.loaded.episode, 32);
            cur.query_warning = None;
            return;
        }
        let n = if cur.query_points.is_empty() {
            32
        } else {
            cur.query_points.len()
        };
        let size = [cur.rgb.width(), cur.rgb.height()];
        match lilac_core::query_points::resample_in_box(bbox, n, size, cur.depth.as_deref()) {
            Ok(points) => {
                cur.query_points = points;
                cur.query_warning = None;
            }
            Err(e) => {
                cur.query_warning = Some(format!(
                    "Query points not moved: {e}. The flow shown is for the previous points; enlarge or move the box."
                ))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::app::PersistedState;
    use crate::editor::Handle;
    use crate::sessions::SessionStore;

    #[test]
    fn edits_autosave_and_reopen_restores_them() {
        let path =
            std::env::temp_dir().join(format!("lilac-app-session-{}.json", std::process::id()));
        let _ = std::fs::remove_file(&path);
        let mut app = StudioApp::with_state(PersistedState::default(), SessionStore::open(&path));
        app.open_bundled();
        assert!(app.errors.is_empty(), "{:?}", app.errors);
        let cur = app.current.as_mut().expect("the bundled scene opens");
        let id = cur.loaded.episode.id.clone();
        let edit = cur
            .editor
            .nudge(Handle::End, [5.0, -2.0])
            .expect("the first bundled episode has an arrow");
        let edited = cur.editor.edited;
        app.record(vec![
            Change::Arrow(edit),
            Change::Notes("end point too short".into()),
        ]);
        app.sessions.flush();
        assert_eq!(app.sessions.saves, 1);

        let saved = lilac_core::session::Session::load(&path).expect("the session was written");
        let entry = saved
            .episode("bundled:default-set", &id)
            .expect("an entry for the episode");
        assert_eq!(entry.edited_arrow, edited);
        assert_eq!(entry.history.len(), 1);
        assert_eq!(entry.notes, "end point too short");

        let mut reopened =
            StudioApp::with_state(PersistedState::default(), SessionStore::open(&path));
        reopened.open_bundled();
        let cur = reopened
            .current
            .as_ref()
            .expect("the bundled scene opens again");
        assert_eq!(cur.editor.edited, edited);
        assert!(cur.editor.is_modified());
        assert_eq!(cur.notes, "end point too short");
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn an_unreadable_session_is_reported_and_left_untouched() {
        let path =
            std::env::temp_dir().join(format!("lilac-app-bad-session-{}.json", std::process::id()));
        std::fs::write(&path, "{ not json").expect("write the test file");
        let mut app = StudioApp::with_state(PersistedState::default(), SessionStore::open(&path));
        assert!(app.sessions.last_error.is_some());
        app.open_bundled();
        let cur = app.current.as_mut().expect("the bundled scene opens");
        let edit = cur
            .editor
            .nudge(Handle::Start, [1.0, 0.0])
            .expect("an arrow to nudge");
        app.record(vec![Change::Arrow(edit)]);
        assert_eq!(app.sessions.saves, 0);
        assert!(app.sessions.last_error.is_some());
        assert_eq!(
            std::fs::read_to_string(&path).expect("still there"),
            "{ not json"
        );
        let _ = std::fs::remove_file(&path);
    }
}
