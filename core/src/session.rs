//! Editing sessions: what a person changed per episode (arrow edits, instruction, notes, error label),
//! saved as JSON with `"schema_version": 2`.
//!
//! Schema 2 adds the labelling workflow to each entry: who labelled it and when (RFC 3339), a state
//! ([`LabelState`]: todo → labelled → reviewed, or disputed after a merge of disagreeing files), an
//! `unsure` flag, a review outcome (accepted, or rejected with a comment) and, for disputed entries, the
//! competing labels. Every new field has a default, so a schema-1 file parses as is; [`migrate_v1`] then
//! derives the state from the old `error_label`. [`SessionFile`] opens a schema-1 file without touching
//! it and, at its first save, copies the original to `<name>.v1.bak` before writing schema 2.
//!
//! Loading is linear in the number of entries: the duplicate check uses a hash set.
//!
//! Files are written atomically ([`Session::save_atomic`]: `path.tmp`, fsync, rename). A [`SessionFile`]
//! remembers whether loading its path failed and then refuses to save there, so a file we could not read
//! is never overwritten. [`Session::to_json_string`] / [`Session::from_json_str`] serve the web build,
//! which keeps sessions in local storage. The app decides the path (by default under `sessions/`).

use std::collections::HashSet;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::visual_prompt::{Arrow, PromptErrorLabel};

/// The session schema this build reads and writes.
pub const SESSION_SCHEMA_VERSION: u32 = 2;

/// Where an entry is in the labelling workflow.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LabelState {
    /// Not labelled yet (or a rejected label sent back).
    #[default]
    Todo,
    /// Labelled, not reviewed.
    Labelled,
    /// Labelled and accepted by a reviewer.
    Reviewed,
    /// Annotators disagree ([`EpisodeSession::competing_labels`]); needs a decision.
    Disputed,
}

impl LabelState {
    pub const ALL: [LabelState; 4] = [
        LabelState::Todo,
        LabelState::Labelled,
        LabelState::Reviewed,
        LabelState::Disputed,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            LabelState::Todo => "todo",
            LabelState::Labelled => "labelled",
            LabelState::Reviewed => "reviewed",
            LabelState::Disputed => "disputed",
        }
    }
}

/// One annotator's label of an episode (kept for disputed entries).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct LabelRecord {
    pub label: PromptErrorLabel,
    #[serde(default)]
    pub annotator: String,
    /// RFC 3339 UTC.
    #[serde(default)]
    pub labelled_at: String,
    #[serde(default)]
    pub unsure: bool,
    /// The session file it came from (set by a merge).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub source: String,
}

/// Another file's entry for the same episode, kept by a merge.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MergedVariant {
    /// The session file it came from.
    pub source: String,
    pub entry: Box<EpisodeSession>,
}

/// A reviewer's decision on a label.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "outcome", rename_all = "snake_case")]
pub enum ReviewOutcome {
    Accepted,
    Rejected { comment: String },
}

/// A review of an entry's label.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Review {
    #[serde(flatten)]
    pub outcome: ReviewOutcome,
    #[serde(default)]
    pub reviewer: String,
    /// RFC 3339 UTC.
    #[serde(default)]
    pub reviewed_at: String,
    /// The label that was reviewed.
    pub label: PromptErrorLabel,
}

/// Folder (relative to the working directory) where the app keeps sessions by default.
pub const DEFAULT_SESSION_DIR: &str = "sessions";

/// What an edit did.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EditKind {
    /// A new arrow drawn from scratch.
    Draw,
    /// The start point dragged.
    MoveStart,
    /// The end point dragged.
    MoveEnd,
    /// The whole arrow dragged.
    Translate,
    /// The arrow removed (the "no visual prompt" condition).
    Delete,
    /// Back to the MLLM's arrow.
    ResetToMllm,
    /// The instruction text changed (the arrow is unchanged).
    Instruction,
    /// An MLLM (or the offline proposer) was asked again from the app; its answer became the arrow.
    AskMllm,
    /// The suspicion ranking's suggested correction became the arrow.
    AcceptSuggestion,
    /// The target box dragged to a new place (its size kept).
    MoveBox,
    /// The target box resized by a corner or edge handle.
    ResizeBox,
}

impl EditKind {
    /// Whether the edit changed the target box (the arrow is unchanged).
    pub fn is_box_edit(self) -> bool {
        matches!(self, EditKind::MoveBox | EditKind::ResizeBox)
    }
}

/// An answer to "Ask MLLM" asked from the app: it replaces the episode's recorded arrow as the MLLM
/// arrow of this entry (the episode file itself is not changed).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AskedPrompt {
    /// `model/prompt_id`, e.g. `gpt-4o/arrow-v1`, or `offline-flow/arrow-v1`.
    pub source: String,
    /// The answer's arrow in pixels, `None` when no arrow could be parsed.
    pub arrow: Option<Arrow>,
    /// The answer's target box, `[x_min, y_min, x_max, y_max]` pixels, when usable.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bbox: Option<[f64; 4]>,
    /// The automatic pre-label (`no_visual_prompt`, `invalid`) that a person confirms.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pre_label: Option<PromptErrorLabel>,
    /// RFC 3339 UTC.
    pub asked_at: String,
}

