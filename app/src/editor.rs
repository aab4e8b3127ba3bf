//! The prompt editor's document: the MLLM arrow as loaded, the edited arrow, the target box, and
//! one undo/redo history for arrow and box edits. Pure logic, no UI, so it is unit tested.
//!
//! A box drag keeps the box as it was when the button went down and applies the whole pointer
//! displacement to it ([`dragged_box`]): a move translates it (kept inside the image), a corner or
//! edge handle moves those sides (clamped to the image, at least [`MIN_BOX_PX`] wide and high; a
//! side dragged past the opposite one swaps with it).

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
    /// The target box dragged to a new place.
    MoveBox,
    /// The target box resized by a corner or edge handle.
    ResizeBox,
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
            EditKind::MoveBox => "move_box",
            EditKind::ResizeBox => "resize_box",
        }
    }

    /// Whether the edit changed the target box (the arrow stays as it was).
    pub fn is_box_edit(self) -> bool {
        matches!(self, EditKind::MoveBox | EditKind::ResizeBox)
    }
}

/// Smallest width and height of the target box, pixels.
pub const MIN_BOX_PX: f64 = 2.0;

/// One side of the box along an axis: the minimum (left, top) or the maximum (right, bottom).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    Min,
    Max,
}

/// What part of the target box a drag holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BoxGrip {
    /// The inside: the whole box moves.
    Move,
    /// A corner (both sides given) or an edge (one side given).
    Resize { x: Option<Side>, y: Option<Side> },
}

impl BoxGrip {
    /// The eight resize handles.
    pub const HANDLES: [BoxGrip; 8] = [
        BoxGrip::Resize {
            x: Some(Side::Min),
            y: Some(Side::Min),
        },
        BoxGrip::Resize {
            x: None,
            y: Some(Side::Min),
        },
        BoxGrip::Resize {
            x: Some(Side::Max),
            y: Some(Side::Min),
        },
        BoxGrip::Resize {
            x: Some(Side::Max),
            y: None,
        },
        BoxGrip::Resize {
            x: Some(Side::Max),
            y: Some(Side::Max),
        },
        BoxGrip::Resize {
            x: None,
            y: Some(Side::Max),
        },
        BoxGrip::Resize {
            x: Some(Side::Min),
            y: Some(Side::Max),
        },
        BoxGrip::Resize {
            x: Some(Side::Min),
            y: None,
        },
    ];

    /// Where the handle sits on `bbox`, pixels (the centre for [`BoxGrip::Move`]).
    pub fn position(self, bbox: [f64; 4]) -> [f64; 2] {
        let along = |side: Option<Side>, lo: f64, hi: f64| match side {
            Some(Side::Min) => lo,
            Some(Side::Max) => hi,
            None => (lo + hi) / 2.0,
        };
        match self {
            BoxGrip::Move => [(bbox[0] + bbox[2]) / 2.0, (bbox[1] + bbox[3]) / 2.0],
            BoxGrip::Resize { x, y } => [along(x, bbox[0], bbox[2]), along(y, bbox[1], bbox[3])],
        }
    }
}

/// `origin` (`[x_min, y_min, x_max, y_max]`) after dragging `grip` by `delta_px` in an image of
/// `image_size` pixels (see the module docs).
pub fn dragged_box(
    origin: [f64; 4],
    grip: BoxGrip,
    delta_px: [f64; 2],
    image_size: [u32; 2],
) -> [f64; 4] {
    let lo = -0.5;
    let hi = [image_size[0] as f64 - 0.5, image_size[1] as f64 - 0.5];
    match grip {
        BoxGrip::Move => {
            let mut b = origin;
            for axis in 0..2 {
                let (min, max) = (origin[axis], origin[axis + 2]);
                // Keep the box inside the image (a box larger than the image stays where it was).
                let d = if max - min >= hi[axis] - lo {
                    0.0
                } else {
                    delta_px[axis].clamp(lo - min, hi[axis] - max)
                };
                b[axis] = min + d;
                b[axis + 2] = max + d;
            }
            b
        }
        BoxGrip::Resize { x, y } => {
            let mut b = origin;
            for (axis, side) in [(0, x), (1, y)] {
                let Some(side) = side else { continue };
                let i = match side {
                    Side::Min => axis,
                    Side::Max => axis + 2,
                };
                b[i] = (origin[i] + delta_px[axis]).clamp(lo, hi[axis]);
                if b[axis] > b[axis + 2] {
                    b.swap(axis, axis + 2);
                }
                if b[axis + 2] - b[axis] < MIN_BOX_PX {
                    // Grow away from the side that moved, inside the image.
                    let (min, max) = if i == axis {
                        let max = b[axis + 2];
                        (
                            (max - MIN_BOX_PX).max(lo),
                            (max - MIN_BOX_PX).max(lo) + MIN_BOX_PX,
                        )
                    } else {
                        let min = b[axis];
                        (
                            (min + MIN_BOX_PX).min(hi[axis]) - MIN_BOX_PX,
                            (min + MIN_BOX_PX).min(hi[axis]),
                        )
                    };
                    b[axis] = min;
                    b[axis + 2] = max;
                }
            }
            b
        }
    }
}

/// One recorded edit: the arrow and the target box before and after (an arrow edit leaves the box
/// as it is, a box edit the arrow).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Edit {
    pub kind: EditKind,
    pub before: Option<Arrow>,
    pub after: Option<Arrow>,
    #[serde(default)]
    pub box_before: Option<[f64; 4]>,
    #[serde(default)]
    pub box_after: Option<[f64; 4]>,
}

