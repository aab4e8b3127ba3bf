//! The keyboard labelling mode: a queue over the open set, built with core's
//! [`lilac_core::labels::queue`] (filter by label state, pre-label and task tag; worst suspicion
//! first when scores are known, else the set's order), and the actions its keys trigger.
//!
//! The queue is a snapshot taken when it is (re)built: labelling an episode does not remove it from
//! the list on screen, the position simply moves on (auto-advance). Rebuilding (a filter change, a
//! different queue, the Rebuild button) takes the new label states into account, so a rejected label
//! reappears in the to-do queue with its review comment.
//!
//! Every action writes through the session entry ([`lilac_core::session::EpisodeSession::label_as`],
//! [`lilac_core::session::EpisodeSession::review_label`]): state, annotator, time; the MLLM arrow and
//! the corrected arrow stay as they are. Keys are plain keys without modifiers (no Ctrl/Cmd combos,
//! which browsers reserve), remappable, and never the image view's arrow-editing keys.

use std::collections::{BTreeMap, HashMap};

use lilac_core::labels::queue::{
    build_queue, next_position, previous_position, QueueFilter, QueueItem,
};
use lilac_core::labels::suspicion::Suspicion;
use lilac_core::session::{LabelState, ReviewOutcome};
use lilac_core::visual_prompt::PromptErrorLabel;
use serde::{Deserialize, Serialize};

use super::StudioApp;
use crate::catalog::CatalogSource;

/// What a labelling key does.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LabelAction {
    IncorrectEndPoint,
    OverlyShort,
    IncorrectStartPoint,
    Invalid,
    ReversedDirection,
    NoVisualPrompt,
    Correct,
    Unsure,
    Next,
    Previous,
    Accept,
    Reject,
    /// Replace the edited arrow by the suspicion ranking's suggested correction (undoable).
    AcceptSuggestion,
}

impl LabelAction {
    /// All actions, the six categories first in the paper's order.
    pub const ALL: [LabelAction; 13] = [
        LabelAction::IncorrectEndPoint,
        LabelAction::OverlyShort,
        LabelAction::IncorrectStartPoint,
        LabelAction::Invalid,
        LabelAction::ReversedDirection,
        LabelAction::NoVisualPrompt,
        LabelAction::Correct,
        LabelAction::Unsure,
        LabelAction::Next,
        LabelAction::Previous,
        LabelAction::Accept,
        LabelAction::Reject,
        LabelAction::AcceptSuggestion,
    ];

    /// The category this action labels with, if it is a labelling action.
    pub fn label(self) -> Option<PromptErrorLabel> {
        Some(match self {
            LabelAction::IncorrectEndPoint => PromptErrorLabel::IncorrectEndPoint,
            LabelAction::OverlyShort => PromptErrorLabel::OverlyShort,
            LabelAction::IncorrectStartPoint => PromptErrorLabel::IncorrectStartPoint,
            LabelAction::Invalid => PromptErrorLabel::Invalid,
            LabelAction::ReversedDirection => PromptErrorLabel::ReversedDirection,
            LabelAction::NoVisualPrompt => PromptErrorLabel::NoVisualPrompt,
            LabelAction::Correct => PromptErrorLabel::Ok,
            _ => return None,
        })
    }

    pub fn name(self) -> &'static str {
        match self {
            LabelAction::IncorrectEndPoint => "incorrect end point",
            LabelAction::OverlyShort => "overly short",
            LabelAction::IncorrectStartPoint => "incorrect start point",
            LabelAction::Invalid => "invalid",
            LabelAction::ReversedDirection => "reversed direction",
            LabelAction::NoVisualPrompt => "no visual prompt",
            LabelAction::Correct => "correct",
            LabelAction::Unsure => "unsure",
            LabelAction::Next => "next",
            LabelAction::Previous => "previous",
            LabelAction::Accept => "accept",
            LabelAction::Reject => "reject",
            LabelAction::AcceptSuggestion => "accept suggested arrow",
        }
    }

    /// The default keys (egui key names).
    pub fn default_keys(self) -> &'static [&'static str] {
        match self {
            LabelAction::IncorrectEndPoint => &["1"],
            LabelAction::OverlyShort => &["2"],
            LabelAction::IncorrectStartPoint => &["3"],
            LabelAction::Invalid => &["4"],
            LabelAction::ReversedDirection => &["5"],
            LabelAction::NoVisualPrompt => &["6"],
            LabelAction::Correct => &["0", "Space"],
            LabelAction::Unsure => &["U"],
            LabelAction::Next => &["N"],
            LabelAction::Previous => &["P"],
            LabelAction::Accept => &["A"],
            LabelAction::Reject => &["R"],
            LabelAction::AcceptSuggestion => &["S"],
        }
    }
}