/// One entry of an episode's edit history.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Edit {
    pub kind: EditKind,
    pub before: Option<Arrow>,
    pub after: Option<Arrow>,
    /// For [`EditKind::Instruction`]: the text before and after.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub instruction_before: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub instruction_after: Option<String>,
    /// For box edits ([`EditKind::is_box_edit`]): the target box before and after,
    /// `[x_min, y_min, x_max, y_max]` pixels (`None` before: the episode's own box).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bbox_before: Option<[f64; 4]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bbox_after: Option<[f64; 4]>,
    /// RFC 3339 UTC.
    pub timestamp: String,
}

impl Edit {
    /// An edit of the arrow alone (no instruction or box change) at `timestamp` (RFC 3339 UTC).
    pub fn arrow_change(
        kind: EditKind,
        before: Option<Arrow>,
        after: Option<Arrow>,
        timestamp: &str,
    ) -> Self {
        Self {
            kind,
            before,
            after,
            instruction_before: None,
            instruction_after: None,
            bbox_before: None,
            bbox_after: None,
            timestamp: timestamp.to_string(),
        }
    }
}

/// A person's work on one episode, keyed by `set_path` + `episode_id`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeSession {
    /// The Robot Flow set's root as the app opened it.
    pub set_path: String,
    pub episode_id: String,
    /// The arrow recorded in the episode (the MLLM's), `None` when it drew none.
    pub mllm_arrow: Option<Arrow>,
    /// The arrow in use after editing, `None` when there is none. Starts equal to `mllm_arrow`.
    pub edited_arrow: Option<Arrow>,
    /// The target box in use after a box edit, `[x_min, y_min, x_max, y_max]` pixels; `None`
    /// while the episode's own box is unedited. The query points are resampled inside it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub edited_bbox: Option<[f64; 4]>,
    /// The episode's own instruction.
    pub original_instruction: String,
    /// The instruction in use after editing. Starts equal to `original_instruction`.
    pub edited_instruction: String,
    #[serde(default)]
    pub history: Vec<Edit>,
    #[serde(default)]
    pub notes: String,
    /// A person's label of the MLLM arrow's error category.
    #[serde(default)]
    pub error_label: Option<PromptErrorLabel>,
    /// Schema 2: who set `error_label` (empty when unknown, e.g. migrated from schema 1).
    #[serde(default)]
    pub annotator: String,
    /// Schema 2: when `error_label` was set, RFC 3339 UTC (empty when unknown).
    #[serde(default)]
    pub labelled_at: String,
    /// Schema 2: the annotator marked the label as unsure.
    #[serde(default)]
    pub unsure: bool,
    /// Schema 2: the workflow state.
    #[serde(default)]
    pub state: LabelState,
    /// Schema 2: the latest review (a rejected one stays here, with its comment, while the entry is back
    /// in the queue).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub review: Option<Review>,
    /// Schema 2: when a merge found labels of this episode in more than one file, each file's label
    /// (the entry is disputed when they differ).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub competing_labels: Vec<LabelRecord>,
    /// Schema 2: entries of the same episode from other merged files whose edits, notes or review differ
    /// from this one's, kept whole so that a merge loses nothing.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub merged_variants: Vec<MergedVariant>,
    /// The latest "Ask MLLM" answer from the app, when asked; its arrow is then `mllm_arrow`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub asked: Option<AskedPrompt>,
    pub created: String,
    pub modified: String,
}

impl EpisodeSession {
    /// A fresh, unedited entry.
    pub fn new(
        set_path: &str,
        episode_id: &str,
        mllm_arrow: Option<Arrow>,
        instruction: &str,
    ) -> Self {
        let now = now_rfc3339();
        Self {
            set_path: set_path.to_string(),
            episode_id: episode_id.to_string(),
            mllm_arrow,
            edited_arrow: mllm_arrow,
            edited_bbox: None,
            original_instruction: instruction.to_string(),
            edited_instruction: instruction.to_string(),
            history: Vec::new(),
            notes: String::new(),
            error_label: None,
            annotator: String::new(),
            labelled_at: String::new(),
            unsure: false,
            state: LabelState::Todo,
            review: None,
            competing_labels: Vec::new(),
            merged_variants: Vec::new(),
            asked: None,
            created: now.clone(),
            modified: now,
        }
    }

    /// Whether the arrow or the instruction differs from the episode's.
    pub fn is_edited(&self) -> bool {
        self.edited_arrow != self.mllm_arrow
            || self.edited_instruction != self.original_instruction
            || self.edited_bbox.is_some()
    }

