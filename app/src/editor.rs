//! The arrow editor's document: the MLLM arrow as loaded, the edited arrow, the instruction, and
//! an undo/redo history. Pure logic, no UI, so it is unit tested.

use lilac_core::visual_prompt::Arrow;
use serde::{Deserialize, Serialize};

/// Which end of the arrow a handle moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Handle {
    Start,
    End,
}

/// What an edit did, for the history shown to the user and stored in the session.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum EditKind {
    MoveStart,
    MoveEnd,
    Nudge,
    Draw,
    Reset,
    Delete,
    /// The arrow became a new MLLM answer ("Ask MLLM").
    Ask,
    /// The suspicion ranking's suggested correction was accepted.
    Suggestion,
}

impl EditKind {
    pub fn as_str(self) -> &'static str {
        match self {
            EditKind::MoveStart => "move_start",
            EditKind::MoveEnd => "move_end",
            EditKind::Nudge => "nudge",
            EditKind::Draw => "draw",
            EditKind::Reset => "reset",
            EditKind::Delete => "delete",
            EditKind::Ask => "ask_mllm",
            EditKind::Suggestion => "accept_suggestion",
        }
    }
}

/// One recorded edit: the arrow before and after.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Edit {
    pub kind: EditKind,
    pub before: Option<Arrow>,
    pub after: Option<Arrow>,
}

/// The editable arrow with undo/redo.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ArrowEditor {
    /// The arrow as the MLLM drew it (`None` when it drew none).
    pub mllm: Option<Arrow>,
    /// The arrow being edited (`None` when there is none yet).
    pub edited: Option<Arrow>,
    undo: Vec<Edit>,
    redo: Vec<Edit>,
    /// Arrow at the start of an ongoing drag, so a drag is one undo step.
    drag_origin: Option<Option<Arrow>>,
}

impl ArrowEditor {
    /// An editor starting from the MLLM's arrow (or a previously edited one, when `edited` is given).
    pub fn new(mllm: Option<Arrow>, edited: Option<Arrow>) -> Self {
        Self {
            mllm,
            edited: edited.or(mllm),
            ..Default::default()
        }
    }

    /// An editor restored from a session: `edited` may be `None` (the arrow was removed).
    pub fn restored(mllm: Option<Arrow>, edited: Option<Arrow>) -> Self {
        Self {
            mllm,
            edited,
            ..Default::default()
        }
    }

    /// True when the edited arrow differs from the MLLM's.
    pub fn is_modified(&self) -> bool {
        self.edited != self.mllm
    }

    fn apply(&mut self, kind: EditKind, after: Option<Arrow>) -> Option<Edit> {
        if after == self.edited {
            return None;
        }
        let edit = Edit {
            kind,
            before: self.edited,
            after,
        };
        self.edited = after;
        self.undo.push(edit);
        self.redo.clear();
        Some(edit)
    }

    /// Moves one handle to `pos` during a drag (not yet recorded; call [`Self::end_drag`]).
    pub fn drag_handle(&mut self, handle: Handle, pos: [f64; 2]) {
        if self.drag_origin.is_none() {
            self.drag_origin = Some(self.edited);
        }
        if let Some(a) = &mut self.edited {
            match handle {
                Handle::Start => a.start = pos,
                Handle::End => a.end = pos,
            }
        }
    }

    /// Draws a fresh arrow during a drag from `start` to `end` (recorded at [`Self::end_drag`]).
    pub fn drag_new(&mut self, start: [f64; 2], end: [f64; 2]) {
        if self.drag_origin.is_none() {
            self.drag_origin = Some(self.edited);
        }
        self.edited = Some(Arrow::new(start, end));
    }

    /// Finishes a drag as one undoable edit; returns it when something changed.
    pub fn end_drag(&mut self, kind: EditKind) -> Option<Edit> {
        let origin = self.drag_origin.take()?;
        let after = self.edited;
        self.edited = origin;
        self.apply(kind, after)
    }