/// Keys the labelling mode never takes: the image view's arrow-editing keys and the dialog keys.
pub const RESERVED_KEYS: [egui::Key; 8] = [
    egui::Key::ArrowLeft,
    egui::Key::ArrowRight,
    egui::Key::ArrowUp,
    egui::Key::ArrowDown,
    egui::Key::Tab,
    egui::Key::Escape,
    egui::Key::Enter,
    egui::Key::Backspace,
];

/// Why a key cannot be bound.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum BindError {
    Reserved(egui::Key),
}

impl std::fmt::Display for BindError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BindError::Reserved(k) => write!(
                f,
                "{} is reserved (arrow editing or dialogs); pick another key",
                k.name()
            ),
        }
    }
}

/// The labelling settings, persisted with the app's state.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LabellingSettings {
    /// Name recorded with every label and review (asked once).
    pub annotator: String,
    /// Move to the next episode after a label or a review.
    pub auto_advance: bool,
    /// Remapped keys by action (egui key names); an action not listed has its default keys.
    pub keys: BTreeMap<LabelAction, Vec<String>>,
    /// Show the categories recorded with the set (the synthetic benchmark's ground truth) while
    /// labelling. Off by default: labelling is blind, so the statistics' check of human labels
    /// against the recorded ones, and its honeypots, measure the labeller. Automatic pre-labels
    /// from `lilac prompt` are always shown.
    pub show_recorded: bool,
}

impl Default for LabellingSettings {
    fn default() -> Self {
        Self {
            annotator: String::new(),
            auto_advance: true,
            keys: BTreeMap::new(),
            show_recorded: false,
        }
    }
}

impl LabellingSettings {
    /// The keys bound to `action` (unknown key names are skipped).
    pub fn keys_for(&self, action: LabelAction) -> Vec<egui::Key> {
        match self.keys.get(&action) {
            Some(names) => names
                .iter()
                .filter_map(|n| egui::Key::from_name(n))
                .collect(),
            None => action
                .default_keys()
                .iter()
                .filter_map(|n| egui::Key::from_name(n))
                .collect(),
        }
    }

    /// The keys as shown on a button (`0 / Space`).
    pub fn key_text(&self, action: LabelAction) -> String {
        let keys = self.keys_for(action);
        if keys.is_empty() {
            return "–".into();
        }
        keys.iter()
            .map(|k| k.symbol_or_name())
            .collect::<Vec<_>>()
            .join(" / ")
    }

    /// The action a key triggers, if any.
    pub fn action_of(&self, key: egui::Key) -> Option<LabelAction> {
        LabelAction::ALL
            .into_iter()
            .find(|a| self.keys_for(*a).contains(&key))
    }

    /// Binds `key` alone to `action`, taking it away from any other action.
    pub fn bind(&mut self, action: LabelAction, key: egui::Key) -> Result<(), BindError> {
        if RESERVED_KEYS.contains(&key) {
            return Err(BindError::Reserved(key));
        }
        for other in LabelAction::ALL {
            if other != action && self.keys_for(other).contains(&key) {
                let rest: Vec<String> = self
                    .keys_for(other)
                    .into_iter()
                    .filter(|k| *k != key)
                    .map(|k| k.name().to_string())
                    .collect();
                self.keys.insert(other, rest);
            }
        }
        self.keys.insert(action, vec![key.name().to_string()]);
        Ok(())
    }
}

/// Which queue is shown.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum QueueKind {
    /// Not labelled yet, or rejected.
    Todo,
    /// Labelled, waiting for review (A accepts, R rejects).
    Review,
    /// Annotators disagree: pick the label.
    Disputed,
    /// Every episode.
    All,
}

impl QueueKind {
    pub const ALL: [QueueKind; 4] = [
        QueueKind::Todo,
        QueueKind::Review,
        QueueKind::Disputed,
        QueueKind::All,
    ];