    /// Sets the arrow, recording the edit (no-op if unchanged).
    pub fn edit_arrow(&mut self, kind: EditKind, after: Option<Arrow>) {
        if after == self.edited_arrow {
            return;
        }
        let timestamp = now_rfc3339();
        self.history.push(Edit::arrow_change(
            kind,
            self.edited_arrow,
            after,
            &timestamp,
        ));
        self.edited_arrow = after;
        self.modified = timestamp;
    }

    /// Sets the target box (a box edit, `kind` one of [`EditKind::is_box_edit`]), recording the
    /// edit; `before` is the box in use until now (the episode's own when never edited). No-op if
    /// unchanged.
    pub fn edit_bbox(&mut self, kind: EditKind, before: Option<[f64; 4]>, after: [f64; 4]) {
        let before = self.edited_bbox.or(before);
        if before == Some(after) {
            return;
        }
        let timestamp = now_rfc3339();
        self.history.push(Edit {
            kind,
            before: self.edited_arrow,
            after: self.edited_arrow,
            instruction_before: None,
            instruction_after: None,
            bbox_before: before,
            bbox_after: Some(after),
            timestamp: timestamp.clone(),
        });
        self.edited_bbox = Some(after);
        self.modified = timestamp;
    }

    /// Records a new MLLM answer: its arrow becomes both the MLLM arrow and (as one recorded edit)
    /// the arrow in use, so the flow is regenerated from it and the edit can be traced.
    pub fn set_asked(&mut self, asked: AskedPrompt) {
        self.edit_arrow(EditKind::AskMllm, asked.arrow);
        self.mllm_arrow = asked.arrow;
        self.modified = asked.asked_at.clone();
        self.asked = Some(asked);
    }

    /// Back to the MLLM's arrow.
    pub fn reset_arrow(&mut self) {
        self.edit_arrow(EditKind::ResetToMllm, self.mllm_arrow);
    }

    /// Sets the instruction, recording the edit (no-op if unchanged).
    pub fn edit_instruction(&mut self, text: &str) {
        if text == self.edited_instruction {
            return;
        }
        let timestamp = now_rfc3339();
        self.history.push(Edit {
            kind: EditKind::Instruction,
            before: self.edited_arrow,
            after: self.edited_arrow,
            instruction_before: Some(self.edited_instruction.clone()),
            instruction_after: Some(text.to_string()),
            bbox_before: None,
            bbox_after: None,
            timestamp: timestamp.clone(),
        });
        self.edited_instruction = text.to_string();
        self.modified = timestamp;
    }

    /// Undoes the last edit; returns it, or `None` when the history is empty.
    pub fn undo(&mut self) -> Option<Edit> {
        let edit = self.history.pop()?;
        self.edited_arrow = edit.before;
        if let Some(before) = &edit.instruction_before {
            self.edited_instruction = before.clone();
        }
        if edit.kind.is_box_edit() {
            self.edited_bbox = edit.bbox_before;
        }
        self.modified = now_rfc3339();
        Some(edit)
    }

    /// Sets the notes.
    pub fn set_notes(&mut self, notes: &str) {
        if notes != self.notes {
            self.notes = notes.to_string();
            self.modified = now_rfc3339();
        }
    }

    /// Sets (or clears) the error label, keeping the annotator unknown (the inspector's drop-down).
    /// The state follows: labelled with a label, todo without.
    pub fn set_error_label(&mut self, label: Option<PromptErrorLabel>) {
        if label != self.error_label {
            self.error_label = label;
            let now = now_rfc3339();
            self.labelled_at = if label.is_some() {
                now.clone()
            } else {
                String::new()
            };
            self.state = if label.is_some() {
                LabelState::Labelled
            } else {
                LabelState::Todo
            };
            self.modified = now;
        }
    }

    /// Labels the entry as `annotator` (the labelling queue): sets the label, annotator, time and
    /// unsure flag; the entry becomes labelled (a disputed one is resolved by this label, its competing
    /// labels kept).
    pub fn label_as(&mut self, label: PromptErrorLabel, annotator: &str, unsure: bool) {
        let now = now_rfc3339();
        self.error_label = Some(label);
        self.annotator = annotator.to_string();
        self.labelled_at = now.clone();
        self.unsure = unsure;
        self.state = LabelState::Labelled;
        self.modified = now;
    }

    /// Toggles the unsure flag.
    pub fn set_unsure(&mut self, unsure: bool) {
        if unsure != self.unsure {
            self.unsure = unsure;
            self.modified = now_rfc3339();
        }
    }