/// The editable arrow and target box with undo/redo.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ArrowEditor {
    /// The arrow as the MLLM drew it (`None` when it drew none).
    pub mllm: Option<Arrow>,
    /// The arrow being edited (`None` when there is none yet).
    pub edited: Option<Arrow>,
    /// The target box in use, `[x_min, y_min, x_max, y_max]` pixels (`None`: the episode has none).
    #[serde(default)]
    pub bbox: Option<[f64; 4]>,
    undo: Vec<Edit>,
    redo: Vec<Edit>,
    /// Arrow at the start of an ongoing drag, so a drag is one undo step.
    drag_origin: Option<Option<Arrow>>,
    /// Box at the start of an ongoing box drag.
    #[serde(default)]
    box_drag_origin: Option<[f64; 4]>,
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
            box_before: self.bbox,
            box_after: self.bbox,
        };
        self.edited = after;
        self.undo.push(edit);
        self.redo.clear();
        Some(edit)
    }

    /// The box during a drag of `grip` by `delta_px` from where the drag started (recorded at
    /// [`Self::end_box_drag`]). Does nothing without a box.
    pub fn drag_box(&mut self, grip: BoxGrip, delta_px: [f64; 2], image_size: [u32; 2]) {
        let Some(current) = self.bbox else { return };
        let origin = *self.box_drag_origin.get_or_insert(current);
        self.bbox = Some(dragged_box(origin, grip, delta_px, image_size));
    }

    /// Whether a box drag is under way.
    pub fn dragging_box(&self) -> bool {
        self.box_drag_origin.is_some()
    }

    /// Finishes a box drag as one undoable edit; returns it when the box changed.
    pub fn end_box_drag(&mut self, kind: EditKind) -> Option<Edit> {
        let origin = self.box_drag_origin.take()?;
        let after = self.bbox;
        if after == Some(origin) {
            return None;
        }
        let edit = Edit {
            kind,
            before: self.edited,
            after: self.edited,
            box_before: Some(origin),
            box_after: after,
        };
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
        self.bbox = e.box_before;
        self.redo.push(e);
        Some(e)
    }

    /// Redoes the last undone edit.
    pub fn redo(&mut self) -> Option<Edit> {
        let e = self.redo.pop()?;
        self.edited = e.after;
        self.bbox = e.box_after;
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
    fn box_drags_share_the_undo_stack_with_arrow_edits() {
        let mut ed = ArrowEditor::new(Some(arrow()), None);
        ed.bbox = Some([10.0, 10.0, 30.0, 20.0]);
        let corner = BoxGrip::Resize {
            x: Some(Side::Max),
            y: Some(Side::Max),
        };
        ed.drag_box(corner, [5.0, 2.0], [100, 80]);
        ed.drag_box(corner, [10.0, 4.0], [100, 80]);
        assert!(ed.dragging_box());
        let e = ed
            .end_box_drag(EditKind::ResizeBox)
            .expect("the box changed");
        assert_eq!(e.box_before, Some([10.0, 10.0, 30.0, 20.0]));
        assert_eq!(ed.bbox, Some([10.0, 10.0, 40.0, 24.0]));
        ed.nudge(Handle::End, [1.0, 0.0]);
        assert_eq!(ed.history_len(), 2);
        ed.undo();
        assert_eq!(
            ed.bbox,
            Some([10.0, 10.0, 40.0, 24.0]),
            "an arrow undo keeps the box"
        );
        ed.undo();
        assert_eq!(ed.bbox, Some([10.0, 10.0, 30.0, 20.0]));
        assert_eq!(ed.edited, Some(arrow()));
        ed.redo();
        assert_eq!(ed.bbox, Some([10.0, 10.0, 40.0, 24.0]));
        // A drag that ends where it began records nothing.
        ed.drag_box(BoxGrip::Move, [0.0, 0.0], [100, 80]);
        assert!(ed.end_box_drag(EditKind::MoveBox).is_none());
    }

    #[test]
    fn dragged_boxes_stay_in_the_image_and_keep_a_minimum_size() {
        let b = [10.0, 10.0, 30.0, 20.0];
        // A move stops at the image's edge, size kept.
        assert_eq!(
            dragged_box(b, BoxGrip::Move, [-50.0, 100.0], [100, 80]),
            [-0.5, 69.5, 19.5, 79.5]
        );
        // The left edge dragged past the right one swaps sides.
        let left = BoxGrip::Resize {
            x: Some(Side::Min),
            y: None,
        };
        assert_eq!(
            dragged_box(b, left, [30.0, 7.0], [100, 80]),
            [30.0, 10.0, 40.0, 20.0]
        );
        // Collapsed to a line: at least MIN_BOX_PX wide.
        let r = dragged_box(b, left, [20.0, 0.0], [100, 80]);
        assert_eq!(r[2] - r[0], MIN_BOX_PX);
        // Off the image: clamped.
        let corner = BoxGrip::Resize {
            x: Some(Side::Max),
            y: Some(Side::Max),
        };
        assert_eq!(
            dragged_box(b, corner, [500.0, 500.0], [100, 80]),
            [10.0, 10.0, 99.5, 79.5]
        );
    }

    #[test]
    fn unchanged_drag_records_nothing() {
        let mut ed = ArrowEditor::new(Some(arrow()), None);
        ed.drag_handle(Handle::Start, [10.0, 10.0]);
        assert!(ed.end_drag(EditKind::MoveStart).is_none());
        assert!(!ed.can_undo());
    }
}