    pub fn name(self) -> &'static str {
        match self {
            QueueKind::Todo => "to do",
            QueueKind::Review => "review",
            QueueKind::Disputed => "disputed",
            QueueKind::All => "all",
        }
    }

    fn filter(self) -> QueueFilter {
        match self {
            QueueKind::Todo => QueueFilter::todo(),
            QueueKind::Review => QueueFilter::review(),
            QueueKind::Disputed => QueueFilter::disputed(),
            QueueKind::All => QueueFilter::default(),
        }
    }
}

/// The labelling mode's state (not persisted; its settings are, in
/// [`crate::app::PersistedState::labelling`]).
#[derive(Clone, Debug)]
pub struct Labelling {
    /// The mode is on (View → Labelling mode).
    pub enabled: bool,
    pub kind: QueueKind,
    /// Keep only this pre-label / task tag.
    pub pre_label: Option<String>,
    pub task: Option<String>,
    /// One item per catalog entry (same index).
    pub items: Vec<QueueItem>,
    /// Catalog indices in queue order.
    pub queue: Vec<usize>,
    /// Position in `queue`.
    pub pos: Option<usize>,
    /// Suspicion scores by episode id (from `lilac labels rank --json`); empty: set order.
    pub scores: HashMap<String, f64>,
    /// The ranking's top reason by episode id (the pre-label; else the recorded category).
    pub top_reasons: HashMap<String, String>,
    /// The ranking file's path field (settings).
    pub ranking_path: String,
    /// U pressed: the next label is recorded as unsure.
    pub unsure_next: bool,
    /// The reject dialog's comment while it is open.
    pub reject_comment: Option<String>,
    /// The annotator-name dialog's text while it is open.
    pub annotator_dialog: Option<String>,
    /// Waiting for a key to bind to this action (settings).
    pub remapping: Option<LabelAction>,
    pub show_settings: bool,
    /// The stats window is open.
    pub show_stats: bool,
    /// The last problem (bad key, no annotator), shown in the panel.
    pub message: String,
    /// The current arrow's suspicion, scored once per change of what it depends on (it reads the
    /// depth map and the flows) instead of in every frame that shows it.
    pub suspicion_memo: std::cell::RefCell<Option<(SuspicionKey, Option<Suspicion>)>>,
}

/// What [`StudioApp::current_suspicion`] depends on: the episode, its MLLM arrow and instruction,
/// and the generations of the two flows it compares.
#[derive(Clone, Debug, PartialEq)]
pub struct SuspicionKey {
    episode_id: String,
    arrow: Option<lilac_core::visual_prompt::Arrow>,
    bbox: Option<[f64; 4]>,
    instruction: String,
    no_arrow_generation: Option<u64>,
    mllm_generation: Option<u64>,
}

impl Default for Labelling {
    fn default() -> Self {
        Self {
            enabled: false,
            kind: QueueKind::Todo,
            pre_label: None,
            task: None,
            items: Vec::new(),
            queue: Vec::new(),
            pos: None,
            scores: HashMap::new(),
            top_reasons: HashMap::new(),
            ranking_path: String::new(),
            unsure_next: false,
            reject_comment: None,
            annotator_dialog: None,
            remapping: None,
            show_settings: false,
            show_stats: false,
            message: String::new(),
            suspicion_memo: std::cell::RefCell::new(None),
        }
    }
}

impl StudioApp {
    /// Turns the labelling mode on (building the queue and asking for the annotator's name once) or off.
    pub fn set_labelling(&mut self, enabled: bool) {
        self.labelling.enabled = enabled;
        if enabled {
            if self.state.labelling.annotator.trim().is_empty() {
                self.labelling.annotator_dialog = Some(String::new());
            }
            self.rebuild_queue();
        }
    }

    /// Re-reads every entry's label state, task tag and pre-label, and rebuilds the queue; shows its
    /// first episode.
    pub fn rebuild_queue(&mut self) {
        self.labelling.items = self.queue_items();
        let filter = QueueFilter {
            pre_label: self.labelling.pre_label.clone(),
            task: self.labelling.task.clone(),
            ..self.labelling.kind.filter()
        };
        self.labelling.queue = build_queue(&self.labelling.items, &filter);
        self.labelling.pos = None;
        self.go_to(next_position(None, self.labelling.queue.len()));
    }