    /// Records a review of the current label: accepted makes the entry reviewed, rejected sends it back
    /// to the queue (todo) with the comment, keeping the rejected label for the next annotator to see.
    /// Does nothing without a label.
    pub fn review_label(&mut self, outcome: ReviewOutcome, reviewer: &str) {
        let Some(label) = self.error_label else {
            return;
        };
        let now = now_rfc3339();
        self.state = match outcome {
            ReviewOutcome::Accepted => LabelState::Reviewed,
            ReviewOutcome::Rejected { .. } => LabelState::Todo,
        };
        self.review = Some(Review {
            outcome,
            reviewer: reviewer.to_string(),
            reviewed_at: now.clone(),
            label,
        });
        self.modified = now;
    }

    /// The entry's current label as a record (`None` without a label).
    pub fn label_record(&self) -> Option<LabelRecord> {
        Some(LabelRecord {
            label: self.error_label?,
            annotator: self.annotator.clone(),
            labelled_at: self.labelled_at.clone(),
            unsure: self.unsure,
            source: String::new(),
        })
    }
}

/// Brings a parsed schema-1 session to schema 2 in memory: entries with a label become `labelled`
/// (their time is the entry's `modified`, the annotator unknown).
pub fn migrate_v1(session: &mut Session) {
    for e in &mut session.episodes {
        if e.error_label.is_some() && e.state == LabelState::Todo {
            e.state = LabelState::Labelled;
            if e.labelled_at.is_empty() {
                e.labelled_at = e.modified.clone();
            }
        }
    }
    session.schema_version = SESSION_SCHEMA_VERSION;
}

/// A session file: all episode entries of one person's work.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Session {
    pub schema_version: u32,
    pub created: String,
    pub modified: String,
    #[serde(default)]
    pub episodes: Vec<EpisodeSession>,
}

impl Default for Session {
    fn default() -> Self {
        Self::new()
    }
}

/// Why a session could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    #[error("{path}: cannot read session: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: cannot write session: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not a valid session file: {message}")]
    Malformed { path: PathBuf, message: String },
    /// The file parses but its entries are inconsistent.
    #[error("{path}: not a valid session file: {source}")]
    Inconsistent {
        path: PathBuf,
        #[source]
        source: SessionCheckError,
    },
    #[error(
        "{path}: session schema_version {found} is newer than this build supports ({SESSION_SCHEMA_VERSION}); \
         update LILAC Studio to open it"
    )]
    NewerSchema { path: PathBuf, found: u64 },
    #[error("{path}: refusing to save: {reason}")]
    SaveRefused { path: PathBuf, reason: String },
}

/// Why a parsed session's entries are inconsistent ([`SessionError::Inconsistent`]).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum SessionCheckError {
    #[error("episodes[{index}] has an empty episode_id")]
    EmptyEpisodeId { index: usize },
    #[error("episodes[{index}] ({episode_id}) holds an arrow or box with a non-finite point or one beyond ±1e6 px")]
    NonFiniteArrow { index: usize, episode_id: String },
    #[error("episodes[{index}]: episode {episode_id:?} of set {set_path:?} appears twice")]
    Duplicate {
        index: usize,
        episode_id: String,
        set_path: String,
    },
}

impl Session {
    /// An empty session stamped now.
    pub fn new() -> Self {
        let now = now_rfc3339();
        Self {
            schema_version: SESSION_SCHEMA_VERSION,
            created: now.clone(),
            modified: now,
            episodes: Vec::new(),
        }
    }

    /// The entry for an episode, if any.
    pub fn episode(&self, set_path: &str, episode_id: &str) -> Option<&EpisodeSession> {
        self.episodes
            .iter()
            .find(|e| e.set_path == set_path && e.episode_id == episode_id)
    }

    /// The entry for an episode, if any, mutable.
    pub fn episode_mut(&mut self, set_path: &str, episode_id: &str) -> Option<&mut EpisodeSession> {
        self.episodes
            .iter_mut()
            .find(|e| e.set_path == set_path && e.episode_id == episode_id)
    }

    /// The entry for an episode, created unedited from the episode's arrow and instruction if missing.
    pub fn episode_or_insert(
        &mut self,
        set_path: &str,
        episode_id: &str,
        mllm_arrow: Option<Arrow>,
        instruction: &str,
    ) -> &mut EpisodeSession {
        let i = match self
            .episodes
            .iter()
            .position(|e| e.set_path == set_path && e.episode_id == episode_id)
        {
            Some(i) => i,
            None => {
                self.episodes.push(EpisodeSession::new(
                    set_path,
                    episode_id,
                    mllm_arrow,
                    instruction,
                ));
                self.episodes.len() - 1
            }
        };
        &mut self.episodes[i]
    }

    /// Sets `modified` to now (and the session's own stamp to the newest entry's).
    pub fn touch(&mut self) {
        self.modified = now_rfc3339();
    }