    /// Moves a handle by `(dx, dy)` pixels (keyboard nudge).
    pub fn nudge(&mut self, handle: Handle, delta: [f64; 2]) -> Option<Edit> {
        let mut a = self.edited?;
        match handle {
            Handle::Start => a.start = [a.start[0] + delta[0], a.start[1] + delta[1]],
            Handle::End => a.end = [a.end[0] + delta[0], a.end[1] + delta[1]],
        }
        self.apply(EditKind::Nudge, Some(a))
    }

    /// Back to the MLLM's arrow.
    pub fn reset(&mut self) -> Option<Edit> {
        self.apply(EditKind::Reset, self.mllm)
    }

    /// The suggested correction `arrow` becomes the edited arrow (one undoable edit).
    pub fn accept_suggestion(&mut self, arrow: Arrow) -> Option<Edit> {
        self.apply(EditKind::Suggestion, Some(arrow))
    }

    /// A new MLLM answer: `arrow` becomes the MLLM arrow and, as one undoable edit, the edited one.
    pub fn set_mllm(&mut self, arrow: Option<Arrow>) -> Option<Edit> {
        self.mllm = arrow;
        self.apply(EditKind::Ask, arrow)
    }

    /// Removes the edited arrow (the "no visual prompt" condition).
    pub fn delete(&mut self) -> Option<Edit> {
        self.apply(EditKind::Delete, None)
    }

    pub fn can_undo(&self) -> bool {
        !self.undo.is_empty()
    }

    pub fn can_redo(&self) -> bool {
        !self.redo.is_empty()
    }

    /// Undoes the last edit.
    pub fn undo(&mut self) -> Option<Edit> {
        let e = self.undo.pop()?;
        self.edited = e.before;
        self.redo.push(e);
        Some(e)
    }

    /// Redoes the last undone edit.
    pub fn redo(&mut self) -> Option<Edit> {
        let e = self.redo.pop()?;
        self.edited = e.after;
        self.undo.push(e);
        Some(e)
    }

    /// Number of edits that can be undone.
    pub fn history_len(&self) -> usize {
        self.undo.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arrow() -> Arrow {
        Arrow::new([10.0, 10.0], [50.0, 20.0])
    }

    #[test]
    fn drag_is_one_undo_step_and_redo_restores() {
        let mut ed = ArrowEditor::new(Some(arrow()), None);
        ed.drag_handle(Handle::End, [60.0, 20.0]);
        ed.drag_handle(Handle::End, [70.0, 25.0]);
        assert!(ed.end_drag(EditKind::MoveEnd).is_some());
        assert_eq!(ed.edited.map(|a| a.end), Some([70.0, 25.0]));
        assert_eq!(ed.history_len(), 1);
        assert!(ed.undo().is_some());
        assert_eq!(ed.edited, Some(arrow()));
        assert!(ed.redo().is_some());
        assert_eq!(ed.edited.map(|a| a.end), Some([70.0, 25.0]));
    }

    #[test]
    fn reset_returns_to_mllm_and_new_edit_clears_redo() {
        let mut ed = ArrowEditor::new(Some(arrow()), None);
        ed.nudge(Handle::Start, [1.0, 0.0]);
        assert!(ed.is_modified());
        ed.reset();
        assert!(!ed.is_modified());
        ed.undo();
        assert!(ed.can_redo());
        ed.nudge(Handle::End, [0.0, 1.0]);
        assert!(!ed.can_redo());
    }

    #[test]
    fn draw_where_mllm_gave_none() {
        let mut ed = ArrowEditor::new(None, None);
        assert!(ed.nudge(Handle::Start, [1.0, 1.0]).is_none());
        ed.drag_new([5.0, 5.0], [20.0, 5.0]);
        let e = ed.end_drag(EditKind::Draw);
        assert_eq!(e.map(|e| e.before), Some(None));
        assert_eq!(ed.edited, Some(Arrow::new([5.0, 5.0], [20.0, 5.0])));
        ed.undo();
        assert_eq!(ed.edited, None);
    }

    #[test]
    fn unchanged_drag_records_nothing() {
        let mut ed = ArrowEditor::new(Some(arrow()), None);
        ed.drag_handle(Handle::Start, [10.0, 10.0]);
        assert!(ed.end_drag(EditKind::MoveStart).is_none());
        assert!(!ed.can_undo());
    }
}