    /// The queue's items: one per catalog entry, with its session state, task tag, recorded category
    /// (as the pre-label) and suspicion score.
    fn queue_items(&self) -> Vec<QueueItem> {
        let Some(catalog) = &self.catalog else {
            return Vec::new();
        };
        let key = catalog.key();
        let dataset = match &catalog.source {
            CatalogSource::Set(root) => lilac_core::format::Dataset::open(root).ok(),
            _ => None,
        };
        catalog
            .entries
            .iter()
            .enumerate()
            .map(|(i, e)| {
                let episode = match &dataset {
                    Some(d) => d.read_episode(&e.id).ok(),
                    None => catalog.load(i).ok().map(|l| l.episode),
                };
                let state = self
                    .sessions
                    .session()
                    .episode(&key, &e.id)
                    .map_or(LabelState::Todo, |s| s.state);
                QueueItem {
                    episode_id: e.id.clone(),
                    state,
                    task: episode
                        .as_ref()
                        .and_then(|ep| ep.tags.as_ref()?.get("task").cloned()),
                    pre_label: self.labelling.top_reasons.get(&e.id).cloned().or_else(|| {
                        episode
                            .as_ref()
                            .filter(|ep| {
                                ep.prompt_error_is_automatic() || !self.labelling_is_blind()
                            })
                            .and_then(|ep| ep.prompt_error())
                            .map(|l| l.as_str().to_string())
                    }),
                    score: self.labelling.scores.get(&e.id).copied(),
                }
            })
            .collect()
    }

    /// Takes the scores and top reasons of a ranking (`lilac labels rank --json` output) and rebuilds
    /// the queue worst first; returns how many episodes had a score.
    pub fn load_ranking_json(&mut self, text: &str) -> Result<usize, String> {
        let v: serde_json::Value =
            serde_json::from_str(text).map_err(|e| format!("not a ranking: {e}"))?;
        let episodes = v
            .get("episodes")
            .and_then(|e| e.as_array())
            .ok_or("not a ranking: no \"episodes\" list (use `lilac labels rank --json`)")?;
        let mut scores = HashMap::new();
        let mut reasons = HashMap::new();
        for e in episodes {
            let Some(id) = e.get("episode_id").and_then(|x| x.as_str()) else {
                continue;
            };
            if let Some(score) = e.get("score").and_then(|x| x.as_f64()) {
                scores.insert(id.to_string(), score);
            }
            let top = e
                .get("reasons")
                .and_then(|r| r.get(0))
                .and_then(|r| r.get("signal"))
                .and_then(|s| s.as_str());
            if let Some(top) = top {
                reasons.insert(id.to_string(), top.to_string());
            }
        }
        let n = scores.len();
        self.labelling.scores = scores;
        self.labelling.top_reasons = reasons;
        self.rebuild_queue();
        Ok(n)
    }

    /// Reads a ranking file (native builds; the web build has no file system).
    #[cfg(not(target_arch = "wasm32"))]
    pub fn load_ranking_file(&mut self, path: &std::path::Path) {
        let result = std::fs::read_to_string(path)
            .map_err(|e| format!("cannot read {}: {e}", path.display()))
            .and_then(|t| self.load_ranking_json(&t));
        self.labelling.message = match result {
            Ok(n) => format!("ranking: {n} scores from {}", path.display()),
            Err(e) => e,
        };
    }

    /// The catalog index of the queue's current episode.
    pub fn queue_current(&self) -> Option<usize> {
        self.labelling
            .pos
            .and_then(|p| self.labelling.queue.get(p).copied())
    }

    fn go_to(&mut self, pos: Option<usize>) {
        if pos == self.labelling.pos && self.current.is_some() {
            return;
        }
        self.labelling.pos = pos;
        self.labelling.unsure_next = false;
        if let Some(i) = self.queue_current() {
            if self.current.as_ref().map(|c| c.index) != Some(i) {
                self.select(i);
            }
        }
    }

    /// Applies a labelling action to the queue's current episode.
    pub fn labelling_action(&mut self, action: LabelAction) {
        let len = self.labelling.queue.len();
        match action {
            LabelAction::Next => self.go_to(next_position(self.labelling.pos, len)),
            LabelAction::Previous => self.go_to(previous_position(self.labelling.pos, len)),
            LabelAction::Unsure => {
                self.labelling.unsure_next = !self.labelling.unsure_next;
                let unsure = self.labelling.unsure_next;
                if let Some(entry) = self.current_entry_mut(false) {
                    if entry.error_label.is_some() {
                        entry.set_unsure(unsure);
                        self.sessions.save();
                    }
                }
            }
            LabelAction::Accept => {
                self.review(ReviewOutcome::Accepted);
            }
            LabelAction::Reject => {
                if self.labelled_current() {
                    self.labelling.reject_comment = Some(String::new());
                }
            }
            LabelAction::AcceptSuggestion => self.accept_suggestion(),
            _ => {
                if let Some(label) = action.label() {
                    self.label_current(label);
                }
            }
        }
    }