    /// Pretty JSON.
    pub fn to_json_string(&self) -> String {
        // Serialising plain structs of strings, numbers and options cannot fail.
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// Parses and checks session JSON; `path` is only used in messages (local storage: any label).
    pub fn from_json_str(text: &str, path: &Path) -> Result<Self, SessionError> {
        Self::parse_versioned(text, path).map(|(s, _)| s)
    }

    /// Like [`Session::from_json_str`], also returning the schema version the text was written with
    /// (the session itself is always migrated to [`SESSION_SCHEMA_VERSION`]).
    pub fn parse_versioned(text: &str, path: &Path) -> Result<(Self, u32), SessionError> {
        let malformed = |message: String| SessionError::Malformed {
            path: path.to_path_buf(),
            message,
        };
        // Read the version first (skipping everything else), then parse straight into the structs: no
        // intermediate `Value` tree, which for a large session costs more than the parse itself.
        #[derive(Deserialize)]
        struct Header {
            #[serde(default)]
            schema_version: Option<serde_json::Value>,
        }
        let header: Header = serde_json::from_str(text).map_err(|e| malformed(e.to_string()))?;
        let version = match header.schema_version.as_ref() {
            None => return Err(malformed("no schema_version field".into())),
            Some(v) => v.as_u64().ok_or_else(|| {
                malformed(format!(
                    "schema_version must be a positive integer, got {v}"
                ))
            })?,
        };
        if version > SESSION_SCHEMA_VERSION as u64 {
            return Err(SessionError::NewerSchema {
                path: path.to_path_buf(),
                found: version,
            });
        }
        if version == 0 {
            return Err(malformed("schema_version 0 is not a valid version".into()));
        }
        let mut session: Session =
            serde_json::from_str(text).map_err(|e| malformed(e.to_string()))?;
        if version == 1 {
            migrate_v1(&mut session);
        }
        session
            .check()
            .map_err(|source| SessionError::Inconsistent {
                path: path.to_path_buf(),
                source,
            })?;
        // `version` is at most SESSION_SCHEMA_VERSION here.
        Ok((session, version as u32))
    }

    fn check(&self) -> Result<(), SessionCheckError> {
        let mut seen: HashSet<(&str, &str)> = HashSet::with_capacity(self.episodes.len());
        for (i, e) in self.episodes.iter().enumerate() {
            if e.episode_id.is_empty() {
                return Err(SessionCheckError::EmptyEpisodeId { index: i });
            }
            let arrows = [e.mllm_arrow, e.edited_arrow]
                .into_iter()
                .chain(e.history.iter().flat_map(|h| [h.before, h.after]))
                .flatten();
            let boxes = std::iter::once(e.edited_bbox)
                .chain(e.history.iter().flat_map(|h| [h.bbox_before, h.bbox_after]))
                .flatten();
            let bad_box = boxes
                .into_iter()
                .any(|b| !b.iter().all(|v| crate::limits::pixel_ok(*v)));
            if bad_box || arrows.into_iter().any(|a| !a.is_in_range()) {
                return Err(SessionCheckError::NonFiniteArrow {
                    index: i,
                    episode_id: e.episode_id.clone(),
                });
            }
            if !seen.insert((e.set_path.as_str(), e.episode_id.as_str())) {
                return Err(SessionCheckError::Duplicate {
                    index: i,
                    episode_id: e.episode_id.clone(),
                    set_path: e.set_path.clone(),
                });
            }
        }
        Ok(())
    }

    /// Reads a session file: unreadable, malformed and newer-schema files are errors.
    pub fn load(path: &Path) -> Result<Self, SessionError> {
        Self::load_versioned(path).map(|(s, _)| s)
    }

    /// Reads a session file and the schema version it was written with.
    pub fn load_versioned(path: &Path) -> Result<(Self, u32), SessionError> {
        let text = crate::limits::read_text(path).map_err(|source| SessionError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse_versioned(&text, path)
    }

    /// Writes atomically: `<path>.tmp` in the same folder, fsync, rename over `path`. Creates parent folders.
    pub fn save_atomic(&self, path: &Path) -> Result<(), SessionError> {
        write_text_atomic(path, &self.to_json_string())
    }
}

/// Writes a session's JSON text atomically: `<path>.tmp` in the same folder, fsync, rename over
/// `path`, then fsync of the folder where the platform allows. Creates parent folders.
pub fn write_text_atomic(path: &Path, text: &str) -> Result<(), SessionError> {
    let write_err = |p: &Path| {
        let p = p.to_path_buf();
        move |source| SessionError::Write { path: p, source }
    };
    let parent = path.parent().filter(|p| !p.as_os_str().is_empty());
    if let Some(parent) = parent {
        std::fs::create_dir_all(parent).map_err(write_err(parent))?;
    }
    let file_name = path.file_name().ok_or_else(|| SessionError::Write {
        path: path.to_path_buf(),
        source: std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "session path has no file name",
        ),
    })?;
    let mut tmp_name = file_name.to_os_string();
    tmp_name.push(".tmp");
    let tmp = path.with_file_name(tmp_name);
    let result = (|| {
        let mut file = std::fs::File::create(&tmp).map_err(write_err(&tmp))?;
        file.write_all(text.as_bytes()).map_err(write_err(&tmp))?;
        file.write_all(b"\n").map_err(write_err(&tmp))?;
        file.sync_all().map_err(write_err(&tmp))?;
        drop(file);
        std::fs::rename(&tmp, path).map_err(write_err(path))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
        return result;
    }
    // Make the rename itself durable where the platform allows opening a folder.
    if let Some(dir) = parent {
        if let Ok(d) = std::fs::File::open(dir) {
            let _ = d.sync_all();
        }
    }
    Ok(())
}

/// A session's text ready to be written to its file ([`SessionFile::prepare_save`]).
#[derive(Clone, Debug)]
pub struct PreparedSave {
    pub path: PathBuf,
    text: String,
}

impl PreparedSave {
    /// Writes it atomically ([`write_text_atomic`]).
    pub fn write(&self) -> Result<(), SessionError> {
        write_text_atomic(&self.path, &self.text)
    }
}

/// A session bound to its file, guarding against overwriting a file that could not be read.
#[derive(Debug)]
pub struct SessionFile {
    path: PathBuf,
    session: Session,
    /// Why saving to `path` is refused (set when an existing file failed to load).
    load_error: Option<SessionError>,
    /// Whether `path` existed when opened or has been written by us since.
    ours: bool,
    /// The file at `path` is still in an older schema: back it up before the first save.
    needs_backup: bool,
}

/// The backup an old-schema session gets before its first rewrite: `<file name>.v1.bak` beside it.
pub fn v1_backup_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".v1.bak");
    path.with_file_name(name)
}

