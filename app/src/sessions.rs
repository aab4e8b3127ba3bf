//! Where the app keeps the user's work: a session file under `sessions/` natively (saved atomically
//! after every edit), the browser's local storage on the web.

#[cfg(not(target_arch = "wasm32"))]
use lilac_core::session::SessionFile;
use lilac_core::session::{EditKind as SessionEditKind, Session};

use crate::editor::{Edit, EditKind};

/// Storage key of the session on the web.
pub const WEB_STORAGE_KEY: &str = "lilac-session";

/// The session and where it is saved.
pub struct SessionStore {
    #[cfg(not(target_arch = "wasm32"))]
    file: SessionFile,
    #[cfg(target_arch = "wasm32")]
    session: Session,
    /// The last save error, shown in the UI until a save succeeds.
    pub last_error: Option<String>,
    /// Number of successful saves (for the status line and tests).
    pub saves: u64,
}

/// Maps an editor edit to the session's edit kind.
pub fn session_kind(kind: EditKind) -> SessionEditKind {
    match kind {
        EditKind::MoveStart => SessionEditKind::MoveStart,
        EditKind::MoveEnd => SessionEditKind::MoveEnd,
        EditKind::Nudge => SessionEditKind::Translate,
        EditKind::Draw => SessionEditKind::Draw,
        EditKind::Reset => SessionEditKind::ResetToMllm,
        EditKind::Delete => SessionEditKind::Delete,
        EditKind::Ask => SessionEditKind::AskMllm,
        EditKind::Suggestion => SessionEditKind::AcceptSuggestion,
    }
}

impl SessionStore {
    /// The default session natively: `$LILAC_SESSION` or `sessions/session.json`.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn open_default() -> Self {
        let path = std::env::var_os("LILAC_SESSION")
            .map(std::path::PathBuf::from)
            .unwrap_or_else(|| {
                std::path::PathBuf::from(lilac_core::session::DEFAULT_SESSION_DIR)
                    .join("session.json")
            });
        Self::open(&path)
    }

    /// Opens a session file; a file that cannot be read is reported and never overwritten.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn open(path: &std::path::Path) -> Self {
        let file = SessionFile::open(path);
        let last_error = file
            .load_error()
            .map(|e| format!("{e} — edits are kept in memory only; use Save session as…"));
        Self {
            file,
            last_error,
            saves: 0,
        }
    }

    /// The session kept in the browser's local storage (JSON text), or a new one.
    #[cfg(target_arch = "wasm32")]
    pub fn from_web_storage(text: Option<String>) -> Self {
        let mut last_error = None;
        let session = match text {
            Some(t) => match Session::from_json_str(&t, std::path::Path::new("local storage")) {
                Ok(s) => s,
                Err(e) => {
                    last_error = Some(e.to_string());
                    Session::new()
                }
            },
            None => Session::new(),
        };
        Self {
            session,
            last_error,
            saves: 0,
        }
    }

    pub fn session(&self) -> &Session {
        #[cfg(not(target_arch = "wasm32"))]
        return self.file.session();
        #[cfg(target_arch = "wasm32")]
        return &self.session;
    }

    pub fn session_mut(&mut self) -> &mut Session {
        #[cfg(not(target_arch = "wasm32"))]
        return self.file.session_mut();
        #[cfg(target_arch = "wasm32")]
        return &mut self.session;
    }

    /// Where the session is saved, for the UI.
    pub fn location(&self) -> String {
        #[cfg(not(target_arch = "wasm32"))]
        return self.file.path().display().to_string();
        #[cfg(target_arch = "wasm32")]
        return "browser local storage".into();
    }

    /// Saves now (natively atomically to the file; on the web eframe persists it with the app state).
    pub fn save(&mut self) {
        #[cfg(not(target_arch = "wasm32"))]
        match self.file.save() {
            Ok(()) => {
                self.saves += 1;
                if self.file.load_error().is_none() {
                    self.last_error = None;
                }
            }
            Err(e) => self.last_error = Some(e.to_string()),
        }
        #[cfg(target_arch = "wasm32")]
        {
            self.session.touch();
            self.saves += 1;
        }
    }

    /// Saves under another path and continues there.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn save_as(&mut self, path: &std::path::Path) {
        match self.file.save_as(path) {
            Ok(()) => {
                self.saves += 1;
                self.last_error = None;
            }
            Err(e) => self.last_error = Some(e.to_string()),
        }
    }

    /// JSON text for the web storage.
    pub fn to_json_string(&self) -> String {
        self.session().to_json_string()
    }
}

/// A change to record in the session.
#[derive(Clone, Debug)]
pub enum Change {
    /// A new arrow edit (also a redo).
    Arrow(Edit),
    /// An undone edit: the arrow went back to `before` (logged chronologically, like any change).
    Undo(Edit),
    Instruction(String),
    Notes(String),
    Label(Option<lilac_core::visual_prompt::PromptErrorLabel>),
    /// A new MLLM answer from "Ask MLLM" (its arrow edit included).
    Asked(lilac_core::session::AskedPrompt),
}