    fn labelled_current(&self) -> bool {
        let (Some(cur), Some(catalog)) = (&self.current, &self.catalog) else {
            return false;
        };
        self.sessions
            .session()
            .episode(&catalog.key(), &cur.loaded.episode.id)
            .is_some_and(|e| e.error_label.is_some())
    }

    /// The session entry of the episode on screen (created if `insert`).
    fn current_entry_mut(
        &mut self,
        insert: bool,
    ) -> Option<&mut lilac_core::session::EpisodeSession> {
        let (Some(cur), Some(catalog)) = (&self.current, &self.catalog) else {
            return None;
        };
        let key = catalog.key();
        let session = self.sessions.session_mut();
        if insert {
            Some(session.episode_or_insert(
                &key,
                &cur.loaded.episode.id,
                cur.editor.mllm,
                &cur.loaded.episode.instruction,
            ))
        } else {
            session.episode_mut(&key, &cur.loaded.episode.id)
        }
    }

    fn annotator_ready(&mut self) -> bool {
        if self.state.labelling.annotator.trim().is_empty() {
            self.labelling
                .annotator_dialog
                .get_or_insert_with(String::new);
            self.labelling.message = "enter your name first".into();
            false
        } else {
            true
        }
    }

    /// Labels the episode on screen as the annotator, then advances (if set).
    pub fn label_current(&mut self, label: PromptErrorLabel) {
        if !self.annotator_ready() {
            return;
        }
        let annotator = self.state.labelling.annotator.clone();
        let unsure = self.labelling.unsure_next;
        let Some(entry) = self.current_entry_mut(true) else {
            return;
        };
        entry.label_as(label, &annotator, unsure);
        let state = entry.state;
        self.sessions.save();
        if let Some(cur) = &mut self.current {
            cur.label = Some(label);
        }
        self.after_action(state);
    }

    /// Reviews the label on screen (accept, or reject with a comment), then advances (if set).
    pub fn review(&mut self, outcome: ReviewOutcome) {
        if !self.annotator_ready() {
            return;
        }
        let reviewer = self.state.labelling.annotator.clone();
        let Some(entry) = self.current_entry_mut(false) else {
            return;
        };
        if entry.error_label.is_none() {
            return;
        }
        entry.review_label(outcome, &reviewer);
        let state = entry.state;
        self.sessions.save();
        self.after_action(state);
    }

    fn after_action(&mut self, state: LabelState) {
        self.labelling.unsure_next = false;
        if let Some(item) = self
            .queue_current()
            .and_then(|i| self.labelling.items.get_mut(i))
        {
            item.state = state;
        }
        if self.state.labelling.auto_advance {
            let len = self.labelling.queue.len();
            self.go_to(next_position(self.labelling.pos, len));
        }
    }

    /// Reads the labelling keys pressed this frame (plain keys, no modifiers; nothing while a text
    /// field has the keyboard or a dialog is open) and applies their actions.
    pub fn labelling_keys(&mut self, ctx: &egui::Context) {
        if !self.labelling.enabled
            || self.labelling.reject_comment.is_some()
            || self.labelling.annotator_dialog.is_some()
            || ctx.egui_wants_keyboard_input()
        {
            return;
        }
        if let Some(action) = self.labelling.remapping {
            let pressed = ctx.input(|i| {
                i.events.iter().find_map(|e| match e {
                    egui::Event::Key {
                        key,
                        pressed: true,
                        modifiers,
                        ..
                    } if modifiers.is_none() => Some(*key),
                    _ => None,
                })
            });
            if let Some(key) = pressed {
                self.labelling.remapping = None;
                self.labelling.message = match self.state.labelling.bind(action, key) {
                    Ok(()) => format!("{} → {}", key.name(), action.name()),
                    Err(e) => e.to_string(),
                };
                ctx.input_mut(|i| i.consume_key(egui::Modifiers::NONE, key));
            }
            return;
        }
        let settings = &self.state.labelling;
        let actions: Vec<LabelAction> = ctx.input_mut(|i| {
            LabelAction::ALL
                .into_iter()
                .filter(|a| {
                    settings
                        .keys_for(*a)
                        .into_iter()
                        .any(|k| i.consume_key(egui::Modifiers::NONE, k))
                })
                .collect()
        });
        for a in actions {
            self.labelling_action(a);
        }
    }