impl SessionFile {
    /// Opens `path`: loads it if it exists, starts an empty session if it does not. If the file exists but
    /// cannot be loaded, the session starts empty and [`SessionFile::save`] to `path` is refused.
    pub fn open(path: &Path) -> Self {
        match Session::load_versioned(path) {
            Ok((session, version)) => Self {
                path: path.to_path_buf(),
                session,
                load_error: None,
                ours: true,
                needs_backup: version < SESSION_SCHEMA_VERSION,
            },
            Err(SessionError::Read { source, .. })
                if source.kind() == std::io::ErrorKind::NotFound =>
            {
                Self {
                    path: path.to_path_buf(),
                    session: Session::new(),
                    load_error: None,
                    ours: false,
                    needs_backup: false,
                }
            }
            Err(e) => Self {
                path: path.to_path_buf(),
                session: Session::new(),
                load_error: Some(e),
                ours: false,
                needs_backup: false,
            },
        }
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn session(&self) -> &Session {
        &self.session
    }

    pub fn session_mut(&mut self) -> &mut Session {
        &mut self.session
    }

    /// The error that made the file unsaveable, if any.
    pub fn load_error(&self) -> Option<&SessionError> {
        self.load_error.as_ref()
    }

    /// Whether [`SessionFile::save`] would be refused.
    pub fn is_read_only(&self) -> bool {
        self.load_error.is_some()
    }

    /// Saves to the file's path (stamping `modified`), unless loading it failed, or a file appeared there
    /// since we found none.
    pub fn save(&mut self) -> Result<(), SessionError> {
        self.prepare_save()?.write()
    }

    /// Everything [`SessionFile::save`] does except the write itself: the refusals, the old schema's
    /// backup, the `modified` stamp and the JSON text. The app writes the result off its UI thread.
    pub fn prepare_save(&mut self) -> Result<PreparedSave, SessionError> {
        if let Some(e) = &self.load_error {
            return Err(SessionError::SaveRefused {
                path: self.path.clone(),
                reason: format!(
                    "the existing file could not be loaded ({e}); save under another name"
                ),
            });
        }
        if !self.ours && self.path.exists() {
            return Err(SessionError::SaveRefused {
                path: self.path.clone(),
                reason: "a file appeared at this path after the session was opened; save under another name".into(),
            });
        }
        if self.needs_backup {
            let backup = v1_backup_path(&self.path);
            if !backup.exists() && self.path.exists() {
                std::fs::copy(&self.path, &backup).map_err(|source| SessionError::Write {
                    path: backup,
                    source,
                })?;
            }
            self.needs_backup = false;
        }
        self.session.touch();
        self.ours = true;
        Ok(PreparedSave {
            path: self.path.clone(),
            text: self.session.to_json_string(),
        })
    }

    /// Whether the file on disk is in an older schema that the next save backs up and rewrites.
    pub fn is_old_schema(&self) -> bool {
        self.needs_backup
    }

    /// Saves to another path and makes it this session's file (always allowed, but it refuses to replace an
    /// existing file that is not a session this build can read).
    pub fn save_as(&mut self, path: &Path) -> Result<(), SessionError> {
        if path.exists() {
            if let Err(e) = Session::load(path) {
                return Err(SessionError::SaveRefused {
                    path: path.to_path_buf(),
                    reason: format!("an unreadable file is there ({e})"),
                });
            }
        }
        self.session.touch();
        self.session.save_atomic(path)?;
        self.path = path.to_path_buf();
        self.load_error = None;
        self.ours = true;
        self.needs_backup = false;
        Ok(())
    }
}

/// Now as RFC 3339 UTC with milliseconds, e.g. `2025-01-31T12:00:00.250Z` (from `web_time::SystemTime`,
/// so it works on the web too). A clock before 1970 gives the epoch.
pub fn now_rfc3339() -> String {
    let since_epoch = web_time::SystemTime::now()
        .duration_since(web_time::UNIX_EPOCH)
        .unwrap_or_default();
    format_rfc3339_utc(since_epoch.as_secs(), since_epoch.subsec_millis())
}

/// Formats seconds since the Unix epoch (plus milliseconds) as RFC 3339 UTC.
pub fn format_rfc3339_utc(unix_secs: u64, millis: u32) -> String {
    let days = (unix_secs / 86_400) as i64;
    let secs_of_day = unix_secs % 86_400;
    let (year, month, day) = civil_from_days(days);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}.{:03}Z",
        secs_of_day / 3600,
        (secs_of_day / 60) % 60,
        secs_of_day % 60,
        millis.min(999)
    )
}