    /// Whether categories recorded with the set are hidden: in the labelling mode unless
    /// *show recorded* is on ([`LabellingSettings::show_recorded`]).
    pub fn labelling_is_blind(&self) -> bool {
        self.labelling.enabled && !self.state.labelling.show_recorded
    }

    /// The suspicion of the episode's MLLM arrow, scored here from the flows the app already has
    /// (with and without the arrow), the same score as `lilac labels rank`; `None` before the
    /// no-arrow flow has arrived.
    ///
    /// Scored once per change of its inputs ([`SuspicionKey`]), remembered for the frames after.
    pub fn current_suspicion(&self) -> Option<Suspicion> {
        use crate::flow_worker::FlowSlot;
        use lilac_core::labels::suspicion::{score, SuspicionInput};
        let cur = self.current.as_ref()?;
        let result = |slot| self.flow.results.get(&slot);
        let ep = &cur.loaded.episode;
        let bbox = ep.mllm_bbox.or(ep.target_bbox);
        let key = SuspicionKey {
            episode_id: ep.id.clone(),
            arrow: cur.editor.mllm,
            bbox,
            instruction: cur.instruction.clone(),
            no_arrow_generation: result(FlowSlot::NoArrow).map(|r| r.generation),
            mllm_generation: result(FlowSlot::Mllm).map(|r| r.generation),
        };
        if let Some((k, s)) = self.labelling.suspicion_memo.borrow().as_ref() {
            if *k == key {
                return s.clone();
            }
        }
        let tracks = |slot| result(slot).and_then(|r| r.tracks.as_ref().ok());
        let scored = tracks(FlowSlot::NoArrow).map(|without| {
            score(&SuspicionInput {
                arrow: cur.editor.mllm,
                bbox,
                image_size: (cur.rgb.width(), cur.rgb.height()),
                instruction: &cur.instruction,
                flow_without_arrow: Some(without),
                flow_with_arrow: cur.editor.mllm.and_then(|_| tracks(FlowSlot::Mllm)),
                camera: Some(&cur.loaded.scene.camera),
                depth: cur.loaded.scene.depth.as_ref(),
                world_from_camera: ep.world_from_camera.as_ref(),
            })
        });
        *self.labelling.suspicion_memo.borrow_mut() = Some((key, scored.clone()));
        scored
    }

    /// Makes the suggested correction the edited arrow, as one undoable, recorded edit.
    pub fn accept_suggestion(&mut self) {
        let Some(s) = self.current_suspicion().and_then(|s| s.suggestion) else {
            self.labelling.message = "no suggested arrow for this episode".into();
            return;
        };
        let Some(cur) = &mut self.current else { return };
        if let Some(edit) = cur.editor.accept_suggestion(s) {
            self.record(vec![crate::sessions::Change::Arrow(edit)]);
        }
    }

    /// The current entry's review comment, if its label was rejected.
    pub fn rejection_comment(&self) -> Option<String> {
        let (cur, catalog) = (self.current.as_ref()?, self.catalog.as_ref()?);
        let entry = self
            .sessions
            .session()
            .episode(&catalog.key(), &cur.loaded.episode.id)?;
        match &entry.review.as_ref()?.outcome {
            ReviewOutcome::Rejected { comment } => Some(comment.clone()),
            ReviewOutcome::Accepted => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_keys_and_remapping() {
        let mut s = LabellingSettings::default();
        assert_eq!(
            s.action_of(egui::Key::Num1),
            Some(LabelAction::IncorrectEndPoint)
        );
        assert_eq!(s.action_of(egui::Key::Space), Some(LabelAction::Correct));
        assert_eq!(s.action_of(egui::Key::Num0), Some(LabelAction::Correct));
        assert_eq!(s.key_text(LabelAction::Correct), "0 / Space");
        s.bind(LabelAction::IncorrectEndPoint, egui::Key::N)
            .expect("N is free to bind");
        assert_eq!(
            s.action_of(egui::Key::N),
            Some(LabelAction::IncorrectEndPoint)
        );
        assert_eq!(s.action_of(egui::Key::Num1), None);
        assert!(s.keys_for(LabelAction::Next).is_empty());
        assert_eq!(
            s.bind(LabelAction::Next, egui::Key::ArrowRight),
            Err(BindError::Reserved(egui::Key::ArrowRight))
        );
        assert_eq!(
            s.action_of(egui::Key::Num5),
            Some(LabelAction::ReversedDirection)
        );
        let json = serde_json::to_string(&s).expect("settings serialize");
        let back: LabellingSettings = serde_json::from_str(&json).expect("and parse back");
        assert_eq!(back, s);
    }

    /// An app whose session is a fresh temporary file (the caller removes it).
    fn bundled_app(name: &str) -> (StudioApp, std::path::PathBuf) {
        let path = std::env::temp_dir().join(format!("lilac-{name}-{}.json", std::process::id()));
        let _ = std::fs::remove_file(&path);
        let app = StudioApp::with_state(
            crate::app::PersistedState::default(),
            crate::sessions::SessionStore::open(&path),
        );
        (app, path)
    }

    #[test]
    fn a_ranking_orders_the_queue_worst_first_and_sets_pre_labels() {
        let (mut app, path) = bundled_app("ranking");
        app.open_bundled();
        app.set_labelling(true);
        let ids: Vec<String> = app
            .catalog
            .as_ref()
            .expect("open")
            .entries
            .iter()
            .map(|e| e.id.clone())
            .collect();
        assert_eq!(app.labelling.queue[..2], [0, 1], "set order without scores");
        let ranking = serde_json::json!({"episodes": [
            {"episode_id": ids[0], "score": 0.1, "reasons": []},
            {"episode_id": ids[4], "score": 0.9, "reasons": [{"signal": "start_outside_box"}]},
            {"episode_id": ids[2], "score": 0.5, "reasons": []},
        ]});
        assert_eq!(app.load_ranking_json(&ranking.to_string()), Ok(3));
        assert_eq!(app.labelling.queue[..3], [4, 2, 0]);
        assert_eq!(app.current.as_ref().map(|c| c.index), Some(4));
        assert_eq!(
            app.labelling.items[4].pre_label.as_deref(),
            Some("start_outside_box")
        );
        assert!(app.load_ranking_json("{}").is_err());
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn labelling_is_blind_to_recorded_categories_unless_asked() {
        let (mut app, path) = bundled_app("blind");
        app.open_bundled();
        app.set_labelling(true);
        let recorded = app
            .catalog
            .as_ref()
            .and_then(|c| c.load(0).ok())
            .and_then(|l| l.episode.visual_prompt_error);
        assert_eq!(recorded.as_deref(), Some("incorrect_start_point"));
        assert_eq!(app.labelling.items[0].pre_label, None, "blind by default");
        app.state.labelling.show_recorded = true;
        app.rebuild_queue();
        assert_eq!(
            app.labelling.items[0].pre_label.as_deref(),
            Some("incorrect_start_point")
        );
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn the_remembered_suspicion_follows_the_arrow() {
        use crate::flow_worker::{FlowSlot, FlowWorker};
        let (mut app, path) = bundled_app("susp");
        let (predictor, _) = crate::app::default_predictor();
        app.flow.worker = Some(FlowWorker::new(predictor, || {}));
        app.open_bundled();
        let have = |app: &StudioApp| {
            [FlowSlot::NoArrow, FlowSlot::Mllm]
                .iter()
                .all(|s| app.flow.results.contains_key(s))
        };
        for _ in 0..1000 {
            app.poll_flow();
            if have(&app) {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        assert!(have(&app), "the flows arrived");
        let fresh = |app: &StudioApp| {
            *app.labelling.suspicion_memo.borrow_mut() = None;
            app.current_suspicion()
        };
        let first = app.current_suspicion().expect("scored");
        assert_eq!(app.current_suspicion().as_ref(), Some(&first), "remembered");
        assert_eq!(
            fresh(&app).as_ref(),
            Some(&first),
            "the same as scoring again"
        );
        // A reversed MLLM arrow is scored again, not answered from memory.
        let cur = app.current.as_mut().expect("open");
        let a = cur
            .editor
            .mllm
            .expect("the bundled episode has an MLLM arrow");
        cur.editor
            .set_mllm(Some(lilac_core::visual_prompt::Arrow::new(a.end, a.start)));
        let reversed = app.current_suspicion().expect("scored");
        assert_ne!(reversed, first);
        assert_eq!(fresh(&app), Some(reversed));
        let _ = std::fs::remove_file(&path);
    }
}