/// Days since 1970-01-01 to a proleptic Gregorian (year, month, day) (H. Hinnant's algorithm).
fn civil_from_days(days: i64) -> (i64, u32, u32) {
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let month = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let year = yoe + era * 400 + i64::from(month <= 2);
    (year, month, day)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rfc3339_known_dates() {
        assert_eq!(format_rfc3339_utc(0, 0), "1970-01-01T00:00:00.000Z");
        assert_eq!(
            format_rfc3339_utc(951_782_400, 5),
            "2000-02-29T00:00:00.005Z"
        );
        assert_eq!(
            format_rfc3339_utc(1_700_000_000, 250),
            "2023-11-14T22:13:20.250Z"
        );
        assert_eq!(
            format_rfc3339_utc(4_102_444_799, 999),
            "2099-12-31T23:59:59.999Z"
        );
    }

    #[test]
    fn inconsistent_sessions_keep_the_typed_cause() {
        let mut s = Session::new();
        s.episodes
            .push(EpisodeSession::new("set", "ep", None, "push it"));
        s.episodes
            .push(EpisodeSession::new("set", "ep", None, "push it"));
        let e = Session::from_json_str(&s.to_json_string(), Path::new("s.json")).unwrap_err();
        match &e {
            SessionError::Inconsistent { source, .. } => assert_eq!(
                *source,
                SessionCheckError::Duplicate {
                    index: 1,
                    episode_id: "ep".into(),
                    set_path: "set".into()
                }
            ),
            other => panic!("{other:?}"),
        }
        assert_eq!(
            e.to_string(),
            "s.json: not a valid session file: episodes[1]: episode \"ep\" of set \"set\" appears twice"
        );
        s.episodes[1].episode_id.clear();
        let e = Session::from_json_str(&s.to_json_string(), Path::new("s.json")).unwrap_err();
        assert!(matches!(
            e,
            SessionError::Inconsistent {
                source: SessionCheckError::EmptyEpisodeId { index: 1 },
                ..
            }
        ));
    }

    #[test]
    fn v1_text_migrates_labels_to_labelled() {
        let v1 = r#"{"schema_version": 1, "created": "2025-01-01T00:00:00.000Z",
            "modified": "2025-01-02T00:00:00.000Z", "episodes": [
            {"set_path": "s", "episode_id": "a", "mllm_arrow": null, "edited_arrow": null,
             "original_instruction": "x", "edited_instruction": "x", "error_label": "overly_short",
             "created": "2025-01-01T00:00:00.000Z", "modified": "2025-01-01T10:00:00.000Z"},
            {"set_path": "s", "episode_id": "b", "mllm_arrow": null, "edited_arrow": null,
             "original_instruction": "x", "edited_instruction": "x",
             "created": "2025-01-01T00:00:00.000Z", "modified": "2025-01-01T00:00:00.000Z"}]}"#;
        let (s, version) = Session::parse_versioned(v1, Path::new("v1.json")).unwrap();
        assert_eq!(version, 1);
        assert_eq!(s.schema_version, SESSION_SCHEMA_VERSION);
        assert_eq!(s.episodes[0].state, LabelState::Labelled);
        assert_eq!(s.episodes[0].labelled_at, "2025-01-01T10:00:00.000Z");
        assert_eq!(s.episodes[0].annotator, "");
        assert_eq!(s.episodes[1].state, LabelState::Todo);
        assert!(s.to_json_string().contains("\"schema_version\": 2"));
    }

    #[test]
    fn label_review_and_reject_cycle() {
        let mut e = EpisodeSession::new("set", "ep", None, "push it");
        e.review_label(ReviewOutcome::Accepted, "rev");
        assert!(e.review.is_none(), "no label, nothing to review");
        e.label_as(PromptErrorLabel::ReversedDirection, "ann", true);
        assert_eq!(e.state, LabelState::Labelled);
        assert_eq!(e.annotator, "ann");
        assert!(e.unsure && !e.labelled_at.is_empty());
        e.review_label(
            ReviewOutcome::Rejected {
                comment: "it is short".into(),
            },
            "rev",
        );
        assert_eq!(e.state, LabelState::Todo);
        let r = e.review.clone().unwrap();
        assert_eq!(r.label, PromptErrorLabel::ReversedDirection);
        assert_eq!(
            r.outcome,
            ReviewOutcome::Rejected {
                comment: "it is short".into()
            }
        );
        e.label_as(PromptErrorLabel::OverlyShort, "ann", false);
        e.review_label(ReviewOutcome::Accepted, "rev");
        assert_eq!(e.state, LabelState::Reviewed);
        // Round trip through JSON keeps every field.
        let mut s = Session::new();
        s.episodes.push(e);
        let back = Session::from_json_str(&s.to_json_string(), Path::new("x")).unwrap();
        assert_eq!(back, s);
    }

    #[test]
    fn duplicate_check_finds_a_late_duplicate_among_many() {
        let mut s = Session::new();
        for i in 0..5000 {
            s.episodes
                .push(EpisodeSession::new("set", &format!("ep{i}"), None, "x"));
        }
        assert!(Session::from_json_str(&s.to_json_string(), Path::new("x")).is_ok());
        s.episodes
            .push(EpisodeSession::new("set", "ep17", None, "x"));
        let e = Session::from_json_str(&s.to_json_string(), Path::new("x")).unwrap_err();
        assert!(matches!(
            e,
            SessionError::Inconsistent {
                source: SessionCheckError::Duplicate { index: 5000, .. },
                ..
            }
        ));
    }

    #[test]
    fn edits_and_undo() {
        let mllm = Arrow::new([1.0, 2.0], [3.0, 4.0]);
        let mut e = EpisodeSession::new("set", "ep", Some(mllm), "push it");
        assert!(!e.is_edited());
        e.edit_arrow(EditKind::MoveEnd, Some(Arrow::new([1.0, 2.0], [9.0, 9.0])));
        e.edit_arrow(EditKind::Delete, None);
        e.edit_instruction("pull it");
        assert_eq!(e.history.len(), 3);
        assert!(e.is_edited());
        assert_eq!(e.edited_arrow, None);
        e.undo();
        assert_eq!(e.edited_instruction, "push it");
        e.undo();
        assert_eq!(e.edited_arrow, Some(Arrow::new([1.0, 2.0], [9.0, 9.0])));
        e.reset_arrow();
        assert_eq!(e.edited_arrow, Some(mllm));
        assert_eq!(
            e.history.last().map(|h| h.kind),
            Some(EditKind::ResetToMllm)
        );
    }

    #[test]
    fn box_edits_are_recorded_undone_and_saved() {
        let mut e = EpisodeSession::new("set", "ep", None, "push it");
        let own = [10.0, 10.0, 40.0, 30.0];
        e.edit_bbox(EditKind::ResizeBox, Some(own), own);
        assert!(e.history.is_empty(), "an unchanged box records nothing");
        e.edit_bbox(EditKind::ResizeBox, Some(own), [10.0, 10.0, 50.0, 30.0]);
        e.edit_bbox(EditKind::MoveBox, Some(own), [20.0, 15.0, 60.0, 35.0]);
        assert!(e.is_edited());
        assert_eq!(e.history[0].bbox_before, Some(own));
        assert_eq!(e.history[1].bbox_before, Some([10.0, 10.0, 50.0, 30.0]));
        let mut s = Session::new();
        s.episodes.push(e.clone());
        let back = Session::from_json_str(&s.to_json_string(), Path::new("x")).unwrap();
        assert_eq!(back.episodes[0].edited_bbox, Some([20.0, 15.0, 60.0, 35.0]));
        e.undo();
        assert_eq!(e.edited_bbox, Some([10.0, 10.0, 50.0, 30.0]));
        e.undo();
        assert_eq!(e.edited_bbox, Some(own));
        // A non-finite box is refused when read.
        let mut bad = Session::new();
        let mut entry = EpisodeSession::new("set", "ep", None, "x");
        entry.edited_bbox = Some([0.0, 0.0, 1e9, 1.0]);
        bad.episodes.push(entry);
        assert!(Session::from_json_str(&bad.to_json_string(), Path::new("x")).is_err());
    }
}
